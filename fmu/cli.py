"""``ancf fmu build`` and ``ancf fmu check``: argparse over `build_fmu`, `check_fmu`.

The main ``ancf`` entry point (ancf_core/cli/) calls `add_fmu_parser` on its
subparsers;
each command is dispatched through ``set_defaults(func=...)`` to a callable taking the
parsed
arguments and returning the exit code: 0 success, 1 check found problems, 2 error (one
line
on stderr). ``python -m fmu.cli ...`` runs the same without the main entry point.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path

from ancf_core.atomic import check_output_path
from ancf_core.cli.common import emit_json
from ancf_core.cli.types import positive_float

__all__ = ["add_fmu_parser", "main"]


def _parse_assignments(items: Sequence[str] | None, flag: str) -> dict[str, float]:
    values: dict[str, float] = {}
    for item in items or ():
        name, sep, text = item.partition("=")
        if not sep or not name:
            raise ValueError(f"{flag} {item!r}: expected NAME=VALUE")
        try:
            value = float(text)
        except ValueError:
            raise ValueError(
                f"{flag} {item!r}: value {text!r} is not a number"
            ) from None
        if not math.isfinite(value):
            raise ValueError(f"{flag} {item!r}: value must be finite")
        if name.strip() in values:
            raise ValueError(f"{flag}: {name.strip()!r} given twice")
        values[name.strip()] = value
    return values


def _read_description(path: str):  # -> fmpy.model_description.ModelDescription
    """Return the FMU's model description; ValueError (one line) if it is no FMU."""
    import zipfile

    import fmpy

    p = Path(path)
    if p.is_dir():
        raise ValueError(f"FMU {path!r} is a directory, expected a .fmu file")
    if not p.is_file():
        raise ValueError(f"FMU {path!r} does not exist")
    if not zipfile.is_zipfile(p):
        raise ValueError(f"FMU {path!r} is not an FMU (not a zip archive)")
    try:
        return fmpy.read_model_description(str(p))
    except Exception as exc:  # fmpy raises KeyError, XML and validation errors alike
        text = " ".join(str(exc).split()) or type(exc).__name__
        raise ValueError(
            f"FMU {path!r}: cannot read modelDescription.xml ({text})"
        ) from None


def _check_parameters(md, parameters: dict[str, float], path: str) -> None:
    """Refuse --param names that are not tunable parameters of the FMU."""
    variables = {v.name: v for v in md.modelVariables}
    settable = sorted(n for n, v in variables.items() if v.causality == "parameter")
    for name in parameters:
        var = variables.get(name)
        if var is None:
            raise ValueError(
                f"--param {name}: {path!r} has no variable {name!r} "
                f"(parameters: {', '.join(settable) or 'none'})"
            )
        if var.causality != "parameter":
            raise ValueError(
                f"--param {name}: {name!r} is an {var.causality} of {path!r}, not a "
                f"parameter (parameters: {', '.join(settable) or 'none'})"
            )


def _check_grid(md, args: argparse.Namespace) -> None:
    """Refuse a step longer than the stop time and a grid beyond the step limit."""
    from ancf_core.limits import DEFAULT_LIMITS, SizeLimits

    exp = md.defaultExperiment
    stop = args.stop_time
    if stop is None and exp is not None and exp.stopTime is not None:
        stop = float(exp.stopTime)
    step = args.step
    if step is None and exp is not None and exp.stepSize is not None:
        step = float(exp.stepSize)
    if stop is None or step is None:
        return
    if step > stop:
        raise ValueError(f"--step {step:g} s is longer than --stop-time {stop:g} s")
    limits = SizeLimits.unlimited() if args.allow_large else DEFAULT_LIMITS
    limits.check(
        "max_steps",
        stop / step,
        f"--stop-time {stop:g} s at --step {step:g} s is "
        f"{stop / step:.3g} communication steps, which",
    )


def _error(message: str) -> int:
    print(f"ancf fmu: error: {message}", file=sys.stderr)
    return 2


def _fmi_version(text: str | None) -> int:
    """Return the FMI major version of ``--fmi-version`` (2 or 3; default 2)."""
    from fmu.model_description import FMI_VERSIONS

    if text is None:
        return 2
    version = {"2": 2, "2.0": 2, "3": 3, "3.0": 3}.get(text.strip())
    if version is None:
        raise ValueError(
            f"--fmi-version {text!r} is not supported "
            f"(choose {' or '.join(str(v) for v in FMI_VERSIONS)})"
        )
    return version


def _check_fmi_version(path: str, text: str | None) -> None:
    """Refuse ``check --fmi-version N`` on an FMU of another version."""
    if text is None:
        return
    import fmpy

    expected = _fmi_version(text)
    try:
        found = fmpy.read_model_description(str(path)).fmiVersion
    except Exception:  # unreadable: check_fmu reports it as a problem
        return
    if found != f"{expected}.0":
        raise ValueError(
            f"--fmi-version {text}: {path} is an FMI {found} FMU, not {expected}.0"
        )


def _build(args: argparse.Namespace) -> int:
    from fmu.package import build_fmu
    from fmu.scenes import step_model_for_scene

    try:
        params = _parse_assignments(args.set, "--set")
        fmi_version = _fmi_version(args.fmi_version)
        out = check_output_path(
            f"{args.scene}.fmu" if args.output is None else args.output,
            suffixes=(".fmu",),
        )
        step_model = step_model_for_scene(args.scene, params)
        path = build_fmu(step_model, out, fmi_version=fmi_version)
    except (ValueError, RuntimeError, FileNotFoundError, OSError) as exc:
        return _error(str(exc).splitlines()[0] if str(exc) else type(exc).__name__)
    print(path)
    return 0


def _check(args: argparse.Namespace) -> int:
    from fmu.check import check_fmu
    from fmu.scenes import step_model_for_scene

    try:
        parameters = _parse_assignments(args.param, "--param")
        if args.set and args.scene is None:
            raise ValueError(
                "--set needs --scene (the build options of the reference scene)"
            )
        md = _read_description(args.fmu)
        _check_parameters(md, parameters, args.fmu)
        _check_grid(md, args)
        _check_fmi_version(args.fmu, args.fmi_version)
        reference = None
        if args.scene is None and not args.set and _is_engine_scene_fmu(args.fmu):
            # an engine-backed scene FMU: compare with the native run of its scene
            from fmu.engine_scenes import check_against_native_engine

            report = check_against_native_engine(
                args.fmu,
                stop_time=args.stop_time,
                step=args.step,
                parameters=parameters,
            )
            return _print_report(args, report)
        if args.scene is None and not args.set and _is_native_scene_fmu(args.fmu):
            # an ANCF scene FMU: compare with the native `ancf simulate` run
            from fmu.native import check_against_native

            report = check_against_native(
                args.fmu,
                stop_time=args.stop_time,
                step=args.step,
                parameters=parameters,
            )
            return _print_report(args, report)
        if args.scene is not None:
            reference = step_model_for_scene(
                args.scene, _parse_assignments(args.set, "--set")
            )
        elif args.set:
            raise ValueError(
                "--set needs --scene (the build options of the reference scene)"
            )
        report = check_fmu(
            args.fmu,
            reference,
            stop_time=args.stop_time,
            step=args.step,
            parameters=parameters,
        )
    except (ValueError, RuntimeError, OSError) as exc:
        return _error(str(exc).splitlines()[0] if str(exc) else type(exc).__name__)
    return _print_report(args, report)


def _is_engine_scene_fmu(path: str) -> bool:
    from fmu.engine_scenes import is_engine_scene_fmu

    return is_engine_scene_fmu(path)


def _is_native_scene_fmu(path: str) -> bool:
    """Return True if path is a drive-scene FMU (fmu.native: it records build options)."""
    from fmu.native import is_drive_scene_fmu

    return is_drive_scene_fmu(path)


def _print_report(args: argparse.Namespace, report: dict) -> int:  # type: ignore[type-arg]
    if args.json:
        emit_json(
            {
                "problems": report["problems"],
                "max_relative_difference": report["max_relative_difference"],
                "fmi_version": report.get("fmi_version"),
                "verdict": report["verdict"],
            }
        )
    else:
        for problem in report["problems"]:
            print(f"problem: {problem}")
        diff = report["max_relative_difference"]
        diff_text = (
            "no reference" if diff is None else f"max relative difference {diff:.3g}"
        )
        version = report.get("fmi_version")
        version_text = f"FMI {version}" if version else "FMI version unreadable"
        print(
            f"{args.fmu}: {report['verdict']} "
            f"({version_text}, {len(report['problems'])} problems, {diff_text})"
        )
    return 0 if report["verdict"] == "ok" else 1


def add_fmu_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:  # type: ignore[type-arg]
    """Add the ``fmu`` command with its ``build`` and ``check`` subcommands.

    Parameters
    ----------
    subparsers : argparse subparsers action
        From ``parser.add_subparsers()`` of the main ``ancf`` parser.

    Returns
    -------
    argparse.ArgumentParser
        The ``fmu`` parser.
    """
    fmu_parser = subparsers.add_parser(
        "fmu", help="FMI 2.0 / 3.0 co-simulation FMUs of the scenes"
    )
    sub = fmu_parser.add_subparsers(dest="fmu_command", metavar="{build,check}")
    fmu_parser.set_defaults(
        func=lambda args: _error("fmu needs a subcommand: build or check")
    )

    build = sub.add_parser(
        "build", help="build SCENE as an FMU (linux64 binary plus sources)"
    )
    build.add_argument(
        "scene",
        metavar="SCENE",
        help="scene name: a scene marked [fmu] by `ancf scenes`, which also names "
        "the FMU package's own toy scenes (e.g. oscillator); see fmu/README.md",
    )
    build.add_argument(
        "--set",
        action="append",
        metavar="NAME=VALUE",
        help="build-time scene option, SI units (repeatable)",
    )
    build.add_argument(
        "-o", "--output", metavar="FILE.fmu", help="output file (default SCENE.fmu)"
    )
    build.add_argument(
        "--fmi-version",
        metavar="2|3",
        help="FMI version of the co-simulation FMU: 2 (default) or 3",
    )
    build.set_defaults(func=_build)

    check = sub.add_parser("check", help="validate and simulate an FMU with fmpy")
    check.add_argument("fmu", metavar="FILE.fmu")
    check.add_argument(
        "--json",
        action="store_true",
        help="print problems and max_relative_difference as JSON",
    )
    check.add_argument(
        "--scene", metavar="SCENE", help="compare with the in-process run of this scene"
    )
    check.add_argument(
        "--set",
        action="append",
        metavar="NAME=VALUE",
        help="build-time option of the reference scene (repeatable)",
    )
    check.add_argument(
        "--param",
        action="append",
        metavar="NAME=VALUE",
        help="FMU parameter value, SI units (repeatable)",
    )
    check.add_argument(
        "--stop-time", type=positive_float, metavar="S", help="simulated time [s]"
    )
    check.add_argument(
        "--step", type=positive_float, metavar="S", help="communication step [s]"
    )
    check.add_argument(
        "--allow-large",
        action="store_true",
        help="lift the limit on communication steps (ancf_core.limits)",
    )
    check.add_argument(
        "--fmi-version",
        metavar="2|3",
        help="refuse the FMU unless it is of this FMI version",
    )
    check.set_defaults(func=_check)
    return fmu_parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``fmu build|check`` as a standalone command; return the exit code."""
    parser = argparse.ArgumentParser(prog="ancf")
    subparsers = parser.add_subparsers(dest="command")
    add_fmu_parser(subparsers)
    args = parser.parse_args(["fmu", *(argv if argv is not None else sys.argv[1:])])
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
