"""FMU results against independent references.

References: the in-process CasADi evaluation of the same step Functions
(`fmu.reference.simulate_in_process`, which mirrors the wrapper's substep logic) and,
for the
linear oscillator (cubic_stiffness = 0), the exact solution under piecewise-constant
forcing,
z(t + H) = e^{AH} z(t) + int_0^H e^{As} ds B F, from scipy's matrix exponential.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from fmu.check import check_fmu, simulate_fmu_driven
from fmu.reference import simulate_in_process
from fmu.step_model import StepModel

H = 0.01  # communication step [s]
TIMES = np.arange(201) * H  # fmpy's own grid: start + k * output_interval
FORCE = (0.5 * np.sin(2 * np.pi * 1.3 * TIMES) + 0.2)[
    :, None
]  # [N], jumps at every point


def exact_zoh_position(
    times: np.ndarray,
    force: np.ndarray,
    m: float,
    c: float,
    k: float,
    q0: float,
    v0: float,
) -> np.ndarray:
    """Exact q(t_k) of m q'' + c q' + k q = F with F = force[k] on [t_k, t_k+1]."""
    A = np.array([[0.0, 1.0], [-k / m, -c / m]])
    aug = np.zeros((3, 3))
    aug[:2, :2], aug[:2, 2] = A, [0.0, 1.0 / m]
    z, q = np.array([q0, v0]), [q0]
    for j in range(times.size - 1):
        E = scipy.linalg.expm(aug * (times[j + 1] - times[j]))
        z = E[:2, :2] @ z + E[:2, 2] * force[j, 0]
        q.append(z[0])
    return np.array(q)


def _linear_reference(model: StepModel) -> np.ndarray:
    p = {q.name: q.start for q in model.parameters}
    assert p["cubic_stiffness"] == 0.0
    return exact_zoh_position(
        TIMES, FORCE, p["mass"], p["damping"], p["stiffness"], p["q0"], p["v0"]
    )


def test_fmpy_matches_in_process_run_of_the_same_step(
    oscillator_fmu: Path, oscillator_model: StepModel
) -> None:
    params = {"cubic_stiffness": 50.0, "damping": 0.3}  # nonlinear (Duffing) case
    result, _ = simulate_fmu_driven(oscillator_fmu, TIMES, FORCE, parameters=params)
    ref = simulate_in_process(oscillator_model, TIMES, FORCE, parameters=params)
    assert ref.attrs["status"] == "ok"
    np.testing.assert_array_equal(result["time"], TIMES)
    for q in oscillator_model.outputs:
        y, y_ref = result[q.name], ref[q.name].values
        # Same algorithm, same substeps, generated C versus CasADi's VM: round-off only.
        assert np.max(np.abs(y - y_ref)) <= 1e-8 * np.max(np.abs(y_ref)), q.name


def test_fmu_converges_to_the_closed_form_at_second_order(
    oscillator_fmu: Path, oscillator_model: StepModel
) -> None:
    n = 101  # 1 s: two periods of the oscillator
    q_exact = _linear_reference(oscillator_model)[:n]
    steps = [H / 2, H / 4, H / 8, H / 16]
    errors = []
    for h in steps:
        result, _ = simulate_fmu_driven(
            oscillator_fmu, TIMES[:n], FORCE[:n], parameters={"max_step": h}
        )
        errors.append(np.max(np.abs(result["position"] - q_exact)))
    slope = np.polyfit(np.log(steps), np.log(errors), 1)[0]
    # Generalized-alpha is second order (Chung & Hulbert 1993) when the accelerations
    # are
    # consistent after each input jump (reinit); the fit over 4 halvings lands within
    # 0.1.
    assert 1.9 <= slope <= 2.1, (slope, errors)
    # Error constant: measured about 3 m s-2 (|q| <= 0.1 m, omega = 2 pi rad/s); bound
    # 4.
    assert errors[-1] <= 4.0 * steps[-1] ** 2, errors


def test_without_reinit_the_zero_order_hold_costs_an_order(
    oscillator_model: StepModel,
) -> None:
    # FMI_NOTES: input jumps at every communication point cost a second-order method its
    # order unless the accelerations are made consistent again. The in-process twin of
    # the
    # wrapper shows both sides (the FMU's own order is tested above); 0.5 s keeps it
    # fast.
    n = 51
    q_exact = _linear_reference(oscillator_model)[:n]
    no_reinit = dataclasses.replace(oscillator_model, reinit_fn=None)
    steps = [H / 2, H / 4, H / 8, H / 16]
    slopes = []
    for model in (oscillator_model, no_reinit):
        errors = [
            np.max(
                np.abs(
                    simulate_in_process(model, TIMES[:n], FORCE[:n], max_step=h)[
                        "position"
                    ].values
                    - q_exact
                )
            )
            for h in steps
        ]
        slopes.append(np.polyfit(np.log(steps), np.log(errors), 1)[0])
    assert 1.9 <= slopes[0] <= 2.1 and 0.9 <= slopes[1] <= 1.1, slopes


def test_variable_communication_steps_and_max_step(
    slaves, oscillator_model: StepModel
) -> None:
    # Irregular grid: 0.0105 s with max_step 2.5e-3 needs ceil(4.2) = 5 substeps, 0.004
    # s
    # needs 2, 0.0025 s exactly 1; the in-process twin takes the same ones.
    grid = np.cumsum([0.0, 0.0105, 0.004, 0.01, 0.0025, 0.02, 0.0001])
    force = np.linspace(-1.0, 1.0, grid.size)[:, None]
    fmu = slaves.new(start_values={"max_step": 2.5e-3, "force": float(force[0, 0])})
    positions = [slaves.get(fmu, ["position"])[0]]
    for j in range(grid.size - 1):
        fmu.setReal([slaves.vr["force"]], [float(force[j, 0])])
        fmu.doStep(
            currentCommunicationPoint=float(grid[j]),
            communicationStepSize=float(grid[j + 1] - grid[j]),
        )
        positions.append(slaves.get(fmu, ["position"])[0])
    ref = simulate_in_process(oscillator_model, grid, force, max_step=2.5e-3)
    np.testing.assert_allclose(
        positions, ref["position"].values, rtol=1e-12, atol=1e-15
    )
    coarse = simulate_in_process(oscillator_model, grid, force, max_step=0.02)
    assert (
        np.max(np.abs(coarse["position"].values - ref["position"].values)) > 1e-8
    )  # max_step matters


def test_libcosimpy_gives_the_same_results(
    oscillator_fmu: Path, oscillator_model: StepModel
) -> None:
    libcosimpy = pytest.importorskip("libcosimpy")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    assert libcosimpy is not None
    log_output_level(CosimLogLevel.ERROR)
    import fmpy

    vr = {
        v.name: v.valueReference
        for v in fmpy.read_model_description(str(oscillator_fmu)).modelVariables
    }
    execution = CosimExecution.from_step_size(10_000_000)  # integer nanoseconds: 0.01 s
    index = execution.add_local_slave(
        CosimLocalSlave(fmu_path=str(oscillator_fmu), instance_name="osc")
    )
    manipulator = CosimManipulator.create_override()
    observer = CosimObserver.create_last_value()
    execution.add_manipulator(manipulator)
    execution.add_observer(observer)
    assert execution.real_initial_value(index, vr["stiffness"], 30.0)
    assert execution.real_initial_value(index, vr["force"], float(FORCE[0, 0]))
    outputs = [vr[q.name] for q in oscillator_model.outputs]
    rows = []
    n = 100
    for j in range(n):
        manipulator.slave_real_values(index, [vr["force"]], [float(FORCE[j, 0])])
        assert execution.step()
        rows.append(observer.last_real_values(index, outputs))
    ref = simulate_in_process(
        oscillator_model, TIMES[: n + 1], FORCE[: n + 1], parameters={"stiffness": 30.0}
    )
    for i, q in enumerate(oscillator_model.outputs):
        y_ref = ref[q.name].values[1:]
        y = np.array([r[i] for r in rows])
        # libcosim's clock is integer ns (0.01 s -> 1e7 ns * 1e-9): time round-off only.
        assert np.max(np.abs(y - y_ref)) <= 1e-12 * np.max(np.abs(y_ref)), q.name


def test_check_fmu_reports_no_problem_against_the_step_model(
    oscillator_fmu: Path, oscillator_model: StepModel
) -> None:
    report = check_fmu(oscillator_fmu, oscillator_model, stop_time=1.0, step=H)
    assert report["problems"] == []
    assert report["verdict"] == "ok" and report["final_time"] == pytest.approx(
        1.0, rel=1e-12
    )
    assert report["max_relative_difference"] <= 1e-8


def test_check_fmu_sees_a_wrong_reference(
    oscillator_fmu: Path, oscillator_model: StepModel
) -> None:
    stiffer = dataclasses.replace(
        oscillator_model,
        parameters=tuple(
            dataclasses.replace(q, start=45.0) if q.name == "stiffness" else q
            for q in oscillator_model.parameters
        ),
    )
    report = check_fmu(oscillator_fmu, stiffer, stop_time=1.0, step=H)
    assert report["max_relative_difference"] > 1e-3


def test_a_model_without_inputs_and_parameters(tmp_path: Path) -> None:
    # x' = -x with the implicit midpoint rule: x_{n+1} = x_n (1 - h/2) / (1 + h/2)
    # = x_n e^{-h} (1 - h^3/12 + O(h^4)), so x(t) = e^{-t} (1 - t h^2 / 12 + O(h^3)).
    import casadi as ca
    import fmpy
    import fmpy.validation

    from fmu.package import build_fmu
    from fmu.step_model import Quantity

    x, u, p = ca.SX.sym("x"), ca.SX.sym("u", 0), ca.SX.sym("p", 0)
    t, h = ca.SX.sym("t"), ca.SX.sym("h")
    x_next = x * (1 - h / 2) / (1 + h / 2)
    decay = StepModel(
        name="decay",
        init_fn=ca.Function("init", [u, p, t], [1.0 + 0 * t]),
        step_fn=ca.Function("step", [x, u, p, t, h], [x_next, x_next, 0 * h]),
        output_fn=ca.Function("output", [x, u, p, t], [x]),
        inputs=(),
        parameters=(),
        outputs=(Quantity("x", "1"),),
        max_step=0.01,
        newton_tolerance=1e-12,
    )
    path = build_fmu(decay, tmp_path / "decay.fmu")
    assert fmpy.validation.validate_fmu(str(path)) == []
    result = fmpy.simulate_fmu(str(path), stop_time=1.0, output_interval=0.1)
    t_out = result["time"]
    predicted_error = -np.exp(-t_out) * t_out * 0.01**2 / 12
    # O(h^3) = 1e-6 relative to the h^2 term: 1 % is far above it.
    np.testing.assert_allclose(
        result["x"] - np.exp(-t_out), predicted_error, rtol=1e-2, atol=1e-15
    )


@pytest.mark.parametrize(("floor", "accepted"), [(1e-5, True), (1e-7, False)])
def test_a_residual_at_its_round_off_floor_is_accepted(
    tmp_path: Path, floor: float, accepted: bool
) -> None:
    # A step whose res_norm (1e-6) exceeds newton_tolerance (1e-9) is accepted iff it
    # is at or below the step's res_floor (here a parameter): C wrapper and reference
    # agree.
    import casadi as ca
    import fmpy

    from fmu.package import build_fmu
    from fmu.step_model import Quantity

    x, u, p = ca.SX.sym("x"), ca.SX.sym("u", 0), ca.SX.sym("p", 1)
    t, h = ca.SX.sym("t"), ca.SX.sym("h")
    x_next = x * (1 - h / 2) / (1 + h / 2)
    model = StepModel(
        name="floored",
        init_fn=ca.Function("init", [u, p, t], [1.0 + 0 * t]),
        step_fn=ca.Function(
            "step", [x, u, p, t, h], [x_next, x_next, 1e-6 + 0 * h, p[0]]
        ),
        output_fn=ca.Function("output", [x, u, p, t], [x]),
        inputs=(),
        parameters=(Quantity("floor", "1", start=floor),),
        outputs=(Quantity("x", "1"),),
        max_step=0.01,
        newton_tolerance=1e-9,
        max_substep_halvings=2,
    )
    ref = simulate_in_process(model, np.linspace(0.0, 0.1, 11))
    assert (ref.attrs["status"] == "ok") is accepted
    path = build_fmu(model, tmp_path / "floored.fmu")
    result = fmpy.simulate_fmu(str(path), stop_time=0.1, output_interval=0.01)
    if accepted:
        # implicit midpoint x_n = ((1 - h/2) / (1 + h/2))^n exactly as in the reference
        np.testing.assert_allclose(result["x"], ref["x"].values, rtol=1e-15, atol=0.0)
    else:
        assert ref.attrs["last_successful_time"] == 0.0
        assert result["time"][-1] <= 1e-12  # fmpy stops at LastSuccessfulTime = 0
