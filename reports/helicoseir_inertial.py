"""Helicoseir in the inertial frame: shooting over one revolution, T = 2 pi / omega.

Two figures under ``helicoseir/``:

* ``inertial_convergence.png``: the inertial-frame fixed point against the direct
  (rotating-frame) equilibrium of the same 3D chain, mode 1 at 1.5 sqrt(g/L): the
  free-end radius error, the unfolding parameter sigma and the distance of the two
  trivial Floquet multipliers from 1, against the generalized-alpha steps per
  revolution (second order: slope -2).
* ``inertial_branch.png``: the mode-1 branch followed by inertial shooting with the full
  3D chain (Floquet stability), over the direct branch, and the largest non-trivial
  multiplier modulus along it.
* ``inertial_modes.png``: modes 1, 2 and 3 (quick: 1 and 2) by inertial shooting at N
  and 2 N steps per revolution against the direct branch of the same chain (the 3D
  cable restricted to its plane), and per branch the largest relative free-end-radius
  difference beyond 1.15 omega_n (or on the outer half of a shorter branch) at both:
  the ratio 4 of the scheme's O(h^2); circled, the points the Dataset marks
  ``near_resonance`` (a non-trivial Floquet multiplier within its threshold of 1).

Usage: ``python reports/helicoseir_inertial.py [--out DIR] [--quick]``.
"""

from __future__ import annotations

import json

import numpy as np
from _common import check, parse_args, plt, save_figure, write_sidecar

from ancf_core.atomic import write_text

from helicoseir_study.chain import ChainModel, ChainParameters
from helicoseir_study.continuation import NewtonDidNotConverge, NewtonOptions, solve_at
from helicoseir_study.inertial import InertialChainShooting
from helicoseir_study.study import StudyOptions, quasi_equilibria_at, run_study

#: Speed of the convergence study, omega / sqrt(g / L) (on the mode-1 branch).
OMEGA_RATIO = 1.5


def convergence(n_elements: int, steps: list[int]) -> dict:
    p = ChainParameters(n_elements=n_elements)
    omega = OMEGA_RATIO * p.omega_scale
    shape = quasi_equilibria_at(p, 1, [omega], StudyOptions(stability_3d=False))[0]
    c2, c3 = ChainModel(p), ChainModel(p.with_model("3d"))
    q3 = c2.embed_3d(c2.model.expand(shape["q"]))[c3.model.elim.free]
    rows = []
    for n in steps:
        sh = InertialChainShooting(c3, q3, omega, n_steps=n)
        prob = sh.problem
        try:
            u, _ = solve_at(
                sh,
                sh.initial_unknowns(q3, omega),
                omega,
                NewtonOptions.continuation(tol=1e-10, max_iter=20),
            )
        except NewtonDidNotConverge as exc:
            raise RuntimeError(f"inertial shooting, {n} steps: {exc}") from exc
        rec = prob.record(u, omega)
        _, mult = prob.stability(u, omega)
        rows.append(
            {
                "steps": n,
                "radius_error": abs(rec["free_end_radius"] - shape["free_end_radius"]),
                "sigma": abs(rec["shift_0"]),
                "trivial": float(np.sort(np.abs(mult - 1.0))[1]),
            }
        )
    return {"n_elements": n_elements, "radius": shape["free_end_radius"], "rows": rows}


def mode_agreement(n_elements: int, modes: tuple[int, ...], steps: int) -> dict:
    """Inertial branches at `steps` and 2 `steps` against the direct branches."""
    p = ChainParameters(n_elements=n_elements, model="3d")
    direct = run_study(p, StudyOptions(modes=modes, stability_3d=False, ds_max=0.02))
    runs = {
        n: run_study(
            p,
            StudyOptions(
                modes=modes,
                method="shooting",
                frame="inertial",
                stability_3d=False,
                inertial_steps=n,
            ),
        )
        for n in (steps, 2 * steps)
    }
    bif = np.atleast_1d(direct.attrs["bifurcation_omega"])
    rows = []
    curves = {}
    for k, mode in enumerate(modes):
        d = direct.isel(branch=k + 1)
        m = int(d["n_points"])
        wd, rd = d["omega"].values[:m], d["free_end_radius"].values[:m]
        row = {"mode": mode, "omega_n": float(bif[mode - 1])}
        curves[mode] = {"direct": (wd, rd)}
        for n, ds in runs.items():
            b = ds.isel(branch=k + 1)
            nb = int(b["n_points"])
            w, r = b["omega"].values[:nb], b["free_end_radius"].values[:nb]
            # beyond 1.15 omega_n (near omega_n the O(h^2) shift of the branch point
            # dominates the radius), or the outer half of a branch that ends sooner
            start = min(1.15 * bif[mode - 1], 0.5 * (bif[mode - 1] + w[-1]))
            far = (w > start) & (w <= wd[-1])
            row[f"from_omega_{n}"] = float(start)
            rel = np.abs(r[far] - np.interp(w[far], wd, rd)) / np.interp(w[far], wd, rd)
            row[f"status_{n}"] = str(b["status"].values)
            row[f"points_{n}"] = nb
            row[f"max_rel_diff_{n}"] = float(np.max(rel)) if rel.size else float("nan")
            row[f"unstable_points_{n}"] = int(np.sum(b["stable"].values[:nb] == 0))
            row[f"message_{n}"] = str(b["message"].values)
            near = b["near_resonance"].values[:nb] == 1
            res = b["resonance_distance"].values[:nb]
            row[f"near_resonance_points_{n}"] = int(np.sum(near))
            row[f"near_resonance_omega_scaled_{n}"] = [
                float(x) for x in w[near] / p.omega_scale
            ]
            row[f"min_resonance_distance_{n}"] = (
                float(np.nanmin(res)) if np.any(np.isfinite(res)) else float("nan")
            )
            curves[mode][n] = (w, r, near)
        row["ratio"] = row[f"max_rel_diff_{steps}"] / row[f"max_rel_diff_{2 * steps}"]
        rows.append(row)
    threshold = float(runs[steps]["near_resonance"].attrs["threshold"])
    return {
        "n_elements": n_elements,
        "steps": steps,
        "resonance_threshold": threshold,
        "rows": rows,
        "curves": curves,
    }


def main() -> None:
    args = parse_args(__doc__)
    out = args.out / "helicoseir"
    out.mkdir(parents=True, exist_ok=True)
    n_el = 4 if args.quick else 8
    steps = [32, 64, 128] if args.quick else [32, 64, 128, 256]
    conv = convergence(n_el, steps)
    N = np.array([r["steps"] for r in conv["rows"]], dtype=float)
    fig, ax = plt.subplots(figsize=(5.2, 3.8))
    for key, label, mark in (
        ("radius_error", "|free-end radius - direct| / L", "o-"),
        ("sigma", "|sigma| (unfolding, -> 0)", "s-"),
        ("trivial", "|mu - 1| of the trivial pair", "^-"),
    ):
        ax.loglog(N, [r[key] for r in conv["rows"]], mark, label=label)
    ref = conv["rows"][0]["radius_error"] * (N / N[0]) ** -2
    ax.loglog(N, ref, "k:", label="slope -2")
    ax.set_xlabel("generalized-alpha steps per revolution")
    ax.set_ylabel("error")
    ax.set_title(f"inertial shooting, mode 1 at {OMEGA_RATIO:g} sqrt(g/L), "
                 f"{n_el} elements")
    ax.legend(fontsize=7)
    save_figure(fig, out / "inertial_convergence.png")

    p = ChainParameters(n_elements=n_el, model="3d")
    omega_max = (1.8 if args.quick else 2.5) * p.omega_scale
    shooting = StudyOptions(
        modes=(1,),
        method="shooting",
        frame="inertial",
        omega_max=omega_max,
        stability_3d=False,
    )
    per_rev = shooting.inertial_steps  # generalized-alpha steps per revolution
    ds = run_study(p, shooting)
    direct = run_study(
        p.with_model("2d"),
        StudyOptions(modes=(1,), omega_max=omega_max, stability_3d=False, ds_max=0.05),
    )
    b, d = ds.isel(branch=1), direct.isel(branch=1)
    n, m = int(b["n_points"]), int(d["n_points"])
    w = b["omega_scaled"].values[:n]
    mu = b["eigenvalue_real"].values[:n] + 1j * b["eigenvalue_imag"].values[:n]
    # the largest multiplier modulus besides the trivial pair (the two nearest to 1)
    largest = []
    for row in mu:
        row = row[np.isfinite(row)]
        rest = np.delete(row, np.argsort(np.abs(row - 1.0))[:2])
        largest.append(float(np.max(np.abs(rest))) if rest.size else np.nan)
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(5.2, 5.4), sharex=True)
    ax1.plot(
        d["omega_scaled"].values[:m],
        d["free_end_radius"].values[:m],
        "k-",
        lw=2.5,
        alpha=0.35,
        label="direct (rotating frame, planar)",
    )
    ax1.plot(w, b["free_end_radius"].values[:n], "C0.-", label="inertial shooting (3D)")
    ax1.set_ylabel("free-end radius [m]")
    ax1.legend(fontsize=7)
    ax1.set_title(f"mode 1, {n_el} elements, {per_rev} steps per revolution")
    ax2.plot(w, largest, "C1.-")
    ax2.axhline(1.0, color="k", lw=0.8)
    ax2.set_xlabel("omega / sqrt(g/L)")
    ax2.set_ylabel("largest non-trivial |mu|")
    save_figure(fig, out / "inertial_branch.png")

    modes = (1, 2) if args.quick else (1, 2, 3)
    n_modes_el = 6 if args.quick else 20
    agree = mode_agreement(n_modes_el, modes, 64)
    curves = agree.pop("curves")
    fig, axes = plt.subplots(1, len(modes), figsize=(4.0 * len(modes), 3.6))
    for ax, row in zip(np.atleast_1d(axes), agree["rows"], strict=True):
        c = curves[row["mode"]]
        scale = p.omega_scale
        ax.plot(c["direct"][0] / scale, c["direct"][1], "k-", lw=2.5, alpha=0.35,
                label="direct (rotating frame)")
        for steps_n, mark in ((64, "C0."), (128, "C1x")):
            ax.plot(c[steps_n][0] / scale, c[steps_n][1], mark, ms=4,
                    label=f"inertial, {steps_n} steps: max rel. diff "
                    f"{row[f'max_rel_diff_{steps_n}']:.1e}")
            w_n, r_n, near_n = c[steps_n]
            if np.any(near_n):
                ax.plot(w_n[near_n] / scale, r_n[near_n], "o", mfc="none",
                        mec="C3" if steps_n == 64 else "C4", ms=8,
                        label=f"near a resonance, {steps_n} steps "
                        f"(|mu - 1| < {agree['resonance_threshold']:g}): "
                        f"{int(np.sum(near_n))} points")
        ax.set_title(f"mode {row['mode']}: ratio {row['ratio']:.2f}")
        ax.set_xlabel("omega / sqrt(g/L)")
        ax.legend(fontsize=6)
    np.atleast_1d(axes)[0].set_ylabel("free-end radius [m]")
    save_figure(fig, out / "inertial_modes.png")

    summary = {
        "modes": agree,
        "convergence": conv,
        "branch_status": str(b["status"].values),
        "branch_message": str(b["message"].values),
        "branch_points": n,
        "stable_points": int(np.sum(b["stable"].values[:n] == 1)),
    }
    orders = {key: float(-np.polyfit(np.log(N), np.log([r[key] for r in conv["rows"]]),
                                     1)[0])
              for key in ("radius_error", "sigma", "trivial")}
    summary["observed_order"] = orders
    write_text(out / "inertial.json", json.dumps(summary, indent=1) + "\n")
    decreasing = all(np.all(np.diff([r[key] for r in conv["rows"]]) < 0)
                     for key in ("sigma", "trivial"))
    order_txt = {k: f"{v:.2f}" for k, v in orders.items()}
    # "converges": the radius error falls at every refinement
    converges = bool(np.all(np.diff([r["radius_error"] for r in conv["rows"]]) < 0))
    vanish = (f"sigma and the trivial multipliers' distance from 1 fall at every "
              f"refinement (orders {order_txt['sigma']} and {order_txt['trivial']})"
              if decreasing else
              "sigma and the trivial multipliers' distance from 1 do not fall at every "
              "refinement")
    write_sidecar(
        args.out,
        "helicoseir_inertial",
        [
            {
                "file": "helicoseir/inertial_convergence.png",
                "title": ("Inertial-frame shooting converges to the direct equilibrium"
                          if converges else
                          "Inertial-frame shooting against the direct equilibrium"),
                "paragraph": f"The mode-1 quasi-equilibrium at {OMEGA_RATIO:g} sqrt(g/L) "
                "as a fixed "
                "point of the unmodified 3D chain's generalized-alpha flow over one "
                "revolution T = 2 pi/omega (rotation phase condition, angular-momentum "
                "unfolding sigma), against the rotating-frame static equilibrium of "
                f"the same chain: observed order {order_txt['radius_error']} in the "
                f"steps per revolution; {vanish}.",
                "checks": [check("helicoseir/inertial.json", f"observed_order.{k}",
                                 orders[k], text=order_txt[k])
                           for k in (("radius_error", "sigma", "trivial") if decreasing
                                     else ("radius_error",))],
            },
            {
                "file": "helicoseir/inertial_branch.png",
                "title": "Mode-1 branch by inertial shooting, Floquet stability",
                "paragraph": "The mode-1 branch continued by inertial-frame shooting "
                f"(full 3D chain, {per_rev} steps per revolution) over the direct "
                "branch; "
                "below, the largest Floquet multiplier modulus besides the trivial "
                "pair: below 1 (the scheme's slight damping of the neutral modes) "
                f"means stable; {summary['stable_points']} of {n} points are stable "
                f"(status {summary['branch_status']}).",
                "checks": [check("helicoseir/inertial.json", "stable_points",
                                 summary["stable_points"],
                                 text=str(summary["stable_points"])),
                           check("helicoseir/inertial.json", "branch_points", n,
                                 text=str(n))],
            },
            {
                "file": "helicoseir/inertial_modes.png",
                "title": "Modes 1-3 by inertial shooting against the direct branches",
                "paragraph": "Each branch followed by inertial-frame shooting of the "
                f"{agree['n_elements']}-element 3D chain at 64 and 128 steps per "
                "revolution over the direct branch of the same chain (restricted to "
                "its plane). Largest relative free-end-radius difference beyond 1.15 "
                "omega_n (or the outer half of a branch that ends sooner: "
                + (", ".join(
                    f"mode {r['mode']}, from {r['from_omega_64'] / r['omega_n']:.3f} "
                    "omega_n"
                    for r in agree["rows"]
                    if r["from_omega_64"] < 1.15 * r["omega_n"] * (1 - 1e-12)
                ) or "none")
                + "): "
                + "; ".join(
                    f"mode {r['mode']} {r['max_rel_diff_64']:.1e} at 64, "
                    f"{r['max_rel_diff_128']:.1e} at 128 steps (ratio {r['ratio']:.2f})"
                    for r in agree["rows"]
                )
                + ": the scheme's O(h^2) when the ratio is near 4. Circled: points "
                "near a resonance (a non-trivial Floquet multiplier within "
                f"{agree['resonance_threshold']:g} of 1, the Dataset's "
                "near_resonance): "
                + "; ".join(
                    f"mode {r['mode']} {r['near_resonance_points_64']} at 64, "
                    f"{r['near_resonance_points_128']} at 128 steps"
                    for r in agree["rows"]
                )
                + ". Branch ends: "
                + "; ".join(
                    f"mode {r['mode']} {r['status_64']} / {r['status_128']}"
                    for r in agree["rows"]
                )
                + ".",
                "checks": [
                    check("helicoseir/inertial.json", f"modes.rows[{i}].ratio",
                          r["ratio"], text=f"{r['ratio']:.2f}")
                    for i, r in enumerate(agree["rows"])
                ],
            },
        ],
        order=11,
    )


if __name__ == "__main__":
    main()
