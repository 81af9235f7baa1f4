"""Headless screenshots of a recording in the real Rerun viewer.

:func:`render_recording` starts the viewer binary bundled in the rerun-sdk wheel (``rerun_cli/rerun``)
with ``--headless`` on a free loopback port, drives it with ``rerun.experimental.ViewerClient``
(open the file, wait for it to load, move the time cursor, save a screenshot) and always ends the
viewer process by its id. The viewer needs a Vulkan driver; on a machine without a GPU install Debian's
``mesa-vulkan-drivers`` (a CPU rasteriser, about 6 s per screenshot).
"""

from __future__ import annotations

import math
import os
import socket
import subprocess
import tempfile
import time
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # rerun is heavy; it is imported only once a viewer is serving
    from rerun.experimental import ViewerClient

__all__ = [
    "RenderError",
    "ViewerNotFoundError",
    "ViewerStartError",
    "GraphicsUnavailableError",
    "ViewerCrashedError",
    "TAB_NAMES",
    "find_viewer_binary",
    "render_recording",
    "render_tabs",
]

LOOPBACK = "127.0.0.1"
# The default blueprint's tabs (cosim.outputs.recording.default_blueprint), in order, by the name `render --tab` takes.
TAB_NAMES = ("tracking", "cost", "learning", "trajectory")
_NOTIFICATION_SETTLE_S = 5.0
_TAB_SETTLE_S = 1.5  # the viewer repaints after a blueprint change
# Log lines of a viewer that has no usable GPU driver (no Vulkan at all; Vulkan missing and GL failing).
_GRAPHICS_FAILURES = (
    "No graphics adapter",
    "no suitable adapter",
    "Failed to get render context",
    "Failed to create wgpu",
    "ERROR_INCOMPATIBLE_DRIVER",
)


class RenderError(RuntimeError):
    """A screenshot could not be made."""


class ViewerNotFoundError(RenderError):
    """The Rerun viewer binary is not installed where rerun-sdk puts it."""


class ViewerStartError(RenderError):
    """The viewer process did not start serving."""


class GraphicsUnavailableError(ViewerStartError):
    """The viewer found no graphics adapter (install ``mesa-vulkan-drivers`` on a headless machine)."""


class ViewerCrashedError(RenderError):
    """The viewer process died while loading or painting the recording."""


def find_viewer_binary(viewer_binary: str | Path | None = None) -> Path:
    """The Rerun viewer executable: ``viewer_binary`` if given, else the one bundled with rerun-sdk.

    The bundled binary is used rather than the ``rerun`` console-script wrapper, which runs the binary
    in a child process that killing the wrapper's id would leave behind.

    Raises:
        ViewerNotFoundError: no executable at the given or the bundled location.
    """
    if viewer_binary is not None:
        path = Path(viewer_binary)
    else:
        try:
            import rerun_cli
        except ImportError as exc:
            raise ViewerNotFoundError("rerun_cli is not installed; install rerun-sdk (it bundles the viewer)") from exc
        path = Path(rerun_cli.__file__).parent / "rerun"
    if not (path.is_file() and os.access(path, os.X_OK)):
        raise ViewerNotFoundError(f"no executable Rerun viewer at {path}")
    return path


def render_recording(
    rrd: str | Path,
    png: str | Path,
    *,
    sim_time_s: float | None = None,
    width: int = 1600,
    height: int = 900,
    timeout_s: float = 60.0,
    viewer_binary: str | Path | None = None,
    tab: int | str | None = None,
) -> Path:
    """Screenshot a recording, with its embedded blueprint, in the headless Rerun viewer.

    Args:
        rrd: the recording (``.rrd``).
        png: the image to write (its folder is created).
        sim_time_s: where to put the time cursor on the ``sim_time`` timeline [s]; default: the end.
        width, height: the viewer's window size in logical points (the PNG has that many pixels).
        timeout_s: the most the whole render may take [s].
        viewer_binary: a viewer executable to use instead of the bundled one.
        tab: show this tab of the blueprint first (its index or its name, see
            :data:`TAB_NAMES`); default: the blueprint's active tab.

    Returns:
        The absolute path of the written PNG.

    Raises:
        FileNotFoundError: ``rrd`` does not exist.
        ValueError: a bad size, timeout or tab.
        ViewerNotFoundError, GraphicsUnavailableError, ViewerStartError, ViewerCrashedError, RenderError.
    """
    shots = render_tabs(
        rrd,
        {tab: png},
        sim_time_s=sim_time_s,
        width=width,
        height=height,
        timeout_s=timeout_s,
        viewer_binary=viewer_binary,
    )
    return shots[0]


def render_tabs(
    rrd: str | Path,
    shots: Mapping[int | str | None, str | Path],
    *,
    sim_time_s: float | None = None,
    width: int = 1600,
    height: int = 900,
    timeout_s: float = 90.0,
    viewer_binary: str | Path | None = None,
) -> list[Path]:
    """Screenshot several tabs of a recording in one viewer session: ``shots`` maps a tab to its PNG.

    A tab is its index, its name in :data:`TAB_NAMES` (``tracking``, ``cost``,
    ``learning``, ``trajectory``), or ``None`` for the blueprint's own active tab. Returns the PNGs' absolute
    paths, in the order given. Raises as :func:`render_recording`.
    """
    rrd_path = Path(rrd).resolve()
    targets = [(_tab_index(tab), Path(png).resolve()) for tab, png in shots.items()]
    if not targets:
        raise ValueError("no tab to render")
    if not rrd_path.is_file():
        raise FileNotFoundError(f"no recording at {rrd_path}")
    for name, value in (("width", width), ("height", height)):
        if isinstance(value, bool) or not isinstance(value, int) or not 64 <= value <= 8192:
            raise ValueError(f"{name} must be an integer number of points in [64, 8192], got {value!r}")
    if not (timeout_s > 0.0 and math.isfinite(timeout_s)):
        raise ValueError(f"timeout_s must be a positive number of seconds, got {timeout_s!r}")
    binary = find_viewer_binary(viewer_binary)
    deadline = time.monotonic() + timeout_s
    for _, png_path in targets:
        png_path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="orbit-cosim-render-") as tmp:
        with _headless_viewer(binary, width, height, Path(tmp), deadline) as viewer:
            viewer.screenshots(rrd_path, targets, sim_time_s, deadline)
    for _, png_path in targets:
        if not (png_path.is_file() and png_path.stat().st_size > 0):
            raise RenderError(f"the viewer reported success but wrote no image at {png_path}")
    return [png for _, png in targets]


def _tab_index(tab: int | str | None) -> int | None:
    if tab is None or (isinstance(tab, int) and not isinstance(tab, bool) and 0 <= tab < len(TAB_NAMES)):
        return tab
    if isinstance(tab, str) and tab.lower() in TAB_NAMES:
        return TAB_NAMES.index(tab.lower())
    raise ValueError(f"unknown tab {tab!r}; tabs: {', '.join(TAB_NAMES)} (or their index)")


# --- internals -----------------------------------------------------------------------------------


class _Viewer:
    """A running headless viewer and a client connected to it."""

    def __init__(self, process: subprocess.Popen, port: int, log_path: Path) -> None:
        self.process = process
        self.port = port
        self.log_path = log_path
        self._client: ViewerClient | None = None
        self.started = time.monotonic()

    def log_summary(self) -> str:
        """The viewer's panic message, if any, and its last log lines (without backtrace frames)."""
        try:
            lines = self.log_path.read_text(errors="replace").splitlines()
        except OSError:
            return ""
        lines = [line for line in lines if line.strip() and not line.startswith("  ")]
        panics = [line for line in lines if "panicked at" in line]
        return "\n".join(panics[:1] + [line for line in lines[-4:] if line not in panics[:1]])

    def failure(self, doing: str, fallback: type[RenderError]) -> RenderError:
        """The error to raise after the viewer failed while ``doing`` something.

        The viewer serves gRPC before it opens its renderer, so a missing graphics driver shows up as a
        dropped connection a moment later: wait briefly for the process to end, then read its log.
        """
        try:
            self.process.wait(timeout=3.0)
        except subprocess.TimeoutExpired:
            pass
        tail = self.log_summary()
        if any(marker in tail for marker in _GRAPHICS_FAILURES):
            return GraphicsUnavailableError(
                f"the Rerun viewer found no usable graphics adapter while {doing} "
                f"(on a headless machine install mesa-vulkan-drivers):\n{tail}"
            )
        if self.process.returncode is not None:
            return fallback(f"the Rerun viewer exited with code {self.process.returncode} while {doing}:\n{tail}")
        return RenderError(f"lost the connection to the Rerun viewer while {doing}:\n{tail}")

    def wait_until_serving(self, deadline: float) -> None:
        while True:
            if self.process.poll() is not None:
                raise self.failure("starting", ViewerStartError)
            try:
                socket.create_connection((LOOPBACK, self.port), timeout=0.2).close()
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise ViewerStartError(
                        f"the Rerun viewer did not listen on {LOOPBACK}:{self.port} in time"
                    ) from None
                time.sleep(0.05)
        from rerun.experimental import ViewerClient

        self._client = ViewerClient.connect(f"rerun+http://{LOOPBACK}:{self.port}/proxy")

    @property
    def client(self) -> ViewerClient:
        """The client connected by :meth:`wait_until_serving`."""
        if self._client is None:
            raise RenderError("the Rerun viewer client is not connected (wait_until_serving was not called)")
        return self._client

    def screenshots(
        self, rrd: Path, targets: list[tuple[int | None, Path]], sim_time_s: float | None, deadline: float
    ) -> None:
        try:
            self.client.open(str(rrd))
            recording = self._wait_until_loaded(deadline)
            self._set_time_cursor(recording, sim_time_s)
            # The viewer's start-up notifications (listening address, software-rasteriser warning) cover
            # the top right corner for a few seconds; wait them out, within the deadline.
            settle = self.started + _NOTIFICATION_SETTLE_S - time.monotonic()
            time.sleep(max(0.0, min(settle, _remaining(deadline) - 1.0)))
            for tab, png in targets:
                if tab is not None:
                    self._show_tab(tab)
                    time.sleep(max(0.0, min(_TAB_SETTLE_S, _remaining(deadline) - 1.0)))
                self.client.save_screenshot(str(png))
        except RenderError:
            raise
        except (ConnectionError, TimeoutError, RuntimeError) as exc:  # what ViewerClient raises
            raise self.failure(f"showing {rrd.name}", ViewerCrashedError) from exc

    def _show_tab(self, index: int) -> None:
        """Make the ``index``-th tab of the blueprint's tab container the active one."""
        current = self.client.get_blueprint()
        tree = current.blueprint
        tabs = [
            value["ContainerBlueprint"]
            for value in tree.values()
            if isinstance(value, dict) and value.get("ContainerBlueprint", {}).get("container_kind") == "Tabs"
        ]
        if not tabs:
            raise RenderError("the recording's blueprint has no tabs to choose from")
        # the question tabs are the largest tab container (the event logs below are a second, of two)
        chosen = max(tabs, key=lambda t: len(t["contents"]))
        contents = chosen["contents"]
        if index >= len(contents):
            raise RenderError(f"the recording's blueprint has {len(contents)} tabs, not {index + 1}")
        chosen["active_tab"] = contents[index]
        self.client.set_blueprint(tree, store_id=current.store_id)

    def _wait_until_loaded(self, deadline: float):
        """Poll until nothing is loading and the timelines stop growing; returns the active recording."""
        previous = None
        while True:
            state = self.client.get_state()
            recordings = [r for r in state.recordings if r.store_id == state.active_recording] or state.recordings
            signature = tuple((t.name, t.end) for r in recordings for t in r.timelines)
            if not state.loading and recordings and signature and signature == previous:
                return recordings[0]
            if time.monotonic() > deadline:
                raise RenderError("the Rerun viewer did not finish loading the recording in time")
            previous = signature
            time.sleep(0.2)

    def _set_time_cursor(self, recording, sim_time_s: float | None) -> None:
        timeline = next((t for t in recording.timelines if t.name == "sim_time" and t.end is not None), None)
        if timeline is None:
            if sim_time_s is not None:
                raise RenderError("the recording has no sim_time timeline to put the time cursor on")
            return
        seconds = timeline.end * 1e-9 if sim_time_s is None else float(sim_time_s)
        self.client.set_time("sim_time", duration=seconds, play_state="paused")


@contextmanager
def _headless_viewer(binary: Path, width: int, height: int, tmp_dir: Path, deadline: float) -> Iterator[_Viewer]:
    port = _free_loopback_port()
    log_path = tmp_dir / "viewer.log"
    runtime_dir = tmp_dir / "xdg-runtime"
    runtime_dir.mkdir(mode=0o700)
    env = dict(os.environ, XDG_RUNTIME_DIR=str(runtime_dir), RUST_BACKTRACE="0")
    command = [
        str(binary),
        "--headless",
        "--bind",
        LOOPBACK,
        "--port",
        str(port),
        "--window-size",
        f"{width}x{height}",
        "--hide-welcome-screen",
    ]
    with open(log_path, "w") as log:
        process = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT, env=env)
    viewer = _Viewer(process, port, log_path)
    try:
        viewer.wait_until_serving(deadline)
        yield viewer
    finally:
        _stop(process)


def _stop(process: subprocess.Popen) -> None:
    """End the viewer by its id: SIGTERM, then SIGKILL if it lingers."""
    if process.poll() is not None:
        return
    process.terminate()
    try:
        process.wait(timeout=5.0)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait(timeout=5.0)


def _free_loopback_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind((LOOPBACK, 0))
        return probe.getsockname()[1]


def _remaining(deadline: float) -> float:
    return deadline - time.monotonic()


def _last_lines(text: str, n: int) -> str:
    return "\n".join((text or "").strip().splitlines()[-n:])
