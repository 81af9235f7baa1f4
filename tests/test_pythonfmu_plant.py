"""A plant from another exporter: the Python plant of fmu/examples/pythonfmu_orbit, exported by PythonFMU.

The FMU is built here, at test time, into a temporary folder (it is never committed), flown through
``orbit-cosim run vleo-250km --plant``, and its flown trajectory is compared with the C plant's (OrbitTruth,
DOP853 at rtol 1e-10) under the same forces and the same thrust, to the tolerance of the Python plant's
integrator. A variant that raises in ``do_step`` is the fault case "an external plant that crashes in doStep".
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from controllers.kernel.frames import from_rtn
from cosim.cli import EXIT_BAD_INPUT, main
from cosim.outputs.series_io import load_series
from cosim.world.plant import FmuPlant
from cosim.world.plant_interface import check_plant

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "fmu" / "examples" / "pythonfmu_orbit" / "orbit_plant.py"
# A short vleo-250km: a small commissioning, a 15 min operations phase that starts on station (the 2 km phasing
# offset would need the 6 h approach), so that the run completes and keeps station.
SHORT = [
    "--mode", "fixed", "--duration", "0.25", "--quiet", "--no-report",
    "--set", "commissioning.samples=300", "--set", "commissioning.warmup_samples=30",
    "--set", "orbit.approach_h=0.05", "--set", "orbit.initial_offset_rtn_m=[0.0, 0.0, 0.0]",
    # no transfer to plan from the station itself: judged from 0.05 h (a planned one takes whole 5 min steps)
    "--set", "guidance.plan_transfer=false",
]  # fmt: skip


def _build(script: Path, dest: Path, *project_files: Path) -> Path:
    """``pythonfmu build -f SCRIPT -d DEST``, as docs/plant-interface.md shows it."""
    dest.mkdir(parents=True, exist_ok=True)
    command = [sys.executable, "-m", "pythonfmu", "build", "-f", str(script), "-d", str(dest), *map(str, project_files)]
    done = subprocess.run(command, capture_output=True, text=True, cwd=dest, timeout=300)
    assert done.returncode == 0, done.stderr
    return dest / "PythonOrbitTruth.fmu"


@pytest.fixture(scope="module")
def python_plant(tmp_path_factory) -> Path:
    return _build(EXAMPLE, tmp_path_factory.mktemp("pythonfmu"))


def test_the_python_plant_is_another_exporters_and_fits_the_earth_scenario(python_plant, truth_fmu3):
    from fmpy import read_model_description

    md = read_model_description(str(python_plant))
    assert md.fmiVersion == "2.0" and md.generationTool.startswith("PythonFMU")
    check_plant(python_plant, _scenario())
    # The same constants as the C plant: the comparison below is between integrators, not force models.
    with FmuPlant(python_plant) as py, FmuPlant(truth_fmu3) as c:
        for name in ("mu", "equatorial_radius", "j2", "rotation_rate"):
            assert py.read(name) == pytest.approx(c.read(name), rel=1e-15)


def _scenario():
    from cosim.config import load_scenario

    return load_scenario("vleo-250km")


def _replay(path: Path, parameters: dict, thrust: np.ndarray, substeps: int, h: float) -> np.ndarray:
    """The plant's positions at the control nodes, flown from the run's initial state with the run's thrust
    (held over each control step, the plant stepped ``substeps`` times of ``h`` seconds as the loop does)."""
    with FmuPlant(path) as plant:
        known = set(plant.parameter_names)
        plant.reset({k: v for k, v in parameters.items() if k in known})
        positions = [plant.outputs().r]
        for u in thrust:
            for _ in range(substeps):
                out = plant.step(h, u)
            positions.append(out.r)
    return np.array(positions)


def test_the_python_plant_flies_through_the_cli_and_agrees_with_the_c_plant(tmp_path, python_plant, truth_fmu3):
    from cosim.config import load_scenario
    from cosim.master.assembly import Mission

    # Flown at 260 km, inside one band of Vallado's table (250-300 km): at 250 km, where vleo-250km keeps
    # station, the table's density jumps by 1e-4 of itself, and a fixed-step RK4 misplaces such a jump in the
    # force by up to a step, an O(h) error that the O(h^4) estimate below does not describe (0.5 mm more in
    # this arc at 250 km: docs/plant-interface.md). The adaptive DOP853 of the C plant shrinks its step there.
    out = tmp_path / "out"
    command = ["run", "vleo-250km", "--plant", str(python_plant), *SHORT, "--set", "orbit.altitude_km=260"]
    assert main([*command, "--out", str(out)]) == 0
    (run_dir,) = out.glob("vleo-250km-fixed-seed1-*")
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert metrics["run"]["plant"] == str(python_plant.resolve()) and metrics["fixed"]["complete"]
    signals = load_series(run_dir / "series.npz").signals["fixed"]
    r_flown, v_flown = signals["r_true"], signals["v_true"]
    thrust = from_rtn(signals["thrust_rtn"], signals["r_reference"], signals["v_reference"])[:-1]
    assert np.abs(thrust).max() > 1e-6, "the arc is flown with thrust"

    sc = load_scenario(run_dir / "scenario.toml")
    substeps, h = round(sc.control.interval_s / sc.sensor.interval_s), sc.sensor.interval_s
    x0 = np.concatenate([r_flown[0], v_flown[0]])
    parameters = Mission.assemble(sc, truth_fmu3).plant_parameters(x0, commissioning=False)

    replayed = _replay(python_plant, parameters, thrust, substeps, h)
    # The replay is what the CLI flew (the same FMU, inputs and steps: equal to round-off).
    assert np.abs(replayed - r_flown).max() < 1e-6
    half_step = _replay(python_plant, {**parameters, "max_step": h / 2}, thrust, substeps, h)
    c_plant = _replay(truth_fmu3, parameters, thrust, substeps, h)

    # The tolerance of the Python plant's integrator: classical RK4 at a fixed 10 s step has a global error
    # C h^4 + O(h^5), so Richardson's estimate from the half step is e(h) = 16/15 |x(h) - x(h/2)|, with 10 %
    # allowed for its O(h^5) remainder. The C plant's DOP853 at rtol 1e-10 is within 1e-8 m of its rtol 1e-13
    # solution over such an arc (docs/plant-interface.md), covered by a 1e-6 m floor. Node by node:
    # |x_py - x_C| <= 1.1 e(h) + 1e-6 m.
    rk4_error = 16.0 / 15.0 * np.linalg.norm(replayed - half_step, axis=1)
    difference = np.linalg.norm(replayed - c_plant, axis=1)
    tolerance = 1.1 * rk4_error + 1e-6
    print(f"|py - C| at the end {difference[-1]:.3e} m, RK4 error estimate {rk4_error[-1]:.3e} m")
    assert rk4_error[-1] > 1e-5, "the estimate is not vacuous: RK4 at 10 s is about a millimetre off after 15 min"
    assert np.all(difference <= tolerance), np.max(difference / tolerance)
    # A wrong force would show: the drag alone (4e-5 m/s^2) moves the end point by metres in 15 min.
    assert np.linalg.norm(r_flown[-1] - r_flown[0]) > 1e6


def _crashing_plant(tmp_path: Path) -> Path:
    """The example plant with a fault: from 300 s of the operations plant's time (instances ``plant-*``),
    ``do_step`` raises. PythonFMU's runtime looks for the class deriving from Fmi2Slave in the module it
    runs, so the fault is appended to a copy of the module rather than written as a subclass."""
    script = tmp_path / "crashing_plant.py"
    script.write_text(
        EXAMPLE.read_text(encoding="utf-8") + "\n\n_do_step = PythonOrbitTruth.do_step\n\n\n"
        "def _failing_do_step(self, current_time, step_size):\n"
        "    if self.instance_name.startswith('plant-') and current_time >= 300.0:\n"
        "        raise RuntimeError('injected fault in do_step')\n"
        "    return _do_step(self, current_time, step_size)\n\n\n"
        "PythonOrbitTruth.do_step = _failing_do_step\n",
        encoding="utf-8",
    )
    return _build(script, tmp_path / "crashing")


def test_an_external_plant_that_crashes_in_do_step_is_reported_and_keeps_what_was_computed(tmp_path, capsys):
    """Issue 29's fault case: a clear message, exit status 2 (the plant failed: bad input or environment), and
    the partial result kept as ``.incomplete`` with the steps flown before the fault."""
    plant = _crashing_plant(tmp_path)
    out = tmp_path / "out"
    assert main(["run", "vleo-250km", "--plant", str(plant), *SHORT, "--out", str(out)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert "fmi2DoStep failed at t = 300.000 s with status 4 (fatal)" in err
    assert "injected fault in do_step" in err and "Traceback" not in err
    (kept,) = out.glob("vleo-250km-fixed-seed1-*.incomplete")
    assert [p.name for p in out.iterdir()] == [kept.name], "no hidden partial folder is left"
    metrics = json.loads((kept / "metrics.json").read_text())
    assert metrics["run"]["complete"] is False and "injected fault" in metrics["run"]["error"]
    signals = load_series(kept / "series.npz").signals["fixed"]
    assert len(signals["time_s"]) == 6  # the nodes t = 0 ... 300 s, recorded before the step that failed
    assert (kept / "recording.rrd").stat().st_size > 0
