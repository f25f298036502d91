"""Shooting for the rotating chain in the inertial frame, T = 2 pi / omega.

In the inertial frame the chain's quasi-equilibria are relative equilibria: a shape that
turns rigidly about the vertical axis, x(t) = R(omega t) x0.  After one revolution,
T = 2 pi / omega, the state is back: x0 is a fixed point of the flow map Phi_T of the
*unmodified* 3D ANCF model (no rotating-frame forces; omega enters only through T).
Two degeneracies of that fixed-point problem have to be removed:

* the rotational symmetry: R(phi) x0 is a fixed point too, so Phi_T - I has the kernel
  g(x0) = (J q, J v, ...) (J: e_z x (.) on every nodal vector).  A phase condition
  (J q_ref) . q = 0 fixes phi (q_ref a reference shape; for planar shapes it holds
  the plane of the shape at phi = 0).
* the conserved angular momentum L_z = (J q)^T M v: the pinned (or clamped) top passes
  no moment about the axis, so L_z(Phi_T(x)) = L_z(x) and grad L_z is a left null vector
  of Phi_T' - I.  The multiplier 1 is then double with one eigenvector (a Jordan block:
  the neighbouring relative equilibria at omega + d omega return after T rotated), so
  the bordering with the rotation itself, Phi_T(x) - x + sigma g(x), is singular.  As
  for conservative systems in Munoz-Almaraz, Freire, Galan, Doedel, Vanderbauwhede,
  Physica D 181 (2003) 1-38, the unfolding term is the gradient of the conserved
  quantity: Phi_T(x) - x + sigma grad L_z(x) = 0, with sigma = 0 for the exact flow
  and sigma -> 0 with the step for the discrete one (generalized-alpha does not conserve
  L_z exactly).

The flow is generalized-alpha on the scheme's whole state (q, v, c a, c abar) (robust
for the stiff, nearly inextensible chain): by default the compiled engine's
(:class:`~ancf_core.solvers.engine.flow.EngineFlow`: the same generated step as ``ancf
simulate``, its banded factorization, exact discrete sensitivities in C), or with
``flow="python"`` its independent Python implementation
:class:`~helicoseir_study.alpha_flow.AlphaFlow` (the cross-check: the two agree to the
Newton tolerance, tests/ancf_core/test_engine_flow.py). Its fixed point is a periodic
orbit of the discrete scheme; it converges to the relative
equilibrium at second order in the step (tests/helicoseir_study/test_inertial.py).  The
Floquet multipliers are those of the 3D chain against all perturbations, Coriolis
included: mu = exp(s T) with s the rotating-frame (gyroscopic) eigenvalues, two
trivial ones at 1 (the symmetry and its Jordan partner) and, from the scheme, n zero
and n spurious ones of modulus < 1.

This module owns the inertial-frame problem of the chain; the generic shooting lives in
:mod:`helicoseir_study.shooting`, the chain in :mod:`helicoseir_study.chain`.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Generator, Iterator, Sequence
from typing import Literal

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ancf_core.solvers.engine.flow import EngineFlow
from ancf_core.solvers.errors import IntegratorError
from ancf_core.solvers.integrators.alpha_scheme import AlphaScheme
from helicoseir_study.alpha_flow import AlphaFlow
from helicoseir_study.chain import ChainModel
from helicoseir_study.continuation.branch import BranchPoint
from helicoseir_study.continuation.protocol import (
    ContinuationError,
    NewtonDidNotConverge,
)
from helicoseir_study.shooting import PhaseCondition, ShootingProblem, one_blas_thread
from helicoseir_study.theta_flow import FlowDidNotConverge

FloatArray = NDArray[np.float64]
FlowKind = Literal["engine", "python"]
logger = logging.getLogger(__name__)

#: Default steps per revolution and spectral radius at infinity: 64 steps keep the
#: shape within ~1e-3 L of the relative equilibrium (second order: 128 steps 3e-4),
#: rho_inf = 0.7 damps the axial waves the steps do not resolve.
N_STEPS_DEFAULT = 64
RHO_INF_DEFAULT = 0.7


#: A point is marked ``near_resonance`` where a non-trivial Floquet multiplier is
#: closer to 1 than this [1]: a neutral mode's rotating-frame frequency within
#: 0.01 / (2 pi) = 0.16 % of omega of k omega.  At the default 64 steps per revolution
#: that is a few times the scheme's own O(h^2) error of a multiplier near 1 (the
#: trivial pair's distance from 1: 1.5e-3; the phase error of a k = 1 mode, ~(2 pi)^3
#: / (12 N^2) = 5e-3), so a marked point is at a resonance to the scheme's accuracy,
#: and the fixed-point problem's smallest singular value is 1e-2 of its typical O(1).
#: Not the looser 0.1: with the ~15 neutral modes below 5 omega (the ones 64 steps
#: resolve) their multipliers lie ~0.2 apart on the unit circle, and 0.1 marked 40 %
#: of the 6-element chain's mode-2 points, none with a larger error against the
#: direct branch or more corrector iterations.
RESONANCE_THRESHOLD = 0.01


def revolution_multipliers(s: NDArray[np.complex128], omega: float) -> NDArray:
    """Return mu = exp(s T), T = 2 pi / omega, of rotating-frame eigenvalues s [1].

    The coordinate change between the frames is the rotation R(omega t): T-periodic
    and the identity after one revolution, so the multipliers of the inertial-frame
    flow over T are exp(s T) of the rotating-frame (gyroscopic) eigenvalues s
    [rad s-1].
    """
    if not (isinstance(omega, int | float) and math.isfinite(omega) and omega > 0):
        raise ValueError(f"revolution_multipliers: omega must be > 0, got {omega!r}")
    return np.exp(np.asarray(s, dtype=complex) * (2.0 * math.pi / omega))


def gyroscopic_resonance_distance(
    s: NDArray[np.complex128], omega: float, n_trivial: int
) -> float:
    """Return min |exp(s T) - 1|, T = 2 pi / omega, over rotating-frame eigenvalues s
    [rad s-1] without the `n_trivial` of smallest modulus (the rotational symmetry's
    zeros: 2 on a shape off the axis, 0 on the straight chain) [1]; NaN if none.

    The exact flow's counterpart of ``ShootingProblem.resonance_distance``: its
    multipliers are :func:`revolution_multipliers` of s. The symmetry's eigenvalues
    are removed by modulus in s, where they are apart from a resonant pair (at
    s = +-i k omega), not by distance from 1 in mu, where both are near 1.
    """
    s = np.asarray(s, dtype=complex).ravel()
    s = s[np.isfinite(s)]
    if isinstance(n_trivial, bool) or not 0 <= n_trivial:
        raise ValueError(
            f"gyroscopic_resonance_distance: n_trivial must be >= 0, got {n_trivial!r}"
        )
    rest = np.delete(s, np.argsort(np.abs(s), kind="stable")[:n_trivial])
    if not rest.size:
        return math.nan
    return float(np.min(np.abs(revolution_multipliers(rest, omega) - 1.0)))


def rotation_generator(chain: ChainModel) -> sp.csc_matrix:
    """Return J on the free coordinates: e_z x (.) applied to every nodal vector.

    Raises
    ------
    ValueError -- the chain is not the unconstrained 3D model, or a held coordinate
        couples to a free one under the rotation (the constraints must be symmetric
        about the axis: the pinned or clamped top on the axis).
    """
    if chain.dim != 3 or chain.planar:
        raise ValueError(
            "rotation_generator: needs the 3D chain without the planar restriction "
            f"(dim={chain.dim}, planar={chain.planar})"
        )
    mesh = chain.model.mesh
    comp = np.tile(mesh.element.vector_components(), mesh.n_nodes)
    ix, iy = np.flatnonzero(comp == 0), np.flatnonzero(comp == 1)
    n_full = comp.size
    J = sp.csc_matrix(
        (np.r_[-np.ones(ix.size), np.ones(iy.size)], (np.r_[ix, iy], np.r_[iy, ix])),
        shape=(n_full, n_full),
    )
    free = chain.model.elim.free
    held = np.setdiff1d(np.arange(n_full), free)
    if J[free][:, held].nnz or J[held][:, free].nnz:
        raise ValueError(
            "rotation_generator: the constraints are not symmetric about the axis"
        )
    return J[free][:, free].tocsc()


def _check_arguments(
    chain, q_ref, omega_ref, n_steps, n_segments, flow
) -> sp.csc_matrix:
    """Refuse bad arguments of `InertialChainShooting` (one line each); return the
    chain's rotation generator J (the axis check needs it)."""
    if flow not in ("engine", "python"):
        raise ValueError(
            f"InertialChainShooting: flow must be 'engine' or 'python', got {flow!r}"
        )
    if not isinstance(chain, ChainModel):
        raise TypeError(
            f"InertialChainShooting: chain must be a ChainModel, got {chain!r}"
        )
    J = rotation_generator(chain)
    n = chain.n_dof
    q_ref = np.asarray(q_ref, dtype=float).ravel()
    if q_ref.shape != (n,) or not np.all(np.isfinite(q_ref)):
        raise ValueError(
            f"InertialChainShooting: q_ref must be {n} finite free coordinates, "
            f"got shape {q_ref.shape}"
        )
    finite = isinstance(omega_ref, int | float) and math.isfinite(omega_ref)
    if not (finite and omega_ref > 0):
        raise ValueError(
            f"InertialChainShooting: omega_ref must be > 0, got {omega_ref!r}"
        )
    for name, value in (("n_steps", n_steps), ("n_segments", n_segments)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(
                f"InertialChainShooting: {name} must be an integer >= 1, got {value!r}"
            )
    if n_steps % n_segments:
        raise ValueError(
            f"InertialChainShooting: n_steps={n_steps} is not a multiple of "
            f"n_segments={n_segments}"
        )
    if float(np.linalg.norm(J @ q_ref)) <= 1e-9 * chain.params.length:
        raise ValueError(
            "InertialChainShooting: q_ref lies on the axis (the straight chain): "
            "the rotation does not act on it, so there is no phase to fix; use the "
            "rotating-frame problem there"
        )
    return J


def _segment_flows(
    chain: ChainModel,
    m: int,
    steps: int,
    rho_inf: float,
    flow: FlowKind,
    acceleration_scale: float,
) -> tuple[FlowKind, list]:
    """Return (the flow kind in use, the flow maps of the m segments of `steps` steps
    each over T / m = 2 pi / (m omega)): the compiled engine's, or the Python one."""

    def period(omega: float) -> tuple[float, float]:
        if not (math.isfinite(omega) and omega > 0):
            raise ValueError(f"omega must be > 0 for the inertial frame, got {omega!r}")
        return 2.0 * math.pi / (m * omega), -2.0 * math.pi / (m * omega * omega)

    if flow == "engine":
        if not (isinstance(rho_inf, int | float) and 0.0 <= rho_inf < 1.0):
            raise ValueError(
                f"InertialChainShooting: rho_inf must be in [0, 1), got {rho_inf!r}"
            )
        try:
            engine_flow = EngineFlow(
                chain.model,
                AlphaScheme(float(rho_inf)),
                steps,
                period=period,
                acceleration_scale=acceleration_scale,
            )
        except RuntimeError as exc:  # no C compiler: the Python flow
            logger.warning("inertial shooting: %s; using the Python flow", exc)
        else:
            # one compiled flow serves every segment (the system is autonomous)
            return "engine", [engine_flow] * m

    def force(q, v, omega):
        return chain.model.force(q, v, 0.0)

    def jacobians(q, v, omega):
        return chain.jacobians(q, v, 0.0)

    flows = [
        AlphaFlow(
            chain.M,
            force,
            jacobians,
            None,
            period,
            n_steps=steps,
            rho_inf=rho_inf,
            state="full",
            acceleration_scale=acceleration_scale,
        )
        for _ in range(m)
    ]
    return "python", flows


def _angular_momentum_gradient(M: sp.spmatrix, J: sp.spmatrix) -> sp.csc_matrix:
    """Return the matrix G with grad L_z(x) = G x on the state x = (q, v, c a, c abar),
    L_z = (J q)^T M v: d/dq = J^T M v = -A v (J skew, commuting with M), d/dv = A q,
    A = M J."""
    n = M.shape[0]
    A = (M @ J).tocsc()
    Z = sp.csc_matrix((n, n))
    return sp.bmat(
        [
            [None, -A, None, None],
            [A, None, None, None],
            [None, None, Z, None],
            [None, None, None, Z],
        ],
        format="csc",
    )


class InertialChainShooting:
    """The chain's relative equilibria as fixed points of Phi_{2 pi / omega}.

    A ``ContinuationProblem`` in the unknowns of :attr:`problem` with param = omega
    [rad s-1]: residual, Jacobian and dR/domega delegate to the shooting problem (a
    generalized-alpha step that does not converge becomes a failed correction, so the
    continuation shortens its step), the arclength metric is the shape's mean square
    over nodes [m2] (the velocities and accelerations follow from the shape along the
    branch; they enter with weight 1e-6), and the stability hook gives the Floquet
    multipliers of the whole revolution.

    Parameters
    ----------
    chain : ChainModel -- the 3D chain, not restricted to its plane
    q_ref : (n,) array -- reference shape (free coordinates) of the phase condition,
        e.g. a planar quasi-equilibrium from the direct method
    omega_ref : float -- angular speed near which the problem is used [rad s-1]: sets
        the acceleration scale (T / N)^2 of the state
    n_steps : int -- generalized-alpha steps per revolution (over all segments)
    n_segments : int -- multiple shooting: segments of n_steps / n_segments steps
    rho_inf : float -- spectral radius at infinity of the scheme, in [0, 1)
    multiplier_tol : float -- |mu| > 1 + tol counts as unstable [1]
    flow : {"engine", "python"} -- the flow map: the compiled engine's
        (``EngineFlow``, default; without a C compiler it falls back to "python" with
        a warning) or the Python ``AlphaFlow`` (the independent cross-check)

    Attributes
    ----------
    problem : ShootingProblem -- unknowns (x_0, ..., x_{m-1}, sigma), param omega
    n : int -- free coordinates; the state has 4 n entries (q, v, c a, c abar)
    flow_kind : {"engine", "python"} -- the flow map in use
    """

    def __init__(
        self,
        chain: ChainModel,
        q_ref: FloatArray,
        omega_ref: float,
        *,
        n_steps: int = N_STEPS_DEFAULT,
        n_segments: int = 1,
        rho_inf: float = RHO_INF_DEFAULT,
        multiplier_tol: float = 1e-6,
        flow: FlowKind = "engine",
    ) -> None:
        self.J = _check_arguments(chain, q_ref, omega_ref, n_steps, n_segments, flow)
        n = chain.n_dof
        q_ref = np.asarray(q_ref, dtype=float).ravel()
        self.chain = chain
        self.n = n
        self.n_steps = int(n_steps)
        self.n_segments = int(n_segments)
        m = self.n_segments
        self.acceleration_scale = (2.0 * math.pi / omega_ref / self.n_steps) ** 2
        self.flow_kind, self.flows = _segment_flows(
            chain, m, self.n_steps // m, rho_inf, flow, self.acceleration_scale
        )
        grad = _angular_momentum_gradient(chain.M, self.J)
        self.angular_momentum_gradient = grad
        x_ref = self.state(q_ref, omega_ref)
        normal = np.concatenate([self.J @ q_ref, np.zeros(3 * n)])
        phase = PhaseCondition(normal=normal, reference=x_ref, generator=grad.toarray())

        def record(x0: FloatArray, omega: float) -> dict[str, float]:
            out = chain.observables(x0[:n], omega)
            out["angular_momentum"] = self.angular_momentum(x0)
            return out

        self.problem = ShootingProblem(
            self.flows,
            4 * n,
            n_segments=m,
            phase_conditions=[phase],
            n_trivial=2,
            multiplier_tol=multiplier_tol,
            record=record,
        )

    # ------------------------------------------------- ContinuationProblem
    #: The Jacobian (a flow with 4 n + 1 sensitivity columns) costs ~6 residuals (a
    #: flow without them): the continuation corrects by chord iterations on the
    #: previous point's Jacobian (``continuation.corrector.correct``).
    reuse_jacobian = True

    def _guard(self, fn, u, param):
        # Dense LAPACK on ~4 n = 500 unknowns (the Floquet eigenvalues): OpenBLAS's
        # threads only add synchronization on 2 shared cores (measured at load 10:
        # eigvals of 493 x 493 11.5 s wall with 2 threads, 0.5 s with one).
        try:
            with one_blas_thread():
                return fn(u, param)
        except (FlowDidNotConverge, IntegratorError) as exc:
            raise NewtonDidNotConverge(f"flow map failed: {exc}") from exc

    def residual(self, u: FloatArray, param: float) -> FloatArray:
        return self._guard(self.problem.residual, u, param)

    def jacobian(self, u: FloatArray, param: float):
        return self._guard(self.problem.jacobian, u, param)

    def dresidual_dparam(self, u: FloatArray, param: float) -> FloatArray:
        return self._guard(self.problem.dresidual_dparam, u, param)

    def inner(self, a: FloatArray, b: FloatArray) -> float:
        return float(np.dot(self.metric_row(a), b))

    def metric_row(self, a: FloatArray) -> FloatArray:
        """Return the row r with r . b = inner(a, b) (the metric is diagonal)."""
        row = np.asarray(a, dtype=float) * 1e-6
        row[: self.n] = a[: self.n]
        return row / self.chain.n_nodes

    def record(self, u: FloatArray, param: float) -> dict[str, float]:
        """The chain's observables, L_z, sigma and ``resonance_distance`` (min |mu - 1|
        over the non-trivial Floquet multipliers: the point's own, computed once for
        its record and its stability)."""
        out = self.problem.record(u, param)
        out["resonance_distance"] = self._guard(
            self.problem.resonance_distance, u, param
        )
        return out

    def stability(self, u: FloatArray, param: float):
        return self._guard(self.problem.stability, u, param)

    # ------------------------------------------------------------------ states
    def state(self, q: FloatArray, omega: float) -> FloatArray:
        """Return the inertial state (q, v, c a, c a) of the shape q turning at omega.

        v = omega J q (rigid rotation), a = M^-1 f(q, v) the consistent acceleration.
        """
        q = np.asarray(q, dtype=float).ravel()
        if q.shape != (self.n,) or not np.all(np.isfinite(q)):
            raise ValueError(
                f"InertialChainShooting.state: q must be {self.n} finite free "
                f"coordinates, got shape {q.shape}"
            )
        if not (math.isfinite(omega) and omega > 0):
            raise ValueError(
                f"InertialChainShooting.state: omega must be > 0, got {omega!r}"
            )
        return self.flows[0].consistent_state(q, float(omega) * (self.J @ q), omega)

    def initial_unknowns(self, q: FloatArray, omega: float) -> FloatArray:
        """Return the shooting unknowns from a shape q (segment states propagated)."""
        return self.problem.initial_unknowns(self.state(q, omega), omega)

    def shape(self, u: FloatArray) -> FloatArray:
        """Return the free coordinates q of the unknowns' first segment state."""
        return np.asarray(u[: self.n], dtype=float)

    def angular_momentum(self, x: FloatArray) -> float:
        """Return L_z = (J q)^T M v of a state [kg m2 s-1]."""
        n = self.n
        q, v = x[:n], x[n : 2 * n]
        return float((self.J @ q) @ (self.chain.M @ v))


def _near_resonance(point: BranchPoint, threshold: float) -> bool:
    return bool(point.record.get("resonance_distance", math.inf) < threshold)


#: Resumptions tried after one resonance (successive direct points) before the branch
#: ends there.
RESUME_ATTEMPTS = 3


def iter_past_resonances(
    segment: Callable[[FloatArray, float], Iterator[BranchPoint]],
    shooting: InertialChainShooting,
    restarts: Sequence[tuple[float, FloatArray]],
    *,
    margin: float,
    threshold: float = RESONANCE_THRESHOLD,
) -> Generator[BranchPoint, None, tuple[str, str]]:
    """Yield an inertial branch's points, stepping over the resonances it stops at.

    Near a resonance (a non-trivial multiplier at 1) the discrete fixed-point
    problem is nearly singular, and where the multiplier is real (a rotating-frame
    eigenvalue through 0: the planar shape's out-of-plane bifurcation) its branch
    folds back: the scheme's numerical dissipation acts like a drag in the inertial
    frame and makes the pitchfork of the exact problem imperfect.  The direct
    (rotating-frame) branch, the reference of the inertial one, goes on.  A segment
    that folds at a point with ``resonance_distance < threshold``, or stops (a
    ContinuationError) at one, ends there; the continuation resumes from the direct
    shape at the first of ``restarts`` with omega >= (1 + margin) omega_stop (up to
    RESUME_ATTEMPTS successive ones if the first corrector fails), and the passage
    is added to the branch message.

    Parameters
    ----------
    segment : callable (u0, omega0) -> iterator of BranchPoint -- one continuation
        run (``iter_branch`` of the scaled inertial problem)
    shooting : InertialChainShooting -- builds the unknowns of a restart shape
    restarts : sequence of (omega [rad s-1], q3 free 3D coordinates) -- the direct
        branch's points, by increasing omega; the first one starts the branch
    margin : float -- relative omega gap left after a resonance [1] (> 0)
    threshold : float -- |mu - 1| below which a point counts as near a resonance

    Returns (generator value)
    -------------------------
    (status, message) of the last segment, the message extended by the passages.
    """
    if not restarts:
        raise ValueError("iter_past_resonances: no direct point to start from")
    if not (math.isfinite(margin) and margin > 0):
        raise ValueError(f"iter_past_resonances: margin must be > 0, got {margin!r}")
    passages: list[str] = []

    def ended(status: str, message: str) -> tuple[str, str]:
        if passages:
            message += "; passed resonances (resumed from the direct shape): "
            message += ", ".join(passages)
        return status, message

    omega0, q0 = restarts[0]
    points = segment(shooting.initial_unknowns(q0, omega0), omega0)
    while True:
        last: BranchPoint | None = None
        try:
            while True:
                last = next(points)
                yield last
                if last.point_type == "fold" and _near_resonance(last, threshold):
                    why = "fold"
                    break
        except StopIteration as stop:
            return ended(*stop.value)
        except ContinuationError as exc:
            if last is None or not _near_resonance(last, threshold):
                return ended(exc.status, str(exc))
            why = exc.status
        points.close()
        stop_omega = last.param
        distance = last.record["resonance_distance"]
        resumed = _resume(segment, shooting, restarts, (1.0 + margin) * stop_omega)
        where = (
            f"omega {stop_omega:.6g} rad/s ({why} at |mu - 1| = {distance:.2g})"
        )
        if resumed is None:
            return ended(
                "resonance",
                f"stopped at a resonance: {where}; no direct point from "
                f"{(1.0 + margin) * stop_omega:.6g} rad/s on to resume from "
                f"({RESUME_ATTEMPTS} tried at most)",
            )
        points, first = resumed
        passages.append(f"{where} -> {first.param:.6g} rad/s")
        logger.info("inertial branch: passed a resonance at %s", passages[-1])
        yield first


def _resume(
    segment: Callable[[FloatArray, float], Iterator[BranchPoint]],
    shooting: InertialChainShooting,
    restarts: Sequence[tuple[float, FloatArray]],
    omega_min: float,
) -> tuple[Iterator[BranchPoint], BranchPoint] | None:
    """Start a segment from the first direct shape at omega >= omega_min whose
    corrector converges (at most RESUME_ATTEMPTS tried); (segment, its start) or
    None."""
    beyond = [(w, q) for w, q in restarts if w >= omega_min][:RESUME_ATTEMPTS]
    for omega, q in beyond:
        try:
            points = segment(shooting.initial_unknowns(q, omega), omega)
            return points, next(points)
        except (ContinuationError, FlowDidNotConverge, IntegratorError) as exc:
            logger.info("inertial branch: no restart at omega=%.6g: %s", omega, exc)
        except StopIteration:
            continue
    return None


__all__: Sequence[str] = (
    "InertialChainShooting",
    "N_STEPS_DEFAULT",
    "RESONANCE_THRESHOLD",
    "RHO_INF_DEFAULT",
    "gyroscopic_resonance_distance",
    "iter_past_resonances",
    "revolution_multipliers",
    "rotation_generator",
)