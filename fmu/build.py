"""Build the truth source FMUs (FMI 3.0 and FMI 2.0) with fmpy's CMake tooling.

``python -m fmu.build [--model orbit|smallbody|all] [--fmi-version 3|2|all] [--force]`` or
:func:`build_fmu`. Two models share this machinery:

* ``orbit`` (the default): ``OrbitTruth``, the Earth orbit, from ``fmu/sources`` and the committed model
  descriptions in ``fmu/model2``, ``fmu/model3``;
* ``smallbody``: ``SmallBodyTruth``, a 433 Eros-like body with polyhedron gravity, from ``fmu/smallbody``
  plus the shared integrator and FMI wrappers of ``fmu/sources``; its mesh, C headers and model
  descriptions are generated into the staging directory by ``fmu/tools/smallbody_interface.py``;
* ``smallbody-lobe``: ``SmallBodyLobeTruth``, the same sources with a heterogeneous body generated instead
  (the shape and a denser lobe inside it, ``fmu.tools.polyhedron.lobed_body``).

Each build stages the model description and the C sources into a temporary directory, compiles the
platform binary with ``fmpy.build.build_platform_binary`` and zips the result to
``fmu/_build/fmi<version>/<ModelIdentifier>.fmu``. A stamp file beside the archive holds the hash of every
input, so a build only runs when the sources changed; writes go through temporary files and an atomic
rename, so concurrent builds are safe. The build's folders are 0755 and its files 0644 whatever the umask: an
installed artefact every user may read and no other may replace. The compile runs in a forked child that
leads its own process group, which an interruption (Ctrl-C, a terminating signal) ends whole: cmake, make
and the compilers, not only cmake.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

__all__ = [
    "FmuBuildError",
    "build_fmu",
    "source_hash",
    "PACKAGE_DIR",
    "DEFAULT_BUILD_DIR",
    "MODEL_IDENTIFIER",
    "MODELS",
    "DEFAULT_MODEL",
]

PACKAGE_DIR = Path(__file__).resolve().parent
SOURCES_DIR = PACKAGE_DIR / "sources"
SMALLBODY_DIR = PACKAGE_DIR / "smallbody"
TOOLS_DIR = PACKAGE_DIR / "tools"
DEFAULT_BUILD_DIR = PACKAGE_DIR / "_build"
MODEL_IDENTIFIER = "OrbitTruth"
#: Model name -> model identifier (the archive's file name).
MODELS = {"orbit": MODEL_IDENTIFIER, "smallbody": "SmallBodyTruth", "smallbody-lobe": "SmallBodyLobeTruth"}
#: The small-body models and the body variant each generates (``smallbody_interface.write_generated``).
_SMALLBODY_VARIANTS = {"smallbody": "homogeneous", "smallbody-lobe": "lobe"}
DEFAULT_MODEL = "orbit"
SUPPORTED_VERSIONS = (2, 3)
# Files of fmu/sources that the small-body FMU shares, and the generators whose output it compiles.
_SMALLBODY_SHARED = (
    "integrator.c",
    "integrator.h",
    "dop853_coefficients.h",
    "fmu_instance.c",
    "fmu_instance.h",
    "fmi3_wrapper.c",
    "fmi2_wrapper.c",
)
_SMALLBODY_GENERATORS = ("polyhedron.py", "smallbody_interface.py", "make_interface.py")
# libm must come after the objects on the link line; CMAKE_SHARED_LINKER_FLAGS would put it before.
#: The compile commands are echoed into the build log (with their flags), so that it shows what was built how.
CMAKE_OPTIONS = {"CMAKE_C_STANDARD_LIBRARIES:STRING": "-lm", "CMAKE_VERBOSE_MAKEFILE:BOOL": "ON"}
SOURCE_SUFFIXES = (".c", ".h")


class FmuBuildError(RuntimeError):
    """The FMU could not be built (missing tool chain, compiler error, bad version)."""


def _model_dir(fmi_version: int) -> Path:
    return PACKAGE_DIR / f"model{fmi_version}"


def _check_model(model: str) -> str:
    if model not in MODELS:
        raise FmuBuildError(f"model must be one of {tuple(MODELS)}, got {model!r}")
    return MODELS[model]


def _inputs(fmi_version: int, model: str = DEFAULT_MODEL) -> list[Path]:
    _check_model(model)
    if model in _SMALLBODY_VARIANTS:
        files = [SOURCES_DIR / name for name in _SMALLBODY_SHARED]
        files += sorted(p for p in SMALLBODY_DIR.iterdir() if p.suffix in SOURCE_SUFFIXES)
        files += [TOOLS_DIR / name for name in _SMALLBODY_GENERATORS]
        return [*files, Path(__file__).resolve()]
    files = sorted(p for p in SOURCES_DIR.iterdir() if p.suffix in SOURCE_SUFFIXES)
    files += sorted(p for p in _model_dir(fmi_version).iterdir() if p.suffix == ".xml")
    return [*files, Path(__file__).resolve()]


def source_hash(fmi_version: int = 3, model: str = DEFAULT_MODEL) -> str:
    """SHA-256 over the file names and contents that go into one FMU build."""
    digest = hashlib.sha256()
    if model != DEFAULT_MODEL:
        digest.update(f"fmi{fmi_version}".encode())  # one generator writes both versions' descriptions
        digest.update(model.encode())  # and, from the same files, every small-body variant
    for path in _inputs(fmi_version, model):
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _check_toolchain(env: dict[str, str]) -> None:
    missing = [tool for tool in ("cmake", "cc", "c++") if shutil.which(tool, path=env["PATH"]) is None]
    if missing:
        raise FmuBuildError(
            f"cannot build the FMU: {', '.join(missing)} not found on PATH. Install a C/C++ compiler "
            "(e.g. apt-get install build-essential) and cmake (pip install cmake)."
        )


def _stage(fmi_version: int, staging: Path, model: str = DEFAULT_MODEL) -> None:
    """Lay out an unpacked source FMU: modelDescription.xml and sources/ (with buildDescription.xml)."""
    sources = staging / "sources"
    sources.mkdir(parents=True)
    if model in _SMALLBODY_VARIANTS:
        from fmu.tools.smallbody_interface import write_generated

        for name in _SMALLBODY_SHARED:
            shutil.copy2(SOURCES_DIR / name, sources / name)
        for path in SMALLBODY_DIR.iterdir():
            if path.suffix in SOURCE_SUFFIXES:
                shutil.copy2(path, sources / path.name)
        write_generated(staging, fmi_version, _SMALLBODY_VARIANTS[model])
        return
    for path in SOURCES_DIR.iterdir():
        if path.suffix in SOURCE_SUFFIXES:
            shutil.copy2(path, sources / path.name)
    model_dir = _model_dir(fmi_version)
    shutil.copy2(model_dir / "modelDescription.xml", staging / "modelDescription.xml")
    if fmi_version == 3:
        shutil.copy2(model_dir / "buildDescription.xml", sources / "buildDescription.xml")


def _compile(staging: Path, cmake_dir: Path, log: Path) -> None:
    from fmpy.build import build_platform_binary

    env = dict(os.environ)
    # fmpy runs a bare ``cmake``: the pip-installed one lives beside this interpreter.
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    _check_toolchain(env)
    old_path = os.environ.get("PATH", "")
    os.environ["PATH"] = env["PATH"]

    def build() -> None:
        with _output_to(log):
            # -Wall -Wextra -Wpedantic (fmpy's all_warnings): the build log shows any warning, and a test
            # keeps it empty (tests/test_fmu_build.py).
            build_platform_binary(staging, build_dir=cmake_dir, all_warnings=True, cmake_options=dict(CMAKE_OPTIONS))

    try:
        _in_own_process_group(build)
    except (subprocess.CalledProcessError, OSError) as exc:
        raise FmuBuildError(f"compiling the FMU in {staging} failed: {exc}; the build log is {log}") from exc
    finally:
        os.environ["PATH"] = old_path
    os.chmod(log, 0o644)


def _in_own_process_group(function) -> None:
    """``function()`` in a forked child that leads a process group of its own; an interruption here ends the
    whole group (SIGTERM, then SIGKILL) before it propagates. Where there is no fork, a plain call."""
    if not hasattr(os, "fork"):
        function()
        return
    pid = os.fork()
    if pid == 0:  # pragma: no cover (the child)
        status = 1
        try:
            os.setpgid(0, 0)
            signal.signal(signal.SIGINT, signal.SIG_DFL)
            signal.signal(signal.SIGTERM, signal.SIG_DFL)
            function()
            status = 0
        except BaseException as exc:
            print(f"the FMU build failed: {type(exc).__name__}: {exc}", file=sys.stderr)
        finally:
            os._exit(status)
    try:
        os.setpgid(pid, pid)  # also here: whichever of the two runs first, the group exists before a kill
    except OSError:
        pass
    try:
        _, status = os.waitpid(pid, 0)
    except BaseException:
        for signum in (signal.SIGTERM, signal.SIGKILL):
            try:
                os.killpg(pid, signum)
            except ProcessLookupError:
                break
            if _reaped_within(pid, 5.0):
                break
        raise
    code = os.waitstatus_to_exitcode(status)
    if code != 0:
        raise subprocess.CalledProcessError(code, "fmpy.build.build_platform_binary")


def _reaped_within(pid: int, seconds: float) -> bool:
    import time

    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        try:
            if os.waitpid(pid, os.WNOHANG)[0] == pid:
                return True
        except ChildProcessError:
            return True
        time.sleep(0.05)
    return False


@contextlib.contextmanager
def _output_to(log: Path):
    """Send this process's stdout and stderr (CMake's and the compiler's output too) to ``log``."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = (os.dup(1), os.dup(2))
    try:
        with log.open("wb") as f:
            os.dup2(f.fileno(), 1)
            os.dup2(f.fileno(), 2)
            yield
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        os.close(saved[0])
        os.close(saved[1])


def _zip(staging: Path, archive: Path) -> None:
    with zipfile.ZipFile(archive, "w", zipfile.ZIP_DEFLATED) as zf:
        for path in sorted(staging.rglob("*")):
            if path.is_file():
                zf.write(path, path.relative_to(staging).as_posix())


def _make_dir(path: Path) -> None:
    """``path`` and its missing parents, each 0755 exactly (``mkdir``'s mode is masked by the umask)."""
    missing = []
    here = path
    while not here.exists() and here != here.parent:
        missing.append(here)
        here = here.parent
    for folder in reversed(missing):
        try:
            folder.mkdir()
        except FileExistsError:
            continue
        os.chmod(folder, 0o755)


def _atomic_write(path: Path, write) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        write(Path(tmp))
        os.chmod(tmp, 0o644)  # an installed artefact is readable by every user (mkstemp makes it 0600)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def build_fmu(
    fmi_version: int = 3, build_dir: Path | None = None, force: bool = False, model: str = DEFAULT_MODEL
) -> Path:
    """Build (or reuse) a truth FMU: OrbitTruth by default, SmallBodyTruth with ``model="smallbody"``.

    Args:
        fmi_version: 3 (arrays, ``sources/buildDescription.xml``) or 2 (scalarised ``r[1]`` ... names).
        build_dir: output root; default ``fmu/_build``. The archive goes to ``<build_dir>/fmi<version>/``.
        force: rebuild even if the stamp matches the current sources.
        model: ``"orbit"`` (OrbitTruth, the Earth orbit), ``"smallbody"`` (SmallBodyTruth) or
            ``"smallbody-lobe"`` (SmallBodyLobeTruth, the heterogeneous small body).

    Returns:
        Absolute path to the ``.fmu`` archive (a zip with the sources and the compiled binary).

    Raises:
        FmuBuildError: unsupported version or model, missing cmake/compiler, or a compilation error.
    """
    if fmi_version not in SUPPORTED_VERSIONS:
        raise FmuBuildError(f"fmi_version must be one of {SUPPORTED_VERSIONS}, got {fmi_version!r}")
    identifier = _check_model(model)
    out_dir = (Path(build_dir) if build_dir is not None else DEFAULT_BUILD_DIR).resolve() / f"fmi{fmi_version}"
    _make_dir(out_dir)
    archive = out_dir / f"{identifier}.fmu"
    stamp = out_dir / f"{identifier}.fmu.sha256"
    log = out_dir / ("build.log" if model == DEFAULT_MODEL else f"{identifier}.build.log")
    digest = source_hash(fmi_version, model)
    if not force and archive.exists() and stamp.exists() and stamp.read_text().strip() == digest:
        return archive

    with tempfile.TemporaryDirectory(dir=out_dir, prefix=".build-") as tmp:
        staging = Path(tmp) / "fmu"
        cmake_dir = Path(tmp) / "cmake"
        cmake_dir.mkdir()
        _stage(fmi_version, staging, model)
        _compile(staging, cmake_dir, log)
        _atomic_write(archive, lambda p: _zip(staging, p))
    _atomic_write(stamp, lambda p: p.write_text(digest + "\n"))
    return archive


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Build the truth FMUs (OrbitTruth, SmallBodyTruth).")
    parser.add_argument("--model", choices=[*MODELS, "all"], default=DEFAULT_MODEL)
    parser.add_argument("--fmi-version", choices=["2", "3", "all"], default="all")
    parser.add_argument("--build-dir", type=Path, default=None)
    parser.add_argument("--force", action="store_true", help="rebuild even if the sources did not change")
    args = parser.parse_args(argv)
    versions = SUPPORTED_VERSIONS if args.fmi_version == "all" else (int(args.fmi_version),)
    models = tuple(MODELS) if args.model == "all" else (args.model,)
    for model in models:
        for version in versions:
            print(build_fmu(version, build_dir=args.build_dir, force=args.force, model=model))


if __name__ == "__main__":
    main()
