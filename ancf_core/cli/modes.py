"""``ancf modes``: natural frequencies and mode shapes of a scene, or its gyroscopic
modes about the relative equilibrium at a hub speed (``--spin``)."""

from __future__ import annotations

import argparse
import sys

from ancf_core.cli.common import (
    add_allow_large,
    add_scene_arguments,
    check_scene_request,
    emit_json,
)
from ancf_core.cli.types import positive_int as _positive_int


def add_modes_parser(sub: argparse._SubParsersAction) -> None:
    """Add ``ancf modes`` to the subcommands."""
    p = sub.add_parser("modes", help="natural frequencies [Hz] and mode shapes of a scene")
    add_scene_arguments(p)
    p.add_argument("--count", type=_positive_int, default=6, metavar="K",
                   help="number of modes (default 6)")
    p.add_argument("--about", choices=("reference", "static"), default=None,
                   help="linearize about the reference (default) or the static equilibrium")
    p.add_argument("--spin", type=float, default=None, metavar="OMEGA",
                   help="rotating scenes (rotating_strip, helicoseir): modes in the "
                   "co-rotating frame about the relative equilibrium at hub speed OMEGA "
                   "[rad/s], centrifugal stiffening and Coriolis included")
    p.add_argument("-o", "--output", metavar="OUT.nc", help="write the Dataset (netCDF)")
    p.add_argument("--json", action="store_true", help='print {"frequency": [...]} as JSON')
    add_allow_large(p)
    p.set_defaults(func=_cmd_modes)


def _cmd_spin_modes(args: argparse.Namespace) -> int:
    """``ancf modes SCENE --spin OMEGA``: gyroscopic modes at hub speed."""
    from ancf_core.results import write_netcdf
    from ancf_core.spin_analysis import spin_modal_analysis

    if args.about is not None:
        raise ValueError(f"--spin linearizes about the relative equilibrium at speed; "
                         f"--about {args.about} does not apply")
    ds = spin_modal_analysis(args.scene, check_scene_request(args, "modes"), args.spin,
                             count=args.count)
    if args.output:
        write_netcdf(ds, args.output)
    freq = [float(f) for f in ds.frequency.values]
    if args.json:
        emit_json({"frequency": freq, "growth_rate": [float(r) for r in
                                                      ds.growth_rate.values],
                   "spin": float(args.spin), "n_unstable": int(ds.attrs["n_unstable"]),
                   "n_dof": int(ds.attrs["n_dof"])})
    else:
        for k, (f, r, bad) in enumerate(zip(freq, ds.growth_rate.values,
                                            ds.unstable.values, strict=True), 1):
            note = f" (unstable: growth rate {r:.4g} s-1)" if bad else ""
            print(f"mode {k}: {f:.10g} Hz{note}")
    if int(ds.attrs["n_unstable"]):
        sys.stderr.write(f"ancf modes: the relative equilibrium is unstable: "
                         f"{int(ds.attrs['n_unstable'])} growing mode(s), largest growth "
                         f"rate {float(ds.attrs['max_growth_rate']):.4g} s-1\n")
    return 0


def _cmd_modes(args: argparse.Namespace) -> int:
    from ancf_core.results import write_netcdf
    from ancf_core.scene_analysis import modal_analysis

    if args.spin is not None:
        return _cmd_spin_modes(args)
    ds = modal_analysis(args.scene, check_scene_request(args, "modes"),
                        count=args.count, about=args.about or "reference")
    if args.output:
        write_netcdf(ds, args.output)
    freq = [float(f) for f in ds.frequency.values]
    if args.json:
        emit_json({"frequency": freq, "rigid": [bool(r) for r in ds["rigid"].values],
                   "n_dof": int(ds.attrs["n_dof"])})
    else:
        rigid = ds["rigid"].values
        for k, f in enumerate(freq, 1):
            note = " (rigid-body mode)" if rigid[k - 1] else ""
            print(f"mode {k}: {f:.10g} Hz{note}")
    return 0
