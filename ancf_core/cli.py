"""The ``ancf`` command line: thin wrappers over public functions returning Datasets.

Core subcommands (``scenes``, ``static``, ``modes``) live here; the others are provided by
their packages' ``cli`` modules, imported lazily only when invoked (the one sanctioned
upward reference, STYLE.md section 1).  Errors are one line on stderr: exit code 2 for a
refused input or an OS error (unwritable path, disk full), 3 for a failed solve, 130 for
Ctrl-C, 1 for an unexpected error (a bug: ``-v`` shows its traceback).  Warnings are one
line each.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import re
import sys
import warnings
from collections.abc import Sequence

from ancf_core.atomic import check_output_path, json_text
from ancf_core.cli_types import positive_int as _positive_int

#: Subcommands provided by other modules: name -> (module, function adding the parser).
EXTERNAL_COMMANDS: dict[str, tuple[str, str, str]] = {
    "simulate": ("ancf_core.simulate_cli", "add_simulate_parser", "time-integrate a scene"),
    "identify": ("ancf_core.identify_cli", "add_identify_parser",
                 "modal parameters and Rayleigh damping from a free-decay record"),
    "helicoseir": ("helicoseir_study.cli", "add_helicoseir_parser",
                   "continuation of the rotating chain's quasi-equilibria"),
    "fmu": ("fmu.cli", "add_fmu_parser", "build and check FMI 2.0 co-simulation FMUs"),
    "report": ("ancf_core.report_cli", "add_report_parser",
               "regenerate the figures and tables under reports/"),
    "sweep": ("ancf_core.sweep_cli", "add_sweep_parser",
              "parameter sweeps and ensembles on Dask"),
}


class CliError(Exception):
    """A user error reported as one line."""


def emit_json(obj: dict, indent: int | None = None) -> None:
    """Print ``obj`` as one strict JSON object on stdout (NaN and infinities as null)."""
    sys.stdout.write(json_text(obj, indent=indent) + "\n")


def add_allow_large(p: argparse.ArgumentParser) -> None:
    """Add ``--allow-large``, which lifts ``ancf_core.limits.SizeLimits``."""
    p.add_argument("--allow-large", action="store_true",
                   help="lift the size limits (elements, steps, memory, sweep points)")


def _check_scene_request(args: argparse.Namespace, analysis: str) -> dict:
    """Resolve the scene's parameters and check size and -o before any work."""
    from ancf_core.limits import DEFAULT_LIMITS, SizeLimits, check_elements
    from ancf_core.results import NETCDF_SUFFIXES
    from ancf_core.scenes import get_scene
    from ancf_core.scenes.spec import parse_assignments

    values = parse_assignments(args.set)
    spec = get_scene(args.scene)
    if analysis not in spec.analyses:
        raise ValueError(f"scene {args.scene!r} has no {analysis} analysis (supports: "
                         f"{', '.join(spec.analyses)})")
    limits = SizeLimits.unlimited() if args.allow_large else DEFAULT_LIMITS
    check_elements(spec.resolve(values), limits)
    check_output_path(args.output, suffixes=NETCDF_SUFFIXES)
    return values


def _fmu_scene_names() -> list[str]:
    """Return the scenes ``ancf fmu build`` builds (the sanctioned lazy upward import)."""
    try:
        from fmu.scenes import scene_names
    except ImportError:
        return []
    return scene_names()


def _cmd_scenes(args: argparse.Namespace) -> int:
    from ancf_core.scenes import SCENES

    fmu = _fmu_scene_names()
    if args.json:
        emit_json({
            name: {
                "description": s.description,
                "analyses": list(s.analyses),
                "fmu": name in fmu,
                "parameters": {
                    p.name: {"default": p.default, "unit": p.unit,
                             "description": p.description,
                             **({"choices": list(p.choices)} if p.choices else {})}
                    for p in s.parameters
                },
            }
            for name, s in SCENES.items()
        })
        return 0
    for name, s in SCENES.items():
        analyses = list(s.analyses) + (["fmu"] if name in fmu else [])
        print(f"{name}: {s.description}  [{', '.join(analyses)}]")
        for p in s.parameters:
            extra = f" one of {{{', '.join(p.choices)}}}" if p.choices else ""
            unit = f" [{p.unit}]" if p.unit else ""
            print(f"    {p.name:<22}{unit:<12} default {p.default!r:<12} {p.description}{extra}")
    if fmu:
        only = [n for n in fmu if n not in SCENES]
        print(f"[fmu]: `ancf fmu build SCENE` builds {', '.join(fmu)} as FMI co-simulation "
              "FMUs" + (f" ({', '.join(only)}: toy scenes of the FMU package, not in "
                        "this list)" if only else "") + "; see fmu/README.md")
    return 0


def _scene_outputs(ds) -> dict:
    return {str(k): float(v) for k, v in ds.data_vars.items() if v.ndim == 0}


def _cmd_static(args: argparse.Namespace) -> int:
    from ancf_core.results import write_netcdf
    from ancf_core.scene_analysis import static_analysis

    ds = static_analysis(args.scene, _check_scene_request(args, "static"))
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


def _cmd_spin_modes(args: argparse.Namespace) -> int:
    """``ancf modes SCENE --spin OMEGA``: gyroscopic modes at hub speed."""
    from ancf_core.results import write_netcdf
    from ancf_core.spin_analysis import spin_modal_analysis

    if args.about is not None:
        raise ValueError(f"--spin linearizes about the relative equilibrium at speed; "
                         f"--about {args.about} does not apply")
    ds = spin_modal_analysis(args.scene, _check_scene_request(args, "modes"), args.spin,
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
    ds = modal_analysis(args.scene, _check_scene_request(args, "modes"), count=args.count,
                        about=args.about or "reference")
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



def add_scene_arguments(p: argparse.ArgumentParser) -> None:
    """Add the SCENE positional and repeated ``--set NAME=VALUE`` options."""
    p.add_argument("scene", help="scene name (see `ancf scenes`)")
    p.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="scene parameter in SI units (repeatable)")


def build_parser(argv: Sequence[str]) -> argparse.ArgumentParser:
    """Return the argument parser; external subcommands load only when named in argv."""
    parser = argparse.ArgumentParser(
        prog="ancf", description="ANCF flexible multibody dynamics (ancfkit)")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    p = sub.add_parser("scenes", help="list scenes and their parameters (units, defaults)")
    p.add_argument("--json", action="store_true", help="print the table as JSON")
    p.set_defaults(func=_cmd_scenes)

    p = sub.add_parser("static", help="static equilibrium of a scene")
    add_scene_arguments(p)
    p.add_argument("-o", "--output", metavar="OUT.nc", help="write the Dataset (netCDF)")
    p.add_argument("--json", action="store_true", help="print outputs and statistics as JSON")
    add_allow_large(p)
    p.set_defaults(func=_cmd_static)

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

    # the subcommand is the first word that is not an option (``ancf -v simulate ...``)
    wanted = next((a for a in argv if not a.startswith("-")), None)
    for name, (module, func, help_text) in EXTERNAL_COMMANDS.items():
        if name == wanted:
            try:
                mod = importlib.import_module(module)
            except ModuleNotFoundError as exc:
                if exc.name != module:
                    raise
                raise CliError(f"command {name!r} is not available in this version") from None
            getattr(mod, func)(sub)
        else:
            sub.add_parser(name, help=help_text, add_help=False)
    for p in sub.choices.values():  # -v also after the subcommand (ancf simulate -v ...)
        if "-v" not in p._option_string_actions:
            p.add_argument("-v", "--verbose", action="store_true",
                           default=argparse.SUPPRESS, help="log progress")
    return parser


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Print a warning as one line (no source line), e.g. NumPy's RuntimeWarnings."""
    text = " ".join(str(message).split())
    (file or sys.stderr).write(f"ancf: warning: {category.__name__}: {text}\n")


def _os_error_text(exc: OSError) -> str:
    """Return an OSError as one line naming the file: 'cannot write x: No space ...'."""
    reason = exc.strerror or str(exc) or type(exc).__name__
    if exc.filename is not None:
        return f"{exc.filename}: {reason}"
    if reason == str(exc):
        return _one_line(exc)
    return reason


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``ancf`` command; return the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    verbose = False
    previous_showwarning = warnings.showwarning
    warnings.showwarning = _show_warning
    try:
        parser = build_parser(argv)
        args = parser.parse_args(argv)
        verbose = bool(args.verbose)
        logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                            format="%(levelname)s %(name)s: %(message)s")
        return int(args.func(args) or 0)
    except Exception as exc:
        if not _caused_by_interrupt(exc):
            return _report_error(exc, verbose)
        # Ctrl-C inside a C extension (CasADi) surfaces as SystemError or a SWIG
        # TypeError whose context is the KeyboardInterrupt: an interrupt all the same
        sys.stderr.write("ancf: interrupted\n")
        return 130
    except KeyboardInterrupt:
        sys.stderr.write("ancf: interrupted\n")
        return 130
    finally:
        warnings.showwarning = previous_showwarning


def _caused_by_interrupt(exc: BaseException) -> bool:
    """Return True if a KeyboardInterrupt is in the exception's cause/context chain."""
    seen: set[int] = set()
    e: BaseException | None = exc
    while e is not None and id(e) not in seen:
        if isinstance(e, KeyboardInterrupt):
            return True
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    return False


def _report_error(exc: Exception, verbose: bool) -> int:
    """Print ``exc`` as one line on stderr; return the exit code of its kind."""
    if isinstance(exc, CliError | ValueError | TypeError):
        sys.stderr.write(f"ancf: error: {_one_line(exc)}\n")
        return 2
    if isinstance(exc, BrokenPipeError):  # stdout closed early (ancf scenes | head)
        sys.stdout = None  # type: ignore[assignment]  # no second error at exit
        return 141
    if isinstance(exc, OSError):  # unwritable or missing paths, full disk, sockets
        sys.stderr.write(f"ancf: error: {_os_error_text(exc)}\n")
        return 2
    if isinstance(exc, RuntimeError):  # failed solves: StaticSolveFailed, Newton...
        sys.stderr.write(f"ancf: error: {_one_line(exc)}\n")
        return 3
    if verbose:  # a bug: the traceback with -v
        raise exc
    sys.stderr.write(f"ancf: internal error (rerun with -v for the traceback): "
                     f"{type(exc).__name__}: {_one_line(exc)}\n")
    return 1


#: NumPy 2 scalar reprs (``np.float64(0.0)``) inside messages, shown as plain numbers.
_NUMPY_REPR = re.compile(r"\bnp\.(?:float|int|uint|complex|bool_?)\w*\(([^()]*)\)")


def _one_line(exc: BaseException) -> str:
    """Return an exception's message on one line (the first non-empty one)."""
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    return _NUMPY_REPR.sub(r"\1", lines[0]) if lines else type(exc).__name__


if __name__ == "__main__":
    sys.exit(main())
