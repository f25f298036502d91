"""``ancf simulate``: time-integrate a scene, with a progress bar and partial results.

A thin layer over :func:`ancf_core.simulation.simulate_scene`.
"""

from __future__ import annotations

import argparse
import sys

from ancf_core.cli import add_scene_arguments, emit_json
from ancf_core.cli_types import positive_float as _positive_float
from ancf_core.simulation import INTEGRATORS


def add_simulate_parser(sub) -> None:
    """Add the ``simulate`` subcommand to the ``ancf`` parser."""
    p = sub.add_parser("simulate", help="time-integrate a scene")
    add_scene_arguments(p)
    p.add_argument("--integrator", choices=list(INTEGRATORS), default=None,
                   help="time integrator (default: the scene's)")
    p.add_argument("--rho-inf", type=float, default=0.8,
                   help="generalized-alpha spectral radius in [0, 1] (default 0.8)")
    p.add_argument("--dt", type=_positive_float, help="time step [s] (fixed without --rtol)")
    p.add_argument("--rtol", type=_positive_float, help="relative tolerance (error control)")
    p.add_argument("--t-end", type=_positive_float, help="simulated time [s]")
    p.add_argument("--n-output", type=int, help="record this many uniform intervals")
    p.add_argument("-o", "--output", metavar="RUN.nc", help="write the Dataset (netCDF)")
    p.add_argument("--json", action="store_true",
                   help="print final outputs and statistics as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run_simulate)


def run_simulate(args: argparse.Namespace) -> int:
    from ancf_core.results import write_netcdf
    from ancf_core.scenes.spec import parse_assignments
    from ancf_core.simulation import simulate_scene

    bar = None
    progress = None
    if not args.quiet and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=1.0, unit="s sim", file=sys.stderr, dynamic_ncols=True,
                   bar_format="{l_bar}{bar}| {n:.4g}/{total:.4g} s [{elapsed}<{remaining}]")

        def progress(t: float, t_end: float) -> None:
            bar.total = t_end
            bar.n = t
            bar.refresh()

    try:
        ds = simulate_scene(args.scene, parse_assignments(args.set),
                            integrator=args.integrator, rho_inf=args.rho_inf, dt=args.dt,
                            rtol=args.rtol, t_end=args.t_end, n_output=args.n_output,
                            progress=progress, checkpoint=args.output)
    finally:
        if bar is not None:
            bar.close()
    if args.output:
        write_netcdf(ds, args.output)
    final = {str(k): float(v.values[-1]) for k, v in ds.data_vars.items()
             if v.dims == ("time",) and v.size}
    stats = {k: ds.attrs.get(k) for k in ("steps", "rejected_steps", "newton_iterations",
                                           "wall_time", "cpu_time", "status", "message")}
    if args.json:
        emit_json({**final, "time": float(ds.time.values[-1]), **stats})
    else:
        for k, v in final.items():
            print(f"{k} = {v:.10g} {ds[k].attrs['units']}")
        print(f"t = {float(ds.time.values[-1]):.6g} s, {stats['steps']} steps, "
              f"{stats['newton_iterations']} Newton iterations, "
              f"{stats['cpu_time']:.3g} s CPU; status {stats['status']}")
    if ds.attrs["status"] != "completed":
        sys.stderr.write(f"ancf: simulation {ds.attrs['status']}: "
                         f"{ds.attrs.get('message', '')}\n")
        return 3
    return 0
