"""The paper's scenes as pictures: deformed-shape snapshots and tip histories.

Runs ``simulate_scene`` for each scene (quick: coarser and shorter), writes the Datasets to
``scenes/<scene>.nc`` and draws, per scene, snapshots of the deformed shape over time (3D
for the chain, the plate and the strip) and the tip history, as the paper's Figures 3, 5
and 7.
"""

from __future__ import annotations

import numpy as np
from _common import check, parse_args, plt, save_figure, write_sidecar

from ancf_core.results import write_netcdf
from ancf_core.scene_simulation import simulate_scene
from ancf_core.scenes import get_scene

#: scene -> (params, simulate kwargs, quick params, quick kwargs, outputs to plot, text)
RUNS = {
    "pendulum": (
        {"n_elements": 8}, {"t_end": 1.0, "dt": 1e-3},
        {"n_elements": 4}, {"t_end": 0.5, "dt": 2e-3},
        ("tip_x", "tip_y"),
        "Flexible pendulum of Berzeri and Shabana (2000): the very soft beam (E = "
        "{E_MPa:.1f} MPa, L = {length:.1f} m) released from the horizontal; "
        "generalized-alpha (rho_inf = 0.8).",
    ),
    "helicoseir": (
        {"n_elements": 12, "spin_up_time": 20.0, "omega": 4.7}, {"t_end": 30.0, "dt": 5e-3},
        {"n_elements": 6, "spin_up_time": 3.0, "omega": 4.7}, {"t_end": 4.0, "dt": 1e-2},
        ("free_end_x", "free_end_y", "free_end_radius"),
        "Helicoseir: the chain driven from rest through a crank of radius {crank_mm:.0f} mm, "
        "spun up to omega = {omega_ratio:.2f} sqrt(g/L) over {spin_up:.0f} s.",
    ),
    "rotating_strip": (
        {"n_elements": 16}, {"t_end": 6.0, "rtol": 1e-4},
        {"n_elements": 6}, {"t_end": 1.0, "rtol": 1e-3},
        ("tip_x", "tip_y", "tip_z", "tip_twist"),
        "Rotating paper strip (paper, section 5): {length:.1f} m x {width_mm:.0f} mm x "
        "{thickness_mm:.1f} mm, clamped edgewise to a hub spun up to {rpm:.0f} rpm (the "
        "two bending stiffnesses differ by (b/h)^2 = {ratio:.0f}); adaptive "
        "generalized-alpha.",
    ),
    "plate_weight": (
        {"n_elements_length": 4, "n_elements_width": 2}, {"t_end": 2.0, "dt": 2e-3},
        # quick: the coarse plate's Newton fails at t = 0.035 s with 5 ms steps and at
        # 0.144 s with 2 ms; 1 ms completes (1.0 s CPU)
        {"n_elements_length": 2, "n_elements_width": 1}, {"t_end": 0.5, "dt": 1e-3},
        ("tip_x", "tip_y", "tip_z"),
        "The paper's Figure 5: the {length_cm:.0f} x {width_cm:.1f} cm x "
        "{thickness_mm:.1f} mm steel plate, clamped along one short edge, with a "
        "{mass_g:.0f} g weight at a corner of its free edge, released from flat; "
        "Kirchhoff ANCF plate elements drawn through their shape functions, "
        "mass-proportional damping (zeta1 = {zeta1_pct:.0f}%; the scene's docstring says "
        "why not stiffness-proportional).",
    ),
}

#: The paper's Figure 3: the stepped beam's tip under base motion, hybrid vs ANCF.
STEPPED = ({"base_amplitude": 0.02, "base_frequency": 2.0}, {"t_end": 4.0, "dt": 1e-3},
           {"base_amplitude": 0.02, "base_frequency": 2.0}, {"t_end": 1.0, "dt": 2e-3})


#: A whirl has "settled" when the free end's radius varies by less than this fraction of
#: its mean (peak to peak) over the last SETTLE_WINDOW of the run.
SETTLE_RTOL = 0.05
SETTLE_WINDOW = 0.2
#: The strip is "bent back" by the spin when its final sag is below this fraction of its
#: largest sag.
BEND_BACK_FRACTION = 0.9
#: Hybrid and ANCF differ "negligibly" (the paper's word) below this fraction of the tip
#: excursion.
NEGLIGIBLE = 0.01


def param(ds, name):
    return float(ds.attrs[f"param_{name}"])


def window_check(nc, ds, var, reduce, t0, fmt):
    """Return (value, formatted text, sidecar check) of ``reduce`` of ``var`` for t >= t0."""
    x = ds[var].values[ds.time.values >= t0]
    value = float({"min": np.min, "max": np.max, "mean": np.mean, "last": lambda a: a[-1],
                   "absmax": lambda a: np.max(np.abs(a))}[reduce](x))
    text = format(value, fmt)
    return value, text, check(nc, var, value, text=text, reduce=reduce, t_from=float(t0))


def outcome_pendulum(ds, nc):
    L = param(ds, "length")
    p = ds.position.values
    stretch = np.linalg.norm(p[:, -1] - p[:, 0], axis=1)
    ds = ds.assign(pin_to_tip=("time", stretch))
    d, dt, c1 = window_check(nc, ds, "pin_to_tip", "max", 0.0, ".3f")
    xmin, xt, c2 = window_check(nc, ds, "tip_x", "min", 0.0, ".3f")
    swings = "swings through the vertical" if xmin < 0 else "does not reach the vertical"
    text = (f" The pin-to-tip distance reaches {dt} m ({100 * (d / L - 1):.0f}% stretch of "
            f"L); the tip {swings} (tip x down to {xt} m).")
    c1.update(quantity="position", reduce="pin_to_tip_max")
    return text, [c1, c2]


def outcome_helicoseir(ds, nc):
    t = ds.time.values
    t0 = t[-1] - SETTLE_WINDOW * (t[-1] - t[0])
    mean, mt, c1 = window_check(nc, ds, "free_end_radius", "mean", t0, ".3f")
    lo, lt, c2 = window_check(nc, ds, "free_end_radius", "min", t0, ".3f")
    hi, ht, c3 = window_check(nc, ds, "free_end_radius", "max", t0, ".3f")
    crank = param(ds, "attachment_radius")
    spread = (hi - lo) / mean
    head = (f" Over the last {t[-1] - t0:.1f} s the free end's radius is {mt} m on average "
            f"({mean / crank:.0f} times the crank radius), between {lt} and {ht} m: ")
    if spread < SETTLE_RTOL:
        tail = (f"it has settled into a steady whirl (spread {100 * spread:.1f}% < "
                f"{100 * SETTLE_RTOL:.0f}% of the mean).")
    else:
        tail = (f"it has not settled into a steady whirl by t = {t[-1]:.0f} s (spread "
                f"{100 * spread:.0f}% of the mean, settled means < {100 * SETTLE_RTOL:.0f}%).")
    return head + tail, [c1, c2, c3]


def outcome_rotating_strip(ds, nc):
    zmin, zt, c1 = window_check(nc, ds, "tip_z", "min", 0.0, ".3f")
    tw, twt, c2 = window_check(nc, ds, "tip_twist", "absmax", 0.0, ".2f")
    zend, zet, c3 = window_check(nc, ds, "tip_z", "last", 0.0, ".3f")
    text = (f" The edgewise strip tips over sideways under gravity (tip z down to {zt} m) "
            f"and twists (tip twist up to {twt} rad); ")
    t_end = float(ds.time.values[-1])
    if abs(zend) < BEND_BACK_FRACTION * abs(zmin):
        text += f"the spin then bends it back (tip z {zet} m at t = {t_end:.0f} s)."
    else:
        text += (f"by t = {t_end:.0f} s the spin has not bent it back (tip z {zet} m, at "
                 f"least {100 * BEND_BACK_FRACTION:.0f}% of the largest sag).")
    return text, [c1, c2, c3]


def outcome_plate_weight(ds, nc):
    zmin, zt, c1 = window_check(nc, ds, "tip_z", "min", 0.0, ".3f")
    return f" The weight falls to z = {zt} m.", [c1]


def stopped_text(ds, t_end):
    """Return the caption sentence of a run that stopped before ``t_end``."""
    return (f" The run stopped at t = {float(ds.time[-1]):.3g} s of {t_end:g} s "
            f"({ds.attrs['status']}: {ds.attrs.get('message', '')}): no outcome is "
            "stated.")


OUTCOMES = {"pendulum": outcome_pendulum, "helicoseir": outcome_helicoseir,
            "rotating_strip": outcome_rotating_strip, "plate_weight": outcome_plate_weight}


def fixed_text(scene, ds, text):
    """Fill the scene's parameter placeholders from the Dataset's attrs (SI)."""
    if scene == "helicoseir":
        return text.format(crank_mm=1e3 * param(ds, "attachment_radius"),
                           omega_ratio=param(ds, "omega") / np.sqrt(
                               param(ds, "gravity") / param(ds, "length")),
                           spin_up=param(ds, "spin_up_time"))
    if scene == "rotating_strip":
        return text.format(length=param(ds, "length"), width_mm=1e3 * param(ds, "width"),
                           thickness_mm=1e3 * param(ds, "thickness"),
                           rpm=param(ds, "omega") * 60 / (2 * np.pi),
                           ratio=(param(ds, "width") / param(ds, "thickness")) ** 2)
    if scene == "pendulum":
        return text.format(E_MPa=1e-6 * param(ds, "E"), length=param(ds, "length"))
    return text.format(length_cm=100 * param(ds, "length"), width_cm=100 * param(ds, "width"),
                       thickness_mm=1e3 * param(ds, "thickness"),
                       mass_g=1e3 * param(ds, "weight_mass"),
                       zeta1_pct=100 * param(ds, "zeta1"))


#: snapshots per figure, and points per element side at which they are drawn through
#: the element's shape functions (not only the nodes)
N_SNAPSHOTS = 6
SAMPLES = 6


def snapshot_records(ds) -> np.ndarray:
    """Indices of the N_SNAPSHOTS records drawn (evenly spaced, first and last)."""
    return np.linspace(0, ds.sizes["time"] - 1, N_SNAPSHOTS).astype(int)


def keep_snapshots(ds):
    """Keep the full coordinates only at the drawn records (``snapshot_coordinates``,
    ``snapshot_time``), so the figure is drawn from the data file at its size."""
    idx = snapshot_records(ds)
    attrs = dict(ds["coordinates"].attrs)
    q = ds["coordinates"].values[idx]
    ds = ds.drop_vars("coordinates")
    return ds.assign(
        snapshot_time=("snapshot", ds.time.values[idx],
                       {"units": "s", "long_name": "time of a drawn snapshot"}),
        snapshot_coordinates=(("snapshot", "coordinate"), q,
                              {**attrs, "long_name": "full nodal coordinates q at the "
                               "drawn snapshots (the element's node layout)"}))


def _section_director(element):
    """Return f(r', theta) -> the beam3d section director d2 (numeric), or None for an
    element without a section."""
    if not hasattr(element, "nodal_director"):
        return None
    import casadi as ca

    rs, th = ca.SX.sym("rs", 3), ca.SX.sym("th")
    f = ca.Function("d2", [rs, th], [element.nodal_director(rs, th)[1]])
    return lambda r_slope, theta: np.asarray(f(r_slope, theta)).ravel()


def shape_lines(mesh, q, width=None, width_along_d2=True):
    """Return the polylines [(k, dim) arrays] drawing one configuration ``q`` (full
    coordinates): per line element its centre line at SAMPLES points through the
    shape functions, per plate element the SAMPLES x SAMPLES grid lines of its surface;
    with ``width`` [m] also each beam3d node's cross-section (width direction d2, or
    t x d2), which shows the twist."""
    el = mesh.element
    u = np.linspace(0.0, 1.0, SAMPLES)
    lines = []
    for dofs, prm in zip(mesh.element_dofs, mesh.params, strict=True):
        e = q[dofs]
        if el.n_nodes == 4:  # plate: x = (x1, x2) in the unit square, sizes (a, b)
            g = np.array([[el.position((x1, x2), e, (prm[0], prm[1])) for x2 in u]
                          for x1 in u])
            lines += [g[i] for i in range(SAMPLES)] + [g[:, j] for j in range(SAMPLES)]
        else:  # line element: x = p / l
            lines.append(np.array([el.position(x, e, prm[0]) for x in u]))
    director = _section_director(el) if width is not None else None
    if director is not None:
        pos, k = el.position_dofs(), el.n_node_dof
        for i in range(mesh.n_nodes):
            node = q[i * k:(i + 1) * k]
            r, slope = node[pos], node[3:6]
            d = director(slope, node[6])
            if not width_along_d2:
                d = np.cross(slope / np.linalg.norm(slope), d)
            lines.append(np.array([r - 0.5 * width * d, r + 0.5 * width * d]))
    return lines


def check_through_nodes(mesh, lines_q, nodes) -> None:
    """The drawn shapes pass through the recorded nodal positions (the shape functions
    interpolate the nodes): raise if a node is further than 1e-9 m from every line."""
    pts = np.concatenate(lines_q)
    gap = max(float(np.min(np.linalg.norm(pts - r, axis=1))) for r in nodes)
    if gap > 1e-9:
        raise RuntimeError(f"snapshot drawn {gap:.3g} m away from a recorded node")


def snapshots(ax, ds, scene, mesh):
    """Draw the deformed shape at the snapshot records through the shape functions;
    the plate's weight as a dot, the strip's cross-sections as bars (twist); return all
    drawn points (for the axes' aspect)."""
    cmap = plt.get_cmap("viridis")
    n = ds.sizes["snapshot"]
    strip = scene == "rotating_strip"
    width = param(ds, "width") if strip else None
    along_d2 = ds.attrs.get("param_orientation", "edgewise") == "edgewise"
    idx = snapshot_records(ds)
    drawn = []
    for k in range(n):
        q = ds.snapshot_coordinates.values[k]
        c = cmap(k / max(n - 1, 1))
        label = f"t = {float(ds.snapshot_time[k]):.2f} s"
        lines = shape_lines(mesh, q, width=width, width_along_d2=along_d2)
        body = lines[:len(lines) - (mesh.n_nodes if strip else 0)]
        check_through_nodes(mesh, body, ds.position.values[idx[k]][:mesh.n_nodes])
        for j, line in enumerate(lines):
            section = strip and j >= len(body)
            ax.plot(*line.T, "-", lw=1.6 if section else 0.9 if scene == "plate_weight"
                    else 1.2, color=c, label=label if j == 0 else None)
        if scene == "plate_weight":
            i = idx[k]
            ax.scatter([ds.tip_x[i]], [ds.tip_y[i]], [ds.tip_z[i]], s=25, color=c,
                       edgecolor="k")
        drawn += lines
    ax.legend(fontsize=6, loc="best")
    return np.concatenate(drawn)


def main():
    args = parse_args(__doc__)
    out = args.out
    entries = []
    for scene, (params, kw, qparams, qkw, outs, text) in RUNS.items():
        p, k = (qparams, qkw) if args.quick else (params, kw)
        ds = keep_snapshots(simulate_scene(scene, p, keep_coordinates=True, **k))
        nc = f"scenes/{scene}.nc"
        write_netcdf(ds, out / nc)
        mesh = get_scene(scene).make(p, compiled=False).model.mesh
        pos = ds.position.values
        fig = plt.figure(figsize=(11, 4.5))
        if pos.shape[2] == 3:
            ax = fig.add_subplot(1, 2, 1, projection="3d")
            ax.set_zlabel("z [m]", labelpad=6)
        else:
            ax = fig.add_subplot(1, 2, 1)
            ax.set_aspect("equal")
        drawn = snapshots(ax, ds, scene, mesh)
        if pos.shape[2] == 3:
            from matplotlib.ticker import MaxNLocator

            span = np.ptp(drawn, axis=0)
            ax.set_box_aspect(np.maximum(span, 0.15 * span.max()))
            ax.tick_params(labelsize=6, pad=1)
            for axis in (ax.xaxis, ax.yaxis, ax.zaxis):  # few ticks: no overlapping
                axis.set_major_locator(MaxNLocator(3))
        ax.set_xlabel("x [m]", labelpad=6)
        ax.set_ylabel("y [m]", labelpad=6)
        ax.set_title(f"{scene}: shapes at {N_SNAPSHOTS} instants (dark: early)"
                     + ("; bars: cross-sections" if scene == "rotating_strip" else ""))
        ax2 = fig.add_subplot(1, 2, 2)
        for name in outs:
            ax2.plot(ds.time, ds[name], label=f"{name} [{ds[name].attrs['units']}]")
        ax2.set_xlabel("time [s]")
        ax2.legend(fontsize=7)
        ax2.set_title(f"status {ds.attrs['status']}, {ds.attrs['steps']} steps, "
                      f"CPU {ds.attrs['cpu_time']:.1f} s")
        fig.subplots_adjust(wspace=0.45)
        f = save_figure(fig, out / "scenes" / f"{scene}.png")
        if ds.attrs["status"] == "completed":
            outcome, checks = OUTCOMES[scene](ds, nc)
        else:  # no outcome is claimed for a run that did not finish
            outcome, checks = stopped_text(ds, k["t_end"]), []
        entries.append({"file": str(f.relative_to(out)), "title": f"Scene: {scene}",
                        "paragraph": fixed_text(scene, ds, text) + outcome
                        + f" Data: {nc}.", "checks": checks})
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
    n = min(runs["hybrid"].sizes["time"], runs["ancf"].sizes["time"])  # a run may stop
    diff = runs["hybrid"].tip_y.values[:n] - runs["ancf"].tip_y.values[:n]
    axs[1].plot(runs["ancf"].time[:n], 1e3 * diff, color="C3")
    axs[0].set_ylabel("tip y [mm]")
    axs[0].legend(fontsize=7)
    axs[1].set_ylabel("hybrid - ancf [mm]")
    axs[1].set_xlabel("time [s]")
    f = save_figure(fig, out / "scenes" / "stepped_beam.png")
    failed = {m: ds for m, ds in runs.items() if ds.attrs["status"] != "completed"}
    if failed:
        return {"file": str(f.relative_to(out)),
                "title": "Scene: stepped_beam (paper Fig. 3)",
                "paragraph": "Tip of the stepped cantilever under base motion, hybrid and "
                             "full ANCF model: " + "; ".join(
                                 f"the {m} run" + stopped_text(ds, kw["t_end"])
                                 for m, ds in failed.items())
                             + " Data: scenes/stepped_beam_*.nc."}
    rel = float(np.max(np.abs(diff)) / np.ptp(runs["ancf"].tip_y.values))
    rel_text = f"{100 * rel:.2f}%"
    verdict = (f"below {100 * NEGLIGIBLE:.0f}%, as the paper reports ('negligible "
               "differences')" if rel < NEGLIGIBLE else
               f"not below {100 * NEGLIGIBLE:.0f}%, unlike the paper's 'negligible "
               "differences'")
    return {"file": str(f.relative_to(out)), "title": "Scene: stepped_beam (paper Fig. 3)",
            "paragraph": "Tip of the stepped cantilever under a "
                         f"{100 * params['base_amplitude']:.0f} cm, "
                         f"{params['base_frequency']:.0f} Hz vertical base "
                         "motion with the identified damping ratios: the hybrid model "
                         "(stiff part in modal coordinates plus static joint shapes) and "
                         "the full ANCF model differ by at most "
                         f"{rel_text} of the tip excursion, {verdict}. "
                         "Data: scenes/stepped_beam_*.nc.",
            "checks": [check("scenes/stepped_beam_hybrid.nc", "tip_y", 100 * rel,
                             text=rel_text, reduce="rel_diff_pct",
                             other="scenes/stepped_beam_ancf.nc")]}


if __name__ == "__main__":
    main()
