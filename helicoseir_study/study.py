"""The helicoseir study: branches of rotating-chain quasi-equilibria versus omega.

Starts on the straight hanging chain at a small omega, follows it to ``omega_max``
(pseudo-arclength), locates its branch points omega_1, omega_2, ... (sign changes of the
bordered determinant, Brent), switches onto the nontrivial branch born at each requested
omega_n and follows it to ``omega_max``.  Stability: in-plane from the rotating-plane
linearization (direct method) or the Floquet multipliers of the shooting map (shooting
method); against all 3D motion, Coriolis included, from the gyroscopic eigenproblem of
the 3D cable model about each planar shape.

This module owns the study's driver (:func:`run_study`, :func:`quasi_equilibria_at`,
:func:`study_summary`); the options, the continuation problem and the straight chain's
branch points are :mod:`helicoseir_study.study_setup` (``StudyOptions`` and
``located_bifurcations`` are re-exported here), the per-branch drivers
:mod:`helicoseir_study.study_branches`, the chain model :mod:`helicoseir_study.chain`,
the Dataset layout :mod:`helicoseir_study.results`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np
import xarray as xr

from ancf_core.solvers.newton import NewtonOptions
from helicoseir_study.chain import ChainModel, ChainParameters
from helicoseir_study.damped_stability import add_damped_stability
from helicoseir_study.results import build_dataset
from helicoseir_study.shooting import one_blas_thread
from helicoseir_study.study_branches import (
    INERTIAL_EASY_ITERATIONS,
    INERTIAL_LOCATE_TOL,
    INERTIAL_MAX_ITERATIONS,
    follow_mode,
    follow_modes,
    stability_3d,
)
from helicoseir_study.study_setup import (
    Frame,
    Method,
    ProgressCallback,
    StudyOptions,
    follow_straight,
    located_bifurcations,
    newton_tolerance,
    setup_study,
)

__all__ = [
    "INERTIAL_EASY_ITERATIONS",
    "INERTIAL_LOCATE_TOL",
    "INERTIAL_MAX_ITERATIONS",
    "Frame",
    "Method",
    "NewtonOptions",
    "ProgressCallback",
    "StudyOptions",
    "located_bifurcations",
    "newton_tolerance",
    "quasi_equilibria_at",
    "run_study",
    "study_summary",
]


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
    setup = setup_study(params, base)
    chain3d = (
        ChainModel(params.with_model("3d"))
        if (options.stability_3d or inertial)
        else None
    )
    trivial = follow_straight(setup, base.method, progress)
    bif = np.array([p.param for p in trivial.special_points("branch_point")])
    branches, to_full, interrupted = follow_modes(
        setup, trivial, chain3d, options, progress
    )
    stats: dict[str, Any] = {"wall_time_continuation": time.perf_counter() - t0}
    t1 = time.perf_counter()
    results, damped_results, stability_interrupted = stability_3d(
        setup, branches, to_full, chain3d, options, interrupted, progress
    )
    if options.stability_3d:
        stats["wall_time_stability_3d"] = time.perf_counter() - t1
    stats["wall_time"] = time.perf_counter() - t0
    ds = build_dataset(setup.chain, results, bif, params, options, stats)
    if damped_results is not None:
        ds = add_damped_stability(ds, damped_results, options.damping)
    if stability_interrupted:
        ds.attrs["status"] = "partial: 3D stability interrupted"
    return ds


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
    setup = setup_study(params, options)
    trivial = follow_straight(setup, options.method, None)
    bps = trivial.special_points("branch_point")
    if mode > len(bps):
        raise ValueError(
            f"quasi_equilibria_at: no branch point {mode} below "
            f"{setup.omega_max:.6g} rad/s"
        )
    sb = follow_mode(setup, bps[mode - 1], mode, None)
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
            entry.update(_resonance_summary(sub.isel(point=slice(0, n))))
        out["branches"].append(entry)
    return out


def _resonance_summary(points: xr.Dataset) -> dict[str, Any]:
    """The branch's near-resonance marks for the JSON summary: the omegas [rad s-1] of
    the points marked ``near_resonance`` and the smallest ``resonance_distance`` [1]
    (null where the Dataset has no such values)."""
    if "near_resonance" not in points or "resonance_distance" not in points:
        return {}
    dist = np.asarray(points["resonance_distance"].values, dtype=float)
    marked = np.asarray(points["near_resonance"].values) == 1
    finite = dist[np.isfinite(dist)]
    return {
        "near_resonance_omega": [float(w) for w in points["omega"].values[marked]],
        "resonance_distance_min": float(finite.min()) if finite.size else None,
    }
