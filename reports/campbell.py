"""Campbell diagrams: frequencies at hub speed of the rotating strip and the helicoseir.

``ancf modes SCENE --spin OMEGA`` (public function
``ancf_core.spin_analysis.spin_modal_analysis``) at a grid of hub speeds: the modes of
the gyroscopic eigenproblem about the relative equilibrium in the co-rotating frame
(centrifugal prestress and softening, Coriolis), with the 1x, 2x, 3x per-revolution
lines f = k OMEGA / (2 pi).  The rotating strip with the scene's defaults (16
elements) but gravity off (the paper's 5 rpm marked), the helicoseir chain (defaults:
12 elements, crank radius 0.01 m, the shaft-frame formulation).  A speed where the
relative equilibrium has a growing mode is marked by a cross at growth rate / 2 pi.
Writes campbell.png, campbell/<scene>.nc and the sidecar.  Quick: 6 speeds each.

Run: python reports/campbell.py [--quick] [--out DIR]
"""

from __future__ import annotations

import numpy as np
import xarray as xr
from _common import parse_args, plt, save_figure, write_sidecar

from ancf_core.results import write_netcdf
from ancf_core.scenes import get_scene
from ancf_core.solvers.static import StaticSolveFailed
from ancf_core.spin_analysis import spin_modal_analysis

COUNT = 6
PAPER_SPEED = 5 * 2 * np.pi / 60  # 5 rpm [rad s-1]


def campbell(scene: str, params: dict, speeds: np.ndarray) -> xr.Dataset:
    """Return (spin, mode) frequencies and growth rates; NaN without an equilibrium."""
    freq = np.full((speeds.size, COUNT), np.nan)
    growth = np.full((speeds.size, COUNT), np.nan)
    unstable = np.zeros((speeds.size, COUNT), dtype=np.int8)
    status = []
    n_unstable = np.full(speeds.size, -1)
    for i, w in enumerate(speeds):
        try:
            ds = spin_modal_analysis(scene, params, float(w), count=COUNT)
        except StaticSolveFailed as exc:
            status.append(f"no relative equilibrium: {exc}")
            continue
        freq[i], growth[i] = ds.frequency.values, ds.growth_rate.values
        unstable[i] = ds.unstable.values
        n_unstable[i] = int(ds.attrs["n_unstable"])
        status.append("completed")
    dims = ("spin", "mode")
    return xr.Dataset(
        {
            "frequency": (
                dims,
                freq,
                {"units": "Hz", "long_name": "co-rotating frequency"},
            ),
            "growth_rate": (dims, growth, {"units": "s-1", "long_name": "Re s"}),
            "unstable": (dims, unstable, {"units": "1", "long_name": "1: Re s > 0"}),
            "status": (("spin",), np.array(status), {"long_name": "per speed"}),
            "n_unstable": (
                ("spin",),
                n_unstable,
                {"units": "1", "long_name": "growing modes in the whole spectrum"},
            ),
        },
        coords={
            "spin": ("spin", speeds, {"units": "rad s-1", "long_name": "hub speed"}),
            "mode": (
                "mode",
                np.arange(1, COUNT + 1),
                {"units": "1", "long_name": "mode"},
            ),
        },
        attrs={
            "title": f"Campbell diagram of {scene}",
            "scene": scene,
            "scene_parameters": str(params),
        },
    )


def draw(ax, ds: xr.Dataset, title: str, mark: float | None = None) -> None:
    spin = ds.spin.values
    for k in range(ds.sizes["mode"]):
        # markers only: the modes are sorted by |s| per speed, and a line would join
        # different modes where two cross
        ax.plot(spin, ds.frequency.values[:, k], "o", ms=3, color=f"C{k}")
    bad = ds.unstable.values.astype(bool)
    if bad.any():
        rows, cols = np.nonzero(bad)
        ax.plot(
            spin[rows],
            ds.growth_rate.values[rows, cols] / (2 * np.pi),
            "kx",
            ms=5,
            label="unstable: growth rate / 2 pi",
        )
    top = float(np.nanmax(ds.frequency.values))
    for n in (1, 2, 3):
        ax.plot(spin, n * spin / (2 * np.pi), "k--", lw=0.8, alpha=0.6)
        x = min(spin[-1], 2 * np.pi * 0.9 * top / n)
        ax.annotate(f"{n}x", (x, n * x / (2 * np.pi)), fontsize=7, alpha=0.8)
    if mark is not None:
        ax.axvline(mark, color="0.5", lw=0.8, ls=":", label="the paper's 5 rpm")
    ax.set_ylim(0, 1.05 * top)
    ax.set_xlabel("hub speed OMEGA [rad/s]")
    ax.set_ylabel("frequency in the co-rotating frame [Hz]")
    ax.set_title(title, fontsize=9)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, loc="upper left")


def main() -> None:
    args = parse_args(__doc__.splitlines()[0])
    n = 6 if args.quick else 21
    # Gravity off for the strip: edgewise under its own weight the thin strip is far
    # past lateral-torsional buckling (q L^3 / sqrt(EI GJ) ~ 2e5 against 12.85), so its
    # static equilibrium is unstable at every speed drawn here.
    strip = campbell("rotating_strip", {"gravity": 0.0}, np.linspace(0.0, 2.0, n))
    chain = campbell("helicoseir", {}, np.linspace(0.0, 8.0, n))
    stem = "campbell_quick" if args.quick else "campbell"
    for name, ds in (("rotating_strip", strip), ("helicoseir", chain)):
        write_netcdf(ds, args.out / stem / f"{name}.nc")
    fig, axes = plt.subplots(1, 2, figsize=(10.0, 4.2))
    draw(axes[0], strip, "rotating strip (edgewise, gravity off)", PAPER_SPEED)
    crank = float(get_scene("helicoseir").parameter("attachment_radius").default)  # [m]
    draw(axes[1], chain, f"helicoseir chain (shaft frame, crank {crank:g} m)")
    save_figure(fig, args.out / f"{stem}.png")
    strip_gravity = spin_modal_analysis("rotating_strip", {}, PAPER_SPEED, count=2)
    n_grav = int(strip_gravity.attrs["n_unstable"])
    i5 = int(np.argmin(abs(strip.spin.values - PAPER_SPEED)))
    f_rest = strip.frequency.values[0, :2]
    f_fast = strip.frequency.values[-1, :2]
    rises = [("rises" if b > a else "falls") for a, b in zip(f_rest, f_fast, strict=True)]
    # speeds at which the chain's relative equilibrium has a growing mode (-1: none found)
    grows = chain.spin.values[chain.n_unstable.values > 0]
    chain_txt = (f"a growing mode (cross) at {grows.size} of the {chain.sizes['spin']} "
                 "speeds (" + ", ".join(f"{w:.2f}" for w in grows) + " rad/s)"
                 if grows.size else
                 f"no growing mode at the {chain.sizes['spin']} speeds drawn")
    none = int(np.sum(chain.n_unstable.values < 0))
    if none:
        chain_txt += f"; no relative equilibrium found at {none} speeds"
    paragraph = (
        "Frequencies of the gyroscopic eigenproblem about the relative equilibrium at "
        "hub speed OMEGA, in the co-rotating frame (`ancf modes SCENE --spin OMEGA`), "
        "with the 1x, 2x, 3x per-revolution lines. Rotating strip (scene defaults, "
        "gravity off; with gravity the edgewise strip's static equilibrium has "
        f"{n_grav} growing modes at 5 rpm): "
        f"the two lowest at rest {f_rest[0]:.4f} and {f_rest[1]:.4f} Hz, at "
        f"{strip.spin.values[-1]:.1f} rad/s {f_fast[0]:.4f} and {f_fast[1]:.4f} Hz "
        f"(the lowest {rises[0]}, the second {rises[1]} with the speed); nearest grid "
        f"speed to the paper's 5 rpm: {strip.spin.values[i5]:.2f} rad/s, lowest "
        f"{strip.frequency.values[i5, 0]:.4f} Hz. Helicoseir (crank radius "
        f"{crank:g} m): {chain_txt}. "
        "Verified in tests/ancf_core/test_spin_modes.py against the rotating "
        "Euler-Bernoulli beam under centrifugal tension (collocation)."
    )
    write_sidecar(
        args.out,
        "campbell",  # the script's name in both modes (ancf report looks for it)
        [{"file": f"{stem}.png", "title": "Campbell diagrams", "paragraph": paragraph}],
        order=62,
    )
    print(paragraph)


if __name__ == "__main__":
    main()
