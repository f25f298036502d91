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

This module owns the chain's parameters (:class:`ChainParameters`, the entries of
``ancf_core.scenes.helicoseir.CHAIN_PARAMETERS``), the chain model (the helicoseir
scene's one chain builder, ``ancf_core.scenes.helicoseir.chain_model``, with the
rotating-frame forces of ``ancf_core.model.rotating_frame`` taken out as functions of
omega) and its outputs of interest (:class:`ChainModel`), the direct equilibrium problem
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
from dataclasses import asdict, dataclass, replace
from typing import Any, Literal

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from ancf_core.model.rotating_frame import RotatingFrameForces
from ancf_core.parameters import Parameter
from ancf_core.scenes.helicoseir import (
    CHAIN_PARAMETERS,
    chain_model,
    frame_forces,
    study_stiffness,
)
from helicoseir_study.shooting import ShootingProblem
from helicoseir_study.theta_flow import ThetaFlow

FloatArray = NDArray[np.float64]
ModelKind = Literal["2d", "3d"]
TopKind = Literal["pinned", "clamped"]

#: The chain's parameter table (``ancf_core.scenes.helicoseir.CHAIN_PARAMETERS``, the
#: one table of names, units, defaults, bounds and descriptions) by name.
PARAMETERS: dict[str, Parameter] = {p.name: p for p in CHAIN_PARAMETERS}
_DEFAULT_EA, _DEFAULT_EI = study_stiffness(
    PARAMETERS["length"].default,
    PARAMETERS["mu"].default,
    PARAMETERS["gravity"].default,
)


@dataclass(frozen=True)
class ChainParameters:
    """Physical and discretization parameters of the rotating chain (SI).

    The fields are the entries of `PARAMETERS` (names, units, defaults, bounds,
    descriptions; EA and EI default to ``study_stiffness`` of the chain), and every
    value is checked by its entry's ``Parameter.convert``.

    Parameters
    ----------
    length : float -- L [m], > 0
    mu : float -- mass per length [kg m-1], > 0
    EA : float -- axial stiffness [N], > 0 (default 1e4 mu g x 1 m: nearly
        inextensible; 1e4 mu g L for L = 1 m)
    EI : float -- bending stiffness [N m2], > 0 (default 1e-4 mu g L^2 x 1 m: nearly
        flexible; 1e-4 mu g L^3 for L = 1 m)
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

    length: float = PARAMETERS["length"].default
    mu: float = PARAMETERS["mu"].default
    EA: float = _DEFAULT_EA
    EI: float = _DEFAULT_EI
    n_elements: int = PARAMETERS["n_elements"].default
    gravity: float = PARAMETERS["gravity"].default
    model: ModelKind = PARAMETERS["model"].default
    top: TopKind = PARAMETERS["top"].default

    def __post_init__(self) -> None:
        for par in CHAIN_PARAMETERS:
            value = getattr(self, par.name)
            number = not isinstance(value, bool) and isinstance(
                value, int | float | np.number
            )
            if par.kind == "float" and not number:
                raise ValueError(
                    f"ChainParameters: {par.name} must be a number, got {value!r}"
                )
            integer = number and isinstance(value, int | np.integer)
            typed = par.kind != "int" or integer
            if not (typed and _accepts(par, value)):
                raise ValueError(
                    f"ChainParameters: {par.name} must be {par.requirement}, "
                    f"got {value!r}"
                )

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """Return the parameter names (the fields, in the order of `PARAMETERS`)."""
        return tuple(PARAMETERS)

    @classmethod
    def from_mapping(
        cls, values: Mapping[str, Any], base: ChainParameters | None = None
    ) -> ChainParameters:
        """Return parameters from ``base`` (default: defaults) with ``values`` replaced.

        Values may be strings (from ``--set NAME=VALUE``); each is converted and
        checked by its `PARAMETERS` entry (``Parameter.convert``).  The default EA and
        EI follow ``mu``, ``gravity`` and ``length`` (``study_stiffness``) when those
        are given and EA / EI are not.

        Raises
        ------
        ValueError -- an unknown name, or a value its entry refuses: one line,
        ``chain parameter NAME must be REQUIREMENT, got VALUE``.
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
            par = PARAMETERS[key]
            try:
                converted[key] = par.convert(raw)
            except ValueError:
                raise ValueError(
                    f"chain parameter {key} must be {par.requirement}, got {raw!r}"
                ) from None
        merged = {**asdict(base), **converted}
        if base == cls():  # stiffness defaults scale with the chain unless given
            EA, EI = study_stiffness(merged["length"], merged["mu"], merged["gravity"])
            if "EA" not in converted:
                merged["EA"] = EA
            if "EI" not in converted:
                merged["EI"] = EI
        return cls(**merged)

    @property
    def omega_scale(self) -> float:
        """sqrt(g / L) [rad s-1], the natural unit of omega."""
        return math.sqrt(self.gravity / self.length)

    def with_model(self, model: ModelKind) -> ChainParameters:
        """Return a copy with another ``model``."""
        return replace(self, model=model)


def _accepts(par: Parameter, value: Any) -> bool:
    """Return whether ``par.convert`` takes ``value`` (the schema's one check)."""
    try:
        par.convert(value)
    except ValueError:
        return False
    return True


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
        self.planar = bool(planar and self.dim == 3)
        # The one chain builder (the helicoseir scene's), without frame forces: the
        # rotating-frame forces enter below with omega as the study's parameter.
        self.model = chain_model(
            length=params.length,
            mu=params.mu,
            EA=params.EA,
            EI=params.EI,
            n_elements=params.n_elements,
            gravity=params.gravity,
            dim=self.dim,
            top=params.top,
            planar=self.planar,
            compiled=compiled,
        )
        mesh = self.model.mesh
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
        return frame_forces(self.model.mesh, self.model.M_full, float(omega))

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
