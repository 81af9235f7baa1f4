"""Headless screenshots in the real Rerun viewer, and the render command's error paths."""

from __future__ import annotations

import os
import stat

import numpy as np
import psutil
import pytest

from benchmarks.recording_cost import COEFFICIENT_NAMES, THEORETICAL_COEFFICIENTS, synthetic_signals
from cosim.outputs.recording import TAB_NAMES, Recorder
from cosim.outputs.render import (
    GraphicsUnavailableError,
    ViewerNotFoundError,
    ViewerStartError,
    find_viewer_binary,
    render_recording,
    render_tabs,
)

MODES = ("adaptive", "fixed")
ADAPTIVE_BLUE = np.array([31, 119, 180])
FIXED_ORANGE = np.array([255, 127, 14])


def _synthetic_recording(path, n_steps: int = 200) -> None:
    rng = np.random.default_rng(11)
    with Recorder(
        path, modes=MODES, coefficient_names=COEFFICIENT_NAMES, theoretical_coefficients=THEORETICAL_COEFFICIENTS
    ) as recorder:
        recorder.log_scenario("# Render test\nSynthetic signals, two modes.")
        for k in range(n_steps):
            for i, mode in enumerate(MODES):
                recorder.log_step(mode, synthetic_signals(rng, i, k, adaptive=(mode == "adaptive")))


def _pixels_near(image: np.ndarray, color: np.ndarray, tolerance: int = 12) -> int:
    return int(np.all(np.abs(image[..., :3].astype(int) - color) <= tolerance, axis=-1).sum())


def _viewer_children() -> list[psutil.Process]:
    return [p for p in psutil.Process().children(recursive=True) if p.name() == "rerun"]


@pytest.mark.slow
@pytest.mark.viewer
def test_render_shows_the_recording(tmp_path):
    from PIL import Image

    rrd, png = tmp_path / "run.rrd", tmp_path / "run.png"
    _synthetic_recording(rrd)
    try:
        out = render_recording(rrd, png, width=1280, height=720, timeout_s=60.0)
    except (GraphicsUnavailableError, ViewerNotFoundError) as exc:
        if os.environ.get("ORBIT_COSIM_REQUIRE_VIEWER") == "1":
            pytest.fail(f"ORBIT_COSIM_REQUIRE_VIEWER=1 but the viewer cannot run: {exc}")
        pytest.skip(f"the Rerun viewer cannot run here (install mesa-vulkan-drivers): {exc}")
    assert out == png.resolve()
    image = np.asarray(Image.open(png).convert("RGB"))
    assert image.shape == (720, 1280, 3)
    # Not blank: a varied image with many colours (an empty dark viewer has a few dozen).
    assert image.std() > 10.0
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 500
    # Both modes' series are painted in their legend colours (below the top bar, whose warnings are orange).
    views = image[image.shape[0] // 12 :]
    assert _pixels_near(views, ADAPTIVE_BLUE) > 200
    assert _pixels_near(views, FIXED_ORANGE) > 200
    assert not _viewer_children(), "the viewer process outlived the render"


@pytest.mark.slow
@pytest.mark.viewer
def test_every_tab_renders_with_content_and_differs_from_the_others(tmp_path):
    from PIL import Image

    rrd = tmp_path / "run.rrd"
    _synthetic_recording(rrd)
    shots = {name: tmp_path / f"run-{name}.png" for name in TAB_NAMES}
    try:
        written = render_tabs(rrd, shots, sim_time_s=6000.0, width=1280, height=720, timeout_s=120.0)
    except (GraphicsUnavailableError, ViewerNotFoundError) as exc:
        if os.environ.get("ORBIT_COSIM_REQUIRE_VIEWER") == "1":
            pytest.fail(f"ORBIT_COSIM_REQUIRE_VIEWER=1 but the viewer cannot run: {exc}")
        pytest.skip(f"the Rerun viewer cannot run here (install mesa-vulkan-drivers): {exc}")
    assert written == [p.resolve() for p in shots.values()]
    images = {name: np.asarray(Image.open(png).convert("RGB")).astype(int) for name, png in shots.items()}
    for name, image in images.items():
        # The tab area (below the tab bar, above the event log) shows content in the modes' colours; where the
        # modes share one axis the later mode may cover the earlier (the synthetic modes nearly coincide).
        area = image[image.shape[0] // 12 : image.shape[0] * 3 // 4]
        assert area.std() > 10.0, name
        if name == "trajectory":  # shades of the mode colours (dark truth, light estimate): the orange hue
            rgb = area[..., :3]
            orange = (rgb[..., 0] > 180) & (rgb[..., 1] > 90) & (rgb[..., 1] < 215) & (rgb[..., 0] - rgb[..., 2] > 90)
            assert int(orange.sum()) > 100, name
            continue
        assert _pixels_near(area, ADAPTIVE_BLUE) + _pixels_near(area, FIXED_ORANGE) > 100, name
    for color in (ADAPTIVE_BLUE, FIXED_ORANGE):  # both modes are seen somewhere
        assert sum(_pixels_near(image[image.shape[0] // 12 :], color) for image in images.values()) > 200
    names = list(images)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            changed = np.any(images[a] != images[b], axis=-1).mean()
            assert changed > 0.05, f"the {a} and {b} tabs look the same ({changed:.1%} of pixels differ)"
    assert not _viewer_children(), "the viewer process outlived the render"


def test_unknown_tab_is_refused(tmp_path):
    rrd = tmp_path / "x.rrd"
    rrd.write_bytes(b"")
    with pytest.raises(ValueError, match="unknown tab 'orbit'; tabs: tracking, cost, learning, trajectory"):
        render_recording(rrd, tmp_path / "out.png", tab="orbit")


def test_missing_viewer_binary_is_a_clear_error(tmp_path):
    with pytest.raises(ViewerNotFoundError, match="no executable Rerun viewer"):
        find_viewer_binary(tmp_path / "rerun")


def test_bundled_viewer_binary_is_found():
    assert find_viewer_binary().name == "rerun"


def test_missing_recording_and_bad_sizes(tmp_path):
    with pytest.raises(FileNotFoundError, match="no recording"):
        render_recording(tmp_path / "absent.rrd", tmp_path / "out.png")
    rrd = tmp_path / "x.rrd"
    rrd.write_bytes(b"")
    with pytest.raises(ValueError, match="width must be an integer"):
        render_recording(rrd, tmp_path / "out.png", width=10)
    with pytest.raises(ValueError, match="timeout_s must be a positive"):
        render_recording(rrd, tmp_path / "out.png", timeout_s=0.0)


def _fake_viewer(tmp_path, message: str):
    script = tmp_path / "fake-rerun"
    script.write_text(f"#!/bin/sh\necho '{message}' >&2\nexit 101\n")
    script.chmod(script.stat().st_mode | stat.S_IXUSR)
    return script


def test_viewer_without_graphics_is_reported_as_such(tmp_path):
    rrd = tmp_path / "x.rrd"
    rrd.write_bytes(b"")
    fake = _fake_viewer(tmp_path, "thread main panicked: No graphics adapter was found")
    with pytest.raises(GraphicsUnavailableError, match="no usable graphics adapter while starting"):
        render_recording(rrd, tmp_path / "out.png", viewer_binary=fake, timeout_s=10.0)


def test_viewer_that_fails_to_start_is_reported(tmp_path):
    rrd = tmp_path / "x.rrd"
    rrd.write_bytes(b"")
    fake = _fake_viewer(tmp_path, "something else went wrong")
    with pytest.raises(ViewerStartError, match="something else went wrong") as info:
        render_recording(rrd, tmp_path / "out.png", viewer_binary=fake, timeout_s=10.0)
    assert not isinstance(info.value, GraphicsUnavailableError)
