"""Branch points of the rotating chain as curves against bending stiffness.

``ancf helicoseir --two-parameter EI=START:STOP`` (public function
``helicoseir_study.two_parameter.follow_branch_point_curves``): one pseudo-arclength
continuation per mode of the branch point's defining system in (omega, ln EI), over
EI / (mu g L^3) = 1e-6 .. 1e-1 (five decades), on the 14-element chain of the Dask sweep
(reports/sweep_bifurcation.py), whose 13 separate studies are drawn on top as markers.
Kolodner's limit of the perfectly flexible, inextensible string, omega_n =
(j0_n / 2) sqrt(g / L), is dashed.  Writes helicoseir_two_parameter.png, the curves
helicoseir_two_parameter/curves.nc and the sidecar (with the commit).
Quick: modes 1-2, 8 elements, three decades, no sweep markers.

Run: python reports/helicoseir_two_parameter.py [--quick] [--out DIR]
"""

from __future__ import annotations

import time

import numpy as np
import xarray as xr
from scipy.interpolate import CubicSpline
from _common import HERE, parse_args, plt, save_figure, write_sidecar

from helicoseir_study.chain import ChainParameters
from helicoseir_study.results import write_dataset
from helicoseir_study.two_parameter import (
    TwoParameterOptions,
    follow_branch_point_curves,
)

L, MU, G = 1.0, 1.0, 9.81  # [m], [kg m-1], [m s-2]


def rise_text(ds: xr.Dataset, modes) -> str:
    """Say, from the curves, how much each branch point rises over Kolodner's value at
    the stiff end, and whether bending raises the higher modes more."""
    rise = []
    for mode in modes:
        sub = ds.sel(mode=mode)
        n = int(sub.n_points)
        stiff = int(np.argmax(sub.EI_ratio.values[:n]))
        rise.append((float(sub.EI_ratio.values[stiff]),
                     float(sub.omega_scaled.values[stiff])
                     / float(sub.kolodner_omega_scaled) - 1))
    txt = ", ".join(f"omega_{m} {100 * r:+.1f}% at {x:.0e}"
                    for m, (x, r) in zip(modes, rise, strict=True))
    higher_more = bool(np.all(np.diff([r for _, r in rise]) > 0))
    return (f"at the stiff end, over Kolodner's: {txt}"
            + (" (bending stiffness raises the higher modes more)" if higher_more else ""))


def sweep_text(ds: xr.Dataset, modes, sweep: xr.Dataset, weight: float) -> str:
    """Say how far the sweep's separate studies lie from the curves (interpolated in
    ln EI on each curve)."""
    x = sweep.EI.values / weight
    worst = 0.0
    for mode in modes:
        sub = ds.sel(mode=mode)
        n = int(sub.n_points)
        xs, ws = np.log(sub.EI_ratio.values[:n]), sub.omega_scaled.values[:n]
        order = np.argsort(xs)
        inside = (x >= sub.EI_ratio.values[:n].min()) & (x <= sub.EI_ratio.values[:n].max())
        w_curve = CubicSpline(xs[order], ws[order])(np.log(x[inside]))
        w_sweep = sweep.bifurcation_omega.sel(bifurcation=mode).values[inside] / np.sqrt(
            G / L)
        if w_sweep.size:
            worst = max(worst, float(np.nanmax(np.abs(w_sweep / w_curve - 1))))
    return (f"The markers are the Dask sweep's {x.size} separate studies "
            "(reports/sweep_bifurcation.py, same chain): at most "
            f"{worst:.1e} relative from the curves (cubic spline through each curve's "
            "points in ln EI).")


def main() -> None:
    args = parse_args(__doc__.splitlines()[0])
    quick = args.quick
    n_elements = 8 if quick else 14
    lo, hi = (1e-4, 1e-1) if quick else (1e-6, 1e-1)
    modes = (1, 2) if quick else (1, 2, 3)
    weight = MU * G * L**3
    params = ChainParameters(
        length=L, mu=MU, gravity=G, EA=1e4 * MU * G * L, n_elements=n_elements
    )
    t0 = time.perf_counter()
    ds = follow_branch_point_curves(
        params, TwoParameterOptions("EI", lo * weight, hi * weight, modes=modes)
    )
    wall = time.perf_counter() - t0
    name = "helicoseir_two_parameter_quick" if quick else "helicoseir_two_parameter"
    write_dataset(ds, args.out / name / "curves.nc")
    # the sweep of this report run (reports/sweep_bifurcation.py runs first), else the
    # committed one
    sweep_file = next((d / "sweep_bifurcation" / "sweep.nc" for d in (args.out, HERE)
                       if (d / "sweep_bifurcation" / "sweep.nc").exists()), None)
    sweep = None
    if not quick and sweep_file is not None:
        with xr.open_dataset(sweep_file, engine="h5netcdf") as f:
            sweep = f.load()

    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    colors = ("C0", "C1", "C2")
    for mode, color in zip(modes, colors, strict=False):
        sub = ds.sel(mode=mode)
        n = int(sub.n_points)
        ax.semilogx(
            sub.EI_ratio.values[:n],
            sub.omega_scaled.values[:n],
            "-",
            color=color,
            lw=1.4,
            label=f"omega_{mode}: curve ({n} points, {sub.status.values})",
        )
        kol = float(sub.kolodner_omega_scaled)
        ax.axhline(
            kol, color=color, ls="--", lw=0.9, label=f"Kolodner j0_{mode}/2 = {kol:.4f}"
        )
        if sweep is not None:
            ax.plot(
                sweep.EI.values / weight,
                sweep.bifurcation_omega.sel(bifurcation=mode).values / np.sqrt(G / L),
                "o",
                mfc="none",
                color=color,
                ms=5,
                label=f"omega_{mode}: Dask sweep, one study per point",
            )
    ax.set_xlabel("EI / (mu g L^3)")
    ax.set_ylabel("omega_n / sqrt(g / L)")
    ax.set_title("Branch points of the straight rotating chain against EI")
    ax.legend(fontsize=6.5, loc="upper left")
    save_figure(fig, args.out / f"{name}.png")

    first = ds.sel(mode=1)
    n1 = int(first.n_points)
    soft = int(np.argmin(first.EI_ratio.values[:n1]))
    w1_soft = float(first.omega_scaled.values[soft])
    kol1 = float(first.kolodner_omega_scaled)
    stretch = MU * G * L / params.EA
    paragraph = (
        f"Branch points omega_n of the straight hanging chain ({n_elements} ANCF "
        f"elements, EA = {1 / stretch:.0e} mu g L) as curves over EI / (mu g L^3) = "
        f"{lo:.0e} .. "
        f"{hi:.0e}: `ancf helicoseir --two-parameter EI=START:STOP` continues the "
        "branch point's defining system [(K - omega^2 M P) phi = 0, l . phi = 1] in "
        f"(omega, ln EI) by pseudo-arclength, {int(ds.attrs['newton_iterations'])} "
        f"Newton iterations in {wall:.1f} s for all modes. At the soft end omega_1 = "
        f"{w1_soft:.5f} sqrt(g / L) at {float(first.EI_ratio.values[soft]):.0e} "
        f"against Kolodner's {kol1:.5f} (the chain stretches: mu g L / EA = "
        f"{stretch:.0e}); " + rise_text(ds, modes) + "."
    )
    if sweep is not None:
        paragraph += " " + sweep_text(ds, modes, sweep, weight)
    write_sidecar(
        args.out,
        "helicoseir_two_parameter",  # the script's name in both modes (ancf report)
        [
            {
                "file": f"{name}.png",
                "title": "Branch points as curves against bending stiffness",
                "paragraph": paragraph,
            }
        ],
        order=61,
    )
    for mode in modes:
        sub = ds.sel(mode=mode)
        n = int(sub.n_points)
        print(
            f"omega_{mode} / sqrt(g/L): {sub.omega_scaled.values[0]:.5f} at "
            f"{sub.EI_ratio.values[0]:.0e} -> {sub.omega_scaled.values[n - 1]:.5f} at "
            f"{sub.EI_ratio.values[n - 1]:.0e} ({sub.status.values})"
        )


if __name__ == "__main__":
    main()
