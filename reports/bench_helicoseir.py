"""Benchmark of the helicoseir study: wall time per study and per continuation point.

Runs the study for the direct and the shooting method, with the 2D model and with the
3D cable restricted to its plane, against n_elements, plus the default study (modes 1-3,
2D direct, 3D stability).  Writes ``reports/helicoseir/bench.json`` and a Markdown table
``reports/helicoseir/bench.md``.  Timing lives here, not in the tests (STYLE.md 6).

A second section compares, in one run, the three ways to the 3D mode-1 branch up to
2.5 sqrt(g / L): direct (planar), rotating-frame shooting (planar, backward Euler) and
inertial-frame shooting (full 3D over T = 2 pi / omega, Floquet stability), written to
``reports/helicoseir/bench_frames.json`` and ``.md``; ``--frames-only`` runs just it.

A third section charts speed against accuracy: for omega_1..3 and for the mode-1
free-end radius at 2 sqrt(g / L), the relative error against the independent continuum
rod of tests/whirling_rod_reference.py (scipy solve_bvp, same EI, EA, mu, L) versus the
CPU time (``time.process_time``) of the study call, over meshes and methods (2d / 3d,
direct / rotating-frame shooting / inertial shooting), and names the cheapest setting
for 1e-3 and 1e-5 relative error.  Writes ``reports/helicoseir/bench_accuracy.png``,
``.md``, ``.csv``, ``.json`` and the sidecar ``reports/bench_helicoseir.figures.json``;
``--accuracy-only`` runs just it.

Usage: ``python reports/bench_helicoseir.py [--out DIR] [--quick] [--frames-only]
[--accuracy-only]``.  Compilation of the element kernels is cached; the first run of a
new mesh size includes it (reported separately: a warm-up run builds every model first).
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
from _common import (
    HERE,
    check,
    plt,
    provenance,
    provenance_line,
    save_figure,
    write_json,
    write_sidecar,
)

from ancf_core.atomic import write_text

from helicoseir_study.chain import ChainModel, ChainParameters
from helicoseir_study.study import StudyOptions, run_study


def _case(params: ChainParameters, options: StudyOptions) -> dict:
    ChainModel(params)  # warm-up: compile (or load) the kernels outside the timing
    if options.stability_3d:
        ChainModel(params.with_model("3d"))
    t0 = time.perf_counter()
    ds = run_study(params, options)
    wall = time.perf_counter() - t0
    points = int(ds["n_points"].sum())
    return {
        "model": params.model,
        "method": options.method,
        "frame": options.frame if options.method == "shooting" else "",
        "n_elements": params.n_elements,
        "modes": list(options.modes),
        "stability_3d": options.stability_3d,
        "wall_time": wall,
        "points": points,
        "time_per_point": wall / max(points, 1),
        "wall_time_continuation": float(ds.attrs["wall_time_continuation"]),
        "wall_time_stability_3d": float(ds.attrs.get("wall_time_stability_3d", 0.0)),
        "bifurcation_omega": [float(w) for w in ds.attrs["bifurcation_omega"]],
        "status": ds.attrs["status"],
    }


def _meta() -> dict:
    return {
        "machine": platform.machine(),
        "python": platform.python_version(),
        "cpus": os.cpu_count(),
        "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }


def frames(out: Path, quick: bool) -> None:
    """Direct vs rotating-frame vs inertial-frame shooting, mode 1, one run."""
    rows = []
    for n in (4,) if quick else (4, 8, 20):
        params = ChainParameters(n_elements=n, model="3d")
        omega_max = 2.5 * params.omega_scale
        for method, frame in (
            ("direct", "rotating"),
            ("shooting", "rotating"),
            ("shooting", "inertial"),
        ):
            options = StudyOptions(
                modes=(1,),
                method=method,
                frame=frame,
                omega_max=omega_max,
                stability_3d=False,
            )
            row = _case(params, options)
            row["omega_max"] = omega_max
            rows.append(row)
            print(
                f"frames: n={n:3d} {method:8s} {frame:8s}: {row['wall_time']:7.2f} s, "
                f"{row['points']} points, {1e3 * row['time_per_point']:.1f} ms/point, "
                f"{row['status']}",
                flush=True,
            )
    meta = _meta()
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / "bench_frames.json",
        json.dumps({"meta": meta, "cases": rows}, indent=1)
    )
    lines = [
        "# helicoseir: direct vs rotating-frame vs inertial-frame shooting",
        "",
        provenance_line(),
        "",
        f"{meta['date']}, {meta['cpus']} CPUs, Python {meta['python']}, one run "
        "(ratios within a mesh size are meaningful; the machine is shared).  3D "
        "cable, mode 1 (straight chain to 2.5 sqrt(g/L), branch from omega_1 to "
        "2.5 sqrt(g/L)), no "
        "gyroscopic post-processing.  direct and rotating shooting follow the planar "
        "restriction (backward Euler, 4 steps); inertial shooting follows the full 3D "
        "chain over T = 2 pi/omega (generalized-alpha, 64 steps, state 4 n, Floquet "
        "multipliers at every point) from 1.02 omega_1.",
        "",
        "| n_elements | method | frame | wall [s] | points | ms/point | x direct "
        "| status |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        base = next(
            b["time_per_point"]
            for b in rows
            if b["n_elements"] == r["n_elements"] and b["method"] == "direct"
        )
        lines.append(
            f"| {r['n_elements']} | {r['method']} | {r['frame'] or '-'} | "
            f"{r['wall_time']:.2f} | {r['points']} | "
            f"{1e3 * r['time_per_point']:.1f} | {r['time_per_point'] / base:.1f} | "
            f"{r['status']} |"
        )
    write_text(out / "bench_frames.md", "\n".join(lines) + "\n")


# ------------------------------------------------------------ speed against accuracy
#: omega_1..3 are located on the straight chain followed to MODES_OMEGA_MAX sqrt(g / L)
#: (the default chain's omega_3 is 4.46 sqrt(g / L)); the mode-1 free-end radius is
#: compared at RADIUS_OMEGA sqrt(g / L), where the study's branch ends (omega_max): its
#: last point is corrected at exactly that omega.
MODES_OMEGA_MAX = 4.6
RADIUS_OMEGA = 2.0
TARGETS = (1e-3, 1e-5)
#: A study call under this many CPU seconds is timed up to 3 times, the least kept.
REPEAT_BELOW = 2.0
QUANTITIES = ("omega_1", "omega_2", "omega_3", "radius")
QUANTITY_LABELS = {
    "omega_1": "omega_1",
    "omega_2": "omega_2",
    "omega_3": "omega_3",
    "radius": f"mode-1 free-end radius at {RADIUS_OMEGA:g} sqrt(g/L)",
}


def _accuracy_settings(quick: bool) -> list[dict]:
    """The (model, method, frame, n_elements, inertial steps) settings of the chart."""
    direct = (3, 4, 8) if quick else (2, 3, 4, 6, 8, 12, 16, 24, 32)
    rotating = (4,) if quick else (3, 4, 6, 8, 12, 16)
    inertial = ((4, 32),) if quick else (
        (4, 32), (4, 64), (4, 128), (8, 64), (8, 128), (8, 256), (8, 512), (12, 256))
    settings = []
    for model in ("2d", "3d"):
        settings += [dict(model=model, method="direct", frame="", n_elements=n,
                          inertial_steps=0) for n in direct]
    for model in ("2d", "3d"):
        settings += [dict(model=model, method="shooting", frame="rotating",
                          n_elements=n, inertial_steps=0) for n in rotating]
    settings += [dict(model="3d", method="shooting", frame="inertial", n_elements=n,
                      inertial_steps=k) for n, k in inertial]
    return settings


def _series_label(r: dict) -> str:
    """One line of the chart: a method over its mesh sweep."""
    if r["method"] == "direct":
        return f"{r['model']} direct"
    if r["frame"] == "rotating":
        return f"{r['model']} rotating-frame shooting"
    return f"{r['model']} inertial shooting, {r['inertial_steps']} steps/rev"


def _setting_label(r: dict) -> str:
    return f"{_series_label(r)}, {r['n_elements']} elements"


def _cpu() -> float:
    """CPU seconds of this process and its finished children (the C compiler)."""
    t = os.times()
    return time.process_time() + t.children_user + t.children_system


def _timed(fn, repeat_below: float = 0.0, repeats: int = 3):
    """Return (fn(), CPU seconds of the call); a call under ``repeat_below`` CPU seconds
    is repeated up to ``repeats`` times in all and the least CPU is returned (the load's
    noise is one-sided)."""
    c0 = _cpu()
    out = fn()
    cpu = _cpu() - c0
    for _ in range(repeats - 1):
        if cpu >= repeat_below:
            break
        c0 = _cpu()
        fn()
        cpu = min(cpu, _cpu() - c0)
    return out, cpu


def _build_cpu(setting: dict, omega_max: float) -> float:
    """CPU seconds (this process and the C compiler) of ChainModel and a short study of
    the setting to ``omega_max`` [rad s-1]: the kernels compile (or load from the cache)
    at their first use, the inertial flow's engine when the inertial branch starts."""
    c0 = _cpu()
    params = ChainParameters(n_elements=setting["n_elements"], model=setting["model"])
    ChainModel(params)
    inertial = {"inertial_steps": setting["inertial_steps"]} if setting[
        "inertial_steps"] else {}
    run_study(params, StudyOptions(modes=(1,), method=setting["method"],
                                   frame=setting["frame"] or "rotating",
                                   omega_max=omega_max, stability_3d=False, **inertial))
    return _cpu() - c0


def cold_builds(settings: list[dict], omega_max: float) -> list[dict]:
    """Build CPU with an empty kernel cache, then again from that cache, per setting,
    each in a fresh process (XDG_CACHE_HOME: a temporary directory)."""
    import subprocess
    import tempfile

    rows = []
    for st in settings:
        code = ("import bench_helicoseir as b; "
                f"print(b._build_cpu({st!r}, {omega_max!r}))")
        row = {**st, "load": round(os.getloadavg()[0], 2)}
        with tempfile.TemporaryDirectory(prefix="ancf-bench-cold-") as cache:
            env = {**os.environ, "XDG_CACHE_HOME": cache}
            for key in ("cold", "warm"):
                proc = subprocess.run([sys.executable, "-c", code], cwd=HERE, env=env,
                                      capture_output=True, text=True, timeout=3600)
                if proc.returncode != 0:
                    raise RuntimeError(f"cold build of {st}: {proc.stderr[-2000:]}")
                row[f"cpu_build_{key}"] = float(proc.stdout.split()[-1])
        row["cpu_compile"] = row["cpu_build_cold"] - row["cpu_build_warm"]
        rows.append(row)
        print(f"accuracy: cold build {_setting_label(row)}: "
              f"{row['cpu_build_cold']:.1f} s CPU, from the cache "
              f"{row['cpu_build_warm']:.2f} s (load {row['load']})", flush=True)
    return rows


def _rod_reference() -> dict:
    """omega_1..3 and the mode-1 radius of the continuum rod with the chain's EI, EA,
    mu, L (tests/whirling_rod_reference.py), and their change with solve_bvp's tol."""
    sys.path.insert(0, str(HERE.parent / "tests"))
    from whirling_rod_reference import Rod, linear_omegas, whirling_shape

    p = ChainParameters()
    rod = Rod(length=p.length, mu=p.mu, EA=p.EA, EI=p.EI, gravity=p.gravity, top=p.top)
    omega = RADIUS_OMEGA * p.omega_scale
    (omegas, radius), cpu = _timed(
        lambda: (linear_omegas(rod, 3, tol=1e-8),
                 whirling_shape(rod, omega, tol=1e-9)["free_end_radius"])
    )
    loose = np.append(linear_omegas(rod, 3, tol=1e-6),
                      whirling_shape(rod, omega, tol=1e-8)["free_end_radius"])
    values = np.append(omegas, radius)
    return {
        "source": "tests/whirling_rod_reference.py (scipy.integrate.solve_bvp)",
        "EI": p.EI, "EA": p.EA, "mu": p.mu, "length": p.length, "gravity": p.gravity,
        "top": p.top,
        "omega_units": "rad s-1", "radius_units": "m",
        **{f"omega_{i + 1}": float(omegas[i]) for i in range(3)},
        "radius": float(radius),
        "radius_omega": omega,
        "tolerance_change": float(np.max(np.abs(loose / values - 1))),
        "cpu": cpu,
    }


def _last_point(ds, mode: int, omega: float) -> tuple[float, str]:
    """The free-end radius [m] of branch ``mode`` at its end ``omega`` [rad s-1]."""
    b = int(np.flatnonzero(ds["mode"].values == mode)[0])
    k = int(ds["n_points"].values[b]) - 1
    status = f"{ds['status'].values[b]} ({ds['message'].values[b]})"
    if k < 0:
        return math.nan, f"branch {mode}: {status}"
    end = float(ds["omega"].values[b, k])
    if str(ds["status"].values[b]) != "completed" or abs(end / omega - 1) > 1e-9:
        return math.nan, f"branch {mode}: {status}, ends at omega={end:.6g} rad/s"
    return float(ds["free_end_radius"].values[b, k]), "ok"


def _accuracy_case(setting: dict, ref: dict) -> dict:
    """Run one setting: build, the omega_n study, the radius study; errors and CPU."""
    params = ChainParameters(n_elements=setting["n_elements"], model=setting["model"])
    scale = params.omega_scale
    row = {**setting, "load": round(os.getloadavg()[0], 2)}
    inertial = setting["frame"] == "inertial"
    extra = {"inertial_steps": setting["inertial_steps"]} if inertial else {}
    frame = setting["frame"] or "rotating"
    notes = []
    # build (or load) the kernels outside the timing: a short study to 1.1 omega_1
    try:
        row["cpu_build"] = _build_cpu(setting, 1.1 * ref["omega_1"])
    except Exception as exc:  # reported in the row; the timed study says more
        row["cpu_build"] = math.nan
        notes.append(f"build: {type(exc).__name__}: {exc}")
    if inertial:  # its branch points are the direct method's (StudyOptions.frame)
        for i in range(3):
            row[f"omega_{i + 1}"] = row[f"err_omega_{i + 1}"] = math.nan
        row["cpu_omega"] = math.nan
    else:
        opts = StudyOptions(modes=(3,), method=setting["method"], frame=frame,
                            omega_max=MODES_OMEGA_MAX * scale, stability_3d=False)
        try:
            ds, row["cpu_omega"] = _timed(lambda: run_study(params, opts), REPEAT_BELOW)
            w = np.asarray(ds.attrs["bifurcation_omega"], dtype=float)
        except Exception as exc:  # a coarse mesh may fail: a row, not a crash
            row["cpu_omega"], w = math.nan, np.array([])
            notes.append(f"omega study: {type(exc).__name__}: {exc}")
        for i in range(3):
            v = float(w[i]) if i < w.size else math.nan
            row[f"omega_{i + 1}"] = v
            row[f"err_omega_{i + 1}"] = abs(v / ref[f"omega_{i + 1}"] - 1)
        if w.size < 3:
            notes.append(f"{w.size} branch points below {MODES_OMEGA_MAX:g} sqrt(g/L)")
    opts = StudyOptions(modes=(1,), method=setting["method"], frame=frame,
                        omega_max=RADIUS_OMEGA * scale, stability_3d=False, **extra)
    try:
        ds, row["cpu_radius"] = _timed(lambda: run_study(params, opts), REPEAT_BELOW)
        row["radius"], msg = _last_point(ds, 1, RADIUS_OMEGA * scale)
        if msg != "ok":
            notes.append(msg)
    except Exception as exc:
        row["cpu_radius"], row["radius"] = math.nan, math.nan
        notes.append(f"radius study: {type(exc).__name__}: {exc}")
    row["err_radius"] = abs(row["radius"] / ref["radius"] - 1)
    row["note"] = "; ".join(notes)
    return row


def _cold_settings(quick: bool) -> list[dict]:
    """One mesh per kind of build: the 2d and 3d kernels, and the inertial flow."""
    n = 4 if quick else 8
    kinds = [("2d", "direct", "", 0)] if quick else [
        ("2d", "direct", "", 0), ("3d", "direct", "", 0),
        ("3d", "shooting", "inertial", 64)]
    return [dict(model=m, method=me, frame=f, n_elements=n, inertial_steps=k)
            for m, me, f, k in kinds]


def _cpu_key(quantity: str) -> str:
    return "cpu_radius" if quantity == "radius" else "cpu_omega"


def cheapest(rows: list[dict], quantity: str, target: float) -> dict | None:
    """The row of least CPU whose relative error of ``quantity`` is <= target."""
    ok = [r for r in rows
          if math.isfinite(r[f"err_{quantity}"]) and r[f"err_{quantity}"] <= target
          and math.isfinite(r[_cpu_key(quantity)])]
    return min(ok, key=lambda r: r[_cpu_key(quantity)]) if ok else None


def _plot_accuracy(rows: list[dict], best: dict, path: Path) -> None:
    fig, axes = plt.subplots(2, 2, figsize=(10, 7.5))
    series = list(dict.fromkeys(_series_label(r) for r in rows))
    cmap = plt.get_cmap("tab10")
    for ax, q in zip(axes.flat, QUANTITIES, strict=True):
        for i, label in enumerate(series):
            rs = [r for r in rows if _series_label(r) == label
                  and math.isfinite(r[f"err_{q}"]) and math.isfinite(r[_cpu_key(q)])]
            if not rs:
                continue
            rs.sort(key=lambda r: r["n_elements"])
            x = [r[_cpu_key(q)] for r in rs]
            y = [max(r[f"err_{q}"], 1e-12) for r in rs]
            first = rs[0]
            style = "-" if first["method"] == "direct" else (
                "--" if first["frame"] == "rotating" else ":")
            marker = {"2d": "o", "3d": "s"}[first["model"]] if first["frame"] != (
                "inertial") else "^"
            ax.loglog(x, y, style, marker=marker, color=cmap(i % 10), label=label, ms=4)
            for r, xi, yi in zip(rs, x, y, strict=True):
                ax.annotate(str(r["n_elements"]), (xi, yi), fontsize=6,
                            xytext=(2, 2), textcoords="offset points")
        for t in TARGETS:
            ax.axhline(t, color="0.5", lw=0.8, ls="-.")
            b = best[q][f"{t:.0e}"]
            if b is not None:
                ax.plot(b["cpu"], max(b["error"], 1e-12), "*", color="k", ms=11,
                        mfc="none")
        ax.set_title(QUANTITY_LABELS[q])
        ax.set_xlabel("CPU time of the study call [s]")
        ax.set_ylabel("relative error vs the rod (solve_bvp)")
    handles = {}
    for ax in axes.flat:
        for h, label in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(label, h)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    fig.legend(handles.values(), handles.keys(), loc="lower center", ncol=3, fontsize=7)
    save_figure(fig, path)


def accuracy(out: Path, quick: bool) -> None:
    """Error against the independent rod versus CPU time, per quantity (module doc)."""
    ref = _rod_reference()
    scale = ChainParameters().omega_scale
    scaled = [round(ref[f"omega_{i}"] / scale, 8) for i in (1, 2, 3)]
    print(f"accuracy: rod reference omega_n / sqrt(g/L) = {scaled}, radius "
          f"{ref['radius']:.9f} m (tol change {ref['tolerance_change']:.1e}, "
          f"{ref['cpu']:.1f} s CPU)", flush=True)
    rows = []
    for setting in _accuracy_settings(quick):
        row = _accuracy_case(setting, ref)
        rows.append(row)
        errs = " ".join(f"{row[f'err_{q}']:.1e}" for q in QUANTITIES)
        print(f"accuracy: {_setting_label(row):55s} build {row['cpu_build']:6.2f} s, "
              f"omega {row['cpu_omega']:7.2f} s, radius {row['cpu_radius']:7.2f} s "
              f"CPU; errors {errs} (load {row['load']}) {row['note']}", flush=True)
    cold = cold_builds(_cold_settings(quick), 1.1 * ref["omega_1"])
    best: dict = {}
    for q in QUANTITIES:
        best[q] = {}
        for t in TARGETS:
            r = cheapest(rows, q, t)
            best[q][f"{t:.0e}"] = None if r is None else {
                "setting": _setting_label(r), "cpu": r[_cpu_key(q)],
                "error": r[f"err_{q}"], "model": r["model"], "method": r["method"],
                "frame": r["frame"], "n_elements": r["n_elements"],
                "inertial_steps": r["inertial_steps"]}
    out.mkdir(parents=True, exist_ok=True)
    prov = provenance()
    write_json(out / "bench_accuracy.json",
               {"provenance": prov, "reference": ref, "targets": list(TARGETS),
                "cpu_units": "s", "errors": "relative, |value / reference - 1|",
                "rows": rows, "cold_builds": cold, "cheapest": best})
    columns = ["model", "method", "frame", "n_elements", "inertial_steps", "load",
               "cpu_build", "cpu_omega", "omega_1", "omega_2", "omega_3",
               "err_omega_1", "err_omega_2", "err_omega_3", "cpu_radius", "radius",
               "err_radius", "note"]
    buf = io.StringIO()
    buf.write(f"# {provenance_line()}\n")
    buf.write("# units: cpu_* s (time.process_time + children), omega_* rad s-1, "
              "radius m, err_* relative to tests/whirling_rod_reference.py\n")
    w = csv.DictWriter(buf, columns, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    write_text(out / "bench_accuracy.csv", buf.getvalue())
    _plot_accuracy(rows, best, out / "bench_accuracy.png")

    def fmt(x: float, spec: str) -> str:
        return "-" if not math.isfinite(x) else format(x, spec)

    lines = [
        "# helicoseir: speed against accuracy",
        "",
        provenance_line(),
        "",
        " ".join([
            "Relative error of the study's omega_1..3 and of the mode-1 free-end",
            f"radius at {RADIUS_OMEGA:g} sqrt(g/L) against the continuum rod with the",
            "chain's EI, EA, mu, L (tests/whirling_rod_reference.py: the linearized",
            "rod's eigenvalues and the nonlinear rod's relative equilibrium by",
            "scipy.integrate.solve_bvp; changing its tolerance moves them by",
            f"{ref['tolerance_change']:.1e}), versus the CPU time (time.process_time",
            "of this process plus its children) of the study call, the least of up to",
            f"3 runs for calls under {REPEAT_BELOW:g} s, stability_3d off.  3d direct",
            "and rotating-frame shooting follow the spatial cable restricted to its",
            "plane: the 2d discretization, so the same errors at another cost.",
            "omega_n: one study, modes=(3,), straight chain to",
            f"{MODES_OMEGA_MAX:g} sqrt(g/L); the inertial study takes its branch",
            "points from the direct method (StudyOptions.frame), so it has no",
            "omega_n of its own.  Radius: one study, modes=(1,), omega_max =",
            f"{RADIUS_OMEGA:g} sqrt(g/L), its last point.  Build: the CPU of",
            "ChainModel and a short study of the same setting to 1.1 omega_1 before",
            "the timed calls (the kernels and the inertial flow's engine compile at",
            "their first use; from the kernel cache here, with an empty cache in the",
            "last table), so the timed calls are warm.  Timings are inflated by the",
            "load (column load: 1-minute average at the start of the row; 2 cores",
            "shared).",
        ]),
        "",
        "Reference: omega_n / sqrt(g/L) = "
        + ", ".join(f"{ref[f'omega_{i}'] / scale:.8f}" for i in (1, 2, 3))
        + f"; free-end radius {ref['radius']:.9f} m.",
        "",
        "## Cheapest setting per target",
        "",
        "| quantity | target | setting | CPU [s] | error |",
        "|---|---|---|---|---|",
    ]
    for q in QUANTITIES:
        for t in TARGETS:
            b = best[q][f"{t:.0e}"]
            lines.append(
                f"| {QUANTITY_LABELS[q]} | {t:.0e} | not reached | - | - |" if b is None
                else f"| {QUANTITY_LABELS[q]} | {t:.0e} | {b['setting']} | "
                f"{b['cpu']:.3g} | {b['error']:.2e} |")
    lines += [
        "",
        "## All settings",
        "",
        "| model | method | frame | n | steps/rev | load | build CPU [s] "
        "| omega CPU [s] | err omega_1 | err omega_2 | err omega_3 | radius CPU [s] "
        "| err radius | note |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['model']} | {r['method']} | {r['frame'] or '-'} | "
            f"{r['n_elements']} | {r['inertial_steps'] or '-'} | {r['load']} | "
            f"{fmt(r['cpu_build'], '.2f')} | "
            f"{fmt(r['cpu_omega'], '.3g')} | {fmt(r['err_omega_1'], '.2e')} | "
            f"{fmt(r['err_omega_2'], '.2e')} | {fmt(r['err_omega_3'], '.2e')} | "
            f"{fmt(r['cpu_radius'], '.3g')} | {fmt(r['err_radius'], '.2e')} | "
            f"{r['note']} |")
    lines += [
        "",
        "## Build with an empty kernel cache",
        "",
        "Each in a fresh process with XDG_CACHE_HOME a new temporary directory, then "
        "again from that cache: the build column's ChainModel and short study to 1.1 "
        "omega_1 (CPU of the process and the C compiler).",
        "",
        "| setting | load | cold build CPU [s] | from the cache [s] | compile [s] |",
        "|---|---|---|---|---|",
    ]
    for r in cold:
        lines.append(
            f"| {_setting_label(r)} | {r['load']} | {r['cpu_build_cold']:.1f} | "
            f"{r['cpu_build_warm']:.2f} | {r['cpu_compile']:.1f} |")
    write_text(out / "bench_accuracy.md", "\n".join(lines) + "\n")
    _accuracy_sidecar(out, best)


def _accuracy_sidecar(out: Path, best: dict) -> None:
    """``bench_helicoseir.figures.json`` beside ``out`` (the report's sidecar)."""
    rel = out.name
    parts, checks = [], []
    for q in QUANTITIES:
        said = []
        for t in TARGETS:
            b = best[q][f"{t:.0e}"]
            if b is None:
                said.append(f"{t:.0e}: not reached")
                continue
            text = f"{b['cpu']:.3g}"
            said.append(f"{t:.0e}: {b['setting']} ({text} s CPU)")
            checks.append(check(f"{rel}/bench_accuracy.json",
                                f"cheapest.{q}.{t:.0e}.cpu", b["cpu"], text=text))
        parts.append(f"{QUANTITY_LABELS[q]}: " + "; ".join(said))
    paragraph = (
        "Relative error of the helicoseir study against the independent continuum rod "
        "(tests/whirling_rod_reference.py, solve_bvp) versus the CPU time of the study "
        "call, over meshes (numbers at the markers: elements) and methods; stars: the "
        "cheapest setting per target (dash-dotted: 1e-3 and 1e-5).  Cheapest per "
        "target: " + ". ".join(parts) + ".  Timings on a shared 2-core machine: see "
        f"the load in {rel}/bench_accuracy.md."
    )
    write_sidecar(out.parent, "bench_helicoseir", [
        {"file": f"{rel}/bench_accuracy.png",
         "title": "helicoseir study: speed against accuracy",
         "paragraph": paragraph, "checks": checks},
        {"file": f"{rel}/bench_accuracy.md",
         "title": "helicoseir study: speed against accuracy (table)",
         "paragraph": "Every setting's errors, CPU times and load; the cheapest "
         "setting per quantity and target (computed from the table)."},
    ], order=46)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=HERE, help="output directory")
    ap.add_argument("--quick", action="store_true", help="reduced set for CI")
    ap.add_argument("--frames-only", action="store_true", help="only the frames table")
    ap.add_argument("--accuracy-only", action="store_true",
                    help="only the speed-against-accuracy chart")
    args = ap.parse_args(sys.argv[1:])
    out = Path(args.out) / "helicoseir"
    if args.accuracy_only:
        accuracy(out, args.quick)
        return
    frames(out, args.quick)
    if args.frames_only:
        return
    cases = [(ChainParameters(), StudyOptions())]  # the default study
    sizes_direct = (10, 20) if args.quick else (10, 20, 40)
    sizes_shooting = (6,) if args.quick else (6, 10, 20)
    for model in ("2d", "3d"):
        for n in sizes_direct:
            cases.append(
                (
                    ChainParameters(n_elements=n, model=model),
                    StudyOptions(stability_3d=False),
                )
            )
        for n in sizes_shooting:
            cases.append(
                (
                    ChainParameters(n_elements=n, model=model),
                    StudyOptions(modes=(1,), method="shooting", stability_3d=False),
                )
            )
    rows = []
    for params, options in cases:
        row = _case(params, options)
        rows.append(row)
        print(
            f"{row['model']} {row['method']:8s} n={row['n_elements']:3d} "
            f"modes={row['modes']} 3D={int(row['stability_3d'])}: "
            f"{row['wall_time']:7.2f} s, {row['points']} points, "
            f"{1e3 * row['time_per_point']:.1f} ms/point",
            flush=True,
        )
    out.mkdir(parents=True, exist_ok=True)
    meta = _meta()
    write_text(out / "bench.json", json.dumps({"meta": meta, "cases": rows}, indent=1))
    lines = [
        "# helicoseir benchmark",
        "",
        provenance_line(),
        "",
        f"{meta['date']}, {meta['cpus']} CPUs, Python {meta['python']}.  Wall times "
        "exclude kernel compilation (cached).",
        "",
        "| model | method | n_elements | modes | 3D stability | wall [s] | points "
        "| ms/point |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['model']} | {r['method']} | {r['n_elements']} | "
            f"{' '.join(map(str, r['modes']))} | "
            f"{'yes' if r['stability_3d'] else 'no'} | {r['wall_time']:.2f} | "
            f"{r['points']} | "
            f"{1e3 * r['time_per_point']:.1f} |"
        )
    write_text(out / "bench.md", "\n".join(lines) + "\n")
    accuracy(out, args.quick)


if __name__ == "__main__":
    main()
