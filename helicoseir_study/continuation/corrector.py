"""Bordered linear algebra and the Newton corrector shared by every algorithm.

Every corrector of the engine solves the square system

    F(u, param) = 0,    row_u . u + row_p * param = c

(a linear constraint: the pseudo-arclength hyperplane, or param = const for natural
continuation) by Newton on the bordered matrix [[J, F_p], [row_u, row_p]]. The sign of
its determinant is the branch-point test function. Dense and scipy-sparse Jacobians are
both handled; nothing here knows the problem's meaning.
"""

from __future__ import annotations

import logging
import warnings
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ancf_core.solvers.newton import NewtonOptions
from helicoseir_study.continuation.protocol import (
    ContinuationProblem,
    FloatArray,
    JacobianLike,
    NewtonDidNotConverge,
)

logger = logging.getLogger(__name__)


def riesz_row(problem: ContinuationProblem, a: FloatArray) -> FloatArray:
    """Return the row r with r . b = inner(a, b) for every b (inner is bilinear).

    A problem with ``metric_row(a)`` gives it directly; otherwise it is built from
    ``inner`` on the unit vectors.
    """
    hook = getattr(problem, "metric_row", None)
    if hook is not None:
        return np.asarray(hook(a), dtype=float)
    n = a.size
    row = np.empty(n)
    unit = np.zeros(n)
    for i in range(n):
        unit[i] = 1.0
        row[i] = problem.inner(a, unit)
        unit[i] = 0.0
    return row


def bordered_matrix(
    jac: JacobianLike, dparam: FloatArray, row_u: FloatArray, row_p: float
) -> JacobianLike:
    """Assemble [[J, F_p], [row_u, row_p]] (sparse CSC if J is sparse, else dense)."""
    if sp.issparse(jac):
        return sp.bmat(
            [
                [sp.csc_matrix(jac), sp.csc_matrix(dparam.reshape(-1, 1))],
                [sp.csc_matrix(row_u.reshape(1, -1)), sp.csc_matrix([[row_p]])],
            ],
            format="csc",
        )
    top = np.hstack([np.asarray(jac, dtype=float), dparam.reshape(-1, 1)])
    return np.vstack([top, np.append(row_u, row_p)])


def solve(matrix: JacobianLike, rhs: FloatArray) -> FloatArray:
    """Solve matrix x = rhs; raise NewtonDidNotConverge if singular or non-finite."""
    try:
        if sp.issparse(matrix):
            x = spla.splu(sp.csc_matrix(matrix)).solve(rhs)
        else:
            x = np.linalg.solve(matrix, rhs)
    except (np.linalg.LinAlgError, RuntimeError) as exc:
        raise NewtonDidNotConverge(f"singular linear system: {exc}") from exc
    if not np.all(np.isfinite(x)):
        raise NewtonDidNotConverge("linear solve produced non-finite values")
    return x


def _permutation_sign(perm: np.ndarray) -> int:
    seen = np.zeros(perm.size, dtype=bool)
    sign = 1
    for start in range(perm.size):
        if seen[start]:
            continue
        length = 0
        j = start
        while not seen[j]:
            seen[j] = True
            j = perm[j]
            length += 1
        if length % 2 == 0:
            sign = -sign
    return sign


def signed_log_det(matrix: JacobianLike) -> tuple[float, float]:
    """Return (sign, log|det|) of a dense or sparse square matrix (sign 0: singular)."""
    if sp.issparse(matrix):
        try:
            lu = spla.splu(sp.csc_matrix(matrix))
        except RuntimeError:
            return 0.0, -np.inf
        diag = lu.U.diagonal()
        sign = _permutation_sign(lu.perm_r) * _permutation_sign(lu.perm_c)
        sign *= int(np.prod(np.sign(diag)))
        with np.errstate(divide="ignore"):
            return float(sign), float(np.sum(np.log(np.abs(diag))))
    sign, logdet = np.linalg.slogdet(np.asarray(matrix, dtype=float))
    return float(sign), float(logdet)


def null_vector(matrix: JacobianLike) -> FloatArray:
    """Return a unit vector spanning the (near) kernel of a square matrix.

    Dense: the right singular vector of the smallest singular value. Sparse: inverse
    iteration with one LU factorization (shifted by a round-off-sized multiple of the
    identity if the matrix is exactly singular).
    """
    if not sp.issparse(matrix):
        _, _, vh = sla.svd(np.asarray(matrix, dtype=float))
        return vh[-1].copy()
    a = sp.csc_matrix(matrix)
    try:
        lu = spla.splu(a)
    except RuntimeError:
        scale = float(abs(a).max()) or 1.0
        lu = spla.splu(sp.csc_matrix(a + 1e-13 * scale * sp.identity(a.shape[0])))
    v = np.random.default_rng(0).standard_normal(a.shape[0])
    for _ in range(6):
        v = lu.solve(v)
        v /= np.linalg.norm(v)
    return v


@dataclass(frozen=True)
class Correction:
    """A converged point with the Jacobian data at it (reused for tangent and tests)."""

    u: FloatArray
    param: float
    iterations: int
    jac: JacobianLike
    dparam: FloatArray


class _Factorized:
    """An LU factorization of a bordered matrix, for many right-hand sides."""

    def __init__(self, matrix: JacobianLike) -> None:
        try:
            if sp.issparse(matrix):
                lu = spla.splu(sp.csc_matrix(matrix))
                self._solve = lu.solve
            else:
                with np.errstate(all="ignore"), warnings.catch_warnings():
                    # an exactly singular matrix is reported below, as one error
                    warnings.simplefilter("ignore", sla.LinAlgWarning)
                    lu_piv = sla.lu_factor(
                        np.asarray(matrix, dtype=float), check_finite=False
                    )
                if not np.all(np.isfinite(lu_piv[0])) or not np.all(np.diag(lu_piv[0])):
                    raise np.linalg.LinAlgError("exactly singular or non-finite LU")
                self._solve = lambda b: sla.lu_solve(lu_piv, b, check_finite=False)
        except (np.linalg.LinAlgError, RuntimeError, ValueError) as exc:
            raise NewtonDidNotConverge(f"singular linear system: {exc}") from exc

    def solve(self, rhs: FloatArray) -> FloatArray:
        x = self._solve(rhs)
        if not np.all(np.isfinite(x)):
            raise NewtonDidNotConverge("linear solve produced non-finite values")
        return x


#: Chord (Broyden) iterations keep a Jacobian while each step reduces the residual
#: norm to at most this fraction of the previous one; otherwise the Jacobian is
#: re-evaluated at the current iterate. (Inertial shooting, 20 elements, mode 2 to 5
#: sqrt(g/L): 24.8 s CPU with 0.25, 28.0 s with 0.5; without the Broyden update 27.4 s.)
CHORD_CONTRACTION = 0.25


def correct(
    problem: ContinuationProblem,
    u: FloatArray,
    param: float,
    row_u: FloatArray,
    row_p: float,
    value: float,
    options: NewtonOptions,
    jacobian: tuple[JacobianLike, FloatArray] | None = None,
) -> Correction:
    """Newton on F(u, param) = 0, row_u . u + row_p param = value, from (u, param).

    Without `jacobian`, every iteration evaluates a fresh Jacobian (Newton). With
    `jacobian` = (J, F_p) of a nearby point (the previous point of the branch), the
    bordered matrix B0 with it is factorized once and kept, and the steps are
    Broyden's ("good" update of B0, applied through the stored steps as in Kelley,
    Iterative Methods for Linear and Nonlinear Equations, SIAM 1995, sec. 7.3,
    algorithm brsol) while each step reduces ||F||_inf to at most
    ``CHORD_CONTRACTION`` of the previous value; otherwise J is re-evaluated at the
    current iterate and the updates start again from it. For a problem whose Jacobian
    is much dearer than its residual (a shooting flow map with its sensitivities)
    this trades Jacobians for residuals. Either way the Jacobian at the converged
    point is evaluated and returned (tangent and test functions).

    Raises
    ------
    NewtonDidNotConverge
        After `options.max_iter` iterations, on divergence, a non-finite residual or a
        singular bordered matrix.
    """
    u = np.array(u, dtype=float)
    param = float(param)
    first_norm = None
    prev_norm = None
    chord = jacobian is not None
    steps: list[FloatArray] = []
    factor = (
        None
        if jacobian is None
        else _Factorized(
            bordered_matrix(
                jacobian[0], np.asarray(jacobian[1], dtype=float), row_u, row_p
            )
        )
    )
    res = np.asarray(problem.residual(u, param), dtype=float)
    for iteration in range(options.max_iter + 1):
        norm = float(np.max(np.abs(res))) if res.size else 0.0
        if not np.isfinite(norm):
            raise NewtonDidNotConverge(
                f"non-finite residual at param={param:.6g} (iteration {iteration})"
            )
        if first_norm is None:
            first_norm = max(norm, options.tol)
        constraint = float(row_u @ u + row_p * param - value)
        # The constraint is linear, so after one Newton step only round-off in its
        # evaluation is left: relative to the magnitude of the terms summed.
        scale = 1.0 + abs(value) + float(np.abs(row_u) @ np.abs(u)) + abs(row_p * param)
        if norm <= options.tol and abs(constraint) <= 1e-10 * scale:
            jac = problem.jacobian(u, param)
            dparam = np.asarray(problem.dresidual_dparam(u, param), dtype=float)
            return Correction(u, param, iteration, jac, dparam)
        if (
            iteration == options.max_iter
            or norm > options.divergence_factor * first_norm
        ):
            break
        stale = (
            prev_norm is not None
            and norm > CHORD_CONTRACTION * prev_norm
            and norm > options.tol
        )
        if factor is None or not chord or stale:
            jac = problem.jacobian(u, param)
            dparam = np.asarray(problem.dresidual_dparam(u, param), dtype=float)
            factor = _Factorized(bordered_matrix(jac, dparam, row_u, row_p))
            steps = []
        step, steps = _broyden_step(factor, steps, np.append(res, constraint))
        prev_norm = norm
        u, param, res, lam = _damped_update(problem, u, param, step)
        if chord:
            # the update formula holds for full steps: a damped one restarts it
            steps = steps + [step] if lam == 1.0 else []
    raise NewtonDidNotConverge(
        f"Newton did not converge at param={param:.6g}: residual {norm:.3e} > "
        f"tol {options.tol:.1e} after {iteration} iterations"
    )


def _broyden_step(
    factor: _Factorized, steps: list[FloatArray], rhs: FloatArray
) -> tuple[FloatArray, list[FloatArray]]:
    """Return the Newton step for the bordered residual ``rhs`` and the steps kept.

    With stored steps s_0 .. s_k (full steps taken with the factorized B0) the step is
    Broyden's, B_k^-1 applied through them; a near-zero denominator drops them and
    takes the plain B0 step.
    """
    step = factor.solve(-rhs)
    if steps:
        # Broyden: B_k^-1 from B0^-1 and the steps s_0 .. s_k taken with it
        for s_j, s_next in zip(steps[:-1], steps[1:], strict=True):
            step = step + s_next * (float(s_j @ step) / float(s_j @ s_j))
        last = steps[-1]
        denominator = 1.0 - float(last @ step) / float(last @ last)
        if abs(denominator) < 1e-12:
            steps = []
            step = factor.solve(-rhs)
        else:
            step = step / denominator
    return step, steps


def _damped_update(
    problem: ContinuationProblem, u: FloatArray, param: float, step: FloatArray
) -> tuple[FloatArray, float, FloatArray, float]:
    """Return (u, param, residual, lam) after the step, damped if need be.

    A problem that cannot evaluate its residual at the full step (a flow map whose
    integration fails from a far-off start) signals NewtonDidNotConverge: the step is
    halved, 4 times, before this correction gives up.
    """
    lam = 1.0
    for halving in range(5):
        u_try = u + lam * step[:-1]
        param_try = param + lam * float(step[-1])
        try:
            res = np.asarray(problem.residual(u_try, param_try), dtype=float)
            break
        except NewtonDidNotConverge as exc:
            if halving == 4:
                raise NewtonDidNotConverge(
                    f"the residual failed at every damped Newton step from "
                    f"param={param:.6g}: {exc}"
                ) from exc
            lam *= 0.5
    return u_try, param_try, res, lam


@dataclass(frozen=True)
class PointState:
    """A corrected point, its unit tangent (last entry: param) and test-function data.

    `row_u` is the Riesz row of the tangent's u part (inner(t_u, .)); `det_sign`,
    `det_log` describe the bordered matrix [[J, F_p], [row_u, weight t_p]] built with
    this tangent.
    """

    u: FloatArray
    param: float
    tangent: FloatArray
    iterations: int
    jac: JacobianLike
    dparam: FloatArray
    row_u: FloatArray
    det_sign: float
    det_log: float


def metric_dot(
    problem: ContinuationProblem, a: FloatArray, b: FloatArray, weight: float
) -> float:
    """Return inner(a_u, b_u) + weight a_p b_p for extended vectors (u, param)."""
    return float(problem.inner(a[:-1], b[:-1]) + weight * a[-1] * b[-1])


def make_state(
    problem: ContinuationProblem,
    corr: Correction,
    reference: FloatArray | None,
    weight: float,
    sign: float = 1.0,
    bordered_test: bool = True,
) -> PointState:
    """Compute the unit tangent at a corrected point and the branch-point test data.

    The tangent solves [[J, F_p], [r]] t = [0, 1] with r the metric row of `reference`
    (orientation kept: the new tangent has positive metric product with the reference),
    or r = (0, 1) when `reference` is None (tangent with increasing param, times
    `sign`). With `bordered_test` the determinant is of the matrix bordered by the new
    tangent's own row (pseudo-arclength test function); otherwise of [[J, F_p], [0, 1]],
    i.e. det J.
    """
    n = corr.u.size
    if reference is None:
        row_u, row_p = np.zeros(n), 1.0
    else:
        row_u, row_p = riesz_row(problem, reference[:-1]), weight * reference[-1]
    rhs = np.zeros(n + 1)
    rhs[-1] = 1.0
    try:
        tangent = solve(bordered_matrix(corr.jac, corr.dparam, row_u, row_p), rhs)
    except NewtonDidNotConverge as exc:
        # Exactly at a branch point (a trial point of the locator can land on it) the
        # tangent is not unique; keep the reference direction (natural continuation: the
        # parameter axis). The test determinant is then 0, which the locator takes as
        # the root. Only a pseudo-arclength start without a tangent has no fallback.
        if reference is not None:
            tangent = np.asarray(reference, dtype=float)
        elif not bordered_test:
            tangent = rhs.copy()
        else:
            raise NewtonDidNotConverge(
                f"no tangent at param={corr.param:.6g}: bordered Jacobian singular "
                "(start point at a fold or branch point? pass a tangent)"
            ) from exc
    tangent = sign * tangent / np.sqrt(metric_dot(problem, tangent, tangent, weight))
    own_row = riesz_row(problem, tangent[:-1])
    if bordered_test:
        test_matrix = bordered_matrix(
            corr.jac, corr.dparam, own_row, weight * tangent[-1]
        )
    else:
        test_matrix = bordered_matrix(corr.jac, corr.dparam, np.zeros(n), 1.0)
    det_sign, det_log = signed_log_det(test_matrix)
    return PointState(
        corr.u,
        corr.param,
        tangent,
        corr.iterations,
        corr.jac,
        corr.dparam,
        own_row,
        det_sign,
        det_log,
    )


def solve_at(
    problem: ContinuationProblem,
    u0: FloatArray,
    param: float,
    options: NewtonOptions | None = None,
) -> tuple[FloatArray, int]:
    """Solve F(u, param) = 0 at fixed `param` by Newton from `u0`: (u, iterations).

    Raises
    ------
    ValueError
        If `u0` is not a finite 1-D array or `param` is not finite.
    NewtonDidNotConverge
        As `correct`.

    Examples
    --------
    >>> from helicoseir_study.continuation import CallableProblem
    >>> sq = CallableProblem(lambda u, p: u**2 - p, lambda u, p: np.diag(2 * u),
    ...                      lambda u, p: -np.ones(1))
    >>> u, _ = solve_at(sq, np.array([1.0]), 2.0)
    >>> bool(abs(u[0] - np.sqrt(2.0)) < 1e-9)  # residual tol 1e-10
    True
    """
    u = np.atleast_1d(np.asarray(u0, dtype=float))
    if u.ndim != 1 or not np.all(np.isfinite(u)):
        raise ValueError(f"u0 must be a finite 1-D array, got shape {u.shape}")
    if not np.isfinite(param):
        raise ValueError(f"param={param!r} must be finite")
    opts = options if options is not None else NewtonOptions.continuation()
    corr = correct(problem, u, float(param), np.zeros(u.size), 1.0, float(param), opts)
    return corr.u, corr.iterations
