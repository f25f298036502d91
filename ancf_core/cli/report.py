"""``ancf report``: regenerate every figure and table under ``reports/`` from scratch.

Runs the report scripts of the repository's ``reports/`` directory (the explicit table
``REPORT_SCRIPTS``), each as ``python SCRIPT --out DIR [--quick]`` in its own process, then
assembles ``reports/README.md`` from the figure sidecars (``*.figures.json``) the scripts
write.  A failing script is reported and the others still run; the exit code says so.

Provenance: each run has one run id, handed to the scripts in the environment variable
``ANCF_REPORT_RUN``; every sidecar records it with the commit, the command, the core count,
the load and the date (``reports/_common.py``).  The README is assembled only from the
sidecars of this run; sidecars of other runs in the directory are left out and named.
``ancf report --assemble`` rebuilds the README from the sidecars present and refuses when
they come from more than one run.

``--jobs N`` runs up to N report scripts at once (each its own process); the benchmarks
(``bench_*.py``), whose timings need a quiet machine, always run one at a time after every
other script has finished, and a script listed in ``AFTER`` waits for the scripts it reads.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

from ancf_core.atomic import check_output_directory, write_text
from ancf_core.cli.types import positive_float, positive_int

#: Report scripts in run order: (file name, what it makes, part of the --quick set).  A
#: missing script is listed as missing in the README, not silently dropped.  The quick
#: set (CI) leaves out the benchmarks, whose timings need a quiet machine anyway.
REPORT_SCRIPTS: tuple[tuple[str, str, bool], ...] = (
    ("helicoseir_report.py", "helicoseir bifurcation diagram and shapes", True),
    # minutes of 3D shooting: left out of the quick (CI) set like the benchmarks
    ("helicoseir_inertial.py", "helicoseir by inertial-frame shooting (3D Floquet)", False),
    ("helicoseir_verdict.py", "helicoseir branches with damped 3D stability", True),
    # its quick mode (one 60 s spin-up, 6 elements) took 43 s CPU (2026-12-22, load 4-5):
    # over the quick set's ~20 s, so full runs only
    ("helicoseir_spinup.py", "driven chain settling on the whirls of modes 2 and 3",
     False),
    ("campbell.py", "Campbell diagrams of the rotating strip and the helicoseir", True),
    ("scenes_report.py", "the paper's scenes: snapshots and tip histories", True),
    ("work_precision.py", "work-precision of the integrators", True),
    ("stability.py", "stability limits and energy drift", True),
    ("adequacy.py", "model adequacy: fewest elements per scene", True),
    ("identification_report.py", "stiffness and damping from the decay record", True),
    ("fmu_cosim.py", "FMU co-simulation with a DC motor", True),
    ("sweep_bifurcation.py", "bifurcation points vs bending stiffness (Dask sweep)", True),
    # after the sweep: its full mode draws the sweep's studies on the curves
    ("helicoseir_two_parameter.py", "branch-point curves against bending stiffness", True),
    ("bench_cold_start.py", "first run of every scene with an empty kernel cache", False),
    ("bench_static.py", "static solve and tangent cost vs elements", False),
    ("bench_elements.py", "tangent cost per element type", False),
    ("bench_simulate.py", "time-integration cost and the paper's CPU ratio", False),
    ("bench_helicoseir.py", "continuation cost", False),
    ("bench_fmu.py", "FMU doStep cost", False),
    ("bench_sweep.py", "sweep speed-up", False),
)


#: Scripts that read another script's outputs: they start only after those have ended.
AFTER: dict[str, tuple[str, ...]] = {
    "helicoseir_two_parameter.py": ("sweep_bifurcation.py",),
}


def is_benchmark(name: str) -> bool:
    """Return True for a benchmark script (run alone: its timings need a quiet machine)."""
    return name.startswith("bench_")


#: Environment variable carrying the run id to the scripts (read by reports/_common.py).
RUN_ID_ENV = "ANCF_REPORT_RUN"


def default_reports_dir() -> Path:
    """Return the repository's reports/ directory (next to the ancf_core package).

    Raises
    ------
    FileNotFoundError
        When neither the checkout next to the installed package nor the current directory
        holds ``reports/`` with its scripts (a wheel install ships no report scripts).
    """
    # this file is ancf_core/cli/report.py: the checkout is three levels up
    checkout = Path(__file__).resolve().parents[2]
    for cand in (checkout / "reports", Path.cwd() / "reports"):
        if (cand / "_common.py").is_file():
            return cand
    raise FileNotFoundError(
        "ancf report needs the report scripts of a source checkout (reports/_common.py "
        "and the scripts it runs): run it from a clone of the repository (git clone ...; "
        "cd ancfkit; ancf report) or pass --scripts DIR")


def add_report_parser(sub) -> None:
    """Add the ``report`` subcommand."""
    p = sub.add_parser("report", help="regenerate the figures and tables under reports/")
    p.add_argument("--quick", action="store_true",
                   help="reduced set (minutes), as run in CI")
    p.add_argument("--out", type=Path, default=None,
                   help="output directory (default: the repository's reports/)")
    p.add_argument("--only", nargs="+", metavar="SCRIPT", help="run only these scripts")
    p.add_argument("--timeout", type=positive_float, default=3600.0,
                   help="seconds allowed per script (default 3600)")
    p.add_argument("--scripts", type=Path, default=None, metavar="DIR",
                   help="directory of the report scripts (default: the checkout's reports/)")
    p.add_argument("--jobs", type=positive_int, default=1, metavar="N",
                   help="run up to N non-benchmark scripts at once (default 1); the "
                        "benchmarks always run alone, after the others")
    p.add_argument("--assemble", action="store_true",
                   help="run no script: rebuild README.md from the sidecars present, "
                        "refusing sidecars of more than one run")
    p.set_defaults(func=run_report)


def run_report(args: argparse.Namespace) -> int:
    if args.scripts is not None:
        src = args.scripts.resolve()
        if not (src / "_common.py").is_file():
            raise FileNotFoundError(f"--scripts {args.scripts}: no report scripts there "
                                    "(reports/_common.py missing)")
    else:
        src = default_reports_dir()
    out = check_output_directory(args.out or src, option="--out").resolve()
    out.mkdir(parents=True, exist_ok=True)
    if args.assemble:
        return assemble_only(out)
    run_id = f"{time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())}-{uuid.uuid4().hex[:8]}"
    command = " ".join(["ancf", *sys.argv[1:]]) if Path(sys.argv[0]).name == "ancf" \
        else " ".join(["ancf report", *(["--quick"] if args.quick else []),
                       *(["--only", *args.only] if args.only else []),
                       *(["--jobs", str(args.jobs)] if args.jobs > 1 else [])])
    env = {**os.environ, RUN_ID_ENV: run_id, "ANCF_REPORT_COMMAND": command}
    started = time.time()
    known = [name for name, _, _ in REPORT_SCRIPTS]
    if args.only:
        unknown = [s for s in args.only if s not in known]
        if unknown:
            raise ValueError(f"unknown report script(s) {unknown} (known: {', '.join(known)})")
    results, tasks = [], []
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
        tasks.append((name, what, cmd))
    results += run_scripts(tasks, jobs=args.jobs, timeout=args.timeout, cwd=src, env=env)
    order = {name: i for i, (name, _, _) in enumerate(REPORT_SCRIPTS)}
    results.sort(key=lambda r: order[r[0]])
    cars = [c for c in load_sidecars(out) if run_of(c) == run_id]
    others = sorted(c["name"] for c in load_sidecars(out) if run_of(c) != run_id)
    for name in others:
        sys.stderr.write(f"ancf report: {name}.figures.json is from another run: left out "
                         "of README.md\n")
    run = {"run_id": run_id, "command": command, "started": started,
           **(cars[0]["provenance"] if cars else {})}
    readme = write_readme(out, cars, results, run, others=others)
    missing_files = check_sidecar_files(out, cars)
    for f in missing_files:
        sys.stderr.write(f"ancf report: listed figure missing: {f}\n")
    failed = [r for r in results if r[2] not in ("ok", "missing", "skipped (--quick)")]
    print(f"wrote {readme}")
    return 1 if failed or missing_files else 0


def run_scripts(tasks: list[tuple[str, str, list[str]]], *, jobs: int, timeout: float,
                cwd: Path, env: dict) -> list[tuple[str, str, str, float, str]]:
    """Run the report scripts, up to ``jobs`` at once, benchmarks alone and last.

    Parameters
    ----------
    tasks : list of (name, what, command) -- in REPORT_SCRIPTS order
    jobs : int -- most scripts running at once (benchmarks: always one)
    timeout : float -- seconds allowed per script [s]
    cwd, env : the scripts' working directory and environment

    Returns
    -------
    list of (name, what, status, wall time [s], last stderr line of a failure)
    """
    pending = [t for t in tasks if not is_benchmark(t[0])]
    benches = [t for t in tasks if is_benchmark(t[0])]
    names = {t[0] for t in tasks}
    running: dict[str, tuple[subprocess.Popen, float, str, Path]] = {}
    done: dict[str, tuple[str, str, str, float, str]] = {}

    def start(task) -> None:
        name, what, cmd = task
        sys.stderr.write(f"ancf report: {name} ...\n")
        # stderr to a temporary file, not a pipe: a pipe left unread blocks a chatty script
        err_path = Path(tempfile.mkstemp(prefix=f"ancf-report-{name}-", suffix=".err")[1])
        with open(err_path, "w") as err:
            proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err, text=True,
                                    cwd=cwd, env=env)
        running[name] = (proc, time.perf_counter(), what, err_path)

    def finish(name: str, code: int | None) -> None:
        proc, t0, what, err_path = running.pop(name)
        dt = time.perf_counter() - t0
        if code is None:
            proc.kill()
            proc.wait()
            status, last = f"timed out after {timeout:.0f} s", ""
        else:
            status = "ok" if code == 0 else f"failed (exit {code})"
            tail = err_path.read_text(errors="replace").strip().splitlines()[-1:]
            last = tail[0] if code and tail else ""
        err_path.unlink(missing_ok=True)
        done[name] = (name, what, status, dt, last)
        sys.stderr.write(f"ancf report: {name} {status} ({dt:.1f} s)\n")

    def ready(task) -> bool:
        return all(dep in done or dep not in names for dep in AFTER.get(task[0], ()))

    def poll(limit: int) -> None:
        """Wait until fewer than ``limit`` scripts run, reaping finished ones."""
        while len(running) >= limit:
            for name, (proc, t0, _, _) in list(running.items()):
                code = proc.poll()
                if code is not None:
                    finish(name, code)
                elif time.perf_counter() - t0 > timeout:
                    finish(name, None)
            if len(running) >= limit:
                time.sleep(0.2)

    try:
        while pending:
            task = next((t for t in pending if ready(t)), None)
            if task is None:  # every pending script waits for a running one
                if not running:
                    raise RuntimeError("ancf report: scripts wait for scripts that never "
                                       f"ran: {[t[0] for t in pending]}")
                poll(len(running))
                continue
            pending.remove(task)
            poll(jobs)
            start(task)
        poll(1)
        for task in benches:
            start(task)
            poll(1)
    finally:  # Ctrl-C or an error: no report script left running behind
        for proc, _, _, err_path in list(running.values()):
            proc.kill()
            proc.wait()
            err_path.unlink(missing_ok=True)
    return list(done.values())


def run_of(car: dict) -> str | None:
    """Return the run id a sidecar records (None for a sidecar without provenance)."""
    return (car.get("provenance") or {}).get("run_id")


def assemble_only(out: Path) -> int:
    """Rebuild README.md from the sidecars in ``out`` if they all come from one run."""
    cars = load_sidecars(out)
    if not cars:
        raise FileNotFoundError(f"--assemble: no *.figures.json in {out}")
    runs = {run_of(c) for c in cars}
    if len(runs) != 1 or None in runs:
        by_run = {}
        for c in cars:
            by_run.setdefault(run_of(c) or "no provenance", []).append(c["name"])
        raise ValueError("--assemble: the sidecars come from more than one run, refusing to "
                         "mix them: " + "; ".join(f"{r}: {', '.join(n)}"
                                                  for r, n in sorted(by_run.items()))
                         + " (run `ancf report` to regenerate them in one run)")
    run = {"run_id": runs.pop(), **cars[0]["provenance"]}
    readme = write_readme(out, cars, None, run, others=[])
    missing = check_sidecar_files(out, cars)
    for f in missing:
        sys.stderr.write(f"ancf report: listed figure missing: {f}\n")
    print(f"wrote {readme}")
    return 1 if missing else 0


def load_sidecars(out: Path) -> list[dict]:
    """Return the figure sidecars found in ``out``, in README order."""
    cars = []
    for path in sorted(out.glob("*.figures.json")):
        try:
            cars.append(json.loads(path.read_text()))
        except json.JSONDecodeError:
            continue
    return sorted(cars, key=lambda c: (c.get("order", 50), c.get("name", "")))


def check_sidecar_files(out: Path, cars: list[dict] | None = None) -> list[str]:
    """Return the figure files listed in sidecars (default: all in ``out``) that are missing."""
    cars = load_sidecars(out) if cars is None else cars
    return [e["file"] for car in cars for e in car["entries"]
            if not (out / e["file"]).exists()]


def _load_text(p: dict) -> str:
    start, end = p.get("load_average_start"), p.get("load_average_end")
    return f"load average {start} at the start, {end} at the end of the script"


def write_readme(out: Path, cars: list[dict], results, run: dict, others: list[str]) -> Path:
    """Assemble reports/README.md from one run's sidecars and its run log.

    Parameters
    ----------
    cars : list of dict -- the sidecars of the run (all with the same run id)
    results : list of tuple or None -- the run log (None: README rebuilt by --assemble)
    run : dict -- run id, command and the provenance of the first sidecar
    others : list of str -- sidecars in ``out`` from other runs, named as left out
    """
    commits = sorted({(c["provenance"].get("commit"), c["provenance"].get("dirty"))
                      for c in cars})
    commit_text = ", ".join(f"`{sha[:10]}`" + (" (with uncommitted code changes)" if d else "")
                            for sha, d in commits) or "unknown"
    if len({sha for sha, _ in commits}) > 1:
        commit_text = ("commits " + commit_text + " (the checkout changed during the run: "
                       "each section names its script's commit in its sidecar)")
    else:
        commit_text = "commit " + commit_text
    lines = ["# ancfkit reports", "",
             f"Every section below comes from one run of `{run.get('command', 'ancf report')}`"
             f" (run `{run['run_id']}`, {run.get('date', '')}, {commit_text}, "
             f"{run.get('cpu_count', '?')} cores). Each figure is made by the script named "
             "under it; its sidecar `<script>.figures.json` records the commit, command, "
             "load and date of the run.", ""]
    if others:
        lines += ["Not from this run (left out): "
                  + ", ".join(f"`{n}.figures.json`" for n in others) + ".", ""]
    for car in cars:
        p = car["provenance"]
        for e in car["entries"]:
            lines += [f"## {e['title']}", ""]
            f = e["file"]
            if f.endswith((".png", ".svg", ".jpg")):
                lines += [f"![{e['title']}]({f})", ""]
            else:
                lines += [f"[{f}]({f})", ""]
            lines += [e["paragraph"], "",
                      f"<sub>`{p.get('script_command', car['name'] + '.py')}`, "
                      f"{p.get('date', '?')}, {p.get('cpu_count', '?')} cores, "
                      f"{_load_text(p)}.</sub>", ""]
    tables = sorted(t.relative_to(out) for t in out.glob("**/*.md") if t.name != "README.md")
    if tables and results is not None:
        fresh = [t for t in tables if (out / t).stat().st_mtime >= run.get("started", 0)]
        stale = [t for t in tables if t not in fresh]
        if fresh:
            lines += ["## Tables (written by this run)", ""] + [f"- [{t}]({t})"
                                                                 for t in fresh] + [""]
        if stale:
            lines += ["## Tables not rewritten by this run", "",
                      "Each says in its header how and when it was made.", ""] \
                + [f"- [{t}]({t})" for t in stale] + [""]
    if tables and results is None:  # --assemble: no run log to tell fresh from stale
        lines += ["## Tables", ""] + [f"- [{t}]({t})" for t in tables] + [""]
    if results is not None:
        lines += ["## Run log", "", "| script | what | status | time [s] |",
                  "|---|---|---|---:|"]
        for name, what, status, dt, err in results:
            note = f"{status}: {err}" if err else status
            lines.append(f"| {name} | {what} | {note} | {dt:.1f} |")
    path = out / "README.md"
    write_text(path, "\n".join(lines) + "\n")
    return path
