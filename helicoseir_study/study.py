"""The helicoseir study: branches of rotating-chain quasi-equilibria versus omega.

Starts on the straight hanging chain at a small omega, follows it to ``omega_max``
(pseudo-arclength), locates its branch points omega_1, omega_2, ... (sign changes of the
bordered determinant, Brent), switches onto the nontrivial branch born at each requested
omega_n and follows it to ``omega_max``.  Stability: in-plane from the rotating-plane
linearization (direct method) or the Floquet multipliers of the shooting map (shooting
method); against all 3D motion, Coriolis included, from the gyroscopic eigenproblem of the
3D cable model about each planar shape.

This module owns the study's options and driver; the chain model lives in
:mod:`helicoseir_study.chain`, the Dataset layout in :mod:`helicoseir_study.results`.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import xarray as xr

from helicoseir_study.chain import (
    ChainEquilibrium,
    ChainModel,
    ChainParameters,
    chain_shooting_problem,
    gyroscopic_stability,
)
from helicoseir_study.continuation import (
    Branch,
    BranchPoint,
    ContinuationError,
    ContinuationOptions,
    NewtonOptions,
    PseudoArclength,
    iter_branch,
    switch_branch,
)
from helicoseir_study.results import StudyBranch, build_dataset

logger = logging.getLogger(__name__)

Method = Literal["direct", "shooting"]
ProgressCallback = Callable[[str, BranchPoint], None]


@dataclass(frozen=True)
class StudyOptions:
    """Options of the helicoseir study.

    Parameters
    ----------
    modes : tuple of int -- nontrivial branches to follow (n >= 1: born at omega_n)
    method : {"direct", "shooting"} -- equilibrium solve in the rotating frame, or fixed
        point of the rotating-frame flow map
    omega_max : float, optional -- end of every branch [rad s-1]; default
        5 sqrt(g / L) (beyond Kolodner's omega_3 = 4.33 sqrt(g / L))
    omega_start : float, optional -- start on the straight chain [rad s-1]; default
        0.2 sqrt(g / L)
    stability_3d : bool -- gyroscopic stability of every point with the 3D cable model
    ds_max : float -- largest continuation step in the dimensionless metric (shape per
        node in units of L, omega in units of sqrt(g / L))
    shooting_period : float, optional -- T of the shooting map [s]; default
        0.5 sqrt(L / g)
    shooting_steps : int -- backward Euler steps per T
    newton_tol : float -- residual tolerance relative to the chain's weight mu g L [1]
    """

    modes: tuple[int, ...] = (1, 2, 3)
    method: Method = "direct"
    omega_max: float | None = None
    omega_start: float | None = None
    stability_3d: bool = True
    ds_max: float = 0.15
    shooting_period: float | None = None
    shooting_steps: int = 4
    newton_tol: float = 1e-9
    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        modes = tuple(self.modes)
        if not modes or any(
            isinstance(m, bool) or not isinstance(m, int | np.integer) or m < 1
            for m in modes
        ):
            raise ValueError(f"StudyOptions: modes must be integers >= 1, got {self.modes!r}")
        object.__setattr__(self, "modes", tuple(sorted(set(int(m) for m in modes))))
        if self.method not in ("direct", "shooting"):
            raise ValueError(
                f"StudyOptions: method must be 'direct' or 'shooting', got {self.method!r}"
            )
        for name in ("omega_max", "omega_start", "shooting_period"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ValueError(f"StudyOptions: {name} must be > 0, got {v!r}")
        if not (math.isfinite(self.ds_max) and self.ds_max > 0):
            raise ValueError(f"StudyOptions: ds_max must be > 0, got {self.ds_max!r}")
        if not (isinstance(self.shooting_steps, int) and self.shooting_steps >= 1):
            raise ValueError(
                f"StudyOptions: shooting_steps must be >= 1, got {self.shooting_steps!r}"
            )
        if not (math.isfinite(self.newton_tol) and self.newton_tol > 0):
            raise ValueError(f"StudyOptions: newton_tol must be > 0, got {self.newton_tol!r}")


class _ScaledProblem:
    """The chain problem with a dimensionless arclength metric (divides by L^2)."""

    def __init__(self, problem: Any, length: float, n_coordinates: int | None = None):
        self.problem = problem
        self.scale = 1.0 / length**2
        self.n_coordinates = n_coordinates

    def residual(self, u, param):
        return self.problem.residual(u, param)

    def jacobian(self, u, param):
        return self.problem.jacobian(u, param)

    def dresidual_dparam(self, u, param):
        return self.problem.dresidual_dparam(u, param)

    def inner(self, a, b):
        if self.n_coordinates is None:
            return self.scale * self.problem.inner(a, b)
        # Shooting: unknowns (q, v); the metric weighs the shape part only, per node
        # like the direct problem, plus velocities in units of L sqrt(g / L).
        return self.scale * float(np.dot(a, b)) / self.n_coordinates

    def record(self, u, param):
        return self.problem.record(u, param)

    def stability(self, u, param):
        return self.problem.stability(u, param)


def _collect(
    points: Any, label: str, progress: ProgressCallback | None
) -> Branch:
    """Run an ``iter_branch`` generator to its end, reporting each point."""
    branch = Branch()
    try:
        while True:
            point = next(points)
            branch.points.append(point)
            if progress is not None:
                progress(label, point)
    except StopIteration as stop:
        branch.status, branch.message = stop.value
    except ContinuationError as exc:
        branch.status, branch.message = exc.status, str(exc)
    logger.info("%s: %s (%s), %d points", label, branch.status, branch.message,
                len(branch))
    return branch


def _problem(chain: ChainModel, options: StudyOptions) -> tuple[Any, Callable]:
    """Return (continuation problem, map unknowns -> free coordinates q)."""
    params = chain.params
    if options.method == "direct":
        return _ScaledProblem(ChainEquilibrium(chain), params.length), lambda u: u
    period = options.shooting_period or 0.5 / params.omega_scale
    shooting = chain_shooting_problem(chain, period, options.shooting_steps)
    n = chain.n_dof
    return _ScaledProblem(shooting, params.length, chain.n_nodes), lambda u: u[:n]


def run_study(
    params: ChainParameters | None = None,
    options: StudyOptions | None = None,
    progress: ProgressCallback | None = None,
) -> xr.Dataset:
    """Compute the branches of the rotating chain and return them as a Dataset.

    Parameters
    ----------
    params : ChainParameters -- the chain (``model`` "2d": planar beam; "3d": spatial
        cable restricted to its invariant plane y = 0 for the continuation)
    options : StudyOptions
    progress : callable (branch label, BranchPoint) -> None, optional

    Returns
    -------
    xarray.Dataset -- see :func:`helicoseir_study.results.build_dataset`

    Examples
    --------
    >>> ds = run_study(ChainParameters(n_elements=4),
    ...                StudyOptions(modes=(1,), stability_3d=False, omega_max=4.5))
    >>> int(ds.sizes["branch"]), round(float(ds.attrs["bifurcation_omega"][0]), 1)
    (2, 3.8)
    """
    params = ChainParameters() if params is None else params
    options = StudyOptions() if options is None else options
    if not isinstance(params, ChainParameters):
        raise TypeError(f"run_study: params must be ChainParameters, got {params!r}")
    if not isinstance(options, StudyOptions):
        raise TypeError(f"run_study: options must be StudyOptions, got {options!r}")
    t0 = time.perf_counter()
    scale = params.omega_scale
    omega_max = options.omega_max or 5.0 * scale
    omega_start = options.omega_start or 0.2 * scale
    if omega_start >= omega_max:
        raise ValueError(
            f"run_study: omega_start={omega_start!r} must be below omega_max={omega_max!r}"
        )
    chain = ChainModel(params, planar=params.model == "3d")
    problem, to_q = _problem(chain, options)
    algo = PseudoArclength(param_weight=1.0 / scale**2)
    weight = params.mu * params.gravity * params.length
    cont = ContinuationOptions(
        ds=min(0.05, options.ds_max),
        ds_min=1e-6,
        ds_max=options.ds_max,
        max_steps=2000,
        param_min=0.5 * omega_start,
        param_max=omega_max,
        # Branch points of the straight chain are about 1.5 sqrt(g / L) apart; a step
        # below that keeps one sign change per step.
        locate_tol=1e-9,
        newton=NewtonOptions(tol=options.newton_tol * weight, max_iter=12),
    )
    u0 = chain.straight_state()
    if options.method == "shooting":
        u0 = np.concatenate([u0, np.zeros(chain.n_dof)])
    trivial = _collect(
        iter_branch(problem, algo, cont, u0=u0, param0=omega_start),
        "straight chain", progress,
    )
    branch_points = trivial.special_points("branch_point")
    bif = np.array([p.param for p in branch_points])
    branches = [StudyBranch(0, trivial, "")]
    for mode in options.modes:
        if mode > len(branch_points):
            msg = (f"mode {mode}: only {len(branch_points)} branch points below "
                   f"omega_max={omega_max:.6g} rad/s")
            logger.warning(msg)
            branches.append(StudyBranch(mode, Branch(status="not_found", message=msg), msg))
            continue
        bp = branch_points[mode - 1]
        label = f"branch {mode}"
        try:
            u, param, tangent = switch_branch(
                problem, bp, cont, amplitude=0.02, param_weight=algo.param_weight
            )
        except (ContinuationError, ValueError) as exc:
            msg = f"switching at omega_{mode}={bp.param:.6g} failed: {exc}"
            branches.append(StudyBranch(mode, Branch(status="switch_failed", message=msg), msg))
            continue
        # The pitchfork is supercritical in omega (Kolodner: the n-th shape exists
        # for omega > omega_n), so follow the half with increasing omega.
        if tangent[-1] < 0:
            tangent = -tangent
        branch = _collect(
            iter_branch(problem, algo, cont, u0=u, param0=param, tangent=tangent),
            label, progress,
        )
        branches.append(StudyBranch(mode, branch, ""))
    stats: dict[str, Any] = {"wall_time_continuation": time.perf_counter() - t0}
    chain3d = None
    if options.stability_3d:
        t1 = time.perf_counter()
        chain3d = chain if params.model == "3d" and not chain.planar else ChainModel(
            params.with_model("3d"))
    results = []
    for sb in branches:
        q_free = [to_q(p.u) for p in sb.branch]
        q_full = [chain.model.expand(q) for q in q_free]
        stab3 = None
        if chain3d is not None:
            stab3 = []
            for q, p in zip(q_full, sb.branch, strict=True):
                q3 = chain.embed_3d(q) if chain.dim == 2 else q
                stab3.append(gyroscopic_stability(
                    chain3d, q3[chain3d.model.elim.free], p.param))
        results.append((sb, np.array(q_full) if q_full else None, stab3))
    if chain3d is not None:
        stats["wall_time_stability_3d"] = time.perf_counter() - t1
    stats["wall_time"] = time.perf_counter() - t0
    return build_dataset(chain, results, bif, params, options, stats)


def located_bifurcations(
    params: ChainParameters,
    omega_max: float,
    method: Method = "direct",
    omega_start: float | None = None,
) -> np.ndarray:
    """Return the branch points of the straight chain below omega_max [rad s-1].

    Follows only the straight chain (no switching), with the study's continuation.
    """
    options = StudyOptions(modes=(1,), method=method, omega_max=omega_max,
                           omega_start=omega_start, stability_3d=False)
    chain = ChainModel(params, planar=params.model == "3d")
    problem, _ = _problem(chain, options)
    scale = params.omega_scale
    algo = PseudoArclength(param_weight=1.0 / scale**2)
    start = omega_start or 0.2 * scale
    cont = ContinuationOptions(
        ds=0.05, ds_min=1e-6, ds_max=options.ds_max, max_steps=2000,
        param_min=0.5 * start, param_max=omega_max, locate_tol=1e-10,
        newton=NewtonOptions(tol=options.newton_tol * params.mu * params.gravity
                             * params.length, max_iter=12),
    )
    u0 = chain.straight_state()
    if method == "shooting":
        u0 = np.concatenate([u0, np.zeros(chain.n_dof)])
    trivial = _collect(iter_branch(problem, algo, cont, u0=u0, param0=start),
                       "straight chain", None)
    return np.array([p.param for p in trivial.special_points("branch_point")])


def study_summary(ds: xr.Dataset) -> dict[str, Any]:
    """Return a JSON-ready summary: located bifurcation omegas, branch ends, timing."""
    out: dict[str, Any] = {
        "bifurcation_omega": [float(w) for w in np.atleast_1d(ds.attrs["bifurcation_omega"])],
        "kolodner_omega": [float(w) for w in np.atleast_1d(ds.attrs["kolodner_omega"])],
        "omega_scale": float(ds.attrs["omega_scale"]),
        "wall_time": float(ds.attrs["wall_time"]),
        "branches": [],
    }
    for b in range(ds.sizes["branch"]):
        sub = ds.isel(branch=b)
        n = int(sub["n_points"])
        entry = {"mode": int(sub["mode"]), "status": str(sub["status"].values),
                 "n_points": n}
        if n:
            last = sub.isel(point=n - 1)
            entry.update(omega_end=float(last["omega"]),
                         free_end_radius_end=float(last["free_end_radius"]),
                         stable_end=int(last["stable"]))
        out["branches"].append(entry)
    return out


def default_modes(values: Sequence[int] | None) -> tuple[int, ...]:
    """Return the modes to follow (default 1, 2, 3)."""
    return (1, 2, 3) if not values else tuple(int(v) for v in values)
