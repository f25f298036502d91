"""``ancf static``: the static equilibrium of a scene (Newton with load stepping)."""

from __future__ import annotations

import argparse

from ancf_core.cli.common import (
    add_allow_large,
    add_scene_arguments,
    check_scene_request,
    emit_json,
)


def add_static_parser(sub: argparse._SubParsersAction) -> None:
    """Add ``ancf static`` to the subcommands."""
    p = sub.add_parser("static", help="static equilibrium of a scene")
    add_scene_arguments(p)
    p.add_argument("-o", "--output", metavar="OUT.nc", help="write the Dataset (netCDF)")
    p.add_argument("--json", action="store_true", help="print outputs and statistics as JSON")
    add_allow_large(p)
    p.set_defaults(func=_cmd_static)


def _scene_outputs(ds) -> dict:
    return {str(k): float(v) for k, v in ds.data_vars.items() if v.ndim == 0}


def _cmd_static(args: argparse.Namespace) -> int:
    from ancf_core.results import write_netcdf
    from ancf_core.scene_analysis import static_analysis

    ds = static_analysis(args.scene, check_scene_request(args, "static"))
    if args.output:
        write_netcdf(ds, args.output)
    stats = {k: ds.attrs[k] for k in ("load_steps", "newton_iterations", "wall_time",
                                      "residual_norm")}
    if args.json:
        emit_json({**_scene_outputs(ds), **stats})
    else:
        for k, v in _scene_outputs(ds).items():
            print(f"{k} = {v:.10g} {ds[k].attrs['units']}")
        print(f"({stats['load_steps']} load steps, {stats['newton_iterations']} Newton "
              f"iterations, {stats['wall_time']:.3g} s)")
    return 0
