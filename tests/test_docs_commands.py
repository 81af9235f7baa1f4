"""Every option a documented command line uses exists in that command's parser.

The command lines are taken from README.md and docs/*.md: ``orbit-cosim SUBCOMMAND ...`` (its subcommand's
parser, :func:`cosim.cli.build_parser`) and ``python -m MODULE ...`` (the parser the module's ``main(argv)``
builds, caught where it parses). A documented option that does not exist would exit 2 for the reader who
copies it, as ``--quick`` once did for ``orbit-cosim run``.
"""

from __future__ import annotations

import argparse
import importlib
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
# a command runs to the end of its inline code span or line (a trailing backslash continues it)
_COMMAND = re.compile(r"(orbit-cosim|python -m ([\w.]+))((?:[^`\n\\]|\\\n|\\(?!\n))*)")
_END = re.compile(r"&&|\|\||;|\s\|\s|\s#|\$\(")  # where the shell starts another command or a comment
_OPTION = re.compile(r"(?<![\w-])--[a-z][\w-]*")


def documented_commands() -> list[tuple[str, str, str | None, tuple[str, ...]]]:
    """(file:line, program, subcommand, options) of every documented command line that uses an option."""
    out = []
    for path in DOCS:
        text = path.read_text(encoding="utf-8")
        for match in _COMMAND.finditer(text):
            rest = _END.split(match.group(3))[0]
            options = tuple(_OPTION.findall(rest))
            if not options:
                continue
            program = match.group(2) or "orbit-cosim"
            words = rest.split()
            sub = words[0] if program == "orbit-cosim" and words and not words[0].startswith("-") else None
            line = text.count("\n", 0, match.start()) + 1
            out.append((f"{path.relative_to(ROOT)}:{line}", program, sub, options))
    return out


class _Parsed(Exception):
    def __init__(self, parser: argparse.ArgumentParser):
        self.parser = parser


def parser_of(program: str, monkeypatch) -> argparse.ArgumentParser:
    """The argparse parser of ``orbit-cosim`` or of a module's ``main(argv)``, caught as it parses."""
    if program == "orbit-cosim":
        from cosim.cli import build_parser

        return build_parser()

    def catch(self, *args, **kwargs):
        raise _Parsed(self)

    module = importlib.import_module(program)
    with monkeypatch.context() as patch:
        patch.setattr(argparse.ArgumentParser, "parse_args", catch)
        try:
            module.main([])
        except _Parsed as caught:
            return caught.parser
    raise AssertionError(f"python -m {program}: its main(argv) parsed no arguments")


def _options(parser: argparse.ArgumentParser, sub: str | None) -> set[str]:
    from cosim.cli import parser_options

    return parser_options(parser, sub)


def test_the_docs_have_command_lines_to_check():
    """The extraction finds the commands it should (a regex that matched nothing would pass vacuously)."""
    found = {(program, sub) for _, program, sub, _ in documented_commands()}
    assert {("orbit-cosim", "run"), ("orbit-cosim", "render"), ("orbit-cosim", "report")} <= found
    assert ("benchmarks.navigation_accuracy", None) in found and ("fmu.build", None) in found


@pytest.mark.parametrize(
    "where, program, sub, options", documented_commands(), ids=lambda v: v if isinstance(v, str) else None
)
def test_every_documented_option_exists(where, program, sub, options, monkeypatch):
    known = _options(parser_of(program, monkeypatch), sub)
    missing = [o for o in options if o not in known]
    command = f"orbit-cosim {sub}" if sub else f"python -m {program}"
    assert not missing, f"{where}: `{command}` has no option {', '.join(missing)} (it has {', '.join(sorted(known))})"


def test_a_missing_option_is_caught(monkeypatch):
    """The check itself: an option the parser lacks is reported (``--quick`` on ``orbit-cosim run``)."""
    assert "--quick" not in _options(parser_of("orbit-cosim", monkeypatch), "run")
    assert "--duration" in _options(parser_of("orbit-cosim", monkeypatch), "run")
    assert "--quick" in _options(parser_of("benchmarks.small_body_station_keeping", monkeypatch), None)
    with pytest.raises(ValueError, match=r"orbit-cosim has no subcommand 'nope' \(it has .*run"):
        _options(parser_of("orbit-cosim", monkeypatch), "nope")
