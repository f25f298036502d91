"""Work-precision of the time integrators: tip-position error against CPU time.

For ``pendulum``, ``stepped_beam`` and ``rotating_strip``, every integrator runs at
several step sizes (fixed-step methods) or tolerances (error-controlled methods) and
mesh sizes; ``compiled_alpha`` is the default integrator (the compiled engine's
generalized-alpha), and it alone also runs the finest meshes (``Case.fine_meshes``), where
the other methods would only spend their CPU budget.  The error is

    err = max_k |r_tip(t_k) - r_ref(t_k)| / max_k |r_ref(t_k)|

over a uniform output grid t_k, with r_ref from a converged reference: a finer mesh and a
tighter tolerance (CVODES, or generalized-alpha at a small step), stated per scene in
``full_cases`` and in the figure text.  The
error therefore includes the spatial discretization error of the coarser meshes, which
is the point: it shows where refining the time step stops paying.  CPU time is the run's
``cpu_time`` (``time.process_time`` around the time loop; building and compiling the
model are excluded and shared by all runs of one mesh).

Failed runs (blow-up of the explicit methods, Newton divergence, step-size collapse,
SUNDIALS failure) and runs stopped at the CPU budget are kept in the table with their
status and are drawn as markers on the top edge of the plots.

``stepped_beam`` has no dynamic parameters of its own: it is driven through the scene's
``base_motion`` keyword option by a prescribed vertical clamp oscillation
b_y(t) = 2 mm sin(2 pi 5 Hz t), starting straight and at rest under gravity (so it also
drops under its own weight).

Where Exudyn is installed (the optional ``bench`` extra), the pendulum also runs with
Exudyn's generalized-alpha on the same mesh and steps (``reports/_exudyn_peer.py``), drawn
beside ours; its element integrates bending with 3 Gauss points (ours 5), so only its
error against the converged reference is meaningful, not against our same-mesh one.

A reference that fails is recorded (the scene's caption says so) and the other scenes
still run: every row of ``runs.nc`` comes from this script's own runs.

Writes ``work_precision/runs.nc`` (every run), ``work_precision/reference_*.nc``,
``work_precision.csv`` and ``work_precision_<scene>.png``; figures and tables are made
from the ``.nc`` files.

Run: python reports/work_precision.py [--quick] [--out DIR]
"""

from __future__ import annotations

import csv
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
import xarray as xr
from _common import check, parse_args, plt, run_id, save_figure, write_sidecar

from ancf_core.results import write_netcdf
from ancf_core.scenes import get_scene
from ancf_core.solvers.engine.integrator import CompiledAlpha
from ancf_core.solvers.integrators import (
    ExplicitRungeKutta,
    GeneralizedAlpha,
    GeneratedGeneralizedAlpha,
    Sundials,
)
from ancf_core.solvers.simulate import simulate

#: Integrator families: name -> (builder, which setting it takes).  ``generated_alpha``
#: is the compiled generated step (fixed step only; Newton on the model's
#: ``tangent_function`` where it has one, else AD of the force graph).
METHODS: dict[str, tuple[Callable[[], Any], str]] = {
    "compiled_alpha": (lambda: CompiledAlpha(rho_inf=0.8), "dt"),
    "generalized_alpha": (lambda: GeneralizedAlpha(rho_inf=0.8), "dt"),
    "generalized_alpha_adaptive": (lambda: GeneralizedAlpha(rho_inf=0.8), "rtol"),
    "generated_alpha": (
        lambda: GeneratedGeneralizedAlpha(rho_inf=0.8, steps_per_call=10), "dt"),
    "rk4": (lambda: ExplicitRungeKutta(method="rk4"), "dt"),
    "dopri5": (lambda: ExplicitRungeKutta(method="dopri5"), "rtol"),
    "idas": (lambda: Sundials(method="idas"), "rtol"),
    "cvodes": (lambda: Sundials(method="cvodes"), "rtol"),
}

#: Exudyn's generalized-alpha on the pendulum (fixed step), where Exudyn is installed.
EXUDYN = "exudyn_generalized_alpha"

COLORS = {"compiled_alpha": "C9", "generalized_alpha": "C0", "generalized_alpha_adaptive": "C1",
          "generated_alpha": "C2", "rk4": "C3", "dopri5": "C4", "idas": "C5",
          "cvodes": "C6", EXUDYN: "k"}

#: The run table, relative to the output directory (the captions' data file).
RUNS = "work_precision/runs.nc"

#: Total-error targets of the captions ("what does accuracy X cost?").
TARGETS = (1e-2, 1e-3, 1e-4)

#: CPU budget of one run [s] (full, quick): a run is stopped there and drawn as a
#: failure mark, and the more expensive settings of its method and mesh are skipped.
#: 10 s (not 30 s) so that the full study finishes in about an hour of a loaded 2-core
#: machine: the runs it stops are the expensive corner of the charts, which the marks
#: show.
BUDGET = {"full": 10.0, "quick": 10.0}


def base_motion(t):
    """Prescribed clamp translation of the stepped beam: 2 mm at 5 Hz, vertical [m]."""
    return (0.0, 2e-3 * ca.sin(2 * np.pi * 5.0 * t))


@dataclass(frozen=True)
class Case:
    """One scene of the study: parameters, meshes, settings per method, reference."""

    scene: str
    params: dict[str, Any]
    mesh_key: str
    meshes: tuple[int, ...]
    t_end: float
    settings: dict[str, tuple[float, ...]]
    reference_mesh: int
    reference_rtol: float
    #: reference integrator: 'sundials' (CVODES, IDAS if CVODES fails) at
    #: ``reference_rtol``, or 'generalized_alpha' at the fixed step ``reference_dt``
    #: where BDF is impractical (stiff undamped axial modes force tiny BDF steps)
    reference_method: str = "sundials"
    reference_dt: float = 0.0
    options: dict[str, Any] = field(default_factory=dict)
    n_output: int = 50
    #: finer meshes run only by ``fine_methods`` (and Exudyn on the pendulum)
    fine_meshes: tuple[int, ...] = ()
    fine_methods: tuple[str, ...] = ("compiled_alpha",)


def full_cases() -> list[Case]:
    """Return the study of the full run (meshes refined toward 1e-4 total error)."""
    return [
        Case("pendulum", {}, "n_elements", (4, 8, 16, 32), 1.0,
             {"compiled_alpha": (4e-3, 2e-3, 1e-3, 5e-4, 2.5e-4, 1.25e-4, 6.25e-5),
              "generalized_alpha": (4e-3, 2e-3, 1e-3, 5e-4, 2.5e-4),
              "generalized_alpha_adaptive": (1e-3, 1e-4, 1e-5),
              "generated_alpha": (4e-3, 2e-3, 1e-3, 5e-4, 2.5e-4),
              "rk4": (1e-2, 4e-3, 2e-3, 1e-3),
              "dopri5": (1e-4, 1e-6, 1e-8),
              "idas": (1e-4, 1e-6, 1e-8),
              "cvodes": (1e-4, 1e-6, 1e-8)},
             # CVODES at rtol 1e-8 on 64 elements took over 2 min of CPU without
             # finishing on the loaded machine; generalized-alpha's time error at this
             # step is about 3e-6 (second order from 2.6e-4 at 2.5e-4 s on 256
             # elements, measured 2026-12-22); the mesh error falls about 8x per halving
             # from 32 elements on (h^3), so 128 elements reach 1e-4 against 256
             reference_mesh=256, reference_rtol=0.0, reference_method="generalized_alpha",
             reference_dt=2.5e-5, fine_meshes=(64, 128)),
        Case("stepped_beam", {"model": "ancf", "n_elements_stiff": 2}, "n_elements_thin",
             (3, 6, 12, 24), 0.4,
             {"compiled_alpha": (2e-3, 1e-3, 5e-4, 2.5e-4),
              "generalized_alpha": (2e-3, 1e-3, 5e-4),
              "generalized_alpha_adaptive": (1e-3, 1e-4),
              "generated_alpha": (2e-3, 1e-3, 5e-4, 2.5e-4),
              "rk4": (1e-5, 3.5e-6),
              # no dopri5: on the stiff steel beam its stability-limited steps run for
              # minutes past the CPU budget, which is checked only at output points
              # (the error-controlled explicit method yields no record in between)
              "idas": (1e-4, 1e-6),
              "cvodes": (1e-4, 1e-6)},
             reference_mesh=48, reference_rtol=0.0, reference_method="generalized_alpha",
             reference_dt=2.5e-5, options={"base_motion": base_motion}),
        Case("rotating_strip", {"t_end": 2.0}, "n_elements", (8, 16), 2.0,
             {"compiled_alpha": (4e-3, 2e-3, 1e-3, 5e-4),
              "generalized_alpha": (4e-3, 2e-3, 1e-3),
              "generalized_alpha_adaptive": (1e-3, 1e-4),
              "rk4": (2e-4, 1e-4, 5e-5),
              "idas": (1e-4, 1e-6),
              "cvodes": (1e-4,)},
             reference_mesh=24, reference_rtol=0.0, reference_method="generalized_alpha",
             reference_dt=2.5e-4),
    ]


def quick_cases() -> list[Case]:
    """Return the reduced study of ``--quick`` (CI): the pendulum only, short."""
    return [
        Case("pendulum", {}, "n_elements", (4, 8), 0.5,
             {"compiled_alpha": (4e-3, 1e-3),
              "generalized_alpha": (4e-3, 1e-3),
              "generalized_alpha_adaptive": (1e-4,),
              "rk4": (1e-2, 2e-3),
              "dopri5": (1e-6,),
              "idas": (1e-4, 1e-7),
              "cvodes": (1e-6,)},
             reference_mesh=16, reference_rtol=1e-9, n_output=25),
    ]


# ---------------------------------------------------------------------------- runner
def build(case: Case, n_mesh: int):
    """Build the scene model of ``case`` with ``n_mesh`` elements (compiled kernels)."""
    params = {**case.params, case.mesh_key: n_mesh}
    return get_scene(case.scene).make(params, **case.options)


def tip_names(sm) -> list[str]:
    """Return the tip-position output names (tip_x, tip_y[, tip_z])."""
    return [o.name for o in sm.output_table if o.name in ("tip_x", "tip_y", "tip_z")]


def failure_kind(status: str, message: str) -> str:
    """Classify a run: ok, blow-up, newton, step size, budget, failed."""
    if status == "completed":
        return "ok"
    if "CPU budget" in message:
        return "budget"
    m = message.lower()
    for key, kind in (("blew up", "blow-up"), ("newton", "newton"),
                      ("step size", "step size")):
        if key in m:
            return kind
    return "failed"


def run_once(sm, integrator, t_end: float, n_output: int, *, dt=None, rtol=None,
             budget: float = np.inf) -> dict[str, Any]:
    """Run one simulation; return tip history, CPU time, steps, status.

    A run is stopped (status 'interrupted', kind 'budget') once its CPU time exceeds
    ``budget`` seconds, checked at every output point.
    """
    grid = np.linspace(0.0, t_end, n_output + 1)
    cpu0 = time.process_time()

    def over_budget(_rec) -> bool:
        return time.process_time() - cpu0 > budget

    tr = simulate(sm.model, integrator, t_end, dt=dt, rtol=rtol, output_times=grid,
                  initial_state=sm.initial_state, callback=over_budget)
    names = tip_names(sm)
    tips = np.full((grid.size, len(names)), np.nan)
    for i in range(tr.t.size):
        out = sm.outputs(sm.model.expand(tr.q[i], float(tr.t[i])))
        tips[i] = [out[k] for k in names]
    message = tr.message
    if tr.status == "interrupted" and "callback" in message:
        message = f"stopped at the CPU budget of {budget:.0f} s at t = {tr.t[-1]:.4g} s"
    return {"tips": tips, "cpu_time": tr.stats.cpu_time, "steps": tr.stats.steps,
            "rejected_steps": tr.stats.rejected_steps,
            "newton_iterations": tr.stats.newton_iterations, "status": tr.status,
            "message": message, "kind": failure_kind(tr.status, message),
            "t_reached": float(tr.t[-1]) if tr.t.size else 0.0}


def relative_error(tips: np.ndarray, ref: np.ndarray) -> float:
    """Return max_k |tip_k - ref_k| / max_k |ref_k| (NaN when the run did not finish)."""
    if np.any(~np.isfinite(tips)):
        return float("nan")
    return float(np.max(np.linalg.norm(tips - ref, axis=1))
                 / np.max(np.linalg.norm(ref, axis=1)))


def reference(case: Case, out: Path, n_mesh: int | None = None) -> np.ndarray:
    """Return a reference tip history of ``case`` (computed once per run, kept as .nc).

    ``n_mesh`` None: the converged reference (``reference_mesh``); otherwise the
    time-converged run of that mesh (same tolerance), which isolates the time-integration
    error.  CVODES first; IDAS if CVODES fails (IDAS' consistent-initialization line
    search fails at chunk restarts at tight tolerances: IDA_LINESEARCH_FAIL, as on the
    64-element pendulum at rtol 1e-8).  CVODES' dense M^-1 is allowed at the reference's
    size (``cvodes_max_dof``).  The method used is the reference file's ``method``
    attribute (:func:`reference_used`).
    """
    n_ref = case.reference_mesh if n_mesh is None else n_mesh
    path = out / "work_precision" / f"reference_{case.scene}_{n_ref}.nc"
    key = (f"{case.scene} {case.params} {case.mesh_key}={n_ref} "
           f"{reference_label(case)} t_end={case.t_end:g} n={case.n_output}")
    if path.exists():  # computed earlier in this run (never reused from another run)
        with xr.open_dataset(path, engine="h5netcdf") as ds:
            if ds.attrs.get("key") == key and ds.attrs.get("run_id") == run_id():
                return ds.tip.values
    sm = build(case, n_ref)
    if case.reference_method == "generalized_alpha":
        # the compiled engine's generalized-alpha (tens of us a step), the Python one
        # where the engine does not take the model
        for method, make in (("compiled_alpha", lambda: CompiledAlpha(rho_inf=0.8)),
                             ("generalized_alpha", lambda: GeneralizedAlpha(rho_inf=0.8))):
            try:
                r = run_once(sm, make(), case.t_end, case.n_output, dt=case.reference_dt)
            except (ValueError, NotImplementedError, RuntimeError) as exc:
                print(f"reference of {case.scene} by {method}: {exc}", flush=True)
                r = {"kind": "failed", "message": str(exc)}
            if r["kind"] == "ok":
                break
    else:
        for method in ("cvodes", "idas"):
            # the reference's CVODES forms its dense M^-1 at any size (once per run)
            integ = Sundials(method=method, cvodes_max_dof=max(200, sm.model.n_dof))
            r = run_once(sm, integ, case.t_end, case.n_output, rtol=case.reference_rtol)
            if r["kind"] == "ok":
                break
    if r["kind"] != "ok":
        raise RuntimeError(f"reference of {case.scene} failed: {r['message']}")
    grid = np.linspace(0.0, case.t_end, case.n_output + 1)
    ds = xr.Dataset(
        {"tip": xr.Variable(("time", "component"), r["tips"],
                            {"units": "m", "long_name": "reference tip position"})},
        coords={"time": xr.Variable("time", grid, {"units": "s", "long_name": "time"}),
                "component": xr.Variable("component", tip_names(sm),
                                         {"units": "1", "long_name": "tip output"})},
        attrs={"key": key, "run_id": run_id(), "scene": case.scene,
               "cpu_time": r["cpu_time"],
               "steps": r["steps"], "n_mesh": n_ref, "method": method,
               "settings": reference_label(case)})
    write_netcdf(ds, path)
    return r["tips"]


def reference_used(case: Case, out: Path) -> str:
    """Return the integrator that made the converged reference of ``case`` (its file's
    ``method`` attribute), or '' when there is none."""
    path = out / "work_precision" / f"reference_{case.scene}_{case.reference_mesh}.nc"
    if not path.exists():
        return ""
    with xr.open_dataset(path, engine="h5netcdf") as ds:
        return str(ds.attrs.get("method", ""))


def reference_label(case: Case) -> str:
    """Return how the reference of ``case`` is computed, for keys and captions."""
    if case.reference_method == "generalized_alpha":
        return f"generalized-alpha (rho_inf 0.8) dt {case.reference_dt:g} s"
    return f"CVODES rtol {case.reference_rtol:g} (IDAS if CVODES fails)"


def run_case(case: Case, out: Path, budget: float) -> list[dict[str, Any]]:
    """Run every (mesh, method, setting) of ``case``; return one row per run.

    Within a method, settings run from cheap to expensive; after a run hits the budget
    the more expensive settings of that method and mesh are skipped (recorded as such).
    """
    try:
        ref = reference(case, out)
    except RuntimeError as exc:  # recorded: the caption says the scene has no result
        print(f"{case.scene}: {exc}", flush=True)
        return [{"scene": case.scene, "n_elements": case.reference_mesh, "n_dof": 0,
                 "method": "reference", "setting": "", "value": np.nan, "error": np.nan,
                 "error_time": np.nan, "cpu_time": np.nan, "steps": 0,
                 "status": "failed", "kind": "reference failed", "message": str(exc)}]
    rows = []
    for n_mesh in (*case.meshes, *case.fine_meshes):
        try:
            ref_time = reference(case, out, n_mesh)
        except RuntimeError as exc:  # e.g. the reference's own Newton failed
            print(f"{case.scene} n={n_mesh}: no same-mesh reference ({exc})", flush=True)
            ref_time = None
        sm = build(case, n_mesh)
        for method, settings in case.settings.items():
            if n_mesh in case.fine_meshes and method not in case.fine_methods:
                continue
            make, kind = METHODS[method]
            order = sorted(settings, reverse=True)
            skip = False
            for value in order:
                row = {"scene": case.scene, "n_elements": n_mesh, "n_dof": sm.model.n_dof,
                       "method": method, "setting": kind, "value": value}
                if skip:
                    rows.append({**row, "error": np.nan, "error_time": np.nan,
                                 "cpu_time": np.nan, "steps": 0,
                                 "status": "skipped", "kind": "skipped",
                                 "message": "skipped: a cheaper setting hit the budget"})
                    continue
                r = run_once(sm, make(), case.t_end, case.n_output,
                             budget=budget, **{kind: value})
                done = r["kind"] == "ok"
                err = relative_error(r["tips"], ref) if done else np.nan
                err_t = (relative_error(r["tips"], ref_time)
                         if done and ref_time is not None else np.nan)
                rows.append({**row, "error": err, "error_time": err_t,
                             "cpu_time": r["cpu_time"],
                             "steps": r["steps"], "status": r["status"],
                             "kind": r["kind"], "message": r["message"]})
                print(f"{case.scene:15s} n={n_mesh:3d} {method:27s} {kind}={value:8.2g} "
                      f"err={err:9.3g} (time {err_t:9.3g}) cpu={r['cpu_time']:7.2f} s {r['kind']}", flush=True)
                skip = r["kind"] == "budget"
        rows += exudyn_rows(case, n_mesh, ref)
    return rows


def exudyn_rows(case: Case, n_mesh: int, ref: np.ndarray) -> list[dict[str, Any]]:
    """Run Exudyn's generalized-alpha on the pendulum at our generalized-alpha steps (if
    installed)."""
    if case.scene != "pendulum" or case.params:
        return []
    try:
        import _exudyn_peer as peer
    except ImportError:  # Exudyn is the optional bench extra
        return []
    rows = []
    steps = {*case.settings.get("generalized_alpha", ()),
             *case.settings.get("compiled_alpha", ())}
    for h in sorted(steps, reverse=True):
        row = {"scene": case.scene, "n_elements": n_mesh, "method": EXUDYN,
               "setting": "dt", "value": h, "error_time": np.nan}
        try:
            r = peer.run_pendulum(n_mesh, h, case.t_end, rho_inf=0.8,
                                  output_interval=case.t_end / case.n_output)
        except (RuntimeError, ValueError) as exc:  # a failed Exudyn step raises
            rows.append({**row, "n_dof": 0, "error": np.nan, "cpu_time": np.nan,
                         "steps": 0, "status": "failed", "kind": "failed",
                         "message": str(exc).splitlines()[0] if str(exc) else "failed"})
            continue
        tips = np.asarray(r["tip"])
        err = relative_error(tips, ref) if tips.shape == ref.shape else np.nan
        rows.append({**row, "n_dof": r["n_dof"], "error": err, "cpu_time": r["cpu_time"],
                     "steps": r["steps"], "status": "completed", "kind": "ok",
                     "message": f"exudyn {r['exudyn_version']}"})
        print(f"{case.scene:15s} n={n_mesh:3d} {EXUDYN:27s} dt={h:8.2g} err={err:9.3g} "
              f"cpu={r['cpu_time']:7.2f} s", flush=True)
    return rows


# ---------------------------------------------------------------------------- output
def rows_dataset(rows: list[dict[str, Any]], cases: list[Case],
                 budget: float) -> xr.Dataset:
    """Return the run table as a Dataset on dim ``run``."""
    def col(k):
        return np.array([r[k] for r in rows])

    units = {"n_elements": "1", "n_dof": "1", "value": "1", "error": "1",
             "error_time": "1", "cpu_time": "s", "steps": "1"}
    data = {k: xr.Variable("run", col(k), {"units": units.get(k, "1"), "long_name": k})
            for k in ("n_elements", "n_dof", "value", "error", "error_time", "cpu_time",
                      "steps")}
    for k in ("scene", "method", "setting", "status", "kind", "message"):
        data[k] = xr.Variable("run", col(k).astype(str), {"units": "1", "long_name": k})
    refs = "; ".join(f"{c.scene}: {c.mesh_key}={c.reference_mesh}, "
                     f"{reference_label(c)}, t_end {c.t_end:g} s" for c in cases)
    return xr.Dataset(data, attrs={"references": refs,
                                   "error": "max_k |r_tip - r_ref| / max_k |r_ref|",
                                   "cpu_budget": budget, "cpu_budget_units": "s"})


def write_csv(ds: xr.Dataset, path: Path) -> None:
    keys = ["scene", "n_elements", "n_dof", "method", "setting", "value", "error",
            "error_time", "cpu_time", "steps", "status", "kind", "message"]
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(keys)
        for i in range(ds.sizes["run"]):
            vals = [ds[k].values[i] for k in keys]
            w.writerow([f"{v:.4g}" if isinstance(v, float | np.floating) else v
                        for v in vals])


def plot_scene(ds: xr.Dataset, scene: str, path: Path) -> None:
    """Two panels: error against the converged reference, and against the same mesh."""
    sel = ds.isel(run=np.flatnonzero(ds.scene.values == scene))
    meshes = sorted({int(n) for n in sel.n_elements.values})
    markers = ["o", "s", "^", "D", "v", "P", "*"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.4), sharex=True)
    ok = sel.kind.values == "ok"
    for ax, var, label in ((axes[0], "error", "against the converged reference"),
                           (axes[1], "error_time", "against the same mesh (time only)")):
        written: set[tuple[str, str]] = set()
        vals = sel[var].values
        top = np.nanmax(vals[ok]) * 3 if ok.any() and np.isfinite(vals[ok]).any() else 1.0
        cpu = sel.cpu_time.values
        x_right = float(np.nanmax(cpu)) if np.isfinite(cpu).any() else 1.0
        for method in [*METHODS, EXUDYN]:
            for j, n in enumerate(meshes):
                m = (sel.method.values == method) & (sel.n_elements.values == n)
                if not m.any():
                    continue
                good = m & ok
                idx = np.argsort(sel.cpu_time.values[good])
                ax.loglog(sel.cpu_time.values[good][idx], vals[good][idx],
                          marker=markers[j % len(markers)], color=COLORS[method], ms=4,
                          lw=1)
                bad = m & ~ok & (sel.kind.values != "skipped")
                # one row of failure marks per method above the dotted line, the kind
                # written once per method and kind: legible where several fail
                y = top * 1.6 ** (1 + list(COLORS).index(method))
                for t, k in zip(sel.cpu_time.values[bad], sel.kind.values[bad],
                                strict=True):
                    x = t if np.isfinite(t) and t > 0 else 1e-3
                    ax.plot(x, y, marker="x", color=COLORS[method], ms=6, mew=1.5)
                    if (method, k) not in written:
                        written.add((method, k))
                        # near the right edge the label goes to the left of its mark
                        left = x > 0.2 * x_right
                        ax.annotate(f"{method}: {k}", (x, y), fontsize=6,
                                    color=COLORS[method], xytext=(-5 if left else 4, -2),
                                    ha="right" if left else "left",
                                    textcoords="offset points")
        ax.axhline(top, color="k", lw=0.5, ls=":")
        ax.set_xlabel("CPU time [s]")
        ax.set_ylabel("relative tip-position error [1]")
        ax.set_title(f"{scene}: {label}", fontsize=8)
    # beside the panels, not over the mesh floors in the lower left: colour = method,
    # marker = mesh
    from matplotlib.lines import Line2D
    drawn = [m for m in [*METHODS, EXUDYN] if (sel.method.values == m).any()]
    handles = [Line2D([], [], color=COLORS[m], lw=1.5, label=m) for m in drawn]
    handles += [Line2D([], [], color="k", lw=0, marker=markers[j % len(markers)], ms=4,
                       label=f"{n} elements") for j, n in enumerate(meshes)]
    axes[1].legend(handles=handles, fontsize=6, loc="upper left",
                   bbox_to_anchor=(1.02, 1.0))
    fig.suptitle("x above the dotted line: failed run (one row per method, kind "
                 "annotated)", fontsize=8)
    save_figure(fig, path)


def winners(ds: xr.Dataset, scene: str, target: float, var: str = "error",
            checks: list | None = None) -> str:
    """Return 'method (n el, setting): cpu' of the cheapest run reaching ``target``;
    append the sidecar check of its CPU time to ``checks``."""
    where = {"scene": scene, "kind": "ok"}
    sel = ds.isel(run=np.flatnonzero((ds.scene.values == scene)
                                     & (ds.kind.values == "ok")))
    good = sel[var].values <= target
    if not good.any():
        return f"no run reached {target:g}"
    i = int(np.flatnonzero(good)[np.argmin(sel.cpu_time.values[good])])
    cpu = f"{sel.cpu_time.values[i]:.3g}"
    if checks is not None:
        checks.append(check(RUNS, "cpu_time", float(sel.cpu_time.values[i]), text=cpu,
                            reduce="at", where=where, index=i))
    return (f"{sel.method.values[i]} ({int(sel.n_elements.values[i])} el, "
            f"{sel.setting.values[i]} = {sel.value.values[i]:g}): {cpu} s CPU")


def main() -> None:
    args = parse_args(__doc__.splitlines()[0])
    cases = quick_cases() if args.quick else full_cases()
    budget = BUDGET["quick" if args.quick else "full"]
    rows: list[dict[str, Any]] = []
    for i, case in enumerate(cases):
        rows += run_case(case, args.out, budget)
        # after every scene, so that a later failure keeps what was computed
        ds = rows_dataset(rows, cases[: i + 1], budget)
        write_netcdf(ds, args.out / "work_precision" / "runs.nc")
    with xr.open_dataset(args.out / "work_precision" / "runs.nc", engine="h5netcdf") as d:
        ds = d.load()
    write_csv(ds, args.out / "work_precision.csv")
    entries = []
    for case in cases:
        name = f"work_precision_{case.scene}.png"
        plot_scene(ds, case.scene, args.out / name)
        checks: list[dict] = [check(RUNS, "attrs.cpu_budget", budget, text=f"{budget:g}")]
        best = "; ".join(f"total error {t:g}: {winners(ds, case.scene, t, checks=checks)}"
                         for t in TARGETS)
        best += "; " + "; ".join(
            f"time-integration error {t:g}: "
            f"{winners(ds, case.scene, t, 'error_time', checks)}" for t in (1e-3, 1e-5))
        sel = ds.isel(run=np.flatnonzero(ds.scene.values == case.scene))
        failed_ref = [str(m) for m, k in zip(sel.message.values, sel.kind.values,
                                             strict=True) if k == "reference failed"]
        ok = (sel.kind.values == "ok") & np.isfinite(sel.error.values)
        lowest = ""
        if ok.any():
            low = float(np.min(sel.error.values[ok]))
            lowest = f" Lowest total error reached: {low:.2g}."
            checks.append(check(RUNS, "error", low, text=f"{low:.2g}", reduce="min",
                                where={"scene": case.scene, "kind": "ok"}))
        exu = (" Black: Exudyn's generalized-alpha on the same meshes and steps (its "
               "element integrates bending with 3 Gauss points, ours 5; total error "
               "only)." if (sel.method.values == EXUDYN).any() else "")
        note = (f" The reference failed ({failed_ref[0]}): no runs." if failed_ref
                else "")
        entries.append({
            "file": name,
            "title": f"Work-precision: {case.scene}",
            "paragraph": (
                f"Relative tip-position error max_k|r - r_ref| / max_k|r_ref| over "
                f"{case.n_output} output intervals of {case.t_end:g} s against CPU time, "
                f"per integrator and mesh ({case.mesh_key}); reference: "
                f"{case.mesh_key} = {case.reference_mesh}, {reference_label(case)}"
                + (f" (made by {used})" if (used := reference_used(case, args.out)) else "")
                + "; "
                f"right: against the same mesh with the same reference integrator (time-integration error only). Crosses above the dotted line are failed runs "
                f"(blow-up, Newton divergence, step-size collapse, the CPU budget of "
                f"{budget:g} s per run). "
                f"Cheapest run {best}.{lowest}{exu}{note} Table: work_precision.csv"
                + (" (quick: reduced set)." if args.quick else ".")),
            "checks": checks,
        })
    write_sidecar(args.out, "work_precision", entries, order=40)


if __name__ == "__main__":
    main()
