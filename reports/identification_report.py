"""Stiffness and damping from the stepped beam's free-decay record (paper, section 2).

Identifies the two lowest modes of ``reports/data/stepped_beam_decay.csv`` (the synthetic
camera record shipped with the project, see ``reports/data/README.md``; matrix pencil
refined by nonlinear least squares, ``ancf_core.identification``), derives Rayleigh alpha
and beta by the paper's eq. 4 and fits Young's modulus so that the stepped_beam model's
first frequency matches; the second model frequency at that modulus is the check.
"""

from __future__ import annotations

import json

import numpy as np
from _common import HERE, check, parse_args, plt, save_figure, write_json, write_sidecar

from ancf_core.identification import (
    identify_modes,
    match_youngs_modulus,
    rayleigh_from_fit,
    read_decay_record,
)
from ancf_core.scene_analysis import first_frequency, modal_analysis

#: The decay record (synthetic, made to look like the paper's camera record).
RECORD = HERE / "data" / "stepped_beam_decay.csv"


def fitted_signal(fit, tau):
    y = np.zeros_like(tau)
    for A, ph, f, z in zip(fit.amplitude, fit.phase, fit.frequency, fit.damping_ratio,
                           strict=True):
        w = 2 * np.pi * f
        y += A * np.exp(-z * w * tau) * np.cos(w * np.sqrt(1 - z * z) * tau + ph)
    y += sum(c * tau**j for j, c in enumerate(fit.trend))
    return y


def main():
    args = parse_args(__doc__)
    out = args.out / "identification"
    out.mkdir(parents=True, exist_ok=True)
    t, cols = read_decay_record(RECORD)
    name, y = next(iter(cols.items()))
    fit = identify_modes(t, y, n_modes=2)
    alpha, beta = rayleigh_from_fit(fit)
    result = {"frequency": fit.frequency.tolist(), "frequency_std": fit.frequency_std.tolist(),
              "damping_ratio": fit.damping_ratio.tolist(),
              "damping_ratio_std": fit.damping_ratio_std.tolist(),
              "alpha": alpha, "beta": beta, "residual_rms": fit.residual_rms,
              "frame_rate": float(1.0 / np.median(np.diff(t))),
              "duration": float(t[-1] - t[0])}
    for about in ("reference", "static"):
        E, f1 = match_youngs_modulus(
            float(fit.frequency[0]),
            lambda E, a=about: first_frequency("stepped_beam", E=E, about=a), 2.06e11)
        f2 = float(modal_analysis("stepped_beam", {"E": E}, count=2,
                                  about=about).frequency[1])
        result[f"E_{about}"] = E
        result[f"model_f2_{about}"] = f2
    write_json(out / "identification.json", result)

    tau = t - t[0]
    yf = fitted_signal(fit, tau)
    fig, axs = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    axs[0].plot(t, 1e3 * y, ".", ms=1.5, color="0.6", label="record (camera track)")
    axs[0].plot(t, 1e3 * yf, "-", lw=0.8, color="C0", label="2-mode fit + offset + drift")
    axs[0].set_ylabel(f"{name} [mm]")
    axs[0].legend(fontsize=7)
    axs[0].set_title(
        f"f = {fit.frequency[0]:.4f}, {fit.frequency[1]:.3f} Hz; zeta = "
        f"{fit.damping_ratio[0]:.4f}, {fit.damping_ratio[1]:.4f}; alpha = {alpha:.4f} 1/s,"
        f" beta = {beta:.3e} s")
    axs[1].plot(t, 1e3 * (y - yf), ".", ms=1.5, color="C3")
    axs[1].set_ylabel("residual [mm]")
    axs[1].set_xlabel("time [s]")
    f = save_figure(fig, out / "decay_fit.png")
    data = "identification/identification.json"
    # every number of the paragraph: (JSON key, value, format)
    shown = [("frame_rate", result["frame_rate"], ".0f"),
             ("duration", result["duration"], ".2f"),
             ("frequency[0]", fit.frequency[0], ".5f"),
             ("frequency_std[0]", fit.frequency_std[0], ".1e"),
             ("damping_ratio[0]", fit.damping_ratio[0], ".5f"),
             ("frequency[1]", fit.frequency[1], ".4f"),
             ("damping_ratio[1]", fit.damping_ratio[1], ".5f"),
             ("alpha", alpha, ".4f"), ("beta", beta, ".3e"),
             ("E_reference", result["E_reference"], ".4g"),
             ("model_f2_reference", result["model_f2_reference"], ".4f"),
             ("E_static", result["E_static"], ".4g"),
             ("model_f2_static", result["model_f2_static"], ".4f"),
             ("residual_rms", fit.residual_rms, ".2e")]
    txt = {k: format(float(v), f) for k, v, f in shown}
    paragraph = (
        "Free decay of the stepped beam's tip (reports/data/stepped_beam_decay.csv: a "
        f"synthetic record made to look like the paper's camera record, "
        f"{txt['frame_rate']} frames/s over {txt['duration']} s, with noise, offset and "
        "drift: reports/data/README.md). Two modes identified by a matrix pencil refined "
        f"by nonlinear least squares: f1 = {txt['frequency[0]']} +- "
        f"{txt['frequency_std[0]']} Hz, zeta1 = {txt['damping_ratio[0]']}; f2 = "
        f"{txt['frequency[1]']} Hz, zeta2 = {txt['damping_ratio[1]']}; Rayleigh "
        f"(eq. 4) alpha = {txt['alpha']} 1/s, beta = {txt['beta']} s. Young's modulus "
        f"matching f1: {txt['E_reference']} Pa (linearized about the straight beam; the "
        f"model's f2 is then {txt['model_f2_reference']} Hz vs "
        f"{txt['frequency[1]']} measured) or {txt['E_static']} Pa about the "
        f"gravity-sagged state (f2 {txt['model_f2_static']} Hz). Residual rms "
        f"{txt['residual_rms']} m."
    )
    checks = [check(data, k, float(v), text=txt[k]) for k, v, _ in shown]
    write_sidecar(args.out, "identification_report",
                  [{"file": str(f.relative_to(args.out)), "title":
                    "Identified stiffness and damping (stepped beam)", "paragraph": paragraph,
                    "checks": checks}],
                  order=40)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
