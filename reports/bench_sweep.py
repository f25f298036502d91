"""Benchmark: a helicoseir sweep in process and on 1 and 2 Dask workers, CPU per point.

The study at each point is the rotating-chain continuation (helicoseir: 40 elements, the
straight chain and the first two nontrivial branches, with the 3D stability of every
point: about 5-7 s of CPU a point, single-threaded), the grid N bending stiffnesses EI
/ (mu g L^3) from 1e-4 to 1e-2 (N = 16 by default).  Four runs of the same sweep, each
into a fresh store: one by one in this process (no Dask); on the sweep's own
LocalCluster of 1 and of 2 workers (``ancf_core.sweep.schedule.LOCAL_CLUSTER_CONFIG``);
and on a LocalCluster of 2 workers with Dask's default settings, passed in as a Client.
Every process runs one BLAS thread.

The machine has 2 cores shared with other users, whose load changes wall times from one
run to the next.  So every run also counts its CPU time: of this process (client,
scheduler, nannies) and of the worker processes (``RUSAGE_CHILDREN`` once the cluster
is closed), and per point the CPU the task's process spent in the study.  From these,
the speed-up the CPU figures imply on 2 free cores: the in-process run's CPU over
(the longest worker's share of the tasks' CPU, handing the points out in order to the
first free worker, plus the run's CPU outside the tasks spread over the cores).

Also checks that the Datasets are equal, and times the store's per-point write and read
(the ``.npz`` point files with their content hash) against netCDF files of store format
1 for the same point.  Prints the table and writes reports/bench_sweep.md and
reports/bench_sweep.csv with the commit, core count and load average.

Run: python reports/bench_sweep.py [--quick] [--points N]
    (quick: 4 points of 6 elements, no 3D)
"""

from __future__ import annotations

import os

# One BLAS thread in this process too, as Dask's nanny gives each worker
# (distributed.nanny.pre-spawn-environ): the in-process reference and the workers then
# do the same single-threaded work.  With OpenBLAS's default 2 threads on this shared
# 2-core machine the in-process run spent twice the CPU (measured: 114 s against 63 s
# for the same 16 points at a load of 10) and ran slower than one worker.
for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_name] = "1"

import argparse  # noqa: E402
import contextlib  # noqa: E402
import csv  # noqa: E402
import heapq  # noqa: E402
import resource  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import xarray as xr  # noqa: E402
from _common import provenance  # noqa: E402

from ancf_core.atomic import atomic_path, write_text  # noqa: E402
from ancf_core.cli.sweep_studies import STUDIES  # noqa: E402
from ancf_core.results import write_netcdf  # noqa: E402
from ancf_core.sweep import IN_PROCESS, SweepStore, run_sweep  # noqa: E402
from ancf_core.sweep.schedule import local_cluster_client  # noqa: E402

HERE = Path(__file__).resolve().parent
G = 9.81  # [m s-2]; mu = 1 kg/m, L = 1 m: EI [N m2] = ratio * mu g L^3
FIXED = {"branches": 2, "n_elements": 40, "stability_3d": True}
FIXED_QUICK = {"branches": 1, "n_elements": 6, "stability_3d": False}
#: (label, workers, how): "in-process", the sweep's own LocalCluster, or a LocalCluster
#: with Dask's default settings given to run_sweep as a Client.
RUNS = (
    ("in-process", 0, "in-process"),
    ("1 worker", 1, "own"),
    ("2 workers", 2, "own"),
    ("2 workers, Dask defaults", 2, "defaults"),
)


def cpu_seconds() -> float:
    """Return the CPU time [s] of this process and of its ended children."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def makespan(costs: list[float], workers: int) -> float:
    """Return the finish time of ``costs`` handed out in order to the first free worker."""
    free = [0.0] * workers
    for c in costs:
        heapq.heappush(free, heapq.heappop(free) + c)
    return max(free)


@contextlib.contextmanager
def default_cluster(workers: int):
    """Yield a Client of a LocalCluster with Dask's default settings."""
    with local_cluster_client(workers, config={}) as client:
        yield client
    # The nanny sets its spawn environment in this process too (distributed's
    # pre-spawn-environ): keep it out of later runs.
    os.environ.pop("MALLOC_TRIM_THRESHOLD_", None)


def cluster_start_time(workers: int) -> float:
    """Return the wall time [s] to start and stop the sweep's LocalCluster."""
    t0 = time.perf_counter()
    with local_cluster_client(workers) as client:
        client.wait_for_workers(workers)
    return time.perf_counter() - t0


def store_io_times(store: SweepStore, repeat: int = 5) -> dict[str, float]:
    """Return median times [s] to write and read point 0 of ``store``.

    ``write``/``read``: the store's own point file; ``write_nc``/``read_nc``: the
    same point's Dataset as one netCDF file (h5netcdf), the format-1 point file.
    """
    record = store.read(0)
    assert record is not None and record.dataset is not None
    keys = ("write", "read", "write_nc", "read_nc")
    times: dict[str, list[float]] = {k: [] for k in keys}
    with tempfile.TemporaryDirectory() as tmp:
        nc = Path(tmp) / "point.nc"
        for _ in range(repeat):
            t0 = time.perf_counter()
            store.write(record)
            t1 = time.perf_counter()
            store.read(0)
            t2 = time.perf_counter()
            write_netcdf(record.dataset, nc)
            t3 = time.perf_counter()
            with xr.open_dataset(nc, engine="h5netcdf") as f:
                f.load()
            t4 = time.perf_counter()
            steps = (t1 - t0, t2 - t1, t3 - t2, t4 - t3)
            for key, dt in zip(keys, steps, strict=True):
                times[key].append(dt)
    return {k: float(np.median(v)) for k, v in times.items()}


def one_run(label: str, workers: int, how: str, grid: dict, fixed: dict, store: Path):
    """Run the sweep once; return its row (times, CPU) and its Dataset."""
    study = STUDIES["helicoseir"]
    load = os.getloadavg()[0]
    c0, t0 = cpu_seconds(), time.perf_counter()
    if how == "defaults":
        with default_cluster(workers) as client:
            ds = run_sweep(study, grid, store, fixed, scheduler=client)
    elif how == "own":
        ds = run_sweep(study, grid, store, fixed, workers=workers)
    else:
        ds = run_sweep(study, grid, store, fixed, scheduler=IN_PROCESS)
    wall, cpu = time.perf_counter() - t0, cpu_seconds() - c0
    task_cpu = [r.cpu_time for r in SweepStore.open(store).records() if r is not None]
    n = len(task_cpu)
    outside = cpu - sum(task_cpu)
    cores = os.cpu_count() or 1
    # On free cores: in process, all of the run's CPU one after the other; on workers,
    # the longest worker's tasks, the rest of the run's CPU spread over the cores.
    implied = cpu if workers == 0 else makespan(task_cpu, workers) + outside / cores
    row = {
        "run": label,
        "workers": workers,
        "tasks": n,
        "wall_s": wall,
        "task_sum_s": float(ds.attrs["wall_time_tasks"]),
        "task_cpu_s": float(ds.attrs["cpu_time_tasks"]),
        "run_cpu_s": cpu,
        "cpu_per_point_s": cpu / n,
        "task_cpu_per_point_s": float(np.mean(task_cpu)),
        "cpu_outside_tasks_s": outside,
        "implied_wall_s": implied,
        "completed": int(ds.attrs["n_completed"]),
        "load_start": load,
        "load_end": os.getloadavg()[0],
    }
    print(
        f"{label}: {wall:.1f} s wall, {cpu:.1f} s CPU (load {load:.1f})", flush=True
    )
    return row, ds


def table(rows: list[dict]) -> list[str]:
    """Return the Markdown table of the runs."""
    lines = [
        "| run | tasks | completed | wall [s] | CPU of the run [s] | "
        "CPU per point [s] | task CPU per point [s] | CPU outside the tasks [s] | "
        "speed-up | speed-up the CPU implies | cluster start [s] | "
        "sum of task times [s] | task-time ratio | overhead per task [s] | "
        "load (1 min) start/end |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        oh = (
            ""
            if np.isnan(r["overhead_per_task_s"])
            else f"{r['overhead_per_task_s']:.3f}"
        )
        lines.append(
            f"| {r['run']} | {r['tasks']} | {r['completed']} | {r['wall_s']:.2f} | "
            f"{r['run_cpu_s']:.2f} | {r['cpu_per_point_s']:.2f} | "
            f"{r['task_cpu_per_point_s']:.2f} | {r['cpu_outside_tasks_s']:.2f} | "
            f"{r['speedup']:.2f} | {r['implied_speedup']:.2f} | {r['start_s']:.2f} | "
            f"{r['task_sum_s']:.2f} | {r['task_slowdown']:.2f} | {oh} | "
            f"{r['load_start']:.1f} / {r['load_end']:.1f} |"
        )
    return lines


def derived(rows: list[dict], starts: dict[int, float], n: int) -> None:
    """Add speed-ups, start times and overheads to the rows (the first: in process)."""
    base = rows[0]
    for row in rows:
        row["start_s"] = starts.get(row["workers"], 0.0)
        row["task_slowdown"] = row["task_sum_s"] / base["task_sum_s"]
        row["speedup"] = base["wall_s"] / row["wall_s"]
        row["speedup_after_start"] = base["wall_s"] / (row["wall_s"] - row["start_s"])
        row["implied_speedup"] = base["implied_wall_s"] / row["implied_wall_s"]
        row["overhead_per_task_s"] = (
            (row["wall_s"] - row["start_s"] - base["wall_s"]) / n
            if row["run"] == "1 worker"
            else float("nan")
        )


def write_outputs(out: Path, rows: list[dict], io: dict, meta: dict) -> list[str]:
    """Write bench_sweep.csv and bench_sweep.md; return the Markdown lines."""
    prov = provenance()
    for row in rows:
        row.update(
            commit=prov["commit"],
            dirty=prov["dirty"],
            cores=prov["cpu_count"],
            store_write_s=io["write"],
            store_read_s=io["read"],
            netcdf_write_s=io["write_nc"],
            netcdf_read_s=io["read_nc"],
        )
    out.mkdir(parents=True, exist_ok=True)
    with atomic_path(out / "bench_sweep.csv") as tmp, open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    fixed, n = meta["fixed"], rows[0]["tasks"]
    dirty = " with uncommitted code changes" if prov["dirty"] else ""
    nb = fixed["branches"]
    branches = "branch 1" if nb == 1 else f"branches 1-{nb}"
    by = {r["run"]: r for r in rows}
    own, dflt = by["2 workers"], by["2 workers, Dask defaults"]
    lines = [
        "# Benchmark: a helicoseir sweep on Dask",
        "",
        f"Made by `{prov['script_command']}` at commit `{prov['commit'][:10]}`{dirty}, "
        f"{prov['date']}, {prov['cpu_count']} cores, load average "
        f"{prov['load_average_start']} at the start, {prov['load_average_end']} at "
        "the end.",
        "",
        f"{n} grid points (EI / (mu g L^3) = 1e-4 ... 1e-2, helicoseir continuation "
        f"with {fixed['n_elements']} elements, the straight chain and {branches}, "
        f"{'with' if fixed['stability_3d'] else 'no'} 3D stability: "
        f"{rows[0]['task_cpu_per_point_s']:.1f} s of CPU a point in process), run in "
        "process, on the sweep's own LocalCluster of 1 and 2 single-threaded worker "
        "processes, and on a LocalCluster of 2 with Dask's default settings, on this "
        "2-core machine (shared with other users: see the load average), one BLAS "
        "thread per process everywhere. The Datasets are equal "
        "(`xr.testing.assert_equal`).",
        "",
        *table(rows),
        "",
        "CPU of the run: this process (client, and for a LocalCluster its scheduler and "
        "nannies) and the worker processes, start-up and shut-down included. Task CPU: "
        "what the task's process spent while the study ran (a worker's event loop "
        "included). Speed-up = in-process wall time / wall time: on a shared machine "
        "the sessions share the cores (the kernel's autogroup scheduling gives each "
        "login session an equal share, whatever its number of processes), so under "
        "load two workers get the share of one session, as the in-process run does. "
        "The speed-up the CPU implies is the one on 2 free cores: in process the run's "
        "CPU, one after the other; on k workers, the longest worker's share of the "
        "tasks' CPU (the points handed out in order to the first free worker) plus "
        "the run's CPU outside the tasks spread over the cores. Overhead per task = "
        "(1-worker wall time - cluster start - in-process wall time) / tasks. The "
        "task-time ratio is the sum of task wall times over the in-process one: above "
        "1, the tasks waited for a core.",
        "",
        f"The sweep's LocalCluster against Dask's defaults, 2 workers: task CPU per "
        f"point {own['task_cpu_per_point_s']:.2f} s against "
        f"{dflt['task_cpu_per_point_s']:.2f} s ({rows[0]['task_cpu_per_point_s']:.2f} "
        f"s in process), CPU of the run per point {own['cpu_per_point_s']:.2f} s "
        f"against {dflt['cpu_per_point_s']:.2f} s. The defaults that cost CPU here "
        "(`LOCAL_CLUSTER_CONFIG` in ancf_core/sweep/schedule.py): the nanny's "
        "`MALLOC_TRIM_THRESHOLD_`, which turns off glibc's adaptive mmap threshold "
        "(every large array a fresh mmap, its pages faulted in again: system time), "
        "and the worker's statistical profiler and system and memory monitors, whose "
        "event-loop work is paid per wall-clock second, so more per point the longer "
        "a point waits for a shared core.",
        "",
        f"Store I/O per point (median of 5, one helicoseir point of {meta['n_vars']} "
        "variables): the store's `.npz` point file with its SHA-256, write "
        f"{io['write']:.4f} s, read and verify {io['read']:.4f} s; the same point as "
        f"a netCDF file (h5netcdf, store format 1): write {io['write_nc']:.3f} s, "
        f"read {io['read_nc']:.3f} s.",
        "",
    ]
    write_text(out / "bench_sweep.md", "\n".join(lines))
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="4 small points instead of 16")
    ap.add_argument("--points", type=int, default=None, help="grid points (16)")
    ap.add_argument("--out", type=Path, default=HERE)
    args = ap.parse_args()
    n = args.points or (4 if args.quick else 16)
    if n < 2:
        ap.error(f"--points {n}: must be >= 2")
    fixed = FIXED_QUICK if args.quick else FIXED
    grid = {"EI": [float(v) for v in np.geomspace(1e-4, 1e-2, n) * G]}
    # Warm-up: fills the compiled-kernel cache on disk, which the workers share.
    with tempfile.TemporaryDirectory() as tmp:
        run_sweep(
            STUDIES["helicoseir"],
            {"EI": grid["EI"][:1]},
            Path(tmp) / "w",
            fixed,
            scheduler=IN_PROCESS,
        )
    rows, results = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        for label, workers, how in RUNS:
            store = Path(tmp) / label.replace(" ", "_").replace(",", "")
            row, results[label] = one_run(label, workers, how, grid, fixed, store)
            rows.append(row)
        starts = {1: cluster_start_time(1), 2: cluster_start_time(2)}
        io = store_io_times(SweepStore.open(Path(tmp) / "in-process"))
    for label, ds in results.items():
        xr.testing.assert_equal(ds, results["in-process"])
    derived(rows, starts, n)
    meta = {"fixed": fixed, "n_vars": len(results["in-process"].data_vars)}
    print("\n".join(write_outputs(args.out, rows, io, meta)))


if __name__ == "__main__":
    main()
