"""The flexible pendulum of Berzeri and Shabana (2000): a very soft pinned 2D beam.

L = 1.2 m, A = 0.0018 m^2, I = 1.215e-8 m^4, rho = 5540 kg/m^3, E = 0.7e6 Pa; pinned at
the origin, initially along +x at rest, gravity along -y.  Outputs ``tip_x``, ``tip_y``
(m); dynamic outputs the pin reaction ``pin_force_x``, ``pin_force_y`` (N).

Reference: Berzeri, Shabana, J. Sound Vib. 235 (2000) 539-565.
"""

from __future__ import annotations

import numpy as np

from ancf_core.elements.beam2d import Beam2D
from ancf_core.model.constraints import NodeConstraint
from ancf_core.model.mesh import Segment, line_mesh
from ancf_core.model.model import Model
from ancf_core.scenes.spec import Output, Parameter, SceneModel

PARAMETERS = (
    Parameter("length", 1.2, "m", "pendulum length", bound="positive"),
    Parameter("E", 0.7e6, "Pa", "Young's modulus", bound="positive"),
    Parameter("area", 0.0018, "m2", "cross-section area", bound="positive"),
    Parameter("inertia", 1.215e-8, "m4", "second moment of area", bound="positive"),
    Parameter("density", 5540.0, "kg m-3", "mass density", bound="positive"),
    Parameter("n_elements", 8, "1", "number of elements", kind="int", bound="positive"),
    Parameter("gravity", 9.81, "m s-2", "gravitational acceleration (along -y)",
              bound="nonnegative"),
    Parameter("curvature", "gerstmayr", "", "bending strain measure", kind="str",
              choices=("gerstmayr", "exact")),
    Parameter("t_end", 1.0, "s", "simulate: default simulated time", bound="positive"),
)

OUTPUTS = (
    Output("tip_x", "m", "tip position x"),
    Output("tip_y", "m", "tip position y"),
)
DYNAMIC_OUTPUTS = (
    Output("pin_force_x", "N", "force of the pin on the beam, x"),
    Output("pin_force_y", "N", "force of the pin on the beam, y"),
)


def pendulum(
    *,
    length: float,
    E: float,
    area: float,
    inertia: float,
    density: float,
    n_elements: int,
    gravity: float,
    curvature: str = "gerstmayr",
    t_end: float = 1.0,
    compiled: bool = True,
) -> SceneModel:
    """Build the pinned flexible pendulum released from the horizontal."""
    # Full 5-point axial rule: the pinned end leaves the first slope free, where the
    # reduced rule would have a zero-energy mode (see Beam2D).
    element = Beam2D(curvature=curvature)
    mesh = line_mesh(element, [Segment(length, n_elements,
                                       {"EA": E * area, "EI": E * inertia},
                                       density * area)])
    model = Model(mesh, [NodeConstraint(0, "pinned")], gravity=(0.0, -gravity),
                  compiled=compiled)
    tip = mesh.node_dofs(n_elements)

    def outputs(q_full: np.ndarray) -> dict[str, float]:
        return {"tip_x": float(q_full[tip[0]]), "tip_y": float(q_full[tip[1]])}

    def dynamic_outputs(q, v, a, t) -> dict[str, float]:
        R = model.constraint_forces(q, v, a, t)  # fixed coordinates: (x0, y0) of node 0
        return {"pin_force_x": float(R[0]), "pin_force_y": float(R[1])}

    return SceneModel(
        model, outputs, OUTPUTS,
        params=dict(length=length, E=E, area=area, inertia=inertia, density=density,
                    n_elements=n_elements, gravity=gravity, curvature=curvature),
        info={"n_dof": model.n_dof, "element": element.name},
        dynamic_outputs=dynamic_outputs, dynamic_output_table=DYNAMIC_OUTPUTS,
        t_end=t_end, dt=1e-3, integrator="compiled_alpha",
    )
