"""Co-simulation example: a DC motor spins the helicoseir chain FMU up from rest.

Builds the helicoseir FMU (4 Cable3D elements, shaft frame; or takes ``--fmu PATH``) and
the DC motor FMU (``dc_motor``, `fmu.motor.motor_step_model`, by the same route), and
runs the same Jacobi coupling (zero-order hold, 10 ms; `fmu.cosim`) under three masters:
the Python motor (exact per step) with the chain through fmpy's low-level API, both FMUs
under fmpy, and both FMUs connected in libcosim's fixed-step master (libcosimpy). Writes
``fmu/cosim.png``, ``fmu/cosim.csv`` and ``fmu/cosim.nc`` (the Python master's run),
``fmu/cosim_masters.csv`` (largest difference of each master from the Python master per
variable); prints the steady speed against the motor's steady state omega = (V - R T /
k) / k for the mean chain torque of the last seconds. No physics here: the public
functions do it.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import HERE, plt, save_figure, write_sidecar  # noqa: E402

from ancf_core.atomic import atomic_path, write_text  # noqa: E402
from fmu.cosim import (  # noqa: E402
    MASTERS,
    cosimulate_motor_drive,
    cosimulate_motor_fmu_drive,
)
from fmu.motor import DCMotor, motor_step_model  # noqa: E402

MOTOR = DCMotor(resistance=1.0, inductance=0.01, torque_constant=0.5, inertia=0.05)
PARAGRAPH = (
    "A DC motor at constant voltage (Python slave, exact per step) drives the "
    "helicoseir FMU through fmpy's low-level API: speed into the chain, shaft torque "
    "out of it (Jacobi coupling, zero-order hold, 10 ms). Over the last 5 s the shaft "
    "torque averages {T_mean:.2g} N m and the motor speed {w_mean:.5g} rad/s, against "
    "the motor's steady state (V - R T / k) / k = {w_ss:.5g} rad/s for that torque "
    "(no-load {w_free:.5g} rad/s). The same run with the motor as an FMU too, under "
    "fmpy and under libcosim's master, differs from this one by at most {diff:.1e} "
    "rad/s in speed (fmu/cosim_masters.csv)."
)
VOLTAGE = 2.35  # [V]: no-load speed V / k = 4.7 rad/s = 1.5 sqrt(g / L)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--out",
        type=Path,
        default=HERE,
        help="reports directory (files go to OUT/fmu/)",
    )
    ap.add_argument("--quick", action="store_true", help="3 s of co-simulation")
    ap.add_argument("--fmu", type=Path, help="a helicoseir FMU (default: build one)")
    ap.add_argument("--stop-time", type=float, default=20.0, help="[s]")
    ap.add_argument("--step", type=float, default=1e-2, help="communication step [s]")
    args = ap.parse_args()
    if args.quick:
        args.stop_time = min(args.stop_time, 6.0)
    root = args.out
    args.out = root / "fmu"
    args.out.mkdir(parents=True, exist_ok=True)
    from fmu.package import build_fmu

    kw = dict(voltage=VOLTAGE, stop_time=args.stop_time, step=args.step)
    with tempfile.TemporaryDirectory() as tmp:
        path = args.fmu
        if path is None:
            from fmu.scenes import step_model_for_scene

            path = build_fmu(
                step_model_for_scene("helicoseir", {"n_elements": 4}),
                Path(tmp) / "helicoseir.fmu",
            )
        motor_fmu = build_fmu(motor_step_model(MOTOR), Path(tmp) / "dc_motor.fmu")
        ds = cosimulate_motor_drive(path, MOTOR, **kw)
        others = {
            master: cosimulate_motor_fmu_drive(
                path, motor_fmu, MOTOR, master=master, **kw
            )
            for master in MASTERS
        }
    compared = ["speed", "current", "load_torque", "fmu_free_end_radius", "chain_work"]
    lines = ["master,status," + ",".join(f"max_abs_diff_{c}" for c in compared)]
    speed_diffs = []
    for master, other in others.items():
        diffs = [
            float(np.max(np.abs(other[c].values - ds[c].values))) for c in compared
        ]
        speed_diffs.append(diffs[0])
        lines.append(
            f"{master},{other.attrs['status']}," + ",".join(f"{d:.3e}" for d in diffs)
        )
        print(
            f"master {master}: status {other.attrs['status']}; largest difference from "
            f"the Python master: speed {diffs[0]:.3g} rad/s, torque {diffs[2]:.3g} N m"
        )
    write_text(args.out / "cosim_masters.csv", "\n".join(lines) + "\n")
    with atomic_path(args.out / "cosim.nc") as tmp_nc:  # no half-written file
        ds.to_netcdf(tmp_nc)
    cols = [
        "speed",
        "current",
        "load_torque",
        "fmu_free_end_x",
        "fmu_free_end_y",
        "fmu_free_end_z",
        "fmu_free_end_radius",
        "electrical_energy",
        "copper_loss",
        "rotor_energy",
        "chain_work",
    ]
    table = np.column_stack([ds["time"].values] + [ds[c].values for c in cols])
    with atomic_path(args.out / "cosim.csv") as tmp_csv:
        np.savetxt(
            tmp_csv,
            table,
            delimiter=",",
            fmt="%.10g",
            header=",".join(["time"] + cols),
            comments="",
        )

    t = ds["time"].values
    last = t >= t[-1] - 5.0
    T_mean = float(np.mean(ds["load_torque"].values[last]))
    w_mean = float(np.mean(ds["speed"].values[last]))
    w_ss = MOTOR.steady_speed(VOLTAGE, T_mean)
    balance = (
        ds["electrical_energy"]
        - ds["copper_loss"]
        - ds["rotor_energy"]
        - ds["chain_work"]
    ).values
    print(
        f"status {ds.attrs['status']}; mean speed of the last 5 s {w_mean:.6g} rad/s, "
        f"motor steady state for the mean chain torque {T_mean:.4g} N m: "
        f"{w_ss:.6g} rad/s; no-load {VOLTAGE / MOTOR.torque_constant:.6g} rad/s; "
        f"energy balance residual {np.max(np.abs(balance)):.3g} J of "
        f"{float(ds['electrical_energy'][-1]):.4g} J in"
    )

    fig, ax = plt.subplots(3, 1, figsize=(7, 7.5), sharex=True)
    ax[0].plot(t, ds["speed"], label="motor speed")
    ax[0].axhline(
        VOLTAGE / MOTOR.torque_constant,
        ls="--",
        c="k",
        lw=0.8,
        label="no-load speed V/k",
    )
    ax[0].set_ylabel("speed [rad/s]")
    ax[0].legend(loc="lower right")
    ax[1].plot(t, ds["load_torque"], lw=0.8)
    ax[1].set_ylabel("shaft torque [N m]")
    ax[2].plot(t, ds["fmu_free_end_radius"], label="free end radius")
    ax[2].plot(t, -ds["fmu_free_end_z"] - 0.9, label="-(free end z) - 0.9 m")
    ax[2].set_ylabel("[m]")
    ax[2].set_xlabel("time [s]")
    ax[2].legend(loc="upper left")
    fig.suptitle("DC motor (fmpy master) spinning up the helicoseir chain FMU")
    save_figure(fig, args.out / "cosim.png")
    write_sidecar(
        root,
        "fmu_cosim",
        [
            {
                "file": "fmu/cosim.png",
                "title": "Co-simulation: DC motor + helicoseir chain FMU",
                "paragraph": PARAGRAPH.format(
                    T_mean=T_mean,
                    w_mean=w_mean,
                    w_ss=w_ss,
                    w_free=VOLTAGE / MOTOR.torque_constant,
                    diff=max(speed_diffs),
                ),
            }
        ],
    )
    statuses = [ds.attrs["status"], *(o.attrs["status"] for o in others.values())]
    return 0 if all(st == "ok" for st in statuses) else 1


if __name__ == "__main__":
    sys.exit(main())
