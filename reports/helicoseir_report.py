"""Helicoseir: bifurcation diagram and shapes of the rotating chain (the main study).

Runs ``ancf helicoseir`` (continuation of the quasi-equilibria versus omega, branch
switching at the located bifurcation points, stability) and writes the Dataset and the
two figures under ``helicoseir/``; quick mode uses a coarser chain and two modes.
"""

from __future__ import annotations

import json
import subprocess
import sys

from _common import parse_args, write_sidecar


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
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    w = summary["bifurcation_omega"]
    k = summary.get("kolodner_omega", [])
    scale = summary.get("omega_scale", 1.0)
    pairs = ", ".join(f"{a / scale:.4f} (Kolodner {b / scale:.4f})"
                      for a, b in zip(w, k, strict=False))
    write_sidecar(args.out, "helicoseir_report", [
        {"file": "helicoseir/bifurcation.png", "title": "Helicoseir bifurcation diagram",
         "paragraph": "Free-end radius of the rotating chain's quasi-equilibria against "
                      "omega / sqrt(g/L): the straight chain (mode 0) and the planar "
                      "branches born at the located bifurcation points, stable solid, "
                      "unstable dashed; ticks mark Kolodner's string values "
                      "(j0_n / 2). Located omega_n / sqrt(g/L): " + pairs + "."},
        {"file": "helicoseir/shapes.png", "title": "Helicoseir shapes along each branch",
         "paragraph": "Chain shapes in the rotating plane along each nontrivial branch: "
                      "branch n has n - 1 crossings of the axis (Kolodner). Data: "
                      "helicoseir/branches.nc."},
    ], order=10)


if __name__ == "__main__":
    main()
