"""Benchmark: microseconds per doStep of the scene FMUs against the native Python run.

For ``helicoseir`` and ``rotating_strip`` (4 elements each, generalized-alpha,
rho_inf 0.8, substep 1 ms, communication step 10 ms, constant drive, 0.5 s simulated):

- ``fmpy``: ``fmpy.simulate_fmu`` of the whole run, wall time / number of doSteps;
- ``ctypes``: the FMU's own ``fmi2DoStep`` function pointer called in a plain loop
  (no fmpy wrapper between the steps), wall time / number of doSteps;
- ``native``: ``ancf_core.simulation.simulate_scene`` of the same run (same
  formulation, integrator and step; Python generalized-alpha with compiled kernels),
  wall time / number of communication steps;

and the ratio native / ctypes measured in the same run. Writes ``bench_fmu.csv`` and
``bench_fmu.md`` next to this script. Timing lives here, not in the tests.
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


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--fmu-dir", type=Path, help="directory with <scene>.fmu (default: build them)"
    )
    # 0.5 s: the native Python Newton fails on the rotating strip at t = 0.73 s
    ap.add_argument("--stop-time", type=float, default=0.5, help="[s]")
    ap.add_argument("--out", type=Path, default=HERE)
    args = ap.parse_args()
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
            from ancf_core.simulation import simulate_scene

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
    with open(args.out / "bench_fmu.csv", "w") as fh:
        fh.write(header + "\n")
        for r in rows:
            fh.write(f"{r[0]},{r[1]},{r[2]:.1f},{r[3]:.1f},{r[4]:.1f},{r[5]:.2f}\n")
    load = os.getloadavg()[0]
    lines = [
        "# Scene FMUs: microseconds per doStep",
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
    (args.out / "bench_fmu.md").write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
