"""Benchmark: tangent (and force) evaluation cost per element for every element type.

For each element family the generated tangent dQ/de is mapped over N elements, compiled
to C (ancf_core.compile, into an empty temporary cache: its compile time is a cold
build) and timed against CasADi's evaluator.  Writes
reports/bench_elements.csv and reports/bench_elements.md, the numbers its caption states
in reports/bench_elements.json and the sidecar.  Times are medians in one
process, so ratios between elements are meaningful on a shared machine; absolute times are
not (the machine load is recorded).

Run: python reports/bench_elements.py [--quick]
"""

from __future__ import annotations

import argparse
import csv
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from _common import check, provenance_line, write_json, write_sidecar

from ancf_core.atomic import atomic_path, write_text
from ancf_core.compile import compile_function
from ancf_core.elements.beam2d import Beam2D
from ancf_core.elements.beam3d import Beam3D
from ancf_core.elements.cable3d import Cable3D
from ancf_core.elements.plate import KirchhoffPlate

HERE = Path(__file__).parent

#: (label, element, parameter row, straight/flat reference coordinates, quadrature note)
CASES = [
    (
        "beam2d",
        Beam2D(),
        [0.1, 1e7, 1.0],
        "5 + 5 Gauss points (axial, bending): rational integrands; 5 exact to degree 9",
    ),
    (
        "cable3d",
        Cable3D(),
        [0.1, 1e7, 1.0],
        "5 + 5: as beam2d (same strain measures; the squared norm of r' x r'' is smooth)",
    ),
    (
        "beam3d",
        Beam3D(),
        [0.1, 1e7, 1.0, 2.0, 0.5, 1e-4],
        "5 axial + 5 bending/torsion: the frame (smallest rotation) is rational in r'",
    ),
    (
        "plate",
        KirchhoffPlate(),
        [0.1, 0.08, 2e9, 0.3, 0.01],
        "5 x 5: membrane degree 12 per direction (7 exact), bending rational (unit "
        "normal); 5 converged at accurate-mesh deformation",
    ),
]


def reference(el, params) -> np.ndarray:
    """Return undeformed element coordinates (straight beam or flat plate)."""
    if isinstance(el, KirchhoffPlate):
        a, b = params[0], params[1]
        corners = ((0, 0), (a, 0), (a, b), (0, b))
        return np.concatenate(
            [
                el.node_on_plane(np.array([x, y, 0.0]), np.eye(3)[0], np.eye(3)[1])
                for x, y in corners
            ]
        )
    d = np.eye(el.dim)[0]
    return np.concatenate(
        [el.node_on_line(np.zeros(el.dim), d), el.node_on_line(params[0] * d, d)]
    )


def tangent_instructions(el) -> int:
    """Return the SX instruction count of the tangent (the plate: per point x points)."""
    point = getattr(el, "point_kernel", None)
    if point is None:
        return int(el.kernels.tangent.n_instructions())
    return int(point.n_instructions()) * el.n_gauss**2


def median_time(fn, repeat: int) -> float:
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def run(n_el: int, repeat: int, compile_plate: bool, cache: Path) -> list[dict]:
    """Time every element's mapped tangent and force, VM and compiled; the compiled
    libraries are built into ``cache`` (an empty directory: the compile column is a
    cold build, code generation and gcc -O2)."""
    rows = []
    rng = np.random.default_rng(0)
    for label, el, params, note in CASES:
        t0 = time.perf_counter()
        k = el.kernels
        build = time.perf_counter() - t0
        e0 = reference(el, np.asarray(params, float))
        E = e0[:, None] + 1e-3 * rng.standard_normal((el.n_dof, n_el))
        P = np.tile(np.asarray(params, float)[:, None], (1, n_el))
        row = {
            "element": label,
            "n_dof": el.n_dof,
            "quadrature": note,
            "kernel_build_s": build,
            "tangent_instructions": tangent_instructions(el),
        }
        tag = f"{el.cache_tag()}_bench{n_el}"
        for what, fn in (("tangent", k.tangent), ("force", k.force)):
            mapped = fn.map(f"{what}_{tag}", "serial", n_el, [], [])
            row[f"{what}_vm_us"] = (
                1e6 * median_time(lambda f=mapped: f(E, P), repeat) / n_el
            )
            if label == "plate" and not compile_plate:
                row[f"{what}_compiled_us"] = float("nan")
                row[f"{what}_compile_s"] = float("nan")
                continue
            t0 = time.perf_counter()
            cf = compile_function(mapped, cache_dir=cache)
            row[f"{what}_compile_s"] = time.perf_counter() - t0
            row[f"{what}_compiled_us"] = (
                1e6 * median_time(lambda f=cf: f(E, P), repeat) / n_el
            )
        rows.append(row)
        print(
            f"{label:8s} {el.n_dof:3d} DOF  tangent {row['tangent_compiled_us']:10.2f} us "
            f"compiled, {row['tangent_vm_us']:10.2f} us VM per element",
            flush=True,
        )
    return rows


def write(rows: list[dict], stem: Path, n_el: int) -> None:
    keys = list(rows[0])
    with atomic_path(stem.with_suffix(".csv")) as tmp_w, open(tmp_w, "w", newline="") as f:
        w = csv.DictWriter(f, keys)
        w.writeheader()
        w.writerows(rows)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    lines = [
        "# Tangent evaluation cost per element, by element type",
        "",
        f"Mapped over {n_el} elements, medians in one process (load average {load:.1f} "
        f"on {os.cpu_count()} cores: compare ratios, not absolute times).  Compiled: C "
        "from CasADi's code generator at -O2; VM: CasADi's evaluator.  The "
        "plate's tangent is generated per Gauss point and summed by a mapped call "
        "(instructions: per point times 25 points).  Compile: code generation and gcc "
        "-O2 of the mapped tangent into an empty temporary cache (a cold build).",
        "",
        "| element | DOF | tangent [us] compiled | tangent [us] VM | force [us] compiled "
        "| compile tangent [s] | SX instructions (tangent) | quadrature and why |",
        "|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['element']} | {r['n_dof']} | {r['tangent_compiled_us']:.2f} | "
            f"{r['tangent_vm_us']:.2f} | {r['force_compiled_us']:.2f} | "
            f"{r['tangent_compile_s']:.1f} | {r['tangent_instructions']} | "
            f"{r['quadrature']} |"
        )
    lines += [
        "",
        "Each quadrature choice is checked in the tests: raising the order "
        "changes Q by round-off only (tests/ancf_core/test_elements3d.py, "
        "test_plate.py).",
        "",
    ]
    lines[1:1] = ["", provenance_line()]  # after the title
    write_text(stem.with_suffix(".md"), "\n".join(lines))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=HERE, help="output directory")
    ap.add_argument(
        "--quick",
        action="store_true",
        help="fewer elements and repeats, no plate compilation",
    )
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    n_el, repeat = (8, 3) if args.quick else (64, 9)
    with tempfile.TemporaryDirectory(prefix="bench_elements-cache-") as cache:
        rows = run(n_el, repeat, compile_plate=not args.quick, cache=Path(cache))
    write(rows, args.out / "bench_elements", n_el)
    write_caption(args.out, rows, n_el)


def write_caption(out: Path, rows: list[dict], n_el: int) -> None:
    """Write bench_elements.json (the caption's numbers) and the table's sidecar."""
    js = "bench_elements.json"
    write_json(out / js, {"n_elements": n_el,
                          "elements": {r["element"]: {k: r[k] for k in (
                              "n_dof", "tangent_compiled_us", "tangent_vm_us")}
                              for r in rows}})
    parts, checks = [], []
    for r in rows:
        us = r["tangent_compiled_us"]
        if not np.isfinite(us):  # --quick: the plate is not compiled
            parts.append(f"{r['element']} ({r['n_dof']} DOF) not compiled in this run")
            continue
        vm = r["tangent_vm_us"]
        t_c, t_v = f"{us:.3g}", f"{vm:.3g}"
        parts.append(f"{r['element']} ({r['n_dof']} DOF) {t_c} us ({t_v} us in the VM)")
        key = f"elements.{r['element']}"
        checks += [check(js, f"{key}.tangent_compiled_us", us, text=t_c),
                   check(js, f"{key}.tangent_vm_us", vm, text=t_v)]
    write_sidecar(out, "bench_elements", [{
        "file": "bench_elements.md", "title": "Tangent cost per element type",
        "paragraph": f"Element tangent dQ/de mapped over {n_el} elements, median time "
                     "per element, compiled C against CasADi's evaluator: "
                     + "; ".join(parts) + ". Ratios, not absolute times, carry "
                     "over to another machine. Data: bench_elements.csv, "
                     "bench_elements.json.",
        "checks": checks}], order=91)


if __name__ == "__main__":
    main()
