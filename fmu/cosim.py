"""Co-simulation of a shaft-driven scene FMU with a DC motor: three masters.

This module owns the coupling loops of the co-simulation example: a DC motor
(`fmu.motor`) turns the shaft of a scene FMU (``helicoseir``: input ``shaft_speed``,
output ``shaft_torque``). Jacobi-type coupling with zero-order hold, as a master
algorithm without iteration does: at each communication point t_k the scene gets the
motor speed omega(t_k), the motor gets the scene's torque T(t_k) as its load, both
advance to t_{k+1}. Three masters run the same coupling:

- `cosimulate_motor_drive`: the motor as a Python slave (exact per step), the scene FMU
  through fmpy's low-level API (the original example);
- `cosimulate_motor_fmu_drive(..., master="fmpy")`: the motor as an FMU too (built from
  `fmu.motor.motor_step_model` like every scene), both FMUs through fmpy (FMI 2.0 or
  3.0);
- `cosimulate_motor_fmu_drive(..., master="libcosim")`: the same two FMUs connected in
  libcosim's fixed-step master (libcosimpy), speed -> shaft_speed and shaft_torque ->
  load_torque.

The energy bookkeeping (electrical input, copper loss, rotor kinetic energy, work done
on the chain) is recorded so that the coupling error can be judged. It does not build
FMUs.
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

__all__ = ["cosimulate_motor_drive", "cosimulate_motor_fmu_drive", "MASTERS"]

# The masters of `cosimulate_motor_fmu_drive`.
MASTERS = ("fmpy", "libcosim")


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
    return _drive_dataset(
        motor,
        voltage=voltage,
        step=step,
        stop_time=stop_time,
        speed=speed,
        current=current,
        rows=rows,
        outputs=outputs,
        torque_output=torque_output,
        attrs=dict(
            fmu=os.path.basename(str(fmu_path)),
            status=status,
            master="python motor + fmpy",
        ),
    )


def _drive_dataset(
    motor: DCMotor,
    *,
    voltage: float,
    step: float,
    stop_time: float,
    speed: np.ndarray,
    current: np.ndarray,
    rows: np.ndarray,
    outputs: list[str],
    torque_output: str,
    attrs: dict[str, Any],
) -> xr.Dataset:
    """The Dataset of one motor drive run (the same for every master)."""
    n = speed.size - 1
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
    all_attrs: dict[str, Any] = {
        f"motor_{k}": float(v) for k, v in asdict(motor).items()
    }
    all_attrs.update(
        voltage=float(voltage),
        step=float(step),
        stop_time=float(stop_time),
        coupling="Jacobi, zero-order hold",
        **attrs,
    )
    return xr.Dataset(
        data, coords={"time": ("time", times, {"units": "s"})}, attrs=all_attrs
    )


class _FmpySlave:
    """One FMU (FMI 2.0 or 3.0) through fmpy's low-level API, by variable name."""

    def __init__(self, path: str | os.PathLike[str], name: str) -> None:
        import fmpy
        from fmpy.fmi2 import FMU2Slave
        from fmpy.fmi3 import FMU3Slave

        md = fmpy.read_model_description(str(path))
        self.version = int(md.fmiVersion[0])
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.outputs = [v.name for v in md.modelVariables if v.causality == "output"]
        self.unzipped = fmpy.extract(str(path))
        slave_class = FMU2Slave if self.version == 2 else FMU3Slave
        self.fmu = slave_class(
            guid=md.guid,
            unzipDirectory=self.unzipped,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self.fmu.instantiate()

    def require(self, *names: str) -> None:
        for name in names:
            if name not in self.vr:
                raise ValueError(f"the FMU has no variable {name!r}")

    def set(self, values: dict[str, float]) -> None:
        put = self.fmu.setReal if self.version == 2 else self.fmu.setFloat64
        if values:
            put([self.vr[k] for k in values], [float(v) for v in values.values()])

    def get(self, names: list[str]) -> list[float]:
        get = self.fmu.getReal if self.version == 2 else self.fmu.getFloat64
        return list(get([self.vr[k] for k in names]))

    def initialize(self, values: dict[str, float]) -> None:
        self.set(values)  # start values: settable in the instantiated state
        if self.version == 2:
            self.fmu.setupExperiment(startTime=0.0)
            self.fmu.enterInitializationMode()
        else:
            self.fmu.enterInitializationMode(startTime=0.0)
        self.fmu.exitInitializationMode()

    def step(self, t: float, h: float) -> None:
        # fmpy raises on Error / Discard (caught by the master, status kept)
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)

    def close(self) -> None:
        try:
            self.fmu.freeInstance()
        finally:
            shutil.rmtree(self.unzipped, ignore_errors=True)


def _motor_parameters(motor: DCMotor) -> dict[str, float]:
    return {k: float(v) for k, v in asdict(motor).items()}


def _run_fmpy_master(
    scene_fmu: str | os.PathLike[str],
    motor_fmu: str | os.PathLike[str],
    motor: DCMotor,
    voltage: float,
    n: int,
    step: float,
    speed_input: str,
    torque_output: str,
    parameters: dict[str, float],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str], str]:
    scene = _FmpySlave(scene_fmu, "scene")
    drive = _FmpySlave(motor_fmu, "motor")
    status = "ok"
    try:
        scene.require(speed_input, torque_output, *parameters)
        drive.require("voltage", "load_torque", "speed", "current")
        outputs = scene.outputs
        rows = np.zeros((n + 1, len(outputs)))
        speed, current = np.zeros(n + 1), np.zeros(n + 1)
        drive.initialize({"voltage": voltage, **_motor_parameters(motor)})
        speed[0], current[0] = drive.get(["speed", "current"])
        scene.initialize({**parameters, speed_input: speed[0]})
        rows[0] = scene.get(outputs)
        i_torque = outputs.index(torque_output)
        try:
            for k in range(n):
                t = k * step
                # Jacobi: both take the other's outputs at t_k, then both step
                scene.set({speed_input: speed[k]})
                drive.set({"load_torque": rows[k, i_torque]})
                scene.step(t, step)
                drive.step(t, step)
                rows[k + 1] = scene.get(outputs)
                speed[k + 1], current[k + 1] = drive.get(["speed", "current"])
        except Exception as exc:  # an FMI error status raises in fmpy: keep the rows
            status = f"failed: {exc}"
    finally:
        scene.close()
        drive.close()
    return speed, current, rows, outputs, status


def _run_libcosim_master(
    scene_fmu: str | os.PathLike[str],
    motor_fmu: str | os.PathLike[str],
    motor: DCMotor,
    voltage: float,
    n: int,
    step: float,
    speed_input: str,
    torque_output: str,
    parameters: dict[str, float],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str], str]:
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    step_ns = _libcosim_step_ns(scene_fmu, motor_fmu, step)
    vr_s, vr_m, outputs = _cosim_value_references(
        scene_fmu, motor_fmu, speed_input, torque_output, parameters
    )
    execution = CosimExecution.from_step_size(step_ns)
    i_scene = execution.add_local_slave(
        CosimLocalSlave(fmu_path=str(scene_fmu), instance_name="scene")
    )
    i_motor = execution.add_local_slave(
        CosimLocalSlave(fmu_path=str(motor_fmu), instance_name="motor")
    )
    from libcosimpy.CosimConstants import success

    for ok in (
        # connect_* hand back libcosim's status code, real_initial_value a bool
        execution.connect_real_variables(
            i_motor, vr_m["speed"], i_scene, vr_s[speed_input]
        )
        == success,
        execution.connect_real_variables(
            i_scene, vr_s[torque_output], i_motor, vr_m["load_torque"]
        )
        == success,
        execution.real_initial_value(i_motor, vr_m["voltage"], float(voltage)),
        *(
            execution.real_initial_value(i_motor, vr_m[k], v)
            for k, v in _motor_parameters(motor).items()
        ),
        *(
            execution.real_initial_value(i_scene, vr_s[k], float(v))
            for k, v in parameters.items()
        ),
    ):
        if not ok:
            raise RuntimeError("libcosim refused a connection or an initial value")
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    watched = [(i_scene, vr) for vr in (vr_s[o] for o in outputs)] + [
        (i_motor, vr_m["speed"]),
        (i_motor, vr_m["current"]),
    ]
    initial = _initial_value_observer(execution, watched)
    rows = np.full((n + 1, len(outputs)), np.nan)
    speed, current = np.full(n + 1, np.nan), np.full(n + 1, np.nan)
    out_vrs = [vr_s[o] for o in outputs]
    status = "ok"
    for k in range(n):
        if not execution.step():
            status = f"failed: libcosim step {k} at t = {k * step} s"
            break
        rows[k + 1] = observer.last_real_values(i_scene, out_vrs)
        speed[k + 1], current[k + 1] = observer.last_real_values(
            i_motor, [vr_m["speed"], vr_m["current"]]
        )
    first = []
    for index, vr in watched:
        _, steps, values = initial.time_series_real_samples(index, vr, 0, n + 1)
        first.append(values[0] if list(steps)[:1] == [0] else math.nan)
    rows[0], (speed[0], current[0]) = first[: len(outputs)], first[len(outputs) :]
    return speed, current, rows, outputs, status


def _libcosim_step_ns(
    scene_fmu: str | os.PathLike[str], motor_fmu: str | os.PathLike[str], step: float
) -> int:
    """Return the step in libcosim's integer nanoseconds, after checking that both
    FMUs are FMI 2.0 and the step is a whole number of nanoseconds."""
    import fmpy

    for path in (scene_fmu, motor_fmu):
        version = fmpy.read_model_description(str(path)).fmiVersion
        if version != "2.0":
            # measured: libcosimpy 0.0.6 dies with SIGSEGV loading an FMI 3.0 FMU
            raise ValueError(
                f"{os.path.basename(str(path))} is an FMI {version} FMU; libcosimpy "
                "0.0.6 loads FMI 2.0 only (use FMI 2.0 FMUs or master='fmpy')"
            )
    step_ns = int(round(step * 1e9))  # libcosim's clock: integer nanoseconds
    if step_ns <= 0 or not math.isclose(step_ns * 1e-9, step, rel_tol=1e-12):
        raise ValueError(f"step={step!r} s is not a whole number of nanoseconds")
    return step_ns


def _cosim_value_references(
    scene_fmu: str | os.PathLike[str],
    motor_fmu: str | os.PathLike[str],
    speed_input: str,
    torque_output: str,
    parameters: dict[str, float],
) -> tuple[dict[str, int], dict[str, int], list[str]]:
    """Return the value references by name of the scene and the motor FMU and the
    scene's outputs, after checking that the variables the coupling uses exist."""
    import fmpy

    md_scene = fmpy.read_model_description(str(scene_fmu))
    md_motor = fmpy.read_model_description(str(motor_fmu))
    vr_s = {v.name: v.valueReference for v in md_scene.modelVariables}
    vr_m = {v.name: v.valueReference for v in md_motor.modelVariables}
    for name in (speed_input, torque_output, *parameters):
        if name not in vr_s:
            raise ValueError(f"the FMU has no variable {name!r}")
    for name in ("voltage", "load_torque", "speed", "current"):
        if name not in vr_m:
            raise ValueError(f"the motor FMU has no variable {name!r}")
    outputs = [v.name for v in md_scene.modelVariables if v.causality == "output"]
    return vr_s, vr_m, outputs


def _initial_value_observer(execution: Any, watched: list[tuple[int, int]]) -> Any:
    """Add and return a time-series observer of the watched (slave, value reference)
    pairs: the values after initialization (step 0) come from it."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimObserver import CosimObserver

    initial = CosimObserver.create_time_series()
    execution.add_observer(initial)
    for index, vr in watched:
        if not initial.start_time_series(index, vr, CosimVariableType.REAL):
            raise RuntimeError("libcosim refused to observe a variable")
    return initial


def cosimulate_motor_fmu_drive(
    scene_fmu: str | os.PathLike[str],
    motor_fmu: str | os.PathLike[str],
    motor: DCMotor,
    *,
    voltage: float,
    stop_time: float,
    step: float,
    master: str = "fmpy",
    speed_input: str = "shaft_speed",
    torque_output: str = "shaft_torque",
    parameters: dict[str, float] | None = None,
) -> xr.Dataset:
    """Spin a scene FMU up from rest with a DC motor FMU under a co-simulation master.

    Parameters
    ----------
    scene_fmu : path -- the scene FMU (a speed input, a torque output), FMI 2.0 or 3.0
    motor_fmu : path -- the FMU of `fmu.motor.motor_step_model` (``ancf fmu build
        dc_motor``), FMI 2.0 or 3.0
    motor : DCMotor -- the motor's constants, set as the motor FMU's parameters
    voltage : float -- armature voltage, applied at t = 0 [V]
    stop_time, step : float -- end time and communication step [s] (libcosim: a whole
        number of nanoseconds)
    master : {'fmpy', 'libcosim'} -- who runs the loop: this module through fmpy, or
        libcosim's fixed-step algorithm with the two FMUs connected
    speed_input, torque_output : str -- the scene FMU's variable names
    parameters : dict, optional -- the scene FMU's parameter start values by name

    Returns
    -------
    xarray.Dataset
        The variables of `cosimulate_motor_drive` (speed, current, load_torque, the
        scene's outputs as ``fmu_*``, cumulative energies [J]); attrs add ``master``
        and ``motor_fmu``.

    Raises
    ------
    ValueError -- bad step / stop_time / voltage / master, unknown variable names
    RuntimeError -- libcosim refused a connection or initial value
    """
    for label, value in (("stop_time", stop_time), ("step", step)):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{label}={value!r} must be finite and > 0")
    if not math.isfinite(voltage):
        raise ValueError(f"voltage={voltage!r} must be finite")
    if master not in MASTERS:
        raise ValueError(f"master={master!r} is not one of {list(MASTERS)}")
    if not isinstance(motor, DCMotor):
        raise ValueError(f"motor must be a DCMotor, got {type(motor).__name__}")
    n = int(round(stop_time / step))
    run = _run_fmpy_master if master == "fmpy" else _run_libcosim_master
    speed, current, rows, outputs, status = run(
        scene_fmu,
        motor_fmu,
        motor,
        voltage,
        n,
        step,
        speed_input,
        torque_output,
        dict(parameters or {}),
    )
    return _drive_dataset(
        motor,
        voltage=voltage,
        step=step,
        stop_time=stop_time,
        speed=speed,
        current=current,
        rows=rows,
        outputs=outputs,
        torque_output=torque_output,
        attrs=dict(
            fmu=os.path.basename(str(scene_fmu)),
            motor_fmu=os.path.basename(str(motor_fmu)),
            status=status,
            master=master,
        ),
    )
