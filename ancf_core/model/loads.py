"""Constant external loads: nodal forces, gravity, point masses.

Everything here is a constant generalized force vector or a constant mass contribution
(ANCF keeps the mass matrix and generalized gravity constant, paper section 2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ancf_core.model.mesh import Mesh


@dataclass(frozen=True)
class NodalForce:
    """A constant force [N] (or moment-like slope load) on one node's coordinates.

    Parameters
    ----------
    node : int
    values : sequence -- one value per position component (``dofs`` default) [N]
    dofs : tuple of int, optional -- local coordinate indices (default: the positions)
    """

    node: int
    values: tuple[float, ...]
    dofs: tuple[int, ...] | None = None

    def __post_init__(self) -> None:
        if not np.all(np.isfinite(self.values)):
            raise ValueError(f"NodalForce at node {self.node}: non-finite values {self.values}")


@dataclass(frozen=True)
class PointMass:
    """A point mass [kg] rigidly attached at a node's position."""

    node: int
    mass: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.mass) and self.mass >= 0):
            raise ValueError(f"PointMass at node {self.node}: mass must be >= 0, got {self.mass!r}")


def nodal_force_vector(mesh: Mesh, forces: list[NodalForce]) -> NDArray[np.float64]:
    """Return the global generalized force vector of constant nodal forces [N]."""
    F = np.zeros(mesh.n_coordinates)
    pos = mesh.element.position_dofs()
    for f in forces:
        local = pos if f.dofs is None else np.asarray(f.dofs)
        if len(local) != len(f.values):
            raise ValueError(f"NodalForce at node {f.node}: {len(f.values)} values for {len(local)} dofs")
        F[mesh.node_dofs(f.node)[local]] += np.asarray(f.values, dtype=float)
    return F


def assemble_mass(mesh: Mesh, point_masses: list[PointMass]) -> sp.csc_matrix:
    """Return the constant global mass matrix (elements plus point masses)."""
    el = mesh.element
    n_dof = el.n_dof
    dofs = mesh.element_dofs
    blocks = np.array(
        [el.mass_matrix(mesh.params[i], mesh.density[i]) for i in range(mesh.n_elements)]
    )
    rows = np.repeat(dofs, n_dof, axis=1).ravel()
    cols = np.tile(dofs, (1, n_dof)).ravel()
    M = sp.coo_matrix((blocks.ravel(), (rows, cols)), shape=(mesh.n_coordinates,) * 2)
    M = M.tocsc()
    if point_masses:
        d = np.zeros(mesh.n_coordinates)
        for pm in point_masses:
            d[mesh.node_dofs(pm.node)[el.position_dofs()]] += pm.mass
        M = M + sp.diags(d, format="csc")
    return M.tocsc()


def gravity_vector(
    mesh: Mesh, g: NDArray[np.float64], point_masses: list[PointMass]
) -> NDArray[np.float64]:
    """Return the constant generalized gravity force of elements and point masses [N]."""
    el = mesh.element
    g = np.asarray(g, dtype=float)
    if g.shape != (el.dim,):
        raise ValueError(f"gravity must have {el.dim} components, got shape {g.shape}")
    Fg = np.zeros(mesh.n_coordinates)
    dofs = mesh.element_dofs
    for i in range(mesh.n_elements):
        Fg[dofs[i]] += el.gravity_force(mesh.params[i], mesh.density[i], g)
    for pm in point_masses:
        Fg[mesh.node_dofs(pm.node)[el.position_dofs()]] += pm.mass * g
    return Fg
