"""A DC motor as a co-simulation slave: voltage in, speed out, load torque in.

The motor's physics (`DCMotor`, the Python slave `MotorState`, the generator
`motor_generator`) lives in `ancf_core.model.dc_motor` and is re-exported here; this
module owns its `StepModel` (`motor_step_model`), which becomes an FMU by the same
route as every scene (``ancf fmu build dc_motor``), for the co-simulation example
(`fmu.cosim`):

    L di/dt = V - R i - k omega,      J domega/dt = k i - b omega - T_load,

armature inductance L, resistance R, torque (= back-emf) constant k, rotor inertia J,
viscous friction b. Over a communication step with V and T_load held constant the linear
ODE is integrated exactly (matrix exponential of the augmented system), so the motor
adds no time-discretization error of its own; the coupling error is that of the
zero-order-held load torque. The FMU's step is the same exponential as a Taylor
polynomial of degree 12 (Horner), exact to round-off while h ||A||_inf <= 1/2 (remainder
below 0.5^13 / 13! ~ 2e-14); a larger substep reports res_norm > 0 and the FMU halves
it. Steady state at constant load T (b = 0): omega = (V - R T / k) / k, the no-load
speed V / k minus the load drop R T / k^2. It does not know the chain.

References
----------
K. Ogata, Modern Control Engineering, 5th ed., sec. 3-4
(armature-controlled DC motor).
"""

from __future__ import annotations

import math

import casadi as ca

from ancf_core.model.dc_motor import DCMotor, MotorState, motor_generator
from fmu.step_model import Quantity, StepModel

__all__ = ["DCMotor", "MotorState", "motor_step_model", "MOTOR_TAYLOR_DEGREE"]

# Degree of the Taylor polynomial of exp(A h) in the motor FMU's step.
MOTOR_TAYLOR_DEGREE = 12


def motor_step_model(
    motor: DCMotor | None = None, *, max_step: float = 1e-3
) -> StepModel:
    """Build the DC motor as a `StepModel`: the motor FMU of the co-simulation example.

    Inputs ``voltage`` [V] and ``load_torque`` [N.m] (held over a step), outputs
    ``speed`` [rad/s] and ``current`` [A], tunable parameters ``resistance`` [ohm],
    ``inductance`` [H], ``torque_constant`` [N.m/A], ``inertia`` [kg.m2], ``friction``
    [N.m.s/rad] with the given motor's values as start values, fixed ``current0``,
    ``speed0``. The state x = (i, omega) is advanced by exp(A h) (the
    `DCMotor.transition` of the Python slave) as a Taylor polynomial of degree
    `MOTOR_TAYLOR_DEGREE`;
    res_norm = max(0, h ||A||_inf - 1/2), so that the FMU halves a substep too long for
    the polynomial.

    Parameters
    ----------
    motor : DCMotor, optional
        Start values of the parameters (default: R = 1 ohm, L = 0.01 H, k = 0.5 N.m/A,
        J = 0.05 kg.m2, b = 0, the example's motor).
    max_step : float
        Default FMU parameter max_step [s]; 1 ms keeps h ||A|| = 0.1 for that motor.

    Returns
    -------
    StepModel

    Raises
    ------
    ValueError
        If motor is not a DCMotor or max_step is not finite and > 0.

    Examples
    --------
    >>> sm = motor_step_model()
    >>> [q.name for q in sm.inputs], [q.name for q in sm.outputs]
    (['voltage', 'load_torque'], ['speed', 'current'])
    """
    motor = DCMotor(1.0, 0.01, 0.5, 0.05) if motor is None else motor
    if not isinstance(motor, DCMotor):
        raise ValueError(f"motor must be a DCMotor, got {type(motor).__name__}")
    if not (
        isinstance(max_step, int | float) and math.isfinite(max_step) and max_step > 0
    ):
        raise ValueError(f"max_step={max_step!r} must be finite and > 0")
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u", 2), ca.SX.sym("p", 7)
    t, h = ca.SX.sym("t"), ca.SX.sym("h")
    A = motor_generator(p)
    z = ca.vertcat(x, u)
    # Horner: exp(A h) z = z + A h (z + A h / 2 (z + ... (z + A h / N z)))
    y = z
    for j in range(MOTOR_TAYLOR_DEGREE, 0, -1):
        y = z + (h / j) * ca.mtimes(A, y)
    norm_A = ca.mmax(ca.sum2(ca.fabs(A)))  # infinity norm
    res_norm = ca.fmax(0.0, h * norm_A - 0.5)
    x_next = y[:2]

    def outputs(xs: ca.SX) -> ca.SX:
        return ca.vertcat(xs[1], xs[0])  # speed, current

    positive = {"min": 1e-300}
    return StepModel(
        name="dc_motor",
        init_fn=ca.Function("init", [u, p, t], [p[5:7]], ["u", "p", "t"], ["x0"]),
        step_fn=ca.Function(
            "step",
            [x, u, p, t, h],
            [x_next, outputs(x_next), res_norm],
            ["x", "u", "p", "t", "h"],
            ["x_next", "y", "res_norm"],
        ),
        output_fn=ca.Function(
            "output", [x, u, p, t], [outputs(x)], ["x", "u", "p", "t"], ["y"]
        ),
        inputs=(
            Quantity("voltage", "V", "armature voltage", 0.0),
            Quantity("load_torque", "N.m", "load torque on the rotor", 0.0),
        ),
        parameters=(
            Quantity(
                "resistance", "ohm", "armature resistance", motor.resistance, **positive
            ),
            Quantity(
                "inductance", "H", "armature inductance", motor.inductance, **positive
            ),
            Quantity(
                "torque_constant",
                "N.m/A",
                "torque constant = back-emf constant",
                motor.torque_constant,
                **positive,
            ),
            Quantity("inertia", "kg.m2", "rotor inertia", motor.inertia, **positive),
            Quantity(
                "friction", "N.m.s/rad", "viscous friction", motor.friction, min=0.0
            ),
            Quantity("current0", "A", "initial current", 0.0, tunable=False),
            Quantity("speed0", "rad/s", "initial speed", 0.0, tunable=False),
        ),
        outputs=(
            Quantity("speed", "rad/s", "rotor speed"),
            Quantity("current", "A", "armature current"),
        ),
        max_step=max_step,
        # res_norm is 0 exactly when the substep is short enough (no Newton here)
        newton_tolerance=1e-300,
        description="Armature-controlled DC motor (exact linear step)",
        stop_time=20.0,
        communication_step=1e-2,
    )
