"""The native ``ancf simulate`` run an ANCF scene FMU is checked against.

This module owns the mapping from an FMU built by `fmu.ancf_scenes` (its model
identifier and the build options recorded in its description) to the native run of the
same scene with `ancf_core.simulation.simulate_scene`: the same formulation (the
shaft / hub frame: ``helicoseir`` with ``model=3d_rotating``, ``rotating_strip`` as it
is), the same integrator (generalized-alpha, same rho_inf), the same step (the FMU's
substep) and the same input. The native scenes take their drive as a rate profile
omega(t), not a sampled input, so the comparison input is constant: omega = the build
option ``omega`` from t = 0 (``spin_up_time=0``), the chain or strip starting at rest
relative to the turning frame, as the FMU's ``init`` does. Piecewise-constant inputs
(the reinit path) are compared with the FMU's in-process twin instead
(`fmu.reference.simulate_in_process`). ``stepped_beam`` (servo shaker table, see
`fmu.base_driven`) is compared with the same servo-table Model assembled by ancf_core
and integrated by the Python generalized-alpha at a constant command. It does not build
FMUs.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fmu.ancf_scenes import parse_build_options
from fmu.reference import substep_count

__all__ = [
    "NATIVE_SCENES",
    "DRIVE_OPTION",
    "has_native_reference",
    "native_reference",
    "check_against_native",
]


def _helicoseir_params(
    o: Mapping[str, float], p: Mapping[str, float]
) -> dict[str, Any]:
    return {
        "model": "3d_rotating",
        "n_elements": int(o["n_elements"]),
        "length": o["length"],
        "attachment_radius": o["attachment_radius"],
        "EA": p.get("EA", o["EA"]),
        "EI": p.get("EI", o["EI"]),
        "mu": p.get("mu", o["mu"]),
        "gravity": p.get("gravity", o["gravity"]),
        "eta": p.get("eta", o["eta"]),
        "omega": o["omega"],
        "spin_up_time": 0.0,
    }


def _rotating_strip_params(
    o: Mapping[str, float], p: Mapping[str, float]
) -> dict[str, Any]:
    return {
        "n_elements": int(o["n_elements"]),
        "length": o["length"],
        "width": o["width"],
        "thickness": o["thickness"],
        "nu": o["nu"],
        "hub_radius": o["hub_radius"],
        "orientation": "edgewise" if o["edgewise"] else "flatwise",
        "E": p.get("E", o["E"]),
        "density": p.get("density", o["density"]),
        "gravity": p.get("gravity", o["gravity"]),
        "zeta1": p.get("zeta1", o["zeta1"]),
        "zeta2": p.get("zeta2", o["zeta2"]),
        "omega": o["omega"],
        "spin_up_time": 0.0,
    }


# FMU output name -> native Dataset variable, per scene
_HELICOSEIR_NAMES = {
    "free_end_x": "free_end_x_inertial",
    "free_end_y": "free_end_y_inertial",
    "free_end_z": "free_end_z",
    "free_end_radius": "free_end_radius",
    "shaft_torque": "shaft_torque",
    "shaft_angle": "shaft_angle",
    "top_force_x": "top_force_x",
    "top_force_y": "top_force_y",
    "top_force_z": "top_force_z",
}
_STRIP_NAMES = {
    n: n
    for n in (
        "tip_x",
        "tip_y",
        "tip_z",
        "tip_twist",
        "tip_x_inertial",
        "tip_y_inertial",
        "hub_angle",
        "hub_torque",
    )
}

#: scene -> (native parameters from build options and FMU parameters, output names)
NATIVE_SCENES: dict[str, tuple[Callable[..., dict[str, Any]], dict[str, str]]] = {
    "helicoseir": (_helicoseir_params, _HELICOSEIR_NAMES),
    "rotating_strip": (_rotating_strip_params, _STRIP_NAMES),
}
#: build option holding the constant drive of the comparison, per scene
DRIVE_OPTION = {
    "helicoseir": "omega",
    "rotating_strip": "omega",
    "stepped_beam": "displacement",
}


def has_native_reference(scene: str) -> bool:
    """Return True if `check_against_native` knows the scene."""
    return scene in DRIVE_OPTION


def native_reference(
    scene: str,
    options: Mapping[str, float],
    times: NDArray[np.float64],
    *,
    parameters: Mapping[str, float] | None = None,
) -> dict[str, NDArray[np.float64]]:
    """Run the native scene at constant drive and return the FMU's outputs on ``times``.

    Parameters
    ----------
    scene : str -- a key of `NATIVE_SCENES`
    options : mapping -- the FMU's build options (`fmu.ancf_scenes.parse_build_options`)
    times : (n,) ndarray -- communication grid 0, H, 2H, ... [s]
    parameters : mapping, optional -- FMU parameter values (tunable physics, max_step)

    Returns
    -------
    dict of str to (n,) ndarray -- keyed by FMU output name

    Raises
    ------
    ValueError -- unknown scene, or a native run that did not finish
    """
    from ancf_core.simulation import simulate_scene

    if scene == "stepped_beam":
        # the native scene prescribes the base motion exactly; its servo-table twin is
        # the same ancf_core Model with the servo as an extra force (fmu.base_driven)
        from fmu.base_driven import native_stepped_beam_run

        return native_stepped_beam_run(options, times, parameters)
    if scene not in NATIVE_SCENES:
        raise ValueError(
            f"scene {scene!r} has no native reference "
            f"(known: {', '.join(NATIVE_SCENES)})"
        )
    params_of, names = NATIVE_SCENES[scene]
    p = dict(parameters or {})
    t = np.asarray(times, dtype=float)
    H = float(t[1] - t[0])
    n_sub = substep_count(H, float(p.get("max_step", options["max_step"])))
    ds = simulate_scene(
        scene,
        params_of(options, p),
        integrator="generalized_alpha",
        rho_inf=float(options["rho_inf"]),
        dt=H / n_sub,
        t_end=float(t[-1]),
    )
    if ds.sizes["time"] != n_sub * (t.size - 1) + 1:
        raise ValueError(
            f"native run (status {ds.attrs.get('status')!r}) has "
            f"{ds.sizes['time']} points, expected {n_sub * (t.size - 1) + 1}"
        )
    rows = np.arange(t.size) * n_sub
    t_native = ds["time"].values[rows]
    if not np.allclose(t_native, t, rtol=1e-9, atol=1e-12):
        raise ValueError("native output times do not match the communication grid")
    return {fmu_name: ds[var].values[rows] for fmu_name, var in names.items()}


def check_against_native(
    path: str | os.PathLike[str],
    *,
    stop_time: float | None = None,
    step: float | None = None,
    parameters: Mapping[str, float] | None = None,
) -> dict[str, Any]:
    """Check an ANCF scene FMU with fmpy against its native run (see module docstring).

    Returns
    -------
    dict -- as `fmu.check.check_fmu`, plus ``scene``, ``reference`` ('native') and the
        constant ``input`` [rad/s or m]

    Raises
    ------
    ValueError -- the FMU is not one of `NATIVE_SCENES` or lacks its build options
    """
    import fmpy

    from fmu.check import check_fmu

    md = fmpy.read_model_description(str(path))
    scene = md.coSimulation.modelIdentifier if md.coSimulation else md.modelName
    options = parse_build_options(md.description or "")
    if not has_native_reference(scene) or not options:
        raise ValueError(
            f"{os.fspath(path)!r} is not an ANCF scene FMU with recorded "
            f"build options (scenes: {', '.join(NATIVE_SCENES)})"
        )
    exp = md.defaultExperiment
    t_end = stop_time or (float(exp.stopTime) if exp and exp.stopTime else 1.0)
    h = step or (float(exp.stepSize) if exp and exp.stepSize else t_end / 100)
    n_steps = max(1, int(round(t_end / h)))
    times = np.arange(n_steps + 1) * h
    omega = float(options[DRIVE_OPTION[scene]])
    inputs = np.full((times.size, 1), omega)

    def reference(ts: NDArray[np.float64], us: NDArray[np.float64]) -> dict[str, Any]:
        if not np.all(us == omega):
            raise ValueError("the native reference runs at constant drive only")
        return native_reference(scene, options, ts, parameters=parameters)

    report = check_fmu(
        path,
        reference,
        stop_time=float(times[-1]),
        step=h,
        inputs=inputs,
        parameters=parameters,
    )
    report.update(scene=scene, reference="native", input=omega)
    diff = report.get("max_relative_difference")
    if diff is not None and not (math.isfinite(diff) and diff <= 1e-8):
        # 1e-8: the same step Functions in C and the same equations in Python differ
        # at round-off times the conditioning of the Newton systems (measured ~1e-11)
        report["problems"].append(
            f"max relative difference to the native run {diff:.3g} exceeds 1e-8"
        )
        report["verdict"] = "failed"
    return report
