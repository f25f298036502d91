"""Branch switching at a simple branch point, and continuation in both directions.

At a simple branch point y* the map (u, param) -> F has a two-dimensional kernel of
[J, F_p]: the tangent t* of the branch being followed and a second vector phi, found as
the null vector of the bordered matrix [[J, F_p], [t*^T W, w t*_p]] (singular there, so
phi is W-orthogonal to t*). The bifurcating branch crosses the hyperplane <phi, y - y*>
= eps transversally while the current branch only touches it to second order, so
correcting y* + eps phi on that hyperplane lands on the new branch (the "perturb along
the kernel and correct" approach; Allgower and Georg 2003, sec. 8.2; Seydel 2010, sec.
5.6.2).
"""

from __future__ import annotations

import numpy as np

from helicoseir_study.continuation.arclength import PseudoArclength
from helicoseir_study.continuation.branch import (
    Algorithm,
    Branch,
    BranchPoint,
    continuation,
    resolve_algorithm,
)
from helicoseir_study.continuation.corrector import (
    bordered_matrix,
    correct,
    make_state,
    metric_dot,
    null_vector,
    riesz_row,
)
from helicoseir_study.continuation.options import ContinuationOptions
from helicoseir_study.continuation.protocol import ContinuationProblem, FloatArray


def bifurcating_direction(
    problem: ContinuationProblem, point: BranchPoint, param_weight: float = 1.0
) -> FloatArray:
    """Return the unit kernel direction phi (u, then param) orthogonal to the tangent.

    Its largest-magnitude entry is positive.

    Parameters
    ----------
    problem : ContinuationProblem
    point : BranchPoint -- a located branch point (point_type 'branch_point')
    param_weight : float -- the arclength metric's parameter weight [1]
    """
    t = point.tangent
    jac = problem.jacobian(point.u, point.param)
    dparam = np.asarray(problem.dresidual_dparam(point.u, point.param), dtype=float)
    matrix = bordered_matrix(
        jac, dparam, riesz_row(problem, t[:-1]), param_weight * t[-1]
    )
    phi = null_vector(matrix)
    # Remove any tangent component left by the branch point's location tolerance.
    phi = phi - metric_dot(problem, phi, t, param_weight) * t
    # A deterministic sign: the largest-magnitude entry is positive, so `direction=1`
    # in `switch_branch` is reproducible.
    phi = phi * np.sign(phi[np.argmax(np.abs(phi))])
    return phi / np.sqrt(metric_dot(problem, phi, phi, param_weight))


def switch_branch(
    problem: ContinuationProblem,
    point: BranchPoint,
    options: ContinuationOptions | None = None,
    *,
    direction: int = 1,
    amplitude: float | None = None,
    param_weight: float = 1.0,
    kernel_vector: FloatArray | None = None,
) -> tuple[FloatArray, float, FloatArray]:
    """Return (u, param, tangent) of a point on the branch bifurcating at `point`.

    Parameters
    ----------
    point : BranchPoint -- the located branch point
    options : ContinuationOptions -- Newton settings; `amplitude` defaults to its `ds`
    direction : {1, -1} -- which half of the bifurcating branch (sign of phi)
    amplitude : float -- distance eps along phi [arclength metric]
    param_weight : float -- the arclength metric's parameter weight [1]
    kernel_vector : (n + 1,) ndarray, optional
        The direction phi (u part, then param) to switch along, instead of the computed
        null vector; needed where the kernel has more than one extra dimension (e.g. a
        symmetry makes the branch point multiple) and the caller knows the branch.

    Raises
    ------
    ValueError
        For a bad `direction` or `amplitude`, or if the corrected point fell back onto
        the original branch.
    NewtonDidNotConverge
        If the correction on the hyperplane fails (try a smaller amplitude).
    """
    opts = options if options is not None else ContinuationOptions()
    if direction not in (1, -1):
        raise ValueError(f"direction={direction!r} is invalid; allowed: 1 or -1")
    eps = opts.ds if amplitude is None else float(amplitude)
    if not eps > 0:
        raise ValueError(f"amplitude={amplitude!r} must be > 0")
    if kernel_vector is None:
        phi = bifurcating_direction(problem, point, param_weight)
    else:
        phi = np.asarray(kernel_vector, dtype=float)
        if phi.shape != (point.u.size + 1,) or not np.any(phi):
            raise ValueError(
                f"kernel_vector must be a nonzero ({point.u.size + 1},) array, "
                f"got shape {phi.shape}"
            )
        phi = phi / np.sqrt(metric_dot(problem, phi, phi, param_weight))
    phi = direction * phi
    row_u = riesz_row(problem, phi[:-1])
    row_p = param_weight * phi[-1]
    value = float(row_u @ point.u + row_p * point.param + eps)
    corr = correct(
        problem,
        point.u + eps * phi[:-1],
        point.param + eps * phi[-1],
        row_u,
        row_p,
        value,
        opts.newton,
    )
    state = make_state(problem, corr, phi, param_weight)
    offset = np.append(corr.u - point.u, corr.param - point.param)
    along_old = metric_dot(problem, offset, point.tangent, param_weight)
    if abs(along_old) > 0.99 * np.sqrt(
        metric_dot(problem, offset, offset, param_weight)
    ):
        raise ValueError(
            f"branch switching at param={point.param:.6g} fell back onto the "
            "original branch"
        )
    return state.u, state.param, state.tangent


def continuation_from_branch_point(
    problem: ContinuationProblem,
    point: BranchPoint,
    algorithm: Algorithm | str | None = None,
    options: ContinuationOptions | None = None,
    *,
    direction: int = 1,
    amplitude: float | None = None,
    kernel_vector: FloatArray | None = None,
) -> Branch:
    """Switch onto the bifurcating branch at `point` and continue it (one half).

    The returned branch starts at the switched point, not at the branch point itself.

    Examples
    --------
    >>> from helicoseir_study.continuation import CallableProblem, continuation
    >>> pf = CallableProblem(lambda x, l: x * (l - x**2),
    ...                      lambda x, l: np.diag(l - 3 * x**2), lambda x, l: x)
    >>> opts = ContinuationOptions(ds=0.05, param_max=1.0)
    >>> trivial = continuation(pf, "arclength", opts, u0=[0.0], param0=-1.0)
    >>> bp = trivial.special_points("branch_point")[0]
    >>> new = continuation_from_branch_point(pf, bp, "arclength", opts)
    >>> new.status, round(float(abs(new[-1].u[0])), 10)
    ('completed', 1.0)
    """
    algo = resolve_algorithm(algorithm)
    weight = algo.param_weight if isinstance(algo, PseudoArclength) else 1.0
    u, param, tangent = switch_branch(
        problem,
        point,
        options,
        direction=direction,
        amplitude=amplitude,
        param_weight=weight,
        kernel_vector=kernel_vector,
    )
    return continuation(problem, algo, options, u0=u, param0=param, tangent=tangent)


def continuation_both_directions(
    problem: ContinuationProblem,
    algorithm: Algorithm | str | None = None,
    options: ContinuationOptions | None = None,
    *,
    u0: FloatArray,
    param0: float,
    tangent: FloatArray | None = None,
) -> tuple[Branch, Branch]:
    """Continue from (u0, param0) along +tangent and -tangent: (forward, backward).

    Without a tangent, forward is increasing param times `options.direction`.
    """
    opts = options if options is not None else ContinuationOptions()
    if tangent is None:
        forward = continuation(problem, algorithm, opts, u0=u0, param0=param0)
        if not forward.points:
            return forward, forward
        tangent = forward.points[0].tangent
    else:
        forward = continuation(
            problem, algorithm, opts, u0=u0, param0=param0, tangent=tangent
        )
    backward = continuation(
        problem, algorithm, opts, u0=u0, param0=param0, tangent=-np.asarray(tangent)
    )
    return forward, backward
