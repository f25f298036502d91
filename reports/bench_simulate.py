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

Run: python reports/bench_simulate.py [--quick] [--out DIR]
"""

from __future__ import annotations

import csv
import dataclasses

import numpy as np
from _common import parse_args, plt, save_figure, write_sidecar
from work_precision import METHODS, Case, build, reference, relative_error, run_once

from ancf_core.scenes import get_scene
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


def main() -> None:
    args = parse_args(__doc__.splitlines()[0])
    out = args.out
    if args.quick:
        pend = cheapest(
            Case("pendulum", {}, "n_elements", (8,), 0.5, {}, reference_mesh=16,
                 reference_rtol=1e-9, n_output=25), 8,
            {"generalized_alpha": (5e-4, 2.5e-4), "generated_alpha": (5e-4, 2.5e-4),
             "rk4": (2e-3,), "cvodes": (1e-6,)},
            1e-4, out, 10.0)
        strip = []
        scaling = cost_per_step((8, 32, 128), 10)
    else:
        pend = cheapest(PENDULUM, 16, PENDULUM_SETTINGS, 1e-4, out, 30.0)
        strip = cheapest(STRIP, 16, STRIP_SETTINGS, 1e-3, out, 30.0)
        scaling = cost_per_step((8, 16, 32, 64, 128, 256), 20)
    rows = pend + strip
    with open(out / "bench_simulate.csv", "w", newline="") as f:
        w = csv.DictWriter(f, list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    ns = np.array([r["n_elements"] for r in scaling], float)
    ga = np.array([r["generalized_alpha_us_per_step"] for r in scaling])
    rk = np.array([r["rk4_us_per_step"] for r in scaling])
    upper = ns >= 32
    s_ga, s_rk = slope(ns, ga), slope(ns, rk)
    s_ga_hi = slope(ns[upper], ga[upper]) if upper.sum() >= 2 else np.nan
    s_rk_hi = slope(ns[upper], rk[upper]) if upper.sum() >= 2 else np.nan
    fig, ax = plt.subplots(figsize=(5.5, 4))
    ax.loglog(ns, ga, "o-", label=f"generalized-alpha (slope {s_ga:.2f}; >= 32: {s_ga_hi:.2f})")
    ax.loglog(ns, rk, "s-", label=f"RK4 (slope {s_rk:.2f}; >= 32: {s_rk_hi:.2f})")
    ax.loglog(ns, ga[-1] * ns / ns[-1], "k:", label="slope 1")
    ax.set_xlabel("elements")
    ax.set_ylabel("CPU time per step [us]")
    ax.set_title("planar cantilever: cost per step", fontsize=8)
    ax.legend(fontsize=7)
    save_figure(fig, out / "bench_simulate_scaling.png")

    def table(title, rs, target):
        lines = [f"## {title}", "", f"Cheapest setting reaching {target:g}.", "",
                 "| integrator | setting | error | CPU [s] | CPU / simulated | status |",
                 "|---|---|---:|---:|---:|---|"]
        for r in rs:
            lines.append(f"| {r['method']} | {r['setting']} = {r['value']:g} | "
                         f"{r['error']:.2g} | {r['cpu_time']:.3g} | "
                         f"{r['cpu_per_simulated']:.3g} | {r['status']} |")
        return lines + [""]

    lines = ["# Time-integration benchmark", "",
             "Ratios within this run are meaningful; absolute times depend on the shared "
             "machine." + (" Quick run: reduced set." if args.quick else ""), ""]
    lines += table("pendulum, 16 elements, 1 s, relative tip accuracy 1e-4"
                   if not args.quick else "pendulum, 8 elements, 0.5 s (quick)", pend, 1e-4)
    if strip:
        lines += table("rotating_strip, 16 elements, 2 s spin-up, relative tip accuracy "
                       "1e-3 (paper: CPU / simulated ~ 450 on a Pentium 4; target 0.05)",
                       strip, 1e-3)
    lines += ["## Cost per step against elements (planar cantilever)", "",
              f"Log-log slope: generalized-alpha {s_ga:.2f} overall, {s_ga_hi:.2f} from 32 "
              f"elements; RK4 {s_rk:.2f}, {s_rk_hi:.2f} (1 = linear; small meshes carry "
              "the fixed Python and call overhead per step).", "",
              "| elements | DOF | generalized-alpha [us/step] | RK4 [us/step] |",
              "|---:|---:|---:|---:|"]
    lines += [f"| {r['n_elements']} | {r['n_dof']} | {r['generalized_alpha_us_per_step']:.0f}"
              f" | {r['rk4_us_per_step']:.0f} |" for r in scaling]
    (out / "bench_simulate.md").write_text("\n".join(lines) + "\n")
    best = [r for r in strip if r["status"] == "reached"]
    best_txt = (min(best, key=lambda r: r["cpu_per_simulated"]) if best else None)
    summary = (f"rotating_strip CPU / simulated at 1e-3: {best_txt['cpu_per_simulated']:.3g} "
               f"({best_txt['method']})" if best_txt else
               "rotating_strip: not run (quick)" if not strip else
               "rotating_strip: no integrator reached 1e-3")
    write_sidecar(out, "bench_simulate", [
        {"file": "bench_simulate.md", "title": "Time-integration benchmark",
         "paragraph": f"Cheapest setting per integrator at a target accuracy; {summary}."},
        {"file": "bench_simulate_scaling.png", "title": "Cost per step against elements",
         "paragraph": f"CPU time per step on the planar cantilever; log-log slope "
                      f"generalized-alpha {s_ga:.2f} ({s_ga_hi:.2f} from 32 elements), "
                      f"RK4 {s_rk:.2f} ({s_rk_hi:.2f})."}], order=43)


if __name__ == "__main__":
    main()
