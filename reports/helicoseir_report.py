"""The helicoseir study: branches, bifurcation diagram and shapes (issue 5).

Runs the default study (2D ANCF beam in the rotating plane, 20 elements, EA = 1e4 mu g L,
EI = 1e-4 mu g L^3, pinned top; modes 1-3 to omega = 5 sqrt(g/L); direct method; 3D
gyroscopic stability of every planar shape), the same as ``ancf helicoseir -o
reports/helicoseir/branches.nc``, and draws its figures from the Dataset.  ``--quick``
follows modes 1-2 on 10 elements.
"""

from __future__ import annotations

import json

import numpy as np
from _common import parse_args, write_sidecar

from helicoseir_study.chain import ChainParameters
from helicoseir_study.plots import plot_bifurcation_diagram, plot_shapes
from helicoseir_study.results import write_dataset
from helicoseir_study.study import StudyOptions, run_study, study_summary


def main() -> None:
    args = parse_args(__doc__)
    out = args.out / "helicoseir"
    params = ChainParameters(n_elements=10) if args.quick else ChainParameters()
    options = StudyOptions(modes=(1, 2)) if args.quick else StudyOptions()
    ds = run_study(params, options)
    write_dataset(ds, out / "branches.nc")
    plot_bifurcation_diagram(ds, out / "bifurcation.png")
    plot_shapes(ds, out / "shapes.png")
    summary = study_summary(ds)
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    scale = float(ds.attrs["omega_scale"])
    located = np.asarray(ds.attrs["bifurcation_omega"]) / scale
    kol = np.asarray(ds.attrs["kolodner_omega"])[: located.size] / scale
    table = ", ".join(f"{w:.4f} (Kolodner {k:.4f})" for w, k in zip(located, kol))
    write_sidecar(
        args.out,
        "helicoseir",
        [
            {
                "file": "helicoseir/bifurcation.png",
                "title": "Rotating chain: bifurcation diagram",
                "paragraph": (
                    "Free-end radius against omega / sqrt(g/L) for the straight chain and the "
                    "nontrivial planar branches born at its branch points; solid stable, dashed "
                    "unstable against in-plane perturbations; circles the located branch "
                    f"points ({table}); ticks Kolodner's j0_n / 2 for the inextensible string. "
                    "Bending stiffness shifts the higher branch points up."
                ),
            },
            {
                "file": "helicoseir/shapes.png",
                "title": "Rotating chain: shapes along each branch",
                "paragraph": (
                    "Planar shapes in the rotating plane at six speeds along each "
                    "branch; branch k crosses the axis k - 1 times (Kolodner)."
                ),
            },
        ],
        order=20,
    )


if __name__ == "__main__":
    main()
