"""Bounded doStep work and refused damaged states (issue 13 item 7), FMI 2.0 and 3.0.

A doStep that would need more than ``max_substeps`` step evaluations stops with Discard
(Terminated / terminateSimulation true, LastSuccessfulTime = the time reached) instead
of running for days: before this, ``max_step=1e-9`` then ``doStep(0, 0.9)`` took 9e8
substeps. References: the substep arithmetic n = ceil(H / max_step) of the wrapper's
contract (fmu/README.md), the in-process twin `fmu.reference.simulate_in_process` for a
budget used up half way through a step, and wall-clock bounds far above the microseconds
a refusal costs and far below the hours the unbounded step took.
"""

from __future__ import annotations

import ctypes
import struct
import time
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.fmi2 import fmi2LastSuccessfulTime, fmi2Terminated

from fmu.reference import simulate_in_process
from fmu.step_model import StepModel

OK, DISCARD, ERROR = 0, 2, 3
H = 0.01


def _discard_messages(factory) -> list[str]:
    return [m for _, st, cat, m in factory.messages if cat == "logStatusDiscard"]


@pytest.mark.parametrize(
    ("max_step", "step"),
    [(1e-9, 0.9), (1e-3, 1e5)],
    ids=["max_step 1e-9, step 0.9 s", "step 1e5 s"],
)
def test_a_runaway_step_is_refused_at_once_with_discard(
    slaves, status_of, max_step: float, step: float
) -> None:
    fmu = slaves.new(initialize=False)
    fmu.setupExperiment(startTime=0.0)  # no stop time: only the budget can refuse
    fmu.enterInitializationMode()
    fmu.setReal([slaves.vr["max_step"]], [max_step])
    fmu.exitInitializationMode()
    before = slaves.get(fmu, ["position", "velocity"])
    start = time.perf_counter()
    assert status_of(fmu.fmi2DoStep, fmu.component, 0.0, step, 1) == DISCARD
    # 9e8 substeps of ~1 us each were 15 min; a refusal is microseconds (1 s: a loaded
    # machine's scheduling noise)
    assert time.perf_counter() - start < 1.0
    assert fmu.getBooleanStatus(fmi2Terminated) is True
    assert fmu.getRealStatus(fmi2LastSuccessfulTime) == 0.0
    assert slaves.get(fmu, ["position", "velocity"]) == before  # nothing computed
    assert any("exceed max_substeps = 100000" in m for m in _discard_messages(slaves))
    # raising the budget is the documented way out: then the same step runs
    fmu.reset()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setInteger([slaves.vr["max_substeps"]], [10_000])
    fmu.exitInitializationMode()
    assert status_of(fmu.fmi2DoStep, fmu.component, 0.0, 5.0, 1) == OK  # 5000 substeps


def test_fmpy_stops_at_the_last_successful_time_instead_of_hanging(
    oscillator_fmu: Path,
) -> None:
    # FMI_NOTES: fmpy reads Terminated after Discard and then stops at
    # LastSuccessfulTime; the first communication step would need 1e7 substeps.
    start = time.perf_counter()
    result = fmpy.simulate_fmu(
        str(oscillator_fmu),
        stop_time=1.0,
        output_interval=0.01,
        start_values={"max_step": 1e-9},
    )
    assert time.perf_counter() - start < 30.0  # unbounded: hours
    assert result["time"][-1] == 0.0


def test_a_budget_used_up_within_a_step_stops_where_the_reference_stops(
    weak_slaves, weak_newton_model: StepModel, status_of
) -> None:
    # Stiff enough (tests/fmu/conftest.py) that the first 1 ms substep is halved down
    # to 1/16 ms: a budget of 14 evaluations (>= the 10 substeps, so no up-front
    # refusal) runs out inside that first substep.
    params = {"cubic_stiffness": 1e7, "q0": 0.5}
    fmu = weak_slaves.new(initialize=False)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    for key, value in params.items():
        fmu.setReal([weak_slaves.vr[key]], [value])
    fmu.setInteger([weak_slaves.vr["max_substeps"]], [14])
    fmu.exitInitializationMode()
    assert status_of(fmu.fmi2DoStep, fmu.component, 0.0, H, 1) == DISCARD
    ref = simulate_in_process(
        weak_newton_model, np.array([0.0, H]), parameters=params, max_substeps=14
    )
    assert "max_substeps=14 used up" in ref.attrs["status"]
    assert 0.0 < ref.attrs["last_successful_time"] < 1e-3  # within the first substep
    assert fmu.getBooleanStatus(fmi2Terminated) is True
    assert fmu.getRealStatus(fmi2LastSuccessfulTime) == pytest.approx(
        ref.attrs["last_successful_time"], rel=1e-12
    )
    assert any("max_substeps = 14" in m for m in _discard_messages(weak_slaves))


def _patched(blob: bytes, old: bytes, new: bytes) -> bytes:
    """Replace the first occurrence of old in a serialized state.

    The time is stored before the last successful time (equal here), the counters
    before any double: the first occurrence is the field meant.
    """
    assert old in blob
    return blob.replace(old, new, 1)


@pytest.mark.parametrize(
    ("label", "old", "new"),
    [
        # time after 5 steps of 0.01 s (found by value: the layout is the C wrapper's)
        ("NaN time", struct.pack("<d", 5 * H), struct.pack("<d", float("nan"))),
        ("inf time", struct.pack("<d", 5 * H), struct.pack("<d", float("inf"))),
        (
            "absurd max_substeps",
            struct.pack("<q", 100_000),
            struct.pack("<q", -(2**40)),
        ),
        ("absurd max_substep_halvings", struct.pack("<q", 7), struct.pack("<q", 10**9)),
    ],
)
def test_a_damaged_restored_state_is_refused(
    slaves, status_of, label: str, old: bytes, new: bytes
) -> None:
    fmu = slaves.new()
    fmu.setInteger([slaves.vr["max_substep_halvings"]], [7])  # a unique counter value
    t = 0.0
    for _ in range(5):
        fmu.doStep(currentCommunicationPoint=t, communicationStepSize=H)
        t += H
    assert t == 5 * H  # the bytes searched for above
    blob = bytes(fmu.serializeFMUstate(fmu.getFMUstate()))
    damaged = _patched(blob, old, new)
    fresh = slaves.new("fresh")
    n_before = len(slaves.errors())
    assert status_of(fresh.deSerializeFMUstate, damaged) == ERROR, label
    assert any("damaged FMU state" in m for m in slaves.errors()[n_before:]), label
    # the intact state still restores (the test's patch, not the format, is refused)
    state = fresh.deSerializeFMUstate(blob)
    fresh.setFMUstate(state)
    assert fresh.getRealStatus(fmi2LastSuccessfulTime) == pytest.approx(5 * H)


def test_fmi3_runaway_step_discards_with_terminate_simulation(
    oscillator_fmu3: Path, tmp_path: Path
) -> None:
    from fmpy.fmi3 import FMU3Slave, fmi3Boolean, fmi3Float64

    md = fmpy.read_model_description(str(oscillator_fmu3))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipped = fmpy.extract(str(oscillator_fmu3), unzipdir=str(tmp_path / "u"))
    fmu = FMU3Slave(
        guid=md.guid,
        unzipDirectory=unzipped,
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="runaway",
    )
    fmu.instantiate()
    try:
        fmu.enterInitializationMode(startTime=0.0)
        fmu.setFloat64([vr["max_step"]], [1e-9])
        fmu.exitInitializationMode()
        flags = [fmi3Boolean(True) for _ in range(3)]
        last = fmi3Float64(-1.0)
        # raw call: fmpy raises on Discard before handing back the output arguments
        status = fmu.dll.fmi3DoStep(
            ctypes.c_void_p(fmu.component),
            ctypes.c_double(0.0),
            ctypes.c_double(0.9),
            fmi3Boolean(True),
            *(ctypes.byref(f) for f in flags),
            ctypes.byref(last),
        )
        event, terminate, early = (bool(f.value) for f in flags)
        assert (status, event, terminate, early, last.value) == (
            DISCARD,
            False,
            True,
            False,
            0.0,
        )
    finally:
        fmu.freeInstance()
