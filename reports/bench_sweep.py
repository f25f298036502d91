"""Benchmark: a 16-point helicoseir sweep in process and on 1 and 2 Dask workers.

The study at each point is the rotating-chain continuation (helicoseir: 6 elements, the
straight chain and the first nontrivial branch, no 3D stability), the grid 16 bending
stiffnesses EI / (mu g L^3) from 1e-4 to 1e-2.  Three runs of the same sweep, each into
a fresh store: one by one in this process (no Dask), on a LocalCluster of 1 worker and
of 2 workers (cluster start-up included; it is also timed alone).  Speed-up = in-process
wall time / sweep wall time; overhead per task = (wall time on 1 worker - start-up -
in-process wall time) / tasks: serialization, scheduling, results travelling back and
the workers' first imports.  Also checks that the three Datasets are equal.

Writes reports/bench_sweep.md and reports/bench_sweep.csv.  The machine has 2 cores
shared with other users: absolute times are noisy, the load average is recorded.

Run: python reports/bench_sweep.py [--quick]
"""

from __future__ import annotations

import argparse
import csv
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import xarray as xr

from ancf_core.sweep import IN_PROCESS, SweepStore, run_sweep

HERE = Path(__file__).resolve().parent
G = 9.81  # [m s-2]; mu = 1 kg/m, L = 1 m: EI [N m2] = ratio * mu g L^3
FIXED = {"branches": 1, "n_elements": 6, "stability_3d": False}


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
    """Return median write and read times [s] of one point's file of ``store``."""
    record = store.read(0)
    assert record is not None
    writes, reads = [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        store.write(record)
        writes.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        store.read(0)
        reads.append(time.perf_counter() - t0)
    return {"write": float(np.median(writes)), "read": float(np.median(reads))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="4 points instead of 16")
    ap.add_argument("--out", type=Path, default=HERE)
    args = ap.parse_args()
    n = 4 if args.quick else 16
    grid = {"EI": [float(v) for v in np.geomspace(1e-4, 1e-2, n) * G]}
    # Warm-up: fills the compiled-kernel cache on disk, which the workers share.
    with tempfile.TemporaryDirectory() as tmp:
        run_sweep(
            "helicoseir",
            {"EI": grid["EI"][:1]},
            Path(tmp) / "w",
            FIXED,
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
                "helicoseir", grid, Path(tmp) / label.replace(" ", "_"), FIXED, **kwargs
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
                    "load_1min": load,
                }
            )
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
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "bench_sweep.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    lines = [
        "# Benchmark: a helicoseir sweep on Dask",
        "",
        f"`python reports/bench_sweep.py{' --quick' if args.quick else ''}`: {n} grid "
        "points (EI / (mu g L^3) = 1e-4 ... 1e-2, helicoseir continuation with "
        f"{FIXED['n_elements']} elements, the straight chain and branch 1, no 3D "
        "stability), run in process and on a LocalCluster of 1 and 2 single-threaded "
        "worker processes on this 2-core machine (shared with other users: see the "
        "load "
        "average). The three Datasets are equal (`xr.testing.assert_equal`).",
        "",
        "| run | tasks | wall [s] | cluster start [s] | sum of task times [s] | "
        "sum of task CPU times [s] | task-time ratio | speed-up | "
        "speed-up without start | overhead per task [s] | load (1 min) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        oh = (
            ""
            if np.isnan(r["overhead_per_task_s"])
            else f"{r['overhead_per_task_s']:.3f}"
        )
        lines.append(
            f"| {r['run']} | {r['tasks']} | {r['wall_s']:.2f} | {r['start_s']:.2f} | "
            f"{r['task_sum_s']:.2f} | {r['task_cpu_s']:.2f} | "
            f"{r['task_slowdown']:.2f} | {r['speedup']:.2f} | "
            f"{r['speedup_after_start']:.2f} | {oh} | {r['load_1min']:.1f} |"
        )
    lines += [
        "",
        "Speed-up = in-process wall time / wall time. Overhead per task = (1-worker "
        "wall "
        "time - cluster start - in-process wall time) / tasks: task serialization, "
        "scheduling, the task records travelling back (the workers write the "
        "points' files themselves) and each worker's first imports of the study "
        "code. The sum of task times is the "
        "time spent inside the study, as measured where it ran; the task-time ratio "
        "(to the in-process run) above 1 measures contention for the two cores (other "
        "users' jobs, and with 2 workers the client's own store I/O): the speed-up can "
        "only be read together with it. The tasks' CPU times stay about equal across "
        "the runs (the same work); the gap between wall and CPU time is waiting for a "
        "core.",
        "",
        f"Store I/O per point (median of 5, one helicoseir point's file of "
        f"{len(results['in-process'].data_vars)} variables, h5netcdf): write "
        f"{io['write']:.3f} s, read {io['read']:.3f} s. Every run writes each point "
        "once (the workers in parallel, the in-process run in line) and reads all "
        "points back once to build the Dataset, so about (write + read) x tasks of "
        "each in-process wall time is store I/O, not the study.",
        "",
    ]
    (out / "bench_sweep.md").write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
