"""The FMI 3.0 co-simulation FMU against the FMI 2.0 FMU of the same step model.

References: the FMI 2.0 FMU (same C core and CasADi code, only the API layer differs, so
the outputs agree to round-off; measured: bit for bit), the FMI 3.0 standard's list of
functions (fmpy's fmi3Functions.h: every FMI3_Export), fmpy's validator.
"""

from __future__ import annotations

import re
import subprocess
import zipfile
from pathlib import Path

import fmpy
import fmpy.validation
import numpy as np
import pytest

from fmu.check import check_fmu, simulate_fmu_driven
from fmu.package import build_fmu
from fmu.step_model import StepModel

H = 0.01
TIMES = np.arange(101) * H
FORCE = (0.5 * np.sin(2 * np.pi * 1.3 * TIMES) + 0.2)[:, None]  # jumps at each point


def test_fmi3_fmu_validates_and_has_the_fmi2_variables(
    oscillator_fmu: Path, oscillator_fmu3: Path
) -> None:
    assert fmpy.validation.validate_fmu(str(oscillator_fmu3)) == []
    md2 = fmpy.read_model_description(str(oscillator_fmu))
    md3 = fmpy.read_model_description(str(oscillator_fmu3))
    assert (md2.fmiVersion, md3.fmiVersion) == ("2.0", "3.0")
    assert md3.guid and md3.guid != md2.guid  # instantiationToken: its own content hash

    def rows(md: object, types: dict[str, str]) -> list[tuple]:
        return [
            (
                v.name,
                v.valueReference,
                types.get(v.type, v.type),
                v.causality,
                v.variability,
                v.unit,
                v.start,
            )
            for v in md.modelVariables  # type: ignore[attr-defined]
        ]

    as_fmi3 = {"Real": "Float64", "Integer": "Int32"}
    r3 = rows(md3, {})
    # FMI 3.0 adds the independent variable time at the end, the rest is identical
    assert r3[-1][:5] == ("time", len(r3) - 1, "Float64", "independent", "continuous")
    assert r3[:-1] == rows(md2, as_fmi3)
    with zipfile.ZipFile(oscillator_fmu3) as zf:
        names = set(zf.namelist())
    assert "binaries/x86_64-linux/oscillator.so" in names
    assert "sources/buildDescription.xml" in names
    listed = md3.buildConfigurations[0].sourceFileSets[0].sourceFiles
    assert listed == ["fmi3_api.c", "fmu_core.c", "oscillator_casadi.c"]
    assert all(f"sources/{f}" in names for f in listed)


def test_fmi3_outputs_equal_the_fmi2_outputs(
    oscillator_fmu: Path, oscillator_fmu3: Path
) -> None:
    r2, md = simulate_fmu_driven(oscillator_fmu, TIMES, FORCE)
    r3, _ = simulate_fmu_driven(oscillator_fmu3, TIMES, FORCE)
    assert len(r2) == len(r3) == TIMES.size
    for v in md.modelVariables:
        if v.causality == "output":
            # same C: round-off at most (1e-15 of the output's own scale)
            scale = np.max(np.abs(r2[v.name]))
            assert np.max(np.abs(r3[v.name] - r2[v.name])) <= 1e-15 * scale, v.name


def test_fmi3_check_reports_the_version_and_matches_the_step_model(
    oscillator_fmu3: Path, oscillator_model: StepModel
) -> None:
    report = check_fmu(oscillator_fmu3, oscillator_model)
    assert report["problems"] == [] and report["fmi_version"] == "3.0"
    # the FMU's C against CasADi's virtual machine: round-off (tests/fmu/
    # test_simulation.py, same bound)
    assert report["max_relative_difference"] < 1e-8


def test_only_fmi3_functions_are_exported(
    oscillator_fmu3: Path, tmp_path: Path
) -> None:
    header = Path(fmpy.__file__).parent / "c-code" / "fmi3Functions.h"
    declared = set(
        re.findall(r"^FMI3_Export\s+\w+TYPE\s+(fmi3\w+);", header.read_text(), re.M)
    )
    assert len(declared) == 75  # FMI 3.0: common, ME, CS and SE functions
    so = tmp_path / "oscillator.so"
    with zipfile.ZipFile(oscillator_fmu3) as zf:
        so.write_bytes(zf.read("binaries/x86_64-linux/oscillator.so"))
    out = subprocess.run(
        ["nm", "-D", "--defined-only", str(so)],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    exported = {
        ln.split()[-1] for ln in out.splitlines() if re.search(r" [TDBRW] ", ln)
    }
    assert exported == declared


def _slave(path: Path, tmp_path: Path, name: str):
    from fmpy.fmi3 import FMU3Slave

    md = fmpy.read_model_description(str(path))
    unzipped = fmpy.extract(str(path), unzipdir=str(tmp_path / name))
    fmu = FMU3Slave(
        guid=md.guid,
        unzipDirectory=unzipped,
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName=name,
    )
    fmu.instantiate()
    return fmu, {v.name: v.valueReference for v in md.modelVariables}


def test_fmi3_state_replays_bit_identically_in_a_fresh_instance(
    oscillator_fmu3: Path, tmp_path: Path
) -> None:
    a, vr = _slave(oscillator_fmu3, tmp_path, "a")
    b, _ = _slave(oscillator_fmu3, tmp_path, "b")
    outs = [vr[n] for n in ("position", "velocity", "spring_force")]
    try:
        a.enterInitializationMode(startTime=0.0)
        a.exitInitializationMode()
        t = 0.0
        for k in range(20):
            a.setFloat64([vr["force"]], [0.3 * np.sin(k)])
            a.doStep(currentCommunicationPoint=t, communicationStepSize=H)
            t += H
        blob = a.serializeFMUState(a.getFMUState())

        def continue_run(fmu) -> list[list[float]]:
            rows, tk = [], t
            for k in range(20):
                fmu.setFloat64([vr["force"]], [0.2 * np.cos(k)])
                fmu.doStep(currentCommunicationPoint=tk, communicationStepSize=H)
                tk += H
                rows.append(fmu.getFloat64(outs) + fmu.getFloat64([vr["time"]]))
            return rows

        expected = continue_run(a)
        b.setFMUState(b.deserializeFMUState(blob))  # never initialized: a fresh one
        assert continue_run(b) == expected  # bit for bit, time included
        assert expected[-1][-1] == pytest.approx(40 * H, rel=1e-12)
    finally:
        a.freeInstance()
        b.freeInstance()


def test_fmi3_refuses_a_wrong_token_and_unsupported_modes(
    oscillator_fmu3: Path, tmp_path: Path
) -> None:
    from fmpy.fmi1 import FMICallException

    md = fmpy.read_model_description(str(oscillator_fmu3))
    from fmpy.fmi3 import FMU3Slave

    unzipped = fmpy.extract(str(oscillator_fmu3), unzipdir=str(tmp_path / "w"))
    wrong = FMU3Slave(
        guid="{00000000-0000-0000-0000-000000000000}",
        unzipDirectory=unzipped,
        modelIdentifier="oscillator",
        instanceName="wrong",
    )
    with pytest.raises(Exception, match="Failed to instantiate"):
        wrong.instantiate()
    fmu, vr = _slave(oscillator_fmu3, tmp_path, "modes")
    try:
        fmu.enterInitializationMode(startTime=0.0)
        fmu.exitInitializationMode()
        for call in (fmu.enterEventMode, fmu.enterStepMode, fmu.enterConfigurationMode):
            with pytest.raises(FMICallException):
                call()
        with pytest.raises(FMICallException):  # the state and the time are read-only
            fmu.setFloat64([vr["state[1]"]], [1.0])
        # still usable after the refused calls
        fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=H)
        assert fmu.getFloat64([vr["time"]]) == [pytest.approx(H, rel=1e-12)]
    finally:
        fmu.freeInstance()
    assert md.coSimulation.modelIdentifier == "oscillator"


def test_build_refuses_an_unknown_fmi_version(
    oscillator_model: StepModel, tmp_path: Path
) -> None:
    with pytest.raises(ValueError, match="fmi_version=4 is not one of"):
        build_fmu(oscillator_model, tmp_path / "x.fmu", fmi_version=4)


def test_fmi3_build_is_deterministic(
    oscillator_model: StepModel, oscillator_fmu3: Path, tmp_path: Path
) -> None:
    again = build_fmu(
        oscillator_model, tmp_path / "x" / "oscillator3.fmu", fmi_version=3
    )
    assert again.read_bytes() == oscillator_fmu3.read_bytes()
