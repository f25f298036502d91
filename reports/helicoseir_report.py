"""Helicoseir: bifurcation diagram and shapes of the rotating chain (the main study).

Runs ``ancf helicoseir`` (continuation of the quasi-equilibria versus omega, branch
switching at the located bifurcation points, stability) and writes the Dataset and the
two figures under ``helicoseir/``.  Full mode runs the command's default
(inertial-frame shooting of the 3D chain, minutes of CPU); quick mode (``--quick``, CI)
adds ``QUICK_ARGS``: the direct method (the default's cross-check, seconds) on a coarser
chain and two modes.  The caption names the method, model, mesh and modes from the
Dataset's attributes.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import xarray as xr
from _common import check, parse_args, write_json, write_sidecar

#: ``ancf helicoseir`` arguments of the quick (CI) run: seconds instead of minutes
QUICK_ARGS = ("--method", "direct", "--modes", "1", "2", "--set", "n_elements=10")


def main():
    args = parse_args(__doc__)
    out = args.out / "helicoseir"
    out.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-m", "ancf_core.cli", "helicoseir", "--quiet", "--json",
           "-o", str(out / "branches.nc"), "--plot", str(out / "bifurcation.png"),
           "--plot-shapes", str(out / "shapes.png")]
    if args.quick:
        cmd += list(QUICK_ARGS)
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
        how = method_text(ds.attrs, ds["stable"].attrs.get("long_name", "stable"),
                          unstable_3d_points(ds), args.quick)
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
                     "axis") + f" ({counts}). {how} Data: {nc}.")
    write_sidecar(args.out, "helicoseir_report", [
        {"file": "helicoseir/bifurcation.png", "title": "Helicoseir bifurcation diagram",
         "paragraph": "Free-end radius of the rotating chain's quasi-equilibria against "
                      "omega / sqrt(g/L): the straight chain (mode 0) and the planar "
                      "branches born at the located bifurcation points, stable solid, "
                      "unstable dashed; ticks mark Kolodner's string values "
                      "(j0_n / 2). Located omega_n / sqrt(g/L): " + ", ".join(pairs)
                      + f". {how} Data: {nc}.", "checks": checks},
        {"file": "helicoseir/shapes.png", "title": "Helicoseir shapes along each branch",
         "paragraph": shape_text},
    ], order=10)


def unstable_3d_points(ds) -> int:
    """Return how many points of the nontrivial branches ``stable_3d`` marks unstable in
    3D (the crosses of the bifurcation diagram; 0 without ``stable_3d``)."""
    if "stable_3d" not in ds:
        return 0
    n = ds["n_points"].values
    return int(sum(np.sum(ds["stable_3d"].values[b, :int(n[b])] == 0)
                   for b in range(ds.sizes["branch"]) if int(ds["mode"].values[b]) > 0))


def method_text(attrs, stable_name: str, crosses_3d: int, quick: bool) -> str:
    """Return the caption's sentence naming the study's method, model, mesh and modes
    (the Dataset's attributes ``study_method``, ``study_frame``, ``chain_model``,
    ``chain_n_elements``, ``study_modes``) and what "stable" means there (the long
    name of ``stable`` without its flag values; ``crosses_3d``: the number of points
    drawn as crosses, unstable in 3D by ``stable_3d``)."""
    method, frame = attrs.get("study_method"), attrs.get("study_frame")
    if method == "shooting" and frame == "inertial":
        how = ("inertial-frame shooting of the unmodified 3D chain over one "
               "revolution (the default of `ancf helicoseir`; branch points located "
               "by the direct method)")
    elif method == "shooting":
        how = "shooting of the rotating-frame flow (`--frame rotating`)"
    else:
        how = ("the direct method (equilibria in the rotating frame, `--method "
               "direct`: the default's cross-check)")
    modes = ", ".join(str(int(m)) for m in np.atleast_1d(attrs.get("study_modes", [])))
    stable_name = re.sub(r"\s*\(1\) or not \(0\)$", "", stable_name)
    text = (f"Method: {how}; {attrs.get('chain_model')} model, "
            f"{int(attrs.get('chain_n_elements'))} elements, modes {modes}; solid: "
            f"{stable_name}" + (f"; crosses: the {crosses_3d} points unstable in 3D "
                                "(gyroscopic, undamped)" if crosses_3d else "") + ".")
    if quick:
        text += (f" Quick run (`--quick`: `{' '.join(QUICK_ARGS)}`), seconds; the "
                 "full run takes the default, minutes.")
    return text


if __name__ == "__main__":
    main()
