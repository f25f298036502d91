"""Benchmark: static solve and tangent evaluation against n_elements, compiled vs not.

Prints a table and writes reports/bench_static.csv, reports/bench_static.md, the numbers
its caption states in reports/bench_static.json and the sidecar.  Times are medians of
repeated runs measured in the same process, so ratios (compiled / interpreted, cost per
element) are meaningful on a shared machine; absolute times are not.

Run: python reports/bench_static.py [--quick]
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import numpy as np

from _common import check, provenance_line, write_json, write_sidecar

from ancf_core.atomic import atomic_path, write_text
from ancf_core.scenes import get_scene
from ancf_core.solvers.static import solve_static

HERE = Path(__file__).parent


def median_time(fn, repeat: int) -> float:
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def run(sizes, repeat=5):
    rows = []
    spec = get_scene("cantilever")
    for n in sizes:
        row = {"n_elements": n}
        for compiled in (True, False):
            tag = "compiled" if compiled else "interpreted"
            t0 = time.perf_counter()
            sm = spec.make({"n_elements": n, "tip_force": 10.0}, compiled=compiled)
            row[f"build_{tag}_s"] = time.perf_counter() - t0
            model = sm.model
            rng = np.random.default_rng(0)
            q = model.q_ref + 1e-3 * rng.normal(size=model.q_ref.size)
            row[f"tangent_{tag}_s"] = median_time(lambda m=model, q=q: m.stiffness(q), 3 * repeat)
            row[f"force_{tag}_s"] = median_time(lambda m=model, q=q: m.elastic_force(q), 3 * repeat)
            row[f"static_{tag}_s"] = median_time(lambda m=model: solve_static(m), repeat)
        row["tangent_per_element_us"] = 1e6 * row["tangent_compiled_s"] / n
        row["speedup_tangent"] = row["tangent_interpreted_s"] / row["tangent_compiled_s"]
        row["speedup_static"] = row["static_interpreted_s"] / row["static_compiled_s"]
        rows.append(row)
        print(f"n={n:4d}  tangent {1e3 * row['tangent_compiled_s']:8.3f} ms compiled "
              f"({row['speedup_tangent']:.1f}x vs interpreted), "
              f"static {1e3 * row['static_compiled_s']:8.1f} ms "
              f"({row['speedup_static']:.1f}x), {row['tangent_per_element_us']:.2f} us/element",
              flush=True)
    return rows


def write(rows, stem: Path):
    keys = list(rows[0])
    with atomic_path(stem.with_suffix(".csv")) as tmp_w, open(tmp_w, "w", newline="") as f:
        w = csv.DictWriter(f, keys)
        w.writeheader()
        w.writerows(rows)
    ns = np.array([r["n_elements"] for r in rows], float)
    slope = np.polyfit(np.log(ns), np.log([r["tangent_compiled_s"] for r in rows]), 1)[0]
    lines = [
        "# Static solve and tangent evaluation vs number of elements",
        "",
        provenance_line(),
        "",
        "Planar cantilever, k = P L^2 / EI = 10 (4 load steps), medians in one run.",
        f"Log-log slope of compiled tangent time vs n_elements: {slope:.2f} "
        "(1 = linear; small meshes are dominated by the fixed call overhead).",
        "",
        "| n_elements | tangent compiled [ms] | tangent interpreted [ms] | ratio | "
        "static compiled [ms] | static interpreted [ms] | ratio | tangent per element [us] |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['n_elements']} | {1e3 * r['tangent_compiled_s']:.3f} | "
            f"{1e3 * r['tangent_interpreted_s']:.3f} | {r['speedup_tangent']:.1f} | "
            f"{1e3 * r['static_compiled_s']:.1f} | {1e3 * r['static_interpreted_s']:.1f} | "
            f"{r['speedup_static']:.1f} | {r['tangent_per_element_us']:.2f} |")
    write_text(stem.with_suffix(".md"), "\n".join(lines) + "\n")
    print("\n".join(lines))
    return slope


def write_caption(out: Path, rows, slope: float) -> None:
    """Write bench_static.json (the caption's numbers) and the sidecar of the table."""
    big = rows[-1]
    summary = {"tangent_slope": slope, "n_elements": [r["n_elements"] for r in rows],
               "largest": big}
    write_json(out / "bench_static.json", summary)
    js = "bench_static.json"
    s_t, n_t = f"{slope:.2f}", str(big["n_elements"])
    rt_t, rs_t = f"{big['speedup_tangent']:.1f}", f"{big['speedup_static']:.1f}"
    write_sidecar(out, "bench_static", [{
        "file": "bench_static.md", "title": "Static solve and tangent cost vs elements",
        "paragraph": "Planar cantilever (k = P L^2 / EI = 10, 4 load steps), medians "
                     "in one process, compiled (C) against interpreted (CasADi's "
                     "evaluator): "
                     f"the compiled tangent's time grows as n_elements^{s_t} (log-log "
                     f"slope); at {n_t} elements the compiled tangent is {rt_t} times "
                     f"and the static solve {rs_t} times faster. Data: "
                     "bench_static.csv, bench_static.json.",
        "checks": [check(js, "tangent_slope", slope, text=s_t),
                   check(js, "largest.n_elements", big["n_elements"], text=n_t),
                   check(js, "largest.speedup_tangent", big["speedup_tangent"],
                         text=rt_t),
                   check(js, "largest.speedup_static", big["speedup_static"],
                         text=rs_t)]}], order=90)


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="sizes 8, 32, 128 only")
    ap.add_argument("--out", type=Path, default=HERE, help="output directory")
    args = ap.parse_args()
    sizes = [8, 32, 128] if args.quick else [8, 16, 32, 64, 128, 256]
    args.out.mkdir(parents=True, exist_ok=True)
    rows = run(sizes, repeat=3 if args.quick else 5)
    write_caption(args.out, rows, write(rows, args.out / "bench_static"))


if __name__ == "__main__":
    main()
