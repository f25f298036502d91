"""The ``ancf`` command line: thin wrappers over public functions returning Datasets.

This module owns the parser of all subcommands, the dispatch and the error reporting.
Each subcommand lives in its own module: ``scenes``, ``static`` and ``modes`` are
imported here; the others, in ``EXTERNAL_COMMANDS``, are imported lazily only when
invoked, among them the other packages' ``cli`` modules (the one sanctioned upward
reference, STYLE.md section 1).  Errors are one line on stderr: exit code 2 for a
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

from ancf_core.cli.common import CliError
from ancf_core.cli.modes import add_modes_parser
from ancf_core.cli.scenes import add_scenes_parser
from ancf_core.cli.static import add_static_parser

#: Subcommands provided by other modules: name -> (module, function adding the parser).
EXTERNAL_COMMANDS: dict[str, tuple[str, str, str]] = {
    "simulate": ("ancf_core.cli.simulate", "add_simulate_parser",
                 "time-integrate a scene"),
    "identify": ("ancf_core.cli.identify", "add_identify_parser",
                 "modal parameters and Rayleigh damping from a free-decay record"),
    "helicoseir": ("helicoseir_study.cli", "add_helicoseir_parser",
                   "continuation of the rotating chain's quasi-equilibria"),
    "fmu": ("fmu.cli", "add_fmu_parser", "build and check FMI 2.0 co-simulation FMUs"),
    "report": ("ancf_core.cli.report", "add_report_parser",
               "regenerate the figures and tables under reports/"),
    "sweep": ("ancf_core.cli.sweep", "add_sweep_parser",
              "parameter sweeps and ensembles on Dask"),
}


def build_parser(argv: Sequence[str]) -> argparse.ArgumentParser:
    """Return the argument parser; external subcommands load only when named in argv."""
    parser = argparse.ArgumentParser(
        prog="ancf", description="ANCF flexible multibody dynamics (ancfkit)")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    add_scenes_parser(sub)
    add_static_parser(sub)
    add_modes_parser(sub)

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
