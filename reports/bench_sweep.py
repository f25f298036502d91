"""Benchmark: a 16-point helicoseir sweep in process and on 1 and 2 Dask workers.

The study at each point is the rotating-chain continuation (helicoseir: 40 elements, the
straight chain and the first two nontrivial branches, with the 3D stability of every
point: about 5-7 s of CPU a point, single-threaded), the grid 16 bending stiffnesses EI
/ (mu g L^3) from 1e-4 to 1e-2. Three runs of the same sweep, each into a fresh store:
one by one in this process (no Dask), on a LocalCluster of 1 worker and of 2 workers
(cluster start-up included; it is also timed alone), all with one BLAS thread per
process. Speed-up = in-process wall time / sweep wall time; overhead per task = (wall
time on 1 worker - start-up - in-process wall time) / tasks: serialization, scheduling,
results travelling back and the workers' first imports. Also checks that the three
Datasets are equal, and times the store's per-point write and read (the ``.npz`` point
files with their content hash) against the netCDF files of store format 1 for the same
point.

Prints the table and writes reports/bench_sweep.md and reports/bench_sweep.csv, with
the commit, core count and load average.  The machine has 2 cores shared with other
users: absolute times are noisy; read the speed-ups with the load and the task-time
ratio.

Run: python reports/bench_sweep.py [--quick]   (quick: 4 points of 6 elements, no 3D)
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
import csv  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import xarray as xr  # noqa: E402
from _common import provenance  # noqa: E402

from ancf_core.atomic import atomic_path, write_text  # noqa: E402
from ancf_core.results import write_netcdf  # noqa: E402
from ancf_core.sweep import IN_PROCESS, SweepStore, run_sweep  # noqa: E402
from ancf_core.sweep_cli_studies import STUDIES  # noqa: E402

HERE = Path(__file__).resolve().parent
G = 9.81  # [m s-2]; mu = 1 kg/m, L = 1 m: EI [N m2] = ratio * mu g L^3
FIXED = {"branches": 2, "n_elements": 40, "stability_3d": True}
FIXED_QUICK = {"branches": 1, "n_elements": 6, "stability_3d": False}


def cluster_start_time(workers: int) -> float:
    """Return the wall time [s] to start and stop a LocalCluster with a Client."""
    from dask.distributed import Client, LocalCluster

    t0 = time.perf_counter()
    with (
        LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0",
        ) as cluster,
        Client(cluster) as client,
    ):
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


def table(rows: list[dict]) -> list[str]:
    """Return the Markdown table of the runs."""
    lines = [
        "| run | tasks | completed | wall [s] | cluster start [s] | "
        "sum of task times [s] | "
        "sum of task CPU times [s] | task-time ratio | speed-up | "
        "speed-up without start | overhead per task [s] | load (1 min) start/end |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        oh = (
            ""
            if np.isnan(r["overhead_per_task_s"])
            else f"{r['overhead_per_task_s']:.3f}"
        )
        lines.append(
            f"| {r['run']} | {r['tasks']} | {r['completed']} | {r['wall_s']:.2f} | "
            f"{r['start_s']:.2f} | "
            f"{r['task_sum_s']:.2f} | {r['task_cpu_s']:.2f} | "
            f"{r['task_slowdown']:.2f} | {r['speedup']:.2f} | "
            f"{r['speedup_after_start']:.2f} | {oh} | "
            f"{r['load_start']:.1f} / {r['load_end']:.1f} |"
        )
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="4 small points instead of 16")
    ap.add_argument("--out", type=Path, default=HERE)
    args = ap.parse_args()
    n = 4 if args.quick else 16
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
    rows = []
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for label, kwargs in (
            ("in-process", {"scheduler": IN_PROCESS}),
            ("1 worker", {"workers": 1}),
            ("2 workers", {"workers": 2}),
        ):
            load = os.getloadavg()[0]
            t0 = time.perf_counter()
            ds = run_sweep(
                STUDIES["helicoseir"], grid, Path(tmp) / label.replace(" ", "_"), fixed, **kwargs
            )
            wall = time.perf_counter() - t0
            results[label] = ds
            rows.append(
                {
                    "run": label,
                    "tasks": n,
                    "wall_s": wall,
                    "task_sum_s": float(ds.attrs["wall_time_tasks"]),
                    "task_cpu_s": float(ds.attrs["cpu_time_tasks"]),
                    "completed": int(ds.attrs["n_completed"]),
                    "load_start": load,
                    "load_end": os.getloadavg()[0],
                }
            )
            print(f"{label}: {wall:.1f} s (load {load:.1f})", flush=True)
        starts = {1: cluster_start_time(1), 2: cluster_start_time(2)}
        io = store_io_times(SweepStore.open(Path(tmp) / "in-process"))
    for label in ("1 worker", "2 workers"):
        xr.testing.assert_equal(results[label], results["in-process"])
    base = rows[0]["wall_s"]
    for row in rows:
        workers = {"in-process": 0, "1 worker": 1, "2 workers": 2}[row["run"]]
        row["start_s"] = starts.get(workers, 0.0)
        row["task_slowdown"] = row["task_sum_s"] / rows[0]["task_sum_s"]
        row["speedup"] = base / row["wall_s"]
        row["speedup_after_start"] = base / (row["wall_s"] - row["start_s"])
        row["overhead_per_task_s"] = (
            (row["wall_s"] - row["start_s"] - base) / n
            if workers == 1
            else float("nan")
        )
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
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    with atomic_path(out / "bench_sweep.csv") as tmp, open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    n_vars = len(results["in-process"].data_vars)
    per_task = rows[0]["task_sum_s"] / n
    dirty = " with uncommitted code changes" if prov["dirty"] else ""
    nb = fixed["branches"]
    branches = "branch 1" if nb == 1 else f"branches 1-{nb}"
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
        f"{per_task:.1f} s a point in process), run in process and on a "
        "LocalCluster of 1 and 2 single-threaded worker processes on this 2-core "
        "machine (shared with other users: see the load average), one BLAS thread "
        "per process everywhere (as Dask gives its workers). The three "
        "Datasets are equal (`xr.testing.assert_equal`).",
        "",
        *table(rows),
        "",
        "Speed-up = in-process wall time / wall time. Overhead per task = (1-worker "
        "wall time - cluster start - in-process wall time) / tasks: task "
        "serialization, scheduling, the task records travelling back (the workers "
        "write the points' files themselves) and each worker's first imports of the "
        "study code. The sum of task times is the time spent inside the study, as "
        "measured where it ran; the task-time ratio (to the in-process run) above 1 "
        "measures contention for the two cores (other users' jobs, and with 2 "
        "workers the client's own work): the speed-up can only be read together with "
        "it. The tasks' CPU times stay about equal across the runs (the same work); "
        "the gap between wall and CPU time is waiting for a core.",
        "",
        f"Store I/O per point (median of 5, one helicoseir point of {n_vars} "
        "variables): the store's `.npz` point file with its SHA-256, write "
        f"{io['write']:.4f} s, read and verify {io['read']:.4f} s; the same point as "
        f"a netCDF file (h5netcdf, store format 1): write {io['write_nc']:.3f} s, "
        f"read {io['read_nc']:.3f} s, i.e. {1e3 * io['write_nc'] / n_vars:.0f} ms and "
        f"{1e3 * io['read_nc'] / n_vars:.0f} ms a variable: netCDF's cost is HDF5's "
        "per-variable object and dimension-scale bookkeeping, not the data.",
        "",
    ]
    write_text(out / "bench_sweep.md", "\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
