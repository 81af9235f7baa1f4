"""Hostile scenario and campaign files, and the compile cache under any umask (issue 29, items 3 and 4).

Every parser error gives exit 2 with the file and the reason, never a traceback or a hang; the project
makes its cache folders 0700 and files 0644 whatever the umask, and still refuses a cache others can write.
"""

from __future__ import annotations

import os
import random
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from cosim.cli import EXIT_BAD_INPUT, main
from cosim.config import ScenarioError, load_scenario
from cosim.config.tomlfile import MAX_FILE_BYTES
from tests.cli_process import ROOT, SHORT, tiny_scenario

DEEP = 100_000


def _hostile(kind: str, path: Path) -> tuple[bytes, str]:
    """A hostile file's bytes and the reason the refusal must give."""
    head = b"[scenario]\nname = 'x'\n"
    if kind == "nested-arrays-one-line":  # the case: a 194 kB RecursionError traceback before
        return head + b"x = " + b"[" * DEEP + b"]" * DEEP + b"\n", "characters long"
    if kind == "nested-arrays-many-lines":  # the same depth on short lines: the parser's recursion
        return head + b"x = " + b"[\n" * DEEP + b"]\n" * DEEP, "nested too deeply"
    if kind == "nested-inline-tables":
        return b"x = " + b"{a = " * 400 + b"1" + b"}" * 400 + b"\n", "nested"
    if kind == "nested-tables":
        return b"[" + b".".join([b"t"] * 50) + b"]\nx = 1\n", "nested more than 8 deep"
    if kind == "dotted-key-50000":  # tomllib costs O(parts^2) here: over a minute
        return head + b"a." * 50_000 + b"b = 1\n", "characters long"
    if kind == "over-the-size-limit":
        return head + b"# " + b"x" * 1000 + b"\n" + (b"#" * 1023 + b"\n") * (MAX_FILE_BYTES // 1024), "larger than"
    if kind == "utf-16":
        return "[scenario]\nname = 'x'\n".encode("utf-16"), "UTF-16"
    if kind == "latin-1":
        return "[scenario]\nname = 'x'\ndescription = 'Ørsted'\n".encode("latin-1"), "is not UTF-8"
    if kind == "nul-byte":
        return b"[scenario]\nname = 'x\x00'\n", "not valid TOML"
    if kind == "5000-digit-integer":  # Python's int-from-string limit, a ValueError inside tomllib
        return b"[scenario]\nseed = " + b"9" * 5000 + b"\n", "digits"
    raise AssertionError(kind)


KINDS = [
    "nested-arrays-one-line",
    "nested-arrays-many-lines",
    "nested-inline-tables",
    "nested-tables",
    "dotted-key-50000",
    "over-the-size-limit",
    "utf-16",
    "latin-1",
    "nul-byte",
    "5000-digit-integer",
]


@pytest.mark.parametrize("kind", KINDS)
def test_a_hostile_scenario_file_is_exit_2_with_the_file_and_the_reason(tmp_path, capsys, kind):
    path = tmp_path / f"{kind}.toml"
    content, reason = _hostile(kind, path)
    path.write_bytes(content)
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert str(path.resolve()) in err and reason in err, err[:2000]
    assert "Traceback" not in err and len(err) < 2000
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("kind", ["nested-arrays-many-lines", "dotted-key-50000", "utf-16"])
def test_a_hostile_campaign_file_is_refused_the_same_way(tmp_path, capsys, kind):
    path = tmp_path / f"{kind}.toml"
    content, reason = _hostile(kind, path)
    path.write_bytes(content.replace(b"[scenario]", b"[campaign]", 1))
    assert main(["campaign", str(path), "--out", str(tmp_path / "out")]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert str(path.resolve()) in err and reason in err and "Traceback" not in err, err[:2000]


def test_a_fifo_or_a_folder_is_not_read_as_a_scenario(tmp_path, capsys):
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)  # reading it would block for ever
    folder = tmp_path / "folder.toml"
    folder.mkdir()
    for path in (fifo, folder):
        assert main(["run", str(path), "--quiet"]) == EXIT_BAD_INPUT
        assert "not a regular file" in capsys.readouterr().err


def test_a_utf8_byte_order_mark_is_accepted(tmp_path):
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + SHORT.read_bytes())
    assert load_scenario(path).name == "short-250km"


@pytest.mark.parametrize("value", ["[" * DEEP, "9" * 5000, "[" * 20 + "]" * 20])
def test_hostile_set_values_are_exit_2(capsys, value):
    assert main(["run", str(SHORT), "--set", f"scenario.seed={value}", "--quiet"]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert "--set scenario.seed" in err and "Traceback" not in err and len(err) < 2000, err[:2000]


def test_mutated_scenario_files_only_ever_raise_scenario_errors(tmp_path):
    """300 seeded mutations of a valid file (bytes dropped, doubled, swapped, brackets and quotes inserted):
    each loads or is refused with a ScenarioError naming the file; nothing else escapes."""
    rng = random.Random(29)
    original = SHORT.read_bytes()
    path = tmp_path / "mutated.toml"
    refused = 0
    for _ in range(300):
        data = bytearray(original)
        for _ in range(rng.randint(1, 4)):
            i = rng.randrange(len(data))
            choice = rng.random()
            if choice < 0.3:
                del data[i : i + rng.randint(1, 20)]
            elif choice < 0.5:
                data[i:i] = data[i : i + rng.randint(1, 40)]
            elif choice < 0.8:
                data[i:i] = rng.choice([b"[", b"]", b"{", b"}", b'"', b"'", b"=", b".", b"\n", b"\xff", b"[[", b"e9"])
            else:
                data[i] = rng.randrange(256)
        path.write_bytes(bytes(data))
        try:
            load_scenario(path)
        except ScenarioError as exc:
            refused += 1
            assert str(path.resolve()) in str(exc)
    assert refused > 150  # most mutations break the file: the loop tested refusals, not only successes


# --- the cache under any umask ---------------------------------------------------------------------------
def _modes(root: Path) -> dict[str, int]:
    return {str(p.relative_to(root)): stat.S_IMODE(p.stat().st_mode) for p in [root, *root.rglob("*")]}


def test_the_compile_cache_makes_private_folders_whatever_the_umask(tmp_path):
    import casadi as ca

    from controllers.kernel.compile_cache import compile_cached

    x = ca.SX.sym("x", 2)
    cache = tmp_path / "a" / "b" / "nmpc"  # three folders to make
    old = os.umask(0)
    try:
        compiled = compile_cached([ca.Function("umask_probe", [x], [2 * x])], cache, prefix="probe")
    finally:
        os.umask(old)
    assert compiled is not None and not compiled.cache_hit
    modes = _modes(tmp_path / "a")
    assert {modes[k] for k in (".", "b", "b/nmpc")} == {0o700}, modes
    assert {m for k, m in modes.items() if "." in Path(k).name and k != "."} == {0o644}, modes


@pytest.mark.slow
def test_a_run_under_umask_000_with_a_fresh_cache_works_and_writes_nothing_others_can_write(tmp_path):
    """The issue's case: every run exited 2 ("refusing the compile cache ... mode 0o777"), because the
    project had made the cache 0777 itself. Here the FMU is built and the navigation filter compiled fresh
    (the NMPC uncompiled: its compile goes through the same cache code and costs 3x more), under umask 000."""
    cache, build = tmp_path / "home" / "cache", tmp_path / "build"
    code = (
        "import os, sys; from pathlib import Path; os.umask(0); import fmu.build as b; "
        f"b.DEFAULT_BUILD_DIR = Path({str(build)!r}); from cosim.cli import main; sys.exit(main(sys.argv[1:]))"
    )
    out = tmp_path / "out"
    args = ["run", str(tiny_scenario(tmp_path)), "--mode", "fixed", "--no-report", "--out", str(out), "--quiet"]
    args += ["--set", "control.jit=false"]
    done = subprocess.run(
        [sys.executable, "-c", code, *args],
        cwd=ROOT,
        env={**os.environ, "ORBIT_COSIM_CACHE": str(cache)},
        capture_output=True,
        text=True,
        timeout=1800,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    cache_modes = _modes(tmp_path / "home")
    folders = {k: m for k, m in cache_modes.items() if (tmp_path / "home" / k).is_dir()}
    files = {k: m for k, m in cache_modes.items() if (tmp_path / "home" / k).is_file()}
    assert set(folders.values()) == {0o700} and set(files.values()) == {0o644}, cache_modes
    assert len(files) >= 2  # the navigation's library and its stamp
    build_modes = _modes(build)
    assert all(m in (0o755, 0o644) for m in build_modes.values()), build_modes
    for path, mode in _modes(out).items():
        assert mode & 0o022 == 0, f"{path} is writable by group or others ({oct(mode)})"
