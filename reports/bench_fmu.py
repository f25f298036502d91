"""Benchmark: microseconds per doStep of the scene FMUs against the native Python run.

For ``helicoseir`` and ``rotating_strip`` (4 elements each, generalized-alpha,
rho_inf 0.8, substep 1 ms, communication step 10 ms, constant drive, 0.5 s simulated):

- ``fmpy``: ``fmpy.simulate_fmu`` of the whole run, wall time / number of doSteps;
- ``ctypes``: the FMU's own ``fmi2DoStep`` function pointer called in a plain loop
  (no fmpy wrapper between the steps), wall time / number of doSteps;
- ``native``: ``ancf_core.scene_simulation.simulate_scene`` of the same run (same
  formulation, integrator and step; Python generalized-alpha with compiled kernels),
  wall time / number of communication steps;

and the ratio native / ctypes measured in the same run. Writes ``bench_fmu.csv`` and
``bench_fmu.md`` next to this script. Timing lives here, not in the tests.

``--build`` (also part of the default run): the cost of building each scene FMU
(``helicoseir`` and ``rotating_strip`` with 4 elements, ``stepped_beam`` with its
default 2 + 3) with Newton's matrix from the element force kernels' directional
derivatives, mapped over the elements (build option ``kernel_tangent=1``, the
default) against AD of the whole assembled force graph (``kernel_tangent=0``, the
old route): lines of the generated CasADi C and wall time of ``build_fmu`` (code
generation plus gcc -O2), both variants in the same run, alternated.
Writes ``bench_fmu_build.csv`` and the section in ``bench_fmu.md``.

``--engine`` (also part of the default run): the engine-backed helicoseir FMU
(``--set engine=1``: fmu.engine_scenes, the compiled engine of ``ancf simulate`` in the
FMU: modified Newton with a banded LU kept across substeps and doSteps) at 4 and 8
elements, 10 ms communication steps of 10 substeps of 1 ms, 2 s simulated (the scene's
own spin-up of the attachment, constant zero inputs): CPU time (``time.process_time``)
of ``fmpy.simulate_fmu`` per doStep and of the ctypes loop per doStep, and the cost of
building it. The issue's target: <= 1 ms of CPU per doStep at 8 elements. Writes
``bench_fmu_engine.csv`` and the section ``## Engine-backed`` in ``bench_fmu.md``
(the other sections kept).
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ancf_core.atomic import atomic_path, write_text

HERE = Path(__file__).resolve().parent
SCENES = {"helicoseir": "shaft_speed", "rotating_strip": "hub_speed"}


def _ctypes_loop(path: Path, input_name: str, value: float, n: int, h: float) -> float:
    import fmpy
    from fmpy.fmi2 import FMU2Slave

    md = fmpy.read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipped = fmpy.extract(str(path))
    slave = FMU2Slave(
        guid=md.guid,
        unzipDirectory=unzipped,
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="bench",
    )
    try:
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.setReal([vr[input_name]], [value])
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        do_step, component = slave.fmi2DoStep, slave.component
        t0 = time.perf_counter()
        for k in range(n):
            status = do_step(component, k * h, h, 1)
            if status != 0:
                raise RuntimeError(f"fmi2DoStep returned {status} at step {k}")
        elapsed = time.perf_counter() - t0
        slave.terminate()
    finally:
        slave.freeInstance()
        shutil.rmtree(unzipped, ignore_errors=True)
    return elapsed


def _fmpy_run(
    path: Path, input_name: str, value: float, stop: float, h: float
) -> float:
    import fmpy

    signal = np.array(
        [(0.0, value), (stop, value)], dtype=[("time", float), (input_name, float)]
    )
    t0 = time.perf_counter()
    fmpy.simulate_fmu(
        str(path), stop_time=stop, output_interval=h, input=signal, validate=False
    )
    return time.perf_counter() - t0


BUILD_SCENES = {
    "helicoseir": {"n_elements": 4},
    "rotating_strip": {"n_elements": 4},
    "stepped_beam": {},
}


def build_cost(repeats: int = 1) -> list[dict[str, float | str]]:
    """Return lines of generated C and build wall time per scene and tangent route."""
    import zipfile

    from fmu.package import build_fmu
    from fmu.scenes import step_model_for_scene

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for scene, options in BUILD_SCENES.items():
            row: dict[str, float | str] = {"scene": scene}
            for _ in range(repeats):
                for route, flag in (("ad", 0.0), ("kernel", 1.0)):
                    path = Path(tmp) / f"{scene}_{route}.fmu"
                    t0 = time.perf_counter()
                    sm = step_model_for_scene(
                        scene, {**options, "kernel_tangent": flag}
                    )
                    build_fmu(sm, path)
                    wall = time.perf_counter() - t0
                    with zipfile.ZipFile(path) as z:
                        code = z.read(f"sources/{sm.name}_casadi.c").decode()
                    row[f"c_lines_{route}"] = code.count("\n")
                    key = f"build_s_{route}"
                    row[key] = min(float(row.get(key, np.inf)), wall)
                    print(
                        scene,
                        route,
                        row[f"c_lines_{route}"],
                        f"{wall:.1f} s",
                        file=sys.stderr,
                        flush=True,
                    )
            rows.append(row)
    return rows


def build_lines(rows: list[dict[str, float | str]], load: float) -> list[str]:
    """Return the markdown section of `build_cost` rows."""
    lines = [
        "## Build cost: Newton matrix from element tangent kernels vs AD of the force",
        "",
        "Lines of the generated CasADi C file and wall time of `build_fmu` (generate + "
        "gcc -O2); `kernel`: build option kernel_tangent=1 (default: element "
        "tangents by one forward derivative of the element force kernel per DOF, "
        "mapped), `ad`: kernel_tangent=0 (AD of the whole assembled force graph, the "
        "previous route). "
        f"Both in the same run, alternated; load average {load:.1f} on the shared "
        "2-core machine. `python reports/bench_fmu.py --build`.",
        "",
        "| scene | C lines (ad) | C lines (kernel) | ratio | build [s] (ad) | "
        "build [s] (kernel) | ratio |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['scene']} | {r['c_lines_ad']} | {r['c_lines_kernel']} | "
            f"{float(r['c_lines_ad']) / float(r['c_lines_kernel']):.1f} | "
            f"{float(r['build_s_ad']):.1f} | {float(r['build_s_kernel']):.1f} | "
            f"{float(r['build_s_ad']) / float(r['build_s_kernel']):.1f} |"
        )
    return lines + [""]


ENGINE_MARK = "## Engine-backed helicoseir FMU"
#: spin-up of the engine bench [s]: the scene's default of 30 s would leave the chain
#: almost at rest over the run (omega(2 s) = 0.06 rad/s), an easy case for Newton
SPIN_UP = 1.0


def _cpu_fmpy(path: Path, stop: float, h: float) -> float:
    import fmpy

    fmpy.simulate_fmu(str(path), stop_time=min(stop, 0.1), output_interval=h)  # warm
    c0 = time.process_time()
    fmpy.simulate_fmu(str(path), stop_time=stop, output_interval=h)
    return time.process_time() - c0


def _cpu_ctypes(path: Path, n: int, h: float) -> float:
    import fmpy
    from fmpy.fmi2 import FMU2Slave

    md = fmpy.read_model_description(str(path))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=fmpy.extract(str(path)),
                      modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="bench")
    try:
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        do_step = slave.fmi2DoStep
        c0 = time.process_time()
        for k in range(n):
            do_step(slave.component, k * h, h, 1)
        return time.process_time() - c0
    finally:
        slave.freeInstance()


def engine_section(out: Path, stop: float = 2.0) -> list[str]:
    """Measure the engine-backed helicoseir FMU; return the markdown section."""
    from fmu.package import build_fmu
    from fmu.scenes import step_model_for_scene

    h = 1e-2
    n = int(round(stop / h))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n_el in (4, 8):
            w0 = time.perf_counter()
            path = build_fmu(step_model_for_scene(
                "helicoseir", {"engine": 1, "n_elements": n_el, "max_step": 1e-3,
                               "spin_up_time": SPIN_UP}),
                Path(tmp) / f"helicoseir{n_el}.fmu")
            build = time.perf_counter() - w0
            cpu_fmpy = _cpu_fmpy(path, stop, h)
            cpu_ctypes = _cpu_ctypes(path, n, h)
            rows.append((n_el, 4 * (6 * n_el + 3), n, 1e3 * cpu_fmpy / n,
                         1e3 * cpu_ctypes / n, build))
            print("engine helicoseir", rows[-1], file=sys.stderr)
    with atomic_path(out / "bench_fmu_engine.csv") as tmp_w, open(tmp_w, "w") as fh:
        fh.write("n_elements,states,doSteps,ms_cpu_per_doStep_fmpy,"
                 "ms_cpu_per_doStep_ctypes,build_wall_s\n")
        for r in rows:
            fh.write(f"{r[0]},{r[1]},{r[2]},{r[3]:.4f},{r[4]:.4f},{r[5]:.1f}\n")
    load = os.getloadavg()[0]
    from _common import provenance_line

    lines = [
        ENGINE_MARK,
        "",
        provenance_line(),
        "",
        "`ancf fmu build helicoseir --set engine=1`: the scene's own Model (3D cables in "
        "the inertial frame, the attachment driven by its prescribed spin-up to omega = "
        f"4.7 rad/s within {SPIN_UP:g} s, build option spin_up_time; the chain swings "
        "out) with the compiled engine inside (modified Newton, banded LU kept "
        "across substeps and doSteps); 10 ms communication steps of 10 substeps of 1 ms, "
        f"{stop:g} s simulated, zero inputs. CPU time (`time.process_time`) per doStep; "
        "the issue's target is <= 1 ms at 8 elements (today's shaft-frame FMU of "
        "fmu.ancf_scenes: 17 ms wall per doStep at 4 elements, table above). "
        f"Load average during the run: {load:.1f} (shared 2-core machine). "
        "`python reports/bench_fmu.py --engine`.",
        "",
        "| elements | states | doSteps | fmpy.simulate_fmu [ms CPU/doStep] | "
        "ctypes loop [ms CPU/doStep] | build_fmu [s wall] |",
        "|---:|---:|---:|---:|---:|---:|",
    ]
    lines += [f"| {r[0]} | {r[1]} | {r[2]} | {r[3]:.3f} | {r[4]:.3f} | {r[5]:.0f} |"
              for r in rows]
    return lines + [""]


def _replace_engine_section(md: Path, section: list[str]) -> None:
    text = md.read_text() if md.exists() else ""
    head, _, tail = text.partition(ENGINE_MARK)
    rest = ""
    if tail:  # keep whatever section follows the engine one
        nxt = tail.find("\n## ")
        rest = tail[nxt + 1:] if nxt >= 0 else ""
    write_text(md, head.rstrip("\n") + "\n\n" + "\n".join(section) + "\n"
               + (("\n" + rest) if rest else ""))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--fmu-dir", type=Path, help="directory with <scene>.fmu (default: build them)"
    )
    # 0.5 s: the native Python Newton fails on the rotating strip at t = 0.73 s
    ap.add_argument("--stop-time", type=float, default=0.5, help="[s]")
    ap.add_argument("--out", type=Path, default=HERE)
    ap.add_argument("--build", action="store_true", help="only the build-cost section")
    ap.add_argument(
        "--skip-build",
        action="store_true",
        help="only the doStep section (keep the build section of an earlier run)",
    )
    ap.add_argument("--engine", action="store_true",
                    help="only the engine-backed helicoseir section")
    args = ap.parse_args()
    md = args.out / "bench_fmu.md"
    if args.engine:
        _replace_engine_section(md, engine_section(args.out))
        return 0
    if args.skip_build:
        text = md.read_text() if md.exists() else ""
        build_md = (
            ["## Build cost" + text.split("## Build cost")[1]]
            if ("## Build cost" in text)
            else []
        )
        rc = _dostep_section(args, build_md)
        _replace_engine_section(md, engine_section(args.out))
        return rc
    build_rows = build_cost()
    with atomic_path(args.out / "bench_fmu_build.csv") as tmp_w, open(tmp_w, "w") as fh:
        keys = list(build_rows[0])
        fh.write(",".join(keys) + "\n")
        for r in build_rows:
            fh.write(",".join(str(r[k]) for k in keys) + "\n")
    build_md = build_lines(build_rows, os.getloadavg()[0])
    if args.build:
        # keep the doStep section of an earlier run, replace the build section
        old = md.read_text().split("## Build cost")[0] if md.exists() else ""
        write_text(md, old.rstrip("\n") + "\n\n" + "\n".join(build_md))
        return 0
    rc = _dostep_section(args, build_md)
    _replace_engine_section(md, engine_section(args.out))
    return rc


def _dostep_section(args: argparse.Namespace, build_md: list[str]) -> int:
    """Run the doStep benchmark, write bench_fmu.csv and bench_fmu.md."""
    from fmu.ancf_scenes import parse_build_options
    from fmu.native import NATIVE_SCENES
    from fmu.package import build_fmu
    from fmu.scenes import step_model_for_scene

    h, stop = 1e-2, float(args.stop_time)
    n = int(round(stop / h))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for scene, input_name in SCENES.items():
            if args.fmu_dir is not None and (args.fmu_dir / f"{scene}.fmu").exists():
                path = args.fmu_dir / f"{scene}.fmu"
            else:
                path = build_fmu(
                    step_model_for_scene(scene, {"n_elements": 4}),
                    Path(tmp) / f"{scene}.fmu",
                )
            import fmpy

            options = parse_build_options(
                fmpy.read_model_description(str(path)).description
            )
            value = float(options["omega"])
            t_ctypes = _ctypes_loop(path, input_name, value, n, h)
            t_fmpy = _fmpy_run(path, input_name, value, stop, h)
            from ancf_core.scene_simulation import simulate_scene

            params_of, _ = NATIVE_SCENES[scene]
            simulate_scene(scene, params_of(options, {}), t_end=0.02, dt=1e-3)  # warm
            t0 = time.perf_counter()
            ds = simulate_scene(
                scene,
                params_of(options, {}),
                integrator="generalized_alpha",
                rho_inf=float(options["rho_inf"]),
                dt=1e-3,
                t_end=stop,
            )
            t_native = time.perf_counter() - t0
            if ds.sizes["time"] != int(round(stop / 1e-3)) + 1:
                raise RuntimeError(
                    f"native {scene} run ended early: {ds.attrs['status']}"
                )
            rows.append(
                (
                    scene,
                    n,
                    1e6 * t_fmpy / n,
                    1e6 * t_ctypes / n,
                    1e6 * t_native / n,
                    t_native / t_ctypes,
                )
            )
            print(scene, rows[-1], file=sys.stderr)
    header = (
        "scene,doSteps,us_per_doStep_fmpy,us_per_doStep_ctypes,us_per_step_native,"
        "native_over_ctypes"
    )
    with atomic_path(args.out / "bench_fmu.csv") as tmp_w, open(tmp_w, "w") as fh:
        fh.write(header + "\n")
        for r in rows:
            fh.write(f"{r[0]},{r[1]},{r[2]:.1f},{r[3]:.1f},{r[4]:.1f},{r[5]:.2f}\n")
    load = os.getloadavg()[0]
    from _common import provenance_line

    lines = [
        "# Scene FMUs: microseconds per doStep",
        "",
        provenance_line(),
        "",
        f"4 elements, 10 ms communication step = 10 generalized-alpha substeps of 1 ms,"
        " "
        f"constant drive, {stop:g} s simulated; `python reports/bench_fmu.py`. "
        f"Load average during the run: {load:.1f} (shared 2-core machine: absolute "
        "times are noisy, the ratio is measured in the same run).",
        "",
        "| scene | doSteps | fmpy.simulate_fmu [us/doStep] | ctypes loop [us/doStep] | "
        "native Python [us/comm. step] | native / ctypes |",
        "|---|---|---|---|---|---|",
    ]
    lines += [
        f"| {r[0]} | {r[1]} | {r[2]:.0f} | {r[3]:.0f} | {r[4]:.0f} | {r[5]:.1f} |"
        for r in rows
    ]
    write_text(args.out / "bench_fmu.md",
        "\n".join(lines) + "\n\n" + "\n".join(build_md)
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
