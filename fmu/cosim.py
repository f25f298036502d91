"""Co-simulation of a shaft-driven scene FMU with a DC motor (fmpy low-level API).

This module owns the coupling loop of the co-simulation example: the motor
(`fmu.motor`, a Python slave integrated exactly over each communication step) turns the
shaft of the scene FMU (``helicoseir``: input ``shaft_speed``, output ``shaft_torque``).
Jacobi-type coupling with zero-order hold, as a master algorithm without iteration does:
at each communication point t_k the FMU gets the motor speed omega(t_k), the motor gets
the chain's torque T(t_k) as its load, both advance to t_{k+1}. The energy bookkeeping
(electrical input, copper loss, rotor kinetic energy, work done on the chain) is
recorded so that the coupling error can be judged. It does not build FMUs.
"""

from __future__ import annotations

import math
import os
import shutil
from dataclasses import asdict
from typing import Any

import numpy as np
import xarray as xr

from fmu.motor import DCMotor, MotorState

__all__ = ["cosimulate_motor_drive"]


def cosimulate_motor_drive(
    fmu_path: str | os.PathLike[str],
    motor: DCMotor,
    *,
    voltage: float,
    stop_time: float,
    step: float,
    speed_input: str = "shaft_speed",
    torque_output: str = "shaft_torque",
    parameters: dict[str, float] | None = None,
) -> xr.Dataset:
    """Spin a scene FMU up from rest with a DC motor at constant voltage.

    Parameters
    ----------
    fmu_path : path -- the scene FMU (a speed input, a torque output)
    motor : DCMotor
    voltage : float -- armature voltage, applied at t = 0 [V]
    stop_time, step : float -- end time and communication step [s]
    speed_input, torque_output : str -- FMU variable names
    parameters : dict, optional -- FMU parameter start values by name

    Returns
    -------
    xarray.Dataset
        On ``time``: ``speed`` [rad s-1], ``current`` [A], ``load_torque`` [N m], every
        FMU output, and the cumulative energies ``electrical_energy``, ``copper_loss``,
        ``chain_work`` [J] (trapezoidal in time) and ``rotor_energy`` [J]; attrs the
        motor parameters, voltage, step, status.

    Raises
    ------
    ValueError -- bad step / stop_time / voltage, or unknown variable names
    RuntimeError -- the FMU rejected a call or discarded a step
    """
    import fmpy
    from fmpy.fmi2 import FMU2Slave

    for label, value in (("stop_time", stop_time), ("step", step)):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{label}={value!r} must be finite and > 0")
    if not math.isfinite(voltage):
        raise ValueError(f"voltage={voltage!r} must be finite")
    md = fmpy.read_model_description(str(fmu_path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    for name in (speed_input, torque_output):
        if name not in vr:
            raise ValueError(f"the FMU has no variable {name!r}")
    n = int(round(stop_time / step))
    unzipped = fmpy.extract(str(fmu_path))
    slave = FMU2Slave(
        guid=md.guid,
        unzipDirectory=unzipped,
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="scene",
    )
    state = MotorState(motor)
    rows = np.zeros((n + 1, len(outputs)))
    speed, current = np.zeros(n + 1), np.zeros(n + 1)
    status = "ok"
    try:
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        for name, value in (parameters or {}).items():
            slave.setReal([vr[name]], [float(value)])
        slave.setReal([vr[speed_input]], [state.speed])
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        out_vrs = [vr[o] for o in outputs]
        rows[0] = slave.getReal(out_vrs)
        i_torque = outputs.index(torque_output)
        for k in range(n):
            t = k * step
            slave.setReal([vr[speed_input]], [state.speed])
            # fmpy raises on fmi2Error / fmi2Discard (caught below, status kept)
            slave.doStep(currentCommunicationPoint=t, communicationStepSize=step)
            load = float(rows[k, i_torque])  # zero-order hold of the chain's torque
            state.step(step, voltage, load)
            rows[k + 1] = slave.getReal(out_vrs)
            speed[k + 1], current[k + 1] = state.speed, state.current
        slave.terminate()
    except Exception as exc:  # an FMI error status raises in fmpy: keep what we have
        status = f"failed: {exc}"
    finally:
        slave.freeInstance()
        shutil.rmtree(unzipped, ignore_errors=True)
    times = np.arange(n + 1) * step
    torque = rows[:, outputs.index(torque_output)]

    # energies: trapezoidal in time of V i, R i^2 and T omega (the torque the shaft
    # delivers times the shaft speed is the power into the chain)
    def cumulative(power: np.ndarray) -> np.ndarray:
        return np.concatenate([[0.0], np.cumsum(0.5 * step * (power[1:] + power[:-1]))])

    data: dict[str, Any] = {
        "speed": ("time", speed, {"units": "rad s-1", "long_name": "motor speed"}),
        "current": ("time", current, {"units": "A", "long_name": "armature current"}),
        "load_torque": (
            "time",
            torque,
            {"units": "N m", "long_name": "torque the shaft delivers"},
        ),
        "electrical_energy": (
            "time",
            cumulative(voltage * current),
            {"units": "J", "long_name": "electrical input energy"},
        ),
        "copper_loss": (
            "time",
            cumulative(motor.resistance * current**2),
            {"units": "J", "long_name": "armature resistive loss"},
        ),
        "chain_work": (
            "time",
            cumulative(torque * speed),
            {"units": "J", "long_name": "work done on the chain"},
        ),
        "rotor_energy": (
            "time",
            0.5 * motor.inertia * speed**2,
            {"units": "J", "long_name": "rotor kinetic energy"},
        ),
    }
    for j, name in enumerate(outputs):
        if name not in data:
            data[f"fmu_{name}"] = (
                "time",
                rows[:, j],
                {"long_name": f"FMU output {name}"},
            )
    attrs = {f"motor_{k}": float(v) for k, v in asdict(motor).items()}
    attrs.update(
        voltage=float(voltage),
        step=float(step),
        stop_time=float(stop_time),
        fmu=os.path.basename(str(fmu_path)),
        status=status,
        coupling="Jacobi, zero-order hold",
    )
    return xr.Dataset(
        data, coords={"time": ("time", times, {"units": "s"})}, attrs=attrs
    )
