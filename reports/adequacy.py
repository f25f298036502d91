"""Model adequacy: the fewest elements (and modes) that keep each scene's output within 1%.

For every scene an output of interest is computed on a sequence of meshes (and, for the
hybrid stepped beam, modal bases); the converged value is that of a much finer model,
named in the table.  The fewest elements is the first model of the sequence whose
output, and that of every finer model of the sequence, lies within 1% of the converged
value (monotone in practice, but "and every finer" guards against a lucky crossing).

Outputs of interest:

* ``pendulum``: the tip trajectory over 1 s, deviation max_k |r_k - r_conv,k| /
  max_k |r_conv,k| (CVODES rtol 1e-7, 51 output times);
* ``stepped_beam``: the static tip deflection under gravity and the first natural
  frequency about it, ANCF (elements on the thin part, 2 on the stiff part) and hybrid
  (modes of the stiff part, augmented basis; elements on the thin part), both against
  the ANCF model with 8 + 32 elements;
* ``rotating_strip``: the first two natural frequencies (flatwise, edgewise bending)
  about the straight strip;
* ``helicoseir``: the lowest natural frequencies of the hanging chain (about its static
  equilibrium), 3D cable;
* ``cantilever``: the static tip deflection under a tip force P = 3 N (P L^2 / EI = 3,
  a large deflection) and the first frequency.

No 2D model is compared with a 3D one: in a planar case the 3D cable and the 3D thin beam
evaluate the 2D beam's strain measures (tip deflections equal to 2e-16), so such a
comparison agrees by construction and cannot fail.

Static and modal models are evaluated with CasADi's VM (``compiled=False``): every new
mesh size would otherwise compile a new mapped kernel, which costs more than the
evaluation.  Writes ``adequacy/adequacy.nc``, ``adequacy.csv`` and ``adequacy.md``.

Run: python reports/adequacy.py [--quick] [--out DIR]
"""

from __future__ import annotations

import csv
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import xarray as xr
from _common import parse_args, provenance_line, write_sidecar

from ancf_core.atomic import atomic_path, write_text
from ancf_core.results import write_netcdf
from ancf_core.scene_analysis import modal_analysis, static_analysis
from ancf_core.scene_simulation import simulate_scene

TOLERANCE = 0.01


@dataclass(frozen=True)
class Study:
    """One output of one scene on a refinement sequence."""

    scene: str
    quantity: str
    label: str  # what is refined, e.g. "n_elements"
    sequence: tuple[dict[str, Any], ...]
    converged: dict[str, Any]
    evaluate: Callable[[str, dict[str, Any]], np.ndarray]
    note: str = ""


def static_output(name: str) -> Callable[[str, dict[str, Any]], np.ndarray]:
    def f(scene, params):
        return np.atleast_1d(float(static_analysis(scene, params, compiled=False)[name]))
    return f


def frequency(k: int, about: str = "reference") -> Callable[[str, dict[str, Any]], np.ndarray]:
    def f(scene, params):
        ds = modal_analysis(scene, params, count=k, about=about, compiled=False)
        return np.atleast_1d(float(ds.frequency.values[k - 1]))
    return f


def tip_history(t_end: float, rtol: float) -> Callable[[str, dict[str, Any]], np.ndarray]:
    def f(scene, params):
        ds = simulate_scene(scene, params, integrator="cvodes", rtol=rtol, t_end=t_end,
                            n_output=50)
        if ds.attrs["status"] != "completed":
            raise RuntimeError(f"{scene} {params}: {ds.attrs.get('message')}")
        return np.stack([ds.tip_x.values, ds.tip_y.values], axis=1)
    return f


def deviation(value: np.ndarray, conv: np.ndarray) -> float:
    """Return the relative deviation (vector histories: max norm over max norm)."""
    if value.ndim == 2:
        return float(np.max(np.linalg.norm(value - conv, axis=1))
                     / np.max(np.linalg.norm(conv, axis=1)))
    return float(np.max(np.abs(value - conv)) / np.max(np.abs(conv)))


def mesh(key: str, ns, **fixed) -> tuple[dict[str, Any], ...]:
    return tuple({**fixed, key: n} for n in ns)


def studies(quick: bool) -> list[Study]:
    if quick:
        return [
            Study("cantilever", "tip deflection (P L^2/EI = 3)", "n_elements",
                  mesh("n_elements", (1, 2, 4), tip_force=3.0),
                  {"n_elements": 16, "tip_force": 3.0}, static_output("tip_w")),
            Study("stepped_beam", "tip_y under gravity, hybrid", "n_modes",
                  mesh("n_modes", (1, 2, 3), model="hybrid"),
                  {"model": "ancf", "n_elements_stiff": 4, "n_elements_thin": 16},
                  static_output("tip_y")),
            Study("helicoseir", "f1 hanging, 3d", "n_elements",
                  mesh("n_elements", (2, 4, 8)), {"n_elements": 16},
                  frequency(1, "static")),
        ]
    stepped_conv = {"model": "ancf", "n_elements_stiff": 8, "n_elements_thin": 32}
    out = [
        Study("pendulum", "tip trajectory over 1 s", "n_elements",
              mesh("n_elements", (2, 4, 8, 16)), {"n_elements": 32},
              tip_history(1.0, 1e-7)),
        Study("stepped_beam", "static tip_y under gravity, ANCF", "n_elements_thin",
              mesh("n_elements_thin", (1, 2, 3, 4, 6, 8, 12), model="ancf",
                   n_elements_stiff=2), stepped_conv, static_output("tip_y")),
        Study("stepped_beam", "f1 about the sag, ANCF", "n_elements_thin",
              mesh("n_elements_thin", (1, 2, 3, 4, 6, 8, 12), model="ancf",
                   n_elements_stiff=2), stepped_conv, frequency(1, "static")),
        Study("stepped_beam", "static tip_y under gravity, hybrid", "n_modes",
              mesh("n_modes", (1, 2, 3, 4), model="hybrid", n_elements_thin=12),
              stepped_conv, static_output("tip_y"), "12 thin elements, augmented basis"),
        Study("stepped_beam", "f1 about the sag, hybrid", "n_modes",
              mesh("n_modes", (1, 2, 3, 4), model="hybrid", n_elements_thin=12),
              stepped_conv, frequency(1, "static"), "12 thin elements, augmented basis"),
        Study("stepped_beam", "static tip_y under gravity, hybrid", "n_elements_thin",
              mesh("n_elements_thin", (1, 2, 3, 4, 6, 8, 12), model="hybrid", n_modes=2),
              stepped_conv, static_output("tip_y"), "2 modes, augmented basis"),
        Study("rotating_strip", "f1 (flatwise)", "n_elements",
              mesh("n_elements", (1, 2, 4, 8, 16)), {"n_elements": 32}, frequency(1)),
        Study("rotating_strip", "f2", "n_elements",
              mesh("n_elements", (1, 2, 4, 8, 16)), {"n_elements": 32}, frequency(2)),
        Study("helicoseir", "f1 hanging, 3d", "n_elements",
              mesh("n_elements", (2, 3, 4, 6, 8, 12)), {"n_elements": 24},
              frequency(1, "static")),
        Study("helicoseir", "f3 hanging (third pendulum mode), 3d", "n_elements",
              mesh("n_elements", (2, 3, 4, 6, 8, 12)), {"n_elements": 24},
              frequency(5, "static"), "3D modes come in pairs: the 5th is the 3rd"),
        Study("cantilever", "tip deflection (P L^2/EI = 3)", "n_elements",
              mesh("n_elements", (1, 2, 3, 4, 6, 8), tip_force=3.0),
              {"n_elements": 32, "tip_force": 3.0}, static_output("tip_w")),
        Study("cantilever", "f1", "n_elements",
              mesh("n_elements", (1, 2, 3, 4, 6, 8)), {"n_elements": 32}, frequency(1)),
    ]
    return out


def run(study: Study, cache: dict) -> dict[str, Any]:
    def value(params):
        key = (study.scene, study.quantity.split(",")[0], tuple(sorted(params.items())))
        if key not in cache:
            cache[key] = study.evaluate(study.scene, params)
        return cache[key]

    conv = value(study.converged)
    devs = []
    for params in study.sequence:
        devs.append(deviation(value(params), conv))
        print(f"{study.scene:15s} {study.quantity:35s} {params} dev={devs[-1]:.3g}",
              flush=True)
    devs = np.array(devs)
    fewest = None
    for i in range(devs.size):
        if np.all(devs[i:] <= TOLERANCE):
            fewest = study.sequence[i][study.label]
            break
    return {"scene": study.scene, "quantity": study.quantity, "refined": study.label,
            "values": [p[study.label] for p in study.sequence], "deviations": devs,
            "fewest": fewest, "converged": conv, "converged_model": study.converged,
            "note": study.note}


def main() -> None:
    args = parse_args(__doc__.splitlines()[0])
    cache: dict = {}
    rows = [run(s, cache) for s in studies(args.quick)]
    # No 2D-against-3D rows: in a planar case the 3D cable and the 3D thin beam evaluate
    # the 2D beam's strain measures (their tip deflections agreed with the 2D beam's to
    # 2e-16), so such a row agrees by construction and cannot fail.
    extra, checks, attrs = [], [], {"tolerance": TOLERANCE}
    extra.append("The planar 2D models are not compared with the 3D ones (cable, thin "
                 "beam): in a planar case they evaluate the same strain measures and agree "
                 "to round-off by construction.")
    n = max(len(r["values"]) for r in rows)
    dev = np.full((len(rows), n), np.nan)
    ref = np.full((len(rows), n), -1)
    for i, r in enumerate(rows):
        dev[i, : len(r["values"])] = r["deviations"]
        ref[i, : len(r["values"])] = r["values"]
    ds = xr.Dataset(
        {"deviation": xr.Variable(("study", "level"), dev,
                                  {"units": "1", "long_name": "relative deviation"}),
         "refinement": xr.Variable(("study", "level"), ref,
                                   {"units": "1", "long_name": "elements or modes"}),
         "fewest": xr.Variable("study", [-1 if r["fewest"] is None else r["fewest"]
                                         for r in rows],
                               {"units": "1", "long_name": f"fewest within "
                                f"{100 * TOLERANCE:g} % (-1: none)"}),
         "scene": xr.Variable("study", [r["scene"] for r in rows],
                              {"units": "1", "long_name": "scene"}),
         "quantity": xr.Variable("study", [r["quantity"] for r in rows],
                                 {"units": "1", "long_name": "output of interest"}),
         "refined": xr.Variable("study", [r["refined"] for r in rows],
                                {"units": "1", "long_name": "refined parameter"})},
        attrs=attrs)
    write_netcdf(ds, args.out / "adequacy" / "adequacy.nc")
    with atomic_path(args.out / "adequacy.csv") as tmp_w, open(tmp_w, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["scene", "quantity", "refined", "values", "deviations", "fewest",
                    "converged_model", "note"])
        for r in rows:
            w.writerow([r["scene"], r["quantity"], r["refined"],
                        " ".join(map(str, r["values"])),
                        " ".join(f"{d:.3g}" for d in r["deviations"]),
                        r["fewest"], r["converged_model"], r["note"]])
    pct = f"{100 * TOLERANCE:g}%"
    lines = [f"# Model adequacy: fewest elements (modes) within {pct} of the converged "
             "value",
             "", provenance_line() + (" Quick run (reduced set)." if args.quick else ""),
             "",
             f"| scene | output of interest | refined | fewest within {pct} | deviations "
             "along the sequence | converged model | note |",
             "|---|---|---|---:|---|---|---|"]
    for r in rows:
        seq = ", ".join(f"{v}: {d:.2g}" for v, d in zip(r["values"], r["deviations"],
                                                       strict=True))
        conv = ", ".join(f"{k}={v}" for k, v in r["converged_model"].items())
        fewest = "> " + str(r["values"][-1]) if r["fewest"] is None else r["fewest"]
        lines.append(f"| {r['scene']} | {r['quantity']} | {r['refined']} | {fewest} | "
                     f"{seq} | {conv} | {r['note']} |")
    lines += [""] + extra
    write_text(args.out / "adequacy.md", "\n".join(lines) + "\n")
    write_sidecar(args.out, "adequacy", [{
        "file": "adequacy.md", "title": "Model adequacy: fewest elements per scene",
        "paragraph": "For each scene, the fewest elements (and modes for the hybrid "
                     f"stepped beam) that keep the output of interest within {pct} of a "
                     "much finer model. " + " ".join(extra), "checks": checks}], order=42)


if __name__ == "__main__":
    main()
