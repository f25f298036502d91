"""Results as xarray Datasets: the one place that builds them and writes netCDF.

Every variable and coordinate carries ``units`` (UDUNITS) and ``long_name``; global attrs
hold the scene parameters (prefixed ``param_``), solver statistics and status.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

import ancf_core
from ancf_core.atomic import atomic_path

COMPONENTS = ("x", "y", "z")

#: File name extensions accepted for netCDF output.
NETCDF_SUFFIXES = (".nc", ".nc4", ".netcdf")


def attr_value(v: Any) -> Any:
    """Return v as a netCDF-serializable attribute value.

    bool -> int; numbers and strings unchanged; a numeric sequence -> ndarray, another
    sequence -> its str(list); anything else -> str.

    Examples
    --------
    >>> attr_value(True), attr_value((1.0, 2.0)).tolist(), attr_value(("a", "b"))
    (1, [1.0, 2.0], "['a', 'b']")
    """
    if isinstance(v, bool | np.bool_):
        return int(v)
    if isinstance(v, int | float | str | np.integer | np.floating):
        return v
    if isinstance(v, list | tuple | np.ndarray):
        arr = np.asarray(v)
        return arr if arr.dtype.kind in "fiu" else str(list(v))
    return str(v)


def base_attrs(
    kind: str, scene: str, params: Mapping[str, Any], stats: Mapping[str, Any]
) -> dict[str, Any]:
    """Return the global attrs common to every Dataset."""
    attrs: dict[str, Any] = {
        "title": f"ancfkit {kind} result for scene {scene}",
        "analysis": kind,
        "scene": scene,
        "ancfkit_version": ancf_core.__version__,
        "status": "completed",
        "Conventions": "CF-1.8",
    }
    for k, v in params.items():
        attrs[f"param_{k}"] = attr_value(v)
    for k, v in stats.items():
        attrs[k] = attr_value(v)
    return attrs


def output_variables(
    output_table, values: Mapping[str, Any], dims: tuple[str, ...] = ()
) -> dict[str, xr.Variable]:
    """Return the outputs of interest as Variables with units and long names."""
    return {
        o.name: xr.Variable(dims, np.asarray(values[o.name], dtype=float),
                            {"units": o.unit, "long_name": o.long_name})
        for o in output_table
    }


def positions_variable(positions: np.ndarray, dims=("node", "component")) -> xr.Variable:
    """Return nodal positions [m] as a Variable."""
    return xr.Variable(dims, positions, {"units": "m", "long_name": "nodal position"})


def node_coords(n_nodes: int, dim: int) -> dict[str, xr.Variable]:
    """Return the ``node`` and ``component`` coordinates."""
    return {
        "node": xr.Variable("node", np.arange(n_nodes), {"units": "1", "long_name": "node index"}),
        "component": xr.Variable("component", list(COMPONENTS[:dim]),
                                 {"units": "1", "long_name": "Cartesian component"}),
    }


def write_netcdf(ds: xr.Dataset, path: str | Path) -> Path:
    """Write ``ds`` to netCDF (h5netcdf engine) atomically; return the path."""
    path = Path(path)
    if path.suffix not in NETCDF_SUFFIXES:
        raise ValueError(f"output file {str(path)!r}: expected a .nc file name")
    with atomic_path(path) as tmp:
        ds.to_netcdf(tmp, engine="h5netcdf")
    return path


def check_units(ds: xr.Dataset) -> list[str]:
    """Return the names of variables or coordinates lacking ``units`` or ``long_name``."""
    return [
        str(name) for name, var in {**ds.data_vars, **ds.coords}.items()
        if "units" not in var.attrs or "long_name" not in var.attrs
    ]
