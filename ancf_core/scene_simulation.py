"""Time integration of a scene: the public function behind ``ancf simulate``.

Builds the scene, picks the integrator by name, runs ``solvers.simulate`` and turns the
trajectory into an xarray Dataset: time series of the outputs of interest, node positions
``(time, node, component)``, energies, statistics and status in attrs.  A run that fails or
is interrupted returns (and, with a checkpoint path, writes) what it computed, with the
status saying so.  The step loop on a Model (any integrator) is
``ancf_core.solvers.simulate``; static and modal analyses of a scene are
``ancf_core.scene_analysis``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from ancf_core.limits import DEFAULT_LIMITS, SizeLimits, check_elements
from ancf_core.results import base_attrs, node_coords, write_netcdf
from ancf_core.scenes import get_scene
from ancf_core.solvers.integrators import (
    ExplicitRungeKutta,
    GeneralizedAlpha,
    GeneratedGeneralizedAlpha,
    Sundials,
)
from ancf_core.solvers.engine.integrator import CompiledAlpha
from ancf_core.solvers.simulate import StepRecord, check_run_size, simulate

#: Integrator names accepted by ``ancf simulate --integrator`` and their builders.
INTEGRATORS: dict[str, Callable[..., Any]] = {
    # the default of every scene: the compiled engine (modified Newton with a kept
    # banded factorization, fixed or error-controlled steps; see ancf_core.solvers.engine)
    "compiled_alpha": lambda rho_inf=0.8: CompiledAlpha(rho_inf=rho_inf),
    "generalized_alpha": lambda rho_inf=0.8: GeneralizedAlpha(rho_inf=rho_inf),
    "rk4": lambda **_: ExplicitRungeKutta(method="rk4"),
    "dopri5": lambda **_: ExplicitRungeKutta(method="dopri5"),
    "idas": lambda **_: Sundials(method="idas"),
    "cvodes": lambda **_: Sundials(method="cvodes"),
    # compiled generated step (fixed step only; 10 steps per C call; Newton on the
    # model's tangent_function): measured on the 8-element pendulum, 1000 steps, 0.23 s
    # CPU against 0.53 s with AD of the force graph and 2.1 s for the Python Newton
    "generated_alpha": lambda rho_inf=0.8: GeneratedGeneralizedAlpha(rho_inf=rho_inf,
                                                                     steps_per_call=10),
}


def make_integrator(name: str, rho_inf: float = 0.8):
    """Return the integrator called ``name`` (see ``INTEGRATORS``)."""
    if name not in INTEGRATORS:
        raise ValueError(f"unknown integrator {name!r} (known: {', '.join(INTEGRATORS)})")
    if not (np.isfinite(rho_inf) and 0 <= rho_inf <= 1):
        raise ValueError(f"rho_inf={rho_inf!r} must lie in [0, 1]")
    return INTEGRATORS[name](rho_inf=rho_inf)


def trajectory_dataset(sm, scene: str, traj, extra_attrs: Mapping[str, Any] | None = None,
                       coordinates: bool = False) -> xr.Dataset:
    """Return the Dataset of a (possibly partial) trajectory of scene model ``sm``;
    with ``coordinates`` also the full coordinate vector q at every record (variable
    ``coordinates``: shapes between the nodes through the element's shape functions)."""
    model = sm.model
    nt = traj.t.size
    dim = model.element.dim
    # node_positions may include nodes beyond the mesh (the hybrid's modal segment)
    n_nodes = model.node_positions(model.expand(traj.q[0], float(traj.t[0]))).shape[0] \
        if nt else model.mesh.n_nodes
    pos = np.zeros((nt, n_nodes, dim))
    outs = {o.name: np.zeros(nt) for o in (*sm.output_table, *sm.dynamic_output_table)}
    energy = {k: np.zeros(nt) for k in ("kinetic", "strain", "potential")}
    q_full = []
    for i in range(nt):
        q, v, t = traj.q[i], traj.v[i], float(traj.t[i])
        qf = model.expand(q, t)
        pos[i] = model.node_positions(qf)
        if coordinates:
            q_full.append(qf)
        for k, val in sm.outputs(qf).items():
            outs[k][i] = val
        if sm.dynamic_outputs is not None:
            for k, val in sm.dynamic_outputs(q, v, traj.a[i], t).items():
                outs[k][i] = val
        for k, val in model.energies(q, v, t).items():
            energy[k][i] = val
    coords = node_coords(n_nodes, dim)
    coords["time"] = xr.Variable("time", traj.t, {"units": "s", "long_name": "time"})
    data = {
        o.name: xr.Variable("time", outs[o.name], {"units": o.unit, "long_name": o.long_name})
        for o in (*sm.output_table, *sm.dynamic_output_table)
    }
    data["position"] = xr.Variable(("time", "node", "component"), pos,
                                   {"units": "m", "long_name": "nodal position"})
    if coordinates and nt:
        data["coordinates"] = xr.Variable(
            ("time", "coordinate"), np.array(q_full),
            {"units": "m, 1 or rad (positions, slopes, angles of the element's nodes)",
             "long_name": "full nodal coordinates q (the element's node layout)"})
    for k, val in energy.items():
        data[f"{k}_energy"] = xr.Variable("time", val, {"units": "J",
                                                        "long_name": f"{k} energy"})
    data["total_energy"] = xr.Variable(
        "time", energy["kinetic"] + energy["strain"] + energy["potential"],
        {"units": "J", "long_name": "kinetic + strain + potential energy"})
    stats = {**traj.attrs(), **sm.info, **(extra_attrs or {})}
    stats = {k: v for k, v in stats.items() if v is not None}
    attrs = base_attrs("simulate", scene, sm.params, stats)
    attrs["status"] = traj.status
    return xr.Dataset(data, coords=coords, attrs=attrs)


def simulate_scene(
    scene: str,
    params: Mapping[str, Any] | None = None,
    *,
    integrator: str | None = None,
    rho_inf: float = 0.8,
    dt: float | None = None,
    rtol: float | None = None,
    t_end: float | None = None,
    n_output: int | None = None,
    progress: Callable[[float, float], None] | None = None,
    checkpoint: str | Path | None = None,
    checkpoint_interval: float = 30.0,
    compiled: bool = True,
    limits: SizeLimits = DEFAULT_LIMITS,
    keep_coordinates: bool = False,
) -> xr.Dataset:
    """Time-integrate ``scene`` and return its Dataset.

    Parameters
    ----------
    scene : str -- scene name (``ancf scenes``)
    params : mapping -- scene parameters (SI)
    integrator : str -- one of ``INTEGRATORS`` (default: the scene's)
    rho_inf : float -- spectral radius of generalized-alpha [1]
    dt : float -- fixed step [s] (without rtol), or initial step with rtol
    rtol : float -- relative tolerance: error-controlled steps
    t_end : float -- simulated time [s] (default: the scene's)
    n_output : int -- record this many uniform intervals (default: every step for
        fixed steps, 200 intervals with error control)
    progress : callable (t, t_end) -> None
    checkpoint : path -- write the partial Dataset there every ``checkpoint_interval``
        seconds of wall time, so a killed run keeps what it computed
    limits : SizeLimits -- refuse more elements, fixed steps or recorded memory, before
        any work (``ancf simulate --allow-large`` lifts them)
    keep_coordinates : bool -- also record the full coordinates q (``coordinates``)
    """
    spec = get_scene(scene)
    if "simulate" not in spec.analyses:
        raise ValueError(f"scene {scene!r} cannot be simulated (supports: "
                         f"{', '.join(spec.analyses)})")
    check_elements(spec.resolve(params), limits)
    sm = spec.make(params, compiled=compiled)
    name = integrator or sm.integrator
    integ = make_integrator(name, rho_inf)
    t_end = sm.t_end if t_end is None else float(t_end)
    if t_end is None or not (np.isfinite(t_end) and t_end > 0):
        raise ValueError(f"t_end={t_end!r} must be a positive number of seconds")
    for label, val in (("dt", dt), ("rtol", rtol)):
        if val is not None and not (np.isfinite(val) and val > 0):
            raise ValueError(f"{label}={val!r} must be positive")
    if dt is None and rtol is None:
        if sm.rtol is not None and getattr(integ, "supports_adaptive", True):
            rtol = sm.rtol  # the scene asks for error control by default
        else:
            dt = sm.dt
    if getattr(integ, "supports_fixed_step", True) is False and rtol is None:
        rtol = 1e-6
    output_times = None
    if n_output is not None:
        if n_output < 1:
            raise ValueError(f"n_output={n_output!r} must be >= 1")
        check_run_size(sm.model.n_dof, t_end, dt=dt, rtol=rtol, n_records=n_output + 1,
                       limits=limits)
        output_times = np.linspace(0.0, t_end, n_output + 1)
    elif rtol is not None:
        output_times = np.linspace(0.0, t_end, 201)
    records: list[StepRecord] = []
    last_write = [time.perf_counter()]

    def callback(rec: StepRecord) -> None:
        records.append(rec)
        if checkpoint is not None and time.perf_counter() - last_write[0] > checkpoint_interval:
            partial = _records_trajectory(records, integ)
            ds = trajectory_dataset(sm, scene, partial, {"checkpoint": 1})
            ds.attrs["status"] = "running"
            write_netcdf(ds, checkpoint)
            last_write[0] = time.perf_counter()

    traj = simulate(sm.model, integ, t_end, dt=dt, rtol=rtol, output_times=output_times,
                    initial_state=sm.initial_state, callback=callback, progress=progress,
                    limits=limits)
    return trajectory_dataset(sm, scene, traj,
                              {"t_end": t_end, "dt": dt, "rtol": rtol, "rho_inf": rho_inf
                               if name in ("compiled_alpha", "generalized_alpha",
                                           "generated_alpha")
                               else None}, coordinates=keep_coordinates)


def _records_trajectory(records, integ):
    """Return a Trajectory-like object of records so far (for checkpoints)."""
    from ancf_core.solvers.simulate import RunStats, Trajectory

    stats = RunStats(**asdict(records[-1].counters), wall_time=float("nan"),
                     cpu_time=float("nan"))
    return Trajectory(np.array([r.t for r in records]), np.array([r.q for r in records]),
                      np.array([r.v for r in records]), np.array([r.a for r in records]),
                      stats, "interrupted", "checkpoint: run still in progress",
                      integ.describe())
