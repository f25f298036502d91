"""Generalized-alpha time integration (Chung-Hulbert) in the Arnold-Bruls form.

This module owns the generalized-alpha method for M a = f(q, v, t): its parameters from
the spectral radius at infinity, the Newton iteration on the sparse tangent, fixed-step
and error-controlled stepping. It does not own the loop over steps (``simulate.py``) nor
the symbolic, code-generable version of the same step (``step_codegen.py``).

Scheme (Arnold-Bruls form, with an acceleration-like variable abar)::

    q1 = q + h v + h^2 (1/2 - beta) abar + h^2 beta abar1
    v1 = v + h (1 - gamma) abar + h gamma abar1
    (1 - alpha_m) abar1 + alpha_m abar = (1 - alpha_f) a1 + alpha_f a
    M a1 = f(q1, v1, t + h)

The equation of motion holds exactly at t_{n+1}, so q, v and a are all second-order
accurate (the original Chung-Hulbert form, which weights the equation of motion at
t_{n+1-alpha_f}, gives a only first-order accurate a). abar_0 = a_0.

References
----------
.. [CH93] J. Chung, G. M. Hulbert, A time integration algorithm for structural dynamics
   with improved numerical dissipation: the generalized-alpha method, J. Appl. Mech. 60
   (1993) 371-375, eqs. (17), (25): alpha_m = (2 rho - 1)/(rho + 1),
   alpha_f = rho/(rho + 1), gamma = 1/2 - alpha_m + alpha_f,
   beta = (1 - alpha_m + alpha_f)^2 / 4.
.. [AB07] M. Arnold, O. Bruls, Convergence of the generalized-alpha scheme for
constrained
   mechanical systems, Multibody Syst. Dyn. 18 (2007) 185-202, eqs. (8)-(10).
.. [ZX91] O. C. Zienkiewicz, Y. M. Xie, A simple error estimator and adaptive time
   stepping procedure for dynamic analysis, Earthq. Eng. Struct. Dyn. 20 (1991) 871-887.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from ancf_core.solvers.integrators.alpha_scheme import AlphaScheme
from ancf_core.solvers.integrators.base import (
    AbstractIntegrator,
    IntegratorState,
    MassSolver,
    StepStatus,
)
from ancf_core.solvers.integrators.step_control import (
    StepControlOptions,
    error_norm,
    initial_step_size,
    propose_step,
)
from ancf_core.solvers.newton import NewtonOptions
from ancf_core.solvers.protocol import MechanicalSystem

# NewtonOptions lives in ancf_core.solvers.newton; re-exported here (the same class)
# for the callers that imported it from this module.
__all__ = ["GeneralizedAlpha", "GeneralizedAlphaState", "NewtonOptions"]

_EPS = np.finfo(float).eps
_Solution = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]


class TangentAssembler:
    """Assemble S = c_a M + c_v C + K fast when K and C keep their sparsity pattern.

    The union pattern of M, C and K is built once (without numerical cancellation)
    with the positions of each matrix's entries in it; later calls with the same
    patterns only scatter the data arrays, avoiding scipy's general sparse addition
    (which dominates the cost of a step for small and medium n). A changed pattern
    falls back to scipy.
    """

    def __init__(self, M: sp.csc_matrix) -> None:
        self._M = _canonical(M)
        self._key: tuple[bytes, bytes, bytes, bytes] | None = None

    def assemble(
        self, c_a: float, c_v: float, K: sp.spmatrix, C: sp.spmatrix
    ) -> sp.csc_matrix:
        """Return S = c_a M + c_v C + K as a CSC matrix."""
        K, C = _canonical(K), _canonical(C)
        key = (
            K.indptr.tobytes(),
            K.indices.tobytes(),
            C.indptr.tobytes(),
            C.indices.tobytes(),
        )
        if key != self._key:
            self._build_pattern(K, C)
            self._key = key
        data = self._S.data  # overwritten in place: splu copies what it factorizes
        data[:] = 0.0
        data[self._map_m] += c_a * self._M.data
        data[self._map_c] += c_v * C.data
        data[self._map_k] += K.data
        return self._S

    def _build_pattern(self, K: sp.csc_matrix, C: sp.csc_matrix) -> None:
        mats = [self._M, C, K]
        ones = [
            sp.csc_matrix((np.ones(m.nnz), m.indices, m.indptr), shape=m.shape)
            for m in mats
        ]
        pattern = _canonical(ones[0] + ones[1] + ones[2])
        self._S = sp.csc_matrix(
            (np.zeros(pattern.nnz), pattern.indices.copy(), pattern.indptr.copy()),
            shape=pattern.shape,
        )
        n_rows = pattern.shape[0]
        p_keys = _keys(pattern, n_rows)
        self._map_m, self._map_c, self._map_k = (
            np.searchsorted(p_keys, _keys(m, n_rows)) for m in mats
        )


def _canonical(A: sp.spmatrix) -> sp.csc_matrix:
    if not (sp.isspmatrix_csc(A) and A.dtype == np.float64):
        A = sp.csc_matrix(A, dtype=float)
    if not A.has_canonical_format:
        A = A.copy()
        A.sum_duplicates()
    return A


def _keys(A: sp.csc_matrix, n_rows: int) -> NDArray[np.int64]:
    cols = np.repeat(np.arange(A.shape[1], dtype=np.int64), np.diff(A.indptr))
    return cols * n_rows + A.indices.astype(np.int64)


@dataclass
class GeneralizedAlphaState(IntegratorState):
    """State of a generalized-alpha run: adds abar and the cached tangent."""

    abar: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    mass: MassSolver | None = None
    err_prev: float | None = None
    lu: Any = None
    lu_h: float = math.nan
    tangent: TangentAssembler | None = None
    s_max: float = 0.0  # max |entry| of the last iteration matrix (round-off floor)


@dataclass(frozen=True)
class GeneralizedAlpha(AbstractIntegrator):
    """Generalized-alpha method of [CH93] in the form of [AB07], second order.

    Parameters
    ----------
    rho_inf : float -- spectral radius at omega h -> infinity, in [0, 1] [1];
        1 is the undamped trapezoidal rule (Newmark average acceleration),
        0 annihilates the highest frequencies in one step
    newton : NewtonOptions -- Newton iteration (convergence test below)
    control : StepControlOptions -- error control (used when ``rtol`` is given)

    Notes
    -----
    Newton solves S dq = -(M a - f) with the tangent
    S = M (1 - alpha_m) / (beta h^2 (1 - alpha_f)) + C gamma / (beta h) + K
    (K = -df/dq, C = -df/dv) by sparse LU. Convergence needs both tests of
    ``newton``: the error left after the last increment, estimated as
    theta / (1 - theta) ||dq||_inf with theta the observed contraction rate
    (||dq||_inf itself at the first iteration), <= increment_atol + increment_rtol
    ||q||_inf; and the residual ||M a - f||_inf <= residual_atol + residual_rtol
    max(||f_pred||_inf, ||M a_n||_inf) (forces at the predictor set the scale); the
    residual test is waived once the increment is at round-off (10 eps ||q||), where no
    iteration can reduce it further. The adaptive step uses the local displacement
    error estimate e = c h^2 (a_{n+1} - a_n), c = 1/12 + (alpha_f - alpha_m)^2 / 4: the
    leading local error term of this scheme (by Taylor expansion with
    abar_n ~ a(t_n + (alpha_m - alpha_f) h)); for rho_inf = 1 it is the Zienkiewicz-Xie
    estimate (beta - 1/6) h^2 (a_{n+1} - a_n) of [ZX91]. PI control with exponent 1/3.

    Examples
    --------
    >>> ga = GeneralizedAlpha(rho_inf=0.5)
    >>> round(ga.alpha_m, 6), round(ga.alpha_f, 6), ga.order
    (0.0, 0.333333, 2)
    """

    name: ClassVar[str] = "generalized_alpha"

    rho_inf: float = 1.0
    newton: NewtonOptions = NewtonOptions()
    control: StepControlOptions = StepControlOptions()

    def __post_init__(self) -> None:
        AlphaScheme(self.rho_inf)  # validates rho_inf
        if not isinstance(self.newton, NewtonOptions):
            raise TypeError(f"newton={self.newton!r} must be a NewtonOptions")
        if not isinstance(self.control, StepControlOptions):
            raise TypeError(f"control={self.control!r} must be a StepControlOptions")

    # Parameters of [CH93] eqs. (17), (25): the one scheme of alpha_scheme.py
    @property
    def scheme(self) -> AlphaScheme:
        return AlphaScheme(self.rho_inf)

    @property
    def alpha_m(self) -> float:
        return self.scheme.alpha_m

    @property
    def alpha_f(self) -> float:
        return self.scheme.alpha_f

    @property
    def gamma(self) -> float:
        return self.scheme.gamma

    @property
    def beta(self) -> float:
        return self.scheme.beta

    @property
    def order(self) -> int:
        return 2

    @property
    def error_constant(self) -> float:
        """Return c of the local error estimate c h^2 (a_{n+1} - a_n) [1]."""
        return self.scheme.error_constant

    def init(
        self,
        system: MechanicalSystem,
        t0: float,
        q0: NDArray[np.float64],
        v0: NDArray[np.float64],
        *,
        t_end: float,
        dt: float | None = None,
        rtol: float | None = None,
        output_times: NDArray[np.float64] | None = None,
    ) -> GeneralizedAlphaState:
        """Return the initial state; a_0 = abar_0 = M^-1 f(q0, v0, t0)."""
        adaptive = self._check_step_request(dt, rtol, t0, t_end)
        mass = MassSolver(system.mass_matrix())
        q = np.array(q0, dtype=float)
        v = np.array(v0, dtype=float)
        a = mass.solve(system.force(q, v, t0))
        atol = self.control.resolve_atol(rtol) if adaptive else 0.0
        state = GeneralizedAlphaState(
            system=system,
            t=float(t0),
            q=q,
            v=v,
            a=a,
            h=0.0,
            adaptive=adaptive,
            rtol=float(rtol) if adaptive else 0.0,
            atol=atol,
            abar=a.copy(),
            mass=mass,
        )
        state.counters.rhs_evaluations += 1
        if dt is not None:
            state.h = float(dt)
        else:
            n = q.size

            def rhs(t: float, y: NDArray[np.float64]) -> NDArray[np.float64]:
                state.counters.rhs_evaluations += 1
                return np.concatenate(
                    [y[n:], mass.solve(system.force(y[:n], y[n:], t))]
                )

            y0 = np.concatenate([q, v])
            state.h = initial_step_size(
                rhs, t0, y0, np.concatenate([v, a]), 2, state.rtol, atol, t_end - t0
            )
        if adaptive:
            state.h = min(max(state.h, self.control.h_min), self.control.h_max)
        return state

    def step(self, state: IntegratorState, t_stop: float) -> StepStatus:
        """Advance by one accepted step ending at or before ``t_stop``."""
        assert isinstance(state, GeneralizedAlphaState)
        ctrl = self.control
        rejections = 0
        while True:
            remaining = t_stop - state.t
            h = state.h
            clipped = False
            if remaining <= h * (1.0 + 1e-9):
                # land on t_stop; also absorbs a round-off sliver left by t += h
                h, clipped = remaining, True
            outcome = self._solve_step(state, h)
            if isinstance(outcome, str):
                if not state.adaptive:
                    return StepStatus.failed("newton", state.t + h, outcome)
                state.counters.rejected_steps += 1
                rejections += 1
                state.h = h * 0.25
                if state.h < ctrl.h_min or rejections > ctrl.max_rejections:
                    return StepStatus.failed(
                        "step_size",
                        state.t,
                        f"step size collapsed at t = {state.t:.10g} s: "
                        f"h = {state.h:.3g} s "
                        f"(h_min = {ctrl.h_min:.3g} s) after {rejections} rejections; "
                        f"last: {outcome}",
                    )
                continue
            q1, v1, a1 = outcome
            h_next = state.h
            scheme = self.scheme
            if state.adaptive:
                e = scheme.local_error(h, state.a, a1)
                err = error_norm(e, state.q, q1, state.rtol, state.atol)
                if err > 1.0:
                    state.counters.rejected_steps += 1
                    rejections += 1
                    state.h = propose_step(h, err, None, 3, ctrl, accepted=False)
                    if state.h < ctrl.h_min or rejections > ctrl.max_rejections:
                        return StepStatus.failed(
                            "step_size",
                            state.t,
                            f"step size collapsed at t = {state.t:.10g} s: "
                            f"h = {state.h:.3g} s (h_min = {ctrl.h_min:.3g} s), error "
                            f"norm {err:.3g} after {rejections} rejections",
                        )
                    continue
                h_next = propose_step(h, err, state.err_prev, 3, ctrl, accepted=True)
                state.err_prev = err
                if clipped:
                    h_next = max(h_next, state.h)
            state.abar = scheme.abar_next(state.a, state.abar, a1)
            state.q, state.v, state.a = q1, v1, a1
            state.t = t_stop if clipped else state.t + h
            state.h = h_next
            state.counters.steps += 1
            return StepStatus.accepted(state.t)

    def _solve_step(self, state: GeneralizedAlphaState, h: float) -> _Solution | str:
        """Solve one step of size h by Newton; return (q1, v1, a1) or a failure message.

        Modified Newton that failed after starting on a tangent from an earlier step
        retries once from the predictor with a fresh tangent (refreshes during the
        failed attempt were taken at iterates the stale tangent had led astray), and
        then with full Newton, before the failure is reported (the order of engine.c).
        """
        modified = self.newton.modified
        same_h = abs(h - state.lu_h) <= 1e-10 * h  # round-off landing on t_stop
        stale = modified and state.lu is not None and same_h
        outcome, _ = self._newton(state, h, full=not modified)
        if isinstance(outcome, str) and stale:
            state.lu = None
            outcome, _ = self._newton(state, h, full=False)
        if isinstance(outcome, str) and modified:
            # last resort: a fresh tangent at every iteration (full Newton)
            state.lu = None
            outcome, _ = self._newton(state, h, full=True)
        return outcome

    def _newton(
        self, state: GeneralizedAlphaState, h: float, full: bool
    ) -> tuple[_Solution | str, bool]:
        """Solve for a1 from the predictor a1 = a_n; return (outcome, fresh tangent).

        ``full``: a fresh tangent at every iteration until the increment is within
        tolerance; otherwise modified Newton (``_refresh_tangent``).
        """
        opts = self.newton
        system = state.system
        assert state.mass is not None
        M = state.mass.M
        scheme = self.scheme
        t1 = state.t + h
        c_a, c_v = scheme.iteration_coefficients(h)  # da1/dq1, dv1/dq1
        # Predictor a1 = a_n: abar1 follows from the alpha recursion.
        a1 = state.a.copy()
        q1, v1, _ = scheme.predict(state.q, state.v, state.a, state.abar, h, a1)
        counters = state.counters
        fresh = False

        def fail(reason: str) -> tuple[str, bool]:
            state.lu = None
            return reason, fresh

        if full or not abs(h - state.lu_h) <= 1e-10 * h:
            state.lu = None
        inc_ok = False
        inc = inc_prev = math.inf
        r_scale = 0.0
        res = math.inf
        for k in range(opts.max_iterations + 1):
            f = system.force(q1, v1, t1)
            counters.rhs_evaluations += 1
            r = M @ a1 - f
            res = float(np.max(np.abs(r)))
            if not np.isfinite(res):
                return fail(
                    f"Newton did not converge at t = {t1:.10g} s (h = {h:.3g} s): "
                    f"non-finite residual at iteration {k}"
                )
            if k == 0:
                r_scale = max(
                    float(np.max(np.abs(f))), float(np.max(np.abs(M @ state.a)))
                )
            q_norm = float(np.max(np.abs(q1)))
            if inc_ok and self._converged(res, r_scale, inc, q_norm, state.s_max):
                return (q1, v1, a1), fresh
            if k == opts.max_iterations:
                break
            if state.lu is None:
                failure = self._factorize(state, q1, v1, t1, h)
                if failure is not None:
                    return fail(failure)
                fresh = True
            dq = -state.lu.solve(r)
            counters.newton_iterations += 1
            q1 = q1 + dq
            v1 = v1 + c_v * dq
            a1 = a1 + c_a * dq
            inc_prev, inc = inc, float(np.max(np.abs(dq)))
            if not np.isfinite(inc):
                return fail(
                    f"Newton did not converge at t = {t1:.10g} s (h = {h:.3g} s): "
                    f"non-finite increment at iteration {k}"
                )
            theta = inc / inc_prev if np.isfinite(inc_prev) and inc_prev > 0 else 0.0
            # error left after this increment: theta / (1 - theta) ||dq|| for an
            # iteration contracting at rate theta (Hairer & Wanner II, eq. IV.8.10);
            # the increment itself before a rate is known
            err_est = inc * theta / (1.0 - theta) if 0.0 < theta < 1.0 else inc
            inc_ok = err_est <= opts.increment_atol + opts.increment_rtol * q_norm
            self._refresh_tangent(state, full, theta, inc_ok)
            if fresh and k >= 3 and theta > 2.0 and inc > 1e3 * opts.increment_atol:
                return fail(
                    f"Newton did not converge at t = {t1:.10g} s (h = {h:.3g} s): "
                    f"diverging, increment {inc:.3g} grew by {theta:.3g} "
                    f"at iteration {k}"
                )
        return fail(
            f"Newton did not converge at t = {t1:.10g} s (h = {h:.3g} s) in "
            f"{opts.max_iterations} iterations: residual {res:.3g} "
            f"(scale {r_scale:.3g}), last increment {inc:.3g}"
        )

    def _converged(
        self, res: float, r_scale: float, inc: float, q_norm: float, s_max: float
    ) -> bool:
        """Whether an iterate whose increment is within tolerance is converged.

        Either the residual is small or the increment far (1e3x) below its tolerance.
        For stiff, light structures (steel wire: EA / l ~ 1e6 N/m, loads ~ mN) the
        residual's round-off floor eps |K| |q| exceeds residual_rtol |f|, while the
        increment shows that Newton has nothing left to correct. The floor is estimated
        as 1e3 eps max|S| |q| from the iteration matrix.
        """
        opts = self.newton
        inc_tol = opts.increment_atol + opts.increment_rtol * q_norm
        return (
            res <= opts.residual_atol + opts.residual_rtol * r_scale
            or res <= 1e3 * _EPS * s_max * q_norm
            or inc <= 10.0 * _EPS * q_norm
            or inc <= 1e-3 * inc_tol
        )

    def _factorize(
        self,
        state: GeneralizedAlphaState,
        q1: NDArray[np.float64],
        v1: NDArray[np.float64],
        t1: float,
        h: float,
    ) -> str | None:
        """Factorize the iteration matrix S at (q1, v1, t1) into ``state.lu``.

        Returns the failure message if S is singular, else None.
        """
        assert state.mass is not None
        c_a, c_v = self.scheme.iteration_coefficients(h)
        K, C = state.system.force_jacobians(q1, v1, t1)
        state.counters.jacobian_evaluations += 1
        if state.tangent is None:
            state.tangent = TangentAssembler(state.mass.M)
        S = state.tangent.assemble(c_a, c_v, K, C)
        state.s_max = float(abs(S).max()) if S.nnz else 0.0
        try:
            state.lu = spla.splu(S)
        except RuntimeError as exc:
            return (
                f"Newton did not converge at t = {t1:.10g} s (h = {h:.3g} s): "
                f"singular tangent ({exc})"
            )
        state.lu_h = h
        state.counters.factorizations += 1
        return None

    def _refresh_tangent(
        self, state: GeneralizedAlphaState, full: bool, theta: float, inc_ok: bool
    ) -> None:
        """Drop the factorized tangent when the next iteration needs a fresh one."""
        if not full:
            if theta > self.newton.contraction_limit:
                # slow: refresh at the next iteration (a stale tangent, or one
                # taken too far from the solution: then full Newton for the step)
                state.lu = None
        elif not inc_ok:
            # full Newton; once the increment is within tolerance a stale tangent
            # only perturbs the last (tiny) correction at second order
            state.lu = None
