"""What the ``ancf`` subcommands share: one-line user errors, JSON on stdout, the scene
arguments and the check of a scene request before any work.

This module imports no subcommand and nothing heavy (the library is imported inside
:func:`check_scene_request`), so that every ``ancf_core.cli`` module and the other
packages' ``cli`` modules can import it.
"""

from __future__ import annotations

import argparse
import sys

from ancf_core.atomic import check_output_path, json_text

__all__ = [
    "CliError",
    "add_allow_large",
    "add_scene_arguments",
    "check_scene_request",
    "emit_json",
]


class CliError(Exception):
    """A user error reported as one line."""


def emit_json(obj: dict, indent: int | None = None) -> None:
    """Print ``obj`` as one strict JSON object on stdout (NaN and infinities as null)."""
    sys.stdout.write(json_text(obj, indent=indent) + "\n")


def add_allow_large(p: argparse.ArgumentParser) -> None:
    """Add ``--allow-large``, which lifts ``ancf_core.limits.SizeLimits``."""
    p.add_argument("--allow-large", action="store_true",
                   help="lift the size limits (elements, steps, memory, sweep points)")


def add_scene_arguments(p: argparse.ArgumentParser) -> None:
    """Add the SCENE positional and repeated ``--set NAME=VALUE`` options."""
    p.add_argument("scene", help="scene name (see `ancf scenes`)")
    p.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="scene parameter in SI units (repeatable)")


def check_scene_request(args: argparse.Namespace, analysis: str) -> dict:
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
