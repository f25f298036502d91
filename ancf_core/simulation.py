"""Former name of :mod:`ancf_core.scene_simulation`, kept so that imports written
against it keep working; code in this repository imports ``ancf_core.scene_simulation``.
"""

from ancf_core.scene_simulation import (
    INTEGRATORS,
    make_integrator,
    simulate_scene,
    trajectory_dataset,
)

__all__ = ["INTEGRATORS", "make_integrator", "simulate_scene", "trajectory_dataset"]
