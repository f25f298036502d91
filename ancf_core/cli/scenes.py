"""``ancf scenes``: the scenes and their parameters, with units and defaults."""

from __future__ import annotations

import argparse

from ancf_core.cli.common import emit_json


def add_scenes_parser(sub: argparse._SubParsersAction) -> None:
    """Add ``ancf scenes`` to the subcommands."""
    p = sub.add_parser("scenes", help="list scenes and their parameters (units, defaults)")
    p.add_argument("--json", action="store_true", help="print the table as JSON")
    p.set_defaults(func=_cmd_scenes)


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
