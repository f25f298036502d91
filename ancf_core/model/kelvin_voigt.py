"""Strain-rate (Kelvin-Voigt) damping: objective, it does not resist rigid motion.

The dissipation function R = 1/2 eta sum_gauss c |d strain / dt|^2 (c = stiffness x
weight x length) gives the damping force F = -D_v(q) v with D_v = eta sum c J^T J,
J = d strain / dq.  Rigid translations and rotations leave every strain unchanged, so
J v = 0 for them and a rigidly spinning body keeps its angular velocity; Rayleigh damping
alpha M + beta K0 does not (DESIGN.md, Constraints, loads, damping).

The linearized modal damping ratio of a mode with strain energy dominated by the
elastic stiffness is zeta = eta omega / 2 (the beta of Rayleigh damping, eq. 4).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ancf_core.compile import compile_function
from ancf_core.model.assembly import SparsePattern, to_dm
from ancf_core.model.mesh import Mesh


@dataclass(frozen=True, eq=False)
class KelvinVoigtDamping:
    """Strain-rate damping with retardation time ``eta`` [s] on a mesh (an AbstractForce).

    Parameters
    ----------
    mesh : Mesh -- the element family must implement ``strain_terms``
    eta : float -- retardation time [s], >= 0 (damping stress = eta E d strain/dt)
    compiled : bool
    """

    mesh: Mesh
    eta: float
    compiled: bool = True

    def __post_init__(self) -> None:
        if not (np.isfinite(self.eta) and self.eta >= 0):
            raise ValueError(f"KelvinVoigtDamping: eta must be >= 0 [s], got {self.eta!r}")
        el = self.mesh.element
        n_el = self.mesh.n_elements
        fn = el.viscous_kernel.map(f"Dv_map_{el.cache_tag()}_x{n_el}", "serial", n_el, [], [])
        object.__setattr__(self, "_fn", compile_function(fn) if self.compiled else fn)
        n = self.mesh.n_coordinates
        object.__setattr__(self, "_pattern",
                           SparsePattern.build(self.mesh.element_dofs, np.arange(n), n))
        object.__setattr__(self, "_params", np.ascontiguousarray(self.mesh.params.T))

    def matrix(self, q: NDArray[np.float64]) -> sp.csc_matrix:
        """Return D_v(q) on all mesh coordinates."""
        dofs = self.mesh.element_dofs
        De = np.asarray(self._fn(q[dofs].T, self._params))
        n_dof = dofs.shape[1]
        return self.eta * self._pattern.assemble(De.reshape(n_dof, -1, n_dof).transpose(1, 0, 2))

    def force(self, q, v, t) -> NDArray[np.float64]:
        return -(self.matrix(q) @ v)

    def jacobians(self, q, v, t):
        # -dF/dv = D_v(q); the dependence of D_v on q enters -dF/dq at O(eta |v|), which
        # Newton does not need for convergence (a stated approximation, not a bug).
        D = self.matrix(q)
        return sp.csc_matrix(D.shape), D

    def symbolic(self, q: ca.MX, v: ca.MX, t: ca.MX) -> ca.MX:
        dofs = self.mesh.element_dofs
        n_el, n_dof = dofs.shape
        E = ca.reshape(q[dofs.ravel().tolist()], n_dof, n_el)
        Ve = ca.reshape(v[dofs.ravel().tolist()], n_dof, n_el)
        el = self.mesh.element
        e = ca.SX.sym("e", n_dof)
        ve = ca.SX.sym("ve", n_dof)
        p = ca.SX.sym("p", el.n_params)
        fe = ca.Function("Fv", [e, ve, p], [-ca.mtimes(el.viscous_kernel(e, p), ve)])
        Fe = fe.map(n_el, "serial")(E, Ve, ca.DM(self._params))
        rows = dofs.ravel()
        A = to_dm(sp.csc_matrix((np.ones(rows.size), (rows, np.arange(rows.size))),
                                shape=(self.mesh.n_coordinates, rows.size)))
        return self.eta * ca.mtimes(A, ca.vec(Fe))
