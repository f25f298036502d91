"""Running a sweep: one task per grid point, on Dask or in this process, resumable.

Each point is one task on a ``dask.distributed`` cluster -- a ``LocalCluster`` of
``workers`` single-threaded processes by default, an existing scheduler when an address
is given -- or, with ``scheduler="in-process"``, run one by one in this process (the
reference a cluster run must equal bit for bit).  A finished point's file is written the
moment the task finishes: by the worker when it sees the store, else by the client when
the result arrives.  This module owns the scheduling; the grid, the store and the
combination are :mod:`ancf_core.sweep.grid`, :mod:`~ancf_core.sweep.store` and
:mod:`~ancf_core.sweep.combine`.
"""

from __future__ import annotations

import contextlib
import logging
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import xarray as xr

from ancf_core.results import write_netcdf
from ancf_core.sweep.combine import combine
from ancf_core.sweep.grid import SweepSpec, make_spec
from ancf_core.sweep.store import StoreInUse, SweepStore, TaskRecord
from ancf_core.sweep.study import SweepStudy

__all__ = ["IN_PROCESS", "StoreInUse", "SweepProgress", "run_sweep", "run_task"]

# The package's name: its messages read "WARNING ancf_core.sweep: ..." on stderr.
logger = logging.getLogger("ancf_core.sweep")

#: ``scheduler`` value that runs the points one by one in this process, without Dask.
IN_PROCESS = "in-process"


@dataclass(frozen=True)
class SweepProgress:
    """A progress event: ``done`` of ``total`` points are in the store."""

    done: int
    total: int
    computed: int
    failed: int
    dashboard: str | None = None
    last: TaskRecord | None = None


def run_task(
    study: SweepStudy,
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
        ds = study.run(dict(values))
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


#: Dask settings of the sweep's own LocalCluster (not of a scheduler given by address).
#: Its workers run one long single-threaded task at a time, so Dask's defaults for
#: data-heavy workloads cost CPU and buy nothing here (reports/bench_sweep.py compares
#: both; one 6 s helicoseir point of 40 elements in a worker, measured at a load of 11:
#: process CPU 8.8-9.8 s with the defaults, 6.5-7.1 s with these, 6.2-6.5 s in a plain
#: process):
#:
#: - ``MALLOC_TRIM_THRESHOLD_`` unset: the nanny sets it to 64 kB, and setting it
#:   turns off glibc's adaptive mmap threshold, so every array over 128 kB is a fresh
#:   mmap whose pages fault in again (130 000-150 000 minor faults and 0.55 s of
#:   system time a point, against 20 000-36 000 and 0.1 s);
#: - no statistical profiler (a stack sample every 10 ms) and the system and memory
#:   monitors every 5 s and 1 s instead of 0.5 s and 0.1 s: the worker's event loop
#:   otherwise spends several per cent of every wall-clock second, more per point the
#:   longer a point waits for a shared core (1.2-1.9 s a point, against 0.4-0.5 s;
#:   the task's own thread spends the same CPU either way).
LOCAL_CLUSTER_CONFIG: dict[str, Any] = {
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
    "distributed.worker.profile.enabled": False,
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",
}


@contextlib.contextmanager
def _dask_client(scheduler: Any, workers: int) -> Iterator[Any]:
    """Yield a Client: of ``scheduler`` (address or Client) or of a new LocalCluster."""
    from dask.distributed import Client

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
    with local_cluster_client(workers) as client:
        yield client


@contextlib.contextmanager
def local_cluster_client(
    workers: int, config: Mapping[str, Any] = LOCAL_CLUSTER_CONFIG
) -> Iterator[Any]:
    """Yield a Client of the sweep's own LocalCluster of ``workers`` processes, closed
    on exit; ``config``: the Dask settings (`LOCAL_CLUSTER_CONFIG`; ``{}``: Dask's
    defaults, as reports/bench_sweep.py compares)."""
    import dask
    from dask.distributed import Client, LocalCluster

    # One thread per worker process: the study code is single-threaded Python/CasADi,
    # and threads would share the GIL.  ":0": a free port, never another user's 8787.
    with (
        dask.config.set(dict(config)),
        LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0",
            silence_logs=logging.ERROR,
        ) as cluster,
        Client(cluster) as client,
    ):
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
    study: SweepStudy,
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
    study : SweepStudy -- the study run at every point (the ``ancf sweep`` command's:
        ``STUDIES`` of the CLI layer: simulate, helicoseir, fmu)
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
    xarray.Dataset -- see :func:`~ancf_core.sweep.combine.combine`; attrs
    ``n_computed`` (points computed by this run), ``n_damaged_recomputed`` (points
    whose file failed its content hash, recomputed by this run, each also logged as a
    warning) and ``store``

    Raises
    ------
    StoreInUse -- another sweep is using ``store`` (a ValueError: one line)
    ValueError -- a bad grid, parameter or store

    Examples
    --------
    A study of one parameter (in process: a Dask worker would need module-level
    functions, which pickle by reference):

    >>> import tempfile
    >>> from ancf_core.sweep import SweepParameter, SweepStudy
    >>> area = SweepStudy(
    ...     "area", "area of a square",
    ...     lambda given: (SweepParameter("side", "m", "side of the square"),),
    ...     lambda v: xr.Dataset({"area": ((), v["side"] ** 2, {"units": "m2"})}))
    >>> ds = run_sweep(area, ["side=1:3:3"], tempfile.mkdtemp() + "/s",
    ...                scheduler="in-process")
    >>> ds.area.values.tolist(), list(ds.status.values)
    ([1.0, 4.0, 9.0], ['completed', 'completed', 'completed'])
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers={workers!r}: must be an integer >= 1")
    spec = make_spec(study, grid, fixed)
    with SweepStore.locked(store, spec) as st:
        run = _Run(spec, study, st, retry_failed, progress)
        run.start()
        if run.todo and scheduler == IN_PROCESS:
            run.in_process()
        elif run.todo:
            run.on_dask(scheduler, workers)
        ds = combine(spec, st.records())
        write_netcdf(ds, st.path / "sweep.nc")
        ds.attrs.update(
            n_computed=run.computed,
            n_damaged_recomputed=len(run.damaged),
            store=str(st.path),
        )
        return ds


class _Run:
    """One run of a sweep into its store ``st``, whose lock is held: what is left to
    compute, the points stored so far, and the progress events."""

    def __init__(
        self,
        spec: SweepSpec,
        study: SweepStudy,
        st: SweepStore,
        retry_failed: bool,
        progress: Callable[[SweepProgress], None] | None,
    ):
        self.spec, self.study, self.st = spec, study, st
        self.retry_failed, self.progress = retry_failed, progress
        self.existing = st.records()
        self.damaged = [
            r for r in self.existing if r is not None and r.status == "damaged"
        ]
        self.todo = [
            i
            for i, r in enumerate(self.existing)
            if r is None
            or r.status == "damaged"
            or (retry_failed and r.status == "failed")
        ]
        self.done = spec.n_points - len(self.todo)
        self.failed = sum(
            1 for r in self.existing if r is not None and r.status == "failed"
        )
        self.computed = 0
        self.values = [{**spec.fixed, **spec.point(i)} for i in range(spec.n_points)]

    def start(self) -> None:
        """Set the damaged points' files aside (each reported) and log the plan."""
        for r in self.damaged:
            aside = self.st.set_aside(r.index)
            logger.warning(
                "point %d (%s) is damaged (%s): recomputing it%s",
                r.index,
                ", ".join(f"{k}={v!r}" for k, v in self.spec.point(r.index).items()),
                r.message,
                f"; the damaged file is kept as {aside.name}" if aside else "",
            )
        logger.info(
            "sweep %s: %d points, %d stored, %d to compute",
            self.spec.study,
            self.spec.n_points,
            self.done,
            len(self.todo),
        )

    def report(self, dashboard: str | None = None) -> None:
        """Send the first progress event (nothing computed yet)."""
        if self.progress is not None:
            self.progress(
                SweepProgress(self.done, self.spec.n_points, 0, self.failed, dashboard)
            )

    def store(self, rec: TaskRecord, dashboard: str | None) -> None:
        """Write a finished point (unless its worker did), count it, report it."""
        old = self.existing[rec.index]
        if self.retry_failed and old is not None and old.status == "failed":
            self.failed -= 1
        if not rec.stored:
            self.st.write(rec)
        self.done, self.computed = self.done + 1, self.computed + 1
        self.failed += rec.status == "failed"
        if rec.status == "failed":
            logger.info("point %d failed: %s", rec.index, rec.message)
        if self.progress is not None:
            self.progress(
                SweepProgress(
                    self.done,
                    self.spec.n_points,
                    self.computed,
                    self.failed,
                    dashboard,
                    rec,
                )
            )

    def in_process(self) -> None:
        """Compute the points one by one in this process."""
        self.report()
        for i in self.todo:
            self.store(run_task(self.study, self.values[i], i), None)

    def on_dask(self, scheduler: Any, workers: int) -> None:
        """Compute the points as Dask tasks, storing each as it finishes."""
        from dask.distributed import as_completed

        st = self.st
        with _dask_client(scheduler, workers) as client:
            dashboard = _dashboard(client)
            if dashboard:
                logger.info("Dask dashboard: %s", dashboard)
            self.report(dashboard)
            futures = {
                client.submit(
                    run_task,
                    self.study,
                    self.values[i],
                    i,
                    str(st.path.resolve()),
                    st.key,
                    pure=False,
                    key=f"ancf-sweep-{st.key[:12]}-{i}",
                ): i
                for i in self.todo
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
                    self.store(rec, dashboard)
            finally:
                client.cancel(list(futures))
