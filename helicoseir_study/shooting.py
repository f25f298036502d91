"""Shooting: periodic solutions (or relative equilibria) as zeros of Phi_T(x0) - x0.

Owns the turning of a flow map into a `ContinuationProblem` (single and multiple
shooting, phase conditions, Floquet stability) and a CasADi/SUNDIALS flow-map builder.
Knows nothing about chains: the caller supplies the flow map (or the ODE right-hand side
and period).

Unknowns u = (x_0, ..., x_{m-1}, sigma_1, ..., sigma_k) for m segments and k phase
conditions; residual

    R_j = Phi_j(x_j) - x_{j+1}                 (j < m - 1)
    R_{m-1} = Phi_{m-1}(x_{m-1}) - x_0 + sum_i sigma_i g_i(x_0)
    P_i = c_i . (x_0 - xref_i)

where Phi_j is the flow over one segment (T / m for an autonomous system) and g_i the
generator of a continuous symmetry (the rotation about an axis, or the vector field
itself for a time shift). The phase conditions pin the orbit on its group orbit; the
unfolding unknowns sigma_i make the system square and vanish at a solution, as in
BifurcationKit's periodic-orbit problems and in the "unfolding parameter" approach to
equivariant continuation (Doedel et al., AUTO manual; Govaerts 2000, Numerical
Bifurcation Analysis of Equilibria, ch. 6). The Jacobian is block-cyclic: diagonal
blocks the segment monodromies M_j, -I on the cyclic super-diagonal. Floquet multipliers
are the eigenvalues of M_{m-1} ... M_0 (Seydel 2010, sec. 7.3).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from contextlib import AbstractContextManager
from dataclasses import dataclass
from typing import Any, NamedTuple

import casadi as ca
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from threadpoolctl import ThreadpoolController

FloatArray = NDArray[np.float64]

_BLAS: ThreadpoolController | None = None


def one_blas_thread() -> AbstractContextManager:
    """Return a context in which BLAS and LAPACK run on one thread.

    Shooting's dense algebra is on a few hundred unknowns (monodromies, bordered
    solves, Floquet eigenvalues): OpenBLAS's threads only add synchronization there,
    and on a shared 2-core machine they made a 493 x 493 solve 15x slower in CPU
    (measured: 0.108 s against 0.007 s at load 13). The libraries are found once (a
    fresh ``threadpool_limits`` scans them at every call: 23 s of a study).
    """
    global _BLAS
    if _BLAS is None:
        _BLAS = ThreadpoolController()
    return _BLAS.limit(limits=1, user_api="blas")


class FlowResult(NamedTuple):
    """Flow map value and sensitivities at (x0, param).

    Attributes
    ----------
    state : (n,) ndarray -- Phi(x0; param)
    monodromy : (n, n) ndarray -- dPhi/dx0
    dparam : (n,) ndarray -- dPhi/dparam, including the duration's dependence on param
    """

    state: FloatArray
    monodromy: FloatArray
    dparam: FloatArray


FlowMap = Callable[[FloatArray, float], FlowResult | tuple[Any, Any, Any]]


@dataclass(frozen=True)
class PhaseCondition:
    """The phase condition normal . (x0 - reference) = 0 and its symmetry generator.

    Parameters
    ----------
    normal : (n,) array_like -- c
    reference : (n,) array_like -- xref
    generator : (n,) array_like, (n, n) array_like or callable (x0, param) -> (n,)
        A constant vector g, a matrix G with g = G x0 (e.g. an infinitesimal rotation),
        or a callable (its derivatives, multiplied by sigma = 0 at a solution, are left
        out of the Jacobian: Newton stays convergent but only superlinearly).
    """

    normal: Any
    reference: Any
    generator: Any

    def __post_init__(self) -> None:
        c = np.asarray(self.normal, dtype=float)
        if c.ndim != 1 or not np.any(c):
            raise ValueError(
                f"PhaseCondition.normal must be a nonzero 1-D array, got {c!r}"
            )
        r = np.asarray(self.reference, dtype=float)
        if r.shape != c.shape:
            raise ValueError(
                f"PhaseCondition.reference has shape {r.shape}, expected {c.shape}"
            )
        if not callable(self.generator):
            g = np.asarray(self.generator, dtype=float)
            if g.shape not in (c.shape, (c.size, c.size)):
                raise ValueError(
                    f"PhaseCondition.generator has shape {g.shape}; allowed {c.shape}, "
                    f"{(c.size, c.size)} or a callable"
                )

    def generator_vector(self, x0: FloatArray, param: float) -> FloatArray:
        if callable(self.generator):
            return np.asarray(self.generator(x0, param), dtype=float).ravel()
        g = np.asarray(self.generator, dtype=float)
        return g @ x0 if g.ndim == 2 else g

    def generator_jacobian(self) -> FloatArray | None:
        if callable(self.generator):
            return None
        g = np.asarray(self.generator, dtype=float)
        return g if g.ndim == 2 else None


class ShootingProblem:
    """Single or multiple shooting as a `ContinuationProblem`.

    Parameters
    ----------
    flow : FlowMap or sequence of m FlowMaps
        Segment flow `flow(x, param) -> (Phi(x), dPhi/dx, dPhi/dparam)`; one callable is
        used for every segment (autonomous system, segment duration T / m). A flow
        with a method ``propagate(x, param) -> Phi(x)`` serves the residual without
        derivatives.
    n_state : int -- n, the state dimension
    n_segments : int -- m >= 1
    phase_conditions : sequence of PhaseCondition
    n_trivial : int, optional
        Multipliers at 1 forced by symmetry, excluded from the unstable count (default:
        the number of phase conditions).
    multiplier_tol : float
        |mu| > 1 + multiplier_tol counts as unstable [1]; it must exceed the flow map's
        integration error in the monodromy.
    record : callable (x0, param) -> dict[str, float], optional

    Examples
    --------
    >>> lin = lambda x, p: (0.5 * x, 0.5 * np.eye(1), np.zeros(1))
    >>> prob = ShootingProblem(lin, 1)
    >>> prob.residual(np.array([2.0]), 0.0)
    array([-1.])
    """

    def __init__(
        self,
        flow: FlowMap | Sequence[FlowMap],
        n_state: int,
        *,
        n_segments: int = 1,
        phase_conditions: Sequence[PhaseCondition] = (),
        n_trivial: int | None = None,
        multiplier_tol: float = 1e-6,
        record: Callable[[FloatArray, float], dict[str, float]] | None = None,
    ) -> None:
        if not isinstance(n_state, int | np.integer) or n_state < 1:
            raise ValueError(f"n_state={n_state!r} must be an integer >= 1")
        if not isinstance(n_segments, int | np.integer) or n_segments < 1:
            raise ValueError(f"n_segments={n_segments!r} must be an integer >= 1")
        flows = [flow] * n_segments if callable(flow) else list(flow)
        if len(flows) != n_segments or not all(callable(f) for f in flows):
            raise ValueError(
                f"flow must be a callable or {n_segments} callables, got {len(flows)}"
            )
        for pc in phase_conditions:
            if not isinstance(pc, PhaseCondition) or np.size(pc.normal) != n_state:
                raise ValueError(
                    f"phase condition {pc!r} is not a PhaseCondition of size {n_state}"
                )
        n_trivial = len(phase_conditions) if n_trivial is None else n_trivial
        if not 0 <= n_trivial <= n_state:
            raise ValueError(
                f"n_trivial={n_trivial!r} must be in [0, n_state={n_state}]"
            )
        if not multiplier_tol > 0:
            raise ValueError(f"multiplier_tol={multiplier_tol!r} must be > 0")
        self.flows = flows
        self.n_state = int(n_state)
        self.n_segments = int(n_segments)
        self.phase_conditions = tuple(phase_conditions)
        self.n_trivial = int(n_trivial)
        self.multiplier_tol = float(multiplier_tol)
        self.record_fn = record
        self.n_unknowns = self.n_segments * self.n_state + len(self.phase_conditions)
        self._cache_key: tuple[bytes, float] | None = None
        self._cache_value: list[FlowResult] = []
        self._state_key: tuple[bytes, float] | None = None
        self._state_value: list[FloatArray] = []
        self._stability_cache: dict[
            tuple[bytes, float], tuple[int, NDArray[np.complex128]]
        ] = {}

    # --- unknowns ---
    def segment_states(self, u: FloatArray) -> FloatArray:
        """(m, n) segment start states of the unknown vector u."""
        return np.asarray(u[: self.n_segments * self.n_state]).reshape(
            self.n_segments, self.n_state
        )

    def shifts(self, u: FloatArray) -> FloatArray:
        """(k,) unfolding unknowns sigma (zero at a solution)."""
        return np.asarray(u[self.n_segments * self.n_state :])

    def initial_unknowns(self, x0: FloatArray, param: float) -> FloatArray:
        """Build u from a start state: segment states by propagation, sigma = 0."""
        x = np.asarray(x0, dtype=float)
        if x.shape != (self.n_state,):
            raise ValueError(f"x0 has shape {x.shape}, expected ({self.n_state},)")
        states = [x]
        for flow in self.flows[:-1]:
            states.append(np.asarray(flow(states[-1], param)[0], dtype=float))
        return np.concatenate(states + [np.zeros(len(self.phase_conditions))])

    def _flows(self, u: FloatArray, param: float) -> list[FlowResult]:
        u = np.asarray(u, dtype=float)
        if u.shape != (self.n_unknowns,):
            raise ValueError(f"u has shape {u.shape}, expected ({self.n_unknowns},)")
        key = (u.tobytes(), float(param))
        if key != self._cache_key:
            results = []
            for flow, x in zip(self.flows, self.segment_states(u), strict=True):
                state, mono, dpar = flow(x, float(param))
                results.append(
                    FlowResult(
                        np.asarray(state, dtype=float).ravel(),
                        np.asarray(mono, dtype=float).reshape(
                            self.n_state, self.n_state
                        ),
                        np.asarray(dpar, dtype=float).ravel(),
                    )
                )
            self._cache_key, self._cache_value = key, results
        return self._cache_value

    def _end_states(self, u: FloatArray, param: float) -> list[FloatArray]:
        """Segment end states; without derivatives when every flow has
        ``propagate(x, param) -> state`` (a residual then costs no sensitivities)."""
        u = np.asarray(u, dtype=float)
        key = (u.tobytes(), float(param))
        if key == self._cache_key:
            return [f.state for f in self._cache_value]
        if key == self._state_key:
            return self._state_value
        if not all(hasattr(f, "propagate") for f in self.flows):
            return [f.state for f in self._flows(u, param)]
        if u.shape != (self.n_unknowns,):
            raise ValueError(f"u has shape {u.shape}, expected ({self.n_unknowns},)")
        states = [
            np.asarray(flow.propagate(x, float(param)), dtype=float).ravel()
            for flow, x in zip(self.flows, self.segment_states(u), strict=True)
        ]
        self._state_key, self._state_value = key, states
        return states

    # --- ContinuationProblem ---
    def residual(self, u: FloatArray, param: float) -> FloatArray:
        ends = self._end_states(u, param)
        xs = self.segment_states(u)
        sigma = self.shifts(u)
        m = self.n_segments
        parts = [ends[j] - xs[(j + 1) % m] for j in range(m)]
        for s, pc in zip(sigma, self.phase_conditions, strict=True):
            parts[-1] = parts[-1] + s * pc.generator_vector(xs[0], param)
        phase = [
            float(np.dot(pc.normal, xs[0] - np.asarray(pc.reference, dtype=float)))
            for pc in self.phase_conditions
        ]
        return np.concatenate(parts + [np.asarray(phase, dtype=float)])

    def jacobian(self, u: FloatArray, param: float) -> FloatArray | sp.csc_matrix:
        """Block-cyclic Jacobian: dense for one segment, sparse CSC for several."""
        flows = self._flows(u, param)
        xs = self.segment_states(u)
        sigma = self.shifts(u)
        n, m, k = self.n_state, self.n_segments, len(self.phase_conditions)
        size = m + (1 if k else 0)
        blocks: list[list[Any]] = [[None] * size for _ in range(size)]
        for j in range(m):
            blocks[j][j] = sp.csc_matrix(flows[j].monodromy)
        for j in range(m):
            nxt = (j + 1) % m
            minus_eye = -sp.identity(n, format="csc")
            blocks[j][nxt] = (
                minus_eye if blocks[j][nxt] is None else blocks[j][nxt] + minus_eye
            )
        if k:
            gen_cols = np.zeros((n, k))
            for i, (s, pc) in enumerate(zip(sigma, self.phase_conditions, strict=True)):
                gen_cols[:, i] = pc.generator_vector(xs[0], param)
                gjac = pc.generator_jacobian()
                if gjac is not None and s != 0:
                    blocks[m - 1][0] = blocks[m - 1][0] + s * sp.csc_matrix(gjac)
            blocks[m - 1][m] = sp.csc_matrix(gen_cols)
            normals = [
                np.asarray(pc.normal, dtype=float) for pc in self.phase_conditions
            ]
            blocks[m][0] = sp.csc_matrix(np.array(normals))
            blocks[m][m] = sp.csc_matrix((k, k))
        jac = sp.bmat(blocks, format="csc")
        return jac.toarray() if m == 1 else jac

    def dresidual_dparam(self, u: FloatArray, param: float) -> FloatArray:
        flows = self._flows(u, param)
        return np.concatenate(
            [f.dparam for f in flows] + [np.zeros(len(self.phase_conditions))]
        )

    def inner(self, a: FloatArray, b: FloatArray) -> float:
        return float(np.dot(a, b))

    def record(self, u: FloatArray, param: float) -> dict[str, float]:
        out = (
            {}
            if self.record_fn is None
            else dict(self.record_fn(self.segment_states(u)[0], param))
        )
        for i, s in enumerate(self.shifts(u)):
            out[f"shift_{i}"] = float(s)
        return out

    # --- stability ---
    def monodromy(self, u: FloatArray, param: float) -> FloatArray:
        """(n, n) monodromy over the whole period, M_{m-1} ... M_0."""
        total = np.eye(self.n_state)
        for f in self._flows(u, param):
            total = f.monodromy @ total
        return total

    def stability(
        self, u: FloatArray, param: float
    ) -> tuple[int, NDArray[np.complex128]]:
        """Return (n_unstable, Floquet multipliers sorted by decreasing modulus).

        The `n_trivial` multipliers closest to 1 are excluded from the count. The last
        few results are kept (a point's record and its stability ask for the same
        eigenvalues).
        """
        key = (np.asarray(u, dtype=float).tobytes(), float(param))
        if key in self._stability_cache:
            return self._stability_cache[key]
        mult = np.linalg.eigvals(self.monodromy(u, param)).astype(complex)
        mult = mult[np.argsort(-np.abs(mult), kind="stable")]
        rest = nontrivial_multipliers(mult, self.n_trivial)
        out = int(np.sum(np.abs(rest) > 1.0 + self.multiplier_tol)), mult
        if len(self._stability_cache) >= _STABILITY_CACHE_SIZE:
            self._stability_cache.pop(next(iter(self._stability_cache)))
        self._stability_cache[key] = out
        return out

    def resonance_distance(self, u: FloatArray, param: float) -> float:
        """Return min |mu - 1| over the non-trivial Floquet multipliers [1].

        See :func:`resonance_distance`; the multipliers are :meth:`stability`'s.
        """
        return resonance_distance(self.stability(u, param)[1], self.n_trivial)


#: Stability results kept per ShootingProblem (oldest dropped first).
_STABILITY_CACHE_SIZE = 4


def nontrivial_multipliers(
    multipliers: NDArray[np.complex128], n_trivial: int
) -> NDArray[np.complex128]:
    """Return the multipliers without the `n_trivial` closest to 1 (those a symmetry
    forces: a phase shift along the orbit or the group, and its Jordan partners),
    in their order."""
    mult = np.asarray(multipliers, dtype=complex).ravel()
    if isinstance(n_trivial, bool) or not 0 <= n_trivial <= mult.size:
        raise ValueError(
            f"nontrivial_multipliers: n_trivial={n_trivial!r} must be in "
            f"[0, {mult.size}] (the number of multipliers)"
        )
    trivial = np.argsort(np.abs(mult - 1.0), kind="stable")[:n_trivial]
    return np.delete(mult, trivial)


def resonance_distance(multipliers: NDArray[np.complex128], n_trivial: int) -> float:
    """Return min |mu - 1| over the non-trivial multipliers [1] (NaN if none).

    A non-trivial multiplier at 1 makes the fixed-point problem Phi_T(x) - x = 0
    singular: a resonance (for a relative equilibrium turning at omega over
    T = 2 pi / omega, a rotating-frame frequency at an integer multiple of omega).
    Near one the fixed point responds to a residual in the resonant direction with a
    gain of about 1 / |mu - 1|. NaN multipliers (absent values) are ignored.

    Examples
    --------
    >>> round(resonance_distance(np.array([1.0, 1.0, 0.9 + 0.1j, 0.2]), 2), 12)
    0.141421356237
    """
    mult = np.asarray(multipliers, dtype=complex).ravel()
    mult = mult[np.isfinite(mult)]
    rest = nontrivial_multipliers(mult, min(n_trivial, mult.size))
    return float(np.min(np.abs(rest - 1.0))) if rest.size else math.nan


def forward_sensitivities(
    integrator: ca.Function,
    x0: FloatArray,
    param: FloatArray,
    seeds_x0: FloatArray,
    seeds_param: FloatArray,
    max_directions: int | None = 2,
) -> tuple[FloatArray, FloatArray]:
    """Return (xf, dxf) of a CasADi integrator with forward seeds, in batches.

    CasADi issue 4383 (casadi/casadi#4383) reports wrong CVODES Jacobians when three or
    more forward directions are requested jointly. With CasADi 3.8.2 its reproduction
    (x' = a (1 - t) + b t + c t) still gives 0.768, 0.232, 0.232 instead of 0.5 each
    through ``casadi.jacobian`` of the integrator call, while explicit forward seeds
    here give 0.5 (tested, also with all three seeds at once). Since the trigger is not
    understood, the default `max_directions=2` keeps every ``integrator.forward(k)``
    call at k <= 2, at the price of one nominal integration per batch (measured: about
    1.5x the time of one joint call for 40 states). `None` requests all directions at
    once: use it only after checking against finite differences for the system at hand.

    Parameters
    ----------
    integrator : casadi.Function from ``casadi.integrator`` (inputs x0, p; output xf)
    x0 : (n,) ndarray; param : (n_p,) ndarray
    seeds_x0 : (n, k) ndarray; seeds_param : (n_p, k) ndarray -- the k directions
    max_directions : int >= 1 or None

    Returns
    -------
    xf : (n_out,) ndarray; dxf : (n_out, k) ndarray -- d xf along each direction
    """
    if max_directions is not None and (
        not isinstance(max_directions, int) or max_directions < 1
    ):
        raise ValueError(
            f"max_directions={max_directions!r} must be an integer >= 1 or None"
        )
    seeds_x0 = np.atleast_2d(np.asarray(seeds_x0, dtype=float))
    seeds_param = np.atleast_2d(np.asarray(seeds_param, dtype=float))
    k = seeds_x0.shape[1]
    if seeds_param.shape[1] != k:
        raise ValueError(
            f"seeds_param has {seeds_param.shape[1]} directions, seeds_x0 {k}"
        )
    nominal = integrator(x0=x0, p=param)["xf"]
    if nominal.size2() != 1:
        raise ValueError(
            f"integrator output xf has {nominal.size2()} time points; "
            "give it one final time"
        )
    batch = k if max_directions is None else max_directions
    columns = []
    for start in range(0, k, batch):
        cols = slice(start, min(start + batch, k))
        width = cols.stop - cols.start
        fwd = integrator.forward(width)
        out = fwd(
            x0=x0,
            p=param,
            out_xf=nominal,
            fwd_x0=seeds_x0[:, cols],
            fwd_p=seeds_param[:, cols],
        )["fwd_xf"]
        columns.append(np.asarray(out, dtype=float).reshape(-1, width))
    return np.asarray(nominal, dtype=float).ravel(), np.hstack(columns)


class CasadiFlowMap:
    """Flow map of x' = f(x, param) over T(param) / n_segments, with sensitivities.

    The ODE is integrated on the scaled time tau in [0, 1], x' = (T(param) / m) f(x,
    param), so dPhi/dparam includes the dependence of the duration on param.

    Parameters
    ----------
    rhs : casadi.Function (x (n), param (1)) -> xdot (n)
    period : float, casadi.Function of param, or callable on a casadi MX scalar -> T [s]
    n_segments : int -- m; each call integrates over T / m
    plugin : {'cvodes', 'idas'}
    integrator_options : dict
        Passed to ``casadi.integrator``; defaults abstol = reltol = 1e-12, which keeps
        the monodromy accurate to about 1e-9 for unit-size states.
    max_directions : int or None -- forward directions per sensitivity call (issue 4383)

    Examples
    --------
    >>> x, p = ca.SX.sym("x"), ca.SX.sym("p")
    >>> flow = CasadiFlowMap(ca.Function("f", [x, p], [-p * x]), 1.0)
    >>> state, mono, dpar = flow(np.array([1.0]), 2.0)
    >>> bool(abs(mono[0, 0] - np.exp(-2.0)) < 1e-9)
    True
    """

    def __init__(
        self,
        rhs: ca.Function,
        period: float | ca.Function | Callable[[Any], Any],
        *,
        n_segments: int = 1,
        plugin: str = "cvodes",
        integrator_options: dict[str, Any] | None = None,
        max_directions: int | None = 2,
    ) -> None:
        if not isinstance(rhs, ca.Function) or rhs.n_in() != 2 or rhs.n_out() < 1:
            raise ValueError("rhs must be a casadi.Function (x, param) -> xdot")
        if plugin not in ("cvodes", "idas"):
            raise ValueError(f"plugin={plugin!r} is invalid; allowed: 'cvodes', 'idas'")
        if not isinstance(n_segments, int) or n_segments < 1:
            raise ValueError(f"n_segments={n_segments!r} must be an integer >= 1")
        if max_directions is not None and (
            not isinstance(max_directions, int) or max_directions < 1
        ):
            raise ValueError(f"max_directions={max_directions!r} must be >= 1 or None")
        if rhs.size1_in(1) * rhs.size2_in(1) != 1:
            raise ValueError("rhs's second input (param) must be a scalar")
        n = rhs.size1_in(0) * rhs.size2_in(0)
        x = ca.MX.sym("x", n)
        p = ca.MX.sym("param")
        if isinstance(period, ca.Function) or callable(period):
            duration = period(p)
        else:
            if not (
                isinstance(period, int | float) and period > 0 and math.isfinite(period)
            ):
                raise ValueError(
                    f"period={period!r} must be a positive number or a callable"
                )
            duration = float(period)
        ode = duration / n_segments * rhs(x, p)
        opts = {"abstol": 1e-12, "reltol": 1e-12}
        opts.update(integrator_options or {})
        self.integrator = ca.integrator(
            "flow", plugin, {"x": x, "p": p, "ode": ode}, 0.0, 1.0, opts
        )
        self.n_state = n
        self.max_directions = max_directions

    def __call__(self, x0: FloatArray, param: float) -> FlowResult:
        x0 = np.asarray(x0, dtype=float).ravel()
        if x0.shape != (self.n_state,):
            raise ValueError(f"x0 has shape {x0.shape}, expected ({self.n_state},)")
        n = self.n_state
        seeds_x = np.hstack([np.eye(n), np.zeros((n, 1))])
        seeds_p = np.hstack([np.zeros((1, n)), np.ones((1, 1))])
        xf, sens = forward_sensitivities(
            self.integrator,
            x0,
            np.array([float(param)]),
            seeds_x,
            seeds_p,
            self.max_directions,
        )
        return FlowResult(xf, sens[:, :n], sens[:, n])
