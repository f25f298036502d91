"""Benchmark: time-integration cost at a given accuracy, and cost per step against mesh size.

``generated_alpha`` is the compiled generated generalized-alpha step (10 steps per C
call) with Newton on ``Model.tangent_function``; ``generated_alpha_ad`` the same with AD
of the force graph instead.

The generated step is left out on ``rotating_strip``: compiling its step Function (112
DOF, thin 3D beams) takes several minutes (393 s measured with AD of the force graph),
more than this benchmark's budget; see the pendulum for its per-step gain.

1. ``rotating_strip`` with 16 elements: CPU time / simulated time of the cheapest
   setting of each integrator that reaches 1e-3 relative accuracy of the tip position
   (the paper: about 450 on a 1.7 GHz Pentium 4; target < 0.05).  Accuracy against the
   same 16-element mesh integrated by generalized-alpha at dt = 2.5e-4 s (the
   time-integration error; the mesh error is the adequacy study's business), over the
   2 s spin-up to 5 rpm.
2. ``pendulum`` with 16 elements, 1 s: CPU time of the cheapest setting of each
   integrator reaching 1e-4 relative tip accuracy (reference: the same mesh, CVODES
   rtol 1e-8).
3. Cost per step against the number of elements (8..256) on the planar cantilever
   (small free vibration from its first mode): generalized-alpha (sparse LU of the
   banded iteration matrix) and RK4 (sparse M solve), with the log-log slope.

The error is max_k |r_tip(t_k) - r_ref(t_k)| / max_k |r_ref(t_k)| on 50 output
intervals.  Settings of one integrator run from cheap to expensive and stop at the first
that reaches the target.  All numbers come from this one run, so ratios between
integrators are meaningful on a shared machine; absolute CPU times are not.
Writes ``bench_simulate.csv``, ``bench_simulate.md``, ``bench_simulate_scaling.png``.

``--strip`` runs only a focused section on ``rotating_strip`` (about 15 min, more when
the generated step is not compiled yet) and replaces it in ``bench_simulate.md``:

4. The generated step (``generated_alpha``, compiled, 10 steps per call; full Newton,
   and modified Newton with one iteration matrix per step) on the 16 elements at
   dt = 2e-3 s, the Python generalized-alpha's cheapest setting at 1e-3:
   CPU / simulated of a run with the compiled library already cached, the compile wall
   time (first run's wall time minus the second's), errors against both references.
5. Mesh: the Python generalized-alpha at dt = 2e-3 s (1e-3 s where Newton fails) with
   2..16 elements against the 24-element reference (mesh plus time error): the fewest
   elements within 1e-3.

Writes ``bench_simulate_strip.csv``.

Run: python reports/bench_simulate.py [--quick] [--out DIR] [--strip]
"""

from __future__ import annotations

import csv
import io
import dataclasses

import numpy as np
from _common import parse_args, plt, provenance_line, save_figure, write_sidecar
from work_precision import METHODS, Case, build, reference, relative_error, run_once

from ancf_core.atomic import write_text
from ancf_core.scenes import get_scene
from ancf_core.solvers.engine.integrator import CompiledAlpha
from ancf_core.solvers.integrators import ExplicitRungeKutta, GeneralizedAlpha
from ancf_core.solvers.simulate import simulate

STRIP = Case("rotating_strip", {"t_end": 2.0}, "n_elements", (16,), 2.0, {},
             reference_mesh=24, reference_rtol=0.0, reference_method="generalized_alpha",
             reference_dt=2.5e-4)
PENDULUM = Case("pendulum", {}, "n_elements", (16,), 1.0, {}, reference_mesh=32,
                reference_rtol=1e-8)

STRIP_SETTINGS = {
    "generalized_alpha": (1e-2, 5e-3, 2e-3, 1e-3),
    "generalized_alpha_adaptive": (1e-3, 1e-4),
    "rk4": (1e-4,),
    "cvodes": (1e-3,),
}
PENDULUM_SETTINGS = {
    "generalized_alpha": (1e-3, 5e-4, 2.5e-4, 1.25e-4),
    "generalized_alpha_adaptive": (1e-5, 1e-6, 1e-7),
    "generated_alpha": (5e-4, 2.5e-4, 1.25e-4, 6.25e-5),
    "generated_alpha_ad": (5e-4, 2.5e-4, 1.25e-4, 6.25e-5),
    "rk4": (4e-3, 2e-3, 1e-3),
    "dopri5": (1e-5, 1e-6, 1e-7),
    "idas": (1e-5, 1e-6),
    "cvodes": (1e-5, 1e-6, 1e-7),
}


class WithoutTangent:
    """A system that hides ``tangent_function``: the generated step then uses AD of the
    force graph (the comparison the symbolic tangent is for)."""

    def __init__(self, system) -> None:
        self._system = system

    def __getattr__(self, name):
        if name == "tangent_function":
            raise AttributeError(name)
        return getattr(self._system, name)


def cheapest(case: Case, n_mesh: int, settings, target: float, out, budget: float):
    """Return one row per integrator: the first (cheapest) setting reaching ``target``.

    ``generated_alpha_ad`` is the generated step without the model's tangent_function.
    """
    ref = reference(case, out, n_mesh)
    sm0 = build(case, n_mesh)
    rows = []
    for method, values in settings.items():
        sm = sm0
        if method == "generated_alpha_ad":
            sm = dataclasses.replace(sm0, model=WithoutTangent(sm0.model))
        make, kind = METHODS[method.removesuffix("_ad")]
        row = {"scene": case.scene, "n_elements": n_mesh, "method": method,
               "setting": kind, "value": np.nan, "error": np.nan, "cpu_time": np.nan,
               "cpu_per_simulated": np.nan, "status": "not reached"}
        for value in sorted(values, reverse=True):
            r = run_once(sm, make(), case.t_end, case.n_output, budget=budget,
                         **{kind: value})
            err = relative_error(r["tips"], ref) if r["kind"] == "ok" else np.nan
            print(f"{case.scene} {method} {kind}={value:g}: err={err:.3g} "
                  f"cpu={r['cpu_time']:.3g} s {r['kind']}", flush=True)
            row.update(value=value, error=err, cpu_time=r["cpu_time"],
                       cpu_per_simulated=r["cpu_time"] / case.t_end,
                       status="reached" if err <= target else r["kind"])
            if err <= target or r["kind"] == "budget":
                break
        rows.append(row)
    return rows


def cost_per_step(sizes, n_steps: int) -> list[dict]:
    """Return CPU time per step of generalized-alpha and RK4 on the cantilever."""
    spec = get_scene("cantilever")
    rows = []
    for n in sizes:
        sm = spec.make({"n_elements": n, "initial_mode": 1, "initial_amplitude": 1e-3})
        row = {"n_elements": n, "n_dof": sm.model.n_dof}
        for name, integ, dt in (("generalized_alpha", GeneralizedAlpha(rho_inf=0.8), 1e-3),
                                ("rk4", ExplicitRungeKutta(method="rk4"), 1e-7)):
            tr = simulate(sm.model, integ, n_steps * dt, dt=dt,
                          initial_state=sm.initial_state)
            row[f"{name}_us_per_step"] = 1e6 * tr.stats.cpu_time / max(tr.stats.steps, 1)
            row[f"{name}_status"] = tr.status
        print(f"n={n}: GA {row['generalized_alpha_us_per_step']:.0f} us/step, "
              f"RK4 {row['rk4_us_per_step']:.0f} us/step", flush=True)
        rows.append(row)
    return rows


def slope(x, y) -> float:
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


def _median(xs):
    return float(np.median(np.asarray(xs, dtype=float)))


def _ancf_pendulum_model(n_elements: int):
    """The pendulum scene's model with Exudyn's quadrature (bending 3 Gauss points, as
    ANCFCable2D; tests/test_exudyn_peer.py shows the two are then the same discrete
    model); returns the model and the tip's (x, y) coordinate indices."""
    from ancf_core.elements.beam2d import Beam2D
    from ancf_core.model.constraints import NodeConstraint
    from ancf_core.model.mesh import Segment, line_mesh
    from ancf_core.model.model import Model

    p = get_scene("pendulum").make({"n_elements": n_elements}).params
    element = Beam2D(curvature="gerstmayr", n_gauss_bending=3)
    mesh = line_mesh(element, [Segment(p["length"], n_elements,
                                       {"EA": p["E"] * p["area"],
                                        "EI": p["E"] * p["inertia"]},
                                       p["density"] * p["area"])])
    model = Model(mesh, [NodeConstraint(0, "pinned")], gravity=(0.0, -p["gravity"]))
    full = mesh.node_dofs(n_elements)[:2]
    free = np.flatnonzero(np.isin(model.elim.free, full))
    return model, free


def _ancf_run(model, tip_idx, integrator, h, t_end, grid):
    traj = simulate(model, integrator, t_end, dt=h, output_times=grid)
    if traj.status != "completed":
        raise RuntimeError(f"ancf run failed: {traj.message}")
    return traj.stats, traj.q[:, tip_idx]


def exudyn_comparison(meshes, steps, t_end, repeats, out_rows):
    """Pendulum, ancf's default integrator (compiled_alpha) and Exudyn side by side.

    Same mesh, step, rho_inf = 0.8 and quadrature; errors against the same reference
    (ancf's engine at h / 16); CPU of the solve only, medians of ``repeats``
    interleaved runs. Returns table rows.
    """
    import _exudyn_peer as peer

    rows = []
    grid = np.linspace(0.0, t_end, int(round(t_end / 0.01)) + 1)
    for n_el in meshes:
        model, tip_idx = _ancf_pendulum_model(n_el)
        engine = CompiledAlpha(rho_inf=0.8)
        h_ref = min(steps) / 16
        _, tip_ref = _ancf_run(model, tip_idx, engine, h_ref, t_end, grid)
        scale = float(np.max(np.linalg.norm(tip_ref, axis=1)))
        for h in steps:
            cpu_a, cpu_e = [], []
            for _ in range(repeats):  # interleaved: both see the same machine load
                stats, tip_a = _ancf_run(model, tip_idx, engine, h, t_end, grid)
                cpu_a.append(stats.cpu_time)
                ex = peer.run_pendulum(n_el, h, t_end, 0.8, output_interval=0.01)
                cpu_e.append(ex["cpu_time"])
            err_a = float(np.max(np.linalg.norm(tip_a - tip_ref, axis=1)))
            err_e = float(np.max(np.linalg.norm(ex["tip"] - tip_ref, axis=1)))
            row = {"section": "pendulum_vs_exudyn", "n_elements": n_el, "h": h,
                   "steps": stats.steps, "ancf_cpu": _median(cpu_a),
                   "exudyn_cpu": _median(cpu_e), "ancf_tip_error": err_a,
                   "exudyn_tip_error": err_e, "tip_scale": scale,
                   "ancf_newton_iterations": stats.newton_iterations,
                   "ancf_jacobian_evaluations": stats.jacobian_evaluations,
                   "ancf_factorizations": stats.factorizations,
                   "exudyn_newton_iterations": ex.get("newton_iterations"),
                   "exudyn_jacobian_evaluations": ex.get("jacobian_evaluations")}
            row["ratio"] = row["ancf_cpu"] / row["exudyn_cpu"]
            print(f"pendulum {n_el:4d} el h {h:g}: ancf {row['ancf_cpu']:.3f} s, "
                  f"exudyn {row['exudyn_cpu']:.3f} s, ratio {row['ratio']:.2f}; tip "
                  f"errors {err_a:.2e} / {err_e:.2e} m", flush=True)
            rows.append(row)
    out_rows.extend(rows)
    return rows


def per_step_scaling(meshes, h, t_end, repeats, out_rows):
    """CPU per step of the engine and of Exudyn against the number of elements."""
    import _exudyn_peer as peer

    rows = []
    for n_el in meshes:
        model, tip_idx = _ancf_pendulum_model(n_el)
        engine = CompiledAlpha(rho_inf=0.8)
        grid = np.array([0.0, t_end])
        ca_, ce_ = [], []
        for _ in range(repeats):
            stats, _ = _ancf_run(model, tip_idx, engine, h, t_end, grid)
            ca_.append(stats.cpu_time / stats.steps)
            ex = peer.run_pendulum(n_el, h, t_end, 0.8, output_interval=t_end)
            ce_.append(ex["cpu_time"] / ex["steps"])
        row = {"section": "per_step", "n_elements": n_el, "h": h,
               "ancf_us_per_step": 1e6 * _median(ca_),
               "exudyn_us_per_step": 1e6 * _median(ce_)}
        row["ratio"] = row["ancf_us_per_step"] / row["exudyn_us_per_step"]
        print(f"per step {n_el:4d} el: ancf {row['ancf_us_per_step']:.0f} us, exudyn "
              f"{row['exudyn_us_per_step']:.0f} us, ratio {row['ratio']:.2f}", flush=True)
        rows.append(row)
    out_rows.extend(rows)
    return rows


def strip_defaults(t_end, out_rows):
    """``ancf simulate rotating_strip --t-end T`` with every default: CPU / simulated."""
    from ancf_core.scene_simulation import simulate_scene

    simulate_scene("rotating_strip", t_end=min(t_end, 0.05))  # compile / load first
    ds = simulate_scene("rotating_strip", t_end=t_end)
    a = ds.attrs
    # accuracy of the default: the same mesh at fixed h = 2e-4 s (time error 5e-5 m
    # at 1e-3 s, measured: the reference is ~20x more accurate than the default)
    ref = simulate_scene("rotating_strip", t_end=t_end, dt=2e-4,
                         n_output=ds.time.size - 1)
    tip = np.stack([ds[k].values for k in ("tip_x", "tip_y", "tip_z")], axis=1)
    tip_ref = np.stack([ref[k].values for k in ("tip_x", "tip_y", "tip_z")], axis=1)
    err = float(np.max(np.linalg.norm(tip - tip_ref, axis=1)))
    row = {"section": "rotating_strip_defaults", "t_end": t_end,
           "integrator": a.get("integrator"), "rtol": a.get("rtol"),
           "steps": a.get("steps"),
           "rejected_steps": a.get("rejected_steps"), "cpu_time": a["cpu_time"],
           "cpu_per_simulated": a["cpu_time"] / t_end, "setup_time": a.get("setup_time"),
           "tip_error": err, "length": float(a.get("length", 0.7)),
           "reference_cpu_per_simulated": ref.attrs["cpu_time"] / t_end,
           "status": a.get("status")}
    print(f"rotating_strip defaults, {t_end:g} s: CPU {a['cpu_time']:.3f} s, CPU / "
          f"simulated {row['cpu_per_simulated']:.4f}", flush=True)
    out_rows.append(row)
    return row


def strip_mesh_study(meshes, reference_mesh, t_end, out_rows):
    """Tip history of the default strip under mesh refinement against a finer mesh.

    Error-controlled steps at rtol 1e-6 (time error far below the mesh error); the
    error of each tip component is max over t of |r_n(t) - r_ref(t)|; the observed
    order is the log-log slope against the element length.
    """
    from ancf_core.scene_simulation import simulate_scene

    def run(n):
        return simulate_scene("rotating_strip", {"n_elements": n}, t_end=t_end,
                              rtol=1e-6, n_output=200)

    ref = run(reference_mesh)
    rows = []
    for n in meshes:
        ds = run(n)
        row = {"section": "rotating_strip_mesh", "n_elements": n, "t_end": t_end,
               "reference_mesh": reference_mesh, "status": ds.attrs.get("status"),
               "cpu_time": ds.attrs["cpu_time"],
               "final_twist": float(ds.tip_twist.values[-1]),
               "reference_final_twist": float(ref.tip_twist.values[-1])}
        for k in ("tip_x", "tip_y", "tip_z"):
            row[f"{k}_error"] = float(np.max(np.abs(ds[k].values - ref[k].values)))
        rows.append(row)
        print(f"strip mesh {n}: errors x {row['tip_x_error']:.2e} y "
              f"{row['tip_y_error']:.2e} z {row['tip_z_error']:.2e} m, final twist "
              f"{row['final_twist']:.3f} rad (reference {row['reference_final_twist']:.3f})",
              flush=True)
    h = 1.0 / np.array([r["n_elements"] for r in rows], float)
    orders = {k: slope(h, [r[f"{k}_error"] for r in rows]) for k in ("tip_x", "tip_y",
                                                                        "tip_z")}
    for r in rows:
        r.update({f"order_{k}": v for k, v in orders.items()})
    out_rows.extend(rows)
    return rows, orders


def buckling_ratio() -> float:
    """Return the rotating strip's weight per length over its lateral-torsional buckling
    load q_cr = 12.85 sqrt(EI_weak GJ) / L^3 (cantilever under distributed load;
    Timoshenko and Gere, Theory of Elastic Stability, ch. 6), from the scene's defaults:
    EI_weak = E b h^3 / 12, GJ = G b h^3 / 3 (thin strip), G = E / (2 (1 + nu))."""
    p = get_scene("rotating_strip").resolve({})
    b, h, L, E = p["width"], p["thickness"], p["length"], p["E"]
    ei_weak = E * b * h**3 / 12
    gj = E / (2 * (1 + p["nu"])) * b * h**3 / 3
    q = p["density"] * b * h * p["gravity"]  # [N m-1]
    return float(q / (12.85 * np.sqrt(ei_weak * gj) / L**3))


def main() -> None:
    args = parse_args(__doc__.splitlines()[0])
    out = args.out
    try:
        import exudyn  # noqa: F401  (the peer of this benchmark)
    except ImportError:
        raise SystemExit("bench_simulate.py runs Exudyn beside ancf: install the bench "
                         "extra, python -m pip install -e \".[bench]\"") from None
    rows: list[dict] = []
    if args.quick:
        pend = exudyn_comparison((16,), (5e-4,), 0.2, 1, rows)
        scal = per_step_scaling((16, 32), 5e-4, 0.05, 1, rows)
        strip = strip_defaults(0.5, rows)
        mesh, orders = strip_mesh_study((2, 4), 8, 0.5, rows)
    else:
        pend = exudyn_comparison((32, 64), (5e-4, 2.5e-4), 1.0, 3, rows)
        scal = per_step_scaling((32, 64, 128, 256), 5e-4, 0.2, 3, rows)
        strip = strip_defaults(10.0, rows)
        mesh, orders = strip_mesh_study((4, 8, 16, 24), 48, 10.0, rows)
    keys = sorted({k for r in rows for k in r})
    buf = io.StringIO()
    w = csv.DictWriter(buf, keys)
    w.writeheader()
    w.writerows(rows)
    write_text(out / "bench_simulate.csv", buf.getvalue())
    ns = np.array([r["n_elements"] for r in scal], float)
    ua = np.array([r["ancf_us_per_step"] for r in scal])
    ue = np.array([r["exudyn_us_per_step"] for r in scal])
    s_a, s_e = slope(ns, ua), slope(ns, ue)
    fig, ax = plt.subplots(figsize=(5.5, 4))
    ax.loglog(ns, ua, "o-", label=f"ancf compiled_alpha (slope {s_a:.2f})")
    ax.loglog(ns, ue, "s-", label=f"Exudyn 1.13 (slope {s_e:.2f})")
    ax.loglog(ns, ua[-1] * ns / ns[-1], "k:", label="slope 1")
    ax.set_xlabel("elements")
    ax.set_ylabel("CPU time per step [us]")
    ax.set_title("Berzeri-Shabana pendulum, h = 5e-4 s, rho_inf 0.8", fontsize=8)
    ax.legend(fontsize=7)
    save_figure(fig, out / "bench_simulate_scaling.png")
    worst = max(r["ratio"] for r in pend)
    lines = ["# Time-integration benchmark: ancf's default against Exudyn", "",
             provenance_line(), "",
             "Ratios within this run are meaningful; absolute times depend on the shared "
             "machine. CPU is that of the solve alone (ancf: `RunStats.cpu_time`, the "
             "library loaded from the cache; Exudyn: `SolveDynamic`), medians of "
             "interleaved runs." + (" Quick run: reduced set." if args.quick else ""), "",
             "## Pendulum (Berzeri-Shabana), same mesh, step, rho_inf 0.8 and quadrature",
             "",
             "Tip errors against ancf's engine at h/16 on the same mesh (max over t of "
             "|r_tip - r_ref| [m]).", "",
             "| elements | h [s] | steps | ancf CPU [s] | Exudyn CPU [s] | ratio | ancf "
             "tip error [m] | Exudyn tip error [m] | ancf iterations / tangents / "
             "factorizations | Exudyn iterations / Jacobians |",
             "|---:|---:|---:|---:|---:|---:|---:|---:|---|---|"]
    lines += [f"| {r['n_elements']} | {r['h']:g} | {r['steps']} | {r['ancf_cpu']:.3f} | "
              f"{r['exudyn_cpu']:.3f} | {r['ratio']:.2f} | {r['ancf_tip_error']:.2e} | "
              f"{r['exudyn_tip_error']:.2e} | {r['ancf_newton_iterations']} / "
              f"{r['ancf_jacobian_evaluations']} / {r['ancf_factorizations']} | "
              f"{r['exudyn_newton_iterations']} / {r['exudyn_jacobian_evaluations']} |"
              for r in pend]
    lines += ["", f"Largest ratio ancf / Exudyn: {worst:.2f} (target <= 0.5).", "",
              "## Cost per step against elements (pendulum, h = 5e-4 s)", "",
              f"Log-log slope: ancf {s_a:.2f}, Exudyn {s_e:.2f} (1 = linear).", "",
              "| elements | ancf [us/step] | Exudyn [us/step] | ratio |",
              "|---:|---:|---:|---:|"]
    lines += [f"| {r['n_elements']} | {r['ancf_us_per_step']:.0f} | "
              f"{r['exudyn_us_per_step']:.0f} | {r['ratio']:.2f} |" for r in scal]
    lines += ["", f"## `ancf simulate rotating_strip --t-end {strip['t_end']:g}` "
              "(defaults)", "",
              f"Integrator {strip['integrator']} (rtol {strip['rtol']}), "
              f"{strip['steps']} steps ({strip['rejected_steps']} rejected), solve CPU "
              f"{strip['cpu_time']:.3f} s: CPU / simulated = "
              f"{strip['cpu_per_simulated']:.4f} (target <= 0.05; the paper: about 450 "
              "on a 1.7 GHz Pentium 4). Tip position error against the same mesh at "
              f"fixed h = 2e-4 s: {strip['tip_error']:.2e} m "
              f"({strip['tip_error'] / strip['length']:.1e} of the length; that "
              f"reference costs {strip['reference_cpu_per_simulated']:.3f} CPU / "
              "simulated).", "",
              f"## rotating_strip under mesh refinement ({mesh[0]['t_end']:g} s, rtol "
              "1e-6)", "",
              f"Against {mesh[0]['reference_mesh']} elements; observed order of the tip "
              f"error in the element length: x {orders['tip_x']:.2f}, y "
              f"{orders['tip_y']:.2f}, z {orders['tip_z']:.2f}. The edgewise strip's "
              f"weight is {buckling_ratio():.1e} times its lateral-torsional buckling "
              "load (cantilever "
              "under distributed weight, q_cr L^3 = 12.85 sqrt(EI_weak GJ), Timoshenko and "
              "Gere, Theory of Elastic Stability, ch. 6, lateral buckling): it flops over and twists "
              "within the first second, and the side it falls to (the sign of the twist "
              "and of tip_y) is set by round-off-size asymmetries; tip_x and tip_z "
              "do not depend on that side.", "",
              "| elements | tip_x error [m] | tip_y error [m] | tip_z error [m] | final "
              "twist [rad] | CPU [s] |", "|---:|---:|---:|---:|---:|---:|"]
    lines += [f"| {r['n_elements']} | {r['tip_x_error']:.2e} | {r['tip_y_error']:.2e} | "
              f"{r['tip_z_error']:.2e} | {r['final_twist']:.3f} | {r['cpu_time']:.2f} |"
              for r in mesh]
    lines += [f"| {mesh[0]['reference_mesh']} (reference) | | | | "
              f"{mesh[0]['reference_final_twist']:.3f} | |"]
    write_text(out / "bench_simulate.md", "\n".join(lines) + "\n")
    write_sidecar(out, "bench_simulate", [
        {"file": "bench_simulate.md", "title": "Time-integration benchmark",
         "paragraph": f"ancf's default integrator against Exudyn on the pendulum: largest "
                      f"CPU ratio {worst:.2f}; rotating_strip defaults CPU / simulated "
                      f"{strip['cpu_per_simulated']:.4f}."},
        {"file": "bench_simulate_scaling.png", "title": "Cost per step against elements",
         "paragraph": f"CPU time per step on the pendulum; log-log slope ancf {s_a:.2f}, "
                      f"Exudyn {s_e:.2f}."}], order=43)


STRIP_MESHES = (2, 3, 4, 6, 8, 12, 16)
#: generated-step variants of the --strip section: name -> GeneratedGeneralizedAlpha options
GENERATED_VARIANTS = {
    "generated_alpha (full Newton, 4 iterations)": {"element_tangent": "kernel"},
    "generated_alpha (modified Newton, 6 iterations, 1 matrix)":
        {"newton_iterations": 6, "jacobian_updates": 1, "element_tangent": "kernel"},
}


def strip_study(out, budget: float = 120.0) -> tuple[list[dict], list[str]]:
    """Return rows and markdown lines of the focused rotating_strip section."""
    import tempfile
    import time

    from ancf_core.solvers.integrators import GeneratedGeneralizedAlpha

    ref24 = reference(STRIP, out)
    ref16 = reference(STRIP, out, 16)
    rows = []
    sm = build(STRIP, 16)
    # a fresh compile cache: the first run compiles, the second finds the libraries
    cache = tempfile.TemporaryDirectory()
    for variant, opts in GENERATED_VARIANTS.items():
        for attempt in ("compile", "cached"):
            w0 = time.perf_counter()
            integ = GeneratedGeneralizedAlpha(rho_inf=0.8, steps_per_call=10,
                                              cache_dir=cache.name, **opts)
            r = run_once(sm, integ, STRIP.t_end, STRIP.n_output, dt=2e-3, budget=budget)
            rows.append({"study": "generated", "n_elements": 16, "method": variant,
                         "dt": 2e-3, "attempt": attempt,
                         "wall_time": time.perf_counter() - w0, "cpu_time": r["cpu_time"],
                         "error_time": relative_error(r["tips"], ref16),
                         "error_total": relative_error(r["tips"], ref24),
                         "status": r["kind"], "t_reached": r["t_reached"]})
            print(rows[-1], flush=True)
    for n in STRIP_MESHES:
        sm = build(STRIP, n)
        for dt in (2e-3, 1e-3):
            r = run_once(sm, GeneralizedAlpha(rho_inf=0.8), STRIP.t_end, STRIP.n_output,
                         dt=dt, budget=budget)
            rows.append({"study": "mesh", "n_elements": n, "method": "generalized_alpha",
                         "dt": dt, "attempt": "", "wall_time": np.nan,
                         "cpu_time": r["cpu_time"], "error_time": np.nan,
                         "error_total": relative_error(r["tips"], ref24),
                         "status": r["kind"], "t_reached": r["t_reached"]})
            print(rows[-1], flush=True)
            if r["kind"] == "ok":
                break
    cache.cleanup()
    gen = {(r["method"], r["attempt"]): r for r in rows if r["study"] == "generated"}
    ok = [r for r in rows if r["study"] == "mesh" and r["error_total"] <= 1e-3]
    fewest = min((r["n_elements"] for r in ok), default=None)
    lines = [
        "## rotating_strip: generated step, and the elements the 1e-3 target needs", "",
        provenance_line(), "",
        "`python reports/bench_simulate.py --strip`; same references as above "
        "(time: the 16-element mesh at dt = 2.5e-4 s; total: 24 elements at dt = "
        "2.5e-4 s), 2 s spin-up to 5 rpm, relative tip error on 50 output intervals.", "",
        "| integrator | elements | dt [s] | time error | total error | CPU [s] | "
        "CPU / simulated | status |", "|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for variant in GENERATED_VARIANTS:
        k = gen[variant, "cached"]
        lines.append(
            f"| {variant}, library cached | 16 | {k['dt']:g} | {k['error_time']:.2g} | "
            f"{k['error_total']:.2g} | {k['cpu_time']:.3g} | "
            f"{k['cpu_time'] / STRIP.t_end:.3g} | {k['status']} |")
    compile_s = ", ".join(
        f"{gen[v, 'compile']['wall_time'] - gen[v, 'cached']['wall_time']:.0f} s"
        for v in GENERATED_VARIANTS)
    lines += [
        "", f"Compiling the generated step (the one-step Function, which the 10-step "
        f"mapaccum calls; Newton on `Model.tangent_function('kernel')`, whose 14 x 14 "
        f"Beam3D tangent kernel is one large SX function) took "
        f"{compile_s} wall time (first run minus second, in the order of the table; "
        "gcc's CPU time is not in the Python process's CPU time); it is cached by "
        "content hash afterwards. The integrator's default element_tangent='auto' "
        "takes forward derivatives of the force kernel for Beam3D instead (less C, a "
        "faster compile, more CPU per step; not measured in this run). Python "
        "generalized-alpha on the same 16 elements at "
        "dt = 2e-3 s: the last row of the mesh table below.", "",
        "Python generalized-alpha against the 24-element reference (mesh plus time error; "
        "dt = 1e-3 s only where dt = 2e-3 s failed):", "",
        "| elements | dt [s] | total error | CPU [s] | status | t reached [s] |",
        "|---:|---:|---:|---:|---|---:|",
    ]
    lines += [f"| {r['n_elements']} | {r['dt']:g} | {r['error_total']:.2g} | "
              f"{r['cpu_time']:.3g} | {r['status']} | {r['t_reached']:.3g} |"
              for r in rows if r["study"] == "mesh"]
    lines += ["", "Fewest elements within 1e-3 of the 24-element reference: "
              + (f"{fewest}." if fewest is not None else
                 f"none of {', '.join(map(str, STRIP_MESHES))}.")]
    return rows, lines + [""]


def strip_main() -> None:
    args = parse_args(__doc__.splitlines()[0])
    rows, lines = strip_study(args.out)
    with open(args.out / "bench_simulate_strip.csv", "w", newline="") as f:
        w = csv.DictWriter(f, list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    md = args.out / "bench_simulate.md"
    head = md.read_text().split("## rotating_strip: generated step")[0] if md.exists() else ""
    md.write_text(head.rstrip("\n") + "\n\n" + "\n".join(lines))


if __name__ == "__main__":
    import sys

    if "--strip" in sys.argv:
        sys.argv.remove("--strip")
        strip_main()
    else:
        main()
