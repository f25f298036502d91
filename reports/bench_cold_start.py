"""Benchmark: the first run of every scene with an empty kernel cache (issue 12, item 7).

For each scene of ``ancf scenes`` that simulates, ``ancf simulate SCENE --t-end T`` (T
a few default steps) runs twice in a fresh ``XDG_CACHE_HOME``: cold (everything the run
needs compiled from nothing) and warm (the same cache). Recorded: wall time, CPU of the
process and of its children (the C compiler), and what the run itself reports as set-up
and compile time. Target: the cold run compiles in under 30 s on 2 cores.

Writes ``bench_cold_start.csv`` and ``bench_cold_start.md``.

Run: python reports/bench_cold_start.py [--quick] [--out DIR]
"""

from __future__ import annotations

import csv
import io
import json
import os
import resource
import subprocess
import sys
import tempfile
import time

from _common import parse_args, provenance_line, write_sidecar

from ancf_core.atomic import write_text
from ancf_core.scenes import SCENES, get_scene

#: Scene -> simulated time of the probe run [s]: a few default steps, so that the run
#: is all start-up.
PROBE_STEPS = 5


def run(scene: str, cache: str, t_end: float) -> dict:
    env = {**os.environ, "XDG_CACHE_HOME": cache}
    cmd = [sys.executable, "-m", "ancf_core.cli", "simulate", scene, "--t-end",
           f"{t_end:.6g}", "--json", "--quiet"]
    ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    w0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=3600)
    wall = time.perf_counter() - w0
    ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)
    try:
        out = json.loads(proc.stdout)
    except json.JSONDecodeError:
        out = {"status": f"exit {proc.returncode}: {proc.stderr.strip()[-200:]}"}
    return {"wall": wall, "cpu_with_children": cpu, **{
        k: out.get(k) for k in ("setup_time", "compile_time", "compile_cpu_time",
                                "cpu_time", "status")}}


def main() -> None:
    args = parse_args(__doc__.splitlines()[0])
    scenes = [s for s in SCENES if "simulate" in get_scene(s).analyses]
    if args.quick:
        scenes = scenes[:2]
    rows = []
    for scene in scenes:
        sm = get_scene(scene).make({})
        t_end = PROBE_STEPS * (sm.dt or 1e-3)
        with tempfile.TemporaryDirectory(prefix="ancf-cold-") as cache:
            cold = run(scene, cache, t_end)
            warm = run(scene, cache, t_end)
        row = {"scene": scene, "t_end": t_end,
               **{f"cold_{k}": v for k, v in cold.items()},
               **{f"warm_{k}": v for k, v in warm.items()}}
        print(f"{scene}: cold {cold['wall']:.1f} s wall, {cold['cpu_with_children']:.1f} s"
              f" CPU with the compiler; warm {warm['wall']:.1f} s", flush=True)
        rows.append(row)
    buf = io.StringIO()
    w = csv.DictWriter(buf, list(rows[0]))
    w.writeheader()
    w.writerows(rows)
    write_text(args.out / "bench_cold_start.csv", buf.getvalue())
    worst = max(r["cold_cpu_with_children"] for r in rows)
    lines = ["# Cold start: the first run of each scene with an empty kernel cache", "",
             provenance_line(), "",
             f"`ancf simulate SCENE --t-end T` ({PROBE_STEPS} default steps), in a fresh "
             "XDG_CACHE_HOME, then again warm. CPU includes the C compiler's (child "
             "processes). Wall time on a loaded machine exceeds CPU time.", "",
             "| scene | cold wall [s] | cold CPU incl. compiler [s] | compile CPU "
             "(engine) [s] | warm wall [s] | warm CPU [s] | status |",
             "|---|---:|---:|---:|---:|---:|---|"]
    for r in rows:
        lines.append(f"| {r['scene']} | {r['cold_wall']:.1f} | "
                     f"{r['cold_cpu_with_children']:.1f} | "
                     f"{(r['cold_compile_cpu_time'] or 0):.1f} | {r['warm_wall']:.1f} | "
                     f"{r['warm_cpu_with_children']:.1f} | {r['cold_status']} |")
    lines += ["", f"Largest cold CPU (compiler included): {worst:.1f} s (target: under 30 s "
              "of compiling per scene on 2 cores)."]
    write_text(args.out / "bench_cold_start.md", "\n".join(lines) + "\n")
    write_sidecar(args.out, "bench_cold_start", [
        {"file": "bench_cold_start.md", "title": "Cold start per scene",
         "paragraph": f"First run of each scene with an empty kernel cache; largest cold "
                      f"CPU including the C compiler {worst:.1f} s."}], order=44)


if __name__ == "__main__":
    main()
