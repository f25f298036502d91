"""Branch driver: `iter_branch` yields `BranchPoint`s; `continuation` collects them.

Owns step-size control (grow after easy steps, shrink after failed corrections, stop at
``ds_min``), parameter and norm bounds, the stability hook and the typing of points; the
step itself belongs to the algorithm (`PseudoArclength`, `Natural`), the location of
special points to `detection.py`.

Statuses of a `Branch`: ``completed`` (left [param_min, param_max]), ``max_steps``,
``u_norm_bound``, ``step_size_collapsed``, ``fold`` (natural continuation at a fold),
``newton_failed`` (the start point did not converge), ``error`` (the problem raised;
the message names the exception), ``interrupted`` (KeyboardInterrupt).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from helicoseir_study.continuation.arclength import PseudoArclength
from helicoseir_study.continuation.corrector import (
    PointState,
    correct,
    make_state,
    metric_dot,
)
from helicoseir_study.continuation.detection import locate_special_points
from helicoseir_study.continuation.natural import Natural
from helicoseir_study.continuation.options import ContinuationOptions
from helicoseir_study.continuation.protocol import (
    ContinuationError,
    ContinuationProblem,
    FloatArray,
    NewtonDidNotConverge,
    validate_problem,
)

logger = logging.getLogger(__name__)

PointType = Literal["regular", "fold", "branch_point", "stability_change", "endpoint"]
Algorithm = PseudoArclength | Natural


@dataclass(frozen=True)
class BranchPoint:
    """One point of a branch.

    Attributes
    ----------
    u : (n,) ndarray -- solution
    param : float
    tangent : (n + 1,) ndarray -- unit tangent in the algorithm's metric; last: dparam
    ds : float -- step that led here (0 at the start; distance s for special points)
    newton_iterations : int
    record : dict[str, float] -- the problem's `record(u, param)` ({} without it)
    n_unstable : int or None -- from the problem's stability hook, None without it
    eigenvalues : ndarray or None -- eigenvalues or multipliers from the stability hook
    point_type : {'regular', 'fold', 'branch_point', 'stability_change', 'endpoint'}
    """

    u: FloatArray
    param: float
    tangent: FloatArray
    ds: float
    newton_iterations: int
    record: dict[str, float]
    n_unstable: int | None
    eigenvalues: np.ndarray | None
    point_type: PointType


@dataclass
class Branch:
    """The points of a branch in order, with how it ended."""

    points: list[BranchPoint] = field(default_factory=list)
    status: str = "completed"
    message: str = ""

    def __len__(self) -> int:
        return len(self.points)

    def __iter__(self) -> Iterator[BranchPoint]:
        return iter(self.points)

    def __getitem__(self, index: int) -> BranchPoint:
        return self.points[index]

    @property
    def params(self) -> FloatArray:
        """(n_points,) parameters."""
        return np.array([p.param for p in self.points])

    @property
    def states(self) -> FloatArray:
        """(n_points, n) solutions."""
        return np.array([p.u for p in self.points])

    @property
    def n_unstable(self) -> np.ndarray:
        """(n_points,) unstable counts, -1 where unknown."""
        return np.array(
            [-1 if p.n_unstable is None else p.n_unstable for p in self.points]
        )

    @property
    def point_types(self) -> list[str]:
        """Point type of every point, in order."""
        return [p.point_type for p in self.points]

    def eigenvalue_table(self) -> np.ndarray:
        """(n_points, n_max) complex eigenvalues or multipliers, NaN where absent."""
        width = max((np.size(p.eigenvalues) for p in self.points), default=0)
        table = np.full((len(self.points), width), np.nan, dtype=complex)
        for i, p in enumerate(self.points):
            if p.eigenvalues is not None:
                values = np.ravel(p.eigenvalues)
                table[i, : values.size] = values
        return table

    def special_points(self, point_type: str | None = None) -> list[BranchPoint]:
        """Return the points of `point_type` (default: all but regular and ends)."""
        if point_type is None:
            return [
                p for p in self.points if p.point_type not in ("regular", "endpoint")
            ]
        return [p for p in self.points if p.point_type == point_type]

    def recorded(self, key: str) -> FloatArray:
        """(n_points,) values of a recorded quantity (NaN where absent)."""
        return np.array([p.record.get(key, np.nan) for p in self.points])


def resolve_algorithm(algorithm: Algorithm | str | None) -> Algorithm:
    """Return an algorithm object from an instance or 'arclength' / 'natural'."""
    if algorithm is None or algorithm in ("arclength", "pseudo_arclength"):
        return PseudoArclength()
    if algorithm == "natural":
        return Natural()
    if isinstance(algorithm, PseudoArclength | Natural):
        return algorithm
    raise ValueError(
        f"algorithm={algorithm!r} is invalid; allowed: PseudoArclength(), Natural(), "
        "'arclength', 'natural'"
    )


def _stability(
    problem: ContinuationProblem, state: PointState
) -> tuple[int | None, object]:
    hook = getattr(problem, "stability", None)
    if hook is None:
        return None, None
    result = hook(state.u, state.param)
    if result is None:
        return None, None
    n_unstable, values = result
    return int(n_unstable), np.asarray(values)


def _point(
    problem: ContinuationProblem,
    state: PointState,
    ds: float,
    point_type: PointType,
    stability: tuple[int | None, object] | None = None,
) -> BranchPoint:
    hook = getattr(problem, "record", None)
    record = dict(hook(state.u, state.param)) if hook is not None else {}
    n_unstable, values = (
        stability if stability is not None else _stability(problem, state)
    )
    return BranchPoint(
        u=state.u.copy(),
        param=state.param,
        tangent=state.tangent.copy(),
        ds=ds,
        newton_iterations=state.iterations,
        record=record,
        n_unstable=n_unstable,
        eigenvalues=values,
        point_type=point_type,
    )


def _validate_start(
    u0: Sequence[float] | FloatArray, param0: float, tangent: FloatArray | None
) -> tuple[FloatArray, float, FloatArray | None]:
    u = np.atleast_1d(np.asarray(u0, dtype=float))
    if u.ndim != 1 or not np.all(np.isfinite(u)):
        raise ValueError(f"u0 must be a finite 1-D array, got shape {u.shape}")
    if not math.isfinite(float(param0)):
        raise ValueError(f"param0={param0!r} must be finite")
    if tangent is not None:
        tangent = np.asarray(tangent, dtype=float)
        if tangent.shape != (u.size + 1,) or not np.any(tangent):
            raise ValueError(
                f"tangent must be a nonzero ({u.size + 1},) array (u, then param), "
                f"got shape {tangent.shape}"
            )
    return u, float(param0), tangent


def _crossing(
    problem: ContinuationProblem,
    algorithm: Algorithm,
    start: PointState,
    end: PointState,
    bound: float,
    options: ContinuationOptions,
) -> PointState | None:
    """Correct at param = bound from the interpolated guess; None if that fails."""
    frac = (bound - start.param) / (end.param - start.param)
    guess = start.u + frac * (end.u - start.u)
    try:
        corr = correct(
            problem, guess, bound, np.zeros(guess.size), 1.0, bound, options.newton
        )
    except NewtonDidNotConverge:
        return None
    return make_state(
        problem,
        corr,
        start.tangent,
        algorithm.param_weight,
        1.0,
        bordered_test=isinstance(algorithm, PseudoArclength),
    )


def iter_branch(
    problem: ContinuationProblem,
    algorithm: Algorithm | str | None = None,
    options: ContinuationOptions | None = None,
    *,
    u0: Sequence[float] | FloatArray,
    param0: float,
    tangent: FloatArray | None = None,
) -> Iterator[BranchPoint]:
    """Yield the points of the branch through (u0, param0), special points included.

    Parameters
    ----------
    problem : ContinuationProblem
    algorithm : PseudoArclength, Natural, 'arclength' or 'natural' (default arclength)
    options : ContinuationOptions
    u0 : (n,) array_like -- initial guess, corrected first
    param0 : float
    tangent : (n + 1,) ndarray, optional
        Start direction (u part, then param); default: increasing param times
        `options.direction`. Needed to start at a fold.

    Yields
    ------
    BranchPoint
        The start ('endpoint'), then each step's special points (sorted) and its point.

    Returns
    -------
    (status, message) as the generator's return value, read by `continuation`.

    Raises
    ------
    NewtonDidNotConverge, StepSizeCollapsed, FoldReached
        After the points computed so far have been yielded; `continuation` turns them
        (and any exception from the problem) into the Branch status.

    Examples
    --------
    >>> from helicoseir_study.continuation import CallableProblem, ContinuationOptions
    >>> line = CallableProblem(lambda u, p: u - 2 * p, lambda u, p: np.eye(1),
    ...                        lambda u, p: -2 * np.ones(1))
    >>> pts = iter_branch(line, "natural", ContinuationOptions(ds=0.1, max_steps=2),
    ...                   u0=[0.0], param0=0.0)
    >>> [(round(p.param, 12), p.point_type) for p in pts]
    [(0.0, 'endpoint'), (0.1, 'regular'), (0.2, 'endpoint')]
    """
    validate_problem(problem)
    algo = resolve_algorithm(algorithm)
    opts = options if options is not None else ContinuationOptions()
    if not isinstance(opts, ContinuationOptions):
        raise TypeError(f"options={opts!r} must be a ContinuationOptions")
    u, param, tangent = _validate_start(u0, param0, tangent)
    if not opts.param_min <= param <= opts.param_max:
        raise ValueError(
            f"param0={param} is outside [param_min, param_max] = "
            f"[{opts.param_min}, {opts.param_max}]"
        )
    state = algo.start(problem, u, param, tangent, opts)
    stab = _stability(problem, state)
    yield _point(problem, state, 0.0, "endpoint", stab)

    def count(st: PointState) -> int | None:
        return _stability(problem, st)[0]

    cos_min = math.cos(opts.max_tangent_angle)
    ds = opts.ds
    for step in range(1, opts.max_steps + 1):
        new, ds = _accepted_step(problem, algo, state, ds, opts, cos_min, step)
        new_stab = _stability(problem, new)
        bound = None
        if new.param > opts.param_max:
            bound = opts.param_max
        elif new.param < opts.param_min:
            bound = opts.param_min
        end = new
        if bound is not None:
            crossing = _crossing(problem, algo, state, new, bound, opts)
            if crossing is not None:
                end, new_stab = crossing, _stability(problem, crossing)
        specials = locate_special_points(
            algo, problem, state, new, ds, opts, count, stab[0], new_stab[0]
        )
        for sp in specials:
            if bound is None or (
                min(state.param, bound) <= sp.state.param <= max(state.param, bound)
            ):
                yield _point(problem, sp.state, sp.s, sp.point_type)  # type: ignore[arg-type]
        u_norm = math.sqrt(max(problem.inner(end.u, end.u), 0.0))
        if bound is not None:
            yield _point(problem, end, ds, "endpoint", new_stab)
            return (
                "completed",
                f"param left [{opts.param_min}, {opts.param_max}] at {bound}",
            )
        if u_norm > opts.u_norm_max:
            yield _point(problem, end, ds, "endpoint", new_stab)
            return (
                "u_norm_bound",
                f"|u| = {u_norm:.4g} > u_norm_max = {opts.u_norm_max}",
            )
        last = step == opts.max_steps
        yield _point(problem, end, ds, "endpoint" if last else "regular", new_stab)
        if new.iterations <= opts.easy_iterations:
            ds = min(ds * opts.grow_factor, opts.ds_max)
        state, stab = new, new_stab
    return "max_steps", f"max_steps={opts.max_steps} reached at param={state.param:.6g}"


def _accepted_step(
    problem: ContinuationProblem,
    algo: Algorithm,
    state: PointState,
    ds: float,
    opts: ContinuationOptions,
    cos_min: float,
    step: int,
) -> tuple[PointState, float]:
    """Return the next corrected point and the step size it took.

    A step whose corrector fails, or whose tangent turns by more than
    max_tangent_angle (while ds can still shrink), is retried with ds shrunk.

    Raises
    ------
    StepSizeCollapsed (or the algorithm's collapse error)
        When ds falls below ds_min.
    """
    while True:
        try:
            new = algo.correct_at(problem, state, ds, opts)
            cos = metric_dot(problem, state.tangent, new.tangent, algo.param_weight)
            if cos < cos_min and ds * opts.shrink_factor >= opts.ds_min:
                angle = math.degrees(math.acos(max(cos, -1.0)))
                raise NewtonDidNotConverge(f"tangent turned by {angle:.1f} deg")
            return new, ds
        except NewtonDidNotConverge as exc:
            ds *= opts.shrink_factor
            logger.debug("step %d rejected (%s); ds -> %.3e", step, exc, ds)
            if ds < opts.ds_min:
                raise algo.collapse_error(state, ds, str(exc)) from exc


def continuation(
    problem: ContinuationProblem,
    algorithm: Algorithm | str | None = None,
    options: ContinuationOptions | None = None,
    *,
    u0: Sequence[float] | FloatArray,
    param0: float,
    tangent: FloatArray | None = None,
) -> Branch:
    """Run `iter_branch` to its end and collect a `Branch`; failures set its status.

    Examples
    --------
    >>> from helicoseir_study.continuation import CallableProblem, ContinuationOptions
    >>> fold = CallableProblem(lambda x, p: p + x - x**3 / 3,
    ...                        lambda x, p: np.diag(1 - x**2), lambda x, p: np.ones(1))
    >>> b = continuation(fold, "arclength", ContinuationOptions(ds=0.1, ds_max=0.2,
    ...                  param_max=1.0), u0=[-2.0], param0=-2 / 3)
    >>> b.status, round(b.special_points("fold")[0].param, 8)
    ('completed', 0.66666667)
    """
    iterator = iter_branch(
        problem, algorithm, options, u0=u0, param0=param0, tangent=tangent
    )
    return collect(iterator)


def collect(
    iterator: Iterator[BranchPoint],
    on_point: Callable[[BranchPoint], None] | None = None,
    label: str = "branch",
) -> Branch:
    """Run an `iter_branch` generator to its end and return its `Branch`.

    ``on_point`` is called with every point as it arrives (progress).  Failures set
    the status and keep the points: the generator's return value, a
    ``ContinuationError``'s status, ``interrupted`` (KeyboardInterrupt, also from
    ``on_point``), ``error`` (any other exception of the problem; a ValueError or
    TypeError before the first point is re-raised: bad input).
    """
    points = Branch()
    try:
        while True:
            point = next(iterator)
            points.points.append(point)
            if on_point is not None:
                on_point(point)
    except StopIteration as stop:
        points.status, points.message = stop.value
    except ContinuationError as exc:
        points.status, points.message = exc.status, str(exc)
    except KeyboardInterrupt:
        points.status, points.message = "interrupted", "interrupted by the user"
    except (ValueError, TypeError) as exc:
        if not points.points:
            raise
        points.status, points.message = "error", f"{type(exc).__name__}: {exc}"
    except Exception as exc:  # the problem's own failure: keep points, say what it was
        points.status, points.message = "error", f"{type(exc).__name__}: {exc}"
    logger.info(
        "%s ended: %s (%s), %d points",
        label,
        points.status,
        points.message,
        len(points),
    )
    return points
