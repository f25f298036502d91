"""Benchmark of the helicoseir study: wall time per study and per continuation point.

Runs the study for the direct and the shooting method, with the 2D model and with the
3D cable restricted to its plane, against n_elements, plus the default study (modes 1-3,
2D direct, 3D stability).  Writes ``reports/helicoseir/bench.json`` and a Markdown table
``reports/helicoseir/bench.md``.  Timing lives here, not in the tests (STYLE.md 6).

A second section compares, in one run, the three ways to the 3D mode-1 branch up to
2.5 sqrt(g / L): direct (planar), rotating-frame shooting (planar, backward Euler) and
inertial-frame shooting (full 3D over T = 2 pi / omega, Floquet stability), written to
``reports/helicoseir/bench_frames.json`` and ``.md``; ``--frames-only`` runs just it.

Usage: ``python reports/bench_helicoseir.py [--out DIR] [--quick] [--frames-only]``.
Compilation of the element kernels is cached; the first run of a new mesh size
includes it (reported separately: a warm-up run builds every model first).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

from _common import HERE, provenance_line

from ancf_core.atomic import write_text

from helicoseir_study.chain import ChainModel, ChainParameters
from helicoseir_study.study import StudyOptions, run_study


def _case(params: ChainParameters, options: StudyOptions) -> dict:
    ChainModel(params)  # warm-up: compile (or load) the kernels outside the timing
    if options.stability_3d:
        ChainModel(params.with_model("3d"))
    t0 = time.perf_counter()
    ds = run_study(params, options)
    wall = time.perf_counter() - t0
    points = int(ds["n_points"].sum())
    return {
        "model": params.model,
        "method": options.method,
        "frame": options.frame if options.method == "shooting" else "",
        "n_elements": params.n_elements,
        "modes": list(options.modes),
        "stability_3d": options.stability_3d,
        "wall_time": wall,
        "points": points,
        "time_per_point": wall / max(points, 1),
        "wall_time_continuation": float(ds.attrs["wall_time_continuation"]),
        "wall_time_stability_3d": float(ds.attrs.get("wall_time_stability_3d", 0.0)),
        "bifurcation_omega": [float(w) for w in ds.attrs["bifurcation_omega"]],
        "status": ds.attrs["status"],
    }


def _meta() -> dict:
    return {
        "machine": platform.machine(),
        "python": platform.python_version(),
        "cpus": os.cpu_count(),
        "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }


def frames(out: Path, quick: bool) -> None:
    """Direct vs rotating-frame vs inertial-frame shooting, mode 1, one run."""
    rows = []
    for n in (4,) if quick else (4, 8, 20):
        params = ChainParameters(n_elements=n, model="3d")
        omega_max = 2.5 * params.omega_scale
        for method, frame in (
            ("direct", "rotating"),
            ("shooting", "rotating"),
            ("shooting", "inertial"),
        ):
            options = StudyOptions(
                modes=(1,),
                method=method,
                frame=frame,
                omega_max=omega_max,
                stability_3d=False,
            )
            row = _case(params, options)
            row["omega_max"] = omega_max
            rows.append(row)
            print(
                f"frames: n={n:3d} {method:8s} {frame:8s}: {row['wall_time']:7.2f} s, "
                f"{row['points']} points, {1e3 * row['time_per_point']:.1f} ms/point, "
                f"{row['status']}",
                flush=True,
            )
    meta = _meta()
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / "bench_frames.json",
        json.dumps({"meta": meta, "cases": rows}, indent=1)
    )
    lines = [
        "# helicoseir: direct vs rotating-frame vs inertial-frame shooting",
        "",
        provenance_line(),
        "",
        f"{meta['date']}, {meta['cpus']} CPUs, Python {meta['python']}, one run "
        "(ratios within a mesh size are meaningful; the machine is shared).  3D "
        "cable, mode 1 (straight chain to 2.5 sqrt(g/L), branch from omega_1 to "
        "2.5 sqrt(g/L)), no "
        "gyroscopic post-processing.  direct and rotating shooting follow the planar "
        "restriction (backward Euler, 4 steps); inertial shooting follows the full 3D "
        "chain over T = 2 pi/omega (generalized-alpha, 64 steps, state 4 n, Floquet "
        "multipliers at every point) from 1.02 omega_1.",
        "",
        "| n_elements | method | frame | wall [s] | points | ms/point | x direct "
        "| status |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        base = next(
            b["time_per_point"]
            for b in rows
            if b["n_elements"] == r["n_elements"] and b["method"] == "direct"
        )
        lines.append(
            f"| {r['n_elements']} | {r['method']} | {r['frame'] or '-'} | "
            f"{r['wall_time']:.2f} | {r['points']} | "
            f"{1e3 * r['time_per_point']:.1f} | {r['time_per_point'] / base:.1f} | "
            f"{r['status']} |"
        )
    write_text(out / "bench_frames.md", "\n".join(lines) + "\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=HERE, help="output directory")
    ap.add_argument("--quick", action="store_true", help="reduced set for CI")
    ap.add_argument("--frames-only", action="store_true", help="only the frames table")
    args = ap.parse_args(sys.argv[1:])
    out = Path(args.out) / "helicoseir"
    frames(out, args.quick)
    if args.frames_only:
        return
    cases = [(ChainParameters(), StudyOptions())]  # the default study
    sizes_direct = (10, 20) if args.quick else (10, 20, 40)
    sizes_shooting = (6,) if args.quick else (6, 10, 20)
    for model in ("2d", "3d"):
        for n in sizes_direct:
            cases.append(
                (
                    ChainParameters(n_elements=n, model=model),
                    StudyOptions(stability_3d=False),
                )
            )
        for n in sizes_shooting:
            cases.append(
                (
                    ChainParameters(n_elements=n, model=model),
                    StudyOptions(modes=(1,), method="shooting", stability_3d=False),
                )
            )
    rows = []
    for params, options in cases:
        row = _case(params, options)
        rows.append(row)
        print(
            f"{row['model']} {row['method']:8s} n={row['n_elements']:3d} "
            f"modes={row['modes']} 3D={int(row['stability_3d'])}: "
            f"{row['wall_time']:7.2f} s, {row['points']} points, "
            f"{1e3 * row['time_per_point']:.1f} ms/point",
            flush=True,
        )
    out.mkdir(parents=True, exist_ok=True)
    meta = _meta()
    write_text(out / "bench.json", json.dumps({"meta": meta, "cases": rows}, indent=1))
    lines = [
        "# helicoseir benchmark",
        "",
        provenance_line(),
        "",
        f"{meta['date']}, {meta['cpus']} CPUs, Python {meta['python']}.  Wall times "
        "exclude kernel compilation (cached).",
        "",
        "| model | method | n_elements | modes | 3D stability | wall [s] | points "
        "| ms/point |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['model']} | {r['method']} | {r['n_elements']} | "
            f"{' '.join(map(str, r['modes']))} | "
            f"{'yes' if r['stability_3d'] else 'no'} | {r['wall_time']:.2f} | "
            f"{r['points']} | "
            f"{1e3 * r['time_per_point']:.1f} |"
        )
    write_text(out / "bench.md", "\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
