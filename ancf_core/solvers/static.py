"""Static equilibrium by Newton's method with adaptive load stepping.

Solves Q(q) = lambda F for lambda from 0 to 1; the load increment grows after easy steps
and is halved after a failed one.  When the increment falls below its minimum, the solve
stops with :class:`StaticSolveFailed` naming the load factor reached.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ancf_core.solvers.newton import NewtonOptions, solve_newton


class StaticSolveFailed(RuntimeError):
    """Newton did not converge at some load level; ``load_factor`` is the last converged."""

    def __init__(self, message: str, load_factor: float, q: NDArray[np.float64]):
        super().__init__(message)
        self.load_factor = load_factor
        self.q = q


@dataclass(frozen=True)
class StaticOptions:
    """Load stepping of the static solve.

    Parameters
    ----------
    initial_increment : float -- first load-factor increment, in (0, 1]
    min_increment : float -- give up below this increment
    max_increment : float
    newton : NewtonOptions
    """

    initial_increment: float = 0.25
    min_increment: float = 1e-4
    max_increment: float = 1.0
    newton: NewtonOptions = field(
        default_factory=lambda: NewtonOptions.static(max_iter=25)
    )

    def __post_init__(self) -> None:
        if not 0 < self.min_increment <= self.initial_increment <= 1:
            raise ValueError(
                "StaticOptions: need 0 < min_increment <= initial_increment <= 1, got "
                f"{self.min_increment!r}, {self.initial_increment!r}"
            )
        if not self.initial_increment <= self.max_increment <= 1:
            raise ValueError(f"StaticOptions: max_increment invalid: {self.max_increment!r}")


@dataclass(frozen=True)
class StaticResult:
    """Equilibrium configuration and solver statistics."""

    q: NDArray[np.float64]
    q_full: NDArray[np.float64]
    load_steps: int
    newton_iterations: int
    residual_norm: float
    wall_time: float
    load_factors: tuple[float, ...]


def solve_static(model, options: StaticOptions = StaticOptions(), q0=None) -> StaticResult:
    """Solve the static equilibrium of ``model`` under its full loads.

    Parameters
    ----------
    model : ancf_core.model.Model (anything with static_residual, static_tangent,
        initial_state, expand, F_const)
    options : StaticOptions
    q0 : (n,) ndarray, optional -- start (default: the reference configuration)

    Raises
    ------
    StaticSolveFailed -- when the load increment collapses; names the load factor.
    """
    t0 = time.perf_counter()
    q = model.initial_state()[0] if q0 is None else np.asarray(q0, dtype=float).copy()
    scale = float(np.linalg.norm(model.F_const)) or 1.0
    lam, dlam = 0.0, options.initial_increment
    steps = iters = 0
    history = []
    rn = 0.0
    while lam < 1.0:
        target = min(1.0, lam + dlam)
        res = solve_newton(
            lambda u, lf=target: model.static_residual(u, lf),
            lambda u, lf=target: model.static_tangent(u, lf),
            q, options.newton, scale=scale,
        )
        iters += res.iterations
        if res.converged:
            q, lam, rn = res.u, target, res.residual_norm
            steps += 1
            history.append(lam)
            if res.iterations <= 4:
                dlam = min(options.max_increment, 2 * dlam)
        else:
            dlam *= 0.5
            if dlam < options.min_increment:
                raise StaticSolveFailed(
                    f"static solve failed: Newton did not converge beyond load factor "
                    f"{lam:.6g} (trying {target:.6g}: {res.message})", lam, q)
    return StaticResult(q, model.expand(q, 0.0), steps, iters, rn,
                        time.perf_counter() - t0, tuple(history))
