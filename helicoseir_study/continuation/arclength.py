"""Pseudo-arclength continuation (Keller): predictor along the tangent, bordered Newton.

Owns the pseudo-arclength step: from a point y0 = (u0, param0) with unit tangent t0 the
predictor is y0 + ds t0 and the corrector solves F(y) = 0 together with
<t0, y - y0> = ds in the metric inner(du, du) + param_weight dparam^2. The new tangent
is the solution of [[J, F_p], [t0]] t = [0, 1], so <t0, t> > 0: orientation is kept
through folds. Step-size control and detection live in `branch.py` and `detection.py`.

References
----------
- H. B. Keller (1977), Numerical solution of bifurcation and nonlinear eigenvalue
  problems, in Applications of Bifurcation Theory, Academic Press.
- E. L. Allgower and K. Georg (2003), Introduction to Numerical Continuation Methods,
  SIAM, ch. 2 (tangent orientation) and ch. 8 (det of the bordered Jacobian).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from helicoseir_study.continuation.corrector import (
    PointState,
    correct,
    make_state,
    riesz_row,
)
from helicoseir_study.continuation.options import ContinuationOptions
from helicoseir_study.continuation.protocol import (
    ContinuationError,
    ContinuationProblem,
    FloatArray,
    StepSizeCollapsed,
)


@dataclass(frozen=True)
class PseudoArclength:
    """Pseudo-arclength continuation with a weighted parameter component.

    Parameters
    ----------
    param_weight : float
        Weight of dparam^2 in the arclength metric [1 / param-units^2 in u-units^2].
    """

    param_weight: float = 1.0
    name = "pseudo_arclength"
    detects_folds = True

    def __post_init__(self) -> None:
        if not self.param_weight > 0:
            raise ValueError(f"param_weight={self.param_weight!r} must be > 0")

    def start(
        self,
        problem: ContinuationProblem,
        u0: FloatArray,
        param0: float,
        tangent: FloatArray | None,
        options: ContinuationOptions,
    ) -> PointState:
        """Correct the start guess (at fixed param, or orthogonally to `tangent`)."""
        n = u0.size
        if tangent is None:
            corr = correct(
                problem, u0, param0, np.zeros(n), 1.0, param0, options.newton
            )
            return make_state(problem, corr, None, self.param_weight, options.direction)
        row_u = riesz_row(problem, tangent[:-1])
        row_p = self.param_weight * tangent[-1]
        value = float(row_u @ u0 + row_p * param0)
        corr = correct(problem, u0, param0, row_u, row_p, value, options.newton)
        return make_state(problem, corr, tangent, self.param_weight)

    def correct_at(
        self,
        problem: ContinuationProblem,
        state: PointState,
        s: float,
        options: ContinuationOptions,
    ) -> PointState:
        """Return the point at pseudo-arclength `s` from `state` along its tangent.

        A problem with a true attribute ``reuse_jacobian`` (a Jacobian far dearer than
        a residual) is corrected by chord iterations on `state`'s Jacobian
        (:func:`~helicoseir_study.continuation.corrector.correct`).
        """
        t = state.tangent
        row_p = self.param_weight * t[-1]
        value = float(state.row_u @ state.u + row_p * state.param + s)
        corr = correct(
            problem,
            state.u + s * t[:-1],
            state.param + s * t[-1],
            state.row_u,
            row_p,
            value,
            options.newton,
            jacobian=(state.jac, state.dparam)
            if getattr(problem, "reuse_jacobian", False)
            else None,
        )
        return make_state(problem, corr, t, self.param_weight)

    def collapse_error(
        self, state: PointState, ds: float, cause: str
    ) -> ContinuationError:
        return StepSizeCollapsed(
            f"step size {ds:.3e} fell below ds_min at param={state.param:.6g}: {cause}"
        )
