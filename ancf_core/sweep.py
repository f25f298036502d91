"""Parameter sweeps on Dask: a grid of study runs, one task per point, resumable.

A sweep is a study of :mod:`ancf_core.sweep_studies` (``simulate``, ``helicoseir``,
``fmu``), fixed parameters (``--set``) and a grid: one axis per swept parameter, the
points their Cartesian product (C order, the last axis fastest).  Each point is one task
on a ``dask.distributed`` cluster -- a ``LocalCluster`` of ``workers`` single-threaded
processes by default, an existing scheduler when an address is given -- or, with
``scheduler="in-process"``, run one by one in this process (the reference a cluster run
must equal bit for bit).

The store is a directory (:mod:`ancf_core.sweep_store` owns its files):

- ``manifest.json`` -- the sweep's arguments (study, grid with units, fixed values)
  and their content key; a rerun with the same arguments resumes, others are refused;
- ``sweep.lock`` -- locked by the sweep using the store for its whole run; a second
  sweep on the same store is refused (:class:`StoreInUse`), and a crashed one leaves
  no stale lock (the operating system drops it with the process);
- ``tasks/task_NNNNNN.npz`` -- one file per finished point (flat index NNNNNN),
  written the moment the task finishes (temporary file, then atomic rename) by the
  worker when it sees the store, else by the client when the result arrives; it holds
  the study's Dataset, the point's status ("completed", "partial", "failed"), message,
  wall and CPU times [s], and a SHA-256 of its content recorded at write time; a failed
  point is a file without data;
- ``sweep.nc`` -- the combined Dataset, rewritten at the end of every run.

An interrupted sweep keeps every written point; a rerun computes only the points without
a file, the *damaged* ones (whose content does not match its hash: recomputed, each
reported by a warning, the damaged file kept as ``*.damaged``) and, with
``retry_failed``, the failed ones.  The combined Dataset is always built from the files,
so a resumed sweep and an uninterrupted one give the same Dataset.  This module owns the
grid, the scheduling and the combination; it computes no physics and knows no study
beyond its name.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

import ancf_core
from ancf_core.results import write_netcdf
from ancf_core.sweep_store import StoreInUse, SweepStore, TaskRecord, manifest_key
from ancf_core.sweep_studies import SweepParameter, get_study

__all__ = [
    "IN_PROCESS",
    "GridAxis",
    "StoreInUse",
    "SweepProgress",
    "SweepSpec",
    "SweepStore",
    "TaskRecord",
    "combine",
    "make_spec",
    "open_sweep",
    "parse_grid",
    "run_sweep",
    "run_task",
]

logger = logging.getLogger(__name__)

#: ``scheduler`` value that runs the points one by one in this process, without Dask.
IN_PROCESS = "in-process"
STORE_FORMAT = "ancfkit-sweep"
#: 2: one ``.npz`` file per point with its content hash (1: netCDF, unverified).
STORE_FORMAT_VERSION = 2
STATUSES = ("completed", "partial", "failed", "damaged", "missing")


@dataclass(frozen=True)
class GridAxis:
    """One swept parameter: its values (in order), unit and long name."""

    name: str
    values: tuple[float | int, ...]
    unit: str = "1"
    long_name: str = ""


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep computes: study, grid axes and fixed values (all converted)."""

    study: str
    axes: tuple[GridAxis, ...]
    fixed: dict[str, Any] = field(default_factory=dict)

    @property
    def shape(self) -> tuple[int, ...]:
        """Number of values per axis."""
        return tuple(len(a.values) for a in self.axes)

    @property
    def n_points(self) -> int:
        """Number of grid points (tasks)."""
        return math.prod(self.shape)

    def point(self, index: int) -> dict[str, Any]:
        """Return the swept values of flat point ``index`` (C order)."""
        multi = np.unravel_index(index, self.shape)
        return {a.name: a.values[int(i)] for a, i in zip(self.axes, multi, strict=True)}

    def manifest(self) -> dict[str, Any]:
        """Return the JSON-ready description whose ``key`` identifies the sweep."""
        body = {
            "study": self.study,
            "grid": [
                {
                    "name": a.name,
                    "values": list(a.values),
                    "units": a.unit,
                    "long_name": a.long_name,
                }
                for a in self.axes
            ],
            "fixed": dict(sorted(self.fixed.items())),
        }
        key = manifest_key(body)
        return {
            "format": STORE_FORMAT,
            "format_version": STORE_FORMAT_VERSION,
            **body,
            "key": key,
            "n_points": self.n_points,
        }

    @classmethod
    def from_manifest(cls, manifest: Mapping[str, Any]) -> SweepSpec:
        """Return the spec a manifest describes."""
        axes = tuple(
            GridAxis(g["name"], tuple(g["values"]), g["units"], g["long_name"])
            for g in manifest["grid"]
        )
        return cls(manifest["study"], axes, dict(manifest["fixed"]))


@dataclass(frozen=True)
class SweepProgress:
    """A progress event: ``done`` of ``total`` points are in the store."""

    done: int
    total: int
    computed: int
    failed: int
    dashboard: str | None = None
    last: TaskRecord | None = None


# --- grid specifications -------------------------------------------------------------


def _number(name: str, text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise ValueError(f"grid {name}: {text!r} is not a number") from None
    if not math.isfinite(x):
        raise ValueError(f"grid {name}: {text!r} is not finite")
    return x


def parse_grid(text: str) -> tuple[str, tuple[float, ...]]:
    """Parse ``NAME=V1,V2,...`` or ``NAME=START:STOP:COUNT[:log]`` into (name, values).

    ``START:STOP:COUNT`` are COUNT values evenly spaced from START to STOP inclusive
    (``:log`` geometrically, START and STOP > 0); COUNT = 1 gives START.

    Examples
    --------
    >>> parse_grid("EI=1e-3:1e-1:3:log")
    ('EI', (0.001, 0.01, 0.1))
    >>> parse_grid("n_elements=2,4")
    ('n_elements', (2.0, 4.0))
    """
    name, sep, rhs = str(text).partition("=")
    name, rhs = name.strip(), rhs.strip()
    if not sep or not name:
        raise ValueError(
            f"grid {text!r}: expected NAME=V1,V2,... or NAME=START:STOP:COUNT"
        )
    if not rhs:
        raise ValueError(f"grid {name}: empty list of values")
    if ":" in rhs:
        parts = [p.strip() for p in rhs.split(":")]
        log = len(parts) == 4 and parts[3] == "log"
        if len(parts) != 3 and not log:
            raise ValueError(f"grid {name}: {rhs!r} is not START:STOP:COUNT[:log]")
        start, stop = _number(name, parts[0]), _number(name, parts[1])
        try:
            count = int(parts[2])
        except ValueError:
            raise ValueError(
                f"grid {name}: COUNT {parts[2]!r} is not an integer"
            ) from None
        if count < 1:
            raise ValueError(f"grid {name}: COUNT={count} must be >= 1")
        if log and not (start > 0 and stop > 0):
            raise ValueError(f"grid {name}: a log range needs START and STOP > 0")
        values = (np.geomspace if log else np.linspace)(start, stop, count)
        # Round-trip through repr: a value is stored and compared as its shortest text.
        return name, tuple(float(repr(float(v))) for v in values)
    items = [p.strip() for p in rhs.split(",")]
    if any(not p for p in items):
        raise ValueError(f"grid {name}: empty value in {rhs!r}")
    return name, tuple(_number(name, p) for p in items)


def make_spec(
    study: str,
    grid: Sequence[str] | Mapping[str, Sequence[float]],
    fixed: Mapping[str, Any] | None = None,
) -> SweepSpec:
    """Return the validated sweep: known names, numeric axes, no duplicates.

    Parameters
    ----------
    study : str -- a name of ``ancf_core.sweep_studies.STUDIES``
    grid : sequence of ``NAME=...`` strings (see :func:`parse_grid`) or mapping
        name -> values, in axis order
    fixed : mapping name -> value, optional -- the ``--set`` values

    Raises
    ------
    ValueError -- one line naming the bad grid or parameter.
    """
    spec_study = get_study(study)
    raw_fixed = dict(fixed or {})
    if isinstance(grid, Mapping):
        pairs = [(str(k), tuple(v)) for k, v in grid.items()]
    else:
        pairs = [parse_grid(g) for g in grid]
    if not pairs:
        raise ValueError("grid: give at least one --grid NAME=VALUES")
    table: dict[str, SweepParameter] = spec_study.parameter_table(raw_fixed)
    known = ", ".join(table)
    seen: set[str] = set()
    axes = []
    for name, values in pairs:
        if name not in table:
            raise ValueError(
                f"grid: unknown parameter {name!r} of study {study} (known: {known})"
            )
        if name in seen:
            raise ValueError(f"grid: parameter {name!r} given twice")
        if name in raw_fixed:
            raise ValueError(f"grid: parameter {name!r} is also fixed by --set")
        seen.add(name)
        par = table[name]
        if not par.numeric:
            raise ValueError(
                f"grid: parameter {name!r} is not numeric; fix it with --set"
            )
        if not values:
            raise ValueError(f"grid {name}: empty list of values")
        converted = tuple(par.convert(v) for v in values)
        if len(set(converted)) != len(converted):
            raise ValueError(
                f"grid {name}: a value is given twice in {list(converted)}"
            )
        axes.append(GridAxis(name, converted, par.unit or "1", par.long_name))
    converted_fixed = {}
    for name, value in raw_fixed.items():
        if name not in table:
            raise ValueError(
                f"--set: unknown parameter {name!r} of study {study} (known: {known})"
            )
        converted_fixed[name] = table[name].convert(value)
    return SweepSpec(study, tuple(axes), converted_fixed)


# --- tasks and store ---------------------------------------------------------------


def run_task(
    study: str,
    values: Mapping[str, Any],
    index: int,
    store: str | None = None,
    key: str | None = None,
) -> TaskRecord:
    """Run one grid point; a failure is returned as a record, never raised.

    This is the function each Dask task calls, on a worker or in process.  With
    ``store`` and ``key``, a worker that sees that store (same file system, same sweep
    key) writes the point's file itself, in parallel with the others, and returns the
    record without its Dataset (``stored``); otherwise the client writes it.
    """
    t0, c0 = time.perf_counter(), time.process_time()
    ds = None
    try:
        ds = get_study(study).run(dict(values))
    # Any study error is the point's outcome, recorded; the sweep goes on.
    except Exception as exc:
        status, message = "failed", " ".join(f"{type(exc).__name__}: {exc}".split())
    else:
        status = str(ds.attrs.get("status", "completed"))
        detail = str(ds.attrs.get("message", ""))
        if status == "completed":
            message = ""
        else:
            message, status = (f"{status}: {detail}" if detail else status), "partial"
    record = TaskRecord(
        index,
        status,
        message,
        time.perf_counter() - t0,
        ds,
        cpu_time=time.process_time() - c0,
    )
    if store is not None and key is not None:
        try:
            st = SweepStore.open(store)
        except (OSError, ValueError):  # not visible from this worker: the client writes
            return record
        if st.key == key:
            st.write(record)
            record.dataset, record.stored = None, True
    return record


# --- combining ---------------------------------------------------------------------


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


def combine(spec: SweepSpec, records: Sequence[TaskRecord | None]) -> xr.Dataset:
    """Return one Dataset: the grid dims first, then the study's own dims.

    Points without data (failed or missing) hold NaN (floats), -1 (integers), False
    (booleans) or "" (strings); ``status`` and ``message`` say why.  Study dims whose
    size differs between points (a swept element count) are outer-joined on their index.
    """
    shape = spec.shape
    gdims = tuple(a.name for a in spec.axes)
    have = [
        (r.index, r.dataset) for r in records if r is not None and r.dataset is not None
    ]
    datasets = []
    for _, ds in have:
        clash = set(ds.dims) & set(gdims)
        if clash:
            raise ValueError(
                f"swept parameter(s) {sorted(clash)} clash with study dims"
            )
        if {"status", "message"} & set(ds.variables):
            raise ValueError("a study variable is named status or message")
        bare = [d for d in ds.dims if d not in ds.indexes]
        datasets.append(ds.assign_coords({d: np.arange(ds.sizes[d]) for d in bare}))
    if datasets:
        fills = {
            str(n): _fill_value(v.dtype)
            for d in datasets
            for n, v in {**d.data_vars, **d.coords}.items()
            if n not in d.indexes
        }
        datasets = list(xr.align(*datasets, join="outer", fill_value=fills))
        datasets = [d.reset_coords() for d in datasets]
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
    status = np.full(shape, "missing", dtype=object)
    message = np.full(shape, "", dtype=object)
    for r in records:
        if r is not None:
            multi = np.unravel_index(r.index, shape)
            status[multi], message[multi] = r.status, r.message
    data["status"] = xr.Variable(
        gdims,
        status,
        {"long_name": "outcome of the grid point: " + ", ".join(STATUSES)},
    )
    data["message"] = xr.Variable(
        gdims,
        message,
        {"long_name": "error of a failed point, study status of a partial one"},
    )
    for a in spec.axes:
        coords[a.name] = xr.Variable(
            a.name, np.asarray(a.values), {"units": a.unit, "long_name": a.long_name}
        )
    counts = {s: int(np.sum(status == s)) for s in STATUSES}
    attrs = _common_attrs([d for _, d in have])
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
    return xr.Dataset(data, coords=coords, attrs=attrs)


def open_sweep(store: str | Path) -> xr.Dataset:
    """Return the combined Dataset of a (possibly unfinished) store."""
    st = SweepStore.open(store)
    return combine(SweepSpec.from_manifest(st.manifest), st.records())


# --- scheduling ---------------------------------------------------------------------


@contextlib.contextmanager
def _dask_client(scheduler: Any, workers: int) -> Iterator[Any]:
    """Yield a Client: of ``scheduler`` (address or Client) or of a new LocalCluster."""
    from dask.distributed import Client, LocalCluster

    if isinstance(scheduler, Client):
        yield scheduler
        return
    if scheduler is not None:
        client = Client(str(scheduler), timeout="30s")
        try:
            yield client
        finally:
            client.close()
        return
    # One thread per worker process: the study code is single-threaded Python/CasADi,
    # and threads would share the GIL.  ":0": a free port, never another user's 8787.
    with LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        dashboard_address=":0",
        silence_logs=logging.ERROR,
    ) as cluster:
        with Client(cluster) as client:
            yield client


def _dashboard(client: Any) -> str | None:
    """Return the dashboard address, or None when no dashboard is served.

    The scheduler's HTTP service runs without bokeh too, but the dashboard pages need
    bokeh where the scheduler runs.
    """
    services = client.scheduler_info().get("services", {})
    if "dashboard" not in services:
        return None
    try:  # a lambda travels by value: the scheduler needs no ancfkit for this
        has_bokeh = client.run_on_scheduler(
            lambda: __import__("importlib.util").util.find_spec("bokeh") is not None
        )
    except Exception:  # an old or restricted scheduler: say nothing rather than guess
        return None
    if not has_bokeh:
        return None
    # A scheduler started without the dashboard (``dask scheduler --no-dashboard``)
    # still serves HTTP on its port, but /status is a 404: ask the page itself (bokeh
    # renders it in about 3 s on a loaded 2-core machine, hence the generous timeout).
    import urllib.error
    import urllib.request

    link = str(client.dashboard_link)
    try:
        with urllib.request.urlopen(link, timeout=10.0) as response:
            return link if response.status == 200 else None
    except (urllib.error.URLError, OSError, ValueError):
        return None


def run_sweep(
    study: str,
    grid: Sequence[str] | Mapping[str, Sequence[float]],
    store: str | Path,
    fixed: Mapping[str, Any] | None = None,
    *,
    scheduler: Any = None,
    workers: int = 2,
    retry_failed: bool = False,
    progress: Callable[[SweepProgress], None] | None = None,
) -> xr.Dataset:
    """Run a sweep (or the rest of one) and return its combined Dataset.

    Parameters
    ----------
    study : str -- ``simulate``, ``helicoseir`` or ``fmu`` (``sweep_studies.STUDIES``)
    grid : sequence of ``NAME=...`` strings or mapping name -> values -- the axes
    store : path -- the store directory (created, or resumed with the same arguments)
    fixed : mapping, optional -- fixed study parameters (SI)
    scheduler : None, str or distributed.Client -- None: a new LocalCluster of
        ``workers`` processes; an address: that scheduler; ``"in-process"``: no Dask,
        the points one by one in this process
    workers : int -- worker processes of the LocalCluster (>= 1)
    retry_failed : bool -- also recompute the points stored as failed
    progress : callable (SweepProgress) -> None, optional -- called once at start and
        after every stored point; an exception raised there cancels the sweep

    Returns
    -------
    xarray.Dataset -- see :func:`combine`; attrs ``n_computed`` (points computed by
    this run), ``n_damaged_recomputed`` (points whose file failed its content hash,
    recomputed by this run, each also logged as a warning) and ``store``

    Raises
    ------
    StoreInUse -- another sweep is using ``store`` (a ValueError: one line)
    ValueError -- a bad grid, parameter or store

    Examples
    --------
    >>> import tempfile
    >>> ds = run_sweep("simulate", ["n_elements=1,2"], tempfile.mkdtemp() + "/s",
    ...                {"scene": "pendulum", "t_end": 0.002}, scheduler="in-process")
    >>> ds.tip_y.dims, list(ds.status.values)
    (('n_elements', 'time'), ['completed', 'completed'])
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers={workers!r}: must be an integer >= 1")
    spec = make_spec(study, grid, fixed)
    with SweepStore.locked(store, spec) as st:
        return _run_locked(
            spec, st, scheduler, workers, retry_failed=retry_failed, progress=progress
        )


def _run_locked(
    spec: SweepSpec,
    st: SweepStore,
    scheduler: Any,
    workers: int,
    *,
    retry_failed: bool,
    progress: Callable[[SweepProgress], None] | None,
) -> xr.Dataset:
    """Run the sweep's missing points into the store ``st``, whose lock is held."""
    study = spec.study
    existing = st.records()
    damaged = [r for r in existing if r is not None and r.status == "damaged"]
    for r in damaged:
        aside = st.set_aside(r.index)
        logger.warning(
            "point %d (%s) is damaged (%s): recomputing it%s",
            r.index,
            ", ".join(f"{k}={v!r}" for k, v in spec.point(r.index).items()),
            r.message,
            f"; the damaged file is kept as {aside.name}" if aside else "",
        )
    todo = [
        i
        for i, r in enumerate(existing)
        if r is None
        or r.status == "damaged"
        or (retry_failed and r.status == "failed")
    ]
    done = spec.n_points - len(todo)
    failed = sum(1 for r in existing if r is not None and r.status == "failed")
    logger.info(
        "sweep %s: %d points, %d stored, %d to compute",
        study,
        spec.n_points,
        done,
        len(todo),
    )
    computed = 0

    def store_record(rec: TaskRecord, dashboard: str | None) -> None:
        nonlocal done, computed, failed
        old = existing[rec.index]
        if retry_failed and old is not None and old.status == "failed":
            failed -= 1
        if not rec.stored:
            st.write(rec)
        done, computed = done + 1, computed + 1
        failed += rec.status == "failed"
        if rec.status == "failed":
            logger.info("point %d failed: %s", rec.index, rec.message)
        if progress is not None:
            progress(
                SweepProgress(done, spec.n_points, computed, failed, dashboard, rec)
            )

    values = [{**spec.fixed, **spec.point(i)} for i in range(spec.n_points)]
    if todo and scheduler == IN_PROCESS:
        if progress is not None:
            progress(SweepProgress(done, spec.n_points, 0, failed))
        for i in todo:
            store_record(run_task(study, values[i], i), None)
    elif todo:
        from dask.distributed import as_completed

        with _dask_client(scheduler, workers) as client:
            dashboard = _dashboard(client)
            if dashboard:
                logger.info("Dask dashboard: %s", dashboard)
            if progress is not None:
                progress(SweepProgress(done, spec.n_points, 0, failed, dashboard))
            futures = {
                client.submit(
                    run_task,
                    study,
                    values[i],
                    i,
                    str(st.path.resolve()),
                    st.key,
                    pure=False,
                    key=f"ancf-sweep-{st.key[:12]}-{i}",
                ): i
                for i in todo
            }
            try:
                for fut in as_completed(futures):
                    try:
                        rec = fut.result()
                    except Exception as exc:  # worker lost (KilledWorker) etc.
                        rec = TaskRecord(
                            futures[fut],
                            "failed",
                            " ".join(f"{type(exc).__name__}: {exc}".split()),
                            float("nan"),
                        )
                    store_record(rec, dashboard)
            finally:
                client.cancel(list(futures))
    ds = combine(spec, st.records())
    write_netcdf(ds, st.path / "sweep.nc")
    ds.attrs.update(
        n_computed=computed, n_damaged_recomputed=len(damaged), store=str(st.path)
    )
    return ds
