"""A cantilevered rectangular plate with an attached weight (paper, section 3, figure 5).

A flat Kirchhoff ANCF plate in the x-y plane, clamped along x = 0; a point mass
``tip_mass`` sits on the free edge x = L at y = ``tip_mass_position`` (it must be a node),
a uniform shear force ``tip_force`` (total, along -z) may load that edge, and gravity acts
along -z.  Defaults: the paper's 40 cm x 20.4 cm x 0.4 mm steel plate with a 260 g weight
at the middle of the free edge.  The weight is a point mass (its rotary inertia is
neglected).  Outputs: ``tip_u``, ``tip_w``, means over the free edge (as ``plate_strip``).
"""

from __future__ import annotations

from ancf_core.scenes.plate_strip import OUTPUTS, cantilever_plate
from ancf_core.scenes.spec import Parameter, SceneModel

PARAMETERS = (
    Parameter("length", 0.4, "m", "plate length (clamped at x = 0)", bound="positive"),
    Parameter("width", 0.204, "m", "plate width", bound="positive"),
    Parameter("thickness", 4e-4, "m", "plate thickness", bound="positive"),
    Parameter("E", 2.06e11, "Pa", "Young's modulus", bound="positive"),
    Parameter("nu", 0.3, "1", "Poisson's ratio, in [0, 0.5)", bound="nonnegative"),
    Parameter("density", 7850.0, "kg m-3", "mass density", bound="nonnegative"),
    Parameter(
        "tip_mass", 0.26, "kg", "point mass on the free edge", bound="nonnegative"
    ),
    Parameter(
        "tip_mass_position",
        0.102,
        "m",
        "y of the point mass on the free edge (a node)",
        bound="nonnegative",
    ),
    Parameter("tip_force", 0.0, "N", "total shear force on the free edge, along -z"),
    Parameter(
        "gravity",
        0.0,
        "m s-2",
        "gravitational acceleration along -z",
        bound="nonnegative",
    ),
    Parameter(
        "n_elements_length",
        4,
        "1",
        "elements along the length",
        kind="int",
        bound="positive",
    ),
    Parameter(
        "n_elements_width",
        2,
        "1",
        "elements across the width",
        kind="int",
        bound="positive",
    ),
)


def plate(
    *,
    length: float,
    width: float,
    thickness: float,
    E: float,
    nu: float,
    density: float,
    tip_mass: float,
    tip_mass_position: float,
    tip_force: float,
    gravity: float,
    n_elements_length: int,
    n_elements_width: int,
    compiled: bool = True,
) -> SceneModel:
    """Build the cantilevered plate with a weight (parameters in SI, see ``PARAMETERS``).

    Raises
    ------
    ValueError -- ``tip_mass_position`` is not at a free-edge node (with ``tip_mass`` > 0)
    """
    masses = ((tip_mass_position, tip_mass),) if tip_mass > 0 else ()
    model, outputs, info = cantilever_plate(
        length=length,
        width=width,
        thickness=thickness,
        E=E,
        nu=nu,
        tip_force=tip_force,
        n_elements_length=n_elements_length,
        n_elements_width=n_elements_width,
        density=density,
        point_masses=masses,
        gravity=gravity,
        compiled=compiled,
    )
    params = dict(
        length=length,
        width=width,
        thickness=thickness,
        E=E,
        nu=nu,
        density=density,
        tip_mass=tip_mass,
        tip_mass_position=tip_mass_position,
        tip_force=tip_force,
        gravity=gravity,
        n_elements_length=n_elements_length,
        n_elements_width=n_elements_width,
    )
    return SceneModel(model, outputs, OUTPUTS, params=params, info=info)
