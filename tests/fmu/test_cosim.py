"""Co-simulation of the helicoseir FMU with a DC motor (fmu.cosim, fmu.motor).

References: the motor's exact step against the closed-form steady state
omega = (V - R T / k) / k (Ogata, sec. 3-4); in the coupled run, the motor's equations
averaged over a window (the mean speed equals the steady state of the mean chain torque
up to the window's boundary terms R J d(omega) / k^2 and L d(i) / k) and the energy
balance V i = R i^2 + d(J omega^2 / 2)/dt + T omega. Building the chain FMU takes about
a minute, hence slow.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fmu.cosim import cosimulate_motor_drive
from fmu.motor import DCMotor, MotorState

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
