"""Newton's method on sparse systems, with a convergence report instead of a print.

Owns the iteration and its stopping rules; knows nothing about what the residual means.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray


@dataclass(frozen=True)
class NewtonOptions:
    """Stopping rules of Newton's method.

    Parameters
    ----------
    rtol : float -- residual tolerance relative to ``scale`` (default 1e-10: the residual
        is then at the level of the forces' round-off for well-scaled problems)
    atol : float -- absolute residual tolerance [residual units]
    step_tol : float -- also converged when the increment's norm is below
        step_tol * (1 + |u|): the residual of stiff problems (EA / EI ~ 1e9) has a
        round-off floor of about eps * |K| |u| far above rtol * |F|, while the increment
        still shows quadratic convergence
    max_iter : int
    """

    rtol: float = 1e-10
    atol: float = 1e-12
    step_tol: float = 1e-11
    max_iter: int = 30

    def __post_init__(self) -> None:
        for name in ("rtol", "atol", "step_tol"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"NewtonOptions: {name} must be >= 0, got {v!r}")
        if not (isinstance(self.max_iter, int) and self.max_iter >= 1):
            raise ValueError(f"NewtonOptions: max_iter must be >= 1, got {self.max_iter!r}")


@dataclass(frozen=True)
class NewtonResult:
    """Outcome of one Newton solve."""

    u: NDArray[np.float64]
    converged: bool
    iterations: int
    residual_norm: float
    message: str


def solve_newton(
    residual: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    jacobian: Callable[[NDArray[np.float64]], sp.spmatrix | NDArray[np.float64]],
    u0: NDArray[np.float64],
    options: NewtonOptions = NewtonOptions(),
    scale: float = 1.0,
) -> NewtonResult:
    """Solve residual(u) = 0 from u0; never raises on non-convergence (see ``converged``).

    Parameters
    ----------
    residual, jacobian : callables of u
    u0 : (n,) ndarray -- initial guess
    options : NewtonOptions
    scale : float -- residual magnitude for the relative tolerance (e.g. load norm)
    """
    u = np.array(u0, dtype=float)
    r = residual(u)
    tol = options.atol + options.rtol * max(scale, 1e-300)
    rn = float(np.linalg.norm(r))
    for it in range(1, options.max_iter + 1):
        if not np.isfinite(rn):
            return NewtonResult(u, False, it - 1, rn, "residual is not finite")
        if rn <= tol:
            return NewtonResult(u, True, it - 1, rn, "residual below tolerance")
        J = jacobian(u)
        try:
            if sp.issparse(J):
                du = spla.spsolve(sp.csc_matrix(J), -r)
            else:
                du = np.linalg.solve(J, -r)
        except (RuntimeError, np.linalg.LinAlgError) as exc:
            return NewtonResult(u, False, it - 1, rn, f"singular Jacobian ({exc})")
        if not np.all(np.isfinite(du)):
            return NewtonResult(u, False, it - 1, rn, "singular Jacobian (non-finite step)")
        u = u + du
        r = residual(u)
        rn = float(np.linalg.norm(r))
        if np.linalg.norm(du) <= options.step_tol * (1 + np.linalg.norm(u)) and np.isfinite(rn):
            return NewtonResult(u, True, it, rn, "increment below tolerance")
    converged = rn <= tol
    return NewtonResult(u, converged, options.max_iter, rn,
                        "residual below tolerance" if converged else
                        f"no convergence in {options.max_iter} iterations")
