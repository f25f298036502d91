"""The scene table: one explicit dict from scene name to its specification.

Each scene is a function of keyword-only SI parameters returning a SceneModel; no
self-registration (STYLE.md).  Use :func:`get_scene` to look one up with a clear error.
"""

from __future__ import annotations

from ancf_core.scenes import cantilever as _cantilever
from ancf_core.scenes import helicoseir as _helicoseir
from ancf_core.scenes import pendulum as _pendulum
from ancf_core.scenes import rotating_strip as _rotating_strip
from ancf_core.scenes import cantilever3d as _cantilever3d
from ancf_core.scenes import plate as _plate
from ancf_core.scenes import plate_strip as _plate_strip
from ancf_core.scenes import plate_weight as _plate_weight
from ancf_core.scenes import stepped_beam as _stepped_beam
from ancf_core.scenes.spec import Output, Parameter, SceneModel, SceneSpec

SCENES: dict[str, SceneSpec] = {
    "plate_weight": SceneSpec(
        "plate_weight",
        "the paper's clamped 40 x 20.4 cm steel plate swinging a 260 g corner weight",
        _plate_weight.PARAMETERS,
        _plate_weight.plate_weight,
        analyses=("simulate", "static", "modes"),
    ),
    "rotating_strip": SceneSpec(
        "rotating_strip",
        "paper strip (0.7 m x 15 mm x 0.1 mm) on a hub spun up to 5 rpm, thin 3D beams",
        _rotating_strip.PARAMETERS,
        _rotating_strip.rotating_strip,
        analyses=("simulate", "static", "modes"),
    ),
    "helicoseir": SceneSpec(
        "helicoseir",
        "heavy chain of 3D cables hanging from a shaft, spun up (or planar, rotating frame)",
        _helicoseir.PARAMETERS,
        _helicoseir.helicoseir,
        analyses=("simulate", "static", "modes"),
    ),
    "pendulum": SceneSpec(
        "pendulum",
        "flexible pendulum of Berzeri and Shabana (2000), pinned, released horizontally",
        _pendulum.PARAMETERS,
        _pendulum.pendulum,
        analyses=("simulate", "static", "modes"),
    ),
    "cantilever": SceneSpec(
        "cantilever",
        "clamped planar 2D ANCF beam under tip force, distributed load and gravity",
        _cantilever.PARAMETERS,
        _cantilever.cantilever,
        analyses=("static", "modes", "simulate"),
    ),
    "cantilever3d": SceneSpec(
        "cantilever3d",
        "clamped spatial cantilever of 3D cables or thin beams, loaded in a plane",
        _cantilever3d.PARAMETERS,
        _cantilever3d.cantilever3d,
    ),
    "stepped_beam": SceneSpec(
        "stepped_beam",
        "the paper's stepped steel cantilever (200 mm x 1.4 mm + 400 mm x 0.6 mm), "
        "ANCF or hybrid modal+ANCF, clamp with optional prescribed base motion",
        _stepped_beam.PARAMETERS,
        _stepped_beam.stepped_beam,
        analyses=("static", "modes", "simulate"),
    ),
    "plate_strip": SceneSpec(
        "plate_strip",
        "cantilevered Kirchhoff ANCF plate strip under an end shear force (Sze et al. 2004)",
        _plate_strip.PARAMETERS,
        _plate_strip.plate_strip,
    ),
    "plate": SceneSpec(
        "plate",
        "cantilevered rectangular Kirchhoff ANCF plate with a point mass on the free edge",
        _plate.PARAMETERS,
        _plate.plate,
    ),
}


def get_scene(name: str) -> SceneSpec:
    """Return the scene called ``name``; ValueError lists the known scenes otherwise."""
    if name not in SCENES:
        raise ValueError(f"unknown scene {name!r} (known: {', '.join(sorted(SCENES))})")
    return SCENES[name]


__all__ = ["SCENES", "Output", "Parameter", "SceneModel", "SceneSpec", "get_scene"]
