"""The paper's scenes as pictures: deformed-shape snapshots and tip histories.

Runs ``simulate_scene`` for each scene (quick: coarser and shorter), writes the Datasets to
``scenes/<scene>.nc`` and draws, per scene, snapshots of the deformed shape over time (3D
for the chain, the plate and the strip) and the tip history, as the paper's Figures 3, 5
and 7.
"""

from __future__ import annotations

import numpy as np
from _common import parse_args, plt, save_figure, write_sidecar

from ancf_core.results import write_netcdf
from ancf_core.simulation import simulate_scene

#: scene -> (params, simulate kwargs, quick params, quick kwargs, outputs to plot, text)
RUNS = {
    "pendulum": (
        {"n_elements": 8}, {"t_end": 1.0, "dt": 1e-3},
        {"n_elements": 4}, {"t_end": 0.5, "dt": 2e-3},
        ("tip_x", "tip_y"),
        "Flexible pendulum of Berzeri and Shabana (2000): the very soft beam (E = 0.7 MPa) "
        "released from the horizontal stretches and whips as it swings through the "
        "vertical; generalized-alpha (rho_inf = 0.8).",
    ),
    "helicoseir": (
        {"n_elements": 12, "spin_up_time": 20.0, "omega": 4.7}, {"t_end": 30.0, "dt": 5e-3},
        {"n_elements": 6, "spin_up_time": 3.0, "omega": 4.7}, {"t_end": 4.0, "dt": 1e-2},
        ("free_end_x", "free_end_y", "free_end_radius"),
        "Helicoseir: the chain driven from rest through a crank of radius 1 cm, spun up to "
        "omega = 1.5 sqrt(g/L); it leaves the straight hanging state past the first "
        "critical speed and settles into the first-mode whirl.",
    ),
    "rotating_strip": (
        {"n_elements": 16}, {"t_end": 6.0, "rtol": 1e-4},
        {"n_elements": 6}, {"t_end": 1.0, "rtol": 1e-3},
        ("tip_x", "tip_y", "tip_z", "tip_twist"),
        "Rotating paper strip (paper, section 5): 0.7 m x 15 mm x 0.1 mm, clamped "
        "edgewise to a hub spun up to 5 rpm; gravity makes the edgewise strip tip over "
        "sideways and twist (the two bending stiffnesses differ by 22500), the spin "
        "bends it back in the hub frame. Adaptive generalized-alpha: the sideways "
        "tip-over is too fast for a fixed step sized for the slow spin.",
    ),
    "plate_weight": (
        {"n_elements_length": 4, "n_elements_width": 2}, {"t_end": 2.0, "dt": 2e-3},
        {"n_elements_length": 2, "n_elements_width": 1}, {"t_end": 0.5, "dt": 5e-3},
        ("tip_x", "tip_y", "tip_z"),
        "The paper's Figure 5: the 40 x 20.4 cm x 0.4 mm steel plate, clamped along one "
        "short edge, swings a 260 g weight at a corner of its free edge after release "
        "from flat; Kirchhoff ANCF plate elements, mass-proportional damping (zeta1 = 1%; "
        "stiffness-proportional Rayleigh damping about the flat state would over-damp "
        "the large rotation, see the scene's docstring).",
    ),
}

#: The paper's Figure 3: the stepped beam's tip under base motion, hybrid vs ANCF.
STEPPED = ({"base_amplitude": 0.02, "base_frequency": 2.0}, {"t_end": 4.0, "dt": 1e-3},
           {"base_amplitude": 0.02, "base_frequency": 2.0}, {"t_end": 1.0, "dt": 2e-3})


def snapshots(ax, pos, n=8, points=False):
    idx = np.linspace(0, pos.shape[0] - 1, n).astype(int)
    cmap = plt.get_cmap("viridis")
    for k, i in enumerate(idx):
        p = pos[i]
        c = cmap(k / max(n - 1, 1))
        if points:  # a surface mesh: nodes, not a polyline
            ax.scatter(p[:, 0], p[:, 1], p[:, 2], s=6, color=c)
        elif p.shape[1] == 3:
            ax.plot(p[:, 0], p[:, 1], p[:, 2], "-o", ms=2, color=c)
        else:
            ax.plot(p[:, 0], p[:, 1], "-o", ms=2, color=c)


def main():
    args = parse_args(__doc__)
    out = args.out
    entries = []
    for scene, (params, kw, qparams, qkw, outs, text) in RUNS.items():
        p, k = (qparams, qkw) if args.quick else (params, kw)
        ds = simulate_scene(scene, p, **k)
        write_netcdf(ds, out / "scenes" / f"{scene}.nc")
        pos = ds.position.values
        fig = plt.figure(figsize=(10, 4))
        if pos.shape[2] == 3:
            ax = fig.add_subplot(1, 2, 1, projection="3d")
            ax.set_zlabel("z [m]")
        else:
            ax = fig.add_subplot(1, 2, 1)
            ax.set_aspect("equal")
        snapshots(ax, pos, points=scene.startswith("plate"))
        if pos.shape[2] == 3:
            span = np.ptp(pos.reshape(-1, 3), axis=0)
            ax.set_box_aspect(np.maximum(span, 0.05 * span.max()))
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_title(f"{scene}: shapes at 8 instants (dark: early)")
        ax2 = fig.add_subplot(1, 2, 2)
        for name in outs:
            ax2.plot(ds.time, ds[name], label=f"{name} [{ds[name].attrs['units']}]")
        ax2.set_xlabel("time [s]")
        ax2.legend(fontsize=7)
        ax2.set_title(f"status {ds.attrs['status']}, {ds.attrs['steps']} steps, "
                      f"CPU {ds.attrs['cpu_time']:.1f} s")
        f = save_figure(fig, out / "scenes" / f"{scene}.png")
        entries.append({"file": str(f.relative_to(out)), "title": f"Scene: {scene}",
                        "paragraph": text + f" Data: scenes/{scene}.nc."})
    entries.append(stepped_beam_figure(out, args.quick))
    write_sidecar(out, "scenes_report", entries, order=20)


def stepped_beam_figure(out, quick):
    """Tip history of the stepped beam under base motion: hybrid and full ANCF."""
    params, kw = (STEPPED[2], STEPPED[3]) if quick else (STEPPED[0], STEPPED[1])
    fig, axs = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    runs = {}
    for model in ("ancf", "hybrid"):
        ds = simulate_scene("stepped_beam", {**params, "model": model}, **kw)
        write_netcdf(ds, out / "scenes" / f"stepped_beam_{model}.nc")
        runs[model] = ds
        axs[0].plot(ds.time, 1e3 * ds.tip_y, label=f"{model}: {ds.attrs['n_dof']} DOF, "
                    f"CPU {ds.attrs['cpu_time']:.1f} s")
    diff = runs["hybrid"].tip_y.values - runs["ancf"].tip_y.values
    axs[1].plot(runs["ancf"].time, 1e3 * diff, color="C3")
    axs[0].set_ylabel("tip y [mm]")
    axs[0].legend(fontsize=7)
    axs[1].set_ylabel("hybrid - ancf [mm]")
    axs[1].set_xlabel("time [s]")
    f = save_figure(fig, out / "scenes" / "stepped_beam.png")
    rel = float(np.max(np.abs(diff)) / np.ptp(runs["ancf"].tip_y.values))
    return {"file": str(f.relative_to(out)), "title": "Scene: stepped_beam (paper Fig. 3)",
            "paragraph": "Tip of the stepped cantilever under a 2 cm, 2 Hz vertical base "
                         "motion with the identified damping ratios: the hybrid model "
                         "(stiff part in modal coordinates plus static joint shapes) and "
                         "the full ANCF model differ by at most "
                         f"{100 * rel:.2f}% of the tip excursion, as the paper reports "
                         "('negligible differences'). Data: scenes/stepped_beam_*.nc."}


if __name__ == "__main__":
    main()
