"""The rotating chain (helicoseir) on ancf_core: parameters, model, problems.

A heavy chain of length L hangs from a point on the vertical axis and turns about it at
angular speed omega.  In the frame rotating with the chain, a quasi-equilibrium is a
static equilibrium under gravity, elastic forces and the centrifugal force; small
motions about it also feel the Coriolis force.  With the ANCF's constant mass matrix M
and the position field r = S(p) q (S = shape functions times the identity), both
inertial forces of the rotating frame are *linear* in the coordinates:

    F_centrifugal = omega^2 M P q,       F_Coriolis = -2 omega M E v,

with P the projection of every nodal vector (position, slope) onto the horizontal plane
and E the matrix of e_z x (.) per nodal vector (e_z the rotation axis).  So the
equilibrium residual R(q, omega) = Q(q) - F_g - omega^2 M P q, its Jacobian and
dR/domega are exact, with no approximation of the inertia.

Coordinates: the 2D model lives in the rotating plane, (x radial, y vertical up); the 3D
model uses (x, y horizontal, z vertical up).  The top is the origin; the chain hangs
along -vertical in the reference configuration.

This module owns the chain's parameters (:class:`ChainParameters`), the chain model
with the rotating-frame forces of ``ancf_core.model.rotating_frame`` and its
outputs of interest (:class:`ChainModel`), the direct equilibrium problem
(:class:`ChainEquilibrium`, a ``ContinuationProblem``), the rotating-frame shooting
problem (:func:`chain_shooting_problem`) and the linear stability analyses (in-plane and
gyroscopic).  It does not run a study (see :mod:`helicoseir_study.study`).

References
----------
Kolodner, Comm. Pure Appl. Math. 8 (1955) 395-408 (the rotating string, omega_n).
Meirovitch, Methods of Analytical Dynamics (1970), ch. 6 (gyroscopic systems,
Kelvin-Tait-Chetaev theorems).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields, replace
from typing import Any, Literal

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from ancf_core.elements.beam2d import Beam2D
from ancf_core.elements.cable3d import Cable3D
from ancf_core.model.constraints import NodeConstraint
from ancf_core.model.mesh import Segment, line_mesh
from ancf_core.model.model import Model
from ancf_core.model.rotating_frame import RotatingFrameForces
from helicoseir_study.shooting import ShootingProblem
from helicoseir_study.theta_flow import ThetaFlow

FloatArray = NDArray[np.float64]
ModelKind = Literal["2d", "3d"]
TopKind = Literal["pinned", "clamped"]

#: Default gravity [m s-2] and the default stiffness ratios: EA / (mu g L) = 1e4 (top
#: strain 1e-4: nearly inextensible) and EI / (mu g L^3) = 1e-4 (nearly flexible; the
#: bending boundary layer sqrt(EI / (mu g L)) = 0.01 L is a fifth of an element of the
#: default 20-element mesh, and shifts omega_3 up by about 3 % from Kolodner's value).
G_DEFAULT = 9.81
EA_RATIO_DEFAULT = 1e4
EI_RATIO_DEFAULT = 1e-4


@dataclass(frozen=True)
class ChainParameters:
    """Physical and discretization parameters of the rotating chain (SI).

    Parameters
    ----------
    length : float -- L [m], > 0
    mu : float -- mass per length [kg m-1], > 0
    EA : float -- axial stiffness [N], > 0 (default 1e4 mu g L: nearly inextensible)
    EI : float -- bending stiffness [N m2], > 0 (default 1e-4 mu g L^3: nearly flexible)
    n_elements : int -- ANCF elements along the chain, >= 1
    gravity : float -- g [m s-2], > 0
    model : {"2d", "3d"} -- planar beam in the rotating plane, or spatial cable
    top : {"pinned", "clamped"} -- the top joint holds the position (pinned) or also
        the tangent along the axis (clamped)

    Examples
    --------
    >>> p = ChainParameters.from_mapping({"n_elements": "8", "top": "clamped"})
    >>> p.n_elements, p.top, round(p.EI, 6)
    (8, 'clamped', 0.000981)
    """

    length: float = 1.0
    mu: float = 1.0
    EA: float = EA_RATIO_DEFAULT * 1.0 * G_DEFAULT * 1.0
    EI: float = EI_RATIO_DEFAULT * 1.0 * G_DEFAULT * 1.0
    n_elements: int = 20
    gravity: float = G_DEFAULT
    model: ModelKind = "2d"
    top: TopKind = "pinned"

    def __post_init__(self) -> None:
        for name in ("length", "mu", "EA", "EI", "gravity"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(
                value, int | float | np.number
            ):
                raise ValueError(
                    f"ChainParameters: {name} must be a number, got {value!r}"
                )
            if not (math.isfinite(value) and value > 0):
                raise ValueError(
                    f"ChainParameters: {name} must be finite and > 0, got {value!r}"
                )
        n = self.n_elements
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise ValueError(
                f"ChainParameters: n_elements must be an integer >= 1, got {n!r}"
            )
        if self.model not in ("2d", "3d"):
            raise ValueError(
                f"ChainParameters: model must be '2d' or '3d', got {self.model!r}"
            )
        if self.top not in ("pinned", "clamped"):
            raise ValueError(
                f"ChainParameters: top must be 'pinned' or 'clamped', got {self.top!r}"
            )

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """Return the parameter names."""
        return tuple(f.name for f in fields(cls))

    @classmethod
    def from_mapping(
        cls, values: Mapping[str, Any], base: ChainParameters | None = None
    ) -> ChainParameters:
        """Return parameters from ``base`` (default: defaults) with ``values`` replaced.

        Values may be strings (from ``--set NAME=VALUE``); they are converted to the
        field's type.  The default EA and EI follow ``mu``, ``gravity`` and ``length``
        when those are given and EA / EI are not.

        Raises
        ------
        ValueError -- an unknown name or a value that does not convert.
        """
        base = cls() if base is None else base
        known = cls.names()
        unknown = [k for k in values if k not in known]
        if unknown:
            raise ValueError(
                f"unknown chain parameter(s) {unknown}; known: {', '.join(known)}"
            )
        converted: dict[str, Any] = {}
        for key, raw in values.items():
            if key in ("model", "top"):
                converted[key] = str(raw)
            elif key == "n_elements":
                try:
                    converted[key] = int(raw)
                except (TypeError, ValueError):
                    raise ValueError(
                        f"chain parameter n_elements must be an integer, got {raw!r}"
                    ) from None
            else:
                try:
                    converted[key] = float(raw)
                except (TypeError, ValueError):
                    raise ValueError(
                        f"chain parameter {key} must be a number, got {raw!r}"
                    ) from None
        merged = {**asdict(base), **converted}
        if base == cls():  # stiffness defaults scale with the chain unless given
            weight = merged["mu"] * merged["gravity"]
            if "EA" not in converted:
                merged["EA"] = EA_RATIO_DEFAULT * weight * 1.0
            if "EI" not in converted:
                merged["EI"] = EI_RATIO_DEFAULT * weight * merged["length"] ** 2
        return cls(**merged)

    @property
    def omega_scale(self) -> float:
        """sqrt(g / L) [rad s-1], the natural unit of omega."""
        return math.sqrt(self.gravity / self.length)

    def with_model(self, model: ModelKind) -> ChainParameters:
        """Return a copy with another ``model``."""
        return replace(self, model=model)


def kolodner_omegas(params: ChainParameters, count: int) -> FloatArray:
    """Return Kolodner's omega_n = (j0_n / 2) sqrt(g / L), n = 1..count [rad s-1].

    References
    ----------
    Kolodner (1955); the j0_n are the zeros of the Bessel function J0.
    """
    from scipy.special import jn_zeros

    return 0.5 * jn_zeros(0, count) * params.omega_scale


def _canonical(A: sp.spmatrix) -> sp.csc_matrix:
    """Return A as CSC with sorted, unique indices and no stored zeros."""
    A = sp.csc_matrix(A, copy=True)
    A.sum_duplicates()
    A.eliminate_zeros()
    A.sort_indices()
    return A


class ChainModel:
    """The ANCF chain with its rotating-frame forces, as functions of omega.

    Parameters
    ----------
    params : ChainParameters
    planar : bool -- 3D only: hold the out-of-plane coordinates (y, y') at zero, i.e.
        restrict the model to its invariant plane y = 0 (the 2D problem with the 3D
        element; removes the rotational symmetry of the planar shapes)
    compiled : bool -- compile the element kernels to C (cached)
    """

    def __init__(
        self, params: ChainParameters, *, planar: bool = False, compiled: bool = True
    ) -> None:
        if not isinstance(params, ChainParameters):
            raise TypeError(
                f"ChainModel: params must be ChainParameters, got {params!r}"
            )
        self.params = params
        self.dim = 2 if params.model == "2d" else 3
        element = Beam2D() if self.dim == 2 else Cable3D()
        down = -np.eye(self.dim)[self.dim - 1]
        seg = Segment(
            params.length,
            params.n_elements,
            {"EA": params.EA, "EI": params.EI},
            params.mu,
        )
        mesh = line_mesh(element, [seg], direction=down)
        constraints = [NodeConstraint(0, params.top)]
        self.planar = bool(planar and self.dim == 3)
        if self.planar:
            # y and y' of every node (local indices 1 and 4); the top's y is already
            # held by the pin or clamp.
            held = set(constraints[0].local_dofs(mesh).tolist())
            for node in range(mesh.n_nodes):
                dofs = tuple(d for d in (1, 4) if node > 0 or d not in held)
                if dofs:
                    constraints.append(NodeConstraint(node, "dofs", dofs=dofs))
        gravity = params.gravity * down
        self.model = Model(mesh, constraints, gravity=gravity, compiled=compiled)
        self._axis = self.dim - 1
        # The rotating-frame forces are linear in omega^2 and omega: their matrices
        # from the forces at omega = 1 rad/s, M P = -dF/dq and 2 M E = -dF/dv.
        unit = self.rotation_force(1.0)
        zero = np.zeros(mesh.n_coordinates)
        K1, C1 = unit.jacobians(zero, zero, 0.0)
        self.centrifugal, self.coriolis = _canonical(-K1), _canonical(C1)
        free = self.model.elim.free
        self._free = free
        self.M = self.model.mass_matrix()
        self.Mc = self.centrifugal[free][:, free].tocsc()
        self.G = self.coriolis[free][:, free].tocsc()
        self.arclength = np.linspace(0.0, params.length, mesh.n_nodes)

    # ------------------------------------------------------------------ sizes
    @property
    def n_dof(self) -> int:
        """Number of free coordinates."""
        return self.model.n_dof

    @property
    def n_nodes(self) -> int:
        return self.model.mesh.n_nodes

    def straight_state(self) -> FloatArray:
        """Return the unstretched straight hanging chain (free coordinates)."""
        return self.model.initial_state()[0]

    def rotation_force(self, omega: float) -> RotatingFrameForces:
        """Return the rotating-frame forces at constant ``omega`` (an AbstractForce)."""
        return RotatingFrameForces(
            self.model.mesh, self.model.M_full, float(omega), axis=self._axis
        )

    # --------------------------------------------- forces in the rotating frame
    def force(self, q: FloatArray, v: FloatArray, omega: float) -> FloatArray:
        """Return f(q, v; omega), M a = f in the rotating frame (free coordinates)."""
        qf = self.model.expand(q)
        f = self.model.force(q, v, 0.0)
        return f + omega**2 * (self.centrifugal @ qf)[self._free] - omega * (self.G @ v)

    def jacobians(
        self, q: FloatArray, v: FloatArray, omega: float
    ) -> tuple[sp.csc_matrix, sp.csc_matrix]:
        """Return (K, C) = (-df/dq, -df/dv) at omega."""
        K = self.model.stiffness(self.model.expand(q)) - omega**2 * self.Mc
        return K.tocsc(), (omega * self.G).tocsc()

    def dforce_domega(self, q: FloatArray, v: FloatArray, omega: float) -> FloatArray:
        """Return df/domega [N s]."""
        qf = self.model.expand(q)
        return 2.0 * omega * (self.centrifugal @ qf)[self._free] - self.G @ v

    def reaction(self, q: FloatArray, omega: float) -> FloatArray:
        """Return the force the chain exerts on the top joint [N], (dim,)."""
        qf = self.model.expand(q)
        R = (
            self.model.elastic_force(qf)
            - self.model.F_const
            - omega**2 * (self.centrifugal @ qf)
        )
        top = self.model.mesh.node_dofs(0)[self.model.element.position_dofs()]
        return -R[top]

    # ------------------------------------------------------------ observables
    def node_positions(self, q: FloatArray) -> FloatArray:
        """Return (n_nodes, dim) node positions [m]."""
        return self.model.node_positions(self.model.expand(q))

    def planar_positions(self, q: FloatArray) -> FloatArray:
        """Return (n_nodes, 2) positions (radial, vertical) in the rotating plane [m].

        For the 3D model the radial coordinate is signed along x (planar shapes have
        y = 0) and the distance sqrt(x^2 + y^2) otherwise carries the sign of x.
        """
        r = self.node_positions(q)
        if self.dim == 2:
            return r
        rho = np.hypot(r[:, 0], r[:, 1]) * np.where(r[:, 0] < 0, -1.0, 1.0)
        return np.column_stack([rho, r[:, 2]])

    def observables(self, q: FloatArray, omega: float) -> dict[str, float]:
        """Return the outputs of interest of a configuration.

        free_end_radius, max_radius [m] (distance from the axis), free_end_depth [m]
        (below the top), top_tension [N] (magnitude of the top reaction),
        n_axis_crossings [1] (sign changes of the radial coordinate along the chain,
        ignoring nodes within 1e-6 of the largest radius of the axis).
        """
        r = self.planar_positions(q)
        rad = r[:, 0]
        big = float(np.max(np.abs(rad)))
        significant = (
            rad[1:][np.abs(rad[1:]) > 1e-6 * big]
            if big > 1e-9 * self.params.length
            else np.zeros(0)
        )
        crossings = int(np.sum(np.diff(np.sign(significant)) != 0))
        return {
            "free_end_radius": float(abs(rad[-1])),
            "max_radius": big,
            "free_end_depth": float(r[0, 1] - r[-1, 1]),
            "top_tension": float(np.linalg.norm(self.reaction(q, omega))),
            "n_axis_crossings": float(crossings),
        }

    # --------------------------------------------------------------- stability
    def inplane_stability(
        self, q: FloatArray, omega: float, count: int = 8
    ) -> tuple[int, NDArray[np.complex128]]:
        """Stability of an equilibrium against motion in the model's plane (2D).

        In the rotating plane the Coriolis force of an in-plane velocity is normal to
        the plane, so the in-plane linearization is M a + K_eff dq = 0 (no gyroscopic
        term): the equilibrium is stable iff K_eff = K - omega^2 M P is positive
        definite.  Returns (number of negative eigenvalues of (K_eff, M), the ``count``
        linearized eigenvalues s = sqrt(-k) of the lowest k, sorted by decreasing real
        part) [rad s-1].
        """
        K, _ = self.jacobians(q, np.zeros(self.n_dof), omega)
        count = min(count, self.n_dof)
        k = sla.eigh(
            K.toarray(),
            self.M.toarray(),
            eigvals_only=True,
            subset_by_index=[0, count - 1],
        )
        # Threshold: round-off in the lowest eigenvalues of (K_eff, M) is ~1e-10 g / L
        # (cond(K) eps with EA / EI = 1e7); a branch point has k crossing zero linearly.
        tol = 1e-8 * self.params.gravity / self.params.length
        s = np.sqrt(-k.astype(complex))
        return int(np.sum(k < -tol)), s

    def embed_3d(self, q2d_full: FloatArray) -> FloatArray:
        """Map full 2D coordinates (x, y, x', y') per node to (x, 0, y, x', 0, y')."""
        nodes = np.asarray(q2d_full).reshape(-1, 4)
        out = np.zeros((nodes.shape[0], 6))
        out[:, [0, 2, 3, 5]] = nodes
        return out.ravel()


class ChainEquilibrium:
    """Direct problem: equilibria in the rotating frame, R(q, omega) = -f(q, 0; omega).

    A ``ContinuationProblem`` in the free coordinates u = q with param = omega [rad
    s-1].  Residual, Jacobian and dR/domega are exact (the rotating-frame forces are
    linear in q).  The arclength metric is the mean square over nodes,
    inner(a, b) = a . b / n_nodes [m2], so that a step measures shape change per node
    whatever the mesh.

    Parameters
    ----------
    chain : ChainModel
    stability : bool -- provide the in-plane ``stability`` hook (2D model, or 3D
        restricted to its plane)
    """

    def __init__(self, chain: ChainModel, *, stability: bool = True) -> None:
        self.chain = chain
        self._with_stability = bool(stability)
        self._zero = np.zeros(chain.n_dof)

    def residual(self, u: FloatArray, param: float) -> FloatArray:
        return -self.chain.force(u, self._zero, param)

    def jacobian(self, u: FloatArray, param: float) -> sp.csc_matrix:
        return self.chain.jacobians(u, self._zero, param)[0]

    def dresidual_dparam(self, u: FloatArray, param: float) -> FloatArray:
        return -self.chain.dforce_domega(u, self._zero, param)

    def inner(self, a: FloatArray, b: FloatArray) -> float:
        return float(np.dot(a, b)) / self.chain.n_nodes

    def record(self, u: FloatArray, param: float) -> dict[str, float]:
        return self.chain.observables(u, param)

    def stability(self, u: FloatArray, param: float):
        if not self._with_stability:
            return None
        return self.chain.inplane_stability(u, param)


def chain_shooting_problem(
    chain: ChainModel,
    period: float,
    n_steps: int = 8,
    multiplier_tol: float = 1e-9,
) -> ShootingProblem:
    """Return the rotating-frame shooting problem Phi_T(x0; omega) - x0 = 0.

    x = (q, v) are the free coordinates and velocities in the rotating frame; the flow
    is the backward Euler map over ``n_steps`` steps of T / n_steps
    (:class:`~helicoseir_study.theta_flow.ThetaFlow`, theta = 1, exact discrete
    sensitivities).  Its fixed points are exactly the equilibria (for any T), and
    backward Euler keeps the sign of every eigenvalue's real part in the modulus of the
    multiplier, so the Floquet multipliers classify stability as the flow's do.

    Parameters
    ----------
    chain : ChainModel
    period : float -- T [s], > 0
    n_steps : int -- steps per period, >= 1
    multiplier_tol : float -- |mu| > 1 + tol counts as unstable [1]
    """
    if not (math.isfinite(period) and period > 0):
        raise ValueError(f"chain_shooting_problem: period must be > 0, got {period!r}")
    flow = ThetaFlow(
        chain.M,
        chain.force,
        chain.jacobians,
        chain.dforce_domega,
        period,
        n_steps,
        theta=1.0,
    )
    n = chain.n_dof

    def record(x0: FloatArray, omega: float) -> dict[str, float]:
        return chain.observables(x0[:n], omega)

    return ShootingProblem(
        flow, 2 * n, n_trivial=0, multiplier_tol=multiplier_tol, record=record
    )


def gyroscopic_eigenvalues(
    chain: ChainModel, q: FloatArray, omega: float, count: int | None = None
) -> NDArray[np.complex128]:
    """Return eigenvalues s of M s^2 + C s + K = 0 about (q, omega) [rad s-1].

    K = -df/dq (elastic tangent minus omega^2 M P), C = -df/dv = omega 2 M E (skew:
    gyroscopic).  ``count=None``: all 2 n, from the dense first-order form
    [[0, I], [-M^-1 K, -M^-1 C]]; otherwise the ``count`` of smallest modulus, by
    shift-invert Arnoldi on the sparse pencil [[0, I], [-K, -C]] x = s diag(I, M) x
    (the soft, possibly unstable, modes; the axial ones at |s| ~ 1e4 rad/s are left
    out).  Sorted by decreasing real part.
    """
    K, C = chain.jacobians(q, np.zeros(chain.n_dof), omega)
    n = chain.n_dof
    if count is None or count >= 2 * n - 2:
        lu = sla.cho_factor(chain.M.toarray())
        A = np.zeros((2 * n, 2 * n))
        A[:n, n:] = np.eye(n)
        A[n:, :n] = -sla.cho_solve(lu, K.toarray())
        A[n:, n:] = -sla.cho_solve(lu, C.toarray())
        s = np.linalg.eigvals(A)
    else:
        A = sp.bmat([[None, sp.identity(n)], [-K, -C]], format="csc")
        B = sp.block_diag([sp.identity(n), chain.M], format="csc")
        # A real shift just off 0: the symmetry's double zero makes A singular.
        sigma = 1e-3 * chain.params.omega_scale
        try:
            s = spla.eigs(
                A,
                k=count,
                M=B,
                sigma=sigma,
                which="LM",
                return_eigenvectors=False,
                v0=np.ones(2 * n),
            )
        except spla.ArpackNoConvergence:
            return gyroscopic_eigenvalues(chain, q, omega, None)
    return s[np.argsort(-s.real, kind="stable")]


def gyroscopic_stability(
    chain: ChainModel, q: FloatArray, omega: float, count: int | None = 40
) -> dict[str, Any]:
    """Stability of a quasi-equilibrium of the 3D model against all small motions.

    Returns a dict with ``n_unstable`` (eigenvalues with Re s > tol, after removing the
    two eigenvalues nearest 0 that the rotational symmetry forces: the rotated shape is
    an equilibrium too), ``n_negative`` (negative eigenvalues of K_eff besides the
    symmetry's zero: with damping in the rotating frame each one makes the state
    unstable, Kelvin-Tait-Chetaev; the undamped state can be gyroscopically stable
    while n_negative is even), and ``eigenvalues`` (8: the unstable ones first, then
    by increasing modulus).
    The straight chain has no symmetry zero (its generator vanishes), so nothing is
    removed there.  ``count``: eigenvalues of smallest modulus examined (None: all;
    see :func:`gyroscopic_eigenvalues`).
    """
    s = gyroscopic_eigenvalues(chain, q, omega, count=count)
    pos = chain.node_positions(q)
    on_axis = float(np.max(np.hypot(pos[:, 0], pos[:, 1]))) < 1e-9 * chain.params.length
    n_trivial = 0 if on_axis else 2
    keep = np.ones(s.size, dtype=bool)
    if n_trivial:
        keep[np.argsort(np.abs(s), kind="stable")[:n_trivial]] = False
    # Real parts of neutral (imaginary) eigenvalues are round-off of the 2n problem:
    # ~1e-9 |s| for the axial modes (|s| ~ 1e4 rad/s), ~1e-6 sqrt(g / L) for the
    # degenerate x/y pairs of the straight chain.  Growth rates below 1e-4 sqrt(g / L)
    # (time constants beyond 1e4 sqrt(L / g)) are therefore not counted as unstable.
    tol = 1e-4 * chain.params.omega_scale + 1e-8 * np.abs(s)
    unstable = (s.real > tol) & keep
    n_unstable = int(np.sum(unstable))
    # Stored: the unstable ones by decreasing growth rate, then by increasing modulus.
    order = np.lexsort((np.abs(s), -np.where(unstable, s.real, -np.inf)))
    s = s[order]
    K, _ = chain.jacobians(q, np.zeros(chain.n_dof), omega)
    k = sla.eigh(
        K.toarray(),
        chain.M.toarray(),
        eigvals_only=True,
        subset_by_index=[0, min(12, chain.n_dof) - 1],
    )
    if n_trivial:  # the rotation's own zero of K_eff
        k = np.delete(k, np.argmin(np.abs(k)))
    ktol = 1e-8 * chain.params.gravity / chain.params.length
    n_negative = int(np.sum(k < -ktol))
    return {"n_unstable": n_unstable, "n_negative": n_negative, "eigenvalues": s[:8]}
