"""Which shapes the experiment can hold: helicoseir branches with damped 3D stability.

The study (``helicoseir_study.study.run_study``, defaults: 2D continuation, 20
elements, modes 1-3) with ``StudyOptions(damping=DampingModels(eta=...))``: every
point's 3D stability with the helicoseir scene's own damping model, strain-rate
(Kelvin-Voigt) damping of retardation time eta (the scene's default), which acts in the
rotating frame and so destroys gyroscopic stabilization (Kelvin-Tait-Chetaev); the
scene has no air drag.  One verdict for the whole figure, named with its reason in the
legend: solid where stable, dashed where a 3D mode grows; the lower panel gives the
growth rates (how slowly the weak strain-rate damping destabilizes).  Writes
helicoseir_verdict.png, helicoseir_verdict/branches.nc and the sidecar.
Quick (``ancf report --quick``, CI): 6 elements, mode 1 only.

Run: python reports/helicoseir_verdict.py [--quick] [--out DIR]
"""

from __future__ import annotations

import textwrap

import numpy as np
from _common import parse_args, plt, save_figure, write_sidecar

from ancf_core.scenes import get_scene
from helicoseir_study.chain import ChainParameters
from helicoseir_study.damped_stability import DampingModels
from helicoseir_study.results import write_dataset
from helicoseir_study.study import StudyOptions, run_study


def main() -> None:
    args = parse_args(__doc__.splitlines()[0])
    quick = args.quick
    eta = float(get_scene("helicoseir").parameter("eta").default)  # [s]
    models = DampingModels(eta=eta)
    params = ChainParameters(n_elements=6 if quick else 20)
    options = StudyOptions(modes=(1,) if quick else (1, 2, 3), damping=models)
    ds = run_study(params, options)
    stem = "helicoseir_verdict_quick" if quick else "helicoseir_verdict"
    write_dataset(ds, args.out / stem / "branches.nc")

    scale = float(ds.attrs["omega_scale"])
    fig, (ax, ax_g) = plt.subplots(
        2, 1, figsize=(6.6, 6.4), sharex=True, gridspec_kw={"height_ratios": [2, 1]}
    )
    counts = []
    for b in range(ds.sizes["branch"]):
        sub = ds.isel(branch=b)
        n = int(sub.n_points)
        if n == 0:
            continue
        mode = int(sub["mode"])
        w = sub.omega.values[:n] / scale
        r = sub.free_end_radius.values[:n] / params.length
        stable = sub.stable_damped.values[:n]
        color = f"C{mode}"
        name = "straight chain" if mode == 0 else f"branch {mode}"
        counts.append((name, int(np.sum(stable == 1)), n))
        for flag, ls in ((1, "-"), (0, "--")):
            y = np.where(stable == flag, r, np.nan)
            ax.plot(w, y, ls=ls, color=color, lw=1.8)
        ax.plot([], [], color=color, lw=1.8, label=name)
        growth = sub.max_growth_rate_damped.values[:n]
        bad = stable == 0
        if np.any(bad):
            ax_g.semilogy(w[bad], growth[bad], "o", ms=3, color=color)
    ax.plot([], [], "k-", label="stable (damped 3D)")
    ax.plot([], [], "k--", label="unstable: a 3D mode grows")
    ax.set_ylabel("free-end radius / L")
    ax.set_title("Rotating chain: which shapes hold (one verdict)", fontsize=10)
    verdict = textwrap.fill(f"Verdict: {models.verdict}, eta = {eta:g} s", 52)
    ax.legend(
        fontsize=7,
        title=verdict,
        title_fontsize=7,
        loc="center right",
        alignment="left",
    )
    ax_g.set_xlabel("omega / sqrt(g / L)")
    ax_g.set_ylabel("growth rate [s-1]")
    save_figure(fig, args.out / f"{stem}.png")

    straight = ds.isel(branch=0)
    n0 = int(straight.n_points)
    w1 = float(ds.attrs["bifurcation_omega"][0]) / scale
    table = "; ".join(f"{name}: {k} of {n} points stable" for name, k, n in counts)
    w = straight.omega.values[:n0] / scale
    flags = straight.stable_damped.values[:n0]
    below, above = flags[w < w1], flags[w > w1]
    # the undamped 3D stability of the same points above omega_1 (gyroscopic)
    undamped = straight.stable_3d.values[:n0][w > w1]
    g = straight.max_growth_rate_damped.values[:n0]
    near = g[(w > 1.05 * w1) & (w < 1.2 * w1)]
    near = near[np.isfinite(near)]
    paragraph = (
        "One verdict for the whole figure: the helicoseir scene damps by strain rate "
        f"(Kelvin-Voigt, eta = {eta:g} s), which acts in the rotating frame, so the "
        "3D stability that applies is the damped one, and gyroscopic stabilization "
        "does not count (Kelvin-Tait-Chetaev). "
        f"{table}. The straight chain is stable at {int(np.sum(below == 1))} of its "
        f"{below.size} points below omega_1 = {w1:.4f} sqrt(g/L) and unstable at "
        f"{int(np.sum(above == 0))} of its {above.size} points above, where its "
        f"undamped 3D stability calls {int(np.sum(undamped == 1))} of them stable "
        "(gyroscopic stabilization)"
        + (
            f"; growth rates {np.min(near):.2g} to {np.max(near):.2g} s-1 between 1.05 "
            "and 1.2 omega_1 (the Jeffcott rotor's internal-damping instability, "
            "tests/helicoseir_study/test_damped_stability.py). "
            if near.size
            else ". "
        )
        + "Air drag, damping in the inertial frame, would keep the gyroscopic "
        "stabilization (and with both, the straight chain holds up to "
        "omega_1 (1 + c_e / c_i))."
    )
    write_sidecar(
        args.out,
        "helicoseir_verdict",  # the script's name in both modes (ancf report)
        [
            {
                "file": f"{stem}.png",
                "title": "Which shapes the experiment can hold (damped 3D stability)",
                "paragraph": paragraph,
            }
        ],
        order=21,
    )
    print(paragraph)


if __name__ == "__main__":
    main()
