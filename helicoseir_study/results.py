"""The helicoseir study's Dataset: one builder, one writer, units on everything.

Dims: ``branch`` (0 the straight chain, then one per followed mode), ``point`` (along a
branch, NaN / -1 padded past ``n_points``), ``node``, ``component`` (radial, vertical in
the rotating plane) and ``eigen`` (stored eigenvalues or multipliers).  This module
owns the layout; it computes no physics.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from ancf_core.results import attr_value, write_netcdf
from helicoseir_study.continuation import Branch
from helicoseir_study.inertial import (
    RESONANCE_THRESHOLD,
    gyroscopic_resonance_distance,
)
from helicoseir_study.shooting import resonance_distance

POINT_TYPES = ("regular", "endpoint", "branch_point", "fold", "stability_change")
N_EIGEN = 8
SCALARS = {
    "free_end_radius": ("m", "distance of the free end from the rotation axis"),
    "max_radius": ("m", "largest distance of a node from the rotation axis"),
    "free_end_depth": ("m", "depth of the free end below the top"),
    "top_tension": ("N", "magnitude of the force of the chain on the top joint"),
}


@dataclass(frozen=True)
class StudyBranch:
    """A followed branch: its mode (0 straight chain, n born at omega_n) and points."""

    mode: int
    branch: Branch
    message: str = ""


#: Units of the dimensional chain parameters in the Dataset attrs (``chain_EA_units``).
CHAIN_UNITS = {
    "length": "m",
    "mu": "kg m-1",
    "EA": "N",
    "EI": "N m2",
    "gravity": "m s-2",
}


def chain_attrs(params: Any) -> dict[str, Any]:
    """Return the ``chain_*`` Dataset attrs of ChainParameters, with ``chain_*_units``
    beside each dimensional one (as ``bifurcation_omega_units``)."""
    attrs: dict[str, Any] = {}
    for fld in dataclasses.fields(params):
        attrs[f"chain_{fld.name}"] = attr_value(getattr(params, fld.name))
        if fld.name in CHAIN_UNITS:
            attrs[f"chain_{fld.name}_units"] = CHAIN_UNITS[fld.name]
    return attrs


def build_dataset(
    chain: Any,
    results: list[tuple[StudyBranch, np.ndarray | None, list[dict] | None]],
    bifurcation_omega: np.ndarray,
    params: Any,
    options: Any,
    stats: dict[str, float],
) -> xr.Dataset:
    """Build the study Dataset.

    Parameters
    ----------
    chain : ChainModel -- the model of the continuation (node positions, arclength)
    results : list of (StudyBranch, (n_points, n_full) full coordinates or None,
        3D stability dicts per point or None)
    bifurcation_omega : (k,) located branch points of the straight chain [rad s-1]
    params : ChainParameters; options : StudyOptions
    stats : wall times [s]
    """
    inertial = getattr(options, "frame", "rotating") == "inertial"
    with_3d = any(s3 is not None for _, _, s3 in results)
    table = _point_table(chain, results, inertial)
    labels = _eigen_labels(options)
    data = {
        **_scalar_variables(table, params),
        **_stability_variables(table, labels),
        **_resonance_variables(table, inertial, with_3d),
        **_shape_and_status_variables(table),
    }
    if with_3d:
        data.update(_stability_3d_variables(table))
    attrs = _dataset_attrs(table, bifurcation_omega, params, options, stats)
    ds = xr.Dataset(
        {k: (v[0], v[1], v[2]) for k, v in data.items()},
        coords={k: (v[0], v[1], v[2]) for k, v in _coordinates(table, chain).items()},
        attrs=attrs,
    )
    if math.isnan(attrs.get("wall_time", 0.0)):
        raise ValueError("build_dataset: wall_time is NaN")
    return ds


Variable = tuple[Any, np.ndarray, dict[str, Any]]


def _rotating_plane(r: np.ndarray) -> np.ndarray:
    """Return (n_node, 2) (radial, vertical) positions of (n_node, 2 or 3) ones."""
    if r.shape[1] != 3:
        return r
    # (radial, vertical): the distance from the axis, signed by x (planar shapes lie
    # in the x-z plane; the inertial-frame ones up to the phase condition's round-off)
    rho = np.hypot(r[:, 0], r[:, 1]) * np.where(r[:, 0] < 0, -1, 1)
    return np.column_stack([rho, r[:, 2]])


def _point_table(
    chain: Any,
    results: list[tuple[StudyBranch, np.ndarray | None, list[dict] | None]],
    inertial: bool = False,
) -> dict[str, Any]:
    """Return the per-branch and per-point arrays (NaN / -1 padded) of the results."""
    n_branch = len(results)
    n_point = max([len(sb.branch) for sb, _, _ in results] + [1])
    shape = (n_branch, n_point)
    t: dict[str, Any] = {
        k: np.full(shape, np.nan) for k in ("omega", *SCALARS, "resonance")
    }
    for k in ("crossings", "n_unstable", "newton", "n_unst3", "n_neg3"):
        t[k] = np.full(shape, -1, dtype=np.int64)
    for k in ("stable", "ptype", "stable3"):
        t[k] = np.full(shape, -1, dtype=np.int8)
    for k in ("eig", "eig3"):
        t[k] = np.full((n_branch, n_point, N_EIGEN), np.nan, dtype=complex)
    t["pos"] = np.full((n_branch, n_point, chain.n_nodes, 2), np.nan)
    t["n_points"] = np.zeros(n_branch, dtype=np.int64)
    t["modes"] = np.zeros(n_branch, dtype=np.int64)
    t["status"], t["messages"] = [], []
    for b, (sb, q_full, stab3) in enumerate(results):
        t["modes"][b] = sb.mode
        t["status"].append(sb.branch.status)
        t["messages"].append(sb.branch.message or sb.message)
        t["n_points"][b] = len(sb.branch)
        for i, p in enumerate(sb.branch):
            t["omega"][b, i] = p.param
            for k in SCALARS:
                t[k][b, i] = p.record.get(k, np.nan)
            t["crossings"][b, i] = int(p.record.get("n_axis_crossings", -1))
            if p.n_unstable is not None:
                t["n_unstable"][b, i] = p.n_unstable
                t["stable"][b, i] = int(p.n_unstable == 0)
            t["ptype"][b, i] = POINT_TYPES.index(p.point_type)
            t["newton"][b, i] = p.newton_iterations
            if p.eigenvalues is not None:
                ev = np.ravel(p.eigenvalues)[:N_EIGEN]
                t["eig"][b, i, : ev.size] = ev
            if q_full is not None:
                t["pos"][b, i] = _rotating_plane(chain.model.node_positions(q_full[i]))
            t["resonance"][b, i] = _resonance_distance(
                p, None if stab3 is None else stab3[i], sb.mode, inertial
            )
            if stab3 is not None:
                s3 = stab3[i]
                t["n_unst3"][b, i] = s3["n_unstable"]
                t["n_neg3"][b, i] = s3["n_negative"]
                t["stable3"][b, i] = int(s3["n_unstable"] == 0)
                ev = np.ravel(s3["eigenvalues"])[:N_EIGEN]
                t["eig3"][b, i, : ev.size] = ev
    return t


def _resonance_distance(
    point: Any, s3: dict[str, Any] | None, mode: int, inertial: bool
) -> float:
    """Return the point's min |mu - 1| over the non-trivial multipliers over one
    revolution: its own (inertial shooting: in its record), else exp(s T) of its
    stored 3D gyroscopic eigenvalues s, else NaN."""
    if "resonance_distance" in point.record:
        return float(point.record["resonance_distance"])
    # the straight chain has no symmetry zero (its rotation generator vanishes)
    n_trivial = 0 if mode == 0 else 2
    if s3 is not None:
        return gyroscopic_resonance_distance(s3["eigenvalues"], point.param, n_trivial)
    if inertial and mode == 0 and point.eigenvalues is not None:
        # the inertial study's straight chain: its eigenvalues are exp(s T) already
        return resonance_distance(point.eigenvalues, n_trivial)
    return math.nan


def _resonance_variables(
    t: dict[str, Any], inertial: bool, with_3d: bool
) -> dict[str, Variable]:
    """Return ``resonance_distance`` and the ``near_resonance`` flag per point."""
    bp = ("branch", "point")
    gyroscopic = (
        "exp(s T) of the stored 3D gyroscopic eigenvalues s (the 8 of smallest "
        "modulus: the three slowest pairs besides the rotation's zeros, whose "
        "resonances are the low-order ones, k = |s| / omega <~ 3; a faster mode's "
        "are of high order and damped out by any dissipation, the shooting "
        "scheme's included)"
    )
    if inertial:
        source = (
            "inertial-shooting branches: all Floquet multipliers of the discrete "
            "one-revolution map (the two nearest 1, forced by the rotational "
            "symmetry, excluded; where a resonant one is nearer 1 than those, the "
            "larger of them is reported, itself ~1e-3 at 64 steps per revolution); "
            "the straight chain: " + gyroscopic
        )
    elif with_3d:
        source = (
            "the relative equilibria of the direct or rotating-frame continuation: "
            + gyroscopic
        )
    else:
        source = "NaN throughout: no 3D eigenvalues (stability_3d off)"
    res = t["resonance"]
    near = np.where(np.isnan(res), -1, res < RESONANCE_THRESHOLD).astype(np.int8)
    return {
        "resonance_distance": (
            bp,
            res,
            {
                "units": "1",
                "long_name": "distance from 1 of the nearest non-trivial Floquet "
                "multiplier over one revolution T = 2 pi / omega, min |mu - 1|",
                "description": "0 at a resonance: a rotating-frame frequency at an "
                "integer multiple k of omega (k = 0: a static bifurcation), where "
                "the inertial fixed-point problem Phi_T(x) = x is singular; from "
                + source,
                "comment": "NaN where absent",
            },
        ),
        "near_resonance": (
            bp,
            near,
            {
                "units": "1",
                "long_name": "near a resonance (1): resonance_distance < threshold",
                "threshold": RESONANCE_THRESHOLD,
                "flag_values": np.array([0, 1], dtype=np.int8),
                "flag_meanings": "off_resonance near_resonance",
                "comment": "-1 where resonance_distance is absent",
            },
        ),
    }


def _eigen_labels(options: Any) -> dict[str, str]:
    """Return what the stored eigenvalues are (``name``, ``units``) and the kind of
    perturbation the stability is against (``kind``), by method and frame."""
    shooting = getattr(options, "method", "direct") == "shooting"
    inertial = getattr(options, "frame", "rotating") == "inertial"
    if inertial:
        name = (
            "Floquet multipliers over T = 2 pi / omega against all 3D perturbations "
            "(largest modulus): of the inertial-frame shooting map on the nontrivial "
            "branches, exp(s T) of the gyroscopic eigenvalues s on the straight chain"
        )
    elif shooting:
        name = (
            "Floquet multipliers of the rotating-frame shooting map (largest modulus)"
        )
    else:
        name = "in-plane linearized eigenvalues s = sqrt(-k), k of (K_eff, M) lowest"
    return {
        "name": name,
        "units": "1" if shooting else "rad s-1",
        "kind": "all 3D" if inertial else "in-plane",
    }


def _scalar_variables(t: dict[str, Any], params: Any) -> dict[str, Variable]:
    """Return omega, its scaled form and the recorded observables per point."""
    bp = ("branch", "point")
    return {
        "omega": (bp, t["omega"], {"units": "rad s-1", "long_name": "angular speed"}),
        "omega_scaled": (
            bp,
            t["omega"] / params.omega_scale,
            {"units": "1", "long_name": "omega / sqrt(g / L)"},
        ),
        **{
            k: (bp, t[k], {"units": u, "long_name": ln})
            for k, (u, ln) in SCALARS.items()
        },
        "n_axis_crossings": (
            bp,
            t["crossings"],
            {
                "units": "1",
                "long_name": "sign changes of the radial coordinate along the chain",
                "comment": "-1 where absent",
            },
        ),
    }


def _stability_variables(
    t: dict[str, Any], labels: dict[str, str]
) -> dict[str, Variable]:
    """Return the stability of the continuation (flags, counts, eigenvalues), the
    point types and the corrector's iterations per point."""
    bp = ("branch", "point")
    kind, eig_name, eig_units = labels["kind"], labels["name"], labels["units"]
    return {
        "stable": (
            bp,
            t["stable"],
            {
                "units": "1",
                "long_name": f"stable against {kind} perturbations (1) or not (0)",
                "flag_values": np.array([0, 1], dtype=np.int8),
                "flag_meanings": "unstable stable",
                "comment": "-1 where absent",
            },
        ),
        "n_unstable": (
            bp,
            t["n_unstable"],
            {
                "units": "1",
                "long_name": f"number of unstable {kind} eigenvalues or multipliers",
                "comment": "-1 where absent",
            },
        ),
        "point_type": (
            bp,
            t["ptype"],
            {
                "units": "1",
                "long_name": "kind of branch point",
                "flag_values": np.arange(len(POINT_TYPES), dtype=np.int8),
                "flag_meanings": " ".join(POINT_TYPES),
                "comment": "-1 where absent",
            },
        ),
        "newton_iterations": (
            bp,
            t["newton"],
            {
                "units": "1",
                "long_name": "Newton iterations of the corrector",
                "comment": "-1 where absent",
            },
        ),
        "eigenvalue_real": (
            ("branch", "point", "eigen"),
            t["eig"].real,
            {"units": eig_units, "long_name": f"real part of the {eig_name}"},
        ),
        "eigenvalue_imag": (
            ("branch", "point", "eigen"),
            t["eig"].imag,
            {"units": eig_units, "long_name": f"imaginary part of the {eig_name}"},
        ),
    }


def _shape_and_status_variables(t: dict[str, Any]) -> dict[str, Variable]:
    """Return the node positions per point and the per-branch counts and statuses."""
    return {
        "position": (
            ("branch", "point", "node", "component"),
            t["pos"],
            {
                "units": "m",
                "long_name": "node positions in the rotating plane (top at 0)",
            },
        ),
        "n_points": (
            "branch",
            t["n_points"],
            {"units": "1", "long_name": "points on the branch"},
        ),
        "status": (
            "branch",
            np.array(t["status"], dtype=object).astype(str),
            {"long_name": "how the branch ended (continuation status)"},
        ),
        "message": (
            "branch",
            np.array(t["messages"], dtype=object).astype(str),
            {"long_name": "why the branch ended (continuation message)"},
        ),
    }


def _stability_3d_variables(t: dict[str, Any]) -> dict[str, Variable]:
    """Return the gyroscopic (undamped 3D) stability of the planar shapes."""
    bp = ("branch", "point")
    return {
        "stable_3d": (
            bp,
            t["stable3"],
            {
                "units": "1",
                "long_name": "stable against all 3D motion, undamped "
                "(gyroscopic eigenproblem of the 3D cable model)",
                "flag_values": np.array([0, 1], dtype=np.int8),
                "flag_meanings": "unstable stable",
                "comment": "-1 where absent",
            },
        ),
        "n_unstable_3d": (
            bp,
            t["n_unst3"],
            {
                "units": "1",
                "long_name": "eigenvalues with positive real part (3D, "
                "Coriolis included, symmetry zeros removed)",
                "comment": "-1 where absent",
            },
        ),
        "n_negative_3d": (
            bp,
            t["n_neg3"],
            {
                "units": "1",
                "long_name": "negative eigenvalues of the 3D effective "
                "stiffness K - omega^2 M P (unstable with rotating damping)",
                "comment": "-1 where absent",
            },
        ),
        "eigenvalue_3d_real": (
            ("branch", "point", "eigen"),
            t["eig3"].real,
            {
                "units": "rad s-1",
                "long_name": "real part of the 3D gyroscopic eigenvalues",
            },
        ),
        "eigenvalue_3d_imag": (
            ("branch", "point", "eigen"),
            t["eig3"].imag,
            {
                "units": "rad s-1",
                "long_name": "imaginary part of the 3D gyroscopic eigenvalues",
            },
        ),
    }


def _coordinates(t: dict[str, Any], chain: Any) -> dict[str, Variable]:
    """Return the coordinates (branch, mode, point, node, arclength, component,
    eigen)."""
    n_branch, n_point = t["omega"].shape
    return {
        "branch": (
            "branch",
            np.arange(n_branch),
            {"units": "1", "long_name": "branch index"},
        ),
        "mode": (
            "branch",
            t["modes"],
            {"units": "1", "long_name": "0: straight chain; n: branch born at omega_n"},
        ),
        "point": (
            "point",
            np.arange(n_point),
            {"units": "1", "long_name": "point along the branch"},
        ),
        "node": (
            "node",
            np.arange(chain.n_nodes),
            {"units": "1", "long_name": "node index"},
        ),
        "arclength": (
            "node",
            chain.arclength,
            {"units": "m", "long_name": "reference arclength from the top"},
        ),
        "component": (
            "component",
            np.array(["radial", "vertical"]),
            {"long_name": "component in the rotating plane (vertical up)"},
        ),
        "eigen": (
            "eigen",
            np.arange(N_EIGEN),
            {"units": "1", "long_name": "eigenvalue index"},
        ),
    }


def _dataset_attrs(
    t: dict[str, Any],
    bifurcation_omega: np.ndarray,
    params: Any,
    options: Any,
    stats: dict[str, float],
) -> dict[str, Any]:
    """Return the Dataset attrs: chain parameters, study options, the located and
    Kolodner's branch points, the overall status, wall times and the package."""
    from helicoseir_study.chain import kolodner_omegas

    attrs: dict[str, Any] = chain_attrs(params)
    for fld in dataclasses.fields(options):
        attrs[f"study_{fld.name}"] = attr_value(getattr(options, fld.name))
    kol = kolodner_omegas(params, max(len(bifurcation_omega), 3))
    status = t["status"]
    attrs.update(
        title="rotating chain (helicoseir): branches of quasi-equilibria",
        bifurcation_omega=np.asarray(bifurcation_omega, dtype=float),
        bifurcation_omega_units="rad s-1",
        kolodner_omega=kol,
        omega_scale=params.omega_scale,
        omega_scale_units="rad s-1",
        status="completed"
        if all(s == "completed" for s in status)
        else "partial: "
        + ", ".join(
            f"mode {m}: {s}" for m, s in zip(t["modes"], status, strict=True)
        ),
        **{k: float(v) for k, v in stats.items()},
        package="ancfkit",
    )
    try:
        from importlib.metadata import version

        attrs["package_version"] = version("ancfkit")
    except Exception:  # not installed: metadata is optional
        attrs["package_version"] = "unknown"
    return attrs


def write_dataset(ds: xr.Dataset, path: str | Path) -> Path:
    """Write the Dataset as netCDF atomically (``ancf_core.results.write_netcdf``).

    A crash or SIGKILL during the write leaves the previous file as it was.
    """
    return write_netcdf(ds, path)
