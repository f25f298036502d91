"""Stability: the explicit step limit against mesh and EA, and generalized-alpha energy drift.

1. Largest stable step of the explicit methods (RK4, and DOPRI5 with a fixed step) on
   the clamped ``cantilever`` (gravity-free, so the reference state is an equilibrium),
   found by bisection on "the perturbation energy grows or not": start from the
   reference state plus a seeded random perturbation of size 1e-7 in every free
   coordinate and velocity (linear regime, all modes excited), take ``n_steps`` steps,
   call the step unstable when the perturbation energy
   E = 1/2 dv^T M dv + 1/2 dq^T K dq grew by more than 10x (a stable RK4 step on an
   undamped linear system never increases it; above the limit the highest mode grows
   by >= 2% per step for a 0.3% larger step, i.e. by > 1e8 in 1000 steps) or the
   run blew up.  Beside it the estimate h_max = 2.83 / omega_max (RK4 reaches
   |h omega| = 2 sqrt(2) on the imaginary axis), omega_max the largest angular
   frequency of the modal solver (``solve_modes`` with all modes), which for EA >> EI
   is the axial wave c / h_el with c = sqrt(EA / mu) times a Hermite-element factor.
2. Energy drift of generalized-alpha on the undamped ``pendulum`` (8 elements) for
   rho_inf in {1, 0.8, 0.5}: (E(t) - E(0)) / (m g L / 2) and its maximum against h.
3. Where each method fails on the pendulum: generalized-alpha at large fixed steps
   (Newton divergence) and RK4 above its limit (blow-up), as a table.

Writes ``stability/explicit_limit.nc``, ``stability/energy_drift.nc``,
``stability.csv``, ``stability_failures.md`` and the figures ``stability_limit.png``,
``stability_energy.png``.

Run: python reports/stability.py [--quick] [--out DIR]
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import xarray as xr
from _common import parse_args, plt, save_figure, write_sidecar

from ancf_core.atomic import atomic_path, write_text
from ancf_core.results import write_netcdf
from ancf_core.scene_simulation import simulate_scene
from ancf_core.scenes import get_scene
from ancf_core.solvers.integrators import ExplicitRungeKutta
from ancf_core.solvers.modal import solve_modes
from ancf_core.solvers.simulate import simulate

#: |h omega| limit of classical RK4 on the imaginary axis: 2 sqrt(2)
RK4_LIMIT = 2.0 * np.sqrt(2.0)


def perturbation_energy_growth(model, method: str, h: float, n_steps: int,
                               seed: int = 0) -> float:
    """Return E(n_steps h) / E(0) of a small random perturbation (inf on blow-up)."""
    rng = np.random.default_rng(seed)
    q0, _ = model.initial_state()
    n = q0.size
    dq0, dv0 = 1e-7 * rng.standard_normal(n), 1e-7 * rng.standard_normal(n)
    K = model.stiffness(model.q_ref)
    M = model.mass_matrix()

    def energy(dq, dv):
        return 0.5 * float(dv @ (M @ dv) + dq @ (K @ dq))

    tr = simulate(model, ExplicitRungeKutta(method=method), n_steps * h, dt=h,
                  initial_state=(q0 + dq0, dv0))
    if tr.status != "completed":
        return float("inf")
    e1 = energy(tr.q[-1] - q0, tr.v[-1])
    return e1 / energy(dq0, dv0) if np.isfinite(e1) else float("inf")


def largest_stable_step(model, method: str, h_guess: float, n_steps: int,
                        iterations: int) -> float:
    """Bisect the largest stable fixed step near ``h_guess`` [s] (relative bracket)."""
    def stable(h):
        return perturbation_energy_growth(model, method, h, n_steps) < 10.0

    lo, hi = 0.7 * h_guess, 1.4 * h_guess
    while not stable(lo):
        lo, hi = 0.7 * lo, lo
    while stable(hi):
        lo, hi = hi, 1.4 * hi
    for _ in range(iterations):
        mid = np.sqrt(lo * hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return float(np.sqrt(lo * hi))


def explicit_limits(meshes, EAs, methods, n_steps, iterations) -> xr.Dataset:
    """Return measured and estimated limits on (method, EA, n_elements)."""
    spec = get_scene("cantilever")
    shape = (len(methods), len(EAs), len(meshes))
    measured = np.full(shape, np.nan)
    omega_max = np.full(shape[1:], np.nan)
    for j, EA in enumerate(EAs):
        for k, n in enumerate(meshes):
            sm = spec.make({"n_elements": n, "EA": EA})
            omega_max[j, k] = solve_modes(sm.model, count=sm.model.n_dof).omega[-1]
            for i, method in enumerate(methods):
                measured[i, j, k] = largest_stable_step(
                    sm.model, method, RK4_LIMIT / omega_max[j, k], n_steps, iterations)
                print(f"{method:6s} EA={EA:8.1e} n={n:3d} omega_max={omega_max[j, k]:10.4g}"
                      f" h={measured[i, j, k]:.4g} s, h*omega_max="
                      f"{measured[i, j, k] * omega_max[j, k]:.4f}", flush=True)
    cp = spec.resolve({})
    mu, length = float(cp["mu"]), float(cp["length"])
    return xr.Dataset(
        {"h_measured": xr.Variable(("method", "EA", "n_elements"), measured,
                                   {"units": "s", "long_name": "largest stable step"}),
         "omega_max": xr.Variable(("EA", "n_elements"), omega_max,
                                  {"units": "rad s-1",
                                   "long_name": "largest natural angular frequency"}),
         "h_estimate": xr.Variable(("EA", "n_elements"), RK4_LIMIT / omega_max,
                                   {"units": "s", "long_name": "2.83 / omega_max"}),
         "axial_wave": xr.Variable(
             ("EA", "n_elements"),
             np.sqrt(np.asarray(EAs)[:, None] / mu) * np.asarray(meshes)[None, :] / length,
             {"units": "rad s-1", "long_name": "c / h_el = sqrt(EA / mu) n / L"})},
        coords={"method": xr.Variable("method", list(methods),
                                      {"units": "1", "long_name": "explicit method"}),
                "EA": xr.Variable("EA", np.asarray(EAs, float),
                                  {"units": "N", "long_name": "axial stiffness"}),
                "n_elements": xr.Variable("n_elements", np.asarray(meshes),
                                          {"units": "1", "long_name": "elements"})},
        attrs={"scene": f"cantilever (L = {length:g} m, mu = {mu:g} kg/m, EI = "
                        f"{float(cp['EI']):g} N m2, gravity {float(cp['gravity']):g})",
               "n_steps": n_steps, "criterion": "perturbation energy grows > 10x"})


def energy_drift(rhos, dts, t_end) -> xr.Dataset:
    """Return total-energy histories of generalized-alpha on the undamped pendulum."""
    n_out = 200
    time = np.linspace(0.0, t_end, n_out + 1)
    E = np.full((len(rhos), len(dts), time.size), np.nan)
    status = np.empty((len(rhos), len(dts)), dtype=object)
    for i, rho in enumerate(rhos):
        for j, dt in enumerate(dts):
            ds = simulate_scene("pendulum", {"n_elements": 8}, integrator="generalized_alpha",
                                rho_inf=rho, dt=dt, t_end=t_end, n_output=n_out)
            e = ds.total_energy.values
            E[i, j, : e.size] = e
            status[i, j] = ds.attrs["status"]
            print(f"rho_inf={rho} dt={dt:g}: {ds.attrs['status']}, max |dE| = "
                  f"{np.nanmax(np.abs(e - e[0])):.3g} J", flush=True)
    p = get_scene("pendulum").resolve({})
    scale = p["density"] * p["area"] * p["length"] * p["gravity"] * p["length"] / 2
    return xr.Dataset(
        {"total_energy": xr.Variable(("rho_inf", "dt", "time"), E,
                                     {"units": "J", "long_name": "total energy"}),
         "status": xr.Variable(("rho_inf", "dt"), status.astype(str),
                               {"units": "1", "long_name": "run status"})},
        coords={"rho_inf": xr.Variable("rho_inf", np.asarray(rhos, float),
                                       {"units": "1", "long_name": "spectral radius"}),
                "dt": xr.Variable("dt", np.asarray(dts, float),
                                  {"units": "s", "long_name": "time step"}),
                "time": xr.Variable("time", time, {"units": "s", "long_name": "time"})},
        attrs={"energy_scale": scale, "scene": "pendulum, 8 elements, undamped"})


def failure_scan(t_end: float) -> list[dict]:
    """Return where generalized-alpha and RK4 fail on the pendulum (8 elements)."""
    rows = []
    for integ, dts in (("generalized_alpha", (5e-3, 1e-2, 2e-2, 5e-2, 1e-1)),
                       ("rk4", (2e-3, 4e-3, 6e-3, 8e-3, 1e-2))):
        for dt in dts:
            ds = simulate_scene("pendulum", {"n_elements": 8}, integrator=integ, dt=dt,
                                t_end=t_end, n_output=10)
            rows.append({"method": integ, "dt": dt, "status": ds.attrs["status"],
                         "message": ds.attrs.get("message", "")[:110]})
            print(f"{integ} dt={dt:g}: {ds.attrs['status']}", flush=True)
    return rows


def mesh_order_text(lim: xr.Dataset) -> str:
    """Say how RK4's measured limit falls with the mesh at the stiffest EA (fitted)."""
    j = int(np.argmax(lim.EA.values))
    n = lim.n_elements.values.astype(float)
    h = lim.h_measured.values[0, j]
    ok = np.isfinite(h)
    if ok.sum() < 2:
        return ""
    p = -np.polyfit(np.log(n[ok]), np.log(h[ok]), 1)[0]
    return (f"At EA = {lim.EA.values[j]:g} N it falls as n^-{p:.2f} over n = "
            f"{int(n[ok][0])}..{int(n[ok][-1])} (n^-1 when the axial wave speed c / h_el "
            "sets omega_max).")


def energy_order_text(drift: xr.Dataset, dE: np.ndarray) -> str:
    """Say how the largest energy error falls with the step, per rho_inf (fitted)."""
    dt = drift.dt.values.astype(float)
    parts = []
    for i, r in enumerate(drift.rho_inf.values):
        ok = np.isfinite(dE[i]) & (dE[i] > 0)
        if ok.sum() >= 2:
            q = np.polyfit(np.log(dt[ok]), np.log(dE[i][ok]), 1)[0]
            parts.append(f"rho_inf {r:g}: dt^{q:.1f}")
    return ("Fitted order of the largest energy error in the step: " + ", ".join(parts)
            + " (generalized-alpha is second order in the step)." if parts else "")


def dopri5_growth(y: np.ndarray) -> np.ndarray:
    """Return |R(i y)| of DOPRI5's 5th-order solution, R(z) = sum_{k<=5} z^k / k! +
    z^6 / 600 (Dormand and Prince 1980; Hairer, Norsett and Wanner, Solving ODEs I,
    section II.4), on the imaginary axis."""
    z = 1j * np.asarray(y, float)
    r = sum(z**k / np.prod(np.arange(1, k + 1)) for k in range(6)) + z**6 / 600
    return np.abs(r)


def dopri5_note(lim: xr.Dataset) -> str:
    """Explain the DOPRI5 limit: its stability polynomial leaves the unit disc early
    (every number computed here from R, or measured)."""
    if "dopri5" not in list(lim.method.values):
        return ""
    i = list(lim.method.values).index("dopri5")
    y = lim.h_measured.values[i] * lim.omega_max.values
    # the first y > 0 where |R(i y)| exceeds 1 (bisection on a fine bracket)
    grid = np.linspace(0.5, 3.0, 25001)  # |R| - 1 ~ -y^6 / 3600 well above round-off
    y0 = float(grid[np.argmax(dopri5_growth(grid) > 1.0)])
    lo, hi = y0 - 1e-4, y0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if dopri5_growth(mid) <= 1.0 else (lo, mid)
    y_lo, y_hi = float(np.nanmin(y)), float(np.nanmax(y))
    g1 = float(dopri5_growth(1.0)) - 1.0
    g_lo = float(dopri5_growth(y_lo)) - 1.0
    return (
        "DOPRI5 with a fixed step has no sharp limit on an undamped structure: its "
        "stability polynomial R(z) = sum_{k<=5} z^k / k! + z^6 / 600 has |R(i y)| > 1 "
        f"for y > {hi:.3f} (growth {g1:.1e} per step at y = 1, {100 * g_lo:.1f}% at "
        f"{y_lo:.2f}), so the 'limit' found in {int(lim.attrs['n_steps'])} steps, "
        f"h omega_max = {y_lo:.2f} .. {y_hi:.2f}, is where the weak growth becomes "
        f"visible, and a longer run lowers it towards {hi:.3f}.")


def plot_limits(ds: xr.Dataset, path: Path) -> None:
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10.5, 4.2))
    for j, EA in enumerate(ds.EA.values):
        c = f"C{j}"
        ax.loglog(ds.n_elements, ds.h_estimate.values[j], "--", color=c, lw=1)
        for i, m in enumerate(ds.method.values):
            ax.loglog(ds.n_elements, ds.h_measured.values[i, j], ["o", "s"][i % 2] + "-",
                      color=c, ms=4, mfc="none" if i else c,
                      label=f"{m}, EA = {EA:.0e} N")
        bx.semilogx(ds.n_elements, ds.h_measured.values[0, j] * ds.omega_max.values[j],
                    "o-", color=c, ms=4, label=f"{ds.method.values[0]}, EA = {EA:.0e} N")
        if ds.sizes["method"] > 1:
            bx.semilogx(ds.n_elements,
                        ds.h_measured.values[1, j] * ds.omega_max.values[j], "s-",
                        color=c, mfc="none", ms=4,
                        label=f"{ds.method.values[1]}, EA = {EA:.0e} N")
    ax.set_xlabel("elements")
    ax.set_ylabel("largest stable step [s]")
    ax.set_title("measured (markers) and 2.83 / omega_max (dashed); unstable above",
                 fontsize=8)
    ax.legend(fontsize=6)
    bx.axhline(RK4_LIMIT, color="k", ls="--", lw=0.8)
    bx.set_xlabel("elements")
    bx.set_ylabel("h_max omega_max [1]")
    bx.set_title("measured limit times omega_max (dashed: 2 sqrt 2)", fontsize=8)
    bx.legend(fontsize=6)
    save_figure(fig, path)


def plot_energy(ds: xr.Dataset, path: Path) -> None:
    scale = ds.attrs["energy_scale"]
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10.5, 4.2))
    j = int(np.argmin(np.abs(ds.dt.values - np.median(ds.dt.values))))
    drift = (ds.total_energy - ds.total_energy.isel(time=0)) / scale
    for i, rho in enumerate(ds.rho_inf.values):
        ax.plot(ds.time, drift.values[i, j], label=f"rho_inf = {rho:g}")
        m = np.nanmax(np.abs(drift.values[i]), axis=-1)
        bx.loglog(ds.dt, m, "o-", label=f"rho_inf = {rho:g}")
    h = ds.dt.values
    m1 = np.nanmax(np.abs(drift.values[0]), axis=-1)
    bx.loglog(h, m1[-1] * (h / h[-1]) ** 2, "k:", label="slope 2")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("(E - E0) / (m g L / 2) [1]")
    ax.set_title(f"undamped pendulum, 8 elements, dt = {ds.dt.values[j]:g} s", fontsize=8)
    ax.legend(fontsize=7)
    bx.set_xlabel("dt [s]")
    bx.set_ylabel("max |E - E0| / (m g L / 2) [1]")
    bx.set_title("energy error against step", fontsize=8)
    bx.legend(fontsize=7)
    save_figure(fig, path)


def main() -> None:
    args = parse_args(__doc__.splitlines()[0])
    out = args.out
    if args.quick:
        meshes, EAs, methods, n_steps, iterations = (2, 4, 8), (1e5, 1e7), ("rk4",), 1000, 5
        rhos, dts, t_end, t_fail = (1.0, 0.8, 0.5), (4e-3, 2e-3), 1.0, 0.3
    else:
        meshes, EAs, methods, n_steps, iterations = ((2, 4, 8, 16, 32),
                                                     (1e4, 1e5, 1e6, 1e7),
                                                     ("rk4", "dopri5"), 1000, 6)
        rhos, dts, t_end, t_fail = (1.0, 0.8, 0.5), (4e-3, 2e-3, 1e-3), 2.0, 1.0
    # computed afresh by every run (no reuse of an earlier run's files): the sidecar's
    # provenance is that of the data
    lim = explicit_limits(meshes, EAs, methods, n_steps, iterations)
    write_netcdf(lim, out / "stability" / "explicit_limit.nc")
    drift = energy_drift(rhos, dts, t_end)
    write_netcdf(drift, out / "stability" / "energy_drift.nc")
    fails = failure_scan(t_fail)
    with xr.open_dataset(out / "stability" / "explicit_limit.nc", engine="h5netcdf") as d:
        lim = d.load()
    with xr.open_dataset(out / "stability" / "energy_drift.nc", engine="h5netcdf") as d:
        drift = d.load()
    with atomic_path(out / "stability.csv") as tmp_w, open(tmp_w, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["method", "EA", "n_elements", "omega_max", "h_estimate", "h_measured",
                    "ratio"])
        for i, m in enumerate(lim.method.values):
            for j, EA in enumerate(lim.EA.values):
                for k, n in enumerate(lim.n_elements.values):
                    hm, he = lim.h_measured.values[i, j, k], lim.h_estimate.values[j, k]
                    w.writerow([m, f"{EA:g}", int(n), f"{lim.omega_max.values[j, k]:.6g}",
                                f"{he:.6g}", f"{hm:.6g}", f"{hm / he:.4f}"])
    lines = ["# Where the integrators fail on the pendulum (8 elements)", "",
             "| method | dt [s] | status | message |", "|---|---:|---|---|"]
    lines += [f"| {r['method']} | {r['dt']:g} | {r['status']} | {r['message']} |"
              for r in fails]
    write_text(out / "stability_failures.md", "\n".join(lines) + "\n")
    plot_limits(lim, out / "stability_limit.png")
    plot_energy(drift, out / "stability_energy.png")
    ratio = lim.h_measured.values[0] / lim.h_estimate.values
    scale = drift.attrs["energy_scale"]
    dE = np.nanmax(np.abs(drift.total_energy - drift.total_energy.isel(time=0)).values,
                   axis=-1) / scale
    drift_txt = "; ".join(
        f"rho_inf {r:g}: " + ", ".join(f"{v:.2g}" for v in dE[i])
        for i, r in enumerate(drift.rho_inf.values))
    failed = [f"{r['method']} at dt = {r['dt']:g} s ({r['status']})" for r in fails
              if r["status"] != "completed"]
    entries = [
        {"file": "stability_limit.png",
         "title": "Explicit stability limit against mesh and EA",
         "paragraph": (
             "Largest stable fixed step of "
             + " and ".join(f"{m.upper()} ({'filled' if i == 0 else 'open'})"
                            for i, m in enumerate(lim.method.values))
             + f" on the {lim.attrs['scene']}, bisected on the "
             "growth of a small random perturbation's energy, beside the estimate "
             "2.83 / omega_max from the modal solver (dashed). " + mesh_order_text(lim)
             + " Measured / estimated "
             f"for RK4: {np.nanmin(ratio):.3f} .. {np.nanmax(ratio):.3f}. "
             + dopri5_note(lim) + " Table: stability.csv.")},
        {"file": "stability_energy.png",
         "title": "Energy drift of generalized-alpha on the undamped pendulum",
         "paragraph": (
             "Total energy error (E - E0) / (m g L / 2) of generalized-alpha on the "
             "undamped pendulum (8 elements) for rho_inf = "
             + ", ".join(f"{r:g}" for r in drift.rho_inf.values) + "; right: its "
             f"maximum over the run against the step ({', '.join(f'{d:g}' for d in drift.dt.values)} s): "
             f"{drift_txt}. " + energy_order_text(drift, dE) + " Where the methods fail "
             f"(stability_failures.md): {'; '.join(failed) or 'none in the scan'}.")},
        {"file": "stability_failures.md",
         "title": "Where each method fails (pendulum)",
         "paragraph": "Generalized-alpha at growing fixed steps and RK4 around its limit "
                      "on the 8-element pendulum: status and the failure message."},
    ]
    write_sidecar(out, "stability", entries, order=41)


if __name__ == "__main__":
    main()
