"""FMU life cycle through fmpy's low-level FMU2Slave API.

Reset and rerun, FMU state get/set/serialize (bit-identical replay, also into a fresh
instance), two instances with different parameters, bad calls answered with fmi2Error
and a
logged message (and changing nothing), the fmi2Discard path with Terminated and
LastSuccessfulTime. References: the FMU's own first run for the replays (bitwise
equality is
the claim under test), the in-process run of the same step model for everything numeric.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2LastSuccessfulTime, fmi2Terminated

from fmu.reference import simulate_in_process
from fmu.step_model import StepModel

H = 0.01
OK, DISCARD, ERROR = 0, 2, 3
OUTPUTS = ["position", "velocity", "acceleration", "spring_force"]


def status(fn: Callable[..., object], *args: object) -> int:
    try:
        result = fn(*args)
    except FMICallException as exc:
        return int(exc.status)
    return 0 if result is None else int(result)  # type: ignore[call-overload]


def run(
    slaves,
    fmu,
    t0: float,
    n: int,
    force: Callable[[float], float] = lambda t: 0.3 * np.sin(7 * t),
) -> np.ndarray:
    rows = []
    for j in range(n):
        t = t0 + j * H
        fmu.setReal([slaves.vr["force"]], [force(t)])
        fmu.doStep(currentCommunicationPoint=t, communicationStepSize=H)
        rows.append(slaves.get(fmu, OUTPUTS))
    return np.array(rows)


def test_reset_and_rerun_gives_the_same_bits(slaves) -> None:
    fmu = slaves.new(start_values={"stiffness": 20.0})
    first = run(slaves, fmu, 0.0, 30)
    fmu.reset()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setReal([slaves.vr["stiffness"]], [20.0])
    fmu.exitInitializationMode()
    np.testing.assert_array_equal(run(slaves, fmu, 0.0, 30), first)


def test_reset_restores_start_values(slaves, oscillator_model: StepModel) -> None:
    fmu = slaves.new(start_values={"stiffness": 20.0, "q0": 0.4})
    fmu.reset()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    start = {q.name: q.start for q in oscillator_model.parameters}
    assert slaves.get(fmu, ["stiffness", "q0"]) == [start["stiffness"], start["q0"]]


def test_state_replay_is_bit_identical_also_in_a_fresh_instance(slaves) -> None:
    fmu = slaves.new()
    run(slaves, fmu, 0.0, 20)
    state = fmu.getFMUstate()
    after = run(slaves, fmu, 20 * H, 25)
    fmu.setFMUstate(state)
    np.testing.assert_array_equal(run(slaves, fmu, 20 * H, 25), after)

    blob = fmu.serializeFMUstate(state)
    assert (
        fmu.serializeFMUstate(state) == blob
    )  # deterministic bytes, no padding garbage
    fmu.freeFMUstate(state)
    fresh = slaves.new(
        "fresh", initialize=False
    )  # only instantiated: the known crash site
    restored = fresh.deSerializeFMUstate(blob)
    fresh.setFMUstate(restored)
    fresh.freeFMUstate(restored)
    np.testing.assert_array_equal(run(slaves, fresh, 20 * H, 25), after)


def test_a_state_passed_back_is_overwritten_in_place(slaves) -> None:
    fmu = slaves.new()
    state = fmu.getFMUstate()
    address = state.value
    expected = run(slaves, fmu, 0.0, 5)[-1]
    fmu.fmi2GetFMUstate(
        fmu.component, ctypes.byref(state)
    )  # FMI 2.0 2.1.8: reuse *FMUstate
    assert state.value == address
    run(slaves, fmu, 5 * H, 5)
    fmu.setFMUstate(state)
    np.testing.assert_array_equal(slaves.get(fmu, OUTPUTS), expected)
    fmu.freeFMUstate(state)


def test_two_instances_with_different_parameters(
    slaves, oscillator_model: StepModel
) -> None:
    a = slaves.new("a", start_values={"stiffness": 10.0})
    b = slaves.new("b", start_values={"stiffness": 40.0, "q0": 0.2})
    ya, yb = [], []
    for j in range(40):  # interleaved: any shared state would mix them up
        t = j * H
        a.doStep(currentCommunicationPoint=t, communicationStepSize=H)
        b.doStep(currentCommunicationPoint=t, communicationStepSize=H)
        ya.append(slaves.get(a, ["position"])[0])
        yb.append(slaves.get(b, ["position"])[0])
    times = np.arange(41) * H
    ref_a = simulate_in_process(
        oscillator_model, times, parameters={"stiffness": 10.0}
    )["position"].values[1:]
    ref_b = simulate_in_process(
        oscillator_model, times, parameters={"stiffness": 40.0, "q0": 0.2}
    )["position"].values[1:]
    np.testing.assert_allclose(ya, ref_a, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(yb, ref_b, rtol=1e-12, atol=1e-15)
    assert np.max(np.abs(np.subtract(ya, yb))) > 1e-3


def test_outputs_are_available_in_initialization_mode(slaves) -> None:
    fmu = slaves.new(initialize=False)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setReal([slaves.vr["q0"], slaves.vr["force"]], [0.25, 1.0])
    q, v, a, f = slaves.get(fmu, OUTPUTS)
    # init: q = q0, v = v0 = 0, a = (F - c v - k q) / m with the start values m = 1, k =
    # 4 pi^2.
    k = 4 * np.pi**2
    assert (q, v) == (0.25, 0.0)
    assert a == pytest.approx(1.0 - k * 0.25, rel=1e-15) and f == pytest.approx(
        k * 0.25, rel=1e-15
    )


def test_tunable_parameter_change_during_the_run_matches_the_reference(
    slaves, oscillator_model: StepModel
) -> None:
    fmu = slaves.new()
    ys = []
    for j in range(20):
        if j == 10:
            fmu.setReal([slaves.vr["stiffness"]], [60.0])
        fmu.doStep(currentCommunicationPoint=j * H, communicationStepSize=H)
        ys.append(slaves.get(fmu, ["position"])[0])
    times = np.arange(21) * H
    ref = simulate_in_process(
        oscillator_model, times, parameter_changes={10: {"stiffness": 60.0}}
    )
    np.testing.assert_allclose(ys, ref["position"].values[1:], rtol=1e-12, atol=1e-15)
    unchanged = simulate_in_process(oscillator_model, times)["position"].values[1:]
    assert abs(ys[-1] - unchanged[-1]) > 1e-6  # the change took effect


def test_communication_points_are_compared_with_a_tolerance(slaves, status_of) -> None:
    fmu = slaves.new()
    fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=2.95)
    # The importer failure from FMI_NOTES: 2.95000000000300 instead of
    # 2.9500000000000002.
    fmu.doStep(currentCommunicationPoint=2.95000000000300, communicationStepSize=H)
    assert status(fmu.fmi2DoStep, fmu.component, 2.96 + 1e-3, H, 1) == ERROR
    assert any("invalid currentCommunicationPoint" in m for m in slaves.errors())


BAD_CALLS: list[tuple[str, Callable[..., int], str]] = [
    (
        "setReal unknown vr",
        lambda s, f: status(f.setReal, [999], [1.0]),
        "unknown value reference 999",
    ),
    (
        "setReal NaN input",
        lambda s, f: status(f.setReal, [s.vr["force"]], [float("nan")]),
        "force = nan",
    ),
    (
        "setReal below min",
        lambda s, f: status(f.setReal, [s.vr["mass"]], [-1.0]),
        "mass = -1 is not finite or outside",
    ),
    # A batch with one bad value: the good one (damping 0.5) must not be applied either.
    (
        "setReal batch with inf",
        lambda s, f: status(
            f.setReal, [s.vr["damping"], s.vr["stiffness"]], [0.5, float("inf")]
        ),
        "stiffness = inf",
    ),
    (
        "setReal fixed after init",
        lambda s, f: status(f.setReal, [s.vr["q0"]], [0.3]),
        "q0 (vr 5) is a fixed parameter",
    ),
    (
        "setReal output",
        lambda s, f: status(f.setReal, [s.vr["position"]], [0.3]),
        "position (vr 10) is an output",
    ),
    (
        "setReal max_step 0",
        lambda s, f: status(f.setReal, [s.vr["max_step"]], [0.0]),
        "max_step = 0",
    ),
    (
        "setInteger out of range",
        lambda s, f: status(f.setInteger, [s.vr["max_substep_halvings"]], [99]),
        "max_substep_halvings = 99",
    ),
    (
        "getInteger real vr",
        lambda s, f: status(f.getInteger, [s.vr["mass"]]),
        "unknown value reference 1",
    ),
    (
        "getBoolean",
        lambda s, f: status(f.getBoolean, [0]),
        "fmi2GetBoolean: unknown value reference 0",
    ),
    (
        "getString",
        lambda s, f: status(f.getString, [0]),
        "fmi2GetString: unknown value reference 0",
    ),
    (
        "doStep h <= 0",
        lambda s, f: status(f.fmi2DoStep, f.component, 0.0, -H, 1),
        "need finite values and a step > 0",
    ),
    (
        "doStep NaN time",
        lambda s, f: status(f.fmi2DoStep, f.component, float("nan"), H, 1),
        "currentCommunicationPoint = nan",
    ),
    (
        "doStep wrong time",
        lambda s, f: status(f.fmi2DoStep, f.component, 0.5, H, 1),
        "expected 0",
    ),
    (
        "doStep past stopTime",
        lambda s, f: status(f.fmi2DoStep, f.component, 0.0, 20.0, 1),
        "past stopTime",
    ),
    (
        "exit init twice",
        lambda s, f: status(f.exitInitializationMode),
        "not allowed in state stepMode",
    ),
    (
        "setupExperiment late",
        lambda s, f: status(f.setupExperiment, None, 0.0),
        "not allowed in state stepMode",
    ),
    (
        "directional derivative",
        lambda s, f: status(
            f.getDirectionalDerivative, [s.vr["force"]], [s.vr["position"]], [1.0]
        ),
        "unknown 0 is not an output",
    ),
    (
        "directional derivative wrt a parameter",
        lambda s, f: status(
            f.getDirectionalDerivative, [s.vr["position"]], [s.vr["mass"]], [1.0]
        ),
        "known 1 is not an input",
    ),
    (
        "input derivatives",
        lambda s, f: status(
            f.fmi2SetRealInputDerivatives, f.component, None, 0, None, None
        ),
        "canInterpolateInputs",
    ),
    (
        "cancel step",
        lambda s, f: status(f.fmi2CancelStep, f.component),
        "nothing to cancel",
    ),
    (
        "deserialize garbage",
        lambda s, f: status(f.deSerializeFMUstate, b"\x00" * 64),
        "expected",
    ),
    (
        "unknown log category",
        lambda s, f: status(
            f.fmi2SetDebugLogging, f.component, 1, 1, (ctypes.c_char_p * 1)(b"nope")
        ),
        "unknown log category 'nope'",
    ),
]


@pytest.mark.parametrize(
    ("label", "call", "fragment"), BAD_CALLS, ids=[b[0] for b in BAD_CALLS]
)
def test_bad_calls_return_error_log_it_and_change_nothing(
    slaves, label: str, call, fragment: str
) -> None:
    reference = slaves.new("reference", start_values={"max_step": 5e-3})
    expected = run(slaves, reference, 0.0, 5)
    fmu = slaves.new("victim", start_values={"max_step": 5e-3})
    n_before = len(slaves.errors())
    assert call(slaves, fmu) == ERROR, label
    new = slaves.errors()[n_before:]
    assert any(fragment in m for m in new), (label, new)
    np.testing.assert_array_equal(run(slaves, fmu, 0.0, 5), expected)


def test_calls_out_of_order_before_initialization(slaves) -> None:
    fmu = slaves.new(initialize=False)
    assert status(fmu.getReal, [0]) == ERROR  # no values before initialization mode
    assert status(fmu.fmi2DoStep, fmu.component, 0.0, H, 1) == ERROR
    assert status(fmu.exitInitializationMode) == ERROR
    assert status(fmu.terminate) == ERROR
    assert any(
        "fmi2DoStep: not allowed in state instantiated" in m for m in slaves.errors()
    )
    fmu.setupExperiment(startTime=0.0)  # still usable afterwards
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.terminate()
    assert status(fmu.fmi2DoStep, fmu.component, 0.0, H, 1) == ERROR
    assert (
        slaves.get(fmu, ["position"])[0] == 0.1
    )  # values stay readable after terminate


def test_fixed_parameters_are_settable_before_initialization_within_range(
    slaves,
) -> None:
    fmu = slaves.new(initialize=False)
    assert status(fmu.setReal, [slaves.vr["rho_inf"]], [2.0]) == ERROR
    assert any(
        "rho_inf = 2 is not finite or outside [0, 1]" in m for m in slaves.errors()
    )
    fmu.setReal([slaves.vr["rho_inf"], slaves.vr["q0"]], [0.5, 0.3])
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setReal([slaves.vr["q0"]], [0.2])  # still allowed in initialization mode
    fmu.exitInitializationMode()
    assert slaves.get(fmu, ["rho_inf", "q0", "position"]) == [0.5, 0.2, 0.2]


def test_wrong_guid_is_refused(oscillator_fmu: Path, tmp_path: Path) -> None:
    from fmpy.fmi2 import FMU2Slave

    md = fmpy.read_model_description(str(oscillator_fmu))
    unzipped = fmpy.extract(str(oscillator_fmu), unzipdir=str(tmp_path / "u"))
    slave = FMU2Slave(
        guid="{00000000-0000-0000-0000-000000000000}",
        unzipDirectory=unzipped,
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="x",
    )
    with pytest.raises(Exception, match="Failed to instantiate"):
        slave.instantiate()


def test_failed_substeps_are_halved_until_they_succeed(
    weak_slaves, weak_newton_model: StepModel
) -> None:
    params = {"cubic_stiffness": 1e7, "q0": 0.5}
    fmu = weak_slaves.new(start_values=params)
    times = np.arange(11) * H
    ys = []
    for j in range(10):
        # The same floats as the reference: here a 1-ulp change of a step size can flip
        # a
        # substep's accept/reject decision (res_norm near newton_tolerance after 2
        # Newton
        # iterations), which changes the trajectory at the level of the discretization
        # error.
        fmu.doStep(
            currentCommunicationPoint=times[j],
            communicationStepSize=times[j + 1] - times[j],
        )
        ys.append(weak_slaves.get(fmu, ["position"])[0])
    ref = simulate_in_process(weak_newton_model, times, parameters=params)
    assert (
        ref.attrs["status"] == "ok" and ref.attrs["substeps"] > 10 * 10
    )  # halvings happened
    np.testing.assert_allclose(ys, ref["position"].values[1:], rtol=1e-12, atol=1e-15)
    # Without halvings the first substep already fails.
    once = weak_slaves.new("no_halving", start_values=params)
    once.setInteger([weak_slaves.vr["max_substep_halvings"]], [0])
    assert status(once.fmi2DoStep, once.component, 0.0, H, 1) == DISCARD
    assert once.getRealStatus(fmi2LastSuccessfulTime) == 0.0


def test_persistent_failure_discards_with_terminated_and_last_successful_time(
    weak_slaves, weak_newton_model: StepModel
) -> None:
    params = {"cubic_stiffness": 1e9, "q0": 0.5}
    fmu = weak_slaves.new(start_values=params)
    assert fmu.getBooleanStatus(fmi2Terminated) is False
    assert status(fmu.fmi2DoStep, fmu.component, 0.0, H, 1) == DISCARD
    ref = simulate_in_process(weak_newton_model, np.array([0.0, H]), parameters=params)
    assert ref.attrs["status"].startswith("discard")
    assert (
        0.0 < ref.attrs["last_successful_time"] < H
    )  # partial progress before giving up
    assert fmu.getBooleanStatus(fmi2Terminated) is True
    assert fmu.getRealStatus(fmi2LastSuccessfulTime) == pytest.approx(
        ref.attrs["last_successful_time"], rel=1e-12
    )
    assert any(
        cat == "logStatusDiscard" and "failed after 10 halvings" in m
        for _, st, cat, m in weak_slaves.messages
    )
    assert (
        status(fmu.fmi2DoStep, fmu.component, H, H, 1) == ERROR
    )  # stepFailed: no more steps
    assert np.all(
        np.isfinite(weak_slaves.get(fmu, OUTPUTS))
    )  # last accepted state readable
    fmu.reset()  # and the instance can start over
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=H)
    assert fmu.getBooleanStatus(fmi2Terminated) is False


def test_fmpy_simulate_stops_at_the_last_successful_time(
    weak_newton_fmu: Path, weak_newton_model: StepModel
) -> None:
    # FMI_NOTES: on fmi2Discard fmpy asks Terminated; answering true makes it stop
    # instead of
    # repeating the step forever.
    params = {"cubic_stiffness": 1e9, "q0": 0.5}
    result = fmpy.simulate_fmu(
        str(weak_newton_fmu), stop_time=1.0, output_interval=H, start_values=params
    )
    ref = simulate_in_process(weak_newton_model, np.array([0.0, H]), parameters=params)
    assert result["time"][-1] == pytest.approx(
        ref.attrs["last_successful_time"], rel=1e-12
    )


def test_null_component_is_answered_with_error(slaves) -> None:
    fmu = slaves.new(initialize=False)
    assert status(fmu.fmi2DoStep, None, 0.0, H, 1) == ERROR
    assert status(fmu.fmi2EnterInitializationMode, None) == ERROR
    assert status(fmu.fmi2Reset, None) == ERROR
    fmu.fmi2FreeInstance(None)  # a no-op, not a crash


def test_a_state_of_another_model_is_refused(slaves, weak_slaves) -> None:
    other = weak_slaves.new()
    blob = other.serializeFMUstate(other.getFMUstate())
    fmu = slaves.new()
    assert status(fmu.deSerializeFMUstate, blob) == ERROR
    assert any("not an FMU state of this model" in m for m in slaves.errors())


def test_restoring_a_state_after_discard_lets_the_run_continue(
    weak_slaves, weak_newton_model: StepModel
) -> None:
    # The importer's way out of fmi2Discard: roll back, retry with a smaller max_step.
    params = {"cubic_stiffness": 1e7, "q0": 0.5}
    fmu = weak_slaves.new(start_values=params)
    fmu.setInteger([weak_slaves.vr["max_substep_halvings"]], [0])
    saved = fmu.getFMUstate()
    assert status(fmu.fmi2DoStep, fmu.component, 0.0, H, 1) == DISCARD
    fmu.setFMUstate(saved)
    assert fmu.getBooleanStatus(fmi2Terminated) is False
    fmu.setReal([weak_slaves.vr["max_step"]], [H / 128])
    fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=H)
    ref = simulate_in_process(
        weak_newton_model,
        np.array([0.0, H]),
        parameters=params,
        max_step=H / 128,
        max_substep_halvings=0,
    )
    assert ref.attrs["status"] == "ok"
    assert weak_slaves.get(fmu, ["position"])[0] == pytest.approx(
        float(ref["position"][-1]), rel=1e-12
    )
    fmu.freeFMUstate(saved)


def test_instances_in_parallel_threads_match_serial_runs(slaves) -> None:
    # ctypes releases the GIL during each fmi2 call, so the two threads really run the C
    # code at the same time: shared mutable state in the wrapper or the generated code
    # would show up as a difference from the serial runs.
    import threading

    def go(fmu, out: list[np.ndarray]) -> None:
        out.append(run(slaves, fmu, 0.0, 200))

    params = [{"stiffness": 10.0}, {"stiffness": 40.0, "q0": 0.2}]
    serial = [
        run(slaves, slaves.new(f"s{i}", start_values=p), 0.0, 200)
        for i, p in enumerate(params)
    ]
    results: list[list[np.ndarray]] = [[], []]
    threads = [
        threading.Thread(
            target=go, args=(slaves.new(f"t{i}", start_values=p), results[i])
        )
        for i, p in enumerate(params)
    ]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    for i in range(2):
        np.testing.assert_array_equal(results[i][0], serial[i])
