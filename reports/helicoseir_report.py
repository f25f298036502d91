"""Helicoseir: bifurcation diagram and shapes of the rotating chain (the main study).

Runs ``ancf helicoseir`` (continuation of the quasi-equilibria versus omega, branch
switching at the located bifurcation points, stability) and writes the Dataset and the
two figures under ``helicoseir/``; quick mode uses a coarser chain and two modes.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import xarray as xr
from _common import check, parse_args, write_json, write_sidecar


def main():
    args = parse_args(__doc__)
    out = args.out / "helicoseir"
    out.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-m", "ancf_core.cli", "helicoseir", "--quiet", "--json",
           "-o", str(out / "branches.nc"), "--plot", str(out / "bifurcation.png"),
           "--plot-shapes", str(out / "shapes.png")]
    if args.quick:
        cmd += ["--modes", "1", "2", "--set", "n_elements=10"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        sys.stderr.write(proc.stderr)
        raise SystemExit(proc.returncode)
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    write_json(out / "summary.json", summary)
    nc = "helicoseir/branches.nc"
    with xr.open_dataset(out / "branches.nc") as ds:
        w = np.atleast_1d(ds.attrs["bifurcation_omega"])
        k = np.atleast_1d(ds.attrs["kolodner_omega"])
        scale = float(ds.attrs["omega_scale"])
        crossings = []
        for b in range(ds.sizes["branch"]):
            mode = int(ds["mode"].values[b])
            n = int(ds["n_points"].values[b])
            if mode > 0 and n > 0:
                c = ds["n_axis_crossings"].values[b, :n]
                crossings.append((mode, int(np.sum(c == mode - 1)), n))
    checks, pairs = [], []
    for i, (a, b) in enumerate(zip(w, k, strict=False)):
        ta, tb = f"{a / scale:.4f}", f"{b / scale:.4f}"
        pairs.append(f"{ta} (Kolodner {tb})")
        checks += [check(nc, f"attrs.bifurcation_omega[{i}]", a / scale, text=ta,
                         per="attrs.omega_scale"),
                   check(nc, f"attrs.kolodner_omega[{i}]", b / scale, text=tb,
                         per="attrs.omega_scale")]
    agree = all(m == n for _, m, n in crossings)
    counts = "; ".join(f"branch {mode}: {m} of {n} points with {mode - 1}"
                       for mode, m, n in crossings)
    shape_text = ("Chain shapes in the rotating plane along each nontrivial branch: "
                  + ("every point of branch n has n - 1 crossings of the axis, as "
                     "Kolodner's string" if agree else
                     "not every point of branch n has Kolodner's n - 1 crossings of the "
                     "axis") + f" ({counts}). Data: {nc}.")
    write_sidecar(args.out, "helicoseir_report", [
        {"file": "helicoseir/bifurcation.png", "title": "Helicoseir bifurcation diagram",
         "paragraph": "Free-end radius of the rotating chain's quasi-equilibria against "
                      "omega / sqrt(g/L): the straight chain (mode 0) and the planar "
                      "branches born at the located bifurcation points, stable solid, "
                      "unstable dashed; ticks mark Kolodner's string values "
                      "(j0_n / 2). Located omega_n / sqrt(g/L): " + ", ".join(pairs)
                      + f". Data: {nc}.", "checks": checks},
        {"file": "helicoseir/shapes.png", "title": "Helicoseir shapes along each branch",
         "paragraph": shape_text},
    ], order=10)


if __name__ == "__main__":
    main()
