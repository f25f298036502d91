"""Benchmark of the helicoseir study: wall time per study and per continuation point.

Runs the study for the direct and the shooting method, with the 2D model and with the
3D cable restricted to its plane, against n_elements, plus the default study (modes 1-3,
2D direct, 3D stability).  Writes ``reports/helicoseir/bench.json`` and a Markdown table
``reports/helicoseir/bench.md``.  Timing lives here, not in the tests (STYLE.md 6).

Usage: ``python reports/bench_helicoseir.py [--out DIR] [--quick]``.  Compilation of the element
kernels is cached; the first run of a new mesh size includes it (reported separately:
a warm-up run builds every model first).
"""

from __future__ import annotations

import json
import os
import platform
import time
from pathlib import Path

from _common import parse_args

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


def main() -> None:
    args = parse_args(__doc__)
    out = Path(args.out) / "helicoseir"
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
    meta = {
        "machine": platform.machine(),
        "python": platform.python_version(),
        "cpus": os.cpu_count(),
        "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    (out / "bench.json").write_text(json.dumps({"meta": meta, "cases": rows}, indent=1))
    lines = [
        "# helicoseir benchmark",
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
            f"{' '.join(map(str, r['modes']))} | {'yes' if r['stability_3d'] else 'no'} "
            f"| {r['wall_time']:.2f} | {r['points']} | "
            f"{1e3 * r['time_per_point']:.1f} |"
        )
    (out / "bench.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
