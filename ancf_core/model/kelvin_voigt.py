"""Strain-rate (Kelvin-Voigt) damping: objective, it does not resist rigid motion.

The dissipation function R = 1/2 eta sum_gauss c |d strain / dt|^2 (c = stiffness x
weight x length) gives the damping force F = -D_v(q) v with D_v = eta sum c J^T J,
J = d strain / dq, and its exact Jacobians -dF/dq = d(D_v v)/dq and -dF/dv = D_v, all
by CasADi AD of the element kernels (:class:`~ancf_core.elements.base.ViscousKernels`).
Rigid translations and rotations leave every strain unchanged, so J v = 0 for them and
a rigidly spinning body keeps its angular velocity; Rayleigh damping alpha M + beta K0
does not (DESIGN.md, Constraints, loads, damping).  One qualification: a cable without
torsion cannot have a smooth objective bending damping that also damps a straight
cable's bending at first order, so Cable3D blends to the vector curvature rate where an
element bends by less than ``strains.STRAIGHT_ANGLE`` (1e-3 rad) and is exactly
objective beyond (:mod:`ancf_core.elements.strains`).

About a stress-free state the tangent stiffness is K0 = sum c J^T J (the strains
vanish), so D_v = eta K0 there: the linearized model has stiffness-proportional damping
(Rayleigh's beta = eta), modal damping ratios zeta_k = eta omega_k / 2 (paper, eq. 4).

This module owns the assembly of those element kernels over a mesh; the strains are the
elements' (``strain_terms``).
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
    compiled : bool -- compile the element kernels to C (cached by content hash, built
        on first use); False uses CasADi's evaluator

    Raises
    ------
    TypeError -- mesh is not a Mesh
    ValueError -- eta is negative or not finite
    NotImplementedError -- the element family does not expose its strains

    Examples
    --------
    >>> from ancf_core.elements.beam2d import Beam2D
    >>> from ancf_core.model.mesh import Segment, line_mesh
    >>> mesh = line_mesh(Beam2D(), [Segment(1.0, 2, {"EA": 1e4, "EI": 1.0}, 1.0)])
    >>> kv = KelvinVoigtDamping(mesh, 0.01, compiled=False)
    >>> q = mesh.reference_coordinates()
    >>> v = np.tile([0.3, -0.1, 0.0, 0.0], mesh.n_nodes)  # a rigid translation
    >>> bool(abs(kv.force(q, v, 0.0)).max() < 1e-12)
    True
    """

    mesh: Mesh
    eta: float
    compiled: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.mesh, Mesh):
            raise TypeError(
                f"KelvinVoigtDamping: mesh must be a Mesh, got {type(self.mesh)}"
            )
        if not (isinstance(self.eta, int | float | np.number) and np.isfinite(self.eta)
                and self.eta >= 0):
            raise ValueError(
                f"KelvinVoigtDamping: eta must be >= 0 [s], got {self.eta!r}"
            )
        # raises NotImplementedError naming the element if it has no strain_terms
        self.mesh.element.viscous_kernels  # noqa: B018
        n = self.mesh.n_coordinates
        object.__setattr__(self, "_pattern",
                           SparsePattern.build(self.mesh.element_dofs, np.arange(n), n))
        object.__setattr__(self, "_params", np.ascontiguousarray(self.mesh.params.T))

    def _mapped(self, which: str) -> ca.Function:
        """Return the element kernel ``which`` (compiled once per element type) mapped
        over the mesh's elements, as the elastic kernels in the Assembler."""
        cache = self.__dict__.setdefault("_maps", {})
        if which not in cache:
            fn = getattr(self.mesh.element.viscous_kernels, which)
            if self.compiled:
                fn = compile_function(fn)
            cache[which] = fn.map(self.mesh.n_elements, "serial")
        return cache[which]

    def _assemble(self, Ae: ca.DM) -> sp.csc_matrix:
        """Scatter element matrices laid out (n_dof, n_dof n_el) into (n, n)."""
        n_dof = self.mesh.element_dofs.shape[1]
        Ae = np.asarray(Ae)
        return self._pattern.assemble(Ae.reshape(n_dof, -1, n_dof).transpose(1, 0, 2))

    def _element_states(self, q, v) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        n = self.mesh.n_coordinates
        q = np.asarray(q, dtype=float)
        v = np.asarray(v, dtype=float)
        if q.shape != (n,) or v.shape != (n,):
            raise ValueError(
                f"KelvinVoigtDamping: q and v must have shape ({n},), "
                f"got {q.shape} and {v.shape}"
            )
        dofs = self.mesh.element_dofs
        return q[dofs].T, v[dofs].T

    def matrix(self, q: NDArray[np.float64]) -> sp.csc_matrix:
        """Return D_v(q) = eta sum c J^T J on all mesh coordinates [N s m-1, ...]."""
        E, _ = self._element_states(q, np.zeros_like(np.asarray(q, dtype=float)))
        return self.eta * self._assemble(self._mapped("matrix")(E, self._params))

    def force(self, q, v, t) -> NDArray[np.float64]:
        """Return the damping force F = -D_v(q) v on all mesh coordinates [N, N m]."""
        E, V = self._element_states(q, v)
        Fe = np.asarray(self._mapped("force")(E, V, self._params))
        dofs = self.mesh.element_dofs
        return self.eta * np.bincount(dofs.ravel(), weights=Fe.T.ravel(),
                                      minlength=self.mesh.n_coordinates)

    def jacobians(self, q, v, t) -> tuple[sp.csc_matrix, sp.csc_matrix]:
        """Return (-dF/dq, -dF/dv) = (d(D_v v)/dq, D_v), both exact (CasADi AD).

        -dF/dq holds the second derivatives of the strains times the strain rates,
        O(eta |v|): small near rest, but needed for a consistent Newton tangent at large
        velocities (tests/ancf_core/test_kelvin_voigt.py compares with central
        differences).
        """
        E, V = self._element_states(q, v)
        Kq, D = self._mapped("jacobians")(E, V, self._params)
        return self.eta * self._assemble(Kq), self.eta * self._assemble(D)

    def symbolic(self, q: ca.MX, v: ca.MX, t: ca.MX) -> ca.MX:
        """Return F(q, v) as an MX expression (the element force kernel mapped)."""
        dofs = self.mesh.element_dofs
        n_el, n_dof = dofs.shape
        E = ca.reshape(q[dofs.ravel().tolist()], n_dof, n_el)
        Ve = ca.reshape(v[dofs.ravel().tolist()], n_dof, n_el)
        fe = self.mesh.element.viscous_kernels.force
        Fe = fe.map(n_el, "serial")(E, Ve, ca.DM(self._params))
        rows = dofs.ravel()
        A = to_dm(sp.csc_matrix((np.ones(rows.size), (rows, np.arange(rows.size))),
                                shape=(self.mesh.n_coordinates, rows.size)))
        return self.eta * ca.mtimes(A, ca.vec(Fe))
