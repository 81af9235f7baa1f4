"""Building and validating the truth FMU (both FMI versions)."""

from __future__ import annotations

import sys
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from fmu import build


@pytest.mark.parametrize("fixture", ["truth_fmu3", "truth_fmu2"])
def test_validate_fmu_reports_no_problems(fixture, request):
    path = request.getfixturevalue(fixture)
    assert validate_fmu(str(path)) == []


@pytest.mark.parametrize("fixture", ["truth_fmu3", "truth_fmu2", "smallbody_fmu3", "smallbody_fmu2"])
def test_the_fmus_compile_without_a_warning(fixture, request):
    """Both plants, both FMI versions, compiled with -Wall -Wextra -Wpedantic: the build log has no warning."""
    path = Path(request.getfixturevalue(fixture))
    log = path.parent / ("build.log" if path.stem == build.MODEL_IDENTIFIER else f"{path.stem}.build.log")
    text = log.read_text(errors="replace")
    compiles = [line for line in text.splitlines() if " -c " in line and line.rstrip().endswith(".c")]
    assert compiles and all("-Wall -Wextra -Wpedantic" in line for line in compiles), text[-2000:]
    warnings = [line for line in text.splitlines() if "warning:" in line]
    assert warnings == [], "\n".join(warnings)


def test_fmi3_archive_is_a_source_fmu_with_binary(truth_fmu3):
    with zipfile.ZipFile(truth_fmu3) as zf:
        names = set(zf.namelist())
    assert "modelDescription.xml" in names
    assert "sources/buildDescription.xml" in names
    assert "sources/orbit_core.c" in names and "sources/gravity_table.c" in names
    assert "binaries/x86_64-linux/OrbitTruth.so" in names


def test_fmi2_lists_scalarised_vectors_and_source_files(truth_fmu2):
    md = read_model_description(truth_fmu2)
    names = {v.name for v in md.modelVariables}
    assert {"r[1]", "r[2]", "r[3]", "u[1]", "u[3]", "density_scale"} <= names
    sources = md.buildConfigurations[0].sourceFileSets[0].sourceFiles
    assert "orbit_core.c" in sources and "fmi2_wrapper.c" in sources


def test_fmi3_has_one_independent_variable_and_array_dimensions(truth_fmu3):
    md = read_model_description(truth_fmu3)
    independents = [v.name for v in md.modelVariables if v.causality == "independent"]
    assert independents == ["time"]
    r = next(v for v in md.modelVariables if v.name == "r")
    assert [int(d.start) for d in r.dimensions] == [3]


def test_second_build_reuses_the_archive(truth_fmu3):
    stamp = truth_fmu3.with_name(truth_fmu3.name + ".sha256")
    mtime = truth_fmu3.stat().st_mtime_ns
    again = build.build_fmu(fmi_version=3)
    assert again == truth_fmu3 and again.is_absolute()
    assert truth_fmu3.stat().st_mtime_ns == mtime
    assert stamp.read_text().strip() == build.source_hash(3)


def test_unsupported_version_is_a_build_error():
    with pytest.raises(build.FmuBuildError, match="fmi_version"):
        build.build_fmu(fmi_version=1)


def test_missing_toolchain_is_a_clear_build_error(tmp_path, monkeypatch):
    """No cmake nor compiler on PATH, nor beside the interpreter (where the pip cmake lives): the build says so."""
    empty = tmp_path / "bin"
    empty.mkdir()
    monkeypatch.setenv("PATH", str(empty))
    monkeypatch.setattr(sys, "executable", str(empty / "python3"))
    with pytest.raises(build.FmuBuildError, match=r"cmake, cc, c\+\+ not found on PATH"):
        build.build_fmu(fmi_version=3, build_dir=tmp_path / "build", force=True)
    assert not list((tmp_path / "build").rglob("*.fmu"))


@pytest.mark.slow
def test_two_processes_building_at_once_both_succeed(tmp_path):
    import subprocess
    import sys

    code = (
        "import sys; from pathlib import Path; from fmu.build import build_fmu; "
        "print(build_fmu(3, build_dir=Path(sys.argv[1]), force=True))"
    )
    root = Path(build.__file__).resolve().parents[1]
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", code, str(tmp_path)],
            cwd=root,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for _ in range(2)
    ]
    outputs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], [err[-2000:] for _, err in outputs]
    archive = tmp_path / "fmi3" / "OrbitTruth.fmu"
    assert all(out.strip().endswith(str(archive)) for out, _ in outputs)
    assert validate_fmu(str(archive)) == []
    assert (tmp_path / "fmi3" / "OrbitTruth.fmu.sha256").read_text().strip() == build.source_hash(3)
    assert not any(p.name.startswith(".") for p in (tmp_path / "fmi3").iterdir())  # no temp files left
