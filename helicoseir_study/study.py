"""The helicoseir study: branches of rotating-chain quasi-equilibria versus omega.

Starts on the straight hanging chain at a small omega, follows it to ``omega_max``
(pseudo-arclength), locates its branch points omega_1, omega_2, ... (sign changes of the
bordered determinant, Brent), switches onto the nontrivial branch born at each requested
omega_n and follows it to ``omega_max``.  Stability: in-plane from the rotating-plane
linearization (direct method) or the Floquet multipliers of the shooting map (shooting
method); against all 3D motion, Coriolis included, from the gyroscopic eigenproblem of
the 3D cable model about each planar shape.

This module owns the study's options and driver; the chain model lives in
:mod:`helicoseir_study.chain`, the Dataset layout in :mod:`helicoseir_study.results`.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any, Literal

import numpy as np
import xarray as xr

from ancf_core.solvers.newton import NewtonOptions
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
    PseudoArclength,
    collect,
    iter_branch,
    switch_branch,
)
from helicoseir_study.damped_stability import (
    DampedChainStability,
    DampingModels,
    add_damped_stability,
)
from helicoseir_study.inertial import InertialChainShooting
from helicoseir_study.results import StudyBranch, build_dataset
from helicoseir_study.shooting import one_blas_thread

logger = logging.getLogger(__name__)

#: Corrector iterations of an inertial-frame point (chord iterations on the previous
#: point's Jacobian, each a flow without sensitivities), and the count up to which a
#: step counts as easy (the next step grows).
INERTIAL_MAX_ITERATIONS = 20
INERTIAL_EASY_ITERATIONS = 5
#: Stability changes on an inertial branch are located to this dimensionless
#: arclength (omega to ~1e-4 sqrt(g/L)): far below the scheme's O(h^2) shift of the
#: branch (~1e-3 L at 64 steps per revolution), each bisection a corrected point.
INERTIAL_LOCATE_TOL = 1e-4

Method = Literal["direct", "shooting"]
Frame = Literal["rotating", "inertial"]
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
    frame : {"rotating", "inertial"} -- shooting only: the fixed point of the
        rotating-frame flow over any T (backward Euler; its fixed points are exactly
        the equilibria), or of the unmodified 3D model over one revolution
        T = 2 pi / omega in the inertial frame (``model="3d"``;
        :mod:`helicoseir_study.inertial`).  The inertial study locates the branch
        points and switches branches with the direct method (the straight chain is
        not a relative equilibrium with a phase to fix: omega only sets T there),
        then follows each nontrivial branch by inertial shooting from
        ``inertial_start`` above omega_n; its stability is the Floquet stability of
        the full 3D chain (multipliers over T; the straight chain's are exp(s T) of
        the gyroscopic eigenvalues).
    inertial_steps : int -- generalized-alpha steps per revolution (inertial frame)
    inertial_segments : int -- multiple-shooting segments per revolution
    inertial_start : float -- the inertial branch starts at the first direct point
        with omega >= (1 + inertial_start) omega_n [1]: close to omega_n the discrete
        flow's O(h^2) shift of the branch point matters
    damping : DampingModels, optional -- with ``stability_3d``, also the 3D stability
        with these damping models (strain-rate: rotating frame; air drag: inertial),
        :mod:`helicoseir_study.damped_stability`; the Dataset then holds
        ``stable_damped`` and attrs ``stability_verdict`` (which stability applies)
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
    frame: Frame = "rotating"
    inertial_steps: int = 64
    inertial_segments: int = 1
    inertial_start: float = 0.02
    damping: DampingModels | None = None

    def __post_init__(self) -> None:
        modes = tuple(self.modes)
        if not modes or any(
            isinstance(m, bool) or not isinstance(m, int | np.integer) or m < 1
            for m in modes
        ):
            raise ValueError(
                f"StudyOptions: modes must be integers >= 1, got {self.modes!r}"
            )
        object.__setattr__(self, "modes", tuple(sorted(set(int(m) for m in modes))))
        if self.method not in ("direct", "shooting"):
            raise ValueError(
                "StudyOptions: method must be 'direct' or 'shooting', "
                f"got {self.method!r}"
            )
        for name in ("omega_max", "omega_start", "shooting_period"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ValueError(f"StudyOptions: {name} must be > 0, got {v!r}")
        if not (math.isfinite(self.ds_max) and self.ds_max > 0):
            raise ValueError(f"StudyOptions: ds_max must be > 0, got {self.ds_max!r}")
        if not (isinstance(self.shooting_steps, int) and self.shooting_steps >= 1):
            raise ValueError(
                "StudyOptions: shooting_steps must be >= 1, "
                f"got {self.shooting_steps!r}"
            )
        if not (math.isfinite(self.newton_tol) and self.newton_tol > 0):
            raise ValueError(
                f"StudyOptions: newton_tol must be > 0, got {self.newton_tol!r}"
            )
        if self.frame not in ("rotating", "inertial"):
            raise ValueError(
                "StudyOptions: frame must be 'rotating' or 'inertial', "
                f"got {self.frame!r}"
            )
        if self.frame == "inertial" and self.method != "shooting":
            raise ValueError(
                "StudyOptions: frame='inertial' needs method='shooting' "
                f"(got method={self.method!r})"
            )
        for name in ("inertial_steps", "inertial_segments"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
                raise ValueError(f"StudyOptions: {name} must be >= 1, got {v!r}")
        if self.inertial_steps % self.inertial_segments:
            raise ValueError(
                f"StudyOptions: inertial_steps={self.inertial_steps} must be a "
                f"multiple of inertial_segments={self.inertial_segments}"
            )
        if self.damping is not None and not isinstance(self.damping, DampingModels):
            raise ValueError(
                f"StudyOptions: damping must be DampingModels, got {self.damping!r}"
            )
        if not (math.isfinite(self.inertial_start) and 0 < self.inertial_start < 1):
            raise ValueError(
                "StudyOptions: inertial_start must be in (0, 1), "
                f"got {self.inertial_start!r}"
            )


class _ScaledProblem:
    """The chain problem with a dimensionless arclength metric (divides by L^2)."""

    def __init__(self, problem: Any, length: float, n_coordinates: int | None = None):
        self.problem = problem
        self.scale = 1.0 / length**2
        self.n_coordinates = n_coordinates
        self.reuse_jacobian = bool(getattr(problem, "reuse_jacobian", False))
        if n_coordinates is None and hasattr(problem, "metric_row"):
            self.metric_row = lambda a: self.scale * problem.metric_row(a)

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


def _collect(points: Any, label: str, progress: ProgressCallback | None) -> Branch:
    """Run an ``iter_branch`` generator to its end, reporting each point."""
    report = None if progress is None else (lambda point: progress(label, point))
    return collect(points, report, label)


def _problem(chain: ChainModel, options: StudyOptions) -> tuple[Any, Callable]:
    """Return (continuation problem, map unknowns -> free coordinates q)."""
    params = chain.params
    if options.method == "direct":
        return _ScaledProblem(ChainEquilibrium(chain), params.length), lambda u: u
    period = options.shooting_period or 0.5 / params.omega_scale
    shooting = chain_shooting_problem(chain, period, options.shooting_steps)
    n = chain.n_dof
    return _ScaledProblem(shooting, params.length, chain.n_nodes), lambda u: u[:n]


def newton_tolerance(params: ChainParameters, options: StudyOptions) -> float:
    """Return the residual tolerance [N]: newton_tol mu g L above the round-off floor.

    (For shooting the residual is a state difference: 0.1 newton_tol L [m, m s-1].)

    The elastic forces carry a round-off of about eps EA per coordinate (EA up to 1e7
    times the weight for the inextensible limit), so 100 eps EA is added to the
    tolerance relative to the weight.
    """
    weight = params.mu * params.gravity * params.length
    if options.method == "shooting":
        # The shooting residual Phi_T(x0) - x0 is in m and m/s, about h^2 / mu l times
        # the force residual: a tenth of newton_tol L puts it below the direct one.
        return 0.1 * options.newton_tol * params.length
    return options.newton_tol * weight + 100.0 * np.finfo(float).eps * params.EA


@dataclass
class _Setup:
    chain: ChainModel
    problem: Any
    to_q: Callable[[np.ndarray], np.ndarray]
    algo: PseudoArclength
    cont: ContinuationOptions
    omega_start: float
    omega_max: float


def _setup(params: ChainParameters, options: StudyOptions) -> _Setup:
    scale = params.omega_scale
    omega_max = options.omega_max or 5.0 * scale
    omega_start = options.omega_start or 0.2 * scale
    if omega_start >= omega_max:
        raise ValueError(
            f"run_study: omega_start={omega_start!r} must be below "
            f"omega_max={omega_max!r}"
        )
    chain = ChainModel(params, planar=params.model == "3d")
    problem, to_q = _problem(chain, options)
    cont = ContinuationOptions(
        ds=min(0.05, options.ds_max),
        ds_min=1e-6,
        ds_max=options.ds_max,
        max_steps=2000,
        param_min=0.5 * omega_start,
        param_max=omega_max,
        # Branch points are located to 1e-9 in the dimensionless arclength, i.e. to
        # ~1e-9 sqrt(g / L) in omega on the straight chain.
        locate_tol=1e-9,
        newton=NewtonOptions.continuation(
            tol=newton_tolerance(params, options), max_iter=12
        ),
    )
    algo = PseudoArclength(param_weight=1.0 / scale**2)
    return _Setup(chain, problem, to_q, algo, cont, omega_start, omega_max)


def _follow_straight(
    setup: _Setup, method: Method, progress: ProgressCallback | None
) -> Branch:
    u0 = setup.chain.straight_state()
    if method == "shooting":
        u0 = np.concatenate([u0, np.zeros(setup.chain.n_dof)])
    return _collect(
        iter_branch(
            setup.problem, setup.algo, setup.cont, u0=u0, param0=setup.omega_start
        ),
        "straight chain",
        progress,
    )


def _follow_mode(
    setup: _Setup, bp: BranchPoint, mode: int, progress: ProgressCallback | None
) -> StudyBranch:
    try:
        u, param, tangent = switch_branch(
            setup.problem,
            bp,
            setup.cont,
            amplitude=0.02,
            param_weight=setup.algo.param_weight,
        )
    except (ContinuationError, ValueError) as exc:
        msg = f"switching at omega_{mode}={bp.param:.6g} failed: {exc}"
        return StudyBranch(mode, Branch(status="switch_failed", message=msg), msg)
    except KeyboardInterrupt:
        msg = "interrupted by the user (branch switching)"
        return StudyBranch(mode, Branch(status="interrupted", message=msg), msg)
    # The pitchfork is supercritical in omega (Kolodner: the n-th shape exists for
    # omega > omega_n), so follow the half with increasing omega.
    if tangent[-1] < 0:
        tangent = -tangent
    branch = _collect(
        iter_branch(
            setup.problem, setup.algo, setup.cont, u0=u, param0=param, tangent=tangent
        ),
        f"branch {mode}",
        progress,
    )
    return StudyBranch(mode, branch, "")


def _follow_inertial(
    setup: _Setup,
    planar: StudyBranch,
    bp: BranchPoint,
    chain3d: ChainModel,
    options: StudyOptions,
    progress: ProgressCallback | None,
) -> tuple[StudyBranch, InertialChainShooting | None]:
    """Follow the branch by inertial-frame shooting from a point of its direct run."""
    mode = planar.mode
    target = (1.0 + options.inertial_start) * bp.param
    start = next((p for p in planar.branch if p.param >= target), None)
    if start is None:
        msg = (
            f"mode {mode}: the direct branch ({planar.branch.status}) does not reach "
            f"omega={target:.6g} rad/s to start the inertial shooting"
        )
        return StudyBranch(mode, Branch(status="not_found", message=msg), msg), None
    q3 = setup.chain.model.expand(setup.to_q(start.u))[chain3d.model.elim.free]
    shooting = InertialChainShooting(
        chain3d,
        q3,
        start.param,
        n_steps=options.inertial_steps,
        n_segments=options.inertial_segments,
    )
    length = chain3d.params.length
    cont = replace(
        setup.cont,
        # The shooting residual is a state difference (m, m/s, m): newton_tol L.
        # The corrector's chord iterations (InertialChainShooting.reuse_jacobian)
        # converge linearly: more of them, each a flow without sensitivities.
        newton=NewtonOptions.continuation(
            tol=options.newton_tol * length,
            max_iter=INERTIAL_MAX_ITERATIONS,
            divergence_factor=setup.cont.newton.divergence_factor,
        ),
        easy_iterations=INERTIAL_EASY_ITERATIONS,
        locate_tol=INERTIAL_LOCATE_TOL,
    )
    branch = _collect(
        iter_branch(
            _ScaledProblem(shooting, length),
            setup.algo,
            cont,
            u0=shooting.initial_unknowns(q3, start.param),
            param0=start.param,
        ),
        f"branch {mode} (inertial)",
        progress,
    )
    return StudyBranch(mode, branch, planar.message), shooting


def _as_multipliers(point: BranchPoint, stab: dict[str, Any]) -> BranchPoint:
    """Return the point with the 3D stability ``stab`` as multipliers over T."""
    mult = np.exp(np.asarray(stab["eigenvalues"]) * (2.0 * math.pi / point.param))
    mult = mult[np.argsort(-np.abs(mult), kind="stable")]
    return replace(point, n_unstable=int(stab["n_unstable"]), eigenvalues=mult)


def run_study(
    params: ChainParameters | None = None,
    options: StudyOptions | None = None,
    progress: ProgressCallback | None = None,
) -> xr.Dataset:
    """Compute the branches of the rotating chain and return them as a Dataset.

    Parameters
    ----------
    params : ChainParameters -- the chain (``model`` "2d": planar beam; "3d": spatial
        cable restricted to its invariant plane y = 0 for the continuation, or, with
        ``frame="inertial"``, the unrestricted cable for the nontrivial branches)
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
    # Dense LAPACK on at most a few hundred unknowns throughout (bordered solves,
    # gyroscopic and Floquet eigenvalues): one BLAS thread (see one_blas_thread).
    with one_blas_thread():
        return _run_study(params, options, progress)


def _run_study(
    params: ChainParameters | None,
    options: StudyOptions | None,
    progress: ProgressCallback | None,
) -> xr.Dataset:
    params = ChainParameters() if params is None else params
    options = StudyOptions() if options is None else options
    if not isinstance(params, ChainParameters):
        raise TypeError(f"run_study: params must be ChainParameters, got {params!r}")
    if not isinstance(options, StudyOptions):
        raise TypeError(f"run_study: options must be StudyOptions, got {options!r}")
    inertial = options.frame == "inertial"
    if inertial and params.model != "3d":
        raise ValueError(
            "run_study: frame='inertial' needs model='3d' (the planar model's plane "
            f"turns with the chain), got model={params.model!r}"
        )
    t0 = time.perf_counter()
    base = replace(options, method="direct", frame="rotating") if inertial else options
    setup = _setup(params, base)
    chain = setup.chain
    chain3d = (
        ChainModel(params.with_model("3d"))
        if (options.stability_3d or inertial)
        else None
    )
    trivial = _follow_straight(setup, base.method, progress)
    branch_points = trivial.special_points("branch_point")
    bif = np.array([p.param for p in branch_points])
    branches = [StudyBranch(0, trivial, "")]
    to_full: dict[int, Callable[[np.ndarray], np.ndarray]] = {}
    interrupted = trivial.status == "interrupted"
    for mode in options.modes:
        if interrupted:
            msg = "not run: the study was interrupted"
            branches.append(StudyBranch(mode, Branch(status="not_run", message=msg)))
            continue
        if mode > len(branch_points):
            msg = (
                f"mode {mode}: only {len(branch_points)} branch points below "
                f"omega_max={setup.omega_max:.6g} rad/s"
            )
            logger.warning(msg)
            branches.append(
                StudyBranch(mode, Branch(status="not_found", message=msg), msg)
            )
            continue
        bp = branch_points[mode - 1]
        sb = _follow_mode(setup, bp, mode, progress)
        if inertial and sb.branch.status not in ("switch_failed", "interrupted"):
            assert chain3d is not None
            sb, shooting = _follow_inertial(setup, sb, bp, chain3d, options, progress)
            if shooting is not None:
                to_full[mode] = lambda u, sh=shooting: chain3d.model.expand(sh.shape(u))
        interrupted = sb.branch.status == "interrupted"
        branches.append(sb)
    stats: dict[str, Any] = {"wall_time_continuation": time.perf_counter() - t0}
    t1 = time.perf_counter()
    results = []
    stability_interrupted = False
    damped = (
        DampedChainStability(chain3d, options.damping)
        if options.damping is not None and chain3d is not None and options.stability_3d
        else None
    )
    damped_results: dict[int, list[dict[str, Any]]] = {}
    for sb in branches:
        expand = to_full.get(sb.mode, lambda u: chain.model.expand(setup.to_q(u)))
        q_full = [expand(p.u) for p in sb.branch]
        stab3 = None
        # The gyroscopic eigenproblem needs an exact rotating-frame equilibrium: not
        # for the inertial branches, whose shapes carry the scheme's O(h^2) error
        # (their 3D stability is their own Floquet multipliers).
        gyroscopic = sb.mode not in to_full and (options.stability_3d or inertial)
        if chain3d is not None and gyroscopic and not interrupted:
            stab3 = []
            damped_rows = []
            try:
                for q, p in zip(q_full, sb.branch, strict=True):
                    q3 = chain.embed_3d(q) if chain.dim == 2 else q
                    free3 = chain3d.model.elim.free
                    stab3.append(gyroscopic_stability(chain3d, q3[free3], p.param))
                    if damped is not None:
                        damped_rows.append(damped.stability(q3[free3], p.param))
                    if progress is not None:
                        progress(f"3D stability, mode {sb.mode}", p)
            except KeyboardInterrupt:
                # keep the branches; drop the unfinished 3D stability
                interrupted, stability_interrupted, stab3 = True, True, None
                logger.warning("3D stability interrupted: left out of the Dataset")
        if inertial and sb.mode == 0 and stab3 is not None:
            # The inertial study's stability is 3D throughout: the straight chain's
            # multipliers over T = 2 pi / omega are exp(s T) of its gyroscopic s.
            sb = StudyBranch(
                0,
                replace(
                    sb.branch,
                    points=[
                        _as_multipliers(p, st)
                        for p, st in zip(sb.branch, stab3, strict=True)
                    ],
                ),
                sb.message,
            )
        if not options.stability_3d:
            stab3 = None
        if damped is not None and stab3 is not None:
            damped_results[len(results)] = damped_rows
        results.append((sb, np.array(q_full) if q_full else None, stab3))
    if options.stability_3d:
        stats["wall_time_stability_3d"] = time.perf_counter() - t1
    stats["wall_time"] = time.perf_counter() - t0
    ds = build_dataset(chain, results, bif, params, options, stats)
    if damped is not None:
        ds = add_damped_stability(ds, damped_results, options.damping)
    if stability_interrupted:
        ds.attrs["status"] = "partial: 3D stability interrupted"
    return ds


def located_bifurcations(
    params: ChainParameters,
    omega_max: float,
    method: Method = "direct",
    omega_start: float | None = None,
) -> np.ndarray:
    """Return the branch points of the straight chain below omega_max [rad s-1].

    Follows only the straight chain (no switching), with the study's continuation.

    Examples
    --------
    >>> w = located_bifurcations(ChainParameters(n_elements=4), omega_max=5.0)
    >>> round(float(w[0]), 1)
    3.8
    """
    options = StudyOptions(
        modes=(1,),
        method=method,
        omega_max=omega_max,
        omega_start=omega_start,
        stability_3d=False,
    )
    setup = _setup(params, options)
    trivial = _follow_straight(setup, method, None)
    return np.array([p.param for p in trivial.special_points("branch_point")])


def quasi_equilibria_at(
    params: ChainParameters,
    mode: int,
    omegas: Sequence[float],
    options: StudyOptions | None = None,
) -> list[dict[str, Any]]:
    """Follow branch ``mode`` and return its quasi-equilibria at the given omegas.

    Each omega [rad s-1] must lie on the followed part of the branch; the point is
    corrected by Newton at that fixed omega from the interpolation of its two
    neighbours on the branch.  Returns, per omega, the observables of
    :meth:`ChainModel.observables` plus ``omega``, ``q`` (free coordinates) and
    ``positions`` ((n_nodes, dim) [m]).
    """
    from ancf_core.solvers.newton import solve_newton

    omegas = np.atleast_1d(np.asarray(omegas, dtype=float))
    if isinstance(mode, bool) or not isinstance(mode, int) or mode < 1:
        raise ValueError(
            f"quasi_equilibria_at: mode must be an integer >= 1, got {mode!r}"
        )
    base = StudyOptions() if options is None else options
    options = StudyOptions(
        modes=(mode,),
        method=base.method,
        omega_max=1.02 * float(omegas.max()),
        omega_start=base.omega_start,
        stability_3d=False,
        ds_max=base.ds_max,
        shooting_period=base.shooting_period,
        shooting_steps=base.shooting_steps,
        newton_tol=base.newton_tol,
    )
    setup = _setup(params, options)
    trivial = _follow_straight(setup, options.method, None)
    bps = trivial.special_points("branch_point")
    if mode > len(bps):
        raise ValueError(
            f"quasi_equilibria_at: no branch point {mode} below "
            f"{setup.omega_max:.6g} rad/s"
        )
    sb = _follow_mode(setup, bps[mode - 1], mode, None)
    w = sb.branch.params
    states = sb.branch.states
    tol = newton_tolerance(params, options)
    out = []
    for omega in omegas:
        inside = np.flatnonzero((w[:-1] - omega) * (w[1:] - omega) <= 0)
        if inside.size == 0:
            raise ValueError(
                f"quasi_equilibria_at: omega={omega!r} is not on branch "
                f"{mode} (followed over [{w.min():.6g}, {w.max():.6g}])"
            )
        i = int(inside[0])
        frac = (omega - w[i]) / (w[i + 1] - w[i]) if w[i + 1] != w[i] else 0.0
        guess = states[i] + frac * (states[i + 1] - states[i])
        res = solve_newton(
            lambda u, om=omega: setup.problem.residual(u, om),
            lambda u, om=omega: setup.problem.jacobian(u, om),
            guess,
            NewtonOptions.static(rtol=0.0, atol=tol, max_iter=30),
        )
        if not res.converged:
            raise RuntimeError(
                f"quasi_equilibria_at: Newton failed at omega={omega:.6g}: "
                f"{res.message}"
            )
        q = setup.to_q(res.u)
        entry: dict[str, Any] = dict(setup.chain.observables(q, float(omega)))
        entry.update(omega=float(omega), q=q, positions=setup.chain.node_positions(q))
        out.append(entry)
    return out


def study_summary(ds: xr.Dataset) -> dict[str, Any]:
    """Return a JSON-ready summary: located bifurcation omegas, branch ends, timing."""
    out: dict[str, Any] = {
        "bifurcation_omega": [
            float(w) for w in np.atleast_1d(ds.attrs["bifurcation_omega"])
        ],
        "kolodner_omega": [float(w) for w in np.atleast_1d(ds.attrs["kolodner_omega"])],
        "omega_scale": float(ds.attrs["omega_scale"]),
        "wall_time": float(ds.attrs["wall_time"]),
        "branches": [],
    }
    for b in range(ds.sizes["branch"]):
        sub = ds.isel(branch=b)
        n = int(sub["n_points"])
        entry = {
            "mode": int(sub["mode"]),
            "status": str(sub["status"].values),
            "n_points": n,
        }
        if "message" in sub:
            entry["message"] = str(sub["message"].values)
        if n:
            last = sub.isel(point=n - 1)
            entry.update(
                omega_end=float(last["omega"]),
                free_end_radius_end=float(last["free_end_radius"]),
                stable_end=int(last["stable"]),
            )
        out["branches"].append(entry)
    return out
