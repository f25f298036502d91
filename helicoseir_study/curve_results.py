"""The Dataset of the branch-point curves (:mod:`helicoseir_study.two_parameter`).

Dims ``mode`` (branch point index n) and ``point`` (along the curve, NaN padded
past ``n_points``).  This module owns the layout and the JSON summary; it computes no
physics.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import xarray as xr
from numpy.typing import NDArray
from scipy.special import jn_zeros

from helicoseir_study.results import chain_attrs

if TYPE_CHECKING:
    from helicoseir_study.chain import ChainParameters
    from helicoseir_study.two_parameter import TwoParameterOptions

FloatArray = NDArray[np.float64]
POINT_TYPES = ("regular", "endpoint", "fold", "omega_turning")


@dataclass
class ModeCurve:
    """One mode's curve: omega [rad s-1], s [unit], ratios, point types, status."""

    mode: int
    omega: FloatArray
    value: FloatArray
    omega_scaled: FloatArray
    EA_ratio: FloatArray
    EI_ratio: FloatArray
    point_type: list[str]
    status: str
    message: str
    newton_iterations: int = 0


def build_curve_dataset(
    curves: list[ModeCurve],
    params: ChainParameters,
    options: TwoParameterOptions,
    wall_time: float,
) -> xr.Dataset:
    """Build the (mode, point) Dataset of the branch-point curves (NaN padded)."""
    n_point = max((c.omega.size for c in curves), default=0)
    coords = {
        "mode": (
            "mode",
            np.array([c.mode for c in curves]),
            {"units": "1", "long_name": "branch point index n"},
        ),
        "point": (
            "point",
            np.arange(n_point),
            {"units": "1", "long_name": "point along the curve"},
        ),
    }
    return xr.Dataset(
        {
            **_point_variables(curves, options.name, options.unit, n_point),
            **_mode_variables(curves),
        },
        coords=coords,
        attrs=_curve_attrs(curves, params, options, wall_time),
    )


def _point_variables(
    curves: list[ModeCurve], name: str, unit: str, n_point: int
) -> dict[str, Any]:
    """Return the (mode, point) variables: omega, the parameter, ratios, point types."""
    n_mode = len(curves)

    def table(key: str) -> FloatArray:
        out = np.full((n_mode, n_point), np.nan)
        for i, c in enumerate(curves):
            values = getattr(c, key)
            out[i, : values.size] = values
        return out

    types = np.full((n_mode, n_point), "", dtype=object)
    for i, c in enumerate(curves):
        types[i, : len(c.point_type)] = c.point_type
    dims = ("mode", "point")
    return {
        "omega": (
            dims,
            table("omega"),
            {
                "units": "rad s-1",
                "long_name": "branch point omega_n of the straight rotating chain",
            },
        ),
        name: (
            dims,
            table("value"),
            {
                "units": unit,
                "long_name": f"chain parameter {name} along the curve",
            },
        ),
        "omega_scaled": (
            dims,
            table("omega_scaled"),
            {
                "units": "1",
                "long_name": "omega_n / sqrt(g / L)",
            },
        ),
        "EI_ratio": (
            dims,
            table("EI_ratio"),
            {
                "units": "1",
                "long_name": "EI / (mu g L^3)",
            },
        ),
        "EA_ratio": (
            dims,
            table("EA_ratio"),
            {
                "units": "1",
                "long_name": "EA / (mu g L)",
            },
        ),
        "point_type": (
            dims,
            types.astype(str),
            {
                "long_name": "point type: "
                + ", ".join(POINT_TYPES)
                + " (fold: turning point in the parameter; omega_turning: in omega)",
            },
        ),
    }


def _mode_variables(curves: list[ModeCurve]) -> dict[str, Any]:
    """Return the per-mode variables: points, status, message, Kolodner's limit."""
    return {
        "n_points": (
            ("mode",),
            np.array([c.omega.size for c in curves]),
            {
                "units": "1",
                "long_name": "points on the curve (the rest is NaN)",
            },
        ),
        "status": (
            ("mode",),
            np.array([c.status for c in curves], dtype=str),
            {
                "long_name": "how the curve ended (completed: the range was covered)",
            },
        ),
        "message": (
            ("mode",),
            np.array([c.message for c in curves], dtype=str),
            {
                "long_name": "reason the curve ended",
            },
        ),
        "kolodner_omega_scaled": (
            ("mode",),
            0.5
            * jn_zeros(0, max(c.mode for c in curves))[[c.mode - 1 for c in curves]],
            {
                "units": "1",
                "long_name": "Kolodner's limit j0_n / 2 (flexible, "
                "inextensible string), omega_n / sqrt(g / L)",
            },
        ),
    }


def _curve_attrs(
    curves: list[ModeCurve],
    params: ChainParameters,
    options: TwoParameterOptions,
    wall_time: float,
) -> dict[str, Any]:
    """Return the attrs: the chain, the range, the method, the work and the status."""
    name, unit = options.name, options.unit
    attrs: dict[str, Any] = chain_attrs(params)
    attrs.update(
        title="rotating chain (helicoseir): branch points as curves in (omega, "
        f"{name})",
        parameter=name,
        parameter_units=unit,
        parameter_start=float(options.start),
        parameter_stop=float(options.stop),
        method="pseudo-arclength continuation of [(K - omega^2 M P) phi = 0, "
        f"l . phi = 1] in (omega, ln {name})",
        newton_iterations=int(sum(c.newton_iterations for c in curves)),
        wall_time=float(wall_time),
        status="completed"
        if all(c.status == "completed" for c in curves)
        else "partial: " + ", ".join(f"mode {c.mode}: {c.status}" for c in curves),
        package="ancfkit",
    )
    try:
        from importlib.metadata import version

        attrs["package_version"] = version("ancfkit")
    except Exception:  # not installed: metadata is optional
        attrs["package_version"] = "unknown"
    return attrs


def curves_summary(ds: xr.Dataset) -> dict[str, Any]:
    """Return the curves as a JSON-ready dict (units named)."""
    name = str(ds.attrs["parameter"])
    out: dict[str, Any] = {
        "parameter": name,
        "parameter_units": str(ds.attrs["parameter_units"]),
        "omega_units": "rad s-1",
        "status": str(ds.attrs["status"]),
        "wall_time": float(ds.attrs["wall_time"]),
        "curves": [],
    }
    for i in range(ds.sizes["mode"]):
        sub = ds.isel(mode=i)
        n = int(sub["n_points"])
        types = [str(v) for v in sub["point_type"].values[:n]]
        out["curves"].append(
            {
                "mode": int(sub["mode"]),
                "status": str(sub["status"].values),
                "message": str(sub["message"].values),
                "omega": [float(v) for v in sub["omega"].values[:n]],
                name: [float(v) for v in sub[name].values[:n]],
                "folds": [
                    float(sub[name].values[j])
                    for j, k in enumerate(types)
                    if k == "fold"
                ],
                "omega_turnings": [
                    float(sub[name].values[j])
                    for j, k in enumerate(types)
                    if k == "omega_turning"
                ],
            }
        )
    return out
