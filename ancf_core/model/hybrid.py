"""The hybrid modal + ANCF beam: a stiff segment in modal coordinates, a flexible one in ANCF.

The paper's stepped cantilever (section 2): "the deformation of the stiffer part was
represented with modal coordinates, and the deformation of the thinner part was modeled
with ANCF".  Here, in the plane:

* the stiff segment (length L1, bending stiffness EI1, mass per length mu1) is clamped to
  a base that translates by a prescribed b(t); in the base frame its deflection is
  w(p, t) = sum_k eta_k(t) phi_k(p) with the first ``n_modes`` clamped-free
  Euler-Bernoulli modes phi_k (axially rigid, linear in eta: small deformation);
* the flexible segment is an ANCF mesh of planar beams starting at the joint p = L1; its
  first node is tied to the stiff segment's end by continuity of position and slope
  direction: r_x = L1 + b_x, r_y = b_y + w(L1), r'_y = w'(L1), while |r'| stays free (the
  axial coordinate r'_x), so the tie does not stretch the first ANCF element by the
  second-order term w'^2 / 2.

Every tie is linear, so the ANCF coordinates are an affine map of the free coordinates,
q_mesh = T z + T_b b(t) + c with z = (eta, free ANCF coordinates): the mass matrix stays
constant (M = M_modal + T^T M_mesh T, with the stiff segment's coupling to the base
acceleration s_k = mu1 int phi_k dp), and the elastic force is K_eta eta + T^T Q_mesh.

"Full" coordinates of this model (what ``expand`` returns, what ``node_positions`` and
``stiffness`` take) are x = (b, eta, q_mesh).  The class implements the MechanicalSystem
protocol (docs/CONTRACTS.md) and the static/modal interface of
:class:`~ancf_core.model.model.Model`.  Not covered: a rotating base (the modes are
expressed in a translating frame) and out-of-plane motion.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.linalg as la
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy import optimize

from ancf_core.model.loads import NodalForce
from ancf_core.model.mesh import Mesh
from ancf_core.model.model import Model, RayleighDamping

#: Gauss points for the modal integrals (smooth integrands, at most 6 modes: exact to
#: round-off well before 64 points).
_N_QUAD = 64


def clamped_free_roots(n: int) -> NDArray[np.float64]:
    """Return the first n roots beta_k L of 1 + cos(x) cosh(x) = 0.

    Written as cos(x) + 1 / cosh(x) = 0, which is bounded, the k-th root lies in
    ((k - 1/2) pi - 1, (k - 1/2) pi + 1).
    """
    f = lambda x: np.cos(x) + 1.0 / np.cosh(x)  # noqa: E731
    return np.array(
        [
            optimize.brentq(
                f, (k - 0.5) * np.pi - 1.0, (k - 0.5) * np.pi + 1.0, xtol=1e-15
            )
            for k in range(1, n + 1)
        ]
    )


@dataclass(frozen=True)
class ModalSegment:
    """A uniform clamped Euler-Bernoulli segment described by a few modal coordinates.

    Parameters
    ----------
    length : float -- L1 [m], > 0
    EI : float -- bending stiffness [N m2], > 0
    density : float -- mass per length mu1 [kg m-1], > 0
    n_modes : int -- number of clamped-free modes, 1..8
    static_modes : bool -- add the two static deflection shapes under a force and a
        moment at the free end (residual-flexibility augmentation, as in MacNeal's and
        Rubin's component mode synthesis).  Clamped-free modes have zero moment and shear
        at the free end, so they represent a segment loaded there by the rest of the
        structure slowly (frequency error ~n^-3); with the two static shapes the joint
        flexibility is exact.  The basis is then Ritz-orthogonalized.

    References
    ----------
    Clamped-free modes: phi = cosh(bx) - cos(bx) - sigma (sinh(bx) - sin(bx)),
    sigma = (cosh(bL) + cos(bL)) / (sinh(bL) + sin(bL)), 1 + cos(bL) cosh(bL) = 0
    (e.g. Blevins, Formulas for Natural Frequency and Mode Shape, table 8-1).
    Rubin, AIAA J. 13 (1975) 995-1006 (residual flexibility of free-interface modes).
    """

    length: float
    EI: float
    density: float
    n_modes: int
    static_modes: bool = False

    def __post_init__(self) -> None:
        for name in ("length", "EI", "density"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"ModalSegment: {name} must be positive, got {v!r}")
        n = self.n_modes
        if (
            isinstance(n, bool)
            or not isinstance(n, int | np.integer)
            or not 1 <= n <= 8
        ):
            raise ValueError(
                f"ModalSegment: n_modes must be an integer in 1..8, got {n!r}"
            )

    @property
    def n_coordinates(self) -> int:
        """Number of modal coordinates (modes plus static shapes)."""
        return self.n_modes + (2 if self.static_modes else 0)

    def clamped_free_shapes(
        self, p: NDArray[np.float64], derivative: int = 0
    ) -> NDArray[np.float64]:
        """Return d^j phi_k / dp^j of the clamped-free modes, shape (len(p), n_modes).

        The growing and decaying exponentials are kept apart so that no cosh - sinh
        cancellation occurs (1 - sigma is formed without subtraction of large terms).
        """
        p = np.atleast_1d(np.asarray(p, dtype=float))
        bl = clamped_free_roots(self.n_modes)
        b = bl / self.length
        one_minus_sigma = (np.sin(bl) - np.cos(bl) - np.exp(-bl)) / (
            np.sinh(bl) + np.sin(bl)
        )
        sigma = 1.0 - one_minus_sigma
        x = np.outer(p, b)
        ep, em = np.exp(x), np.exp(-x)  # e^(bx) <= e^(bL) ~ 1e11 for k <= 8
        sgn = (-1) ** derivative
        hyper = 0.5 * (ep * one_minus_sigma + sgn * em * (1 + sigma))
        # derivatives of -cos(bx) + sigma sin(bx)
        trig = [
            -np.cos(x) + sigma * np.sin(x),
            np.sin(x) + sigma * np.cos(x),
            np.cos(x) - sigma * np.sin(x),
            -np.sin(x) - sigma * np.cos(x),
            -np.cos(x) + sigma * np.sin(x),
        ][derivative]
        return b**derivative * (hyper + trig)

    def _raw_shapes(
        self, p: NDArray[np.float64], derivative: int
    ) -> NDArray[np.float64]:
        phi = self.clamped_free_shapes(p, derivative)
        if not self.static_modes:
            return phi
        x = np.atleast_1d(np.asarray(p, dtype=float)) / self.length
        L = self.length
        # tip-force shape (3x^2 - x^3) / 2 and tip-moment shape x^2, unit at the tip
        force = [
            (3 * x**2 - x**3) / 2,
            (3 * x - 1.5 * x**2) / L,
            (3 - 3 * x) / L**2,
            -3 / L**3 + 0 * x,
        ][derivative]
        moment = [x**2, 2 * x / L, 2 / L**2 + 0 * x, 0 * x][derivative]
        return np.column_stack([phi, force, moment])

    @functools.cached_property
    def _ritz(self) -> NDArray[np.float64]:
        """Ritz transformation V: shapes = raw shapes @ V, with V^T M V = mu L I."""
        Mr, Kr, _ = self._gram(np.eye(self.n_coordinates))
        lam, V = la.eigh(Kr, Mr)
        return V * np.sqrt(self.density * self.length)

    def shapes(
        self, p: NDArray[np.float64], derivative: int = 0
    ) -> NDArray[np.float64]:
        """Return d^j phi_k / dp^j at positions p [m], shape (len(p), n_coordinates).

        Without static shapes these are the clamped-free modes (int phi^2 dp = L); with
        them, the Ritz vectors of the augmented basis, mass-normalized the same way.
        """
        if derivative not in (0, 1, 2, 3):
            raise ValueError(
                f"ModalSegment.shapes: derivative must be 0..3, got {derivative!r}"
            )
        raw = self._raw_shapes(p, derivative)
        return raw if not self.static_modes else raw @ self._ritz

    def _gram(self, V: NDArray[np.float64]):
        x, w = np.polynomial.legendre.leggauss(_N_QUAD)
        p = 0.5 * self.length * (x + 1.0)
        w = 0.5 * self.length * w
        phi = self._raw_shapes(p, 0) @ V
        d2 = self._raw_shapes(p, 2) @ V
        M = self.density * (phi.T * w) @ phi
        K = self.EI * (d2.T * w) @ d2
        s = self.density * w @ phi
        return M, K, s

    def matrices(
        self,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Return (M, K, s): modal mass mu int phi phi^T, stiffness EI int phi'' phi''^T
        and base coupling mu int phi dp, by Gauss quadrature."""
        V = self._ritz if self.static_modes else np.eye(self.n_modes)
        return self._gram(V)


def _base_function(
    base_motion: Callable[[object], Sequence[object]] | None,
) -> ca.Function:
    """Return 'base': t -> (d, v, a), the prescribed base translation and its
    derivatives by AD [m, m s-1, m s-2] (zero without base_motion)."""
    t = ca.SX.sym("t")
    d = ca.SX.zeros(2) if base_motion is None else ca.vertcat(*base_motion(t))
    if d.numel() != 2:
        raise ValueError(f"HybridBeam: base_motion must give 2 values, got {d.numel()}")
    v = ca.jacobian(d, t)
    return ca.Function("base", [t], [d, v, ca.jacobian(v, t)], ["t"], ["d", "v", "a"])


class HybridBeam:
    """Planar stepped beam: modal stiff segment at a moving base, ANCF flexible segment.

    Parameters
    ----------
    modal : ModalSegment -- the stiff segment from the base (origin - (L1, 0)) to the joint
    mesh : Mesh -- planar ANCF line mesh along +x whose node 0 is the joint
    forces : sequence of NodalForce -- constant loads on the mesh nodes [N]
    gravity : (2,) -- gravitational acceleration [m s-2]
    base_motion : callable t -> (b_x, b_y), optional -- prescribed base translation [m],
        written with CasADi-compatible operations (velocity and acceleration by AD)
    damping : RayleighDamping, optional -- D = alpha M + beta K0 on (z, b)
    compiled : bool -- compile the ANCF kernels to C
    cache_dir : path, optional

    Examples
    --------
    >>> from ancf_core.elements.beam2d import Beam2D
    >>> from ancf_core.model.mesh import Segment, line_mesh
    >>> mesh = line_mesh(Beam2D(), [Segment(1.0, 2, {"EA": 1e6, "EI": 1.0}, 1.0)],
    ...                  origin=(0.5, 0.0))
    >>> hb = HybridBeam(ModalSegment(0.5, 10.0, 2.0, 3), mesh, compiled=False)
    >>> hb.n_dof
    12
    """

    def __init__(
        self,
        modal: ModalSegment,
        mesh: Mesh,
        forces: Sequence[NodalForce] = (),
        gravity: Sequence[float] | None = None,
        base_motion: Callable[[object], Sequence[object]] | None = None,
        damping: RayleighDamping | None = None,
        compiled: bool = True,
        cache_dir=None,
    ) -> None:
        if not isinstance(modal, ModalSegment):
            raise TypeError(
                f"HybridBeam: modal must be a ModalSegment, got {type(modal)}"
            )
        if (
            not isinstance(mesh, Mesh)
            or mesh.element.dim != 2
            or mesh.element.n_node_dof != 4
        ):
            raise ValueError("HybridBeam: mesh must be a planar (r, r') line mesh")
        joint = mesh.nodes[0]
        if not np.allclose(joint[2:], [1.0, 0.0], rtol=0, atol=1e-12):
            raise ValueError(f"HybridBeam: mesh must start along +x, slope {joint[2:]}")
        self.modal = modal
        self.mesh = mesh
        self.inner = Model(
            mesh, forces=forces, gravity=gravity, compiled=compiled, cache_dir=cache_dir
        )
        self.assembler = self.inner.assembler
        self.gravity = self.inner.gravity
        self.base_origin = joint[:2] - np.array([modal.length, 0.0])
        self._tie_joint(modal, mesh)
        self._couple_masses(modal)
        self.base_fn = _base_function(base_motion)
        self.has_motion = base_motion is not None
        self.z_ref = np.concatenate(
            [np.zeros(self.n_modes), mesh.reference_coordinates()[self.mesh_free]]
        )
        self.q_ref = self.expand(self.z_ref, 0.0)
        self.damping = damping
        self.D = None
        if damping is not None and (damping.alpha > 0 or damping.beta > 0):
            K0m = self.inner.tangent_full(self.inner.q_ref)
            self.D = (
                damping.alpha * self.M + damping.beta * self.stiffness(self.q_ref)
            ).tocsc()
            self.D_zb = (
                damping.alpha * self.M_zb + damping.beta * self.T.T @ K0m @ self.Tb
            ).tocsc()

    def _tie_joint(self, modal: ModalSegment, mesh: Mesh) -> None:
        """Set T, T_b, c: mesh coordinates = T z + T_b b + c, z = (eta, free mesh).

        The joint node's r_x, r_y and r'_y follow the modal segment's tip (its
        position phi(L1) eta on the base b and its slope phi'(L1) eta); r'_x stays free.
        """
        joint = mesh.nodes[0]
        m = self.n_modes = modal.n_coordinates
        n_mesh = mesh.n_coordinates
        tied = np.array([0, 1, 3])  # r_x, r_y, r'_y of the joint node
        mesh_free = np.setdiff1d(np.arange(n_mesh), tied)
        self.mesh_free = mesh_free
        self.n_dof = m + mesh_free.size
        phi_j = modal.shapes(np.array([modal.length]))[0]
        dphi_j = modal.shapes(np.array([modal.length]), 1)[0]
        rows = [*mesh_free, *([1] * m), *([3] * m)]
        cols = [*(m + np.arange(mesh_free.size)), *range(m), *range(m)]
        vals = [*np.ones(mesh_free.size), *phi_j, *dphi_j]
        self.T = sp.csc_matrix((vals, (rows, cols)), shape=(n_mesh, self.n_dof))
        self.Tb = sp.csc_matrix(([1.0, 1.0], ([0, 1], [0, 1])), shape=(n_mesh, 2))
        self.c = np.zeros(n_mesh)  # joint reference position; r'_y is 0 at rest
        self.c[:2] = joint[:2]

    def _couple_masses(self, modal: ModalSegment) -> None:
        """Set the modal stiffness, the mass coupled in (z, b), the constant force."""
        m = self.n_modes
        M_eta, K_eta, s = modal.matrices()
        self.K_eta = K_eta
        Mm = self.inner.M_full
        T, Tb = self.T, self.Tb
        pad = sp.block_diag(
            [sp.csc_matrix(M_eta), sp.csc_matrix((self.mesh_free.size,) * 2)]
        )
        self.M = (pad + T.T @ Mm @ T).tocsc()
        E = np.zeros((self.n_dof, 2))
        E[:m, 1] = s
        self.M_zb = (sp.csc_matrix(E) + T.T @ Mm @ Tb).tocsc()
        self.M_bb = (
            modal.density * modal.length * sp.identity(2) + Tb.T @ Mm @ Tb
        ).tocsc()
        Fz = T.T @ self.inner.F_const
        Fz[:m] += s * self.gravity[1]
        self.F_const = Fz

    # ------------------------------------------------------------ coordinates
    @property
    def element(self):
        """The ANCF segment's element family."""
        return self.mesh.element

    def base(self, t: float) -> tuple[NDArray[np.float64], ...]:
        """Return the base translation, velocity and acceleration at t."""
        return tuple(np.asarray(x, dtype=float).ravel() for x in self.base_fn(t))

    def mesh_coordinates(self, z: NDArray[np.float64], b: NDArray[np.float64]):
        """Return the ANCF mesh coordinates T z + T_b b + c."""
        return self.T @ z + self.Tb @ b + self.c

    def expand(self, z: NDArray[np.float64], t: float = 0.0) -> NDArray[np.float64]:
        """Return the full coordinates x = (b, eta, q_mesh) at time t."""
        z = np.asarray(z, dtype=float)
        if z.shape != (self.n_dof,):
            raise ValueError(
                f"expand: q must have shape ({self.n_dof},), got {z.shape}"
            )
        b = self.base(t)[0]
        return np.concatenate([b, z[: self.n_modes], self.mesh_coordinates(z, b)])

    def expand_displacement(self, dz: NDArray[np.float64]) -> NDArray[np.float64]:
        """Return the full-coordinate displacement of a free-coordinate one (mode shapes)."""
        dz = np.asarray(dz, dtype=float)
        return np.concatenate([np.zeros(2), dz[: self.n_modes], self.T @ dz])

    def _split(self, x: NDArray[np.float64]):
        m = self.n_modes
        return x[:2], x[2 : 2 + m], x[2 + m :]

    def _z(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        _, eta, qm = self._split(x)
        return np.concatenate([eta, qm[self.mesh_free]])

    def node_positions(
        self, x: NDArray[np.float64], n_stiff: int = 4
    ) -> NDArray[np.float64]:
        """Return positions [m] of n_stiff points on the stiff segment, then the mesh nodes."""
        b, eta, qm = self._split(np.asarray(x, dtype=float))
        p = self.modal.length * np.arange(n_stiff) / n_stiff
        stiff = self.base_origin + b + np.column_stack([p, self.modal.shapes(p) @ eta])
        return np.vstack([stiff, qm.reshape(-1, 4)[:, :2]])

    # ----------------------------------------------------------------- forces
    def elastic_force(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Return dU/dz at full coordinates x."""
        _, eta, qm = self._split(x)
        Q = self.T.T @ self.inner.elastic_force(qm)
        Q[: self.n_modes] += self.K_eta @ eta
        return Q

    def stiffness(self, x: NDArray[np.float64]) -> sp.csc_matrix:
        """Return d^2U/dz^2 at full coordinates x."""
        qm = self._split(x)[2]
        K = self.T.T @ self.inner.tangent_full(qm) @ self.T
        pad = sp.block_diag(
            [sp.csc_matrix(self.K_eta), sp.csc_matrix((self.n_dof - self.n_modes,) * 2)]
        )
        return (K + pad).tocsc()

    def strain_energy(self, x: NDArray[np.float64]) -> float:
        """Return the strain energy [J]."""
        _, eta, qm = self._split(x)
        return 0.5 * float(eta @ self.K_eta @ eta) + self.inner.strain_energy(qm)

    # ------------------------------------------------ MechanicalSystem protocol
    def mass_matrix(self) -> sp.csc_matrix:
        """Return the constant mass matrix of the free coordinates."""
        return self.M

    def force(self, q, v, t) -> NDArray[np.float64]:
        """Return f(q, v, t) with M a = f."""
        x = self.expand(q, t)
        _, bv, ba = self.base(t)
        f = self.F_const - self.elastic_force(x)
        if self.has_motion:
            f = f - self.M_zb @ ba
        if self.D is not None:
            f = f - self.D @ v - self.D_zb @ bv
        return f

    def force_jacobians(self, q, v, t) -> tuple[sp.csc_matrix, sp.csc_matrix]:
        """Return (K, C) = (-df/dq, -df/dv)."""
        K = self.stiffness(self.expand(q, t))
        C = self.D if self.D is not None else sp.csc_matrix((self.n_dof, self.n_dof))
        return K, C

    def initial_state(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Return the undeformed configuration at rest."""
        return self.z_ref.copy(), np.zeros(self.n_dof)

    def parameter_vector(self) -> NDArray[np.float64]:
        """Return the ANCF element parameters, column-major."""
        return self.inner.parameter_vector()

    def force_function(self) -> ca.Function:
        """Return f as a CasADi Function 'f'(q, v, t, p)."""
        n = self.n_dof
        q, v, t = ca.MX.sym("q", n), ca.MX.sym("v", n), ca.MX.sym("t")
        P0 = self.inner.params
        p = ca.MX.sym("p", P0.size)
        d, bv, ba = self.base_fn(t)
        qm = ca.mtimes(ca.DM(self.T), q) + ca.mtimes(ca.DM(self.Tb), d) + ca.DM(self.c)
        Qm = self.assembler.symbolic_force(qm, ca.reshape(p, P0.shape[0], P0.shape[1]))
        m = self.n_modes
        Qeta = ca.vertcat(ca.mtimes(ca.DM(self.K_eta), q[:m]), ca.DM.zeros(n - m))
        f = ca.DM(self.F_const) - ca.mtimes(ca.DM(self.T.T), Qm) - Qeta
        if self.has_motion:
            f = f - ca.mtimes(ca.DM(self.M_zb), ba)
        if self.D is not None:
            f = f - ca.mtimes(ca.DM(self.D), v) - ca.mtimes(ca.DM(self.D_zb), bv)
        return ca.Function("f", [q, v, t, p], [f], ["q", "v", "t", "p"], ["f"])

    def energies(self, q, v, t) -> dict[str, float]:
        """Return kinetic, strain and potential (constant loads, fixed base) energy [J]."""
        x = self.expand(q, t)
        _, bv, _ = self.base(t)
        v = np.asarray(v, dtype=float)
        kinetic = (
            0.5 * float(v @ (self.M @ v))
            + float(v @ (self.M_zb @ bv))
            + 0.5 * float(bv @ (self.M_bb @ bv))
        )
        return {
            "kinetic": kinetic,
            "strain": self.strain_energy(x),
            "potential": -float(self.F_const @ (np.asarray(q) - self.z_ref)),
        }

    # ------------------------------------------------------------------ static
    def static_residual(self, q, load_factor: float = 1.0) -> NDArray[np.float64]:
        """Return dU/dz - lambda F at t = 0."""
        return self.elastic_force(self.expand(q, 0.0)) - load_factor * self.F_const

    def static_tangent(self, q, load_factor: float = 1.0) -> sp.csc_matrix:
        """Return d(static_residual)/dq."""
        return self.stiffness(self.expand(q, 0.0))
