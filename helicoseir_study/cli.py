"""``ancf helicoseir``: the rotating-chain study from the command line.

A thin layer over :func:`helicoseir_study.study.run_study`: parse options, show progress
on stderr (tqdm), write the Dataset and figures, print a JSON summary.  Errors reach the
``ancf`` main as exceptions and become one line with a non-zero exit code.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ancf_core.atomic import check_output_path, partial_path
from ancf_core.cli.common import emit_json
from ancf_core.cli.types import positive_float as _positive_float
from ancf_core.cli.types import positive_int as _positive_int
from ancf_core.limits import DEFAULT_LIMITS, SizeLimits, check_elements
from ancf_core.scenes.spec import parse_assignments
from ancf_core.solvers.simulate import DeferredInterrupt


def add_helicoseir_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``helicoseir`` subcommand to an argparse subparsers object."""
    from helicoseir_study.chain import ChainParameters

    defaults = ChainParameters()
    p = subparsers.add_parser(
        "helicoseir",
        help="continuation of the rotating chain's quasi-equilibria",
        description=(
            "Branches of the rotating chain's quasi-equilibria versus the angular "
            "speed "
            "omega [rad/s]: the straight chain, its branch points omega_n (Kolodner: "
            "(j0_n / 2) sqrt(g/L) for the inextensible string) and the nontrivial "
            "planar branches born there, with in-plane and 3D stability."
        ),
        epilog=(
            "Chain parameters for --set (SI): length [m] (default 1), mu [kg/m] "
            f"(1), EA [N] (1e4 mu g L = {defaults.EA:g}), EI [N m^2] "
            f"(1e-4 mu g L^3 = {defaults.EI:g}), n_elements ({defaults.n_elements}), "
            "gravity [m/s^2] (9.81), model (2d|3d), top (pinned|clamped)."
        ),
    )
    _add_method_arguments(p)
    _add_output_arguments(p)
    p.set_defaults(func=helicoseir_cli)
    return p


def _add_method_arguments(p: argparse.ArgumentParser) -> None:
    """Add what the study computes: modes, model, method, frame, range, stability."""
    p.add_argument(
        "--modes",
        type=_positive_int,
        nargs="+",
        default=[1, 2, 3],
        metavar="N",
        help="nontrivial branches to follow (default 1 2 3)",
    )
    p.add_argument(
        "--model",
        choices=("2d", "3d"),
        default=None,
        help="planar beam (2d) or spatial cable (3d): restricted to its plane for "
        "the direct and rotating-frame continuation, unrestricted in the inertial "
        "frame; default 3d with the inertial-frame shooting (the default), else 2d; "
        "--model 2d alone runs the direct method",
    )
    p.add_argument(
        "--method",
        choices=("direct", "shooting"),
        default=None,
        help="fixed point of a flow map (shooting, default; frame: see --frame) or "
        "equilibrium in the rotating frame (direct: the cross-check, seconds)",
    )
    p.add_argument(
        "--frame",
        choices=("rotating", "inertial"),
        default=None,
        help="shooting only: fixed point of the unmodified 3D model over one "
        "revolution T = 2 pi/omega with a rotation phase condition (inertial, "
        "default unless --model 2d; stability = Floquet multipliers against all 3D "
        "motion; modes 1-3 on 20 elements take about a minute of CPU), or of the "
        "rotating-frame flow over any T (rotating)",
    )
    p.add_argument(
        "--inertial-steps",
        type=_positive_int,
        default=None,
        metavar="N",
        help="inertial frame: generalized-alpha steps per revolution (default 64; "
        "the shapes converge at second order in 1/N)",
    )
    p.add_argument(
        "--segments",
        type=_positive_int,
        default=None,
        metavar="M",
        help="inertial frame: multiple-shooting segments per revolution (default 1)",
    )
    p.add_argument(
        "--omega-max",
        type=_positive_float,
        default=None,
        metavar="W",
        help="end of every branch [rad/s] (default 5 sqrt(g/L))",
    )
    p.add_argument(
        "--no-stability-3d",
        dest="stability_3d",
        action="store_false",
        help="skip the 3D (Coriolis) stability of the planar shapes",
    )


def _add_output_arguments(p: argparse.ArgumentParser) -> None:
    """Add --set, the outputs, --two-parameter and the size and progress flags."""
    p.add_argument(
        "--set",
        action="append",
        metavar="NAME=VALUE",
        help="chain parameter (see below); repeatable",
    )
    p.add_argument(
        "-o", "--output", metavar="BRANCHES.nc", help="write the Dataset (netCDF)"
    )
    p.add_argument("--plot", metavar="FIG.png", help="write the bifurcation diagram")
    p.add_argument("--plot-shapes", metavar="FIG.png", help="write the shapes figure")
    p.add_argument(
        "--json",
        action="store_true",
        help='print {"bifurcation_omega": [...] (rad/s), ...} on stdout',
    )
    p.add_argument(
        "--two-parameter",
        metavar="NAME=START:STOP",
        help="instead of the branches: continue the straight chain's branch points "
        "omega_n (--modes) in (omega, NAME) for NAME in EI [N m^2], EA [N], "
        "length [m], mu [kg/m], from START to STOP (> 0); -o writes the curves "
        "(dims mode, point), --json prints them",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument(
        "--allow-large",
        action="store_true",
        help="lift the size limits (elements: ancf_core.limits)",
    )


#: Figure formats of --plot and --plot-shapes (matplotlib's Agg and vector backends).
FIGURE_SUFFIXES = (".png", ".svg", ".pdf")


def _model_values(args: argparse.Namespace) -> dict[str, str]:
    """Return the --set values with --model merged in; refuse a conflicting pair."""
    values = parse_assignments(args.set)
    if args.model is not None:
        if "model" in values and values["model"] != args.model:
            raise ValueError(
                f"--model {args.model} and --set model={values['model']} conflict: "
                "give one of them"
            )
        values["model"] = args.model
    return values


def _check_size_and_outputs(args: argparse.Namespace, n_elements: int) -> None:
    """Check the element count, -o, --plot and --plot-shapes before any work."""
    from ancf_core.results import NETCDF_SUFFIXES

    check_elements(
        {"n_elements": n_elements},
        SizeLimits.unlimited() if args.allow_large else DEFAULT_LIMITS,
    )
    check_output_path(args.output, option="-o", suffixes=NETCDF_SUFFIXES)
    check_output_path(args.plot, option="--plot", suffixes=FIGURE_SUFFIXES)
    check_output_path(
        args.plot_shapes, option="--plot-shapes", suffixes=FIGURE_SUFFIXES
    )
    given = [
        (o, p)
        for o, p in (
            ("-o", args.output),
            ("--plot", args.plot),
            ("--plot-shapes", args.plot_shapes),
        )
        if p
    ]
    for i, (o1, p1) in enumerate(given):
        for o2, p2 in given[i + 1 :]:
            if Path(p1).resolve() == Path(p2).resolve():
                raise ValueError(f"{o1} and {o2} name the same file {p1!r}")


def _resolve_method(args: argparse.Namespace, values: dict[str, str]) -> None:
    """Fill in the defaults of --method, --frame and --model (in ``values``).

    The default is inertial-frame shooting of the 3D chain; ``--method direct`` (its
    cross-check) keeps the planar beam, and so does ``--model 2d`` without --method or
    --frame (the direct method: a planar beam has no inertial frame).
    """
    planar = values.get("model") == "2d"
    if args.method is None:
        args.method = "direct" if planar and args.frame is None else "shooting"
    if args.frame is None:
        args.frame = (
            "inertial" if args.method == "shooting" and not planar else "rotating"
        )
    if args.frame == "inertial" and "model" not in values:
        values["model"] = "3d"


def _target(path: str, completed: bool) -> Path:
    """Return where to write: ``path``, or beside it when it exists and the study was
    cut short (an unfinished study never replaces an earlier result; it says so)."""
    target = Path(path)
    if completed or not target.exists():
        return target
    aside = partial_path(target)
    sys.stderr.write(
        f"helicoseir: study cut short: kept the previous {target}, this run goes "
        f"to {aside}\n"
    )
    return aside


def _two_parameter_cli(args: argparse.Namespace) -> int:
    """Run ``--two-parameter``: branch-point curves; return the exit code."""
    from helicoseir_study.chain import ChainParameters
    from helicoseir_study.curve_results import curves_summary
    from helicoseir_study.results import write_dataset
    from helicoseir_study.two_parameter import (
        TwoParameterOptions,
        follow_branch_point_curves,
    )

    options = TwoParameterOptions.parse(
        args.two_parameter, modes=tuple(args.modes), omega_max=args.omega_max
    )
    for flag, used in (
        ("--plot", args.plot),
        ("--plot-shapes", args.plot_shapes),
        ("--method shooting", args.method == "shooting"),
        ("--frame inertial", args.frame == "inertial"),
    ):
        if used:
            raise ValueError(f"--two-parameter does not take {flag}")
    values = _model_values(args)
    if options.name in values:
        raise ValueError(
            f"--two-parameter {options.name}=... and --set {options.name}=... "
            "conflict: give the range only"
        )
    params = ChainParameters.from_mapping(values)
    _check_size_and_outputs(args, params.n_elements)
    ds = follow_branch_point_curves(params, options)
    if args.output:
        write_dataset(ds, args.output)
    summary = curves_summary(ds)
    if args.json:
        emit_json(summary)
    elif not args.quiet:
        for c in summary["curves"]:
            sys.stderr.write(
                f"mode {c['mode']}: {c['status']}, {len(c['omega'])} points, omega "
                f"{c['omega'][0]:.6g} -> {c['omega'][-1]:.6g} rad/s\n"
            )
    return 0 if ds.attrs["status"] == "completed" else 1


def helicoseir_cli(args: argparse.Namespace) -> int:
    """Run the study from parsed arguments; return the exit code."""
    if args.two_parameter is not None:
        return _two_parameter_cli(args)
    from helicoseir_study.chain import ChainParameters
    from helicoseir_study.plots import plot_bifurcation_diagram, plot_shapes
    from helicoseir_study.results import write_dataset
    from helicoseir_study.study import StudyOptions, study_summary

    values = _model_values(args)
    _resolve_method(args, values)
    params = ChainParameters.from_mapping(values)
    _check_size_and_outputs(args, params.n_elements)
    if args.frame == "inertial" and (args.method != "shooting" or params.model != "3d"):
        raise ValueError(
            "--frame inertial needs --method shooting and --model 3d "
            f"(got --method {args.method}, model {params.model})"
        )
    options = StudyOptions(
        modes=tuple(args.modes),
        method=args.method,
        omega_max=args.omega_max,
        stability_3d=args.stability_3d,
        frame=args.frame,
        **_inertial_options(args),
    )
    ds = _run_with_progress(params, options, quiet=args.quiet)
    # cut short by Ctrl-C or an error (not a branch that ends where the physics says)
    branch_status = {str(s) for s in ds["status"].values.tolist()}
    interrupted = "interrupted" in ds.attrs["status"] or "interrupted" in branch_status
    completed = not (interrupted or "error" in branch_status)
    written = None
    if args.output:
        written = write_dataset(ds, _target(args.output, completed))
    if args.plot:
        plot_bifurcation_diagram(ds, _target(args.plot, completed))
    if args.plot_shapes:
        plot_shapes(ds, _target(args.plot_shapes, completed))
    _print_summary(args, study_summary(ds))
    if interrupted:
        sys.stderr.write(
            "helicoseir: interrupted; the points computed so far were kept"
            + (f" in {written}" if written else "")
            + "\n"
        )
        return 130
    return 0 if ds.attrs["status"] == "completed" else 1


def _inertial_options(args: argparse.Namespace) -> dict[str, int]:
    """Return the given --inertial-steps / --segments as StudyOptions keywords;
    refuse them without --frame inertial."""
    inertial = {
        k: v
        for k, v in (
            ("inertial_steps", args.inertial_steps),
            ("inertial_segments", args.segments),
        )
        if v is not None
    }
    if inertial and args.frame != "inertial":
        given = [
            f
            for f, v in (
                ("--inertial-steps", args.inertial_steps),
                ("--segments", args.segments),
            )
            if v is not None
        ]
        verb = "apply" if len(given) > 1 else "applies"
        raise ValueError(f"{' and '.join(given)} {verb} only with --frame inertial")
    return inertial


def _run_with_progress(params, options, *, quiet: bool):
    """Run the study with a progress bar on stderr (none if ``quiet``) and a deferred
    Ctrl-C; return its Dataset."""
    from tqdm import tqdm

    from helicoseir_study.study import run_study

    bar = (
        None
        if quiet
        else tqdm(desc="helicoseir", unit="pt", file=sys.stderr, dynamic_ncols=True)
    )

    # Ctrl-C sets a flag, turned into KeyboardInterrupt at the next point (between
    # solves, never inside a CasADi call); the study then keeps the points computed so
    # far.  A second Ctrl-C interrupts at once (a stage without points).
    sigint = DeferredInterrupt()

    def progress(label: str, point) -> None:
        if bar is not None:
            bar.set_postfix_str(
                f"{label}, omega={point.param:.4g} rad/s", refresh=False
            )
            bar.update(1)
        if sigint.requested:
            raise KeyboardInterrupt

    try:
        with sigint:
            return run_study(params, options, progress=progress)
    finally:
        if bar is not None:
            bar.close()


def _print_summary(args: argparse.Namespace, summary: dict) -> None:
    """Print the summary as JSON on stdout (--json) or as lines on stderr."""
    if args.json:
        emit_json(summary)
    elif not args.quiet:
        w = ", ".join(f"{x:.6g}" for x in summary["bifurcation_omega"])
        sys.stderr.write(f"branch points omega_n [rad/s]: {w}\n")
        for b in summary["branches"]:
            sys.stderr.write(
                f"  mode {b['mode']}: {b['status']}, {b['n_points']} points\n"
            )
