"""The helicoseir study's per-branch drivers: switching, following, 3D stability.

Each nontrivial branch is switched onto at its branch point and followed in omega
(:func:`follow_mode`), with ``frame="inertial"`` then by inertial-frame shooting of the
unrestricted 3D chain (:func:`follow_inertial`); :func:`stability_3d` adds the
gyroscopic (and damped) stability of every point of a branch with the 3D cable model.
The setup and the straight chain are :mod:`helicoseir_study.study_setup`; the whole
study is :func:`helicoseir_study.study.run_study`.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from ancf_core.solvers.newton import NewtonOptions
from helicoseir_study.chain import ChainModel, gyroscopic_stability
from helicoseir_study.continuation import (
    Branch,
    BranchPoint,
    ContinuationError,
    iter_branch,
    switch_branch,
)
from helicoseir_study.damped_stability import DampedChainStability
from helicoseir_study.inertial import (
    InertialChainShooting,
    iter_past_resonances,
    revolution_multipliers,
)
from helicoseir_study.results import StudyBranch
from helicoseir_study.study_setup import (
    ProgressCallback,
    ScaledProblem,
    StudyOptions,
    StudySetup,
    collect_branch,
)

__all__ = [
    "INERTIAL_EASY_ITERATIONS",
    "INERTIAL_LOCATE_TOL",
    "INERTIAL_MAX_ITERATIONS",
    "BranchResult",
    "as_multipliers",
    "follow_inertial",
    "follow_mode",
    "follow_modes",
    "stability_3d",
]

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


def follow_mode(
    setup: StudySetup, bp: BranchPoint, mode: int, progress: ProgressCallback | None
) -> StudyBranch:
    """Switch onto the branch born at ``bp`` and follow it with increasing omega."""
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
    branch = collect_branch(
        iter_branch(
            setup.problem, setup.algo, setup.cont, u0=u, param0=param, tangent=tangent
        ),
        f"branch {mode}",
        progress,
    )
    return StudyBranch(mode, branch, "")


def follow_inertial(
    setup: StudySetup,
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
    problem = ScaledProblem(shooting, length)
    free = chain3d.model.elim.free
    # the direct points from the start on: where a resonance stops the inertial
    # branch, it resumes from the next direct shape beyond (iter_past_resonances)
    restarts = [
        (p.param, setup.chain.model.expand(setup.to_q(p.u))[free])
        for p in planar.branch
        if p.param >= start.param
    ]
    branch = collect_branch(
        iter_past_resonances(
            lambda u0, w0: iter_branch(problem, setup.algo, cont, u0=u0, param0=w0),
            shooting,
            restarts,
            margin=options.inertial_start,
        ),
        f"branch {mode} (inertial)",
        progress,
    )
    return StudyBranch(mode, branch, planar.message), shooting


def as_multipliers(point: BranchPoint, stab: dict[str, Any]) -> BranchPoint:
    """Return the point with the 3D stability ``stab`` as multipliers over T."""
    mult = revolution_multipliers(stab["eigenvalues"], point.param)
    mult = mult[np.argsort(-np.abs(mult), kind="stable")]
    return replace(point, n_unstable=int(stab["n_unstable"]), eigenvalues=mult)


def follow_modes(
    setup: StudySetup,
    trivial: Branch,
    chain3d: ChainModel | None,
    options: StudyOptions,
    progress: ProgressCallback | None,
) -> tuple[list[StudyBranch], dict[int, Callable[[np.ndarray], np.ndarray]], bool]:
    """Follow the branches of ``options.modes`` born on the straight chain ``trivial``.

    Returns (the straight chain and the branches as StudyBranch, per inertial branch
    the map unknowns -> full 3D coordinates, whether the study was interrupted).  A
    mode beyond the located branch points is ``not_found``; after an interruption the
    remaining modes are ``not_run``.
    """
    inertial = options.frame == "inertial"
    branch_points = trivial.special_points("branch_point")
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
        sb = follow_mode(setup, bp, mode, progress)
        if inertial and sb.branch.status not in ("switch_failed", "interrupted"):
            assert chain3d is not None
            sb, shooting = follow_inertial(setup, sb, bp, chain3d, options, progress)
            if shooting is not None:
                to_full[mode] = lambda u, sh=shooting: chain3d.model.expand(sh.shape(u))
        interrupted = sb.branch.status == "interrupted"
        branches.append(sb)
    return branches, to_full, interrupted


#: One branch as ``build_dataset`` takes it: (StudyBranch, (n_points, n_full) full
#: coordinates or None, the 3D stability of every point or None).
BranchResult = tuple[StudyBranch, np.ndarray | None, list[dict[str, Any]] | None]


def stability_3d(
    setup: StudySetup,
    branches: list[StudyBranch],
    to_full: dict[int, Callable[[np.ndarray], np.ndarray]],
    chain3d: ChainModel | None,
    options: StudyOptions,
    interrupted: bool,
    progress: ProgressCallback | None,
) -> tuple[list[BranchResult], dict[int, list[dict[str, Any]]] | None, bool]:
    """Return every branch with its full coordinates and 3D stability.

    The gyroscopic stability of each point with the 3D cable model ``chain3d`` (with
    ``options.stability_3d``; in the inertial study also the straight chain's, as
    Floquet multipliers over one revolution), and with ``options.damping`` the damped
    stability.  Returns (the branches as ``build_dataset`` takes them, the damped
    stability rows by branch index or None without damping models, whether the 3D
    stability was interrupted: its unfinished branch is left out).
    """
    chain = setup.chain
    inertial = options.frame == "inertial"
    damped = (
        DampedChainStability(chain3d, options.damping)
        if options.damping is not None and chain3d is not None and options.stability_3d
        else None
    )
    results: list[BranchResult] = []
    damped_results: dict[int, list[dict[str, Any]]] = {}
    stability_interrupted = False
    for sb in branches:
        expand = to_full.get(sb.mode, lambda u: chain.model.expand(setup.to_q(u)))
        q_full = [expand(p.u) for p in sb.branch]
        stab3 = damped_rows = None
        # The gyroscopic eigenproblem needs an exact rotating-frame equilibrium: not
        # for the inertial branches, whose shapes carry the scheme's O(h^2) error
        # (their 3D stability is their own Floquet multipliers).
        gyroscopic = sb.mode not in to_full and (options.stability_3d or inertial)
        if chain3d is not None and gyroscopic and not interrupted:
            try:
                stab3, damped_rows = _branch_stability(
                    chain, chain3d, damped, sb, q_full, progress
                )
            except KeyboardInterrupt:
                # keep the branches; drop the unfinished 3D stability
                interrupted, stability_interrupted, stab3 = True, True, None
                logger.warning("3D stability interrupted: left out of the Dataset")
        if inertial and sb.mode == 0 and stab3 is not None:
            # The inertial study's stability is 3D throughout: the straight chain's
            # multipliers over T = 2 pi / omega are exp(s T) of its gyroscopic s.
            points = [
                as_multipliers(p, st) for p, st in zip(sb.branch, stab3, strict=True)
            ]
            sb = StudyBranch(0, replace(sb.branch, points=points), sb.message)
        if not options.stability_3d:
            stab3 = None
        if damped is not None and stab3 is not None:
            damped_results[len(results)] = damped_rows
        results.append((sb, np.array(q_full) if q_full else None, stab3))
    damped_out = damped_results if damped is not None else None
    return results, damped_out, stability_interrupted


def _branch_stability(
    chain: ChainModel,
    chain3d: ChainModel,
    damped: DampedChainStability | None,
    sb: StudyBranch,
    q_full: list[np.ndarray],
    progress: ProgressCallback | None,
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Return the gyroscopic (and damped) 3D stability of every point of a branch."""
    stab3, damped_rows = [], []
    free3 = chain3d.model.elim.free
    for q, p in zip(q_full, sb.branch, strict=True):
        q3 = chain.embed_3d(q) if chain.dim == 2 else q
        stab3.append(gyroscopic_stability(chain3d, q3[free3], p.param))
        if damped is not None:
            damped_rows.append(damped.stability(q3[free3], p.param))
        if progress is not None:
            progress(f"3D stability, mode {sb.mode}", p)
    return stab3, damped_rows
