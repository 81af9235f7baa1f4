"""SIGINT, SIGTERM and SIGHUP over a run's whole life: each ends it like Ctrl-C, in whatever phase it comes.

systemd, Docker, Slurm and Kubernetes stop a job with SIGTERM; a closed terminal sends SIGHUP. Python's default
for both is to die at once, losing the buffered steps, ``metrics.json`` and the recording's footer. Inside
:func:`handled` (the CLI enters it on the first line of ``main``; :func:`cosim.run` enters it too) a signal
raises in the main thread: ``KeyboardInterrupt`` for SIGINT, :class:`Terminated` (a ``KeyboardInterrupt``,
so every ``except Exception`` lets it through to the run's cleanup) for SIGTERM and SIGHUP, which the CLI
turns into exit status 128 + N.

Three rules make that hold in every phase:

* **Once.** Only the first signal raises; later ones are remembered while its exception travels to the
  cleanup, which a second exception would cut in the middle. A third signal before the first is handled
  (:func:`consume`) ends the process at once (``os._exit(128 + N)``): the guard against a cleanup that hangs.
* **Sticky.** The signal stays pending until :func:`consume`; :func:`check` raises it again. An exception
  raised inside a ctypes callback (fmpy's logger) or a finaliser is printed and dropped by Python, and a
  run that lost its Ctrl-C that way would otherwise fly on; the loop's progress listener calls
  :func:`check` after every step. Inside a finaliser, a CasADi call or distributed's client (which mishandle
  it, :func:`unsafe_to_raise`) the handler does not raise at all: the signal waits for that check.
* **Deferred.** Inside :func:`deferred` a signal is only remembered: the cleanup of a stopped run and the
  saving of a finished one run to their end, then look at :func:`pending`.

Forked children (the modes, the report's figures) call :func:`reset_in_child`: they ignore SIGINT and SIGHUP
(the parent decides, and stops them), and die with their parent (``PR_SET_PDEATHSIG``), so none outlives it
holding the caller's pipes.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

__all__ = [
    "Terminated",
    "handled",
    "deferred",
    "check",
    "pending",
    "consume",
    "exception_for",
    "reset_in_child",
    "die_with_parent",
    "unsafe_to_raise",
    "HANDLED_SIGNALS",
]

HANDLED_SIGNALS = tuple(
    s for s in (signal.SIGINT, getattr(signal, "SIGTERM", None), getattr(signal, "SIGHUP", None)) if s is not None
)
_FORCE_AFTER = 3  # the third signal while the first is still being handled ends the process at once


class Terminated(KeyboardInterrupt):
    """The process was asked to stop by a signal (``signum``)."""

    def __init__(self, signum: int):
        super().__init__(f"stopped by {signal.Signals(signum).name}")
        self.signum = signum


class _State:
    def __init__(self) -> None:
        self.received: list[int] = []  # the signals not yet consumed, in arrival order
        self.depth = 0  # nesting of handled()
        self.deferring = 0  # nesting of deferred()
        self.previous: dict[int, object] = {}


_state = _State()


def exception_for(signum: int) -> KeyboardInterrupt:
    """The exception a signal raises: ``KeyboardInterrupt`` for SIGINT, :class:`Terminated` otherwise."""
    if signum == signal.SIGINT:
        return KeyboardInterrupt()
    return Terminated(signum)


def _handler(signum: int, frame: FrameType | None) -> None:
    first = not _state.received
    _state.received.append(signum)
    if len(_state.received) >= _FORCE_AFTER:
        name = signal.Signals(signum).name
        os.write(2, f"\norbit-cosim: {name} again: stopping at once\n".encode())
        os._exit(128 + signum)
    if first and not _state.deferring and not unsafe_to_raise(frame):
        raise exception_for(signum)


# Libraries that mishandle an exception raised inside them: CasADi catches it (an IPOPT solve checks Python's
# signals from its callback) and prints WARNING("KeyboardInterruptException") or raises a RuntimeError;
# distributed's client, interrupted in its ``sync``, leaves a cancel callback failing with a traceback.
_UNINTERRUPTIBLE = ("casadi", "distributed", "tornado")


def unsafe_to_raise(frame: FrameType | None) -> bool:
    """Is a finalizer (``__del__``) or a call into one of the libraries above on the interrupted stack?

    An exception raised in a finalizer is printed as "Exception ignored in ..." with a traceback and lost;
    one raised in those libraries is mishandled. The signal then stays pending, and the next :func:`check`
    (the next step, between phases, the campaign's next poll) raises it."""
    while frame is not None:
        if frame.f_code.co_name == "__del__" or frame.f_globals.get("__name__", "").partition(".")[0] in (
            _UNINTERRUPTIBLE
        ):
            return True
        frame = frame.f_back
    return False


@contextmanager
def handled() -> Iterator[None]:
    """Within the block, SIGINT, SIGTERM and SIGHUP raise (main thread only; elsewhere, or nested, a no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    if _state.depth == 0:
        _state.previous = {s: signal.signal(s, _handler) for s in HANDLED_SIGNALS}
    _state.depth += 1
    try:
        yield
    finally:
        _state.depth -= 1
        if _state.depth == 0:
            for s, handler in _state.previous.items():
                signal.signal(s, handler)  # type: ignore[arg-type]
            _state.previous = {}
            _state.received.clear()


@contextmanager
def deferred() -> Iterator[None]:
    """Within the block a signal is only remembered (see :func:`pending`); nothing is raised on leaving it."""
    _state.deferring += 1
    try:
        yield
    finally:
        _state.deferring -= 1


def pending() -> int | None:
    """The first signal received and not yet consumed, or None."""
    return _state.received[0] if _state.received else None


def check() -> None:
    """Raise the pending signal's exception (outside :func:`deferred`): a signal whose exception some library
    swallowed is not lost."""
    if _state.received and not _state.deferring:
        raise exception_for(_state.received[0])


def consume() -> int | None:
    """Mark the pending signals handled (the caller acts on the first, which it returns)."""
    first = pending()
    _state.received.clear()
    return first


def die_with_parent(parent: int | None = None) -> None:
    """Ask Linux to send SIGTERM to this process when its parent dies (even by SIGKILL); if the parent
    (``parent``, default multiprocessing's parent or the present one) is already gone, having died between
    the fork and here, end now."""
    if parent is None:
        import multiprocessing

        known = multiprocessing.parent_process()
        parent = known.pid if known is not None and known.pid is not None else os.getppid()
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):  # not Linux: the pipes to the parent still end the child
        return
    if os.getppid() != parent:
        os._exit(128 + signal.SIGTERM)


def reset_in_child(on_sigterm: object = signal.SIG_DFL) -> None:
    """In a forked child: forget the parent's signals, ignore SIGINT and SIGHUP (the parent stops its
    children), handle SIGTERM with ``on_sigterm``, and die with the parent."""
    _state.received.clear()
    _state.depth = 0
    _state.deferring = 0
    _state.previous = {}
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "SIGHUP"):
        signal.signal(signal.SIGHUP, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, on_sigterm)  # type: ignore[arg-type]
    if sys.platform.startswith("linux"):
        die_with_parent()
