"""Verification of the time integrators and the driver against independent references.

References used below:
- closed-form solution of a forced, damped linear system x' = A x + B cos(Omega t):
  x(t) = x_p(t) + expm(A t) (x0 - x_p(0)), x_p = Re(X e^{i Omega t}),
  (i Omega I - A) X = B (variation of constants; scipy.linalg.expm is independent code);
- Chung & Hulbert (1993) eqs. (17), (25): parameters and spectral radius rho_inf at
  omega h -> infinity;
- Hairer, Wanner, Solving ODEs II, Sec. IV.2: RK4's stability interval on the imaginary
  axis is |lambda h| <= 2 sqrt(2) (|R(iy)|^2 = 1 - y^6/72 + y^8/576);
- energy of a conservative system is a first integral; the trapezoidal rule (rho_inf = 1)
  is conjugate to the symplectic midpoint rule, so its energy error stays bounded, O(h^2)
  (Hairer, Lubich, Wanner, Geometric Numerical Integration, Thm. VI.8.5 and Sec. IX.8).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse as sp

from ancf_core.solvers.errors import (
    NewtonDidNotConverge,
    SolutionBlewUp,
    StepSizeCollapsed,
)
from ancf_core.solvers.integrators import (
    ExplicitRungeKutta,
    GeneralizedAlpha,
    NewtonOptions,
    StepControlOptions,
    Sundials,
)
from ancf_core.solvers.protocol import MechanicalSystem
from ancf_core.solvers.simulate import iter_steps, simulate


# ---------------------------------------------------------------------------------------
# Toy systems implementing the full MechanicalSystem protocol
# ---------------------------------------------------------------------------------------
class LinearSystem:
    """M q'' + C q' + K q = F0 cos(Omega t); p = (Omega,)."""

    def __init__(self, M, C, K, F0, Omega, q0, v0):
        self.M = sp.csc_matrix(M)
        self.C = sp.csc_matrix(C)
        self.K = sp.csc_matrix(K)
        self.F0 = np.asarray(F0, dtype=float)
        self.Omega = float(Omega)
        self.q0 = np.asarray(q0, dtype=float)
        self.v0 = np.asarray(v0, dtype=float)
        self.n_dof = self.M.shape[0]

    def mass_matrix(self):
        return self.M

    def force(self, q, v, t):
        return self.F0 * np.cos(self.Omega * t) - self.K @ q - self.C @ v

    def force_jacobians(self, q, v, t):
        return self.K, self.C

    def initial_state(self):
        return self.q0.copy(), self.v0.copy()

    def force_function(self):
        n = self.n_dof
        q, v = ca.SX.sym("q", n), ca.SX.sym("v", n)
        t, p = ca.SX.sym("t"), ca.SX.sym("p", 1)
        f = (
            ca.DM(self.F0) * ca.cos(p[0] * t)
            - ca.mtimes(ca.DM(self.K), q)
            - ca.mtimes(ca.DM(self.C), v)
        )
        return ca.Function("f", [q, v, t, p], [f], ["q", "v", "t", "p"], ["f"])

    def parameter_vector(self):
        return np.array([self.Omega])

    def energies(self, q, v, t):
        return {"kinetic": 0.5 * v @ (self.M @ v), "strain": 0.5 * q @ (self.K @ q)}

    def exact(self, t):
        """Closed form (q, v) at times t (variation of constants, see module doc)."""
        n = self.n_dof
        Minv = np.linalg.inv(self.M.toarray())
        A = np.block(
            [[np.zeros((n, n)), np.eye(n)], [-Minv @ self.K.toarray(), -Minv @ self.C.toarray()]]
        )
        B = np.concatenate([np.zeros(n), Minv @ self.F0])
        X = np.linalg.solve(1j * self.Omega * np.eye(2 * n) - A, B)
        x0 = np.concatenate([self.q0, self.v0])
        out = []
        for tk in np.atleast_1d(t):
            xp = np.real(X * np.exp(1j * self.Omega * tk))
            xh = sla.expm(A * tk) @ (x0 - np.real(X))
            out.append(xp + xh)
        out = np.array(out)
        return out[:, :n], out[:, n:]


def two_dof_system(damped=True):
    """Two masses, two springs (wall-m1-m2), light damping, harmonic force on m2."""
    M = np.diag([1.0, 2.0])
    K = np.array([[30.0, -10.0], [-10.0, 10.0]])
    C = 0.02 * M + 0.002 * K if damped else np.zeros((2, 2))
    return LinearSystem(M, C, K, [0.0, 1.5], 2.3, [0.1, -0.2], [0.0, 0.5])


def oscillator(omega, zeta=0.0):
    """1-DOF oscillator q'' + 2 zeta omega q' + omega^2 q = 0, q0 = 1."""
    return LinearSystem(
        [[1.0]], [[2 * zeta * omega]], [[omega**2]], [0.0], 0.0, [1.0], [0.0]
    )


class DuffingChain:
    """Chain wall-m-m-...-m of hardening springs s(d) = k1 d + k3 d^3 (d elongation).

    Optional force u_end on the last mass through force_function_with_input.
    """

    def __init__(self, n=4, m=1.0, k1=20.0, k3=400.0, amplitude=0.3):
        self.n_dof = n
        self.m, self.k1, self.k3 = m, k1, k3
        self.q0 = amplitude * np.sin(np.pi * np.arange(1, n + 1) / (2 * n))
        self.v0 = np.zeros(n)

    def _d(self, q):
        return np.diff(np.concatenate([[0.0], q]))

    def mass_matrix(self):
        return sp.csc_matrix(self.m * sp.identity(self.n_dof))

    def force(self, q, v, t):
        d = self._d(q)
        s = self.k1 * d + self.k3 * d**3
        f = -s.copy()
        f[:-1] += s[1:]
        return f

    def force_jacobians(self, q, v, t):
        d = self._d(q)
        ks = self.k1 + 3 * self.k3 * d**2
        n = self.n_dof
        main = ks.copy()
        main[:-1] += ks[1:]
        off = -ks[1:]
        K = sp.diags([main, off, off], [0, 1, -1], format="csc")
        return K, sp.csc_matrix((n, n))

    def initial_state(self):
        return self.q0.copy(), self.v0.copy()

    def _symbolic(self, q, p):
        n = self.n_dof
        d = ca.vertcat(q[0], q[1:] - q[:-1])
        s = p[0] * d + p[1] * d**3
        return -s + ca.vertcat(s[1:], 0)

    def force_function(self):
        n = self.n_dof
        q, v = ca.SX.sym("q", n), ca.SX.sym("v", n)
        t, p = ca.SX.sym("t"), ca.SX.sym("p", 2)
        return ca.Function("f", [q, v, t, p], [self._symbolic(q, p)], ["q", "v", "t", "p"], ["f"])

    def force_function_with_input(self):
        """'f'(q, v, t, p, u): u (1) is a force on the last mass."""
        n = self.n_dof
        q, v = ca.SX.sym("q", n), ca.SX.sym("v", n)
        t, p, u = ca.SX.sym("t"), ca.SX.sym("p", 2), ca.SX.sym("u", 1)
        f = self._symbolic(q, p) + ca.vertcat(ca.DM.zeros(n - 1), u[0] * ca.cos(3 * t))
        return ca.Function("f", [q, v, t, p, u], [f], ["q", "v", "t", "p", "u"], ["f"])

    def parameter_vector(self):
        return np.array([self.k1, self.k3])

    def energies(self, q, v, t):
        d = self._d(q)
        return {
            "kinetic": 0.5 * self.m * float(v @ v),
            "strain": float(np.sum(0.5 * self.k1 * d**2 + 0.25 * self.k3 * d**4)),
        }


class FailingSystem(DuffingChain):
    """A Duffing chain whose force turns NaN after t_fail (a model that breaks)."""

    def __init__(self, t_fail):
        super().__init__()
        self.t_fail = t_fail

    def force(self, q, v, t):
        f = super().force(q, v, t)
        return f * np.nan if t > self.t_fail else f


def total_energy(system, q, v):
    return sum(system.energies(q, v, 0.0).values())


def test_toy_systems_satisfy_protocol():
    # the contract: force == force_function(q, v, t, p) numerically
    rng = np.random.default_rng(0)
    for system in (two_dof_system(), DuffingChain()):
        assert isinstance(system, MechanicalSystem)
        q, v = rng.normal(size=system.n_dof), rng.normal(size=system.n_dof)
        f_sym = np.array(system.force_function()(q, v, 0.7, system.parameter_vector())).ravel()
        np.testing.assert_allclose(system.force(q, v, 0.7), f_sym, rtol=1e-13, atol=1e-13)
        # K = -df/dq against central differences (step 1e-6: error O(1e-12 k3))
        K, _ = system.force_jacobians(q, v, 0.7)
        eps = 1e-6
        K_fd = np.column_stack(
            [
                -(system.force(q + eps * e, v, 0.7) - system.force(q - eps * e, v, 0.7)) / (2 * eps)
                for e in np.eye(system.n_dof)
            ]
        )
        np.testing.assert_allclose(K.toarray(), K_fd, rtol=1e-7, atol=1e-6)
