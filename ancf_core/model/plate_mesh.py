"""Structured rectangular meshes of ANCF plate elements, and their edges.

A flat rectangle [0, length] x [0, width] in the x-y plane (offset by ``origin``), divided
into n_length x n_width equal elements; nodes are numbered along x first, row by row in y.
This module builds meshes and edge data (node lists, consistent edge loads and edge
averages); it does not assemble anything.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from ancf_core.elements.hermite import hermite
from ancf_core.elements.plate import KirchhoffPlate
from ancf_core.model.mesh import Mesh

Edge = Literal["x0", "x1", "y0", "y1"]

#: The default element: one immutable instance, so that meshes built with defaults share
#: its generated kernels (building the 48-DOF tangent takes seconds).
DEFAULT_PLATE = KirchhoffPlate()


@dataclass(frozen=True)
class PlateProperties:
    """Material and thickness of a plate.

    Parameters
    ----------
    E : float -- Young's modulus [Pa], > 0
    nu : float -- Poisson's ratio [1], in [0, 0.5)
    thickness : float -- h [m], > 0
    density : float -- mass density [kg m-3], >= 0
    """

    E: float
    nu: float
    thickness: float
    density: float = 0.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.E) and self.E > 0):
            raise ValueError(f"PlateProperties: E must be positive, got {self.E!r}")
        if not (np.isfinite(self.nu) and 0 <= self.nu < 0.5):
            raise ValueError(
                f"PlateProperties: nu must be in [0, 0.5), got {self.nu!r}"
            )
        if not (np.isfinite(self.thickness) and self.thickness > 0):
            raise ValueError(
                f"PlateProperties: thickness must be positive, got {self.thickness!r}"
            )
        if not (np.isfinite(self.density) and self.density >= 0):
            raise ValueError(
                f"PlateProperties: density must be >= 0, got {self.density!r}"
            )


def _count(name: str, n: object) -> int:
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise ValueError(
            f"rectangular_mesh: {name} must be a positive integer, got {n!r}"
        )
    return int(n)


def rectangular_mesh(
    length: float,
    width: float,
    n_length: int,
    n_width: int,
    properties: PlateProperties,
    element: KirchhoffPlate | None = None,
    origin: Sequence[float] = (0.0, 0.0, 0.0),
) -> Mesh:
    """Build a flat structured plate mesh in the x-y plane.

    Parameters
    ----------
    length, width : float -- plate size along x and y [m], > 0
    n_length, n_width : int -- elements along x and y, >= 1
    properties : PlateProperties
    element : KirchhoffPlate, optional -- default ``DEFAULT_PLATE``
    origin : (3,) -- corner of the plate [m]

    Returns
    -------
    Mesh -- density is mass per reference area rho h [kg m-2]

    Examples
    --------
    >>> m = rectangular_mesh(1.0, 0.5, 2, 1, PlateProperties(1e6, 0.3, 0.01, 1e3))
    >>> m.n_nodes, m.n_elements, m.n_coordinates
    (6, 2, 72)
    """
    for name, v in (("length", length), ("width", width)):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"rectangular_mesh: {name} must be positive, got {v!r}")
    nx, ny = _count("n_length", n_length), _count("n_width", n_width)
    if not isinstance(properties, PlateProperties):
        raise TypeError(
            f"rectangular_mesh: properties must be PlateProperties, "
            f"got {type(properties)}"
        )
    el = DEFAULT_PLATE if element is None else element
    o = np.asarray(origin, dtype=float)
    if o.shape != (3,):
        raise ValueError(
            f"rectangular_mesh: origin must have 3 components, got {origin!r}"
        )
    xs = np.linspace(0.0, length, nx + 1)
    ys = np.linspace(0.0, width, ny + 1)
    t1, t2 = np.eye(3)[0], np.eye(3)[1]
    nodes = np.array(
        [el.node_on_plane(o + np.array([x, y, 0.0]), t1, t2) for y in ys for x in xs]
    )
    conn = []
    for j in range(ny):
        for i in range(nx):
            n0 = j * (nx + 1) + i
            conn.append([n0, n0 + 1, n0 + nx + 2, n0 + nx + 1])
    p = properties
    params = np.tile([length / nx, width / ny, p.E, p.nu, p.thickness], (nx * ny, 1))
    density = np.full(nx * ny, p.density * p.thickness)
    return Mesh(el, nodes, np.array(conn), params, density)


def grid_shape(mesh: Mesh) -> tuple[int, int]:
    """Return (n_length, n_width) of a structured mesh made by :func:`rectangular_mesh`."""
    xs = np.unique(np.round(mesh.nodes[:, 0], 12))
    ys = np.unique(np.round(mesh.nodes[:, 1], 12))
    return xs.size - 1, ys.size - 1


def edge_nodes(mesh: Mesh, edge: Edge) -> NDArray[np.int64]:
    """Return the nodes on one edge, ordered along it.

    ``"x0"``, ``"x1"``: the edges x = min, x = max (ordered in y); ``"y0"``, ``"y1"``:
    y = min, y = max (ordered in x).
    """
    nx, ny = grid_shape(mesh)
    grid = np.arange(mesh.n_nodes).reshape(ny + 1, nx + 1)
    table = {"x0": grid[:, 0], "x1": grid[:, -1], "y0": grid[0, :], "y1": grid[-1, :]}
    if edge not in table:
        raise ValueError(
            f"edge_nodes: edge must be one of {', '.join(table)}, got {edge!r}"
        )
    return table[edge].copy()


def edge_weights(mesh: Mesh, edge: Edge) -> NDArray[np.float64]:
    """Return w with int_edge f ds = sum w_k f_k for the edge's Hermite interpolation.

    Shape (n_edge_nodes, 2): the weight of each node's value and of its derivative along
    the edge (r_2 on x-edges, r_1 on y-edges): h_e / 2 and +- h_e^2 / 12 per element
    (integrals of the cubic Hermite functions).  The load of a uniform line force q per
    length is q w; the mean of a field over the edge is w . f / edge length.
    """
    nodes = edge_nodes(mesh, edge)
    axis = 1 if edge in ("x0", "x1") else 0
    s = mesh.nodes[nodes, axis]
    w = np.zeros((nodes.size, 2))
    xs, ws = np.polynomial.legendre.leggauss(2)
    for k in range(nodes.size - 1):
        h = s[k + 1] - s[k]
        hv = [
            sum(
                wi * 0.5 * hermite(0.5 * (xi + 1))[j]
                for xi, wi in zip(xs, ws, strict=True)
            )
            for j in range(4)
        ]
        w[k] += h * np.array([hv[0], h * hv[1]])
        w[k + 1] += h * np.array([hv[2], h * hv[3]])
    return w


def edge_dofs(edge: Edge) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Return local indices of (position, derivative along the edge) within a node."""
    along = np.arange(6, 9) if edge in ("x0", "x1") else np.arange(3, 6)
    return np.arange(3), along
