"""The native run a drive-scene FMU (helicoseir, rotating_strip, stepped_beam) is
checked against.

This module owns the mapping from an FMU of `fmu.engine_scenes`' drive route (its model
identifier and the build options recorded in its description) to the native run of the
same scene with `ancf_core.simulation.simulate_scene`: the scene's own Model with its
own forces (``RotatingFrameForces`` at the constant rate, Rayleigh and Kelvin-Voigt
damping, the shaker's ``ServoSpring``; none of the FMU's input terms of
``ancf_core.model.inputs``), integrated by the Python generalized-alpha (same rho_inf,
the FMU's substep). The native scenes take their drive as a parameter (a rate profile,
a servo command), so the comparison input is constant: the build option recorded for
it (``omega`` of the chain and the strip with ``spin_up_time=0``, the chain or strip
starting at rest relative to the turning frame as the FMU's ``init`` does;
``displacement`` of the shaker). Piecewise-constant inputs (the reinit path) are tested
against physics instead (tests/fmu/test_scene_fmus.py). It does not build FMUs.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fmu.build_options import BUILD_TAG, parse_build_options
from fmu.reference import substep_count
from fmu.scene_io import SCENE_IO

__all__ = [
    "NATIVE_RTOL",
    "has_native_reference",
    "is_drive_scene_fmu",
    "native_reference",
    "check_against_native",
]

#: Newton tolerance of both runs of the comparison (the FMU's newton_tolerance unless
#: the check is given one; the Python generalized-alpha's increment and residual
#: tolerances) [1]: the reactions come from the accelerations, which a Newton stop
#: leaves uncertain by its increment over beta h^2, so the comparison is run far below
#: the default 1e-9 (helicoseir's top_force_x differs by 3e-5 of its scale there).
CHECK_NEWTON_RTOL = 1e-12

#: Largest relative difference (per output, scaled by its largest magnitude) between a
#: drive-scene FMU and its native run. Same equations and step; the engine's modified
#: Newton and the Python generalized-alpha's full Newton each stop within their
#: tolerance, which leaves the positions apart by the accumulated stops (measured
#: 2e-8 of the chain's free-end radius over 300 steps, 7e-9 for the shaker beam) and the
#: accelerations by a stop over beta h^2: the support reactions R = M a - F (helicoseir's
#: top_force_x, shaft_torque; 0.1 N and 1e-3 N N m against the chain's 10 N axial
#: force) differ by m dq / (beta h^2) ~ 0.25 kg 1e-12 m / (0.3 1e-6 s2) ~ 1e-6 N, i.e.
#: up to 1e-5 of their scale (measured 1.3e-5). 1e-4 bounds that with a margin; the
#: tests hold the positions to 1e-7.
NATIVE_RTOL = 1e-4


def has_native_reference(scene: str) -> bool:
    """Return True if `check_against_native` knows the scene (a drive scene)."""
    return scene in SCENE_IO and bool(SCENE_IO[scene].variables)


def is_drive_scene_fmu(path: str | os.PathLike[str]) -> bool:
    """Return True if path is a drive-scene FMU with recorded build options."""
    try:
        import fmpy

        md = fmpy.read_model_description(str(path))
    except Exception:  # unreadable: check_fmu reports it
        return False
    ident = md.coSimulation.modelIdentifier if md.coSimulation else None
    return has_native_reference(str(ident)) and BUILD_TAG in (md.description or "")


def native_parameters(
    scene: str, options: Mapping[str, float], values: Mapping[str, float]
) -> dict[str, Any]:
    """Return the native scene's parameters: the FMU's build options, the fixed choices
    of its Model, its tunable parameters' values and its inputs' constant values.

    Raises
    ------
    ValueError -- a value that has no native counterpart (a servo gain other than the
    one the scene derives from base_mass and servo_frequency)
    """
    from ancf_core.scenes import get_scene

    io = SCENE_IO[scene]
    spec = get_scene(scene)
    kinds = {p.name: p for p in spec.parameters}
    # the FMU's Model is built with its drives at zero (fixed); the native scene gets
    # the variables' values instead: given, else their build values (options or the
    # scene's defaults), the inputs' else the recorded check value
    driven = {v.param for v in io.variables} | set(io.native.values())
    out: dict[str, Any] = {
        k: v for k, v in io.fixed.items() if k in kinds and k not in driven
    }
    skip = {"max_step", "rho_inf", *io.check_options}
    out.update({k: kinds[k].convert(v) for k, v in options.items() if k not in skip})
    checks = {u: (opt, d) for opt, (u, d) in io.check_options.items()}
    for v in io.variables:
        if v.name in io.native:
            opt, default = checks.get(v.name, ("", 0.0))
            out[io.native[v.name]] = float(
                values.get(v.name, options.get(opt, default)))
        elif v.name in values and v.param and not v.param.startswith("info:"):
            out[v.param] = float(values[v.name])
    sm = spec.make(out, compiled=False) if any(
        v.param.startswith("info:") for v in io.variables) else None
    for v in io.variables:
        if v.param.startswith("info:") and v.name in values:
            ref = float(sm.info[v.param[5:]])
            if abs(float(values[v.name]) - ref) > 1e-12 * abs(ref):
                raise ValueError(
                    f"{v.name}={values[v.name]!r}: the native {scene} has no such "
                    f"parameter (its value follows from the build: {ref!r})"
                )
    return out


def native_reference(
    scene: str,
    options: Mapping[str, float],
    times: NDArray[np.float64],
    values: Mapping[str, float],
    max_step: float,
) -> dict[str, NDArray[np.float64]]:
    """Run the native scene and return the FMU's outputs on ``times``.

    Parameters
    ----------
    scene : str -- a drive scene
    options : mapping -- the FMU's build options (`parse_build_options`)
    times : (n,) ndarray -- communication grid 0, H, 2H, ... [s]
    values : mapping -- FMU variable -> value (inputs constant, tunable parameters)
    max_step : float -- the FMU's max_step [s]

    Raises
    ------
    ValueError -- unknown scene, or a native run that did not finish
    """
    from dataclasses import replace

    from ancf_core.scenes import get_scene
    from ancf_core.simulation import trajectory_dataset
    from ancf_core.solvers.integrators import GeneralizedAlpha
    from ancf_core.solvers.simulate import simulate

    if not has_native_reference(scene):
        raise ValueError(f"scene {scene!r} has no native reference")
    io = SCENE_IO[scene]
    t = np.asarray(times, dtype=float)
    H = float(t[1] - t[0])
    n_sub = substep_count(H, max_step)
    sm = get_scene(scene).make(native_parameters(scene, options, values))
    ga = GeneralizedAlpha(rho_inf=float(options["rho_inf"]))
    ga = replace(ga, newton=replace(ga.newton, increment_rtol=CHECK_NEWTON_RTOL,
                                    residual_rtol=CHECK_NEWTON_RTOL))
    traj = simulate(sm.model, ga, float(t[-1]), dt=H / n_sub,
                    initial_state=sm.initial_state)
    ds = trajectory_dataset(sm, scene, traj)
    if ds.sizes["time"] != n_sub * (t.size - 1) + 1:
        raise ValueError(
            f"native run (status {ds.attrs.get('status')!r}) has "
            f"{ds.sizes['time']} points, expected {n_sub * (t.size - 1) + 1}"
        )
    rows = np.arange(t.size) * n_sub
    if not np.allclose(ds["time"].values[rows], t, rtol=1e-9, atol=1e-12):
        raise ValueError("native output times do not match the communication grid")
    return {
        o.name: ds[io.native_names.get(o.name, o.name)].values[rows]
        for o in io.outputs
    }


def check_against_native(
    path: str | os.PathLike[str],
    *,
    stop_time: float | None = None,
    step: float | None = None,
    parameters: Mapping[str, float] | None = None,
) -> dict[str, Any]:
    """Check a drive-scene FMU with fmpy against its native run (module docstring).

    Returns
    -------
    dict -- as `fmu.check.check_fmu`, plus ``scene``, ``reference`` ('native') and the
        constant ``input`` [rad/s or m]

    Raises
    ------
    ValueError -- the FMU is not a drive-scene FMU or lacks its build options
    """
    import fmpy

    from fmu.check import check_fmu

    md = fmpy.read_model_description(str(path))
    scene = md.coSimulation.modelIdentifier if md.coSimulation else md.modelName
    options = parse_build_options(md.description or "")
    if not has_native_reference(scene) or not options:
        raise ValueError(
            f"{os.fspath(path)!r} is not a drive-scene FMU with recorded build options"
        )
    io = SCENE_IO[scene]
    exp = md.defaultExperiment
    t_end = stop_time or (float(exp.stopTime) if exp and exp.stopTime else 1.0)
    h = step or (float(exp.stepSize) if exp and exp.stepSize else t_end / 100)
    n_steps = max(1, int(round(t_end / h)))
    times = np.arange(n_steps + 1) * h
    values = {
        v.name: float(v.start) for v in md.modelVariables
        if v.causality == "parameter" and v.start is not None
    }
    values.update({k: float(x) for k, x in (parameters or {}).items()})
    (opt, (u_name, _)), = io.check_options.items()
    drive = float(options[opt])
    values[u_name] = drive
    u_vars = [v.name for v in md.modelVariables if v.causality == "input"]
    inputs = np.full((times.size, len(u_vars)), 0.0)
    inputs[:, u_vars.index(u_name)] = drive
    max_step = float(values.get("max_step", options["max_step"]))
    parameters = {"newton_tolerance": CHECK_NEWTON_RTOL, **(parameters or {})}
    native = native_reference(scene, options, times, values, max_step)

    def reference(ts: NDArray[np.float64], us: NDArray[np.float64]) -> dict[str, Any]:
        if not np.all(us == inputs):
            raise ValueError("the native reference runs at constant drive only")
        return native

    report = check_fmu(
        path,
        reference,
        stop_time=float(times[-1]),
        step=h,
        inputs=inputs,
        parameters=parameters,
    )
    report.update(scene=scene, reference="native", input=drive)
    diff = report.get("max_relative_difference")
    if diff is not None and not (math.isfinite(diff) and diff <= NATIVE_RTOL):
        report["problems"].append(
            f"max relative difference to the native run {diff:.3g} exceeds "
            f"{NATIVE_RTOL:g}"
        )
        report["verdict"] = "failed"
    return report
