"""The spatial cantilever: the planar cantilever built from 3D cables or thin beams.

Clamp at the origin, beam along +x.  The loads (tip force, distributed load, gravity) act
in the load plane spanned by x and the direction f = -(cos a) y - (sin a) z, a =
``load_angle``; for a = 0 the scene is the planar ``cantilever`` in the x-y plane.  ``EI``
is the bending stiffness for deflection along y (the planar cantilever's), ``EI_out`` for
deflection along z (thin beam only: the cable is round, it uses ``EI`` for both).  The thin
beam's reference directors are d1 = x, d2 = y, d3 = z, so its EI3 = ``EI``, EI2 =
``EI_out``.

Outputs, as the planar cantilever's, measured in the load plane: ``tip_u`` (tip
displacement toward the clamp), ``tip_w`` (deflection along f), ``tip_angle`` (tip slope
angle toward f), and ``tip_v`` (deflection normal to the load plane, along (0, sin a,
-cos a)).
"""

from __future__ import annotations

import numpy as np

from ancf_core.elements.beam3d import Beam3D
from ancf_core.elements.cable3d import Cable3D
from ancf_core.model.constraints import NodeConstraint
from ancf_core.model.loads import NodalForce
from ancf_core.model.mesh import Mesh, Segment, line_mesh
from ancf_core.model.model import Model
from ancf_core.scenes.cantilever import AXIAL_GAUSS
from ancf_core.scenes.spec import Output, Parameter, SceneModel

PARAMETERS = (
    Parameter(
        "element",
        "cable",
        "",
        "3D element family",
        kind="str",
        choices=("cable", "beam3d"),
    ),
    # The planar cantilever's parameters (ancf_core.scenes.cantilever), same names.
    Parameter("length", 1.0, "m", "beam length", bound="positive"),
    Parameter(
        "EI", 1.0, "N m2", "bending stiffness for deflection along y", bound="positive"
    ),
    Parameter("EA", 1e7, "N", "axial stiffness", bound="positive"),
    Parameter("mu", 1.0, "kg m-1", "mass per length", bound="positive"),
    Parameter("n_elements", 8, "1", "number of elements", kind="int", bound="positive"),
    Parameter("tip_force", 0.0, "N", "tip force along the load direction"),
    Parameter(
        "distributed_load", 0.0, "N m-1", "uniform load per length, load direction"
    ),
    Parameter("gravity", 0.0, "m s-2", "gravitational acceleration, load direction"),
    Parameter(
        "curvature",
        "gerstmayr",
        "",
        "bending strain measure (beam3d: gerstmayr)",
        kind="str",
        choices=("gerstmayr", "exact"),
    ),
    Parameter(
        "axial",
        "norm",
        "",
        "axial strain measure (beam3d: norm)",
        kind="str",
        choices=("norm", "green"),
    ),
    Parameter(
        "axial_quadrature",
        "reduced",
        "",
        "axial-energy Gauss rule: reduced = 2 "
        "points (no membrane locking; the clamp removes its zero-energy mode), "
        "full = 5",
        kind="str",
        choices=("reduced", "full"),
    ),
    Parameter(
        "EI_out",
        1.0,
        "N m2",
        "bending stiffness for deflection along z (beam3d)",
        bound="positive",
    ),
    Parameter("GJ", 1.0, "N m2", "torsional stiffness (beam3d)", bound="positive"),
    Parameter(
        "rhoIp",
        1e-4,
        "kg m",
        "polar mass moment of inertia per length (beam3d)",
        bound="positive",
    ),
    Parameter(
        "load_angle", 0.0, "rad", "angle of the load direction from -y toward -z"
    ),
)

OUTPUTS = (
    Output("tip_u", "m", "tip displacement toward the clamp"),
    Output("tip_w", "m", "tip deflection along the load direction"),
    Output("tip_angle", "rad", "tip slope angle toward the load direction"),
    Output("tip_v", "m", "tip deflection normal to the load plane"),
)


def cantilever3d(
    *,
    element: str,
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
    EI_out: float = 1.0,
    GJ: float = 1.0,
    rhoIp: float = 1e-4,
    load_angle: float = 0.0,
    compiled: bool = True,
) -> SceneModel:
    """Build the clamped spatial cantilever (parameters in SI, see ``PARAMETERS``).

    Raises
    ------
    ValueError -- unknown element; ``element="beam3d"`` with other than the
        ``"gerstmayr"`` curvature and ``"norm"`` axial strain (its only measures)

    Examples
    --------
    >>> sm = cantilever3d(element="cable", length=1.0, EI=1.0, EA=1e7, mu=1.0,
    ...                   n_elements=2, tip_force=0.0, distributed_load=0.0,
    ...                   gravity=0.0, compiled=False)
    >>> sm.model.n_dof
    12
    """
    el, props = _element(
        element,
        curvature,
        axial,
        axial_quadrature,
        EA=EA,
        EI=EI,
        EI_out=EI_out,
        GJ=GJ,
        rhoIp=rhoIp,
    )
    mesh = line_mesh(el, [Segment(length, n_elements, props, mu)])
    f_dir = np.array([0.0, -np.cos(load_angle), -np.sin(load_angle)])
    n_dir = np.array([0.0, np.sin(load_angle), -np.cos(load_angle)])
    forces = [NodalForce(n_elements, tuple(tip_force * f_dir))]
    if distributed_load != 0.0:
        forces += _distributed_load(mesh, distributed_load * f_dir)
    model = Model(
        mesh,
        constraints=[NodeConstraint(0, "clamped")],
        forces=forces,
        gravity=tuple(gravity * f_dir),
        compiled=compiled,
    )
    tip = mesh.node_dofs(n_elements)

    def outputs(q_full: np.ndarray) -> dict[str, float]:
        r = q_full[tip[:3]]
        d = q_full[tip[3:6]]
        return {
            "tip_u": float(length - r[0]),
            "tip_w": float(r @ f_dir),
            "tip_angle": float(np.arctan2(d @ f_dir, d[0])),
            "tip_v": float(r @ n_dir),
        }

    return SceneModel(
        model,
        outputs,
        OUTPUTS,
        params=dict(
            element=element,
            length=length,
            EI=EI,
            EA=EA,
            mu=mu,
            n_elements=n_elements,
            tip_force=tip_force,
            distributed_load=distributed_load,
            gravity=gravity,
            curvature=curvature,
            axial=axial,
            axial_quadrature=axial_quadrature,
            EI_out=EI_out,
            GJ=GJ,
            rhoIp=rhoIp,
            load_angle=load_angle,
        ),
        info={"n_dof": model.n_dof, "element": el.name},
    )


def _element(
    element: str,
    curvature: str,
    axial: str,
    axial_quadrature: str,
    **stiffness: float,
) -> tuple[Cable3D | Beam3D, dict[str, float]]:
    """Return the element and its segment properties (EA, EI, EI_out, GJ, rhoIp SI).

    Raises ValueError on an unknown element or quadrature, or a strain measure
    ``beam3d`` does not have.
    """
    if axial_quadrature not in AXIAL_GAUSS:
        raise ValueError(
            f"cantilever3d: axial_quadrature must be 'reduced' or 'full', "
            f"got {axial_quadrature!r}"
        )
    n_ax = AXIAL_GAUSS[axial_quadrature]
    EA, EI = stiffness["EA"], stiffness["EI"]
    if element == "cable":
        el = Cable3D(axial=axial, curvature=curvature, n_gauss_axial=n_ax)
        return el, {"EA": EA, "EI": EI}
    if element == "beam3d":
        if curvature != "gerstmayr" or axial != "norm":
            raise ValueError(
                f"cantilever3d: element='beam3d' supports curvature='gerstmayr' and "
                f"axial='norm' only, got curvature={curvature!r}, axial={axial!r}"
            )
        el = Beam3D(n_gauss_axial=n_ax)
        return el, {
            "EA": EA,
            "EI2": stiffness["EI_out"],
            "EI3": EI,
            "GJ": stiffness["GJ"],
            "rhoIp": stiffness["rhoIp"],
        }
    raise ValueError(
        f"cantilever3d: element must be 'cable' or 'beam3d', got {element!r}"
    )


def _distributed_load(mesh: Mesh, w: np.ndarray) -> list[NodalForce]:
    """Return the consistent nodal loads int S^T w dp of a uniform load w [N m-1]."""
    el = mesh.element
    pos_slope = np.concatenate([el.position_dofs(), el.slope_dofs()])
    forces = []
    for i in range(mesh.n_elements):
        Fe = el.gravity_force(mesh.params[i], 1.0, w)
        for k, node in enumerate(mesh.connectivity[i]):
            Fn = Fe[k * el.n_node_dof : (k + 1) * el.n_node_dof][pos_slope]
            forces.append(NodalForce(int(node), tuple(Fn), dofs=tuple(pos_slope)))
    return forces
