"""The planar cantilever: a clamped 2D ANCF beam under tip force, distributed load, gravity.

Clamp at the origin, beam along +x, loads downward (-y).  Outputs: ``tip_u`` (horizontal
displacement of the tip toward the clamp, m), ``tip_w`` (vertical deflection, downward
positive, m), ``tip_angle`` (slope angle at the tip, downward positive, rad).
"""

from __future__ import annotations

import numpy as np

from ancf_core.elements.beam2d import Beam2D
from ancf_core.model.constraints import NodeConstraint
from ancf_core.model.loads import NodalForce
from ancf_core.model.mesh import Segment, line_mesh
from ancf_core.model.model import Model
from ancf_core.scenes.spec import Output, Parameter, SceneModel

PARAMETERS = (
    Parameter("length", 1.0, "m", "beam length", bound="positive"),
    Parameter("EI", 1.0, "N m2", "bending stiffness", bound="positive"),
    Parameter("EA", 1e7, "N", "axial stiffness", bound="positive"),
    Parameter("mu", 1.0, "kg m-1", "mass per length", bound="positive"),
    Parameter("n_elements", 8, "1", "number of elements", kind="int", bound="positive"),
    Parameter("tip_force", 0.0, "N", "vertical tip force, downward positive"),
    Parameter("distributed_load", 0.0, "N m-1", "uniform load per length, downward"),
    Parameter("gravity", 0.0, "m s-2", "gravitational acceleration, downward"),
    Parameter("curvature", "gerstmayr", "", "bending strain measure", kind="str",
              choices=("gerstmayr", "exact")),
    Parameter("axial", "norm", "", "axial strain measure", kind="str",
              choices=("norm", "green")),
    Parameter("axial_quadrature", "reduced", "", "axial-energy Gauss rule: reduced = 2 "
              "points, free of membrane locking (safe with the clamped end); full = 5 "
              "points, converged quadrature as Exudyn's ANCFCable2D", kind="str",
              choices=("reduced", "full")),
    Parameter("initial_mode", 0, "1", "simulate: start from this clamped-free mode shape "
              "(0: from rest in the reference state)", kind="int", bound="nonnegative"),
    Parameter("initial_amplitude", 0.0, "m", "simulate: tip deflection of the initial mode"),
    Parameter("t_end", 1.0, "s", "simulate: default simulated time", bound="positive"),
)

#: Gauss points of the axial energy per ``axial_quadrature`` choice.
AXIAL_GAUSS = {"reduced": 2, "full": 5}

OUTPUTS = (
    Output("tip_u", "m", "horizontal tip displacement toward the clamp"),
    Output("tip_w", "m", "vertical tip deflection, downward positive"),
    Output("tip_angle", "rad", "tip slope angle, downward positive"),
)


def cantilever(
    *,
    length: float,
    EI: float,
    EA: float,
    mu: float,
    n_elements: int,
    tip_force: float,
    distributed_load: float,
    gravity: float,
    curvature: str = "gerstmayr",
    axial: str = "norm",
    axial_quadrature: str = "reduced",
    initial_mode: int = 0,
    initial_amplitude: float = 0.0,
    t_end: float = 1.0,
    compiled: bool = True,
) -> SceneModel:
    """Build the clamped planar cantilever (parameters in SI, see ``PARAMETERS``).

    With ``axial_quadrature="reduced"`` the axial energy is sampled at 2 Gauss points
    (selective reduced integration): with EA L^2 / EI = 1e7 the fully integrated element
    locks in membrane mode and needs twice the elements for the same tip accuracy
    (k = 10: 6.6e-5 relative at 32 elements full, 1e-6 reduced).  The reduced rule has
    one zero-energy axial mode per unsupported slope, which the clamp removes; models
    with free or pinned ends (chains) use the full rule.
    """
    element = Beam2D(axial=axial, curvature=curvature,
                     n_gauss_axial=AXIAL_GAUSS[axial_quadrature])
    mesh = line_mesh(element, [Segment(length, n_elements, {"EA": EA, "EI": EI}, mu)])
    forces = [NodalForce(n_elements, (0.0, -tip_force))]
    if distributed_load != 0.0:
        # A uniform load per length has the consistent nodal loads of gravity on a unit
        # density: F_e = int S^T w dp.
        w = np.array([0.0, -distributed_load])
        for i in range(mesh.n_elements):
            Fe = element.gravity_force(mesh.params[i], 1.0, w)
            for k, node in enumerate(mesh.connectivity[i]):
                forces.append(NodalForce(int(node), tuple(Fe[4 * k: 4 * k + 4]),
                                         dofs=(0, 1, 2, 3)))
    model = Model(
        mesh,
        constraints=[NodeConstraint(0, "clamped")],
        forces=forces,
        gravity=(0.0, -gravity),
        compiled=compiled,
    )
    tip = mesh.node_dofs(n_elements)

    def outputs(q_full: np.ndarray) -> dict[str, float]:
        x, y, dx, dy = q_full[tip]
        return {
            "tip_u": float(length - x),
            "tip_w": float(-y),
            "tip_angle": float(np.arctan2(-dy, dx)),
        }

    initial_state = None
    if initial_mode > 0:
        from ancf_core.solvers.modal import solve_modes

        if initial_mode > model.n_dof:
            raise ValueError(f"initial_mode={initial_mode} exceeds the {model.n_dof} modes")
        phi = solve_modes(model, count=initial_mode).shapes[:, initial_mode - 1]
        full = np.zeros(model.elim.n)
        full[model.elim.free] = phi
        phi = phi * (-initial_amplitude / full[tip[1]])  # tip_w is downward positive
        initial_state = (model.initial_state()[0] + phi, np.zeros(model.n_dof))

    return SceneModel(
        model, outputs, OUTPUTS,
        params=dict(length=length, EI=EI, EA=EA, mu=mu, n_elements=n_elements,
                    tip_force=tip_force, distributed_load=distributed_load,
                    gravity=gravity, curvature=curvature, axial=axial,
                    axial_quadrature=axial_quadrature, initial_mode=initial_mode,
                    initial_amplitude=initial_amplitude),
        info={"n_dof": model.n_dof, "element": element.name},
        t_end=t_end, dt=1e-3, initial_state=initial_state,
    )
