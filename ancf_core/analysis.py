"""Former name of :mod:`ancf_core.scene_analysis`, kept so that imports written against
it keep working; code in this repository imports ``ancf_core.scene_analysis``.
"""

from ancf_core.scene_analysis import (
    RIGID_RTOL,
    build_scene,
    first_frequency,
    modal_analysis,
    static_analysis,
)

__all__ = [
    "RIGID_RTOL",
    "build_scene",
    "first_frequency",
    "modal_analysis",
    "static_analysis",
]
