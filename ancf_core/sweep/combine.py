"""One Dataset from a sweep's points: the grid dims first, then the study's own dims.

This module builds the combined Dataset from the points' records (the store's files);
it runs and stores nothing.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

import ancf_core
from ancf_core.sweep.grid import SweepSpec
from ancf_core.sweep.store import SweepStore, TaskRecord

__all__ = ["STATUSES", "combine", "open_sweep"]

STATUSES = ("completed", "partial", "failed", "damaged", "missing")


def _fill_value(dtype: np.dtype) -> Any:
    if dtype.kind in "fc":
        return np.nan
    if dtype.kind in "iu":
        return -1
    if dtype.kind == "b":
        return False
    return ""


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return bool(np.array_equal(np.asarray(a), np.asarray(b)))
    return bool(a == b)


def _common_attrs(datasets: list[xr.Dataset]) -> dict[str, Any]:
    """Return the study attrs equal at every point (wall times excluded)."""
    if not datasets:
        return {}
    out = {}
    for k, v in datasets[0].attrs.items():
        if k.startswith("wall_time") or k == "status":
            continue
        if all(k in d.attrs and _same(d.attrs[k], v) for d in datasets[1:]):
            out[k] = v
    return out


def _aligned(gdims: tuple[str, ...], found: list[xr.Dataset]) -> list[xr.Dataset]:
    """Return the points' Datasets outer-joined on their study dims, coords reset.

    A dim without an index gets 0, 1, ... so that points of different sizes align.
    """
    datasets = []
    for ds in found:
        clash = set(ds.dims) & set(gdims)
        if clash:
            raise ValueError(
                f"swept parameter(s) {sorted(clash)} clash with study dims"
            )
        if {"status", "message"} & set(ds.variables):
            raise ValueError("a study variable is named status or message")
        bare = [d for d in ds.dims if d not in ds.indexes]
        datasets.append(ds.assign_coords({d: np.arange(ds.sizes[d]) for d in bare}))
    if not datasets:
        return []
    fills = {
        str(n): _fill_value(v.dtype)
        for d in datasets
        for n, v in {**d.data_vars, **d.coords}.items()
        if n not in d.indexes
    }
    datasets = list(xr.align(*datasets, join="outer", fill_value=fills))
    return [d.reset_coords() for d in datasets]


def _gridded(
    spec: SweepSpec, have: list[tuple[int, xr.Dataset]], datasets: list[xr.Dataset]
) -> tuple[dict[str, xr.Variable], dict[str, xr.Variable]]:
    """Return (data, coords): every study variable with the grid dims in front.

    A former coordinate equal at every point stays one coordinate without grid dims.
    """
    shape = spec.shape
    gdims = tuple(a.name for a in spec.axes)
    names: list[str] = []
    for d in datasets:
        names += [str(n) for n in d.data_vars if n not in names]
    former_coords = {str(n) for _, ds in have for n in ds.coords if n not in ds.indexes}
    data: dict[str, xr.Variable] = {}
    coords: dict[str, xr.Variable] = {}
    for name in names:
        with_var = [
            (i, d[name].variable)
            for (i, _), d in zip(have, datasets, strict=True)
            if name in d
        ]
        template = with_var[0][1]
        if any(v.dims != template.dims for _, v in with_var):
            raise ValueError(
                f"variable {name!r} has different dims at different points"
            )
        if name in former_coords and all(
            _same(v.values, template.values) for _, v in with_var[1:]
        ):
            coords[name] = template.copy()
            continue
        dtype = template.dtype if template.dtype.kind not in "OUS" else np.dtype(object)
        arr = np.full(shape + template.shape, _fill_value(template.dtype), dtype=dtype)
        for i, v in with_var:
            arr[np.unravel_index(i, shape)] = v.values
        var = xr.Variable(gdims + template.dims, arr, template.attrs)
        (coords if name in former_coords else data)[name] = var
    for d in datasets[:1]:
        for dim in d.indexes:
            coords[str(dim)] = d[dim].variable.copy()
    return data, coords


def _outcomes(
    spec: SweepSpec, records: Sequence[TaskRecord | None]
) -> tuple[xr.Variable, xr.Variable]:
    """Return the ``status`` and ``message`` variables on the grid dims."""
    shape = spec.shape
    gdims = tuple(a.name for a in spec.axes)
    status = np.full(shape, "missing", dtype=object)
    message = np.full(shape, "", dtype=object)
    for r in records:
        if r is not None:
            multi = np.unravel_index(r.index, shape)
            status[multi], message[multi] = r.status, r.message
    return (
        xr.Variable(
            gdims,
            status,
            {"long_name": "outcome of the grid point: " + ", ".join(STATUSES)},
        ),
        xr.Variable(
            gdims,
            message,
            {"long_name": "error of a failed point, study status of a partial one"},
        ),
    )


def _sweep_attrs(
    spec: SweepSpec,
    records: Sequence[TaskRecord | None],
    status: np.ndarray,
    study_attrs: dict[str, Any],
) -> dict[str, Any]:
    """Return the combined Dataset's attrs: the study's common ones, then the sweep's."""
    counts = {s: int(np.sum(status == s)) for s in STATUSES}
    attrs = dict(study_attrs)
    attrs.update(
        title=f"ancfkit sweep of study {spec.study}",
        sweep_study=spec.study,
        sweep_key=spec.manifest()["key"],
        sweep_grid=" ".join(
            f"{a.name}={','.join(repr(v) for v in a.values)}" for a in spec.axes
        ),
        sweep_set=json.dumps(spec.fixed, sort_keys=True),
        n_points=spec.n_points,
        **{f"n_{s}": n for s, n in counts.items()},
        status="completed"
        if counts["completed"] == spec.n_points
        else "partial: "
        + ", ".join(f"{n} {s}" for s, n in counts.items() if n and s != "completed"),
        ancfkit_version=ancf_core.__version__,
    )
    done = [r for r in records if r is not None]
    attrs["wall_time_tasks"] = float(sum(r.wall_time for r in done))
    attrs["cpu_time_tasks"] = float(sum(r.cpu_time for r in done))
    return attrs


def combine(spec: SweepSpec, records: Sequence[TaskRecord | None]) -> xr.Dataset:
    """Return one Dataset: the grid dims first, then the study's own dims.

    Points without data (failed or missing) hold NaN (floats), -1 (integers), False
    (booleans) or "" (strings); ``status`` and ``message`` say why.  Study dims whose
    size differs between points (a swept element count) are outer-joined on their index.
    """
    gdims = tuple(a.name for a in spec.axes)
    have = [
        (r.index, r.dataset) for r in records if r is not None and r.dataset is not None
    ]
    datasets = _aligned(gdims, [ds for _, ds in have])
    data, coords = _gridded(spec, have, datasets)
    data["status"], data["message"] = _outcomes(spec, records)
    for a in spec.axes:
        coords[a.name] = xr.Variable(
            a.name, np.asarray(a.values), {"units": a.unit, "long_name": a.long_name}
        )
    attrs = _sweep_attrs(
        spec, records, data["status"].values, _common_attrs([d for _, d in have])
    )
    return xr.Dataset(data, coords=coords, attrs=attrs)


def open_sweep(store: str | Path) -> xr.Dataset:
    """Return the combined Dataset of a (possibly unfinished) store."""
    st = SweepStore.open(store)
    return combine(SweepSpec.from_manifest(st.manifest), st.records())
