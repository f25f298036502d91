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
from _common import HERE, parse_args, plt, save_figure, write_sidecar

from helicoseir_study.chain import ChainParameters
from helicoseir_study.results import write_dataset
from helicoseir_study.two_parameter import (
    TwoParameterOptions,
    follow_branch_point_curves,
)

L, MU, G = 1.0, 1.0, 9.81  # [m], [kg m-1], [m s-2]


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
    sweep_file = HERE / "sweep_bifurcation" / "sweep.nc"
    sweep = None
    if not quick and sweep_file.exists():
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
    w1_soft = float(first.omega_scaled.values[0])
    kol1 = float(first.kolodner_omega_scaled)
    paragraph = (
        f"Branch points omega_n of the straight hanging chain ({n_elements} ANCF "
        f"elements, EA = 1e4 mu g L) as curves over EI / (mu g L^3) = {lo:.0e} .. "
        f"{hi:.0e}: `ancf helicoseir --two-parameter EI=START:STOP` continues the "
        "branch point's defining system [(K - omega^2 M P) phi = 0, l . phi = 1] in "
        f"(omega, ln EI) by pseudo-arclength, {int(ds.attrs['newton_iterations'])} "
        f"Newton iterations in {wall:.1f} s for all modes. At the soft end omega_1 = "
        f"{w1_soft:.5f} sqrt(g / L) against Kolodner's {kol1:.5f} (the chain "
        "stretches: O(mu g L / EA) = 1e-4); bending stiffness raises the higher "
        "modes first."
    )
    if sweep is not None:
        paragraph += (
            " The markers are the Dask sweep's 13 separate studies "
            "(reports/sweep_bifurcation.py, same chain): they lie on the curves "
            "(tests/helicoseir_study/test_two_parameter.py: within 1e-6)."
        )
    write_sidecar(
        args.out,
        name,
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
