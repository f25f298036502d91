"""The problem protocol of the continuation engine, its errors, and a callable adapter.

Owns what a continuation problem must provide (`ContinuationProblem`) and the exceptions
the drivers raise. Knows nothing about chains, ANCF or shooting;
`helicoseir_study.shooting` and the chain problem implement the protocol.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ancf_core.solvers.errors import NewtonDidNotConverge as _SolverNewtonDidNotConverge

FloatArray = NDArray[np.float64]
JacobianLike = FloatArray | sp.spmatrix | sp.sparray


@runtime_checkable
class ContinuationProblem(Protocol):
    """Solve F(u, param) = 0 for a curve of (u, param), F: R^n x R -> R^n.

    Required methods
    ----------------
    residual(u, param) -> (n,) ndarray
    jacobian(u, param) -> (n, n) dense ndarray or scipy sparse matrix, dF/du
    dresidual_dparam(u, param) -> (n,) ndarray, dF/dparam
    inner(a, b) -> float, a symmetric positive definite bilinear form on R^n (the
    arclength metric; `numpy.dot` is the usual choice)

    Optional methods (looked up with ``getattr``; absent means "not provided")
    ---------------------------------------------------------------------------
    record(u, param) -> dict[str, float]
        Quantities of interest stored with every branch point.
    stability(u, param) -> tuple[int, ndarray]
        (number of unstable eigenvalues or multipliers, the eigenvalues or multipliers).

    The engine evaluates residual, jacobian and dresidual_dparam at the same (u, param)
    in that order, so an implementation whose three share one expensive evaluation (a
    flow map) may cache the last point.
    """

    def residual(self, u: FloatArray, param: float) -> FloatArray: ...

    def jacobian(self, u: FloatArray, param: float) -> JacobianLike: ...

    def dresidual_dparam(self, u: FloatArray, param: float) -> FloatArray: ...

    def inner(self, a: FloatArray, b: FloatArray) -> float: ...


class ContinuationError(RuntimeError):
    """Base of the errors that end a branch; `status` is the Branch status."""

    status = "error"


class NewtonDidNotConverge(_SolverNewtonDidNotConverge, ContinuationError):
    """Newton did not reach the residual tolerance (or met a singular system).

    The package's one Newton failure, ``ancf_core.solvers.errors.NewtonDidNotConverge``
    (``except`` on that catches this too), made a `ContinuationError` as well so that a
    branch ends with status ``newton_failed``; ``t`` is None (no time here).
    """

    status = "newton_failed"


class StepSizeCollapsed(ContinuationError):
    """The corrector kept failing until the step fell below ``ds_min``."""

    status = "step_size_collapsed"


class FoldReached(StepSizeCollapsed):
    """Natural-parameter continuation cannot pass a fold (du/dparam unbounded)."""

    status = "fold"


@dataclass(frozen=True)
class CallableProblem:
    """Adapt plain callables to `ContinuationProblem`.

    Parameters
    ----------
    residual_fn : callable (u, param) -> (n,) ndarray
    jacobian_fn : callable (u, param) -> (n, n) ndarray or sparse matrix
    dparam_fn : callable (u, param) -> (n,) ndarray
    record_fn : callable (u, param) -> dict[str, float], optional
    stability_fn : callable (u, param) -> (int, ndarray), optional

    Examples
    --------
    >>> p = CallableProblem(lambda u, l: u**2 - l, lambda u, l: np.diag(2 * u),
    ...                     lambda u, l: -np.ones(1))
    >>> float(p.residual(np.array([2.0]), 4.0)[0])
    0.0
    """

    residual_fn: Callable[[FloatArray, float], Any]
    jacobian_fn: Callable[[FloatArray, float], Any]
    dparam_fn: Callable[[FloatArray, float], Any]
    record_fn: Callable[[FloatArray, float], dict[str, float]] | None = None
    stability_fn: Callable[[FloatArray, float], tuple[int, Any]] | None = None

    def __post_init__(self) -> None:
        for name in ("residual_fn", "jacobian_fn", "dparam_fn"):
            if not callable(getattr(self, name)):
                raise TypeError(f"CallableProblem.{name} must be callable")

    def residual(self, u: FloatArray, param: float) -> FloatArray:
        return np.atleast_1d(np.asarray(self.residual_fn(u, param), dtype=float))

    def jacobian(self, u: FloatArray, param: float) -> JacobianLike:
        jac = self.jacobian_fn(u, param)
        if sp.issparse(jac):
            return jac
        return np.atleast_2d(np.asarray(jac, dtype=float))

    def dresidual_dparam(self, u: FloatArray, param: float) -> FloatArray:
        return np.atleast_1d(np.asarray(self.dparam_fn(u, param), dtype=float))

    def inner(self, a: FloatArray, b: FloatArray) -> float:
        return float(np.dot(a, b))

    def record(self, u: FloatArray, param: float) -> dict[str, float]:
        if self.record_fn is None:
            return {}
        return dict(self.record_fn(u, param))

    def stability(self, u: FloatArray, param: float) -> tuple[int, FloatArray] | None:
        if self.stability_fn is None:
            return None
        n_unstable, values = self.stability_fn(u, param)
        return int(n_unstable), np.asarray(values)


def validate_problem(problem: object) -> None:
    """Raise TypeError unless `problem` has the `ContinuationProblem` methods."""
    missing = [
        name
        for name in ("residual", "jacobian", "dresidual_dparam", "inner")
        if not callable(getattr(problem, name, None))
    ]
    if missing:
        raise TypeError(
            f"problem {type(problem).__name__} lacks ContinuationProblem methods "
            f"{missing}"
        )
