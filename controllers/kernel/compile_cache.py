"""Compile CasADi functions to a shared library once, and reuse it across runs (the NMPC's and the navigation
filter's alike).

The functions are generated as C with CasADi's ``CodeGenerator``, compiled with the system C compiler and
loaded back with ``casadi.external``. The library is stored under a cache directory with a name keyed by the
SHA-256 of the generated source, the CasADi version and the compiler flags, so a campaign of runs with the
same problem compiles once; any change of the functions (the NMPC's horizon, step, library or weights, the
filter's force model or state) changes the source and therefore the key. Writes go to a temporary file that
is renamed into place, so concurrent runs never load a half-written library.

A library is code that this process will run, so the cache trusts nothing it did not check:

* each entry has a sidecar ``<library>.sha256`` with the hash of its content, checked before loading; an
  entry that is damaged (empty, truncated, garbage) or whose load fails is compiled again;
* a cache directory or file that is not owned by this user, or that group or others can write, is refused
  with a :class:`CompileCacheError` (another user could plant a library there);
* the cache makes its folders 0700 and its files 0644 whatever the umask (a umask of 000 would otherwise make
  folders that the check above refuses).

The compiler runs in a process group of its own, ended whole (the driver and its ``cc1``) when this process
is interrupted, so that nothing goes on compiling after a run has stopped.

Without a C compiler (or if compilation fails) :func:`compile_cached` issues a :class:`CompilationWarning`
(or the caller's subclass of it) and returns ``None``; the caller then runs the uncompiled CasADi functions
(the same numbers, a few times slower).

The module stays light (CasADi is imported where it is used): the CLI's table of user errors names
:class:`CompileCacheError` without loading CasADi.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import signal
import stat
import subprocess
import tempfile
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import casadi as ca

__all__ = ["CompilationWarning", "CompileCacheError", "CompiledFunctions", "default_cache_dir", "compile_cached"]

_COMPILER_FLAGS = ("-O2", "-fPIC", "-shared")
_CACHE_ENV = "ORBIT_COSIM_CACHE"


class CompilationWarning(RuntimeWarning):
    """CasADi functions could not be compiled and run uncompiled (slower, same results). The NMPC and the
    navigation filter issue their own subclasses (``compile_cached(..., warning=...)``)."""


class CompileCacheError(RuntimeError):
    """The compile cache cannot be trusted (another user's files, or writable by others); nothing is loaded."""


@dataclass(frozen=True)
class CompiledFunctions:
    """Functions loaded from a compiled library.

    Attributes:
        functions: the loaded functions by name.
        library_path: the shared library they came from.
        cache_hit: True if the library was already in the cache (nothing was compiled).
        compile_time_s: wall time spent compiling (0 on a cache hit).
    """

    functions: dict[str, ca.Function]
    library_path: Path
    cache_hit: bool
    compile_time_s: float


def default_cache_dir(kind: str) -> Path:
    """``$ORBIT_COSIM_CACHE/<kind>`` if set, else ``~/.cache/orbit-cosim/<kind>`` (``kind``: "nmpc",
    "navigation", the prefix of the libraries kept there)."""
    root = os.environ.get(_CACHE_ENV)
    base = Path(root) if root else Path.home() / ".cache" / "orbit-cosim"
    return base / kind


def _find_compiler() -> str | None:
    return shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc")


def compile_cached(
    functions: Sequence[ca.Function],
    cache_dir: str | os.PathLike | None = None,
    prefix: str = "compiled",
    *,
    what: str = "the CasADi functions",
    warning: type[CompilationWarning] = CompilationWarning,
) -> CompiledFunctions | None:
    """Generate, compile (unless cached) and load ``functions``.

    Args:
        functions: CasADi functions with distinct names; each must be code-generatable.
        cache_dir: where compiled libraries live; default :func:`default_cache_dir` of ``prefix``.
        prefix: file name prefix of the library.
        what: whose functions they are, as the warnings name it ("the NMPC", "the navigation filter").
        warning: the warning issued when they run uncompiled (a subclass of :class:`CompilationWarning`).

    Returns:
        The loaded functions, or ``None`` (with a ``warning``) if no compiler is available or compilation
        fails.
    """
    import casadi as ca

    directory = Path(cache_dir) if cache_dir is not None else default_cache_dir(prefix)
    compiler = _find_compiler()
    if compiler is None:
        warnings.warn(
            f"no C compiler found (set CC); running {what} uncompiled, which is slower",
            warning,
            stacklevel=3,
        )
        return None
    source = _generate_source(functions)
    key = hashlib.sha256(
        # casadi/__init__.py sets __version__, but its __init__.pyi stub does not declare it
        "\n".join([source, ca.__version__, " ".join(_COMPILER_FLAGS)]).encode()  # type: ignore[attr-defined]
    ).hexdigest()[:20]
    library_path = directory / f"{prefix}_{key}.so"
    _make_private_dir(directory)
    cache_hit = _verified(library_path)
    compile_time = 0.0
    for attempt in range(2):
        if not cache_hit:
            try:
                compile_time = _compile(source, compiler, library_path)
            except (OSError, subprocess.CalledProcessError) as exc:
                warnings.warn(
                    f"compiling {what} failed ({exc}); running them uncompiled, which is slower",
                    warning,
                    stacklevel=3,
                )
                return None
        try:
            # enable_fd lets CasADi build (never-called) derivative wrappers of a loaded oracle, e.g. the
            # ``nlp_grad`` that nlpsol constructs at init; the NMPC supplies all derivatives it uses itself.
            # The navigation filter never asks its functions for derivatives.
            loaded = {f.name(): ca.external(f.name(), str(library_path), {"enable_fd": True}) for f in functions}
        except RuntimeError as exc:  # a library that passed its hash but does not load: compile it again
            if attempt == 1:
                warnings.warn(
                    f"the compiled library {library_path} of {what} does not load ({exc}); running uncompiled",
                    warning,
                    stacklevel=3,
                )
                return None
            cache_hit = False
            continue
        return CompiledFunctions(loaded, library_path, cache_hit, compile_time)
    return None  # pragma: no cover (the loop returns)


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _check_trusted(path: Path, *, sticky_ok: bool = False) -> None:
    """Refuse a path that another user owns or that group or others can write (a sticky directory such as
    /tmp is fine as a parent when ``sticky_ok``: others cannot rename or remove what is ours in it)."""
    info = path.stat()
    if sticky_ok and info.st_mode & stat.S_ISVTX:
        return
    if hasattr(os, "getuid") and info.st_uid != os.getuid():
        raise CompileCacheError(
            f"refusing the compile cache {path}: it is owned by uid {info.st_uid}, not by this "
            f"user (uid {os.getuid()}); set ORBIT_COSIM_CACHE to a directory of your own"
        )
    if info.st_mode & 0o022:
        raise CompileCacheError(
            f"refusing the compile cache {path}: group or others can write it "
            f"(mode {oct(info.st_mode & 0o777)}); another user could plant a library there"
        )


def _make_private_dir(directory: Path) -> None:
    """The cache directory, made private; it and its parent (which could swap it) must be trusted.

    Every folder it creates on the way is 0700 exactly: ``mkdir``'s mode is masked by the umask, and
    ``parents=True`` makes the parents 0777 & ~umask.
    """
    missing = []
    here = directory.absolute()
    while not here.exists() and here != here.parent:
        missing.append(here)
        here = here.parent
    for folder in reversed(missing):
        try:
            folder.mkdir(mode=0o700)
        except FileExistsError:  # another run made it meanwhile: it is checked like any existing folder
            continue
        os.chmod(folder, 0o700)
    _check_trusted(directory)
    _check_trusted(directory.parent, sticky_ok=True)


def _verified(library_path: Path) -> bool:
    """A cache hit: the library exists, is trusted and its content matches its recorded hash."""
    stamp = library_path.with_name(library_path.name + ".sha256")
    if not (library_path.is_file() and stamp.is_file()):
        return False
    _check_trusted(library_path)
    _check_trusted(stamp)
    try:
        return stamp.read_text().strip() == _digest(library_path)
    except OSError:
        return False


def _generate_source(functions: Sequence[ca.Function]) -> str:
    import casadi as ca

    with tempfile.TemporaryDirectory(prefix="casadi-codegen-") as tmp:
        # The name appears in the source, and so in every cache key: kept from the NMPC's first cache so that
        # the libraries compiled since stay valid.
        name = "nmpc_generated.c"
        generator = ca.CodeGenerator(name, {"with_header": False})
        for function in functions:
            generator.add(function)
        generator.generate(tmp + os.sep)
        return Path(tmp, name).read_text()


def _compile(source: str, compiler: str, library_path: Path) -> float:
    """Compile ``source`` into ``library_path`` atomically; returns the compile wall time [s]."""
    library_path.parent.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="casadi-build-", dir=library_path.parent) as tmp:
        c_file = Path(tmp, library_path.stem + ".c")
        c_file.write_text(source)
        partial = Path(tmp, library_path.name)
        _run_compiler([compiler, *_COMPILER_FLAGS, str(c_file), "-o", str(partial), "-lm"])
        os.chmod(partial, 0o644)  # loaded with dlopen, which needs it readable, not executable
        stamp = Path(tmp, library_path.name + ".sha256")
        stamp.write_text(_digest(partial) + "\n")
        os.chmod(stamp, 0o644)
        # The library first, then its hash: a reader sees either no stamp (a miss) or a stamp that matches.
        os.replace(partial, library_path)
        os.replace(stamp, library_path.with_name(library_path.name + ".sha256"))
    return time.perf_counter() - start


def _run_compiler(command: list[str]) -> None:
    """Run the compiler in a process group of its own; an interruption (Ctrl-C, a terminating signal raised
    as an exception) ends the whole group, ``gcc`` and the ``cc1`` it started, before it propagates."""
    process = subprocess.Popen(
        command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
    )
    try:
        out, err = process.communicate()
    except BaseException:
        _end_group(process)
        raise
    if process.returncode:
        raise subprocess.CalledProcessError(process.returncode, command, out, err)


def _end_group(process: subprocess.Popen) -> None:
    for signum, wait_s in ((signal.SIGTERM, 5.0), (signal.SIGKILL, None)):  # gcc removes its files on SIGTERM
        try:
            os.killpg(process.pid, signum)
        except ProcessLookupError:
            pass
        try:
            process.wait(timeout=wait_s)
            return
        except subprocess.TimeoutExpired:
            continue
