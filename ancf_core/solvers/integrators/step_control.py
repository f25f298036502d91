"""Step-size control shared by the adaptive integrators: error norm, PI controller,
initial step.

This module owns the numbers of error control (``StepControlOptions``) and the three
formulas every adaptive method here uses; it knows nothing about a particular method,
which supplies its local error estimate and the exponent of its leading error term.

References
----------
.. [HNW] E. Hairer, S. P. Norsett, G. Wanner, Solving Ordinary Differential Equations I,
   2nd ed., Springer 1993: eq. (II.4.11) weighted norm, Sec. II.4 "Starting step size".
.. [G91] K. Gustafsson, Control theoretic techniques for stepsize selection in explicit
   Runge-Kutta methods, ACM TOMS 17 (1991) 533-554 (PI controller, k_I = 0.7/k,
   k_P = 0.4/k as recommended there and in [HW] Sec. IV.8).
.. [HW] E. Hairer, G. Wanner, Solving Ordinary Differential Equations II, 2nd ed. 1996.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["StepControlOptions", "error_norm", "initial_step_size", "propose_step"]


@dataclass(frozen=True)
class StepControlOptions:
    """Options of adaptive step-size control.

    Attributes
    ----------
    atol : float | None -- absolute tolerance [units of q and v]; None: equal to rtol
        (coordinates of order one, as ANCF positions in m and slopes in 1 are)
    safety : float -- safety factor on the proposed step [1], in (0, 1]
    factor_min, factor_max : float -- bounds of h_new / h per step [1]
    h_min : float -- smallest admissible step [s]; below it the run fails
        (``StepSizeCollapsed``)
    h_max : float -- largest step [s]
    max_rejections : int -- rejected attempts allowed for one step
    """

    atol: float | None = None
    safety: float = 0.9
    factor_min: float = 0.2
    factor_max: float = 5.0
    h_min: float = 1e-12
    h_max: float = math.inf
    max_rejections: int = 50

    def __post_init__(self) -> None:
        if self.atol is not None and not (np.isfinite(self.atol) and self.atol > 0):
            raise ValueError(f"atol={self.atol!r} must be positive and finite, or None")
        if not 0 < self.safety <= 1:
            raise ValueError(f"safety={self.safety!r} must lie in (0, 1]")
        if not 0 < self.factor_min < 1:
            raise ValueError(f"factor_min={self.factor_min!r} must lie in (0, 1)")
        if not self.factor_max > 1:
            raise ValueError(f"factor_max={self.factor_max!r} must be > 1")
        if not self.h_min > 0:
            raise ValueError(f"h_min={self.h_min!r} must be > 0 [s]")
        if not self.h_max > self.h_min:
            raise ValueError(f"h_max={self.h_max!r} must exceed h_min={self.h_min!r}")
        if self.max_rejections < 1:
            raise ValueError(f"max_rejections={self.max_rejections!r} must be >= 1")

    def resolve_atol(self, rtol: float) -> float:
        """Return atol, defaulting to rtol."""
        return rtol if self.atol is None else self.atol


def error_norm(
    err: NDArray[np.float64],
    y_old: NDArray[np.float64],
    y_new: NDArray[np.float64],
    rtol: float,
    atol: float,
) -> float:
    """Return the weighted RMS norm of a local error estimate ([HNW] eq. II.4.11).

    sqrt(mean((err_i / (atol + rtol max(|y_old_i|, |y_new_i|)))^2)); a step is accepted
    when it is <= 1. NaN maps to +inf so a NaN step is rejected.
    """
    scale = atol + rtol * np.maximum(np.abs(y_old), np.abs(y_new))
    value = float(np.sqrt(np.mean((err / scale) ** 2)))
    return value if np.isfinite(value) else math.inf


def propose_step(
    h: float,
    err: float,
    err_prev: float | None,
    k: int,
    opts: StepControlOptions,
    *,
    accepted: bool,
) -> float:
    """Return the next step size from the error norm of the current attempt.

    Accepted steps use the PI controller of [G91]:
    h_new = h safety err^(-0.7/k) err_prev^(0.4/k); a rejected step (or the first)
    uses the elementary controller h safety err^(-1/k) and never grows. ``k`` is the
    exponent of the local error estimate (order of the estimator plus one).
    """
    if not np.isfinite(err):
        return h * opts.factor_min
    err = max(err, 1e-10)  # an exact step would give an infinite factor
    if accepted and err_prev is not None:
        factor = opts.safety * err ** (-0.7 / k) * max(err_prev, 1e-10) ** (0.4 / k)
    else:
        factor = opts.safety * err ** (-1.0 / k)
    if not accepted:
        factor = min(factor, 1.0)
    factor = min(opts.factor_max, max(opts.factor_min, factor))
    return min(h * factor, opts.h_max)


def initial_step_size(
    rhs: Callable[[float, NDArray[np.float64]], NDArray[np.float64]],
    t0: float,
    y0: NDArray[np.float64],
    f0: NDArray[np.float64],
    order: int,
    rtol: float,
    atol: float,
    t_span: float,
) -> float:
    """Return a starting step for a first-order system y' = rhs(t, y) ([HNW] II.4).

    Parameters
    ----------
    rhs : callable -- (t, y) -> y' for the first-order form, y = (q, v)
    t0 : float -- initial time [s]
    y0, f0 : (2n,) ndarray -- initial state and its derivative
    order : int -- order of the method
    rtol, atol : float -- tolerances
    t_span : float -- length of the integration interval [s] (upper bound)
    """
    scale = atol + rtol * np.abs(y0)
    d0 = float(np.sqrt(np.mean((y0 / scale) ** 2)))
    d1 = float(np.sqrt(np.mean((f0 / scale) ** 2)))
    h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
    h0 = min(h0, t_span)
    y1 = y0 + h0 * f0
    f1 = rhs(t0 + h0, y1)
    d2 = float(np.sqrt(np.mean(((f1 - f0) / scale) ** 2))) / h0
    if max(d1, d2) <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / (order + 1))
    return float(min(100 * h0, h1, t_span))
