"""The experiment's other shapes: the driven chain settling on the whirls of modes 2, 3.

The helicoseir scene (3D chain in the inertial frame, top pinned to a crank of radius a
turning with the shaft, compiled generalized-alpha engine: ``ancf simulate
helicoseir``) starts rigidly spinning just above omega_n in the straight chain's mode-n
shape (``initial_mode``, Bessel J0) and is spun up smoothly (``spin_up_start`` ->
``omega``) to a speed between omega_n and omega_(n+1).  Damping: the scene's
strain-rate damping (eta, rotating frame) and linear air drag c (``drag``, inertial
frame), which keeps the gyroscopic stabilization of the higher shapes (with eta alone
they drift off, ``helicoseir_verdict.py``); summary.json has the decay rate of the
branch point from the study's ``DampedChainStability`` with both models.

The settled whirl is compared with the continuation (``helicoseir_study``, 3D chain,
the scene's chain parameters and mesh) at the final speed:

* R_0: the free-end radius of branch n (top on the axis, no drag);
* R_lag: the same branch point moved to the crank by Newton on the study's own chain
  model: a rigid shift by d along x adds exactly the centrifugal load omega^2 M P (d
  e_x) (elastic forces and gravity are translation invariant).  The drag torque
  c omega I_z of the whirl is balanced by the crank leading the chain's plane by phi,
  a F_h sin(phi) (F_h the horizontal pull at the top), so the in-plane offset is
  d = +-a cos(phi); phi and the shape are solved together (fixed point).  R_lag - R_0
  is the crank's imperfection (a few % of R, sign by the side the chain settles on).

What remains between the run and R_lag is second order: under the mirror y -> -y with
c -> -c the radius is unchanged, so the drag's twist of the plane ((c / omega)^2) and
the crank's out-of-plane offset ((a sin(phi) / R)^2) enter squared; the step adds
generalized-alpha's O((omega h)^2) error of a uniform rotation.  TOLERANCE bounds them.

Writes helicoseir_spinup.png, helicoseir_spinup/mode<n>.nc,
helicoseir_spinup/summary.json and the sidecar.  Quick (``--quick``): mode 2 only, 6
elements, shorter, as helicoseir_spinup_quick*.

Run: python reports/helicoseir_spinup.py [--quick] [--out DIR]
"""

from __future__ import annotations

import numpy as np
from _common import check, parse_args, plt, save_figure, write_json, write_sidecar
from scenes_report import SETTLE_RTOL, SETTLE_WINDOW

from ancf_core.model.rotating_frame import smooth_spin_up
from ancf_core.results import write_netcdf
from ancf_core.scenes import get_scene
from ancf_core.simulation import simulate_scene
from ancf_core.solvers.newton import solve_newton
from helicoseir_study.chain import ChainModel, ChainParameters
from helicoseir_study.damped_stability import DampedChainStability, DampingModels
from helicoseir_study.study import located_bifurcations, quasi_equilibria_at

#: mode -> drive: start speed w0 (rigid spin, crank already turning) [rad s-1], final
#: speed [rad s-1], ramp duration [s], initial mode-shape amplitude [m], run length [s],
#: fixed step [s] ((omega h)^2 / 12 < 2e-4).  Mode 3 starts at 2 cm: from 3 and 4 cm
#: the first steps' Newton fails (also at 1 ms; not without the strain-rate damping).
DRIVES = {
    2: {
        "spin_up_start": 9.0,
        "omega": 11.0,
        "spin_up_time": 40.0,
        "initial_amplitude": 0.1,
        "t_end": 100.0,
        "dt": 2.5e-3,
    },
    3: {
        "spin_up_start": 14.5,
        "omega": 17.0,
        "spin_up_time": 40.0,
        "initial_amplitude": 0.02,
        "t_end": 100.0,
        "dt": 2.5e-3,
    },
}
QUICK_DRIVES = {
    2: {
        "spin_up_start": 9.0,
        "omega": 11.0,
        "spin_up_time": 20.0,
        "initial_amplitude": 0.1,
        "t_end": 60.0,
        "dt": 2.5e-3,
    }
}
#: linear air drag per unit mass [s-1]: settles the whirl at the rate ~ c / 2
DRAG = 0.2
#: |R_settled - R_lag| / R_lag allowed.  R_lag has the crank's in-plane offset a cos phi
#: and no drag; the rest is second order (mirror y -> -y, c -> -c): the drag's twist
#: (c / omega)^2 = 3e-4 (mode 2, 11 rad/s) and the out-of-plane offset (a sin phi / R)^2
#: = 6e-4 (phi = 37 deg, R = 0.24 m), with O(1) coefficients; the step adds (omega h)^2
#: / 12 = 6e-5 in omega^2 (generalized-alpha on a uniform rotation), the settling
#: transient exp(-c t / 2) < 1e-3 of the initial offset after 70 s.  0.3 %.
TOLERANCE = 3e-3
#: |phi_settled - phi| allowed [deg]: the drag twists the chain's plane by O(c / omega)
#: = 1 deg along the chain, which moves its mean plane (:func:`plane_lag`) by as much.
LAG_TOLERANCE_DEG = 2.0


def scene_chain(n_elements: int) -> tuple[dict, ChainParameters]:
    """Return the scene's chain parameters and the study's ChainParameters for them."""
    spec = get_scene("helicoseir")
    names = ("length", "mu", "EA", "EI", "gravity")
    values = {k: float(spec.parameter(k).default) for k in names}
    params = ChainParameters(n_elements=n_elements, model="3d", **values)
    return {**values, "n_elements": n_elements}, params


#: fixed-point iterations of the crank lag phi (offset a cos phi -> shape -> phi)
LAG_ITERATIONS = 6
#: the crank offset is applied in this many equal steps, each corrected by Newton from
#: the previous one, so the shape stays on its side of the axis (near omega_n the
#: imperfection is large and a single step may land on the mirrored shape)
CRANK_STEPS = 10


def crank_equilibrium(chain: ChainModel, q: np.ndarray, omega: float, a: float):
    """Return (converged, node positions [m]) of the quasi-equilibrium followed from
    ``q`` (top on the axis) as the top is moved to (a, 0, 0): the study's chain model
    with the exact centrifugal load of the rigid shift, omega^2 M P (a e_x)."""
    mesh = chain.model.mesh
    shift = np.zeros(mesh.n_coordinates)
    for i in range(mesh.n_nodes):
        shift[mesh.node_dofs(i)[0]] = 1.0
    unit = omega**2 * (chain.centrifugal @ shift)[chain.model.elim.free]
    weight = chain.params.mu * chain.params.gravity * chain.params.length
    u = np.array(q, dtype=float)
    side = np.sign(chain.node_positions(u)[-1, 0])
    for k in range(1, CRANK_STEPS + 1):
        extra = (a * k / CRANK_STEPS) * unit
        res = solve_newton(
            lambda v, e=extra: chain.force(v, np.zeros_like(v), omega) + e,
            lambda v: -chain.jacobians(v, np.zeros_like(v), omega)[0],
            u,
            scale=weight,
        )
        if not res.converged:
            return False, chain.node_positions(u), u
        u = res.u
        if np.sign(chain.node_positions(u)[-1, 0]) != side:  # flipped to the mirror
            return False, chain.node_positions(u), u
    pos = chain.node_positions(u)
    pos[:, 0] += a
    return True, pos, u


def crank_lag(
    chain: ChainModel, u: np.ndarray, omega: float, offset: float, a: float, drag: float
) -> float:
    """Return the angle phi [rad] by which a crank of radius ``a`` [m] leads the plane
    of the whirl ``u`` (free coordinates of the chain with its top moved to (offset, 0,
    0) in its plane, offset = +-a cos phi) under air drag c = ``drag`` [s-1].

    Drag c M on the absolute velocity omega e_z x r exerts the torque -c omega I_z about
    the axis, I_z = q_h^T M q_h (q_h: the horizontal components of the nodal vectors,
    the top shifted by offset; exact for the ANCF interpolation); the crank balances it
    with a F_h sin phi, F_h the horizontal pull of the chain on the top joint."""
    model = chain.model
    mesh = model.mesh
    comp = np.tile(model.element.vector_components(), mesh.n_nodes)
    shift = np.zeros(mesh.n_coordinates)
    for i in range(mesh.n_nodes):
        shift[mesh.node_dofs(i)[0]] = 1.0
    qf = model.expand(u)
    qh = np.where(comp < 2, qf + offset * shift, 0.0)
    inertia = float(qh @ (model.M_full @ qh))
    top = mesh.node_dofs(0)[model.element.position_dofs()]
    pull = (
        chain.reaction(u, omega) + omega**2 * offset * (chain.centrifugal @ shift)[top]
    )
    ratio = drag * omega * inertia / (abs(a) * float(np.hypot(pull[0], pull[1])))
    if ratio >= 1:
        raise ValueError(
            f"crank_lag: the crank (a = {a:g} m) cannot balance the drag "
            f"torque (c omega I_z / (a F_h) = {ratio:.3g} >= 1)"
        )
    return float(np.arcsin(ratio))


def signed_radius(pos: np.ndarray) -> np.ndarray:
    """Radial coordinate of each node, signed along the chain's mean vertical plane
    (principal horizontal direction of the nodes, oriented so the free end is > 0)."""
    xy = pos[:, :2]
    _, _, vt = np.linalg.svd(xy, full_matrices=False)
    u = vt[0] if xy[-1] @ vt[0] >= 0 else -vt[0]
    return xy @ u


def axis_crossings(rho: np.ndarray) -> int:
    """Sign changes of the signed radius below the top, nodes within 1e-6 of the
    largest radius ignored (the study's ``n_axis_crossings``)."""
    big = np.max(np.abs(rho))
    sig = rho[1:][np.abs(rho[1:]) > 1e-6 * big]
    return int(np.sum(np.diff(np.sign(sig)) != 0))


def speed_profile(drive: dict, t: np.ndarray) -> np.ndarray:
    """Shaft speed [rad s-1] of the scene's drive (the scene's smooth step)."""
    w0 = drive["spin_up_start"]
    step, _ = smooth_spin_up(drive["omega"] - w0, drive["spin_up_time"])
    return np.array([w0 + float(step(float(x))) for x in t])


def plane_lag(pos: np.ndarray) -> float:
    """Return the angle [rad] between the crank (the top node's horizontal position) and
    the chain's mean vertical plane (:func:`signed_radius`)."""
    xy = pos[:, :2]
    _, _, vt = np.linalg.svd(xy, full_matrices=False)
    top = xy[0] / np.linalg.norm(xy[0])
    return float(np.arccos(min(1.0, abs(top @ vt[0]))))


def settled_reference(
    chain: ChainModel, branch: dict, omega: float, a: float, side: float, drag: float
) -> dict:
    """Return the branch point moved to the crank: with the full offset a (no drag), and
    with the in-plane offset a cos phi of the crank leading by the lag phi that balances
    the drag (:func:`crank_lag`, fixed point).  ``side``: +1 if the free end settled on
    the crank's side of the axis.  Positions with the free end at x > 0."""
    orient = 1.0 if branch["positions"][-1, 0] >= 0 else -1.0
    sign = orient * side
    ok, pos_a, _ = crank_equilibrium(chain, branch["q"], omega, sign * a)
    phi = 0.0
    for _ in range(LAG_ITERATIONS):
        offset = sign * a * np.cos(phi)
        ok_l, pos_l, u_l = crank_equilibrium(chain, branch["q"], omega, offset)
        if not (ok and ok_l):
            raise RuntimeError(
                f"the branch point moved to the crank on the settled side "
                f"({sign * a:+g} m) did not converge at omega = {omega:g}"
            )
        phi = crank_lag(chain, u_l, omega, offset, a, drag)
    flip = np.array([orient, 1.0, 1.0])
    return {
        "radius_crank": float(np.hypot(*pos_a[-1, :2])),
        "radius_lag": float(np.hypot(*pos_l[-1, :2])),
        "lag": phi,
        "positions_crank": pos_a * flip,
        "positions_lag": pos_l * flip,
        "positions_branch": branch["positions"] * flip,
    }


def run_mode(out, mode, drive, chain_values, params, chain, stem="helicoseir_spinup"):
    """Simulate one drive, compare the settled whirl with the branch; return the entry
    of summary.json, the Dataset, the settled signed radius and the reference shapes."""
    spec = get_scene("helicoseir")
    a = float(spec.parameter("attachment_radius").default)
    eta = float(spec.parameter("eta").default)
    scene_params = {
        **chain_values,
        "initial_mode": mode,
        "initial_spin": drive["spin_up_start"],
        "drag": DRAG,
        **{k: v for k, v in drive.items() if k not in ("t_end", "dt")},
    }
    ds = simulate_scene(
        "helicoseir",
        scene_params,
        t_end=drive["t_end"],
        dt=drive["dt"],
        n_output=int(10 * drive["t_end"]),
    )
    write_netcdf(ds, out / stem / f"mode{mode}.nc")
    t = ds.time.values
    t0 = float(t[-1] - SETTLE_WINDOW * (t[-1] - t[0]))
    tail = ds.free_end_radius.values[t >= t0]
    mean = float(np.mean(tail))
    pos = ds.position.values[-1]
    rho = signed_radius(pos)
    omega = drive["omega"]
    branch = quasi_equilibria_at(params, mode, [omega])[0]
    side = 1.0 if pos[-1, :2] @ pos[0, :2] >= 0 else -1.0
    ref = settled_reference(chain, branch, omega, a, side, DRAG)
    full = ChainModel(params)  # unrestricted 3D: the damped stability of the branch
    q3 = chain.model.expand(branch["q"])[full.model.elim.free]
    stab = DampedChainStability(full, DampingModels(eta=eta, drag=DRAG))
    growth = stab.stability(q3, omega)["max_growth_rate_damped"]
    r_0, r_l = float(branch["free_end_radius"]), ref["radius_lag"]
    entry = {
        "mode": mode,
        "omega": omega,
        "omega_ratio": omega / params.omega_scale,
        "spin_up_start": drive["spin_up_start"],
        "spin_up_time": drive["spin_up_time"],
        "initial_amplitude": drive["initial_amplitude"],
        "dt": drive["dt"],
        "t_end": float(t[-1]),
        "status": ds.attrs["status"],
        "settle_from": t0,
        "settled_radius": mean,
        "settled_spread": float(np.ptp(tail) / mean),
        "settled_spread_pct": float(100 * np.ptp(tail) / mean),
        "settled_max_radius": float(np.max(np.abs(rho))),
        "settled_crossings": axis_crossings(rho),
        "settled_lag_deg": float(np.degrees(plane_lag(pos))),
        "branch_radius": r_0,
        "branch_max_radius": float(branch["max_radius"]),
        "branch_crossings": int(branch["n_axis_crossings"]),
        "crank_side": side,
        "crank_branch_radius": ref["radius_crank"],
        "lag_branch_radius": r_l,
        "predicted_lag_deg": float(np.degrees(ref["lag"])),
        "rel_diff_lag_pct": 100 * (mean - r_l) / r_l,
        "rel_diff_branch_pct": 100 * (mean - r_0) / r_0,
        "crank_effect_pct": 100 * (r_l - r_0) / r_0,
        "damped_growth_rate": float(growth),
        "cpu_time": float(ds.attrs["cpu_time"]),
        "steps": int(ds.attrs["steps"]),
    }
    return entry, ds, rho, ref


def main() -> None:
    args = parse_args(__doc__.splitlines()[0])
    out = args.out
    n_elements = 6 if args.quick else 12
    drives = QUICK_DRIVES if args.quick else DRIVES
    stem = "helicoseir_spinup_quick" if args.quick else "helicoseir_spinup"
    chain_values, params = scene_chain(n_elements)
    chain = ChainModel(params, planar=True)
    w_bp = located_bifurcations(params, 1.05 * max(d["omega"] for d in drives.values()))
    summary = {
        "n_elements": n_elements,
        "drag": DRAG,
        "tolerance": TOLERANCE,
        "lag_tolerance_deg": LAG_TOLERANCE_DEG,
        "omega_scale": params.omega_scale,
        "branch_points": w_bp.tolist(),
        "modes": {},
    }
    fig, axs = plt.subplots(
        len(drives),
        2,
        figsize=(11, 4.2 * len(drives)),
        squeeze=False,
        gridspec_kw={"width_ratios": [1, 2]},
    )
    texts, checks = [], []
    for row, (mode, drive) in enumerate(drives.items()):
        entry, ds, rho, ref = run_mode(
            out, mode, drive, chain_values, params, chain, stem
        )
        summary["modes"][str(mode)] = entry
        draw_mode(axs[row], mode, drive, entry, ds, rho, ref, params)
        text, cks = caption(mode, entry, stem)
        texts.append(text)
        checks.extend(cks)
    fig.tight_layout()
    f = save_figure(fig, out / f"{stem}.png")
    write_json(out / stem / "summary.json", summary)
    a = float(get_scene("helicoseir").parameter("attachment_radius").default)
    bp_t = ", ".join(f"{w / params.omega_scale:.3f}" for w in w_bp)
    head = (
        f"The driven 3D chain ({n_elements} elements, the scene's chain; top on a "
        f"crank of radius {1e3 * a:.0f} mm; strain-rate damping and air drag c = "
        f"{DRAG:g} s-1; generalized-alpha, fixed step), started spinning just above "
        "omega_n in the straight chain's mode-n shape and spun up smoothly (green: "
        f"speed). Branch points of the same chain: omega_n / sqrt(g/L) = {bp_t}. "
        "Reference (red dotted): branch n of the continuation at the final speed, "
        "moved to the crank's in-plane offset a cos(phi), phi the lag at which the "
        "crank's torque balances the drag torque c omega I_z of that shape; the bound "
        f"{100 * TOLERANCE:.1f}% covers the second-order rest ((c/omega)^2, "
        "(a sin(phi)/R)^2) and the step."
    )
    write_sidecar(
        out,
        stem,
        [
            {
                "file": str(f.relative_to(out)),
                "title": "Helicoseir: the driven chain settles on the higher whirls",
                "paragraph": head
                + " "
                + " ".join(texts)
                + f" Data: {stem}/mode*.nc, {stem}/summary.json.",
                "checks": checks,
            }
        ],
        order=13,
    )


def draw_mode(axes, mode, drive, entry, ds, rho, ref, params) -> None:
    """Settled shape against the branch (left), free-end radius and speed (right)."""
    ax, ax2 = axes
    z = ds.position.values[-1][:, 2]
    ax.plot(
        rho, z, "o-", ms=3, color="C0", label=f"simulation, t = {entry['t_end']:.0f} s"
    )
    for key, style, label in (
        ("positions_branch", "k--", "branch, top on the axis"),
        ("positions_lag", "C3:", "branch, top on the crank"),
    ):
        p = ref[key]
        ax.plot(p[:, 0], p[:, 2], style, lw=1.5, label=label)
    ax.axvline(0, color="0.7", lw=0.5)
    ax.set_xlabel("signed radius [m]")
    ax.set_ylabel("z [m]")
    ax.set_title(
        f"mode {mode}, settled at omega = {entry['omega_ratio']:.2f} sqrt(g/L)",
        fontsize=9,
    )
    ax.legend(fontsize=7)
    ax2.plot(ds.time, ds.free_end_radius, color="C0", lw=0.8, label="free-end radius")
    for key, color, ls, where in (
        ("branch_radius", "k", "--", "axis"),
        ("lag_branch_radius", "C3", ":", "crank"),
    ):
        ax2.axhline(
            entry[key],
            color=color,
            ls=ls,
            lw=1.5,
            label=f"branch {mode}, top on the {where}",
        )
    ax2.axvspan(
        entry["settle_from"], entry["t_end"], color="0.9", label="settling window"
    )
    ax2.set_xlabel("time [s]")
    ax2.set_ylabel("free-end radius [m]")
    ax2.legend(fontsize=7, loc="lower right")
    tw = ax2.twinx()
    tw.plot(
        ds.time,
        speed_profile(drive, ds.time.values) / params.omega_scale,
        color="C2",
        lw=1,
    )
    tw.set_ylabel("omega / sqrt(g/L)", color="C2")
    ax2.set_title(f"CPU {entry['cpu_time']:.0f} s, {entry['steps']} steps", fontsize=9)


def caption(mode: int, e: dict, stem: str) -> tuple[str, list]:
    """Return the caption sentences of one mode and their sidecar checks; every claim is
    tested here against the run."""
    js, nc = f"{stem}/summary.json", f"{stem}/mode{mode}.nc"
    key = f"modes.{mode}"
    if e["status"] != "completed":
        return (
            f"Mode {mode}: the run stopped ({e['status']}) at t = {e['t_end']:.3g} s: "
            "no outcome is stated.",
            [],
        )
    r_t = f"{e['settled_radius']:.4f}"
    sp_t = f"{100 * e['settled_spread']:.2f}%"
    rl_t = f"{e['lag_branch_radius']:.4f}"
    r0_t = f"{e['branch_radius']:.4f}"
    d_t = f"{e['rel_diff_lag_pct']:+.3f}%"
    ce_t = f"{e['crank_effect_pct']:+.1f}%"
    w_t = f"{e['omega_ratio']:.2f}"
    lp_t = f"{e['predicted_lag_deg']:.1f} deg"
    ls_t = f"{e['settled_lag_deg']:.1f} deg"
    cks = [
        check(js, f"{key}.omega_ratio", e["omega_ratio"], text=w_t),
        check(
            js, f"{key}.settled_spread_pct", 100 * e["settled_spread"], text=sp_t[:-1]
        ),
    ]
    settled = e["settled_spread"] < SETTLE_RTOL
    if not settled:
        return (
            f"Mode {mode} (to omega = {w_t} sqrt(g/L)): the free-end radius has not "
            f"settled by t = {e['t_end']:.0f} s (spread {sp_t} over the last "
            f"{100 * SETTLE_WINDOW:.0f}% of the run, settled means < "
            f"{100 * SETTLE_RTOL:.0f}%); no comparison is stated.",
            cks,
        )
    same_shape = e["settled_crossings"] == e["branch_crossings"]
    within = abs(e["rel_diff_lag_pct"]) <= 100 * TOLERANCE
    lag_ok = abs(e["settled_lag_deg"] - e["predicted_lag_deg"]) <= LAG_TOLERANCE_DEG
    text = (
        f"Mode {mode} (to omega = {w_t} sqrt(g/L)): the whirl settles (free-end "
        f"radius spread {sp_t} over the last {100 * SETTLE_WINDOW:.0f}% of the run) "
        f"at radius {r_t} m with {e['settled_crossings']} axis crossing(s) below the "
        f"top, {'as' if same_shape else 'unlike'} branch {mode} "
        f"({e['branch_crossings']}); the branch at that speed has {r0_t} m with the "
        f"top on the axis, {rl_t} m moved to the crank (the crank's imperfection "
        f"{ce_t}); the run differs from the latter by {d_t}, "
        f"{'within' if within else 'outside'} the bound. The crank leads the chain's "
        f"plane by {ls_t} (drag-torque balance: {lp_t}, "
        f"{'within' if lag_ok else 'outside'} {LAG_TOLERANCE_DEG:g} deg)."
    )
    cks += [
        check(
            nc,
            "free_end_radius",
            e["settled_radius"],
            text=r_t,
            reduce="mean",
            t_from=e["settle_from"],
        ),
        check(js, f"{key}.lag_branch_radius", e["lag_branch_radius"], text=rl_t),
        check(js, f"{key}.branch_radius", e["branch_radius"], text=r0_t),
        check(js, f"{key}.rel_diff_lag_pct", e["rel_diff_lag_pct"], text=d_t),
        check(js, f"{key}.crank_effect_pct", e["crank_effect_pct"], text=ce_t),
        check(js, f"{key}.settled_lag_deg", e["settled_lag_deg"], text=ls_t[:-4]),
        check(js, f"{key}.predicted_lag_deg", e["predicted_lag_deg"], text=lp_t[:-4]),
    ]
    return text, cks


if __name__ == "__main__":
    main()
