"""``ancf sweep``: a parameter sweep of one study on Dask, stored point by point.

A thin layer over :func:`ancf_core.sweep.run_sweep`: parse the grid and fixed values,
show tasks done/total with a tqdm bar on stderr (and the Dask dashboard address when one
is running), print a one-line summary.  Bad grids and parameters reach the ``ancf`` main
as ValueError: one line on stderr, exit code 2.
"""

from __future__ import annotations

import argparse
import json
import sys

from ancf_core.cli_types import positive_int as _positive_int
from ancf_core.scenes.spec import parse_assignments


def add_sweep_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``sweep`` subcommand to an argparse subparsers object."""
    p = subparsers.add_parser(
        "sweep",
        help="parameter sweeps and ensembles on Dask",
        description=(
            "Run STUDY at every point of a grid, one Dask task per point (a "
            "LocalCluster by default). Each finished point is written to the store "
            "directory at once; a rerun with the same arguments computes only the "
            "missing points. Studies: "
            "simulate (a scene: SCENE positional or --set scene=NAME), helicoseir (the "
            "rotating-chain continuation; --set branches=0 locates the branch points "
            "only), fmu (a built FMU: PATH positional or --set fmu=PATH)."
        ),
        epilog=(
            "Values are SI (units in `ancf scenes`, `ancf helicoseir --help`). "
            "Example: ancf sweep simulate pendulum --grid E=1e6,2e6 "
            "--grid n_elements=2:4:2 --set t_end=0.1 -o sweep_store"
        ),
    )
    p.add_argument("study", help="simulate, helicoseir or fmu")
    p.add_argument(
        "target",
        nargs="?",
        default=None,
        help="scene name (simulate) or FMU path (fmu)",
    )
    p.add_argument(
        "--grid",
        action="append",
        metavar="NAME=VALUES",
        default=[],
        help="an axis: NAME=V1,V2,... or NAME=START:STOP:COUNT[:log] "
        "(SI; repeatable, one axis each)",
    )
    p.add_argument(
        "--set",
        action="append",
        metavar="NAME=VALUE",
        help="fixed study parameter (SI; repeatable)",
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        default=None,
        help="address of an existing Dask scheduler (tcp://host:port), or "
        "'in-process' to run the points one by one without Dask "
        "(default: a new LocalCluster)",
    )
    p.add_argument(
        "--workers",
        type=_positive_int,
        default=2,
        metavar="N",
        help="worker processes of the LocalCluster (default 2)",
    )
    p.add_argument(
        "--retry-failed",
        action="store_true",
        help="also recompute points stored as failed",
    )
    p.add_argument(
        "-o",
        "--output",
        metavar="STORE",
        help="store directory (task_*.nc per point, manifest.json, sweep.nc)",
    )
    p.add_argument(
        "--parameters",
        action="store_true",
        help="list the study's parameters (name, unit, kind, default) and exit",
    )
    p.add_argument(
        "--json",
        action="store_true",
        help="print a JSON summary (points, completed, failed, store) on stdout",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=sweep_cli)
    return p


def sweep_cli(args: argparse.Namespace) -> int:
    """Run the sweep from parsed arguments; return the exit code (1: a point failed)."""
    import logging

    from tqdm import tqdm

    from ancf_core.sweep import SweepProgress, run_sweep
    from ancf_core.sweep_studies import get_study

    if not args.verbose:
        import distributed  # noqa: F401 -- its import sets INFO on its loggers

        # Keep stderr to the bar, the dashboard address and errors.
        for name in list(logging.root.manager.loggerDict):
            if name == "distributed" or name.startswith("distributed."):
                logging.getLogger(name).setLevel(logging.WARNING)
        logging.getLogger("distributed").setLevel(logging.WARNING)
    study = get_study(args.study)
    fixed = parse_assignments(args.set)
    if args.target is not None:
        if study.positional is None:
            raise ValueError(
                f"study {study.name} takes no positional argument (got {args.target!r})"
            )
        if study.positional in fixed:
            raise ValueError(
                f"{study.positional} given both as positional and by --set"
            )
        fixed[study.positional] = args.target
    if args.parameters:
        for par in study.parameters(fixed):
            unit = f"[{par.unit}]" if par.unit else ""
            default = "" if par.default is None else f"default {par.default!r}"
            print(
                f"{par.name:<16} {unit:<10} {par.kind:<6} {default:<18} {par.long_name}"
            )
        return 0
    if not args.output:
        raise ValueError("sweep: give the store directory with -o STORE")
    bar: list[tqdm] = []

    def progress(event: SweepProgress) -> None:
        if not bar:
            if event.dashboard:
                sys.stderr.write(f"Dask dashboard: {event.dashboard}\n")
            if args.quiet:
                bar.append(None)  # type: ignore[arg-type]
                return
            bar.append(
                tqdm(
                    total=event.total,
                    initial=event.done,
                    desc="sweep",
                    unit="task",
                    file=sys.stderr,
                    dynamic_ncols=True,
                )
            )
            return
        if bar[0] is not None:
            bar[0].set_postfix_str(f"failed {event.failed}", refresh=False)
            bar[0].update(1)

    try:
        ds = run_sweep(
            args.study,
            args.grid,
            args.output,
            fixed,
            scheduler=args.scheduler,
            workers=args.workers,
            retry_failed=args.retry_failed,
            progress=progress,
        )
    finally:
        if bar and bar[0] is not None:
            bar[0].close()
    summary = {
        "points": int(ds.attrs["n_points"]),
        "completed": int(ds.attrs["n_completed"]),
        "partial": int(ds.attrs["n_partial"]),
        "failed": int(ds.attrs["n_failed"]),
        "computed": int(ds.attrs["n_computed"]),
        "store": str(ds.attrs["store"]),
    }
    if args.json:
        sys.stdout.write(json.dumps(summary) + "\n")
    elif not args.quiet:
        sys.stderr.write(
            f"sweep {args.study}: {summary['points']} points, {summary['completed']} "
            f"completed, {summary['partial']} partial, {summary['failed']} failed "
            f"({summary['computed']} computed now); {summary['store']}/sweep.nc\n"
        )
        failed = ds["message"].values[ds["status"].values == "failed"]
        for msg in sorted(set(str(m) for m in failed.ravel()))[:5]:
            sys.stderr.write(f"  failed: {msg}\n")
    return 0 if summary["completed"] == summary["points"] else 1
