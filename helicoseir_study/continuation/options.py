"""Options of the continuation engine: frozen dataclasses validated on construction.

Owns the numbers that steer the step-size control; not the algorithms themselves
(`natural.py`, `arclength.py`). The corrector's Newton options are the package's one
`NewtonOptions` (`ancf_core.solvers.newton`, re-exported here): the corrector reads
``max_iterations``, ``residual_atol`` (its test ||F||_inf <= residual_atol) and
``divergence_factor``; `NewtonOptions.continuation(tol, max_iter, divergence_factor)`
builds them with the corrector's defaults (1e-10, 10, 1e6).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ancf_core.solvers.newton import NewtonOptions

__all__ = ["ContinuationOptions", "NewtonOptions"]


def _check(name: str, value: float, ok: bool, allowed: str) -> None:
    if not ok:
        raise ValueError(f"{name}={value!r} is invalid; allowed: {allowed}")


@dataclass(frozen=True)
class ContinuationOptions:
    """Step-size control, bounds and detection settings.

    Parameters
    ----------
    ds, ds_min, ds_max : float
        Initial, smallest and largest step: arclength in the metric
        inner(du, du) + param_weight dparam^2 for `PseudoArclength`, parameter increment
        for `Natural`. A branch ends with status ``step_size_collapsed`` below `ds_min`.
    max_steps : int
        Continuation steps after the start point.
    param_min, param_max : float
        The branch ends (status ``completed``) where it leaves [param_min, param_max].
    direction : {1, -1}
        Initial sense of the parameter when no start tangent is given.
    grow_factor, shrink_factor : float
        ds is multiplied by `grow_factor` after a step that took at most
        `easy_iterations` Newton iterations, by `shrink_factor` after a failed
        correction.
    easy_iterations : int
    max_tangent_angle : float
        A step whose tangent turns by more than this [rad] is retried with a smaller
        step (guards against jumping between branches); accepted anyway at ``ds_min``.
    detect_folds, detect_branch_points, detect_stability_changes : bool
    locate_tol : float
        Special points are located to this arclength (or parameter, for `Natural`)
        interval.
    u_norm_max : float
        The branch ends (status ``u_norm_bound``) when sqrt(inner(u, u)) exceeds it.
    newton : NewtonOptions
        The corrector's Newton; default ``NewtonOptions.continuation()``. Its
        ``residual_atol`` must be > 0 (the corrector has no relative residual test).
    """

    ds: float = 1e-2
    ds_min: float = 1e-8
    ds_max: float = 1e-1
    max_steps: int = 1000
    param_min: float = -math.inf
    param_max: float = math.inf
    direction: int = 1
    grow_factor: float = 1.5
    shrink_factor: float = 0.5
    easy_iterations: int = 3
    max_tangent_angle: float = 0.5
    detect_folds: bool = True
    detect_branch_points: bool = True
    detect_stability_changes: bool = True
    locate_tol: float = 1e-10
    u_norm_max: float = math.inf
    newton: NewtonOptions = field(default_factory=NewtonOptions.continuation)

    def __post_init__(self) -> None:
        _check("ds_min", self.ds_min, self.ds_min > 0, "ds_min > 0")
        _check(
            "ds_max",
            self.ds_max,
            self.ds_max >= self.ds_min,
            f">= ds_min={self.ds_min}",
        )
        _check(
            "ds",
            self.ds,
            self.ds_min <= self.ds <= self.ds_max,
            f"ds_min={self.ds_min} <= ds <= ds_max={self.ds_max}",
        )
        _check(
            "max_steps",
            self.max_steps,
            isinstance(self.max_steps, int) and self.max_steps >= 1,
            "integer >= 1",
        )
        _check(
            "param_max",
            self.param_max,
            not math.isnan(self.param_max)
            and not math.isnan(self.param_min)
            and self.param_max > self.param_min,
            f"param_max > param_min={self.param_min}",
        )
        _check("direction", self.direction, self.direction in (1, -1), "1 or -1")
        _check("grow_factor", self.grow_factor, self.grow_factor >= 1, ">= 1")
        _check(
            "shrink_factor", self.shrink_factor, 0 < self.shrink_factor < 1, "in (0, 1)"
        )
        _check(
            "easy_iterations",
            self.easy_iterations,
            isinstance(self.easy_iterations, int) and self.easy_iterations >= 0,
            "integer >= 0",
        )
        _check(
            "max_tangent_angle",
            self.max_tangent_angle,
            0 < self.max_tangent_angle <= math.pi,
            "in (0, pi]",
        )
        _check("locate_tol", self.locate_tol, self.locate_tol > 0, "> 0")
        _check("u_norm_max", self.u_norm_max, self.u_norm_max > 0, "> 0")
        if not isinstance(self.newton, NewtonOptions):
            raise TypeError(f"newton={self.newton!r} must be a NewtonOptions")
        _check(
            "newton.residual_atol",
            self.newton.residual_atol,
            self.newton.residual_atol > 0,
            "> 0 (the corrector's ||F||_inf tolerance: "
            "NewtonOptions.continuation(tol))",
        )
