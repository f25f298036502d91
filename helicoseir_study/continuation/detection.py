"""Detection and location of special points between two consecutive branch points.

Test functions, evaluated at every corrected point:

- fold: the parameter component of the unit tangent changes sign (arclength only);
- branch point: the sign of det [[J, F_p], [t^T W, w t_p]] changes (the bordered
  matrix is nonsingular at a simple fold and singular at a simple branch point;
  Allgower and Georg 2003, Thm. 8.1.14); for natural continuation det J;
- stability change: the problem's n_unstable changes, neither of the above in the step
  (a Hopf point of an equilibrium, a Neimark-Sacker or flip point of a periodic orbit).

Sign changes are located with Brent's method on the step's own parametrization s in
[0, ds] (each trial point is a corrected point at distance s), count changes by
bisection, both to an s-interval of ``options.locate_tol``. This module does not decide
step sizes.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.optimize as so

from helicoseir_study.continuation.corrector import PointState
from helicoseir_study.continuation.options import ContinuationOptions
from helicoseir_study.continuation.protocol import (
    ContinuationError,
    ContinuationProblem,
)

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class SpecialPoint:
    """A located special point at distance `s` from the start of the step."""

    s: float
    point_type: str
    state: PointState


def _fold_value(state: PointState, ref: PointState) -> float:
    return float(state.tangent[-1])


def _branch_value(state: PointState, ref: PointState) -> float:
    # The determinant itself can over/underflow for large n; scaled by the step start's
    # magnitude it is a continuous, O(1) function of s that Brent's method handles well.
    return float(
        state.det_sign * np.exp(np.clip(state.det_log - ref.det_log, -700, 700))
    )


def _locate_sign_change(
    correct_at: Callable[[float], PointState],
    value: Callable[[PointState, PointState], float],
    start: PointState,
    end: PointState,
    ds: float,
    tol: float,
) -> PointState:
    cache: dict[float, PointState] = {0.0: start, ds: end}

    def f(s: float) -> float:
        if s not in cache:
            cache[s] = correct_at(s)
        return value(cache[s], start)

    root = so.brentq(f, 0.0, ds, xtol=tol, rtol=4 * np.finfo(float).eps)
    return cache[root] if root in cache else correct_at(root)


def _locate_count_change(
    correct_at: Callable[[float], PointState],
    count: Callable[[PointState], int],
    start_count: int,
    ds: float,
    tol: float,
) -> PointState:
    lo, hi = 0.0, ds
    best: PointState | None = None
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        state = correct_at(mid)
        if count(state) == start_count:
            lo = mid
        else:
            hi, best = mid, state
    return best if best is not None else correct_at(hi)


def locate_special_points(
    algorithm: object,
    problem: ContinuationProblem,
    start: PointState,
    end: PointState,
    ds: float,
    options: ContinuationOptions,
    count: Callable[[PointState], int | None],
    start_count: int | None,
    end_count: int | None,
) -> list[SpecialPoint]:
    """Locate the folds, branch points and stability changes between `start` and `end`.

    `end` is the corrected point at distance `ds` from `start`; `count` returns a
    state's n_unstable (None without a stability hook). Returns them sorted by s.
    """

    def correct_at(s: float) -> PointState:
        return algorithm.correct_at(problem, start, s, options)  # type: ignore[attr-defined]

    tests: list[tuple[str, Callable[[PointState, PointState], float]]] = []
    if options.detect_folds and getattr(algorithm, "detects_folds", False):
        tests.append(("fold", _fold_value))
    if options.detect_branch_points:
        tests.append(("branch_point", _branch_value))
    found: list[SpecialPoint] = []
    for point_type, value in tests:
        v0, v1 = value(start, start), value(end, start)
        if v0 * v1 >= 0:
            continue
        try:
            state = _locate_sign_change(
                correct_at, value, start, end, ds, options.locate_tol
            )
        except (ContinuationError, ValueError, RuntimeError) as exc:
            logger.warning(
                "could not locate %s near param=%g: %s", point_type, end.param, exc
            )
            continue
        s = _distance(problem, algorithm, start, state)
        found.append(SpecialPoint(s, point_type, state))
    if (
        options.detect_stability_changes
        and not found
        and start_count is not None
        and end_count is not None
        and start_count != end_count
    ):
        try:
            state = _locate_count_change(
                correct_at, lambda st: count(st), start_count, ds, options.locate_tol
            )
            found.append(
                SpecialPoint(
                    _distance(problem, algorithm, start, state),
                    "stability_change",
                    state,
                )
            )
        except ContinuationError as exc:
            logger.warning(
                "could not locate stability change near %g: %s", end.param, exc
            )
    return sorted(found, key=lambda sp: sp.s)


def _distance(
    problem: ContinuationProblem,
    algorithm: object,
    start: PointState,
    state: PointState,
) -> float:
    if getattr(algorithm, "detects_folds", False):
        w = algorithm.param_weight  # type: ignore[attr-defined]
        du = state.u - start.u
        return float(
            problem.inner(start.tangent[:-1], du)
            + w * start.tangent[-1] * (state.param - start.param)
        )
    return abs(state.param - start.param)
