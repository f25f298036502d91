"""The helicoseir study's setup: options, the continuation problem, the straight chain.

From the chain's parameters and the study's options to the continuation problem (direct
equilibrium or rotating-frame shooting, with the study's dimensionless arclength
metric), its continuation options, and the straight hanging chain followed in omega to
its branch points omega_1, omega_2, ... (:func:`located_bifurcations`).  The branches
born there are followed by :mod:`helicoseir_study.study_branches`; the whole study is
:func:`helicoseir_study.study.run_study`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from ancf_core.solvers.newton import NewtonOptions
from helicoseir_study.chain import (
    ChainEquilibrium,
    ChainModel,
    ChainParameters,
    chain_shooting_problem,
)
from helicoseir_study.continuation import (
    Branch,
    BranchPoint,
    ContinuationOptions,
    PseudoArclength,
    collect,
    iter_branch,
)
from helicoseir_study.damped_stability import DampingModels

__all__ = [
    "Frame",
    "Method",
    "ProgressCallback",
    "ScaledProblem",
    "StudyOptions",
    "StudySetup",
    "collect_branch",
    "continuation_problem",
    "follow_straight",
    "located_bifurcations",
    "newton_tolerance",
    "setup_study",
]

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


class ScaledProblem:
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


def collect_branch(
    points: Any, label: str, progress: ProgressCallback | None
) -> Branch:
    """Run an ``iter_branch`` generator to its end, reporting each point."""
    report = None if progress is None else (lambda point: progress(label, point))
    return collect(points, report, label)


def continuation_problem(
    chain: ChainModel, options: StudyOptions
) -> tuple[Any, Callable]:
    """Return (continuation problem, map unknowns -> free coordinates q)."""
    params = chain.params
    if options.method == "direct":
        return ScaledProblem(ChainEquilibrium(chain), params.length), lambda u: u
    period = options.shooting_period or 0.5 / params.omega_scale
    shooting = chain_shooting_problem(chain, period, options.shooting_steps)
    n = chain.n_dof
    return ScaledProblem(shooting, params.length, chain.n_nodes), lambda u: u[:n]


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
class StudySetup:
    """What every branch of one study shares: the chain, the continuation problem (and
    its map from unknowns to free coordinates), the predictor, the continuation options
    and the omega range [rad s-1]."""

    chain: ChainModel
    problem: Any
    to_q: Callable[[np.ndarray], np.ndarray]
    algo: PseudoArclength
    cont: ContinuationOptions
    omega_start: float
    omega_max: float


def setup_study(params: ChainParameters, options: StudyOptions) -> StudySetup:
    """Return the study's setup (omega range from the options or sqrt(g/L) defaults)."""
    scale = params.omega_scale
    omega_max = options.omega_max or 5.0 * scale
    omega_start = options.omega_start or 0.2 * scale
    if omega_start >= omega_max:
        raise ValueError(
            f"run_study: omega_start={omega_start!r} must be below "
            f"omega_max={omega_max!r}"
        )
    chain = ChainModel(params, planar=params.model == "3d")
    problem, to_q = continuation_problem(chain, options)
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
    return StudySetup(chain, problem, to_q, algo, cont, omega_start, omega_max)


def follow_straight(
    setup: StudySetup, method: Method, progress: ProgressCallback | None
) -> Branch:
    """Follow the straight hanging chain from omega_start to omega_max; its special
    points include the branch points."""
    u0 = setup.chain.straight_state()
    if method == "shooting":
        u0 = np.concatenate([u0, np.zeros(setup.chain.n_dof)])
    return collect_branch(
        iter_branch(
            setup.problem, setup.algo, setup.cont, u0=u0, param0=setup.omega_start
        ),
        "straight chain",
        progress,
    )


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
    setup = setup_study(params, options)
    trivial = follow_straight(setup, method, None)
    return np.array([p.param for p in trivial.special_points("branch_point")])
