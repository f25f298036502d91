"""Generalized-alpha flow maps of M a = f(q, v; param), exact discrete sensitivities.

The flow map Phi(x0; param) of x = (q, v) over a duration T(param) in n steps of the
generalized-alpha method (Chung-Hulbert parameters from rho_inf, Arnold-Bruls form, the
same scheme as ``ancf_core.solvers.integrators.generalized_alpha``)::

    q1 = q + h v + h^2 (1/2 - beta) abar + h^2 beta abar1
    v1 = v + h (1 - gamma) abar + h gamma abar1
    (1 - alpha_m) abar1 + alpha_m abar = (1 - alpha_f) a1 + alpha_f a
    M a1 = f(q1, v1; param)

started from the consistent acceleration a0 = abar0 = M^-1 f(q0, v0; param).  The
coefficients, the predictor and the alpha recursion are those of the package's one
scheme, ``ancf_core.solvers.integrators.alpha_scheme.AlphaScheme``: q1 and v1 are
affine in a1 with dq1/da1 = 1/c_a and dv1/da1 = c_v/c_a (``iteration_coefficients``).
Each step is solved by Newton for a1 on M + K/c_a + C c_v/c_a (K = -df/dq, C =
-df/dv; the scheme's iteration matrix divided by c_a), and the tangent of
the whole map follows by the chain rule through every step with the factorization at
the converged iterate: the derivatives are those of the discrete map, so Newton on
Phi - x0 converges quadratically and the monodromy agrees with finite differences to
round-off.  Columns of the tangent: the 2 n state directions and the parameter.

Why this map for stiff periodic problems: it is second-order accurate for all of q, v,
a and damps the unresolved high frequencies (spectral radius rho_inf < 1 at h omega ->
infinity), so a few dozen steps per period suffice where the soft motion lives, while
the stiff modes (the chain's axial waves at |lambda| h >> 1) are damped instead of
being resolved (an explicit or a non-dissipative implicit scheme diverged there; CVODES
with 2 n forward sensitivities was too slow).  Its Floquet multipliers approach exp(s T)
of the resolved modes at second order.

This module knows nothing about chains; it takes callables.  It is the independent
Python implementation of the flow that the inertial shooting runs on the compiled
engine by default (``ancf_core.solvers.engine.flow.EngineFlow``, the same scheme and
state): its cross-check in tests/helicoseir_study/test_inertial.py, and the fallback
without a C compiler.

References
----------
Chung, Hulbert, J. Appl. Mech. 60 (1993) 371-375; Arnold, Bruls, Multibody Syst. Dyn.
18 (2007) 185-202 (the form above; second order in q, v and a).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray
from threadpoolctl import threadpool_limits

from ancf_core.solvers.integrators.alpha_scheme import AlphaScheme
from helicoseir_study.shooting import FlowResult
from helicoseir_study.theta_flow import FlowDidNotConverge, Period, period_at

FloatArray = NDArray[np.float64]


class AlphaFlow:
    """Generalized-alpha flow map over T(param) in n steps, with exact sensitivities.

    Parameters
    ----------
    M : sparse (n, n) -- constant, symmetric positive definite mass matrix
    force : callable (q, v, param) -> (n,) -- f with M a = f
    jacobians : callable (q, v, param) -> (K, C) = (-df/dq, -df/dv), sparse
    dforce_dparam : callable (q, v, param) -> (n,), or None when f does not depend on
        param (then param acts only through the duration)
    period : float [s], or callable param -> (T, dT/dparam)
    n_steps : int -- steps per call, >= 1
    rho_inf : float -- spectral radius at h omega -> infinity, in [0, 1)
    max_iter : int -- Newton iterations per step
    state : {"qv", "full"}
        The map's state x: "qv" = (q, v) with the consistent start a0 = abar0 =
        M^-1 f(q0, v0); "full" = (q, v, a, abar), the scheme's whole state (4 n), so
        the map is the exact N-fold step map and a fixed point is a periodic orbit of
        the scheme itself.  "full" is the robust choice for stiff systems: a
        perturbation of q0 that stretches a stiff member does not become an explicit
        acceleration kick in the first step (with "qv", a0 carries EA times the
        stretch into q1 through h^2 abar0).  Its monodromy has n zero multipliers
        (a is a function of q and v after one step) and n spurious ones of the
        scheme (modulus < 1).
    acceleration_scale : float -- c [s2]: "full" stores (q, v, c a, c abar), so that
        all four blocks are in position-like units (c ~ h^2 puts the accelerations'
        round-off, eps |K| |q| / m, at the level of the positions' own)

    Examples
    --------
    A harmonic oscillator over one period returns to its start at second order:

    >>> import scipy.sparse as sp
    >>> w = 2.0 * np.pi
    >>> flow = AlphaFlow(sp.identity(1), lambda q, v, p: -w * w * q,
    ...     lambda q, v, p: (w * w * sp.identity(1), sp.csc_matrix((1, 1))),
    ...     None, 1.0, n_steps=200, rho_inf=0.8)
    >>> x = flow(np.array([1.0, 0.0]), 0.0).state
    >>> bool(abs(x[0] - 1.0) < 1e-3 and abs(x[1]) < 0.05)
    True
    """

    def __init__(
        self,
        M: sp.spmatrix,
        force: Callable[[FloatArray, FloatArray, float], FloatArray],
        jacobians: Callable[[FloatArray, FloatArray, float], tuple],
        dforce_dparam: Callable[[FloatArray, FloatArray, float], FloatArray] | None,
        period: Period,
        n_steps: int = 64,
        rho_inf: float = 0.8,
        max_iter: int = 25,
        state: str = "qv",
        acceleration_scale: float = 1.0,
    ) -> None:
        if not callable(period) and not (
            isinstance(period, int | float) and math.isfinite(period) and period > 0
        ):
            raise ValueError(f"AlphaFlow: period must be > 0, got {period!r}")
        if isinstance(n_steps, bool) or not isinstance(n_steps, int) or n_steps < 1:
            raise ValueError(
                f"AlphaFlow: n_steps must be an integer >= 1, got {n_steps!r}"
            )
        if not (isinstance(rho_inf, int | float) and 0.0 <= rho_inf < 1.0):
            raise ValueError(f"AlphaFlow: rho_inf must be in [0, 1), got {rho_inf!r}")
        if isinstance(max_iter, bool) or not isinstance(max_iter, int) or max_iter < 1:
            raise ValueError(f"AlphaFlow: max_iter must be >= 1, got {max_iter!r}")
        if state not in ("qv", "full"):
            raise ValueError(f"AlphaFlow: state must be 'qv' or 'full', got {state!r}")
        self.state = state
        if not (
            isinstance(acceleration_scale, int | float)
            and math.isfinite(acceleration_scale)
            and acceleration_scale > 0
        ):
            raise ValueError(
                f"AlphaFlow: acceleration_scale must be > 0, got {acceleration_scale!r}"
            )
        self.acceleration_scale = float(acceleration_scale)
        self.M = sp.csc_matrix(M)
        if self.M.shape[0] != self.M.shape[1]:
            raise ValueError(f"AlphaFlow: M must be square, got shape {self.M.shape}")
        self.n = self.M.shape[0]
        self.force = force
        self.jacobians = jacobians
        self.dforce_dparam = dforce_dparam
        self.period = period
        self.n_steps = int(n_steps)
        self.rho_inf = float(rho_inf)
        self.max_iter = int(max_iter)
        # The scheme's coefficients, predictor and recursion: the one place that
        # defines them [CH93], [AB07].
        self.scheme = AlphaScheme(self.rho_inf)
        self._mass_lu = spla.splu(self.M)
        # Recent calls: (x0, param, accelerations a_k, their tangents), a first-order
        # predictor of every step for a nearby call (shooting Newton, FD); the nearest
        # of the last few is used (a rejected continuation step must not leave a far
        # predictor for the retry from the accepted point).
        self._history: list[tuple[FloatArray, float, list, list]] = []
        self.history_size = 3

    def duration(self, param: float) -> tuple[float, float]:
        """Return (T, dT/dparam) [s, s / param-unit]."""
        return period_at(self.period, param, "AlphaFlow")

    def _fparam(self, q: FloatArray, v: FloatArray, param: float) -> FloatArray | None:
        if self.dforce_dparam is None:
            return None
        return np.asarray(self.dforce_dparam(q, v, param), dtype=float)

    def _slopes(self, h: float) -> tuple[float, float]:
        """Return (dq1/da1, dv1/da1) of the scheme at step h [s2, s]."""
        c_a, c_v = self.scheme.iteration_coefficients(h)
        return 1.0 / c_a, c_v / c_a

    def _residual(self, a1, q_base, v_base, h, param):
        dq_da, dv_da = self._slopes(h)
        q1 = q_base + dq_da * a1
        v1 = v_base + dv_da * a1
        return q1, v1, self.M @ a1 - np.asarray(self.force(q1, v1, param), dtype=float)

    def _nearest(self, x0: FloatArray, param: float):
        """Return the recent call nearest to (x0, param) with the same step count."""
        best, best_dist = None, math.inf
        scale = float(np.max(np.abs(x0))) / max(abs(param), 1e-300)
        for entry in self._history:
            if len(entry[2]) != self.n_steps or entry[0].shape != x0.shape:
                continue
            dist = float(np.max(np.abs(x0 - entry[0]))) + scale * abs(param - entry[1])
            if dist < best_dist:
                best, best_dist = entry, dist
        return best

    def _tangent(self, q1, v1, param, h):
        """Return sparse K, C at (q1, v1) and the dense LU of the iteration matrix.

        The products with the dense sensitivity blocks use the sparse K and C (a
        banded FE tangent: ~15 entries a row), the factorization LAPACK.
        """
        K, C = self.jacobians(q1, v1, param)
        K, C = sp.csr_matrix(K), sp.csr_matrix(C)
        dq_da, dv_da = self._slopes(h)
        A = (self.M + dq_da * K + dv_da * C).toarray()
        return K, C, sla.lu_factor(A)

    def _solve_step(self, q, v, a, abar, param, h, guess=None):
        """Newton for a1 from ``guess`` (default a); return (q1, v1, a1, K, C, LU).

        Newton with a backtracking line search on max|r| (Armijo with halving, at most
        6 halvings): far from the solution a full step can compress the nearly
        inextensible chain into states where the tangent is indefinite.  Dense LAPACK
        factorizations: the sensitivities are dense n x (2 n + 1) blocks anyway.
        """
        # The predictor at a1 = 0: the parts of q1, v1 without a1 (affine in a1).
        q_base, v_base, _ = self.scheme.predict(q, v, a, abar, h, 0.0)
        dq_da, _ = self._slopes(h)
        a1 = a.copy() if guess is None else np.array(guess, dtype=float)
        q1, v1, r = self._residual(a1, q_base, v_base, h, param)
        scale = 1.0 + float(np.max(np.abs(q)))
        previous = math.inf
        for _ in range(self.max_iter):
            K, C, lu = self._tangent(q1, v1, param, h)
            da = sla.lu_solve(lu, -r, check_finite=False)
            if not np.all(np.isfinite(da)):
                break
            # Increment test in position units (d q1 = d a1 / c_a): the residual's
            # round-off floor eps |K| |q| lies far above eps |f| for stiff chains, while
            # the increment converges quadratically to its own floor; stop there.
            size = dq_da * float(np.max(np.abs(da)))
            if size <= 1e-12 * scale:
                # The tangent at the iterate before this last increment differs from
                # the one at the solution by O(size): keep it for the sensitivities.
                a1 = a1 + da
                q1, v1, _ = self._residual(a1, q_base, v_base, h, param)
                return q1, v1, a1, K, C, lu
            if size <= 1e-10 * scale and size > 0.25 * previous:
                a1 = a1 + da
                q1, v1, _ = self._residual(a1, q_base, v_base, h, param)
                K, C, lu = self._tangent(q1, v1, param, h)
                return q1, v1, a1, K, C, lu
            previous = size
            norm0 = float(np.max(np.abs(r)))
            lam = 1.0
            for _halving in range(7):
                a_try = a1 + lam * da
                q_try, v_try, r_try = self._residual(a_try, q_base, v_base, h, param)
                norm = float(np.max(np.abs(r_try)))
                # Near convergence the residual sits at its round-off floor: take the
                # full step when it is already small in position units.
                if norm <= (1.0 - 1e-4 * lam) * norm0 or size <= 1e-8 * scale:
                    break
                lam *= 0.5
            a1, q1, v1, r = a_try, q_try, v_try, r_try
        raise FlowDidNotConverge(
            f"generalized-alpha step (h={h:.4g} s) did not converge at "
            f"param={param:.6g}"
        )

    def __call__(self, x0: FloatArray, param: float) -> FlowResult:
        """Return Phi(x0), dPhi/dx0 and dPhi/dparam over T(param)."""
        # Small dense LAPACK calls (n ~ 10-200): multithreaded BLAS only adds
        # synchronization, 5x slower on a loaded 2-core machine (measured).
        with threadpool_limits(limits=1, user_api="blas"):
            return self._flow(x0, param)

    def _flow(self, x0: FloatArray, param: float) -> FlowResult:
        x0 = self._checked_state(x0)
        param = float(param)
        T, dT = self.duration(param)
        N = self.n_steps
        h, dh = T / N, dT / N
        scheme = self.scheme
        dq_da, dv_da = self._slopes(h)
        m = x0.size
        k = m + 1  # directions: the state, then the parameter
        q, v, a, abar, Sq, Sv, Sa, Sab = self._start(x0, param, k)
        e_par = np.zeros(k)
        e_par[-1] = 1.0
        a_prev = None
        last = self._nearest(x0, param)
        d = None
        if last is not None:
            d = np.concatenate([x0 - last[0], [param - last[1]]])
        accels: list[FloatArray] = []
        tangents: list[FloatArray] = []
        for step in range(N):
            q1, v1, a1, K, C, lu = self._predicted_step(
                q, v, a, abar, a_prev, param, h,
                None if last is None else last[2][step] + last[3][step] @ d,
            )
            a_prev = a
            # Parts of d q1, d v1 without d a1: the predictor is linear in (q, v, a,
            # abar), so it maps their derivatives too (h depends on param through T).
            Pq, Pv, _ = scheme.predict(Sq, Sv, Sa, Sab, h, 0.0)
            dq_h = v + 2.0 * (q1 - q - h * v) / h  # d q1 / d h at fixed a1
            dv_h = (v1 - v) / h
            Pq += np.outer(dq_h, e_par) * dh
            Pv += np.outer(dv_h, e_par) * dh
            rhs = -(K @ Pq)
            if C.nnz:
                rhs -= C @ Pv
            fp = self._fparam(q1, v1, param)
            if fp is not None:
                rhs[:, -1] += fp
            Sa1 = sla.lu_solve(lu, rhs, check_finite=False)
            Sq_new = Pq + dq_da * Sa1
            Sv_new = Pv + dv_da * Sa1
            Sab_new = scheme.abar_next(Sa, Sab, Sa1)
            abar = scheme.abar_next(a, abar, a1)
            q, v, a = q1, v1, a1
            Sq, Sv, Sa, Sab = Sq_new, Sv_new, Sa1, Sab_new
            accels.append(a1)
            tangents.append(Sa1)
        self._history.append((x0.copy(), param, accels, tangents))
        del self._history[: -self.history_size]
        c = self.acceleration_scale
        if self.state == "full":
            S = np.vstack([Sq, Sv, c * Sa, c * Sab])
            x = np.concatenate([q, v, c * a, c * abar])
        else:
            S = np.vstack([Sq, Sv])
            x = np.concatenate([q, v])
        return FlowResult(x, S[:, :m], S[:, -1])

    def _checked_state(self, x0: FloatArray) -> FloatArray:
        """Return x0 as a float vector of the map's state size, finite."""
        blocks = 2 if self.state == "qv" else 4
        x0 = np.asarray(x0, dtype=float).ravel()
        if x0.shape != (blocks * self.n,):
            raise ValueError(f"x0 has shape {x0.shape}, expected ({blocks * self.n},)")
        if not np.all(np.isfinite(x0)):
            raise ValueError("AlphaFlow: x0 contains NaN or inf")
        return x0

    def _start(self, x0: FloatArray, param: float, k: int) -> tuple[FloatArray, ...]:
        """Return the start (q, v, a, abar) and its sensitivities (Sq, Sv, Sa, Sab) to
        the k directions (the state, then the parameter)."""
        n = self.n
        q, v = x0[:n].copy(), x0[n : 2 * n].copy()
        Sq = np.zeros((n, k))
        Sv = np.zeros((n, k))
        Sq[:, :n] = np.eye(n)
        Sv[:, n : 2 * n] = np.eye(n)
        c = self.acceleration_scale
        if self.state == "full":
            a, abar = x0[2 * n : 3 * n] / c, x0[3 * n :] / c
            Sa = np.zeros((n, k))
            Sab = np.zeros((n, k))
            Sa[:, 2 * n : 3 * n] = np.eye(n) / c
            Sab[:, 3 * n : 4 * n] = np.eye(n) / c
        else:
            # Consistent start: a0 = abar0 = M^-1 f(q0, v0),
            # d a0 = M^-1 (-K dq - C dv + f_p dp).
            a = self._mass_lu.solve(np.asarray(self.force(q, v, param), dtype=float))
            K0, C0 = self.jacobians(q, v, param)
            rhs = -(sp.csc_matrix(K0) @ Sq) - (sp.csc_matrix(C0) @ Sv)
            fp = self._fparam(q, v, param)
            if fp is not None:
                rhs[:, -1] += fp
            Sa = self._mass_lu.solve(rhs)
            abar, Sab = a.copy(), Sa.copy()
        return q, v, a, abar, Sq, Sv, Sa, Sab

    def _predicted_step(self, q, v, a, abar, a_prev, param, h, remembered):
        """Solve one step, trying the predictors in turn; return _solve_step's result.

        Predictors: the previous call's step linearized in (x0, param) when there is
        one (``remembered``: Newton then needs one or two iterations), else the linear
        extrapolation of the acceleration (a rotating state's acceleration turns by
        omega h per step; a1 = a leaves an O(omega h) error that the stiff axial terms
        amplify into a poor Newton start), then a1 = a.
        """
        guesses = [None if a_prev is None else 2.0 * a - a_prev]
        if remembered is not None:
            guesses.insert(0, remembered)
        if a_prev is not None:
            guesses.append(None)  # a1 = a
        for i, guess in enumerate(guesses):
            try:
                return self._solve_step(q, v, a, abar, param, h, guess)
            except FlowDidNotConverge:
                if i == len(guesses) - 1:
                    raise
        raise AssertionError("unreachable: the last predictor re-raises")

    def consistent_state(
        self, q: FloatArray, v: FloatArray, param: float
    ) -> FloatArray:
        """Return the state for (q, v): (q, v) or (q, v, c a, c a), a = M^-1 f."""
        q = np.asarray(q, dtype=float).ravel()
        v = np.asarray(v, dtype=float).ravel()
        if q.shape != (self.n,) or v.shape != (self.n,):
            raise ValueError(
                f"q and v must have shape ({self.n},), got {q.shape}, {v.shape}"
            )
        if self.state == "qv":
            return np.concatenate([q, v])
        a = self._mass_lu.solve(np.asarray(self.force(q, v, float(param)), dtype=float))
        c = self.acceleration_scale
        return np.concatenate([q, v, c * a, c * a])
