"""The assembled model: M q'' + D q' + Q(q) = F(t) on the free coordinates.

This module alone composes mesh, assembly, constraints, loads and damping.  It implements
the :class:`~ancf_core.solvers.protocol.MechanicalSystem` protocol (docs/CONTRACTS.md):

    M a = f(q, v, t) = B^T [F - Q(q_full) - D v_full - M_full a_p(t) - F_extra] ,

with q the free coordinates, q_full = expand(q, t) the mesh coordinates with the fixed
ones at their reference values plus the prescribed motion, and B the selection of the free
coordinates.  Static problems use Q(q_full) = lambda F with load factor lambda.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import casadi as ca
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ancf_core.model.assembly import (
    TANGENT_KERNEL_MAX_INSTRUCTIONS,
    Assembler,
    to_dm,
)
from ancf_core.model.constraints import Elimination, NodeConstraint
from ancf_core.model.loads import (
    NodalForce,
    PointMass,
    assemble_mass,
    gravity_vector,
    nodal_force_vector,
)
from ancf_core.model.mesh import Mesh


class AbstractForce(Protocol):
    """A generalized force on the mesh coordinates beyond elastic forces and loads.

    Used for forces that depend on the state (centrifugal forces of a rotating frame,
    strain-rate damping, drives).  ``force`` is the applied force (it enters f with +).
    """

    def force(
        self, q: NDArray[np.float64], v: NDArray[np.float64], t: float
    ) -> NDArray[np.float64]: ...

    def jacobians(
        self, q: NDArray[np.float64], v: NDArray[np.float64], t: float
    ) -> tuple[sp.spmatrix, sp.spmatrix]:
        """Return (-dF/dq, -dF/dv) as sparse (n_full, n_full) matrices."""
        ...

    def symbolic(self, q: ca.MX, v: ca.MX, t: ca.MX) -> ca.MX: ...


@dataclass(frozen=True)
class RayleighDamping:
    """D = alpha M + beta K0 with K0 the tangent stiffness at the reference state.

    Parameters
    ----------
    alpha : float -- mass-proportional coefficient [s-1]
    beta : float -- stiffness-proportional coefficient [s]

    References
    ----------
    Yoo, Dmitrochenko, Park, Moon, eq. 3-4.
    """

    alpha: float = 0.0
    beta: float = 0.0

    def __post_init__(self) -> None:
        # alpha may be negative: eq. 4 gives alpha < 0 when zeta2 / zeta1 > omega2 / omega1
        # (measured damping that grows faster than linearly with frequency).
        for name in ("alpha", "beta"):
            v = getattr(self, name)
            if not np.isfinite(v):
                raise ValueError(f"RayleighDamping: {name} must be finite, got {v!r}")
        if self.beta < 0:
            raise ValueError(f"RayleighDamping: beta must be >= 0, got {self.beta!r}")


class Model:
    """An ANCF model on one mesh, with constraints, loads, point masses and damping.

    Parameters
    ----------
    mesh : Mesh
    constraints : sequence of NodeConstraint
    forces : sequence of NodalForce -- constant nodal loads [N]
    point_masses : sequence of PointMass
    gravity : (dim,) array, optional -- gravitational acceleration [m s-2]
    damping : RayleighDamping, optional
    extra_forces : sequence of AbstractForce
    compiled : bool -- compile kernels to C (cached); False uses CasADi's evaluator
    cache_dir : path, optional
    """

    def __init__(
        self,
        mesh: Mesh,
        constraints: Sequence[NodeConstraint] = (),
        forces: Sequence[NodalForce] = (),
        point_masses: Sequence[PointMass] = (),
        gravity: Sequence[float] | None = None,
        damping: RayleighDamping | None = None,
        extra_forces: Sequence[AbstractForce] = (),
        compiled: bool = True,
        cache_dir=None,
    ) -> None:
        if not isinstance(mesh, Mesh):
            raise TypeError(f"Model: mesh must be a Mesh, got {type(mesh)}")
        self.mesh = mesh
        dim = mesh.element.dim
        self.gravity = np.zeros(dim) if gravity is None else np.asarray(gravity, float)
        if self.gravity.shape != (dim,) or not np.all(np.isfinite(self.gravity)):
            raise ValueError(f"Model: gravity must be {dim} finite numbers, got {gravity!r}")
        self.point_masses = list(point_masses)
        self.extra_forces = list(extra_forces)
        self.q_ref = mesh.reference_coordinates()
        self.elim = Elimination.build(mesh, list(constraints), self.q_ref)
        self.assembler = Assembler(mesh, compiled=compiled, cache_dir=cache_dir)
        self.params = np.ascontiguousarray(mesh.params.T)  # (n_params, n_el)
        self.M_full = assemble_mass(mesh, self.point_masses)
        self.F_nodal = nodal_force_vector(mesh, list(forces))
        self.F_gravity = gravity_vector(mesh, self.gravity, self.point_masses)
        self.F_const = self.F_nodal + self.F_gravity
        free, fixed = self.elim.free, self.elim.fixed
        self.M = self.M_full[free][:, free].tocsc()
        self.M_fp = self.M_full[free][:, fixed].tocsc()
        self._pattern = self.assembler.pattern(self.elim.free_index, free.size)
        self._full_pattern = None
        self.D_full = None
        self.set_damping(damping)

    def set_damping(self, damping: RayleighDamping | None) -> None:
        """Set Rayleigh damping D = alpha M + beta K0 (K0: tangent at the reference)."""
        if damping is not None and not isinstance(damping, RayleighDamping):
            raise TypeError(f"damping must be a RayleighDamping, got {type(damping)}")
        self.damping = damping
        self.D_full = None
        free, fixed = self.elim.free, self.elim.fixed
        if damping is not None and (damping.alpha != 0 or damping.beta > 0):
            K0 = self.tangent_full(self.q_ref)
            self.D_full = (damping.alpha * self.M_full + damping.beta * K0).tocsc()
            self.D = self.D_full[free][:, free].tocsc()
            self.D_fp = self.D_full[free][:, fixed].tocsc()

    # ------------------------------------------------------------------ sizes
    @property
    def n_dof(self) -> int:
        """Number of free coordinates."""
        return int(self.elim.free.size)

    @property
    def element(self):
        """The mesh's element family."""
        return self.mesh.element

    # ------------------------------------------------------------ coordinates
    def expand(self, q: NDArray[np.float64], t: float = 0.0) -> NDArray[np.float64]:
        """Return the full mesh coordinates for free coordinates q at time t."""
        q = np.asarray(q, dtype=float)
        if q.shape != (self.n_dof,):
            raise ValueError(f"expand: q must have shape ({self.n_dof},), got {q.shape}")
        full = np.empty(self.elim.n)
        full[self.elim.free] = q
        full[self.elim.fixed] = self.elim.prescribed(t)[0]
        return full

    def expand_displacement(self, dq: NDArray[np.float64]) -> NDArray[np.float64]:
        """Return the full-coordinate displacement of free-coordinate displacement dq.

        Held coordinates do not move (a mode shape, a Newton correction).
        """
        full = np.zeros(self.elim.n)
        full[self.elim.free] = np.asarray(dq, dtype=float)
        return full

    def expand_velocity(self, v: NDArray[np.float64], t: float = 0.0) -> NDArray[np.float64]:
        """Return the full coordinate velocities for free velocities v at time t."""
        full = np.empty(self.elim.n)
        full[self.elim.free] = v
        full[self.elim.fixed] = self.elim.prescribed(t)[1]
        return full

    def node_positions(self, q_full: NDArray[np.float64]) -> NDArray[np.float64]:
        """Return (n_nodes, dim) nodal positions from full coordinates [m]."""
        k = self.element.n_node_dof
        return q_full.reshape(-1, k)[:, self.element.position_dofs()]

    # ----------------------------------------------------------------- forces
    def elastic_force(self, q_full: NDArray[np.float64]) -> NDArray[np.float64]:
        """Return Q(q_full) = dU/dq on all mesh coordinates."""
        return self.assembler.force(q_full, self.params)

    def tangent_full(self, q_full: NDArray[np.float64]) -> sp.csc_matrix:
        """Return dQ/dq on all mesh coordinates (sparse, symmetric)."""
        if self._full_pattern is None:  # built once: the scatter plan does not change
            n = self.mesh.n_coordinates
            self._full_pattern = self.assembler.pattern(np.arange(n), n)
        return self._full_pattern.assemble(
            self.assembler.element_tangents(q_full, self.params))

    def stiffness(self, q_full: NDArray[np.float64]) -> sp.csc_matrix:
        """Return the tangent stiffness dQ/dq restricted to the free coordinates."""
        return self._pattern.assemble(self.assembler.element_tangents(q_full, self.params))

    def strain_energy(self, q_full: NDArray[np.float64]) -> float:
        """Return the strain energy U [J]."""
        return self.assembler.energy(q_full, self.params)

    # ------------------------------------------------ MechanicalSystem protocol
    def mass_matrix(self) -> sp.csc_matrix:
        """Return the constant mass matrix of the free coordinates."""
        return self.M

    def force(
        self, q: NDArray[np.float64], v: NDArray[np.float64], t: float
    ) -> NDArray[np.float64]:
        """Return f(q, v, t) with M a = f (see module docstring)."""
        qf = self.expand(q, t)
        free = self.elim.free
        F = self.F_const - self.elastic_force(qf)
        vf = None
        if self.extra_forces or self.D_full is not None:
            vf = self.expand_velocity(v, t)
        for ef in self.extra_forces:
            F = F + ef.force(qf, vf, t)
        f = F[free]
        if self.D_full is not None:
            f = f - self.D_full[free] @ vf
        if self.elim.has_motion:
            f = f - self.M_fp @ self.elim.prescribed(t)[2]
        return f

    def force_jacobians(
        self, q: NDArray[np.float64], v: NDArray[np.float64], t: float
    ) -> tuple[sp.csc_matrix, sp.csc_matrix]:
        """Return (K, C) = (-df/dq, -df/dv) on the free coordinates."""
        qf = self.expand(q, t)
        K = self.stiffness(qf)
        C = self.D if self.D_full is not None else sp.csc_matrix((self.n_dof, self.n_dof))
        if self.extra_forces:
            free = self.elim.free
            vf = self.expand_velocity(v, t)
            for ef in self.extra_forces:
                Kx, Cx = ef.jacobians(qf, vf, t)
                K = K + sp.csc_matrix(Kx)[free][:, free]
                C = C + sp.csc_matrix(Cx)[free][:, free]
        return K.tocsc(), C.tocsc()

    def initial_state(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Return the reference configuration at rest (free coordinates)."""
        return self.q_ref[self.elim.free].copy(), np.zeros(self.n_dof)

    def parameter_vector(self) -> NDArray[np.float64]:
        """Return the element parameters, column-major (n_params * n_el,)."""
        return self.params.ravel(order="F").copy()

    def force_function(self, full: bool = False) -> ca.Function:
        """Return f as a CasADi Function 'f'(q, v, t, p) (MX graph, SX kernels mapped).

        ``full=True``: the applied force on all mesh coordinates instead, F (n,) before
        the selection of the free rows (the support reaction on the held rows is
        R = M_full a_full - F there, a_full the free accelerations with zeros on the
        held rows: F already holds -M_full a_p(t) of a prescribed motion; as
        ``constraint_forces``).
        """
        n, nf = self.elim.n, self.n_dof
        free, fixed = self.elim.free, self.elim.fixed
        q = ca.MX.sym("q", nf)
        v = ca.MX.sym("v", nf)
        t = ca.MX.sym("t")
        p = ca.MX.sym("p", self.params.size)
        d, vd, ad = self.elim.prescribed_fn(t)
        Bp = to_dm(sp.csc_matrix((np.ones(fixed.size), (fixed, np.arange(fixed.size))),
                                 shape=(n, fixed.size)))
        qp = ca.DM(self.elim.fixed_reference) + d if fixed.size else ca.DM.zeros(0)
        qf = self._merge(q, qp)
        vf = self._merge(v, vd)
        P = ca.reshape(p, self.params.shape[0], self.params.shape[1])
        F = ca.DM(self.F_const) - self.assembler.symbolic_force(qf, P)
        for ef in self.extra_forces:
            F = F + ef.symbolic(qf, vf, t)
        if self.D_full is not None:
            F = F - ca.mtimes(to_dm(self.D_full), vf)
        if self.elim.has_motion:
            F = F - ca.mtimes(to_dm(self.M_full), ca.mtimes(Bp, ad))
        f = F if full else F[free.tolist()]
        return ca.Function("f", [q, v, t, p], [f], ["q", "v", "t", "p"], ["f"])

    def _merge(self, x_free: ca.MX, x_fixed: ca.MX | ca.DM) -> ca.MX:
        """Return the full coordinate vector from its free and fixed parts (MX).

        An index gather, not a product with selection matrices: the generated code's
        sparse products cost a sizeable part of a residual evaluation (measured with
        perf on the engine: 16 % of its time before, 8 % after removing two of three).
        """
        free, fixed = self.elim.free, self.elim.fixed
        if fixed.size == 0:
            return x_free[np.argsort(free).tolist()]
        order = np.concatenate([free, fixed])
        return ca.vertcat(x_free, x_fixed)[np.argsort(order).tolist()]

    def tangent_function(self, element_tangent: str = "auto") -> ca.Function:
        """Return (K, C) = (-df/dq, -df/dv) as a CasADi Function 'tangent'(q, v, t, p).

        The elastic part is assembled symbolically from the element tangents by a
        constant scatter of their entries onto the free coordinates, so a generated
        Newton iteration does not differentiate the whole force graph (measured on the
        helicoseir: 51 ms for AD of the force graph against 2.4 ms for the element
        tangents).  ``element_tangent`` chooses how: "kernel" maps the element's SX
        tangent kernel (fastest to run); "forward" takes one forward derivative of the
        element force kernel per DOF (``Assembler.symbolic_tangents``; much less C:
        Beam3D's SX kernel alone is ~130k lines, its generated rotating_strip step
        compiles in 9.5 s instead of 236 s but runs 1.7x slower, measured); "auto"
        (default) uses the kernel unless it is an SX function of more than
        ``TANGENT_KERNEL_MAX_INSTRUCTIONS`` instructions (Beam3D).  Extra forces
        (rotating frame, strain-rate damping) are differentiated by AD of their own,
        smaller graphs; Rayleigh damping enters C as the constant D.  Numerically
        equal to central differences of ``force`` (tests/ancf_core/test_tangent_function.py).
        """
        n, nf = self.elim.n, self.n_dof
        free, fixed = self.elim.free, self.elim.fixed
        q = ca.MX.sym("q", nf)
        v = ca.MX.sym("v", nf)
        t = ca.MX.sym("t")
        p = ca.MX.sym("p", self.params.size)
        P = ca.reshape(p, self.params.shape[0], self.params.shape[1])
        d, vd, _ = self.elim.prescribed_fn(t)
        qp = ca.DM(self.elim.fixed_reference) + d if fixed.size else ca.DM.zeros(0)
        qf = self._merge(q, qp)
        vf = self._merge(v, vd)
        dofs = self.mesh.element_dofs
        n_el, n_dof = dofs.shape
        kernel = self.mesh.element.kernels.tangent
        if element_tangent not in ("auto", "kernel", "forward"):
            raise ValueError(
                f"element_tangent={element_tangent!r}; allowed: 'auto', 'kernel', "
                "'forward'"
            )
        if element_tangent == "auto":
            large = (
                kernel.is_a("SXFunction")
                and kernel.n_instructions() > TANGENT_KERNEL_MAX_INSTRUCTIONS
            )
            element_tangent = "forward" if large else "kernel"
        if element_tangent == "forward":
            Ke = self.assembler.symbolic_tangents(qf, P)
        else:
            E = ca.reshape(qf[dofs.ravel().tolist()], n_dof, n_el)
            Ke = kernel.map(n_el, "serial")(E, P)
        # entry k of vec(Ke) (n_dof x n_dof*n_el, blocks side by side, column-major) is
        # row i = k % n_dof, column j = (k // n_dof) % n_dof of element e = k // n_dof^2
        k = np.arange(n_dof * n_dof * n_el)
        i, j, e = k % n_dof, (k // n_dof) % n_dof, k // (n_dof * n_dof)
        local = np.full(n, -1)
        local[free] = np.arange(nf)
        r, c = local[dofs[e, i]], local[dofs[e, j]]
        keep = (r >= 0) & (c >= 0)
        key = c[keep].astype(np.int64) * nf + r[keep]  # CSC (column-major) order
        uniq, slot = np.unique(key, return_inverse=True)
        S = to_dm(sp.csc_matrix((np.ones(slot.size), (slot, k[keep])),
                                shape=(uniq.size, k.size)))
        pattern = ca.Sparsity.triplet(nf, nf, (uniq % nf).tolist(), (uniq // nf).tolist())
        K = ca.MX(pattern, ca.mtimes(S, ca.vec(Ke)))
        C = ca.MX(nf, nf)
        if self.D_full is not None:
            C = C + ca.DM(to_dm(self.D))
        if self.extra_forces:
            Fx = 0
            for ef in self.extra_forces:
                Fx = Fx + ef.symbolic(qf, vf, t)
            fx = Fx[free.tolist()]
            K = K - ca.jacobian(fx, q)
            C = C - ca.jacobian(fx, v)
        return ca.Function("tangent", [q, v, t, p], [K, C], ["q", "v", "t", "p"],
                           ["K", "C"])

    def angular_momentum(
        self, q_full: NDArray[np.float64], v_full: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Return the angular momentum about the origin, int mu r x r' dp [kg m2 s-1].

        With M = M_s (x) I (the mass matrix couples only equal Cartesian components),
        L_k = eps_kab q_a^T M_s v_b, q_a the nodal-vector coordinates of component a
        (2D: L_z only).
        """
        comp = np.tile(self.element.vector_components(), self.mesh.n_nodes)
        idx = [np.flatnonzero(comp == c) for c in range(self.element.dim)]
        # scalar mass matrix of the shape functions: M_full couples equal components only
        Ms = self.M_full[idx[0]][:, idx[0]]

        def cross_ab(a: int, b: int) -> float:
            return float(q_full[idx[a]] @ (Ms @ v_full[idx[b]]))

        if self.element.dim == 2:
            return np.array([cross_ab(0, 1) - cross_ab(1, 0)])
        return np.array([cross_ab(1, 2) - cross_ab(2, 1), cross_ab(2, 0) - cross_ab(0, 2),
                         cross_ab(0, 1) - cross_ab(1, 0)])

    def energies(
        self, q: NDArray[np.float64], v: NDArray[np.float64], t: float
    ) -> dict[str, float]:
        """Return kinetic, strain and potential (gravity and constant loads) energy [J]."""
        qf = self.expand(q, t)
        vf = self.expand_velocity(v, t)
        return {
            "kinetic": 0.5 * float(vf @ (self.M_full @ vf)),
            "strain": self.strain_energy(qf),
            "potential": -float(self.F_const @ (qf - self.q_ref)),
        }

    def constraint_forces(
        self,
        q: NDArray[np.float64],
        v: NDArray[np.float64],
        a: NDArray[np.float64],
        t: float,
    ) -> NDArray[np.float64]:
        """Return the generalized forces the supports exert on the held coordinates.

        From the full equations M a + D v + Q(q) = F + F_extra on the fixed rows, the
        support force is R = M a + D v + Q - F - F_extra there (e.g. the pin reaction
        of a pendulum, the drive torque of a shaft) [N, N m].
        """
        qf = self.expand(q, t)
        vf = self.expand_velocity(v, t)
        af = np.empty(self.elim.n)
        af[self.elim.free] = a
        af[self.elim.fixed] = self.elim.prescribed(t)[2]
        R = self.M_full @ af + self.elastic_force(qf) - self.F_const
        if self.D_full is not None:
            R = R + self.D_full @ vf
        for ef in self.extra_forces:
            R = R - ef.force(qf, vf, t)
        return R[self.elim.fixed]

    # ------------------------------------------------------------------ static
    def static_residual(
        self, q: NDArray[np.float64], load_factor: float = 1.0
    ) -> NDArray[np.float64]:
        """Return Q(q_full) - lambda F on the free coordinates (t = 0, no velocity)."""
        qf = self.expand(q, 0.0)
        R = self.elastic_force(qf) - load_factor * self.F_const
        for ef in self.extra_forces:
            R = R - load_factor * ef.force(qf, np.zeros_like(qf), 0.0)
        return R[self.elim.free]

    def static_tangent(self, q: NDArray[np.float64], load_factor: float = 1.0) -> sp.csc_matrix:
        """Return d(static_residual)/dq."""
        qf = self.expand(q, 0.0)
        K = self.stiffness(qf)
        if self.extra_forces:
            free = self.elim.free
            z = np.zeros_like(qf)
            for ef in self.extra_forces:
                K = K + load_factor * sp.csc_matrix(ef.jacobians(qf, z, 0.0)[0])[free][:, free]
        return K.tocsc()
