"""The compiled engine's flow map (``ancf_core.solvers.engine.flow``) and references.

References:
- a linear system: one generalized-alpha step is the linear map x1 = A x0, A = L^-1 R
  from the scheme's four equations ([CH93] eqs. (17), (25), the Arnold-Bruls form of
  alpha_scheme.py) written out and solved here with NumPy, independently of the
  generated code, the Newton iteration and the propagated sensitivities; the flow is
  A^N x0 and its monodromy A^N (to round-off: Newton converges in one iteration);
- central finite differences of the flow map itself (derivatives of the discrete map
  must agree with them to the truncation error plus the Newton noise, ~1e-8 here);
- the Python flow of helicoseir_study (AlphaFlow) is the second implementation on the
  chain: tests/helicoseir_study/test_inertial.py.

.. [CH93] J. Chung, G. M. Hulbert, J. Appl. Mech. 60 (1993) 371-375.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
import scipy.sparse as sp

from ancf_core.solvers.engine.flow import EngineFlow
from ancf_core.solvers.errors import NewtonDidNotConverge
from ancf_core.solvers.integrators.alpha_scheme import AlphaScheme


class LinearToy:
    """M a = -k K q - C v with p = [k] (a stiffness factor)."""

    def __init__(self) -> None:
        self.n_dof = 3
        self.M = np.diag([1.0, 2.0, 0.5])
        self.K = np.array([[4.0, -1.0, 0.0], [-1.0, 3.0, -1.0], [0.0, -1.0, 2.0]])
        self.C = np.array([[0.1, 0.0, 0.0], [0.0, 0.05, 0.02], [0.0, -0.02, 0.0]])

    def mass_matrix(self):
        return sp.csc_matrix(self.M)

    def parameter_vector(self):
        return np.array([1.0])

    def force_function(self):
        q, v = ca.SX.sym("q", 3), ca.SX.sym("v", 3)
        t, p = ca.SX.sym("t"), ca.SX.sym("p", 1)
        f = -p[0] * ca.mtimes(ca.DM(self.K), q) - ca.mtimes(ca.DM(self.C), v)
        return ca.Function("f", [q, v, t, p], [f], ["q", "v", "t", "p"], ["f"])

    def step_matrix(self, scheme: AlphaScheme, h: float, k: float) -> np.ndarray:
        """A with (q1, v1, a1, abar1) = A (q, v, a, abar): the scheme solved densely."""
        n, am, af = 3, scheme.alpha_m, scheme.alpha_f
        beta, gamma = scheme.beta, scheme.gamma
        eye, zero = np.eye(n), np.zeros((n, n))
        # unknowns y = (q1, v1, a1, abar1)
        L = np.block(
            [
                [eye, zero, zero, -h * h * beta * eye],
                [zero, eye, zero, -h * gamma * eye],
                [zero, zero, -(1.0 - af) * eye, (1.0 - am) * eye],
                [k * self.K, self.C, self.M, zero],
            ]
        )
        R = np.block(
            [
                [eye, h * eye, zero, h * h * (0.5 - beta) * eye],
                [zero, eye, zero, h * (1.0 - gamma) * eye],
                [zero, zero, af * eye, -am * eye],
                [zero, zero, zero, zero],
            ]
        )
        return np.linalg.solve(L, R)


class ForcedDuffing:
    """A 2-DOF Duffing chain forced at 3 rad/s: f depends on t and p = [k1, k3, F]."""

    n_dof = 2

    def mass_matrix(self):
        return sp.diags([1.0, 2.0]).tocsc()

    def parameter_vector(self):
        return np.array([4.0, 2.0, 0.7])

    def force_function(self):
        q, v = ca.SX.sym("q", 2), ca.SX.sym("v", 2)
        t, p = ca.SX.sym("t"), ca.SX.sym("p", 3)
        d = ca.vertcat(q[0], q[1] - q[0])
        s = p[0] * d + p[1] * d**3
        f = ca.vertcat(-s[0] + s[1], -s[1]) - 0.1 * v
        f[1] += p[2] * ca.cos(3.0 * t)
        return ca.Function("f", [q, v, t, p], [f], ["q", "v", "t", "p"], ["f"])


def test_linear_flow_is_the_scheme_matrix_power():
    toy = LinearToy()
    scheme = AlphaScheme(0.7)
    N = 16

    def period(k):  # param k enters both the force and the duration
        return 2.0 + 0.3 * k, 0.3

    def params(k):
        return np.array([k]), np.array([1.0])

    flow = EngineFlow(
        toy, scheme, N, period=period, parameters=params, acceleration_scale=0.01
    )
    rng = np.random.default_rng(4)
    x0 = rng.standard_normal(12)
    k = 1.3
    res = flow(x0, k)
    D = np.r_[np.ones(6), np.full(6, 0.01)]

    def reference(kk):
        A = toy.step_matrix(scheme, period(kk)[0] / N, kk)
        return D[:, None] * np.linalg.matrix_power(A, N) / D[None, :]

    ref = reference(k)
    # round-off of 16 dense steps on entries of order 1
    np.testing.assert_allclose(res.state, ref @ x0, rtol=0, atol=1e-11)
    np.testing.assert_allclose(res.monodromy, ref, rtol=0, atol=1e-11)
    # d(A^N x0)/dk by central differences of the dense reference: truncation
    # (1e-5)^2 |third derivative| ~ 1e-10
    eps = 1e-5
    fd = (reference(k + eps) @ x0 - reference(k - eps) @ x0) / (2.0 * eps)
    np.testing.assert_allclose(res.dparam, fd, rtol=0, atol=1e-8)


def test_nonlinear_time_dependent_flow_against_central_differences():
    toy = ForcedDuffing()
    p0 = toy.parameter_vector()

    def params(s):  # s scales the stiffnesses and the forcing amplitude
        return p0 * (1.0 + 0.2 * s), 0.2 * p0

    flow = EngineFlow(
        toy,
        AlphaScheme(0.6),
        24,
        period=lambda s: (1.5 + 0.1 * s, 0.1),
        parameters=params,
        t0=0.3,
        acceleration_scale=0.02,
    )
    x0 = flow.consistent_state(np.array([0.6, -0.2]), np.array([0.3, 0.5]), 0.4)
    x0 = x0 + 0.05 * np.random.default_rng(5).standard_normal(8)  # off the manifold
    s = 0.4
    res = flow(x0, s)
    np.testing.assert_allclose(res.state, flow.propagate(x0, s), rtol=0, atol=1e-14)
    eps = 1e-6
    fd = np.column_stack(
        [
            (flow.propagate(x0 + eps * e, s) - flow.propagate(x0 - eps * e, s))
            / (2 * eps)
            for e in np.eye(8)
        ]
    )
    # truncation eps^2 |Phi'''| ~ 1e-12; Newton noise 1e-13 |q| / eps ~ 1e-7 at most
    # (measured 5e-10)
    np.testing.assert_allclose(res.monodromy, fd, rtol=0, atol=1e-7)
    fdp = (flow.propagate(x0, s + eps) - flow.propagate(x0, s - eps)) / (2 * eps)
    np.testing.assert_allclose(res.dparam, fdp, rtol=0, atol=1e-7)
    # the work counters: one step's Newton plus a fresh tangent per step
    counters = flow.engine.counters()
    assert counters["failed_steps"] == 0
    assert counters["jacobian_evaluations"] >= counters["steps"]


def test_flow_failure_names_the_time():
    class Breaking(LinearToy):  # the force turns NaN after t = 1.2 s
        def force_function(self):
            q, v = ca.SX.sym("q", 3), ca.SX.sym("v", 3)
            t, p = ca.SX.sym("t"), ca.SX.sym("p", 1)
            f = -ca.sqrt(1.2 - t) * ca.mtimes(ca.DM(self.K), q)
            return ca.Function("f", [q, v, t, p], [f], ["q", "v", "t", "p"], ["f"])

    flow = EngineFlow(Breaking(), AlphaScheme(0.8), 4, period=2.0)
    with pytest.raises(NewtonDidNotConverge, match=r"step 3 of 4.*t = 1\.5 s") as info:
        flow(np.r_[np.ones(3), np.zeros(9)], 0.0)
    assert math.isclose(info.value.t, 1.5, rel_tol=1e-12)


def test_engine_flow_refuses_bad_input():
    toy = LinearToy()
    scheme = AlphaScheme(0.8)
    with pytest.raises(TypeError, match="scheme"):
        EngineFlow(toy, 0.8, 4, period=1.0)
    with pytest.raises(ValueError, match="n_steps"):
        EngineFlow(toy, scheme, 0, period=1.0)
    with pytest.raises(ValueError, match="period"):
        EngineFlow(toy, scheme, 4, period=-1.0)
    with pytest.raises(ValueError, match="acceleration_scale"):
        EngineFlow(toy, scheme, 4, period=1.0, acceleration_scale=0.0)
    flow = EngineFlow(
        toy,
        scheme,
        4,
        period=lambda s: (s, 1.0),
        parameters=lambda s: (np.ones(2), np.zeros(2)),
    )
    with pytest.raises(ValueError, match="shape"):
        flow(np.zeros(5), 1.0)
    with pytest.raises(ValueError, match="NaN"):
        flow(np.full(12, np.nan), 1.0)
    with pytest.raises(ValueError, match="T must be finite and > 0"):
        flow(np.zeros(12), -1.0)
    with pytest.raises(ValueError, match=r"parameters\(1.0\) gave shapes"):
        flow(np.zeros(12), 1.0)
