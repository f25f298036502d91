"""The armature-controlled DC motor: its parameters, its linear ODE, its exact step.

    L di/dt = V - R i - k omega,      J domega/dt = k i - b omega - T_load,

armature inductance L, resistance R, torque (= back-emf) constant k, rotor inertia J,
viscous friction b. Over a step with V and T_load held constant the linear ODE is
integrated exactly (matrix exponential of the augmented system [i, omega, V, T]).
Steady state at constant load T (b = 0): omega = (V - R T / k) / k, the no-load speed
V / k minus the load drop R T / k^2.  This module owns the motor's physics; its FMU
(a Taylor polynomial of the same exponential) is built by `fmu.motor`, the
co-simulation that couples it to a chain by `fmu.cosim`.

References
----------
K. Ogata, Modern Control Engineering, 5th ed., sec. 3-4 (armature-controlled DC motor).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.linalg
from numpy.typing import NDArray

__all__ = ["DCMotor", "MotorState", "motor_generator"]


@dataclass(frozen=True)
class DCMotor:
    """Armature-controlled DC motor parameters.

    Parameters
    ----------
    resistance : float -- armature resistance R [ohm], > 0
    inductance : float -- armature inductance L [H], > 0
    torque_constant : float -- k [N m / A] = back-emf constant [V s / rad], > 0
    inertia : float -- rotor inertia J [kg m2], > 0
    friction : float -- viscous friction b [N m s / rad], >= 0

    Examples
    --------
    >>> m = DCMotor(1.0, 0.01, 0.5, 0.05)
    >>> round(m.steady_speed(2.35, 0.0), 12), round(m.steady_speed(2.35, 0.1), 12)
    (4.7, 4.3)
    """

    resistance: float
    inductance: float
    torque_constant: float
    inertia: float
    friction: float = 0.0

    def __post_init__(self) -> None:
        for name in ("resistance", "inductance", "torque_constant", "inertia"):
            value = getattr(self, name)
            if not (
                isinstance(value, int | float) and math.isfinite(value) and value > 0
            ):
                raise ValueError(f"DCMotor {name}={value!r} must be finite and > 0")
        if not (math.isfinite(self.friction) and self.friction >= 0):
            raise ValueError(f"DCMotor friction={self.friction!r} must be >= 0")

    def steady_speed(self, voltage: float, load_torque: float) -> float:
        """Return the steady speed at constant voltage [V] and load [N m], in rad/s."""
        R, k, b = self.resistance, self.torque_constant, self.friction
        # 0 = V - R i - k w, 0 = k i - b w - T  ->  w (k + R b / k) = V - R T / k
        return (voltage - R * load_torque / k) / (k + R * b / k)

    def transition(self, h: float) -> NDArray[np.float64]:
        """Return the exact one-step map of [i, omega, V, T] over h [s] (4x4)."""
        A = np.array(ca.DM(motor_generator(ca.DM(self.parameters()))))
        return scipy.linalg.expm(A * h)

    def parameters(self) -> tuple[float, float, float, float, float]:
        """Return (R [ohm], L [H], k [N m A-1], J [kg m2], b [N m s rad-1])."""
        return (
            self.resistance,
            self.inductance,
            self.torque_constant,
            self.inertia,
            self.friction,
        )


@dataclass
class MotorState:
    """Current i [A] and speed omega [rad/s] of a motor; ``step`` advances them."""

    motor: DCMotor
    current: float = 0.0
    speed: float = 0.0

    def step(self, h: float, voltage: float, load_torque: float) -> None:
        """Advance by h [s] at constant voltage [V] and load torque [N m]."""
        Phi = self.motor.transition(h)
        y = Phi @ np.array([self.current, self.speed, voltage, load_torque])
        self.current, self.speed = float(y[0]), float(y[1])


def motor_generator(p):
    """Return the 4x4 generator A of d/dt [i, omega, V, T] = A [i, omega, V, T].

    ``p`` = (R, L, k, J, b) as a CasADi SX (the FMU's symbolic parameters) or DM (the
    Python slave's numbers): the motor's one statement of its equations.
    """
    R, L, k, J, b = (p[i] for i in range(5))
    zero = 0 * p[0]
    return ca.vertcat(
        ca.horzcat(-R / L, -k / L, 1.0 / L, zero),
        ca.horzcat(k / J, -b / J, zero, -1.0 / J),
        ca.repmat(0 * p[0], 2, 4),
    )
