"""The cantilevered plate strip under an end shear force (Sze, Liu and Lo 2004, sec. 3.1).

A flat rectangular Kirchhoff ANCF plate in the x-y plane, clamped along x = 0, loaded along
the free edge x = L by a uniform line force of total ``tip_force`` along -z (consistent
nodal loads).  Outputs, means over the free edge: ``tip_u`` (displacement toward the
clamp) and ``tip_w`` (deflection along -z).  With nu = 0 the strip bends as a beam of
EI = E b h^3 / 12, so k = P L^2 / EI; the benchmark's P = 4 is k = 4.

This module also holds the cantilevered-plate builder shared with the ``plate`` scene.
"""

from __future__ import annotations

import numpy as np

from ancf_core.model.constraints import NodeConstraint
from ancf_core.model.loads import NodalForce, PointMass
from ancf_core.model.model import Model
from ancf_core.model.plate_mesh import (
    PlateProperties,
    edge_dofs,
    edge_nodes,
    edge_weights,
    rectangular_mesh,
)
from ancf_core.scenes.spec import Output, Parameter, SceneModel

PARAMETERS = (
    Parameter("length", 10.0, "m", "strip length (clamped at x = 0)", bound="positive"),
    Parameter("width", 1.0, "m", "strip width", bound="positive"),
    Parameter("thickness", 0.1, "m", "plate thickness", bound="positive"),
    Parameter("E", 1.2e6, "Pa", "Young's modulus", bound="positive"),
    Parameter("nu", 0.0, "1", "Poisson's ratio, in [0, 0.5)", bound="nonnegative"),
    Parameter("tip_force", 0.0, "N", "total shear force on the free edge, along -z"),
    Parameter(
        "n_elements_length",
        8,
        "1",
        "elements along the length",
        kind="int",
        bound="positive",
    ),
    Parameter(
        "n_elements_width",
        1,
        "1",
        "elements across the width",
        kind="int",
        bound="positive",
    ),
)

OUTPUTS = (
    Output("tip_u", "m", "free-edge mean displacement toward the clamp"),
    Output("tip_w", "m", "free-edge mean deflection along -z"),
)


def cantilever_plate(
    *,
    length: float,
    width: float,
    thickness: float,
    E: float,
    nu: float,
    tip_force: float,
    n_elements_length: int,
    n_elements_width: int,
    density: float = 0.0,
    point_masses: tuple[tuple[float, float], ...] = (),
    gravity: float = 0.0,
    compiled: bool = True,
) -> tuple[Model, callable, dict]:
    """Build a plate clamped along x = 0 with an edge load on x = L.

    Parameters
    ----------
    point_masses : tuple of (y [m], mass [kg]) -- masses at free-edge nodes at y
    gravity : float -- along -z [m s-2]

    Returns
    -------
    (model, outputs, info)

    Raises
    ------
    ValueError -- bad property; a point mass position that is not a free-edge node
    """
    props = PlateProperties(E, nu, thickness, density)
    mesh = rectangular_mesh(length, width, n_elements_length, n_elements_width, props)
    clamp = [NodeConstraint(int(n), "clamped") for n in edge_nodes(mesh, "x0")]
    tip_nodes = edge_nodes(mesh, "x1")
    w = edge_weights(mesh, "x1")
    pos, along = edge_dofs("x1")
    forces = []
    for k, node in enumerate(tip_nodes):
        line = -tip_force / width  # line load along z [N m-1]
        forces.append(
            NodalForce(
                int(node),
                (w[k, 0] * line, w[k, 1] * line),
                dofs=(int(pos[2]), int(along[2])),
            )
        )
    masses = []
    ys = mesh.nodes[tip_nodes, 1]
    for y, mass in point_masses:
        hit = np.nonzero(np.isclose(ys, y, rtol=0, atol=1e-9 * width))[0]
        if hit.size != 1:
            raise ValueError(
                f"tip_mass_position={y!r} m is not a free-edge node (nodes at y = "
                f"{', '.join(f'{v:.6g}' for v in ys)} m)"
            )
        masses.append(PointMass(int(tip_nodes[hit[0]]), mass))
    model = Model(
        mesh,
        constraints=clamp,
        forces=forces,
        point_masses=masses,
        gravity=(0.0, 0.0, -gravity),
        compiled=compiled,
    )
    k_node = mesh.element.n_node_dof

    def outputs(q_full: np.ndarray) -> dict[str, float]:
        q = q_full.reshape(-1, k_node)[tip_nodes]
        mean = (w[:, :1] * q[:, pos] + w[:, 1:] * q[:, along]).sum(axis=0) / width
        return {"tip_u": float(length - mean[0]), "tip_w": float(-mean[2])}

    info = {
        "n_dof": model.n_dof,
        "element": mesh.element.name,
        "n_elements": mesh.n_elements,
    }
    return model, outputs, info


def plate_strip(
    *,
    length: float,
    width: float,
    thickness: float,
    E: float,
    nu: float,
    tip_force: float,
    n_elements_length: int,
    n_elements_width: int,
    density: float = 0.0,
    compiled: bool = True,
) -> SceneModel:
    """Build the cantilevered plate strip (parameters in SI, see ``PARAMETERS``).

    ``density`` [kg m-3] is not in the parameter table: the benchmark is static (0);
    the strip's FMU (fmu.scene_io) gives it a mass to integrate in time.

    Examples
    --------
    >>> sm = plate_strip(length=10.0, width=1.0, thickness=0.1, E=1.2e6, nu=0.0,
    ...                  tip_force=0.0, n_elements_length=2, n_elements_width=1,
    ...                  compiled=False)
    >>> sm.model.n_dof
    48
    """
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
        compiled=compiled,
    )
    params = dict(
        length=length,
        width=width,
        thickness=thickness,
        E=E,
        nu=nu,
        tip_force=tip_force,
        n_elements_length=n_elements_length,
        n_elements_width=n_elements_width,
    )
    return SceneModel(model, outputs, OUTPUTS, params=params, info=info)
