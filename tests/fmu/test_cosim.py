"""Co-simulation of shaft-driven FMUs with a DC motor (fmu.cosim, fmu.motor).

References: the motor's exact step against the closed-form steady state omega = (V - R T
/ k) / k (Ogata, sec. 3-4); the motor FMU (Taylor polynomial of the same exponential)
against the Python motor; three masters (Python motor + fmpy, both FMUs under fmpy, both
FMUs connected in libcosim) against each other: the same Jacobi coupling of the same C,
so round-off apart; a spring-damper load's closed-form coupled steady state omega = V k
/ (k^2 + R c) (Jacobi coupling has the coupled fixed point); in the chain run, the
motor's equations averaged over a window (the mean speed equals the steady state of the
mean chain torque up to the window's boundary terms R J d(omega) / k^2 and L d(i) / k)
and the energy balance V i = R i^2 + d(J omega^2 / 2)/dt + T omega. Building chain FMUs
takes 20 s (2 elements) to a minute (4), hence slow.
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from fmu.cosim import cosimulate_motor_drive, cosimulate_motor_fmu_drive
from fmu.motor import DCMotor, MotorState, motor_step_model
from fmu.package import build_fmu
from fmu.step_model import Quantity, StepModel

MOTOR = DCMotor(resistance=1.0, inductance=0.01, torque_constant=0.5, inertia=0.05)
VOLTAGE = 2.35  # [V]: no-load speed 4.7 rad/s


def test_motor_step_reaches_the_closed_form_steady_state() -> None:
    state = MotorState(MOTOR)
    for _ in range(200):  # 20 s >> mechanical time constant J R / k^2 = 0.2 s
        state.step(0.1, VOLTAGE, 0.1)
    # exact exponential step: only round-off of expm remains
    assert state.speed == pytest.approx((VOLTAGE - 1.0 * 0.1 / 0.5) / 0.5, rel=1e-12)
    assert state.current == pytest.approx(0.1 / 0.5, rel=1e-12)  # k i = T


def test_motor_rejects_bad_parameters() -> None:
    with pytest.raises(ValueError, match="inertia"):
        DCMotor(1.0, 0.01, 0.5, 0.0)


@pytest.mark.slow
def test_motor_spins_the_chain_up_to_its_loaded_steady_speed(tmp_path: Path) -> None:
    from fmu.package import build_fmu
    from fmu.scenes import step_model_for_scene

    path = build_fmu(
        step_model_for_scene("helicoseir", {"n_elements": 4}),
        tmp_path / "helicoseir.fmu",
    )
    h = 1e-2
    ds = cosimulate_motor_drive(path, MOTOR, voltage=VOLTAGE, stop_time=3.0, step=h)
    assert ds.attrs["status"] == "ok"
    w, i, T = (ds[k].values for k in ("speed", "current", "load_torque"))
    assert w[0] == 0.0 and np.all(np.isfinite(w))
    # window [2 s, 3 s]: past the motor's 0.2 s time constant
    win = slice(200, 301)
    T_mean = float(np.mean(T[win]))
    w_ss = MOTOR.steady_speed(VOLTAGE, T_mean)
    # the chain torques the shaft (it swings out), so the speed drops below no-load
    assert T_mean > 0 and w_ss < VOLTAGE / MOTOR.torque_constant
    # boundary terms of the averaged motor equations: R J |dw| / k^2 + L |di| / k
    # over the 1 s window, plus the mean's quadrature error
    bound = (
        MOTOR.resistance * MOTOR.inertia * abs(w[300] - w[200]) / 0.25
        + MOTOR.inductance * abs(i[300] - i[200]) / 0.5
        + 1e-3
    )
    assert abs(float(np.mean(w[win])) - w_ss) < bound
    # energy: electrical = copper loss + rotor kinetic + work on the chain, up to the
    # one-step lag of the held torque and trapezoidal quadrature (measured ~2 %)
    balance = (
        ds["electrical_energy"]
        - ds["copper_loss"]
        - ds["rotor_energy"]
        - ds["chain_work"]
    ).values
    assert np.max(np.abs(balance)) < 0.05 * float(ds["electrical_energy"][-1])


DAMPING = 0.2  # [N m s/rad] of the toy load
STIFFNESS = 0.05  # [N m/rad]: the load's torsional spring to ground


def shaft_load_model() -> StepModel:
    """A torsional spring-damper on the shaft: T = c omega + k_s theta."""
    x, u, p = ca.SX.sym("x", 1), ca.SX.sym("u", 1), ca.SX.sym("p", 2)
    t, h = ca.SX.sym("t"), ca.SX.sym("h")
    c, k_s = p[0], p[1]
    theta1 = x[0] + h * u[0]  # exact for the held speed

    def torque(theta: ca.SX) -> ca.SX:
        return c * u[0] + k_s * theta

    return StepModel(
        name="shaft_load",
        init_fn=ca.Function("init", [u, p, t], [ca.DM([0.0])]),
        step_fn=ca.Function("step", [x, u, p, t, h], [theta1, torque(theta1), 0 * h]),
        output_fn=ca.Function("output", [x, u, p, t], [torque(x[0])]),
        inputs=(Quantity("shaft_speed", "rad/s", start=0.0),),
        parameters=(
            Quantity("damping", "N.m.s/rad", start=DAMPING, min=0.0),
            Quantity("stiffness", "N.m/rad", start=0.0, min=0.0),
        ),
        outputs=(Quantity("shaft_torque", "N.m"),),
        max_step=1e-2,
        newton_tolerance=1.0,  # explicit: res_norm is 0
        stop_time=10.0,
    )


@pytest.fixture(scope="module")
def drive_fmus(
    tmp_path_factory: pytest.TempPathFactory,
) -> dict[int, tuple[Path, Path]]:
    d = tmp_path_factory.mktemp("drive")
    return {
        v: (
            build_fmu(shaft_load_model(), d / f"load{v}.fmu", fmi_version=v),
            build_fmu(motor_step_model(MOTOR), d / f"motor{v}.fmu", fmi_version=v),
        )
        for v in (2, 3)
    }


def test_motor_fmu_matches_the_python_motor(drive_fmus) -> None:
    from fmu.check import simulate_fmu_driven

    times = np.arange(301) * 1e-2
    load = 0.1 * np.sin(3 * times)
    inputs = np.column_stack([np.full(times.size, VOLTAGE), load])
    state, speed = MotorState(MOTOR), [0.0]
    for k in range(times.size - 1):
        state.step(1e-2, VOLTAGE, load[k])
        speed.append(state.speed)
    for version in (2, 3):
        result, _ = simulate_fmu_driven(drive_fmus[version][1], times, inputs)
        # the exponential as expm (Python) and as a degree-12 Taylor polynomial over
        # ten 1 ms substeps (FMU): round-off of 4 rad/s, 3000 substeps
        np.testing.assert_allclose(result["speed"], speed, rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    ("master", "version"),
    [("fmpy", 2), ("fmpy", 3), ("libcosim", 2)],
    ids=["fmpy-fmi2", "fmpy-fmi3", "libcosim-fmi2"],
)
def test_masters_agree_and_reach_the_coupled_steady_state(
    drive_fmus, master: str, version: int
) -> None:
    if master == "libcosim":
        pytest.importorskip("libcosimpy")
    load, motor_fmu = drive_fmus[version]
    h, t_end = 1e-2, 4.0
    python = cosimulate_motor_drive(
        drive_fmus[2][0], MOTOR, voltage=VOLTAGE, stop_time=t_end, step=h
    )
    ds = cosimulate_motor_fmu_drive(
        load, motor_fmu, MOTOR, voltage=VOLTAGE, stop_time=t_end, step=h, master=master
    )
    assert ds.attrs["status"] == python.attrs["status"] == "ok"
    for name in ("speed", "current", "load_torque", "chain_work"):
        # the same coupling of the same arithmetic: round-off only (values O(1))
        np.testing.assert_allclose(
            ds[name].values, python[name].values, rtol=0, atol=1e-12, err_msg=name
        )
    # the coupled fixed point omega = V k / (k^2 + R c): 4 s = 10 time constants
    # J R / (k^2 + R c) = 0.11 s, so the transient is below 1e-15 relative; Jacobi
    # coupling with zero-order hold keeps the fixed point, its lag only the transient
    k, R = MOTOR.torque_constant, MOTOR.resistance
    w_ss = VOLTAGE * k / (k**2 + R * DAMPING)
    assert ds["speed"].values[-1] == pytest.approx(w_ss, rel=1e-9)


def test_libcosim_master_refuses_fmi3_and_bad_arguments(drive_fmus) -> None:
    load3, motor3 = drive_fmus[3]
    with pytest.raises(ValueError, match="loads FMI 2.0 only"):
        cosimulate_motor_fmu_drive(
            load3,
            motor3,
            MOTOR,
            voltage=1.0,
            stop_time=0.1,
            step=1e-2,
            master="libcosim",
        )
    load2, motor2 = drive_fmus[2]
    with pytest.raises(ValueError, match="master='ssp' is not one of"):
        cosimulate_motor_fmu_drive(
            load2, motor2, MOTOR, voltage=1.0, stop_time=0.1, step=1e-2, master="ssp"
        )
    with pytest.raises(ValueError, match="whole number of nanoseconds"):
        cosimulate_motor_fmu_drive(
            load2,
            motor2,
            MOTOR,
            voltage=1.0,
            stop_time=1e-9,
            step=1e-10,
            master="libcosim",
        )


@pytest.mark.slow
def test_three_masters_agree_on_the_chain(tmp_path: Path) -> None:
    # the example of reports/fmu_cosim.py with a 2-element chain (build about 25 s)
    pytest.importorskip("libcosimpy")
    from fmu.scenes import step_model_for_scene

    chain = build_fmu(
        step_model_for_scene("helicoseir", {"n_elements": 2}), tmp_path / "chain.fmu"
    )
    motor_fmu = build_fmu(motor_step_model(MOTOR), tmp_path / "motor.fmu")
    kw = dict(voltage=VOLTAGE, stop_time=2.0, step=1e-2)
    python = cosimulate_motor_drive(chain, MOTOR, **kw)
    for master in ("fmpy", "libcosim"):
        ds = cosimulate_motor_fmu_drive(chain, motor_fmu, MOTOR, master=master, **kw)
        assert ds.attrs["status"] == "ok"
        for name in ("speed", "load_torque", "fmu_free_end_radius"):
            # round-off of the same coupling; measured 5e-15 on speed
            scale = float(np.max(np.abs(python[name].values)))
            diff = float(np.max(np.abs(ds[name].values - python[name].values)))
            assert diff <= 1e-12 * scale, (master, name, diff)
