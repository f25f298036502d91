"""check_fmu: finds real problems, takes every reference form, checks its arguments."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest

from fmu.check import check_fmu, default_input, max_relative_difference
from fmu.reference import simulate_in_process
from fmu.step_model import StepModel


def _copy_with(src: Path, dst: Path, edit: dict[str, bytes | None]) -> Path:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            data = edit.get(info.filename, zin.read(info.filename))
            if data is not None:
                zout.writestr(info, data)
    return dst


def test_a_broken_model_structure_and_missing_binary_are_reported(
    oscillator_fmu: Path, tmp_path: Path
) -> None:
    with zipfile.ZipFile(oscillator_fmu) as zf:
        xml = zf.read("modelDescription.xml").decode()
    start = xml.index("    <InitialUnknowns>")
    end = xml.index("    </InitialUnknowns>") + len("    </InitialUnknowns>\n")
    broken = _copy_with(
        oscillator_fmu,
        tmp_path / "broken.fmu",
        {
            "modelDescription.xml": (xml[:start] + xml[end:]).encode(),
            "binaries/linux64/oscillator.so": None,
        },
    )
    report = check_fmu(broken, stop_time=0.1, step=0.01)
    assert report["verdict"] == "failed"
    assert any(
        "InitialUnknowns" in p for p in report["problems"]
    )  # from fmpy's validator
    assert any(
        "binaries/linux64/oscillator.so" in p for p in report["problems"]
    )  # own check


def test_dataset_and_callable_references(
    oscillator_fmu: Path, oscillator_model: StepModel
) -> None:
    times = np.arange(51) * 0.01
    md_inputs = default_input(times, [0.0], [None], [None])
    ds = simulate_in_process(oscillator_model, times, md_inputs)
    assert (
        check_fmu(oscillator_fmu, ds, stop_time=0.5, step=0.01)[
            "max_relative_difference"
        ]
        <= 1e-8
    )

    def zero_reference(t: np.ndarray, u: np.ndarray) -> dict[str, np.ndarray]:
        return {q.name: np.zeros(t.size) for q in oscillator_model.outputs}

    # Against an all-zero reference the difference is absolute: |q| reaches 0.1 m.
    report = check_fmu(oscillator_fmu, zero_reference, stop_time=0.5, step=0.01)
    assert report["max_relative_difference"] >= 0.09


def test_default_input_is_a_sine_about_the_start_within_range() -> None:
    t = np.linspace(0.0, 2.0, 9)
    u = default_input(t, [5.0, 0.0], [None, 0.0], [None, None])
    # A = 0.1 max(|start|, 1), T = half the run = 1 s: u(0.25) = start + A.
    assert u[1, 0] == pytest.approx(5.5, rel=1e-14)
    assert np.all(u[:, 1] >= 0.0) and u[1, 1] == pytest.approx(0.1, rel=1e-14)


def test_max_relative_difference_scales_each_output_by_its_own_magnitude() -> None:
    ref = {"a": np.array([1.0, -2.0]), "b": np.array([0.0, 0.0])}
    got = {"a": np.array([1.0, -2.02]), "b": np.array([1e-3, 0.0])}
    assert max_relative_difference(got, ref, ["a"]) == pytest.approx(0.01, rel=1e-12)
    assert max_relative_difference(got, ref, ["a", "b"]) == pytest.approx(
        0.01, rel=1e-12
    )
    got["a"] = np.array([np.nan, 0.0])
    assert max_relative_difference(got, ref, ["a"]) == np.inf


def test_check_fmu_validates_its_arguments(
    oscillator_fmu: Path, tmp_path: Path
) -> None:
    with pytest.raises(ValueError, match="does not exist"):
        check_fmu(tmp_path / "none.fmu")
    with pytest.raises(ValueError, match="step=-1"):
        check_fmu(oscillator_fmu, step=-1.0)
