"""``ancf report``: regenerate every figure and table under ``reports/`` from scratch.

Runs the report scripts of the repository's ``reports/`` directory (the explicit table
``REPORT_SCRIPTS``), each as ``python SCRIPT --out DIR [--quick]`` in its own process, then
assembles ``reports/README.md`` from the figure sidecars (``*.figures.json``) the scripts
write.  A failing script is reported and the others still run; the exit code says so.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

#: Report scripts in run order: (file name, what it makes, part of the --quick set).  A
#: missing script is listed as missing in the README, not silently dropped.  The quick
#: set (CI) leaves out the benchmarks, whose timings need a quiet machine anyway.
REPORT_SCRIPTS: tuple[tuple[str, str, bool], ...] = (
    ("helicoseir_report.py", "helicoseir bifurcation diagram and shapes", True),
    # minutes of 3D shooting: left out of the quick (CI) set like the benchmarks
    ("helicoseir_inertial.py", "helicoseir by inertial-frame shooting (3D Floquet)", False),
    ("scenes_report.py", "the paper's scenes: snapshots and tip histories", True),
    ("work_precision.py", "work-precision of the integrators", True),
    ("stability.py", "stability limits and energy drift", True),
    ("adequacy.py", "model adequacy: fewest elements per scene", True),
    ("identification_report.py", "stiffness and damping from the decay record", True),
    ("fmu_cosim.py", "FMU co-simulation with a DC motor", True),
    ("sweep_bifurcation.py", "bifurcation points vs bending stiffness (Dask sweep)", True),
    ("bench_static.py", "static solve and tangent cost vs elements", False),
    ("bench_elements.py", "tangent cost per element type", False),
    ("bench_simulate.py", "time-integration cost and the paper's CPU ratio", False),
    ("bench_helicoseir.py", "continuation cost", False),
    ("bench_fmu.py", "FMU doStep cost", False),
    ("bench_sweep.py", "sweep speed-up", False),
)


def default_reports_dir() -> Path:
    """Return the repository's reports/ directory (next to the ancf_core package)."""
    here = Path(__file__).resolve().parent.parent / "reports"
    if here.is_dir():
        return here
    return Path.cwd() / "reports"


def add_report_parser(sub) -> None:
    """Add the ``report`` subcommand."""
    p = sub.add_parser("report", help="regenerate the figures and tables under reports/")
    p.add_argument("--quick", action="store_true",
                   help="reduced set (minutes), as run in CI")
    p.add_argument("--out", type=Path, default=None,
                   help="output directory (default: the repository's reports/)")
    p.add_argument("--only", nargs="+", metavar="SCRIPT", help="run only these scripts")
    p.add_argument("--timeout", type=float, default=3600.0,
                   help="seconds allowed per script (default 3600)")
    p.set_defaults(func=run_report)


def run_report(args: argparse.Namespace) -> int:
    src = default_reports_dir()
    out = (args.out or src).resolve()
    out.mkdir(parents=True, exist_ok=True)
    known = [name for name, _, _ in REPORT_SCRIPTS]
    if args.only:
        unknown = [s for s in args.only if s not in known]
        if unknown:
            raise ValueError(f"unknown report script(s) {unknown} (known: {', '.join(known)})")
    results = []
    for name, what, in_quick in REPORT_SCRIPTS:
        if args.only and name not in args.only:
            continue
        if args.quick and not in_quick and not args.only:
            results.append((name, what, "skipped (--quick)", 0.0, ""))
            continue
        script = src / name
        if not script.exists():
            results.append((name, what, "missing", 0.0, ""))
            continue
        cmd = [sys.executable, str(script), "--out", str(out)]
        if args.quick and in_quick:
            cmd.append("--quick")
        sys.stderr.write(f"ancf report: {name} ...\n")
        t0 = time.perf_counter()
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=args.timeout,
                                  cwd=src)
            status = "ok" if proc.returncode == 0 else f"failed (exit {proc.returncode})"
            err = proc.stderr.strip().splitlines()[-1:] if proc.returncode else []
        except subprocess.TimeoutExpired:
            status, err = f"timed out after {args.timeout:.0f} s", []
        dt = time.perf_counter() - t0
        results.append((name, what, status, dt, err[0] if err else ""))
        sys.stderr.write(f"ancf report: {name} {status} ({dt:.1f} s)\n")
    readme = write_readme(out, results, quick=args.quick)
    missing_files = check_sidecar_files(out)
    for f in missing_files:
        sys.stderr.write(f"ancf report: listed figure missing: {f}\n")
    failed = [r for r in results if r[2] not in ("ok", "missing", "skipped (--quick)")]
    print(f"wrote {readme}")
    return 1 if failed or missing_files else 0


def load_sidecars(out: Path) -> list[dict]:
    """Return the figure sidecars found in ``out``, in README order."""
    cars = []
    for path in sorted(out.glob("*.figures.json")):
        try:
            cars.append(json.loads(path.read_text()))
        except json.JSONDecodeError:
            continue
    return sorted(cars, key=lambda c: (c.get("order", 50), c.get("name", "")))


def check_sidecar_files(out: Path) -> list[str]:
    """Return the figure files listed in sidecars that do not exist."""
    return [e["file"] for car in load_sidecars(out) for e in car["entries"]
            if not (out / e["file"]).exists()]


def write_readme(out: Path, results, quick: bool) -> Path:
    """Assemble reports/README.md from the sidecars and the run log."""
    lines = ["# ancfkit reports", "",
             "Regenerated by `ancf report`" + (" --quick (reduced set)" if quick else "")
             + "; every figure below is made by a script in this directory from `.nc` "
             "files and public functions.", ""]
    for car in load_sidecars(out):
        for e in car["entries"]:
            lines += [f"## {e['title']}", ""]
            f = e["file"]
            if f.endswith((".png", ".svg", ".jpg")):
                lines += [f"![{e['title']}]({f})", ""]
            else:
                lines += [f"[{f}]({f})", ""]
            lines += [e["paragraph"], ""]
    tables = sorted(p.relative_to(out) for p in out.glob("**/*.md") if p.name != "README.md")
    if tables:
        lines += ["## Tables", ""] + [f"- [{t}]({t})" for t in tables] + [""]
    lines += ["## Run log", "", "| script | what | status | time [s] |",
              "|---|---|---|---:|"]
    for name, what, status, dt, err in results:
        note = f"{status}: {err}" if err else status
        lines.append(f"| {name} | {what} | {note} | {dt:.1f} |")
    path = out / "README.md"
    path.write_text("\n".join(lines) + "\n")
    return path
