"""The ``ancf sweep`` command's studies: one explicit table from name to study.

This module belongs to the command line layer (with :mod:`ancf_core.cli.sweep`): it
adapts the studies of the library and of the other packages -- a scene simulation
(``ancf_core.scene_simulation``), the helicoseir continuation (``helicoseir_study``), an
FMU run (``fmu``) -- to :class:`ancf_core.sweep.SweepStudy`, which the command passes to
:func:`ancf_core.sweep.run_sweep`.  The sweep package itself imports none of them.

Each ``run`` receives only the values the user gave (``--set`` plus one grid point),
so each study keeps its own defaults; ranges are checked by the study, inside the task.
The other packages are imported lazily inside the run and parameter functions: importing
this module imports neither ``helicoseir_study`` nor ``fmu``.  The functions are
module-level, so a study pickles by reference to the Dask workers.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from ancf_core.sweep.study import SweepParameter, SweepStudy

__all__ = ["STUDIES", "get_study"]


# --- simulate: a scene simulation (ancf_core.scene_simulation.simulate_scene) -------

_SIMULATE_OPTIONS = (
    SweepParameter("scene", "", "scene name (ancf scenes)", "str"),
    SweepParameter("integrator", "", "integrator name", "str"),
    SweepParameter("dt", "s", "time step", "float"),
    SweepParameter(
        "rtol", "1", "relative tolerance of error-controlled steps", "float"
    ),
    SweepParameter("t_end", "s", "simulated time", "float"),
    SweepParameter(
        "rho_inf", "1", "spectral radius of generalized-alpha", "float", 0.8
    ),
    SweepParameter("n_output", "1", "uniform output intervals", "int"),
)


def _simulate_parameters(given: Mapping[str, Any]) -> tuple[SweepParameter, ...]:
    from ancf_core.scenes import get_scene

    scene = given.get("scene")
    if scene is None:
        raise ValueError("study simulate needs a scene: --set scene=NAME (ancf scenes)")
    spec = get_scene(str(scene))
    if "simulate" not in spec.analyses:
        raise ValueError(f"scene {scene!r} cannot be simulated")
    # the scene's schema without its bounds and choices: ranges are checked by the
    # scene, inside the task (a failed grid point, not a refused sweep)
    own = tuple(
        SweepParameter(p.name, p.unit, p.description, p.kind, p.default)
        for p in spec.parameters
    )
    return _SIMULATE_OPTIONS + own


def _run_simulate(values: Mapping[str, Any]) -> xr.Dataset:
    from ancf_core.scene_simulation import simulate_scene

    options = {p.name for p in _SIMULATE_OPTIONS} - {"scene"}
    kwargs = {k: v for k, v in values.items() if k in options}
    params = {k: v for k, v in values.items() if k not in options and k != "scene"}
    return simulate_scene(str(values["scene"]), params, **kwargs)


# --- helicoseir: the rotating-chain continuation (helicoseir_study.study) ------------

_HELICOSEIR_PARAMETERS = (
    SweepParameter("length", "m", "chain length L", "float", 1.0),
    SweepParameter("mu", "kg m-1", "mass per length", "float", 1.0),
    SweepParameter("EA", "N", "axial stiffness (default 1e4 mu g L)", "float"),
    SweepParameter("EI", "N m2", "bending stiffness (default 1e-4 mu g L^3)", "float"),
    SweepParameter("n_elements", "1", "ANCF elements along the chain", "int", 20),
    SweepParameter("gravity", "m s-2", "gravitational acceleration", "float", 9.81),
    SweepParameter("model", "", "continuation model: 2d or 3d", "str", "2d"),
    SweepParameter("top", "", "top joint: pinned or clamped", "str", "pinned"),
    SweepParameter(
        "branches",
        "1",
        "follow the branches born at omega_1..omega_n; 0: "
        "locate the branch points of the straight chain only",
        "int",
        3,
    ),
    SweepParameter("method", "", "direct or shooting", "str", "direct"),
    SweepParameter(
        "omega_max", "rad s-1", "end of every branch (default 5 sqrt(g/L))", "float"
    ),
    SweepParameter("omega_start", "rad s-1", "start on the straight chain", "float"),
    SweepParameter(
        "stability_3d", "1", "3D (Coriolis) stability of every point", "bool", True
    ),
)
_CHAIN_NAMES = ("length", "mu", "EA", "EI", "n_elements", "gravity", "model", "top")


def _helicoseir_parameters(given: Mapping[str, Any]) -> tuple[SweepParameter, ...]:
    return _HELICOSEIR_PARAMETERS


def _bifurcation_variables(found: np.ndarray, kolodner: np.ndarray) -> dict[str, Any]:
    """Return the branch points and Kolodner's values on dim ``bifurcation``."""
    n = max(found.size, kolodner.size)
    padded = np.full(n, np.nan)
    padded[: found.size] = found
    coord = {
        "bifurcation": (
            "bifurcation",
            np.arange(1, n + 1),
            {"units": "1", "long_name": "index n of omega_n"},
        )
    }
    data = {
        "bifurcation_omega": (
            "bifurcation",
            padded,
            {
                "units": "rad s-1",
                "long_name": "branch points omega_n of the straight chain (NaN: none)",
            },
        ),
        "kolodner_omega": (
            "bifurcation",
            kolodner[:n],
            {
                "units": "rad s-1",
                "long_name": "Kolodner's string values (j0_n / 2) sqrt(g / L)",
            },
        ),
    }
    return {"coords": coord, "data_vars": data}


def _run_helicoseir(values: Mapping[str, Any]) -> xr.Dataset:
    try:
        from helicoseir_study.chain import ChainParameters, kolodner_omegas
        from helicoseir_study.study import StudyOptions, located_bifurcations, run_study
    except ImportError as exc:
        raise ValueError(
            f"study helicoseir is not available: the continuation study cannot be "
            f"imported ({exc})"
        ) from None

    chain = ChainParameters.from_mapping(
        {k: v for k, v in values.items() if k in _CHAIN_NAMES}
    )
    branches = int(values.get("branches", 3))
    if branches < 0:
        raise ValueError(f"branches={branches}: must be >= 0")
    method = str(values.get("method", "direct"))
    omega_max = values.get("omega_max")
    omega_start = values.get("omega_start")
    if branches == 0:
        found = located_bifurcations(
            chain,
            omega_max if omega_max is not None else 5.0 * chain.omega_scale,
            method=method,
            omega_start=omega_start,
        )  # type: ignore[arg-type]
        kol = kolodner_omegas(chain, max(found.size, 3))
        ds = xr.Dataset(**_bifurcation_variables(np.asarray(found, dtype=float), kol))
        ds.attrs.update(status="completed", omega_scale=chain.omega_scale)
        return ds
    options = StudyOptions(
        modes=tuple(range(1, branches + 1)),
        method=method,  # type: ignore[arg-type]
        omega_max=omega_max,
        omega_start=omega_start,
        stability_3d=bool(values.get("stability_3d", True)),
    )
    ds = run_study(chain, options)
    found = np.atleast_1d(np.asarray(ds.attrs["bifurcation_omega"], dtype=float))
    kol = np.atleast_1d(np.asarray(ds.attrs["kolodner_omega"], dtype=float))
    # The sweep's own `status` and `message` are per grid point; the study's are per
    # branch.
    ds = ds.rename(
        {k: f"branch_{k}" for k in ("status", "message") if k in ds.variables}
    )
    return ds.merge(xr.Dataset(**_bifurcation_variables(found, kol)))


# --- fmu: an FMU run with fmpy (fmu.check.simulate_fmu_driven) -----------------------

_FMU_OPTIONS = (
    SweepParameter("fmu", "", "path of a built .fmu", "path"),
    SweepParameter(
        "stop_time", "s", "end of the run (default: DefaultExperiment)", "float"
    ),
    SweepParameter(
        "step", "s", "communication step (default: DefaultExperiment)", "float"
    ),
)


def _fmu_description(path: str) -> Any:
    import fmpy

    if not Path(path).is_file():
        raise ValueError(f"FMU {path!r} does not exist")
    return fmpy.read_model_description(path)


def _fmu_parameters(given: Mapping[str, Any]) -> tuple[SweepParameter, ...]:
    path = given.get("fmu")
    if path is None:
        raise ValueError("study fmu needs an FMU: --set fmu=PATH.fmu")
    md = _fmu_description(str(Path(str(path)).resolve()))
    own = tuple(
        SweepParameter(
            v.name,
            v.unit or (v.declaredType.unit if v.declaredType else "") or "1",
            v.description or v.name,
            "int" if v.type == "Integer" else "float",
            None if v.start is None else float(v.start),
        )
        for v in md.modelVariables
        if v.causality == "parameter" and v.type in ("Real", "Integer")
    )
    return _FMU_OPTIONS + own


def _run_fmu(values: Mapping[str, Any]) -> xr.Dataset:
    from fmu.check import simulate_fmu_driven

    path = str(values["fmu"])
    md = _fmu_description(path)
    exp = md.defaultExperiment
    t_end = values.get("stop_time") or (
        float(exp.stopTime) if exp and exp.stopTime else 1.0
    )
    h = values.get("step") or (
        float(exp.stepSize) if exp and exp.stepSize else t_end / 100
    )
    if not (t_end > 0 and h > 0):
        raise ValueError(f"stop_time={t_end!r} and step={h!r} must be > 0")
    times = np.arange(max(1, int(round(t_end / h))) + 1) * h
    start = {k: v for k, v in values.items() if k not in ("fmu", "stop_time", "step")}
    result, md = simulate_fmu_driven(path, times, parameters=start)
    outputs = [v for v in md.modelVariables if v.causality in ("output", "input")]
    data = {
        v.name: (
            "time",
            np.asarray(result[v.name], dtype=float),
            {
                "units": v.unit
                or (v.declaredType.unit if v.declaredType else "")
                or "1",
                "long_name": v.description or v.name,
            },
        )
        for v in outputs
        if v.name in result.dtype.names
    }
    final = float(result["time"][-1])
    ds = xr.Dataset(
        data,
        coords={
            "time": (
                "time",
                np.asarray(result["time"], dtype=float),
                {"units": "s", "long_name": "time"},
            )
        },
    )
    complete = math.isclose(final, times[-1], rel_tol=1e-9, abs_tol=1e-12)
    ds.attrs.update(
        fmu=path,
        model_name=md.modelName,
        guid=md.guid,
        status="completed" if complete else f"partial: stopped at t = {final} s",
    )
    return ds


#: The sweepable studies (STYLE.md: one explicit table, no self-registration).
STUDIES: dict[str, SweepStudy] = {
    "helicoseir": SweepStudy(
        "helicoseir",
        "rotating-chain continuation: branch points omega_n and branches",
        _helicoseir_parameters,
        _run_helicoseir,
    ),
    "simulate": SweepStudy(
        "simulate",
        "time integration of a scene (ancf simulate)",
        _simulate_parameters,
        _run_simulate,
        positional="scene",
    ),
    "fmu": SweepStudy(
        "fmu",
        "run of a built FMU with fmpy under the default driving input",
        _fmu_parameters,
        _run_fmu,
        positional="fmu",
    ),
}


def get_study(name: str) -> SweepStudy:
    """Return the study called ``name``; ValueError lists the known ones otherwise."""
    if name not in STUDIES:
        raise ValueError(f"unknown study {name!r} (known: {', '.join(STUDIES)})")
    return STUDIES[name]
