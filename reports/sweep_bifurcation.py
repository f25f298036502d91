"""The first three bifurcation points of the rotating chain against bending stiffness.

A sweep (``ancf_core.sweep.run_sweep``, study ``helicoseir`` with ``branches=0``: the
branch points omega_n of the straight hanging chain only) over EI / (mu g L^3) from 1e-5
to 1e-2, three decades, on a LocalCluster of 2 workers.  The store is
``sweep_bifurcation/``; every run computes its points afresh in
``sweep_bifurcation.partial/`` and puts it in place of the old store when complete (an
interrupted run's partial store is resumed by the next run at the same clean commit, and
discarded otherwise: ``fresh_store``); the figure is drawn from its ``sweep.nc``.  The limit of a perfectly flexible chain is Kolodner's
string, omega_n = (j0_n / 2) sqrt(g / L), drawn as dashed lines.  Quick: 4 points,
8 elements.

Run: python reports/sweep_bifurcation.py [--quick] [--out DIR]
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import xarray as xr
from _common import git_commit, parse_args, plt, save_figure, write_sidecar

from ancf_core.atomic import write_text
from ancf_core.cli.sweep_studies import STUDIES
from ancf_core.sweep import run_sweep

L, MU, G = 1.0, 1.0, 9.81  # [m], [kg m-1], [m s-2]


#: Branch points "tend to" Kolodner's values when the softest chain's are within this
#: relative distance of them.
KOLODNER_RTOL = 0.01


def trend_text(ds: xr.Dataset, x: np.ndarray, scale: float) -> str:
    """Say, from the data, how far the branch points are from Kolodner's at the softest
    and the stiffest chain, and which mode bending raises most."""
    soft, stiff = int(np.argmin(x)), int(np.argmax(x))
    rel_soft, rel_stiff = [], []
    for n in (1, 2, 3):
        w = ds.bifurcation_omega.sel(bifurcation=n).values / scale
        kol = float(ds.kolodner_omega.sel(bifurcation=n).values[0]) / scale
        rel_soft.append(w[soft] / kol - 1)
        rel_stiff.append(w[stiff] / kol - 1)
    soft_txt = ", ".join(f"{100 * r:+.2f}%" for r in rel_soft)
    stiff_txt = ", ".join(f"{100 * r:+.1f}%" for r in rel_stiff)
    tends = all(abs(r) < KOLODNER_RTOL for r in rel_soft)
    order = np.all(np.diff(rel_stiff) > 0)
    return (f"At EI / (mu g L^3) = {x[soft]:.0e} omega_1..3 are {soft_txt} from "
            f"Kolodner's ({'within' if tends else 'not all within'} "
            f"{100 * KOLODNER_RTOL:.0f}%); at {x[stiff]:.0e} {stiff_txt}"
            + (": bending stiffness raises the higher modes more." if order else "."))


def fresh_store(store: Path) -> Path:
    """Return the partial store this run computes into, beside ``store``.

    A partial store left by an interrupted run is resumed only when it was begun at this
    same clean commit (the file ``<store>.partial.commit`` beside it); otherwise it is
    discarded, so the figure's points are all made by the commit its sidecar names.
    """
    partial = store.with_name(store.name + ".partial")
    mark = store.with_name(store.name + ".partial.commit")
    here = git_commit()
    begun = mark.read_text().strip() if mark.is_file() else ""
    if partial.exists() and (here["dirty"] or begun != here["commit"]):
        shutil.rmtree(partial)
    if not partial.exists():
        write_text(mark, here["commit"] + "\n")
    return partial


def replace_store(partial: Path, store: Path) -> None:
    """Put the completed ``partial`` store in place of ``store`` (the old one removed)."""
    old = store.with_name(store.name + ".old")
    if old.exists():
        shutil.rmtree(old)
    if store.exists():
        store.rename(old)
    partial.rename(store)
    store.with_name(store.name + ".partial.commit").unlink(missing_ok=True)
    if old.exists():
        shutil.rmtree(old)


def main() -> None:
    args = parse_args(__doc__.splitlines()[0])
    quick = args.quick
    ratios = np.geomspace(1e-5, 1e-2, 4 if quick else 13)
    fixed = {
        "branches": 0,
        "n_elements": 8 if quick else 14,
        "length": L,
        "mu": MU,
        "gravity": G,
        "EA": 1e4 * MU * G * L,  # [N]: the study's default, stated in the caption
        # Past omega_3 of the stiffest chain (about 7.6 sqrt(g / L) at 1e-3, more
        # at 1e-2): the continuation stops at omega_max.
        "omega_max": 12.0 * np.sqrt(G / L),
    }
    store = args.out / ("sweep_bifurcation_quick" if quick else "sweep_bifurcation")
    partial = fresh_store(store)
    result = run_sweep(
        STUDIES["helicoseir"],
        {"EI": [float(r * MU * G * L**3) for r in ratios]},
        partial,
        fixed,
        workers=2,
    )
    replace_store(partial, store)
    computed = int(result.attrs["n_computed"])
    with xr.open_dataset(store / "sweep.nc", engine="h5netcdf") as f:
        ds = f.load()
    scale = np.sqrt(G / L)
    x = ds.EI.values / (MU * G * L**3)
    fig, ax = plt.subplots(figsize=(6.0, 4.0))
    colors = ("C0", "C1", "C2")
    for n, color in zip((1, 2, 3), colors, strict=True):
        w = ds.bifurcation_omega.sel(bifurcation=n).values / scale
        ax.semilogx(x, w, "o-", color=color, ms=4, label=f"omega_{n} (ANCF chain)")
        kol = float(ds.kolodner_omega.sel(bifurcation=n).values[0]) / scale
        ax.axhline(
            kol,
            color=color,
            ls="--",
            lw=0.9,
            label=f"Kolodner string, j0_{n}/2 = {kol:.4f}",
        )
    failed = ds.status.values != "completed"
    if failed.any():
        ax.plot(x[failed], np.zeros(failed.sum()), "kx", label="failed point")
    ax.set_xlabel("EI / (mu g L^3)")
    ax.set_ylabel("omega_n / sqrt(g / L)")
    ax.set_title("First three bifurcation points of the rotating chain")
    ax.legend(fontsize=7, loc="upper left")
    name = "sweep_bifurcation_quick.png" if quick else "sweep_bifurcation.png"
    save_figure(fig, args.out / name)
    write_sidecar(
        args.out,
        "sweep_bifurcation",
        [
            {
                "file": name,
                "title": "Bifurcation points against bending stiffness (sweep on Dask)",
                "paragraph": (
                    f"Branch points omega_1..3 of the straight hanging chain "
                    f"({fixed['n_elements']} ANCF elements, EA = "
                    f"{fixed['EA'] / (MU * G * L):.0e} mu g L) for "
                    f"EI / (mu g L^3) from {ratios[0]:.0e} to {ratios[-1]:.0e} "
                    f"({ratios.size} points, "
                    + ("all computed by this run" if computed == ratios.size else
                       f"{computed} computed by this run, the others read from its store")
                    + "; one Dask task each, `ancf sweep "
                    "helicoseir --set branches=0 --grid EI=...`), against Kolodner's "
                    "inextensible-string values (j0_n / 2) sqrt(g / L) (dashed). "
                    + trend_text(ds, x, scale)
                ),
            }
        ],
        order=60,
    )
    for n in (1, 2, 3):
        w = ds.bifurcation_omega.sel(bifurcation=n).values / scale
        print(f"omega_{n} / sqrt(g/L):", " ".join(f"{v:.4f}" for v in w))


if __name__ == "__main__":
    main()
