"""Natural-parameter continuation: step in param, Newton in u at fixed param.

The baseline: it needs dF/du nonsingular, so it stops at a fold, where du/dparam grows
without bound and no solution exists beyond; the branch then ends with status ``fold``.
Branch points on the way are detected by the sign of det J. ds is a parameter increment.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from helicoseir_study.continuation.corrector import PointState, correct, make_state
from helicoseir_study.continuation.options import ContinuationOptions
from helicoseir_study.continuation.protocol import (
    ContinuationError,
    ContinuationProblem,
    FloatArray,
    FoldReached,
    StepSizeCollapsed,
)

# The tangent (du/dparam, 1) / norm has a parameter component below this near a fold:
# |du/dparam| > 10 in the Euclidean metric. Near a quadratic fold |du/dparam| ~ d^(-1/2)
# at a parameter distance d, so after the step collapsed to ds_min = 1e-8 this is far
# exceeded; a collapse with a larger component is reported as a plain step-size
# collapse.
_FOLD_TANGENT_THRESHOLD = 0.1


@dataclass(frozen=True)
class Natural:
    """Natural-parameter continuation with a tangent (du/dparam) predictor."""

    name = "natural"
    detects_folds = False
    param_weight = 1.0

    def start(
        self,
        problem: ContinuationProblem,
        u0: FloatArray,
        param0: float,
        tangent: FloatArray | None,
        options: ContinuationOptions,
    ) -> PointState:
        """Correct u0 at fixed param0; sense: `options.direction` or sign(tangent_p)."""
        sign = float(options.direction)
        if tangent is not None:
            if tangent[-1] == 0:
                raise ValueError(
                    "natural continuation needs a tangent with param part != 0"
                )
            sign = float(np.sign(tangent[-1]))
        corr = correct(
            problem, u0, param0, np.zeros(u0.size), 1.0, param0, options.newton
        )
        return make_state(problem, corr, None, 1.0, sign, bordered_test=False)

    def correct_at(
        self,
        problem: ContinuationProblem,
        state: PointState,
        s: float,
        options: ContinuationOptions,
    ) -> PointState:
        """Return the point at parameter distance `s` in the branch's sense."""
        t = state.tangent
        sign = float(np.sign(t[-1]))
        target = state.param + sign * s
        guess = state.u + s * t[:-1] / abs(t[-1])
        corr = correct(
            problem, guess, target, np.zeros(state.u.size), 1.0, target, options.newton
        )
        return make_state(problem, corr, None, 1.0, sign, bordered_test=False)

    def collapse_error(
        self, state: PointState, ds: float, cause: str
    ) -> ContinuationError:
        tp = abs(float(state.tangent[-1]))
        if tp < _FOLD_TANGENT_THRESHOLD:
            slope = np.sqrt(max(1.0 - tp**2, 0.0)) / max(tp, 1e-300)
            return FoldReached(
                f"natural continuation stopped at a fold near param={state.param:.8g}: "
                f"|du/dparam| = {slope:.3g} and no solution beyond (step {ds:.2e} < "
                f"ds_min); use PseudoArclength to pass it. Last failure: {cause}"
            )
        return StepSizeCollapsed(
            f"step size {ds:.3e} fell below ds_min at param={state.param:.6g}: {cause}"
        )
