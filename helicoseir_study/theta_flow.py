"""One-leg theta-method flow maps of M a = f(q, v; param), exact discrete sensitivities.

Shooting needs Phi_T(x0; param) together with its monodromy dPhi/dx0 and dPhi/dparam.
Here Phi_T is the one-leg theta-method x1 = x0 + h F(x_theta), x_theta = (1 - theta) x0
+ theta x1, over n steps of h = T(param) / n, applied to the first-order form
x = (q, v).  In second-order form each step solves, for q1,

    G(q1) = M (v1 - v0) - h f(q_theta, v_theta) = 0,
    v_theta = (q1 - q0) / h,  v1 = (v_theta - (1 - theta) v0) / theta,
    q_theta = (1 - theta) q0 + theta q1,

by Newton on dG/dq1 = M / (theta h) + theta h K + C (K = -df/dq, C = -df/dv at
x_theta), and its derivatives follow from the implicit function theorem with the same
factorization:

    dG/dq0 = -M / (theta h) + (1 - theta) h K - C,   dG/dv0 = -M / theta,
    dG/dh = -M (q1 - q0) / (theta h^2) - f - C (q1 - q0) / h,   dG/dparam = -h df/dp.

These are the exact derivatives of the discrete map, so Newton on Phi - x0 converges
quadratically and the monodromy agrees with finite differences to round-off.

theta = 1 (backward Euler) for equilibria in a rotating frame: the fixed points of the
map are exactly f(q, 0) = 0 for any T; a mode with eigenvalue lambda has the multiplier
(1 - lambda h)^-n, of modulus > 1 iff |1 - lambda h| < 1 (for |lambda| h < 2: iff
Re lambda > 0), so stability is classified as by the ODE, and neutral modes get
|mu| < 1: Phi - I stays regular away from the genuine zero eigenvalues, where an
accurate integrator over a finite T meets multipliers at 1 whenever |lambda| T is a
multiple of 2 pi.  theta = 1/2 (implicit midpoint: symplectic, second order, no
numerical damping) suits periodic orbits of non-stiff systems; on the stiff chain in the
inertial frame (axial modes at |lambda| h >> 1) its Newton steps fail after a few
dozen steps (tried for the whirl with T = 2 pi / omega), so the chain uses theta = 1.

This module knows nothing about chains; it takes callables.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from helicoseir_study.shooting import FlowResult

FloatArray = NDArray[np.float64]
Period = float | Callable[[float], tuple[float, float]]


class FlowDidNotConverge(RuntimeError):
    """Newton in a step of a flow map did not converge."""


def period_at(period: Period, param: float, owner: str) -> tuple[float, float]:
    """Return (T, dT/dparam) of a constant or callable period [s, s / param-unit].

    Raises ValueError (naming ``owner``) if T is not finite and > 0.
    """
    if callable(period):
        T, dT = period(param)
        T, dT = float(T), float(dT)
    else:
        T, dT = float(period), 0.0
    if not (math.isfinite(T) and T > 0 and math.isfinite(dT)):
        raise ValueError(
            f"{owner}: period({param!r}) gave T={T!r}, dT={dT!r}; T must be finite "
            "and > 0"
        )
    return T, dT


class ThetaFlow:
    """Theta-method flow map over T(param) in n steps, with exact sensitivities.

    Parameters
    ----------
    M : sparse (n, n) -- constant mass matrix
    force : callable (q, v, param) -> (n,) -- f with M a = f
    jacobians : callable (q, v, param) -> (K, C) = (-df/dq, -df/dv), sparse
    dforce_dparam : callable (q, v, param) -> (n,)
    period : float [s], or callable param -> (T, dT/dparam)
    n_steps : int -- >= 1
    theta : float -- in [1/2, 1]: 1 backward Euler, 1/2 implicit midpoint
    max_iter : int -- Newton iterations per step

    Examples
    --------
    >>> import scipy.sparse as sp
    >>> flow = ThetaFlow(sp.identity(1), lambda q, v, p: -q, lambda q, v, p: (
    ...     sp.identity(1), sp.csc_matrix((1, 1))), lambda q, v, p: 0 * q, 1.0, 1)
    >>> [round(float(x), 12) for x in flow(np.array([1.0, 0.0]), 0.0).state]
    [0.5, -0.5]
    """

    def __init__(
        self,
        M: sp.spmatrix,
        force: Callable[[FloatArray, FloatArray, float], FloatArray],
        jacobians: Callable[[FloatArray, FloatArray, float], tuple],
        dforce_dparam: Callable[[FloatArray, FloatArray, float], FloatArray],
        period: Period,
        n_steps: int = 8,
        theta: float = 1.0,
        max_iter: int = 25,
    ) -> None:
        if not callable(period) and not (np.isfinite(period) and period > 0):
            raise ValueError(f"ThetaFlow: period must be > 0, got {period!r}")
        if isinstance(n_steps, bool) or not isinstance(n_steps, int) or n_steps < 1:
            raise ValueError(f"ThetaFlow: n_steps must be >= 1, got {n_steps!r}")
        if not 0.5 <= theta <= 1.0:
            raise ValueError(f"ThetaFlow: theta must be in [0.5, 1], got {theta!r}")
        self.M = sp.csc_matrix(M)
        self.n = self.M.shape[0]
        self.force = force
        self.jacobians = jacobians
        self.dforce_dparam = dforce_dparam
        self.period = period
        self.n_steps = int(n_steps)
        self.theta = float(theta)
        self.max_iter = int(max_iter)

    def duration(self, param: float) -> tuple[float, float]:
        """Return (T, dT/dparam) [s, s / param-unit]."""
        return period_at(self.period, param, "ThetaFlow")

    def step(self, q0: FloatArray, v0: FloatArray, param: float, h: float):
        """Return (q1, v1, q_theta, v_theta, LU of dG/dq1, K, C) of one step."""
        M, th = self.M, self.theta
        q1 = q0 + h * v0
        scale = 1.0 + float(np.linalg.norm(q0)) + h * float(np.linalg.norm(v0))
        previous = np.inf
        for _ in range(self.max_iter):
            vt = (q1 - q0) / h
            qt = (1.0 - th) * q0 + th * q1
            G = M @ ((vt - v0) / th) - h * self.force(qt, vt, param)
            K, C = self.jacobians(qt, vt, param)
            lu = spla.splu(sp.csc_matrix(M / (th * h) + th * h * K + C))
            dq = lu.solve(-G)
            q1 = q1 + dq
            # Increment test: the residual's round-off floor is eps |K| h |q|, far
            # above eps |G| for stiff chains, while the increment converges
            # quadratically down to its own floor (eps cond(A) |q|, up to ~1e-11 |q|
            # with EA / EI = 1e8): stop there when it no longer halves.
            size = float(np.linalg.norm(dq))
            if size <= 1e-12 * scale or (
                size <= 1e-9 * scale and size > 0.5 * previous
            ):
                vt = (q1 - q0) / h
                qt = (1.0 - th) * q0 + th * q1
                K, C = self.jacobians(qt, vt, param)
                lu = spla.splu(sp.csc_matrix(M / (th * h) + th * h * K + C))
                v1 = (vt - (1.0 - th) * v0) / th
                return q1, v1, qt, vt, lu, sp.csc_matrix(K), sp.csc_matrix(C)
            if not np.all(np.isfinite(q1)):
                break
            previous = size
        raise FlowDidNotConverge(
            f"theta-method step did not converge at param={param:.6g}"
        )

    def __call__(self, x0: FloatArray, param: float) -> FlowResult:
        """Return Phi_T(x0), dPhi/dx0 and dPhi/dparam."""
        n, M, th = self.n, self.M, self.theta
        x0 = np.asarray(x0, dtype=float).ravel()
        if x0.shape != (2 * n,):
            raise ValueError(f"x0 has shape {x0.shape}, expected ({2 * n},)")
        T, dT = self.duration(param)
        h, dh = T / self.n_steps, dT / self.n_steps
        q, v = x0[:n].copy(), x0[n:].copy()
        S = np.eye(2 * n)  # d(q, v)/dx0
        s_par = np.zeros(2 * n)
        Md = M.toarray()
        for _ in range(self.n_steps):
            q1, v1, qt, vt, lu, K, C = self.step(q, v, param, h)
            Kd, Cd = K.toarray(), C.toarray()
            dG_dq0 = -Md / (th * h) + (1.0 - th) * h * Kd - Cd
            dG_dv0 = -Md / th
            dq = q1 - q
            dG_dh = -(M @ dq) / (th * h * h) - self.force(qt, vt, param) - C @ dq / h
            dG_dp = -h * self.dforce_dparam(qt, vt, param) + dG_dh * dh
            Sq, Sv = S[:n], S[n:]
            dq1 = -lu.solve(dG_dq0 @ Sq + dG_dv0 @ Sv)
            dq1_dp = -lu.solve(dG_dq0 @ s_par[:n] + dG_dv0 @ s_par[n:] + dG_dp)
            # v1 = ((q1 - q0) / h - (1 - theta) v0) / theta
            dv1 = ((dq1 - Sq) / h - (1.0 - th) * Sv) / th
            dv1_dp = (
                (dq1_dp - s_par[:n]) / h - dq * dh / (h * h) - (1.0 - th) * s_par[n:]
            ) / th
            S = np.vstack([dq1, dv1])
            s_par = np.concatenate([dq1_dp, dv1_dp])
            q, v = q1, v1
        return FlowResult(np.concatenate([q, v]), S, s_par)
