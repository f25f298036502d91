"""``ancf simulate``: time-integrate a scene, with a progress bar and partial results.

A thin layer over :func:`ancf_core.scene_simulation.simulate_scene`.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

from ancf_core.atomic import check_output_path, partial_path
from ancf_core.cli.common import add_scene_arguments, emit_json
from ancf_core.cli.types import positive_float as _positive_float
from ancf_core.cli.types import positive_int as _positive_int
from ancf_core.scene_simulation import INTEGRATORS, make_integrator
from ancf_core.solvers.simulate import DeferredInterrupt


def add_simulate_parser(sub) -> None:
    """Add the ``simulate`` subcommand to the ``ancf`` parser."""
    p = sub.add_parser(
        "simulate",
        help="time-integrate a scene",
        epilog=(
            "Exit codes: 0 completed, 2 refused input, 3 failed run, 130 interrupted "
            "(Ctrl-C stops after the current step; the points computed so far are "
            "written with -o). A failed or interrupted run never replaces an existing "
            "-o file: it goes to RUN.partial.nc beside it."
        ),
    )
    add_scene_arguments(p)
    p.add_argument("--integrator", choices=list(INTEGRATORS), default=None,
                   help="time integrator (default: the scene's)")
    p.add_argument("--rho-inf", type=float, default=None,
                   help="generalized-alpha spectral radius in [0, 1] (default 0.8)")
    p.add_argument("--dt", type=_positive_float, help="time step [s] (fixed without --rtol)")
    p.add_argument("--rtol", type=_positive_float, help="relative tolerance (error control)")
    p.add_argument("--t-end", type=_positive_float, help="simulated time [s]")
    p.add_argument("--n-output", type=_positive_int,
                   help="record this many uniform intervals")
    p.add_argument("-o", "--output", metavar="RUN.nc", help="write the Dataset (netCDF)")
    p.add_argument("--json", action="store_true",
                   help="print final outputs and statistics as JSON (non-finite: null)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--allow-large", action="store_true",
                   help="lift the size limits (elements, fixed steps, recorded memory)")
    p.set_defaults(func=run_simulate)


def _check_options(args: argparse.Namespace, values: dict[str, str]) -> None:
    """Refuse conflicting options in one line, before any work."""
    if "t_end" in values and args.t_end is not None:
        raise ValueError(
            f"--t-end {args.t_end:g} and --set t_end={values['t_end']} conflict: "
            "give one of them"
        )
    name = args.integrator
    if name is None:
        return
    integ = make_integrator(name)
    if args.rho_inf is not None and not hasattr(integ, "rho_inf"):
        raise ValueError(
            f"--rho-inf {args.rho_inf:g}: --integrator {name} has no spectral radius "
            "(only the generalized-alpha schemes)"
        )
    if args.dt is not None and args.rtol is None and not integ.supports_fixed_step:
        raise ValueError(
            f"--dt {args.dt:g} without --rtol: --integrator {name} chooses its own "
            "steps (give --rtol, with which --dt is the first step, or drop --dt)"
        )
    if args.rtol is not None and not integ.supports_adaptive:
        raise ValueError(
            f"--rtol {args.rtol:g}: --integrator {name} takes fixed steps only "
            "(give --dt instead)"
        )


def run_simulate(args: argparse.Namespace) -> int:
    from ancf_core.results import NETCDF_SUFFIXES
    from ancf_core.scenes.spec import parse_assignments

    values = parse_assignments(args.set)
    _check_options(args, values)
    output = check_output_path(args.output, suffixes=NETCDF_SUFFIXES)
    files = _OutputFiles.of(output)
    if files.keep_old:
        check_output_path(files.aside, suffixes=NETCDF_SUFFIXES)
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
    elif not args.quiet:
        # stderr piped or redirected: plain lines, one per tenth of the simulated time
        import time

        started = time.perf_counter()
        next_tenth = [1]

        def progress(t: float, t_end: float) -> None:
            if t_end > 0 and t >= next_tenth[0] * t_end / 10 * (1 - 1e-12):
                sys.stderr.write(f"ancf simulate: t = {t:.4g} of {t_end:.4g} s "
                                 f"({100 * t / t_end:.0f}%), "
                                 f"{time.perf_counter() - started:.1f} s wall\n")
                sys.stderr.flush()
                next_tenth[0] = int(10 * t / t_end * (1 + 1e-12)) + 1

    # Ctrl-C from here on stops the run after the current step and still writes the
    # points computed so far; a second Ctrl-C aborts a step that does not return, but
    # not the building and writing of the result.
    with DeferredInterrupt(shield=True):
        return _run_and_write(args, values, files, progress, bar)


@dataclass(frozen=True)
class _OutputFiles:
    """Where a run goes: ``-o`` itself, or beside it when it exists and the run fails.

    A checkpoint goes where a failed run would, so a killed run never replaces an
    existing ``-o`` file either.
    """

    output: Path | None
    keep_old: bool  # -o existed before the run (decided once, before any checkpoint)

    @classmethod
    def of(cls, output: Path | None) -> _OutputFiles:
        return cls(output, output is not None and output.exists())

    @property
    def aside(self) -> Path | None:
        return None if self.output is None else partial_path(self.output)

    @property
    def checkpoint(self) -> Path | None:
        return self.aside if self.keep_old else self.output


def _run_and_write(args: argparse.Namespace, values: dict[str, str],
                   files: _OutputFiles, progress, bar) -> int:
    """Run the simulation, write it as ``files`` says, print; return the exit code."""
    from ancf_core.limits import DEFAULT_LIMITS, SizeLimits
    from ancf_core.results import write_netcdf
    from ancf_core.scene_simulation import simulate_scene

    try:
        ds = simulate_scene(args.scene, values,
                            integrator=args.integrator,
                            rho_inf=0.8 if args.rho_inf is None else args.rho_inf,
                            dt=args.dt, rtol=args.rtol, t_end=args.t_end,
                            n_output=args.n_output, progress=progress,
                            checkpoint=files.checkpoint,
                            limits=SizeLimits.unlimited() if args.allow_large
                            else DEFAULT_LIMITS)
    finally:
        if bar is not None:
            bar.close()
    status = ds.attrs["status"]
    written = None
    keep_old, aside, output = files.keep_old, files.aside, files.output
    if output is not None:
        if status == "completed":
            written = write_netcdf(ds, output)
            if keep_old and aside is not None and aside.exists():
                aside.unlink()  # a checkpoint of this run, now superseded
        else:
            written = write_netcdf(ds, files.checkpoint)
    final = {str(k): float(v.values[-1]) for k, v in ds.data_vars.items()
             if v.dims == ("time",) and v.size}
    # cpu_time / wall_time: the solve alone; setup_*: building and loading the model's
    # code; compile_*: the C compiler (its CPU is a child process's) [s]
    stats = {k: ds.attrs.get(k) for k in ("steps", "rejected_steps", "newton_iterations",
                                           "jacobian_evaluations", "factorizations",
                                           "wall_time", "cpu_time", "setup_time",
                                           "setup_cpu_time", "compile_time",
                                           "compile_cpu_time", "integrator", "status",
                                           "message")}
    t_last = float(ds.time.values[-1]) if ds.time.size else float("nan")
    if args.json:
        emit_json({**final, "time": t_last, **stats})
    else:
        for k, v in final.items():
            print(f"{k} = {v:.10g} {ds[k].attrs['units']}")
        print(f"t = {t_last:.6g} s, {stats['steps']} steps, "
              f"{stats['newton_iterations']} Newton iterations, "
              f"{stats['cpu_time']:.3g} s CPU; status {stats['status']}")
    if status != "completed":
        where = ""
        if written is not None:
            where = f"; the points computed so far are in {written}"
            if keep_old:
                where += f" (the previous {output} was kept)"
        sys.stderr.write(f"ancf: simulation {status}: {ds.attrs.get('message', '')}"
                         f"{where}\n")
        return 130 if status == "interrupted" else 3
    return 0
