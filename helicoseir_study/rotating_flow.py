"""A flow map with exact discrete sensitivities for M a = f(q, v; param): backward Euler.

Shooting needs Phi_T(x0; param) together with its monodromy dPhi/dx0 and dPhi/dparam.
Here Phi_T is the backward Euler map over n steps of h = T / n applied to the first-order
form x = (q, v); each step solves

    G(q1) = M (q1 - q0 - h v0) - h^2 f(q1, (q1 - q0) / h; param) = 0

by Newton on dG/dq1 = M + h^2 K + h C (K = -df/dq, C = -df/dv), and its derivatives
follow from the implicit function theorem with the same factorization:

    dq1/dq0 = A^-1 (M + h C),  dq1/dv0 = h A^-1 M,  dq1/dparam = h^2 A^-1 df/dparam,
    v1 = (q1 - q0) / h.

These are the exact derivatives of the discrete map, so Newton on Phi - x0 converges
quadratically and the monodromy agrees with finite differences to round-off.

Why backward Euler: the fixed points of the map are exactly the equilibria f(q, 0) = 0
for any T; a linear mode with eigenvalue lambda has the multiplier (1 - lambda h)^-n,
whose modulus exceeds 1 iff |1 - lambda h| < 1 (for |lambda| h < 2: iff Re lambda > 0),
so stability is classified as by the ODE, and neutral modes (imaginary lambda) get
|mu| = (1 + |lambda|^2 h^2)^(-n/2) < 1: Phi - I stays regular away from the genuine
zero eigenvalues, where the trapezoidal rule or an accurate integrator over a finite T
would meet multipliers at 1 whenever |lambda| T is a multiple of 2 pi.

This module knows nothing about chains; it takes callables.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from helicoseir_study.shooting import FlowResult

FloatArray = NDArray[np.float64]


class FlowDidNotConverge(RuntimeError):
    """Newton in a backward Euler step did not converge."""


class BackwardEulerFlow:
    """Backward Euler flow map over T in n steps, with exact sensitivities.

    Parameters
    ----------
    M : sparse (n, n) -- constant mass matrix
    force : callable (q, v, param) -> (n,) -- f with M a = f
    jacobians : callable (q, v, param) -> (K, C) = (-df/dq, -df/dv), sparse
    dforce_dparam : callable (q, v, param) -> (n,)
    period : float -- T [s], > 0
    n_steps : int -- >= 1
    max_iter : int -- Newton iterations per step
    """

    def __init__(
        self,
        M: sp.spmatrix,
        force: Callable[[FloatArray, FloatArray, float], FloatArray],
        jacobians: Callable[[FloatArray, FloatArray, float], tuple],
        dforce_dparam: Callable[[FloatArray, FloatArray, float], FloatArray],
        period: float,
        n_steps: int = 8,
        max_iter: int = 25,
    ) -> None:
        if not (np.isfinite(period) and period > 0):
            raise ValueError(f"BackwardEulerFlow: period must be > 0, got {period!r}")
        if isinstance(n_steps, bool) or not isinstance(n_steps, int) or n_steps < 1:
            raise ValueError(f"BackwardEulerFlow: n_steps must be >= 1, got {n_steps!r}")
        self.M = sp.csc_matrix(M)
        self.n = self.M.shape[0]
        self.force = force
        self.jacobians = jacobians
        self.dforce_dparam = dforce_dparam
        self.period = float(period)
        self.n_steps = int(n_steps)
        self.max_iter = int(max_iter)
        self.h = self.period / self.n_steps

    def step(
        self, q0: FloatArray, v0: FloatArray, param: float
    ) -> tuple[FloatArray, FloatArray, spla.SuperLU, sp.csc_matrix]:
        """Return (q1, v1, LU of dG/dq1, C) of one step."""
        h, M = self.h, self.M
        q1 = q0 + h * v0
        scale = 1.0 + float(np.linalg.norm(q0)) + h * float(np.linalg.norm(v0))
        previous = np.inf
        for _ in range(self.max_iter):
            v1 = (q1 - q0) / h
            G = M @ (q1 - q0 - h * v0) - h * h * self.force(q1, v1, param)
            K, C = self.jacobians(q1, v1, param)
            lu = spla.splu(sp.csc_matrix(M + h * h * K + h * C))
            dq = lu.solve(-G)
            q1 = q1 + dq
            # Increment test: the residual's round-off floor is eps |K| h^2 |q|, far
            # above eps |G| for stiff chains, while the increment converges
            # quadratically down to its own floor (eps cond(A) |q|, up to ~1e-11 |q|
            # with EA / EI = 1e8): stop there when it no longer halves.
            size = float(np.linalg.norm(dq))
            if size <= 1e-12 * scale or (size <= 1e-9 * scale and size > 0.5 * previous):
                v1 = (q1 - q0) / h
                K, C = self.jacobians(q1, v1, param)
                lu = spla.splu(sp.csc_matrix(M + h * h * K + h * C))
                return q1, v1, lu, sp.csc_matrix(C)
            if not np.all(np.isfinite(q1)):
                break
            previous = size
        raise FlowDidNotConverge(
            f"backward Euler step did not converge at param={param:.6g}"
        )

    def __call__(self, x0: FloatArray, param: float) -> FlowResult:
        """Return Phi_T(x0), dPhi/dx0 and dPhi/dparam."""
        n, h, M = self.n, self.h, self.M
        x0 = np.asarray(x0, dtype=float).ravel()
        if x0.shape != (2 * n,):
            raise ValueError(f"x0 has shape {x0.shape}, expected ({2 * n},)")
        q, v = x0[:n].copy(), x0[n:].copy()
        S = np.eye(2 * n)  # d(q, v)/dx0
        s_par = np.zeros(2 * n)
        Md = M.toarray()
        for _ in range(self.n_steps):
            q1, v1, lu, C = self.step(q, v, param)
            Sq, Sv = S[:n], S[n:]
            rhs = (Md + h * C.toarray()) @ Sq + h * (Md @ Sv)
            dq1 = lu.solve(rhs)
            dq1_dpar = lu.solve(
                (Md + h * C.toarray()) @ s_par[:n]
                + h * (Md @ s_par[n:])
                + h * h * self.dforce_dparam(q1, v1, param)
            )
            S = np.vstack([dq1, (dq1 - Sq) / h])
            s_par = np.concatenate([dq1_dpar, (dq1_dpar - s_par[:n]) / h])
            q, v = q1, v1
        return FlowResult(np.concatenate([q, v]), S, s_par)
