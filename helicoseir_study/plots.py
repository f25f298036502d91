"""Figures of the helicoseir study, drawn from its Dataset only (no physics here).

* :func:`plot_bifurcation_diagram`: free-end radius / L against omega / sqrt(g / L);
  stable (in-plane) solid, unstable dashed; points unstable in 3D crossed; located
  branch points marked; Kolodner's Bessel-zero values j0_n / 2 as reference ticks.
* :func:`plot_shapes`: shapes in the rotating plane along each nontrivial branch.

Matplotlib's object API with the Agg canvas: no pyplot state, no display, and fixed
metadata so that the same Dataset gives the same file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ancf_core.atomic import atomic_path

COLORS = (
    "0.3",
    "tab:blue",
    "tab:orange",
    "tab:green",
    "tab:red",
    "tab:purple",
    "tab:brown",
    "tab:pink",
)
_METADATA = {"Software": "ancfkit helicoseir_study.plots"}


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(fig)
    with atomic_path(path) as tmp:  # no half-written figure on a crash
        fig.savefig(tmp, dpi=130, metadata=_METADATA, bbox_inches="tight")
    return path


def _segments(stable: np.ndarray) -> list[tuple[int, int, bool]]:
    """Return (start, stop, stable) runs; neighbouring runs share their end point."""
    runs = []
    start = 0
    for i in range(1, stable.size + 1):
        if i == stable.size or stable[i] != stable[start]:
            runs.append((start, min(i + 1, stable.size), bool(stable[start])))
            start = i
    return runs


def plot_bifurcation_diagram(
    ds: xr.Dataset, path: str | Path, quantity: str = "free_end_radius"
) -> Path:
    """Draw the bifurcation diagram of a study Dataset into ``path`` (PNG)."""
    if quantity not in ds:
        raise ValueError(
            f"plot_bifurcation_diagram: no variable {quantity!r} in the Dataset"
        )
    L = float(ds.attrs["chain_length"])
    scale = float(ds.attrs["omega_scale"])
    fig = Figure(figsize=(7.0, 4.6))
    ax = fig.add_subplot()
    _plot_branches(ax, ds, quantity, L, scale)
    if "stable_3d" in ds:
        _plot_unstable_3d(ax, ds, quantity, L, scale)
    xmax = _plot_branch_points(ax, ds, scale)
    inertial = str(ds.attrs.get("study_frame", "rotating")) == "inertial"
    kind = "3D, Floquet" if inertial else "in plane"
    ax.plot([], [], "k-", label=f"stable ({kind})")
    ax.plot([], [], "k--", label=f"unstable ({kind})")
    ax.set_xlabel(r"$\omega / \sqrt{g/L}$")
    ax.set_ylabel(f"{quantity.replace('_', ' ')} / L")
    ax.set_xlim(0, xmax * 1.02)
    ax.set_ylim(-0.03, 1.05)
    ax.grid(alpha=0.3)
    # right of the rising first branch and below its plateau: the empty part of the plot
    ax.legend(fontsize=7, loc="center right", framealpha=0.9)
    if inertial:
        # below the axes (saved with bbox_inches="tight"), not over the branches
        ax.text(
            0.0,
            -0.17,
            "Stability: Floquet multipliers of the 3D flow over one revolution "
            "(gyroscopic coupling included); the rotating-frame figure's 'in plane'\n"
            "criterion (planar stiffness only) is another notion and can differ, e.g. "
            "for the straight chain. Each branch starts where shooting started it:\n"
            "at a branch point the fixed-point problem is singular.",
            transform=ax.transAxes,
            ha="left",
            va="top",
            fontsize=7,
            color="0.25",
        )
    ax.set_title(_diagram_title(ds, L, inertial), fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


def _plot_branches(ax, ds: xr.Dataset, quantity: str, L: float, scale: float) -> None:
    """Draw each branch, stable runs solid and unstable ones dashed."""
    for b in range(ds.sizes["branch"]):
        sub = ds.isel(branch=b)
        n = int(sub["n_points"])
        if n == 0:
            continue
        mode = int(sub["mode"])
        w = sub["omega"].values[:n] / scale
        r = sub[quantity].values[:n] / L
        stable = sub["stable"].values[:n] == 1
        color = COLORS[mode % len(COLORS)]
        label = "straight chain" if mode == 0 else f"branch {mode}"
        for i0, i1, st in _segments(stable):
            ax.plot(
                w[i0:i1],
                r[i0:i1],
                color=color,
                ls="-" if st else "--",
                lw=1.8,
                label=label,
            )
            label = None


def _plot_unstable_3d(
    ax, ds: xr.Dataset, quantity: str, L: float, scale: float
) -> None:
    """Cross the nontrivial points unstable against 3D motion (gyroscopic, undamped)."""
    label3 = "unstable in 3D (gyroscopic)"
    for b in range(ds.sizes["branch"]):
        sub = ds.isel(branch=b)
        n = int(sub["n_points"])
        bad = (sub["stable_3d"].values[:n] == 0) & (int(sub["mode"]) > 0)
        if np.any(bad):
            ax.plot(
                sub["omega"].values[:n][bad] / scale,
                sub[quantity].values[:n][bad] / L,
                "x",
                color="crimson",
                ms=5,
                label=label3,
            )
            label3 = None


def _plot_branch_points(ax, ds: xr.Dataset, scale: float) -> float:
    """Mark the located branch points and tick Kolodner's values; return the largest
    omega / sqrt(g / L) of the Dataset."""
    bif = np.atleast_1d(ds.attrs["bifurcation_omega"]) / scale
    ax.plot(
        bif,
        np.zeros_like(bif),
        "o",
        mfc="white",
        mec="k",
        ms=6,
        zorder=5,
        label="located branch points",
    )
    kol = np.atleast_1d(ds.attrs["kolodner_omega"]) / scale
    xmax = float(np.nanmax(ds["omega"].values)) / scale
    for k, w in enumerate(kol[kol <= 1.02 * xmax]):
        # Kolodner's value as a tick on the axis, its label rotated above the tick so
        # that it names the tick and not the located point beside it
        ax.axvline(w, ymin=0, ymax=0.06, color="k", lw=1.2)
        ax.text(
            w,
            0.07,
            f"$j_{{0,{k + 1}}}/2$ = {w:.2f}",
            transform=ax.get_xaxis_transform(),
            ha="center",
            va="bottom",
            rotation=90,
            fontsize=7,
        )
    return xmax


def _diagram_title(ds: xr.Dataset, L: float, inertial: bool) -> str:
    """Return the title: model, method, frame, EI/(mu g L^3), elements, top."""
    weight = ds.attrs["chain_mu"] * ds.attrs["chain_gravity"]
    ei_ratio = ds.attrs["chain_EI"] / (weight * L**3)
    model = ds.attrs.get("chain_model", "?")
    how = f"{model} model, {ds.attrs.get('study_method', '?')}"
    if str(ds.attrs.get("study_method", "")) == "shooting":
        how += f" ({ds.attrs.get('study_frame', 'rotating')} frame)"
    if int(ds.attrs.get("study_stability_3d", 0)) and not inertial:
        how += ", 3D stability"
    return (
        f"rotating chain, {how}: EI/(mu g L^3) = {ei_ratio:.1e}, "
        f"{ds.attrs['chain_n_elements']} elements, top {ds.attrs['chain_top']}"
    )


def plot_shapes(ds: xr.Dataset, path: str | Path, per_branch: int = 6) -> Path:
    """Draw shapes (radial vs vertical, in L) at ``per_branch`` omegas per branch."""
    modes = [int(m) for m in ds["mode"].values if int(m) > 0]
    if not modes:
        raise ValueError("plot_shapes: the Dataset has no nontrivial branch")
    L = float(ds.attrs["chain_length"])
    scale = float(ds.attrs["omega_scale"])
    fig = Figure(figsize=(3.0 * len(modes), 4.2))
    axes = fig.subplots(1, len(modes), squeeze=False, sharex=True, sharey=True)[0]
    for ax, mode in zip(axes, modes, strict=True):
        sub = ds.isel(branch=int(np.flatnonzero(ds["mode"].values == mode)[0]))
        n = int(sub["n_points"])
        if n == 0:
            ax.set_title(f"branch {mode}: {sub['status'].values}")
            continue
        idx = np.unique(np.linspace(0, n - 1, per_branch).round().astype(int))
        for j, i in enumerate(idx):
            r = sub["position"].values[i] / L
            shade = 0.25 + 0.75 * j / max(len(idx) - 1, 1)
            ax.plot(
                r[:, 0],
                r[:, 1],
                color=COLORS[mode % len(COLORS)],
                alpha=shade,
                label=f"{float(sub['omega'].values[i]) / scale:.2f}",
            )
        ax.axvline(0, color="k", lw=0.6)
        ax.set_aspect("equal")
        ax.set_xlim(-0.6, 1.05)
        ax.set_title(f"branch {mode}", fontsize=10)
        ax.set_xlabel("radial / L")
        ax.legend(title=r"$\omega/\sqrt{g/L}$", fontsize=7, title_fontsize=7)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("vertical / L")
    fig.tight_layout()
    return _save(fig, path)
