"""Benchmark: ancf's default time integration against Exudyn, and the rotating strip.

1. ``pendulum`` (Berzeri-Shabana, 32 and 64 elements, h = 5e-4 and 2.5e-4 s, 1 s):
   ancf's default integrator (the compiled generalized-alpha, ``CompiledAlpha``) and
   Exudyn's ``SolveDynamic`` on the same mesh, step, rho_inf = 0.8 and quadrature; CPU of
   the solve alone (medians of interleaved runs), tip errors against ancf's engine at h/16
   on the same mesh, Newton iterations, tangents and factorizations (target: ancf / Exudyn
   <= 0.5).
2. Cost per step against the number of elements (32..256, h = 5e-4 s) for both codes, with
   the log-log slope.
3. ``ancf simulate rotating_strip`` with its defaults over 10 s: CPU / simulated time (the
   paper: about 450 on a 1.7 GHz Pentium 4; target <= 0.05) and the tip error against the
   same mesh at a fixed step of 2e-4 s.
4. The rotating strip under mesh refinement (4..24 elements against 48, rtol 1e-6): the
   tip errors, the observed order, and the ratio of the strip's weight to its
   lateral-torsional buckling load (computed, ``buckling_ratio``).

All numbers come from this one run, so ratios are meaningful on a shared machine; absolute
CPU times are not.  Writes ``bench_simulate.csv``, ``bench_simulate.md``,
``bench_simulate_scaling.png`` and the sidecar ``bench_simulate.figures.json``.

Run: python reports/bench_simulate.py [--quick] [--out DIR]  (needs the bench extra)
"""

from __future__ import annotations

import csv
import io

import numpy as np
from _common import parse_args, plt, provenance_line, save_figure, write_sidecar

from ancf_core.atomic import write_text
from ancf_core.scenes import get_scene
from ancf_core.solvers.engine.integrator import CompiledAlpha
from ancf_core.solvers.simulate import simulate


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



if __name__ == "__main__":
    main()
