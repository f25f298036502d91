"""``ancf sweep``: a parameter sweep of one study on Dask, stored point by point.

A thin layer over :func:`ancf_core.sweep.run_sweep`: parse the grid and fixed values,
show tasks done/total with a tqdm bar on stderr (and the Dask dashboard address when one
is running), print a one-line summary.  Bad grids and parameters reach the ``ancf`` main
as ValueError: one line on stderr, exit code 2.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING

from ancf_core.atomic import check_output_directory
from ancf_core.cli.common import emit_json
from ancf_core.cli.types import positive_int as _positive_int
from ancf_core.limits import DEFAULT_LIMITS, SizeLimits
from ancf_core.scenes.spec import parse_assignments
from ancf_core.solvers.simulate import DeferredInterrupt

if TYPE_CHECKING:  # the sweep package loads xarray: imported when a sweep runs
    from ancf_core.sweep import SweepProgress, SweepStudy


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
    _add_run_options(p)
    p.set_defaults(func=sweep_cli)
    return p


def _add_run_options(p: argparse.ArgumentParser) -> None:
    """Add the options of where and how the sweep runs and what it prints."""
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
        help="store directory (tasks/task_*.npz per point, manifest.json, sweep.nc)",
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
    p.add_argument(
        "--quiet",
        action="store_true",
        help="no progress (a bar on a terminal, plain lines on a pipe)",
    )
    p.add_argument(
        "--allow-large",
        action="store_true",
        help="lift the size limits (grid points, elements: ancf_core.limits)",
    )


def _count_points(grid: list[str]) -> tuple[float, list[str]]:
    """Return the number of grid points counted from the text, without building axes.

    ``START:STOP:COUNT`` would otherwise allocate COUNT values before any check (a
    grid of 1e9 points is 8 GB of axis values and a 23 MB manifest).
    """
    total = 1.0
    named = []
    for text in grid:
        name, _, rhs = str(text).partition("=")
        parts = rhs.split(":")
        count = 1
        if len(parts) in (3, 4):
            try:
                count = int(parts[2])
            except ValueError:
                continue  # parse_grid names the bad COUNT
        elif ":" not in rhs:
            count = len(rhs.split(","))
        total *= max(count, 1)
        named.append(f"{name.strip()}: {count}")
    return total, named


def _check_point_values(study: str, fixed: dict, grid: list[str], limits) -> None:
    """Refuse grid values outside their parameter's range before any point runs.

    A negative ``E`` or ``dt`` would otherwise be stored as a failed point; the scene's
    parameter table (simulate) and the chain's parameters (helicoseir) know the ranges.
    """
    try:
        _check_axis_values(study, fixed, grid, limits)
    except ValueError as exc:
        if str(exc).startswith("grid"):
            raise
        raise ValueError(f"grid: {exc}") from None


def _check_axis_values(study: str, fixed: dict, grid: list[str], limits) -> None:
    from ancf_core.limits import check_elements
    from ancf_core.sweep import parse_grid

    axes = [parse_grid(g) for g in grid]
    positive = {"dt", "t_end", "rtol", "n_output", "stop_time", "step", "omega_max"}
    for name, values in axes:
        for v in values:
            if name in positive and not v > 0:
                raise ValueError(f"grid {name}: value {v:g} must be > 0")
    if study == "simulate" and "scene" in fixed:
        from ancf_core.scenes import get_scene

        spec = get_scene(str(fixed["scene"]))
        names = {p.name for p in spec.parameters}
        for name, values in axes:
            if name in names:
                par = spec.parameter(name)
                for v in values:
                    par.convert(int(v) if par.kind == "int" and v == int(v) else v)
        worst = spec.resolve({k: v for k, v in fixed.items() if k in names})
        for name, values in axes:
            if name in names:
                worst[name] = max(values)
        check_elements(worst, limits)
    elif study == "helicoseir":
        from helicoseir_study.chain import ChainParameters

        chain_names = set(ChainParameters.names())
        for name, values in axes:
            if name in chain_names:
                for v in values:
                    ChainParameters.from_mapping(
                        {name: int(v) if name == "n_elements" else v}
                    )
            if name == "n_elements":
                check_elements({"n_elements": max(values)}, limits)


def _check_scheduler(address: str | None) -> None:
    """Refuse an unreachable tcp:// scheduler address in one line, within seconds."""
    import socket
    from urllib.parse import urlsplit

    if address is None or not str(address).startswith("tcp://"):
        return
    parts = urlsplit(str(address))
    try:
        host, port = parts.hostname, parts.port
    except ValueError:
        host, port = None, None
    if not host or port is None:
        raise ValueError(f"--scheduler {address!r}: expected tcp://HOST:PORT")
    try:
        with socket.create_connection((host, port), timeout=5.0):
            pass
    except OSError as exc:
        raise ValueError(
            f"--scheduler {address!r}: cannot reach a Dask scheduler there "
            f"({exc.strerror or type(exc).__name__})"
        ) from None


def _quiet_distributed() -> None:
    """Keep stderr to the bar, the dashboard address and errors (distributed's import
    sets INFO on its loggers)."""
    import logging

    import distributed  # noqa: F401

    for name in list(logging.root.manager.loggerDict):
        if name == "distributed" or name.startswith("distributed."):
            logging.getLogger(name).setLevel(logging.WARNING)
    logging.getLogger("distributed").setLevel(logging.WARNING)


def _study_and_fixed(args: argparse.Namespace) -> tuple[SweepStudy, dict]:
    """Return the study and its fixed values (``--set`` and the positional target)."""
    from ancf_core.cli.sweep_studies import get_study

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
    return study, fixed


def _print_parameters(study: SweepStudy, fixed: dict) -> None:
    """Print the study's parameters: name, unit, kind, default, long name."""
    for par in study.parameters(fixed):
        unit = f"[{par.unit}]" if par.unit else ""
        default = "" if par.default is None else f"default {par.default!r}"
        print(f"{par.name:<16} {unit:<10} {par.kind:<6} {default:<18} {par.long_name}")


def _check_request(args: argparse.Namespace, study: SweepStudy, fixed: dict) -> None:
    """Refuse a bad store, size, FMU, grid value, worker count or scheduler up front."""
    if args.output is None:
        raise ValueError("sweep: give the store directory with -o STORE")
    check_output_directory(args.output, option="-o")
    limits = SizeLimits.unlimited() if args.allow_large else DEFAULT_LIMITS
    total, named = _count_points(args.grid)
    limits.check(
        "max_points", total, f"a grid of {total:.6g} points ({', '.join(named)})"
    )
    if study.name == "fmu" and "fmu" in fixed:
        fmu_path = Path(str(fixed["fmu"]))
        if fmu_path.is_file() and not zipfile.is_zipfile(fmu_path):
            raise ValueError(f"FMU {str(fmu_path)!r} is not an FMU (not a zip archive)")
    _check_point_values(study.name, fixed, args.grid, limits)
    # each worker is a process holding its own model and compiled kernels (~0.2-1 GB)
    max_workers = 4 * (os.cpu_count() or 1)
    if args.workers > max_workers and not args.allow_large:
        raise ValueError(
            f"--workers {args.workers}: more than 4 per core ({max_workers} here); "
            "pass --allow-large to start them anyway"
        )
    _check_scheduler(args.scheduler)


class _Bar:
    """The progress callback: a tqdm bar on stderr when it is a terminal, plain lines
    (``sweep: DONE/TOTAL points (FAILED failed)``, at most one per tenth of the grid)
    when it is piped or redirected, none with ``--quiet``; the dashboard address; with
    ``sigint``, a deferred Ctrl-C cancels the sweep."""

    def __init__(self, quiet: bool, sigint: DeferredInterrupt | None):
        self.quiet, self.sigint = quiet, sigint
        self.started = False
        self.bar = None
        self.next_line = 0  # the plain lines' next count of points

    def __call__(self, event: SweepProgress) -> None:
        from tqdm import tqdm

        if self.sigint is not None and self.sigint.requested:
            raise KeyboardInterrupt
        if not self.started:
            self.started = True
            if event.dashboard:
                sys.stderr.write(f"Dask dashboard: {event.dashboard}\n")
            if not self.quiet and sys.stderr.isatty():
                self.bar = tqdm(
                    total=event.total,
                    initial=event.done,
                    desc="sweep",
                    unit="task",
                    file=sys.stderr,
                    dynamic_ncols=True,
                )
            elif not self.quiet:
                self._line(event)
            return
        if self.bar is not None:
            self.bar.set_postfix_str(f"failed {event.failed}", refresh=False)
            self.bar.update(1)
        elif not self.quiet:
            self._line(event)

    def _line(self, event: SweepProgress) -> None:
        """One plain progress line per tenth of the grid (and the first and last)."""
        if event.done >= self.next_line or event.done == event.total:
            sys.stderr.write(
                f"sweep: {event.done}/{event.total} points ({event.failed} failed)\n"
            )
            sys.stderr.flush()
            step = max(1, event.total // 10)
            self.next_line = (event.done // step + 1) * step

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _summarize(args: argparse.Namespace, ds) -> int:
    """Print the summary (JSON or one line and the first failures); return the exit
    code (1: a point is not completed)."""
    summary = {
        "points": int(ds.attrs["n_points"]),
        "completed": int(ds.attrs["n_completed"]),
        "partial": int(ds.attrs["n_partial"]),
        "failed": int(ds.attrs["n_failed"]),
        "computed": int(ds.attrs["n_computed"]),
        "damaged_recomputed": int(ds.attrs["n_damaged_recomputed"]),
        "store": str(ds.attrs["store"]),
    }
    if args.json:
        emit_json(summary)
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


def sweep_cli(args: argparse.Namespace) -> int:
    """Run the sweep from parsed arguments; return the exit code (1: a point failed)."""
    from ancf_core.sweep import IN_PROCESS, run_sweep

    if not args.verbose:
        _quiet_distributed()
    study, fixed = _study_and_fixed(args)
    if args.parameters:
        _print_parameters(study, fixed)
        return 0
    _check_request(args, study, fixed)
    # In process, the points' simulations run in this (main) thread: the driver used
    # to swallow Ctrl-C (one point cut short, the sweep going on).  Now Ctrl-C lets the
    # current point finish and cancels the sweep once it is stored; a second one
    # interrupts at once.  With Dask the main thread only waits: unchanged.
    sigint = (
        DeferredInterrupt(stop_runs=False) if args.scheduler == IN_PROCESS else None
    )
    bar = _Bar(args.quiet, sigint)
    try:
        with sigint if sigint is not None else contextlib.nullcontext():
            ds = run_sweep(
                study,
                args.grid,
                args.output,
                fixed,
                scheduler=args.scheduler,
                workers=args.workers,
                retry_failed=args.retry_failed,
                progress=bar,
            )
    finally:
        bar.close()
    return _summarize(args, ds)
