"""SIGTERM and SIGHUP end a run like Ctrl-C: the partial results are written and the recording closed.

systemd, Docker, Slurm and Kubernetes stop a job with SIGTERM (a closed terminal sends SIGHUP). Python's
default for both is to die at once, losing the buffered steps, ``metrics.json`` and the recording's footer.
Inside :func:`terminating_signals_raise` they raise :class:`Terminated` (a ``KeyboardInterrupt``, so every
``except Exception`` lets it through to the run's cleanup), which the CLI turns into exit status 128 + N.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["Terminated", "terminating_signals_raise"]

_SIGNALS = tuple(s for s in (getattr(signal, "SIGTERM", None), getattr(signal, "SIGHUP", None)) if s is not None)


class Terminated(KeyboardInterrupt):
    """The process was asked to stop by a signal (``signum``)."""

    def __init__(self, signum: int):
        super().__init__(f"stopped by {signal.Signals(signum).name}")
        self.signum = signum


def _raise(signum, frame):
    raise Terminated(signum)


@contextmanager
def terminating_signals_raise() -> Iterator[None]:
    """Within the block, SIGTERM and SIGHUP raise :class:`Terminated` (main thread only; elsewhere a no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.signal(s, _raise) for s in _SIGNALS}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
