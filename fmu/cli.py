"""``ancf fmu build`` and ``ancf fmu check``: argparse over `build_fmu`, `check_fmu`.

The main ``ancf`` entry point (ancf_core/cli.py) calls `add_fmu_parser` on its
subparsers;
each command is dispatched through ``set_defaults(func=...)`` to a callable taking the
parsed
arguments and returning the exit code: 0 success, 1 check found problems, 2 error (one
line
on stderr). ``python -m fmu.cli ...`` runs the same without the main entry point.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence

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
        values[name.strip()] = value
    return values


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
        step_model = step_model_for_scene(args.scene, params)
        out = args.output or f"{args.scene}.fmu"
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
        _check_fmi_version(args.fmu, args.fmi_version)
        reference = None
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


def _is_native_scene_fmu(path: str) -> bool:
    """Return True if path is an FMU of fmu.ancf_scenes (it records build options)."""
    try:
        import fmpy

        from fmu.ancf_scenes import BUILD_TAG
        from fmu.native import has_native_reference

        md = fmpy.read_model_description(str(path))
    except Exception:  # not readable here: check_fmu reports it as a problem
        return False
    ident = md.coSimulation.modelIdentifier if md.coSimulation else None
    return has_native_reference(str(ident)) and BUILD_TAG in (md.description or "")


def _print_report(args: argparse.Namespace, report: dict) -> int:  # type: ignore[type-arg]
    if args.json:
        print(
            json.dumps(
                {
                    "problems": report["problems"],
                    "max_relative_difference": report["max_relative_difference"],
                    "fmi_version": report.get("fmi_version"),
                    "verdict": report["verdict"],
                }
            )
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
        help="scene name: helicoseir, rotating_strip, stepped_beam (marked [fmu] by "
        "`ancf scenes`) or oscillator (a toy Duffing oscillator of the FMU package); "
        "see fmu/README.md",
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
        "--stop-time", type=float, metavar="S", help="simulated time [s]"
    )
    check.add_argument("--step", type=float, metavar="S", help="communication step [s]")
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
