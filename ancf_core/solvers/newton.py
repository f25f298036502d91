"""Newton's method on sparse systems, with a convergence report instead of a print.

Owns the iteration and its stopping rules; knows nothing about what the residual means.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray


@dataclass(frozen=True)
class NewtonOptions:
    """Stopping rules of a Newton iteration: the one option set of every Newton here.

    One class for the time integrators' implicit step (``GeneralizedAlpha``, the
    compiled engine ``CompiledAlpha`` and its flow ``EngineFlow``), the static solver
    (:func:`solve_newton`) and the continuation corrector
    (``helicoseir_study.continuation``). Each solver reads the fields of its own test;
    ``NewtonOptions()`` holds the time integrators' defaults, :meth:`static` and
    :meth:`continuation` build the other two solvers' defaults from their own
    parameter names.

    Attributes
    ----------
    max_iterations : int -- iterations before the solve fails (all solvers)
    increment_rtol : float -- relative increment tolerance [1]; 1e-10 leaves the Newton
        error far below any discretization error this package resolves
    increment_atol : float -- absolute increment tolerance [units of the unknown];
        the increment test is |du| <= increment_atol + increment_rtol |u| (time
        integrators: infinity norm of the estimated remaining error, see
        ``GeneralizedAlpha``; static solver: 2-norm of the increment). Not read by the
        continuation corrector.
    residual_rtol : float -- residual tolerance relative to the solver's force scale
        [1] (time integrators: forces at the predictor; static solver: its ``scale``)
    residual_atol : float -- absolute residual tolerance [residual units]; the residual
        test is |r| <= residual_atol + residual_rtol scale. The continuation corrector
        has no scale: its test is ||F||_inf <= residual_atol (must be > 0 there). The
        compiled engine has no absolute term (must be 0 there).
    divergence_factor : float -- the continuation corrector gives up when the residual
        norm exceeds this multiple of its first value [1], > 1 (inf: never)
    modified : bool -- time integrators: reuse the factorized tangent across
        iterations and steps (same h) until the contraction rate exceeds
        ``contraction_limit`` (modified Newton); False: a fresh tangent at every
        iteration (full Newton)
    contraction_limit : float -- ||du_k|| / ||du_{k-1}|| above which a stale tangent is
        refreshed [1], in (0, 1)

    Examples
    --------
    >>> NewtonOptions().max_iterations, NewtonOptions.static().max_iterations
    (15, 30)
    >>> c = NewtonOptions.continuation(tol=1e-12)
    >>> c.residual_atol, c.max_iterations
    (1e-12, 10)
    >>> NewtonOptions(max_iterations=0)
    Traceback (most recent call last):
    ...
    ValueError: NewtonOptions: max_iterations=0 must be an integer >= 1
    """

    max_iterations: int = 15
    increment_rtol: float = 1e-10
    increment_atol: float = 1e-12
    residual_rtol: float = 1e-8
    residual_atol: float = 0.0
    divergence_factor: float = 1e6
    modified: bool = False
    contraction_limit: float = 0.5

    def __post_init__(self) -> None:
        n = self.max_iterations
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ValueError(
                f"NewtonOptions: max_iterations={n!r} must be an integer >= 1"
            )
        for name in (
            "increment_rtol", "increment_atol", "residual_rtol", "residual_atol"
        ):
            value = getattr(self, name)
            if not (_is_real(value) and math.isfinite(value) and value >= 0):
                raise ValueError(
                    f"NewtonOptions: {name}={value!r} must be finite and >= 0"
                )
        for kind in ("increment", "residual"):
            atol, rtol = getattr(self, f"{kind}_atol"), getattr(self, f"{kind}_rtol")
            if atol + rtol <= 0:
                raise ValueError(
                    f"NewtonOptions: {kind}_atol={atol!r} and {kind}_rtol={rtol!r} "
                    "are both 0: a zero tolerance is never met"
                )
        d = self.divergence_factor
        if not (_is_real(d) and not math.isnan(d) and d > 1):
            raise ValueError(f"NewtonOptions: divergence_factor={d!r} must be > 1")
        if not isinstance(self.modified, bool):
            raise ValueError(
                f"NewtonOptions: modified={self.modified!r} must be a bool"
            )
        c = self.contraction_limit
        if not (_is_real(c) and 0 < c < 1):
            raise ValueError(
                f"NewtonOptions: contraction_limit={c!r} must lie in (0, 1)"
            )

    @classmethod
    def static(
        cls,
        rtol: float = 1e-10,
        atol: float = 1e-12,
        step_tol: float = 1e-11,
        max_iter: int = 30,
    ) -> NewtonOptions:
        """Return the static solver's options, in its own parameters.

        Parameters
        ----------
        rtol : float -- residual tolerance relative to ``solve_newton``'s ``scale``
            (1e-10: the residual is then at the level of the forces' round-off for
            well-scaled problems) [1]
        atol : float -- absolute residual tolerance [residual units]
        step_tol : float -- also converged when the increment's 2-norm is below
            step_tol (1 + |u|): the residual of stiff problems (EA / EI ~ 1e9) has a
            round-off floor of about eps |K| |u| far above rtol |F|, while the increment
            still shows quadratic convergence [1]
        max_iter : int
        """
        return cls(
            max_iterations=max_iter,
            residual_rtol=rtol,
            residual_atol=atol,
            increment_rtol=step_tol,
            increment_atol=step_tol,
        )

    @classmethod
    def continuation(
        cls, tol: float = 1e-10, max_iter: int = 10, divergence_factor: float = 1e6
    ) -> NewtonOptions:
        """Return the continuation corrector's options, in its own parameters.

        Parameters
        ----------
        tol : float -- converged when the infinity norm of the residual is at most
            ``tol`` [residual units], > 0; the default 1e-10 suits residuals of order
            one: scale it with the problem
        max_iter : int -- Newton iterations before the corrector gives up
        divergence_factor : float -- give up early when the residual norm exceeds this
            multiple of its initial value
        """
        if not (_is_real(tol) and tol > 0):
            raise ValueError(f"NewtonOptions.continuation: tol={tol!r} must be > 0")
        return cls(
            max_iterations=max_iter,
            residual_atol=tol,
            residual_rtol=0.0,
            divergence_factor=divergence_factor,
        )

    # The continuation corrector's names (helicoseir_study/continuation/corrector.py
    # reads them): read-only views of the fields above, not separate settings.
    @property
    def tol(self) -> float:
        """The continuation corrector's residual tolerance: ``residual_atol``."""
        return self.residual_atol

    @property
    def max_iter(self) -> int:
        """``max_iterations`` under the continuation corrector's name."""
        return self.max_iterations


def _is_real(value: object) -> bool:
    return isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(
        value, bool
    )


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
    options: NewtonOptions = NewtonOptions.static(),
    scale: float = 1.0,
) -> NewtonResult:
    """Solve residual(u) = 0 from u0; never raises on non-convergence (see ``converged``).

    Parameters
    ----------
    residual, jacobian : callables of u
    u0 : (n,) ndarray -- initial guess
    options : NewtonOptions -- reads max_iterations, residual_atol + residual_rtol scale
        (2-norm of the residual) and increment_atol + increment_rtol |u| (2-norm of the
        increment); default ``NewtonOptions.static()``
    scale : float -- residual magnitude for the relative tolerance (e.g. load norm)
    """
    u = np.array(u0, dtype=float)
    r = residual(u)
    tol = options.residual_atol + options.residual_rtol * max(scale, 1e-300)
    rn = float(np.linalg.norm(r))
    for it in range(1, options.max_iterations + 1):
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
        step_tol = options.increment_atol + options.increment_rtol * np.linalg.norm(u)
        if np.linalg.norm(du) <= step_tol and np.isfinite(rn):
            return NewtonResult(u, True, it, rn, "increment below tolerance")
    converged = rn <= tol
    return NewtonResult(u, converged, options.max_iterations, rn,
                        "residual below tolerance" if converged else
                        f"no convergence in {options.max_iterations} iterations")
