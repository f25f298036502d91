"""Benchmark: the cost of the drive-scene FMUs per doStep, against the native run.

Every scene FMU is the engine route (fmu.engine_scenes: the scene's own Model, the drive
as an input of the compiled engine of ``ancf simulate``, modified Newton with a banded
LU kept across substeps and doSteps). Sections of ``bench_fmu.md``:

- ``# Scene FMUs``: ``helicoseir`` and ``rotating_strip`` (4 elements, generalized-alpha
  rho_inf 0.8, substep 1 ms, communication step 10 ms, constant drive from rest
  relative to the turning frame, 0.5 s simulated): wall time per doStep of
  ``fmpy.simulate_fmu`` and of the FMU's own ``fmi2DoStep`` called in a plain ctypes
  loop, against the native run of the same scene (`fmu.native.native_parameters`:
  ``ancf simulate`` with the Python generalized-alpha, compiled kernels) per
  communication step; ``bench_fmu.csv``.
- ``## Build cost``: lines of the engine C file and wall time of ``build_fmu``
  (generation plus gcc -O2) of each drive-scene FMU at its default size;
  ``bench_fmu_build.csv``.
- ``## Engine-backed helicoseir FMU``: the chain FMU at 4 and 8 elements, 10 ms
  communication steps of 10 substeps of 1 ms, 2 s at the constant shaft speed 4.7
  rad/s (the chain starts hanging at rest relative to the turning frame and swings
  out): CPU time (``time.process_time``) per doStep of ``fmpy.simulate_fmu`` and of the
  ctypes loop. The issue's target: <= 1 ms of CPU per doStep at 8 elements.
  ``bench_fmu_engine.csv``.

``--engine`` (or ``--quick``) runs only the last section and keeps the others. Timing
lives here, not in the tests; the load average is recorded with each table.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np

from ancf_core.atomic import atomic_path, write_text

HERE = Path(__file__).resolve().parent
#: scene -> its drive input and the build option holding the drive of the run
SCENES = {"helicoseir": "shaft_speed", "rotating_strip": "hub_speed"}
BUILD_SCENES = {
    "helicoseir": {"n_elements": 4},
    "rotating_strip": {"n_elements": 4},
    "stepped_beam": {},
}
ENGINE_MARK = "## Engine-backed helicoseir FMU"
BUILD_MARK = "## Build cost"
SHAFT_SPEED = 4.7  # [rad/s] the chain's default drive (1.5 sqrt(g / L))


def _slave(path: Path, values: dict[str, float]):
    import fmpy
    from fmpy.fmi2 import FMU2Slave

    md = fmpy.read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipped = fmpy.extract(str(path))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                      modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="bench")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.setReal([vr[k] for k in values], list(values.values()))
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    return slave, unzipped


def _ctypes_loop(path: Path, values: dict[str, float], n: int, h: float,
                 clock=time.perf_counter) -> float:
    """Return the time of n fmi2DoStep calls of h in a plain loop (``clock``)."""
    slave, unzipped = _slave(path, values)
    try:
        do_step, component = slave.fmi2DoStep, slave.component
        t0 = clock()
        for k in range(n):
            status = do_step(component, k * h, h, 1)
            if status != 0:
                raise RuntimeError(f"fmi2DoStep returned {status} at step {k}")
        elapsed = clock() - t0
        slave.terminate()
    finally:
        slave.freeInstance()
        shutil.rmtree(unzipped, ignore_errors=True)
    return elapsed


def _fmpy_run(path: Path, values: dict[str, float], stop: float, h: float,
              clock=time.perf_counter) -> float:
    import fmpy

    fmpy.simulate_fmu(str(path), stop_time=min(stop, 0.1), output_interval=h,
                      start_values=values, validate=False)  # warm
    t0 = clock()
    result = fmpy.simulate_fmu(str(path), stop_time=stop, output_interval=h,
                               start_values=values, validate=False)
    elapsed = clock() - t0
    if not np.isclose(result["time"][-1], stop):
        raise RuntimeError(f"{path.name} stopped at t = {result['time'][-1]}")
    return elapsed


def _dostep_rows(stop: float, tmp: Path) -> list[tuple]:
    import fmpy

    from ancf_core.simulation import simulate_scene
    from fmu.build_options import parse_build_options
    from fmu.native import native_parameters
    from fmu.package import build_fmu
    from fmu.scenes import step_model_for_scene

    h = 1e-2
    n = int(round(stop / h))
    rows = []
    for scene, input_name in SCENES.items():
        path = build_fmu(step_model_for_scene(scene, {"n_elements": 4}),
                         tmp / f"{scene}.fmu")
        options = parse_build_options(fmpy.read_model_description(str(path)).description)
        values = {input_name: float(options["omega"])}
        t_ctypes = _ctypes_loop(path, values, n, h)
        t_fmpy = _fmpy_run(path, values, stop, h)
        params = native_parameters(scene, options, values)
        simulate_scene(scene, params, integrator="generalized_alpha", t_end=0.02,
                       dt=1e-3)  # warm
        t0 = time.perf_counter()
        ds = simulate_scene(scene, params, integrator="generalized_alpha",
                            rho_inf=float(options["rho_inf"]), dt=1e-3, t_end=stop)
        t_native = time.perf_counter() - t0
        if ds.sizes["time"] != int(round(stop / 1e-3)) + 1:
            raise RuntimeError(f"native {scene} run ended early: {ds.attrs['status']}")
        rows.append((scene, n, 1e6 * t_fmpy / n, 1e6 * t_ctypes / n,
                     1e6 * t_native / n, t_native / t_ctypes))
        print(scene, rows[-1], file=sys.stderr, flush=True)
    return rows


def dostep_section(out: Path, stop: float) -> list[str]:
    """Measure the doStep cost of the speed-driven FMUs; return the markdown section."""
    from _common import provenance_line

    with tempfile.TemporaryDirectory() as tmp:
        rows = _dostep_rows(stop, Path(tmp))
    with atomic_path(out / "bench_fmu.csv") as tmp_w, open(tmp_w, "w") as fh:
        fh.write("scene,doSteps,us_per_doStep_fmpy,us_per_doStep_ctypes,"
                 "us_per_step_native,native_over_ctypes\n")
        for r in rows:
            fh.write(f"{r[0]},{r[1]},{r[2]:.1f},{r[3]:.1f},{r[4]:.1f},{r[5]:.2f}\n")
    load = os.getloadavg()[0]
    lines = [
        "# Scene FMUs: microseconds per doStep",
        "",
        provenance_line(),
        "",
        "4 elements, 10 ms communication step = 10 substeps of 1 ms of the compiled "
        "engine (generalized-alpha, rho_inf 0.8), constant drive (helicoseir 4.7 rad/s, "
        f"rotating_strip 5 rpm from rest relative to the turning frame), {stop:g} s "
        "simulated, wall time; native: `ancf simulate` of the same scene with the "
        "Python generalized-alpha (compiled kernels) per communication step. "
        f"Load average during the run: {load:.1f} (shared 2-core machine: absolute "
        "times are noisy, the ratio is measured in the same run). "
        "`python reports/bench_fmu.py`.",
        "",
        "| scene | doSteps | fmpy.simulate_fmu [us/doStep] | ctypes loop [us/doStep] | "
        "native Python [us/comm. step] | native / ctypes |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    lines += [f"| {r[0]} | {r[1]} | {r[2]:.0f} | {r[3]:.0f} | {r[4]:.0f} | {r[5]:.1f} |"
              for r in rows]
    return lines + [""]


def build_section(out: Path) -> list[str]:
    """Measure the build of each drive-scene FMU; return the markdown section."""
    from _common import provenance_line

    from fmu.package import build_fmu
    from fmu.scenes import step_model_for_scene

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for scene, options in BUILD_SCENES.items():
            w0, c0 = time.perf_counter(), _cpu_with_children()
            sm = step_model_for_scene(scene, options)
            path = build_fmu(sm, Path(tmp) / f"{scene}.fmu")
            wall, cpu = time.perf_counter() - w0, _cpu_with_children() - c0
            with zipfile.ZipFile(path) as z:
                lines = z.read(f"sources/{sm.name}_engine.c").decode().count("\n")
            rows.append((scene, sm.nx, lines, wall, cpu))
            print("build", rows[-1], file=sys.stderr, flush=True)
    with atomic_path(out / "bench_fmu_build.csv") as tmp_w, open(tmp_w, "w") as fh:
        fh.write("scene,states,engine_c_lines,build_wall_s,build_cpu_s\n")
        for r in rows:
            fh.write(f"{r[0]},{r[1]},{r[2]},{r[3]:.1f},{r[4]:.1f}\n")
    load = os.getloadavg()[0]
    text = [
        f"{BUILD_MARK}: the drive-scene FMUs",
        "",
        provenance_line(),
        "",
        "Lines of the engine C file (`sources/<scene>_engine.c`: generated Functions, "
        "engine.c, layout) and `build_fmu` time (generation plus gcc -O2; CPU including "
        "the compiler, a child process), helicoseir and rotating_strip at 4 elements, "
        f"stepped_beam at 2 + 3. Load average {load:.1f} on the shared 2-core machine. "
        "`python reports/bench_fmu.py`.",
        "",
        "| scene | states | engine C lines | build [s wall] | build [s CPU] |",
        "|---|---:|---:|---:|---:|",
    ]
    text += [f"| {r[0]} | {r[1]} | {r[2]} | {r[3]:.0f} | {r[4]:.0f} |" for r in rows]
    return text + [""]


def _cpu_with_children() -> float:
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def engine_section(out: Path, stop: float = 2.0) -> list[str]:
    """Measure the chain FMU's CPU per doStep at 4 and 8 elements; the section."""
    from _common import provenance_line

    from fmu.package import build_fmu
    from fmu.scenes import step_model_for_scene

    h = 1e-2
    n = int(round(stop / h))
    values = {"shaft_speed": SHAFT_SPEED}
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n_el in (4, 8):
            w0 = time.perf_counter()
            sm = step_model_for_scene("helicoseir", {"n_elements": n_el,
                                                     "max_step": 1e-3})
            path = build_fmu(sm, Path(tmp) / f"helicoseir{n_el}.fmu")
            build = time.perf_counter() - w0
            cpu_fmpy = _fmpy_run(path, values, stop, h, clock=time.process_time)
            cpu_ctypes = _ctypes_loop(path, values, n, h, clock=time.process_time)
            rows.append((n_el, sm.nx, n, 1e3 * cpu_fmpy / n, 1e3 * cpu_ctypes / n,
                         build))
            print("engine helicoseir", rows[-1], file=sys.stderr, flush=True)
    with atomic_path(out / "bench_fmu_engine.csv") as tmp_w, open(tmp_w, "w") as fh:
        fh.write("n_elements,states,doSteps,ms_cpu_per_doStep_fmpy,"
                 "ms_cpu_per_doStep_ctypes,build_wall_s\n")
        for r in rows:
            fh.write(f"{r[0]},{r[1]},{r[2]},{r[3]:.4f},{r[4]:.4f},{r[5]:.1f}\n")
    load = os.getloadavg()[0]
    lines = [
        ENGINE_MARK,
        "",
        provenance_line(),
        "",
        "`ancf fmu build helicoseir --set n_elements=N`: the chain of `helicoseir --set "
        "model=3d_rotating` (the frame turning with the shaft) with the input "
        f"shaft_speed held at {SHAFT_SPEED:g} rad/s from t = 0 (the chain starts "
        "hanging at rest relative to the turning frame and swings out), the compiled "
        "engine inside (modified Newton, banded LU kept across substeps and doSteps); "
        f"10 ms communication steps of 10 substeps of 1 ms, {stop:g} s simulated. CPU "
        "time (`time.process_time`) per doStep; the issue's target is <= 1 ms at 8 "
        f"elements. Load average during the run: {load:.1f} (shared 2-core machine). "
        "`python reports/bench_fmu.py --engine`.",
        "",
        "| elements | states | doSteps | fmpy.simulate_fmu [ms CPU/doStep] | "
        "ctypes loop [ms CPU/doStep] | build_fmu [s wall] |",
        "|---:|---:|---:|---:|---:|---:|",
    ]
    lines += [f"| {r[0]} | {r[1]} | {r[2]} | {r[3]:.3f} | {r[4]:.3f} | {r[5]:.0f} |"
              for r in rows]
    return lines + [""]


def _replace_section(md: Path, mark: str, section: list[str]) -> None:
    """Replace the section starting at ``mark`` (or append it), keep the others."""
    text = md.read_text() if md.exists() else ""
    head, _, tail = text.partition(mark)
    rest = ""
    if tail:  # keep whatever section follows
        nxt = tail.find("\n## ")
        rest = tail[nxt + 1:] if nxt >= 0 else ""
    write_text(md, head.rstrip("\n") + "\n\n" + "\n".join(section) + "\n"
               + (("\n" + rest) if rest else ""))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    # 0.5 s: the native Python Newton fails on the rotating strip at t = 0.73 s
    ap.add_argument("--stop-time", type=float, default=0.5, help="[s]")
    ap.add_argument("--out", type=Path, default=HERE)
    ap.add_argument("--engine", "--quick", action="store_true", dest="engine",
                    help="only the engine-backed helicoseir section (keeps the others)")
    args = ap.parse_args()
    if not (np.isfinite(args.stop_time) and args.stop_time > 0):
        ap.error(f"--stop-time {args.stop_time!r} must be > 0")
    md = args.out / "bench_fmu.md"
    engine = engine_section(args.out)
    if args.engine:
        _replace_section(md, ENGINE_MARK, engine)
        return 0
    dostep = dostep_section(args.out, float(args.stop_time))
    build = build_section(args.out)
    write_text(md, "\n".join(dostep + build + engine) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
