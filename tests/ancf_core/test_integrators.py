"""Verification of the time integrators and the driver against independent references.

References used below:
- closed-form solution of a forced, damped linear system x' = A x + B cos(Omega t):
  x(t) = x_p(t) + expm(A t) (x0 - x_p(0)), x_p = Re(X e^{i Omega t}),
  (i Omega I - A) X = B (variation of constants; scipy.linalg.expm is independent code);
- Chung & Hulbert (1993) eqs. (17), (25): parameters and spectral radius rho_inf at
  omega h -> infinity;
- Hairer, Wanner, Solving ODEs II, Sec. IV.2: RK4's stability interval on the imaginary
  axis is |lambda h| <= 2 sqrt(2) (|R(iy)|^2 = 1 - y^6/72 + y^8/576);
- energy of a conservative system is a first integral; the trapezoidal rule (rho_inf =
1)
  is conjugate to the symplectic midpoint rule, so its energy error stays bounded,
  O(h^2)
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
    GeneratedGeneralizedAlpha,
    NewtonOptions,
    StepControlOptions,
    Sundials,
)
from ancf_core.solvers.protocol import MechanicalSystem
from ancf_core.solvers.simulate import iter_steps, simulate


# --------------------------------------------------------------------------------------
# -
# Toy systems implementing the full MechanicalSystem protocol
# --------------------------------------------------------------------------------------
# -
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
            [
                [np.zeros((n, n)), np.eye(n)],
                [-Minv @ self.K.toarray(), -Minv @ self.C.toarray()],
            ]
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
        # tridiagonal CSC built directly (column j holds rows j-1, j, j+1)
        data = np.zeros(3 * n - 2)
        data[0::3] = main
        data[1::3] = -ks[1:]  # row j+1 of column j
        data[2::3] = -ks[1:]  # row j of column j+1
        rows = np.zeros(3 * n - 2, dtype=np.int32)
        rows[0::3] = np.arange(n)
        rows[1::3] = np.arange(1, n)
        rows[2::3] = np.arange(n - 1)
        # reorder to column-major sorted rows
        cols = np.zeros(3 * n - 2, dtype=np.int32)
        cols[0::3] = np.arange(n)
        cols[1::3] = np.arange(n - 1)
        cols[2::3] = np.arange(1, n)
        order = np.lexsort((rows, cols))
        indptr = np.searchsorted(cols[order], np.arange(n + 1)).astype(np.int32)
        K = sp.csc_matrix((data[order], rows[order], indptr), shape=(n, n))
        return K, sp.csc_matrix((n, n))

    def initial_state(self):
        return self.q0.copy(), self.v0.copy()

    def _symbolic(self, q, p):
        d = ca.vertcat(q[0], q[1:] - q[:-1])
        s = p[0] * d + p[1] * d**3
        return -s + ca.vertcat(s[1:], 0)

    def force_function(self):
        n = self.n_dof
        q, v = ca.SX.sym("q", n), ca.SX.sym("v", n)
        t, p = ca.SX.sym("t"), ca.SX.sym("p", 2)
        return ca.Function(
            "f", [q, v, t, p], [self._symbolic(q, p)], ["q", "v", "t", "p"], ["f"]
        )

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
        f_sym = np.array(
            system.force_function()(q, v, 0.7, system.parameter_vector())
        ).ravel()
        np.testing.assert_allclose(
            system.force(q, v, 0.7), f_sym, rtol=1e-13, atol=1e-13
        )
        # K = -df/dq against central differences (step 1e-6: error O(1e-12 k3))
        K, _ = system.force_jacobians(q, v, 0.7)
        eps = 1e-6
        K_fd = np.column_stack(
            [
                -(system.force(q + eps * e, v, 0.7) - system.force(q - eps * e, v, 0.7))
                / (2 * eps)
                for e in np.eye(system.n_dof)
            ]
        )
        np.testing.assert_allclose(K.toarray(), K_fd, rtol=1e-7, atol=1e-6)


class Pendulum:
    """Mathematical pendulum in its minimal coordinate: m L^2 theta'' = -m g L sin."""

    n_dof = 1

    def __init__(self, m=1.0, L=1.0, g=9.81, theta0=2.0):
        self.m, self.L, self.g, self.theta0 = m, L, g, theta0

    def mass_matrix(self):
        return sp.csc_matrix([[self.m * self.L**2]])

    def force(self, q, v, t):
        return np.array([-self.m * self.g * self.L * np.sin(q[0])])

    def force_jacobians(self, q, v, t):
        data = np.array([self.m * self.g * self.L * np.cos(q[0])])
        K = sp.csc_matrix((data, np.array([0]), np.array([0, 1])), shape=(1, 1))
        return K, self._zero

    _zero = sp.csc_matrix((1, 1))

    def initial_state(self):
        return np.array([self.theta0]), np.array([0.0])

    def force_function(self):
        q, v, t, p = ca.SX.sym("q"), ca.SX.sym("v"), ca.SX.sym("t"), ca.SX.sym("p", 3)
        return ca.Function("f", [q, v, t, p], [-p[0] * p[2] * p[1] * ca.sin(q)])

    def parameter_vector(self):
        return np.array([self.m, self.L, self.g])

    def energies(self, q, v, t):
        return {
            "kinetic": 0.5 * self.m * self.L**2 * float(v[0] ** 2),
            "potential": -self.m * self.g * self.L * float(np.cos(q[0])),
        }


def fitted_slope(h, err):
    """Slope of log(err) against log(h) (np.polyfit, degree 1)."""
    return float(np.polyfit(np.log(h), np.log(err), 1)[0])


# --------------------------------------------------------------------------------------
# -
# Parameters and validation
# --------------------------------------------------------------------------------------
# -
@pytest.mark.parametrize(
    "rho, expected",
    [
        # [CH93] eqs. (17), (25) evaluated by hand
        (1.0, (0.5, 0.5, 0.5, 0.25)),
        (0.5, (0.0, 1 / 3, 5 / 6, 4 / 9)),
        (0.0, (-1.0, 0.0, 1.5, 1.0)),
    ],
)
def test_generalized_alpha_parameters(rho, expected):
    ga = GeneralizedAlpha(rho_inf=rho)
    got = (ga.alpha_m, ga.alpha_f, ga.gamma, ga.beta)
    np.testing.assert_allclose(got, expected, rtol=1e-14, atol=1e-15)


@pytest.mark.parametrize(
    "make, field",
    [
        (lambda: GeneralizedAlpha(rho_inf=1.5), "rho_inf"),
        (lambda: GeneralizedAlpha(rho_inf=-0.1), "rho_inf"),
        (lambda: NewtonOptions(max_iterations=0), "max_iterations"),
        (lambda: StepControlOptions(safety=1.5), "safety"),
        (lambda: StepControlOptions(h_min=-1.0), "h_min"),
        (lambda: ExplicitRungeKutta(method="euler"), "method"),
        (lambda: Sundials(method="radau"), "method"),
        (lambda: Sundials(max_order=7), "max_order"),
    ],
)
def test_options_validate(make, field):
    with pytest.raises(ValueError, match=field):
        make()


def test_driver_validates_requests():
    system = oscillator(1.0)
    with pytest.raises(ValueError, match="dt"):
        simulate(system, GeneralizedAlpha(), 1.0, dt=-0.1)
    with pytest.raises(ValueError, match="rtol"):
        simulate(system, ExplicitRungeKutta(method="rk4"), 1.0, rtol=1e-6)
    with pytest.raises(ValueError, match="rtol=None"):
        simulate(system, Sundials(), 1.0, dt=0.1)
    with pytest.raises(ValueError, match="t_end"):
        simulate(system, GeneralizedAlpha(), -1.0, dt=0.1)
    with pytest.raises(ValueError, match="output_times"):
        simulate(system, GeneralizedAlpha(), 1.0, dt=0.1, output_times=[0.5, 0.2])
    with pytest.raises(TypeError, match="MechanicalSystem"):
        simulate(object(), GeneralizedAlpha(), 1.0, dt=0.1)


# --------------------------------------------------------------------------------------
# -
# Orders on the forced, damped 2-DOF linear system (closed form)
# --------------------------------------------------------------------------------------
# -
T_ORDER = 1.0
FIXED_STEP_CASES = [
    # (integrator, coarsest h): h small enough to be asymptotic (omega_max h <= 0.12,
    # omega_max = 5.6 rad/s) and, for the 5th-order method, errors above round-off
    (GeneralizedAlpha(rho_inf=1.0), 0.02),
    (GeneralizedAlpha(rho_inf=0.8), 0.02),
    (GeneralizedAlpha(rho_inf=0.5), 0.02),
    (GeneralizedAlpha(rho_inf=0.0), 0.02),
    (GeneralizedAlpha(rho_inf=0.8, newton=NewtonOptions(modified=True)), 0.02),
    (GeneratedGeneralizedAlpha(rho_inf=0.7, compile=False), 0.02),
    (ExplicitRungeKutta(method="rk4"), 0.04),
    # measured local slopes 5.18, 5.11, 5.06, 4.82 (round-off ~1e-13 at the finest) at
    # t = 4 s; at t = 1 s the coarse steps are still pre-asymptotic (5.4)
    (ExplicitRungeKutta(method="dopri5"), 0.04),
]


@pytest.mark.parametrize(
    "integrator, h0",
    FIXED_STEP_CASES,
    ids=lambda c: repr(c)[:60] if not isinstance(c, float) else "",
)
def test_fixed_step_order(integrator, h0):
    system = two_dof_system()
    t_end = 4.0 if integrator.order == 5 else T_ORDER
    q_ref, v_ref = system.exact([t_end])
    hs = h0 * 0.5 ** np.arange(5)  # 4 refinements
    errs = []
    for h in hs:
        traj = simulate(system, integrator, t_end, dt=h, output_times=[t_end])
        assert traj.status == "completed", traj.message
        errs.append(
            np.max(
                np.abs(np.concatenate([traj.q[-1] - q_ref[0], traj.v[-1] - v_ref[0]]))
            )
        )
    assert min(errs) > 1e-12  # above the round-off floor of the closed form
    slope = fitted_slope(hs, errs)
    assert abs(slope - integrator.order) <= 0.2, (slope, errs)


ADAPTIVE_CASES = [
    # (integrator, rtols, exponent k of the local error estimate or None for BDF,
    #  whether the error is fitted against the mean step)
    (GeneralizedAlpha(rho_inf=0.9), 10.0 ** -np.arange(3, 8), 3, True),
    # DOPRI5's global error is only roughly proportional to rtol (measured factors 3-30
    # per decade), so its order is verified at fixed step; here the controller exponent
    (ExplicitRungeKutta(method="dopri5"), 10.0 ** -np.arange(4, 11), 5, False),
    (Sundials(method="idas", max_order=2), 10.0 ** -np.arange(4, 9), None, True),
    (Sundials(method="cvodes", max_order=2), 10.0 ** -np.arange(4, 9), None, True),
]


@pytest.mark.parametrize(
    "integrator, rtols, k, fit_order",
    ADAPTIVE_CASES,
    ids=["ga", "dopri5", "idas", "cvodes"],
)
def test_adaptive_error_control(integrator, rtols, k, fit_order):
    # With error control the error at t_end falls as (mean step)^order, mean step
    # T / steps; and a local error estimate O(h^k) kept at rtol gives mean step ~
    # rtol^(1/k)
    system = two_dof_system()
    q_ref, _ = system.exact([T_ORDER])
    h_mean, errs = [], []
    for rtol in rtols:
        traj = simulate(
            system, integrator, T_ORDER, rtol=float(rtol), output_times=[T_ORDER]
        )
        assert traj.status == "completed", traj.message
        h_mean.append(T_ORDER / traj.stats.steps)
        errs.append(np.max(np.abs(traj.q[-1] - q_ref[0])))
        # the global error stays within a few hundred rtol (atol = rtol, |q| ~ 0.3)
        assert errs[-1] <= 300 * rtol
    if fit_order:
        assert np.all(np.diff(errs) < 0)  # tighter tolerance, smaller error
        slope = fitted_slope(h_mean, errs)
        assert abs(slope - integrator.order) <= 0.2, (slope, errs, h_mean)
    if k is not None:
        # the exponent 1/k of the controller, within 10 %
        assert abs(fitted_slope(rtols, h_mean) - 1.0 / k) <= 0.1 / k


@pytest.mark.parametrize("method", ["idas", "cvodes"])
def test_sundials_against_closed_form(method):
    system = two_dof_system()
    times = np.linspace(
        0.0, 4.0, 41
    )  # 5 chunks of 8: time offsets t0 > 0 are exercised
    traj = simulate(
        system,
        Sundials(method=method, atol=1e-12, chunk_size=8),
        4.0,
        rtol=1e-10,
        output_times=times,
    )
    assert traj.status == "completed", traj.message
    np.testing.assert_allclose(traj.t, times, rtol=0, atol=1e-14)
    q_ref, v_ref = system.exact(times)
    # rtol 1e-10 per step; the global error over ~4 periods of the fast mode measured
    # 5e-9 (idas) and 2e-8 (cvodes): 1e-7 leaves margin for BDF's tolerance
    # proportionality
    np.testing.assert_allclose(traj.q, q_ref, rtol=0, atol=1e-7)
    np.testing.assert_allclose(traj.v, v_ref, rtol=0, atol=1e-6)
    # a is consistent with the equation of motion M a = f(q, v, t) at every output
    M = system.mass_matrix()
    for tk, q, v, a in zip(traj.t, traj.q, traj.v, traj.a, strict=True):
        np.testing.assert_allclose(M @ a, system.force(q, v, tk), rtol=1e-6, atol=1e-6)
    assert traj.stats.steps > 0 and traj.stats.rhs_evaluations > traj.stats.steps


# --------------------------------------------------------------------------------------
# -
# Energy, dissipation, stability
# --------------------------------------------------------------------------------------
# -
def test_trapezoidal_energy_error_bounded_and_second_order():
    pendulum = Pendulum(theta0=2.0)  # large amplitude: strongly nonlinear
    q0, v0 = pendulum.initial_state()
    E0 = total_energy(pendulum, q0, v0)
    period = 2 * np.pi * np.sqrt(pendulum.L / pendulum.g) * 1.35  # >= the true period
    t_end = 8 * period
    hs = period / np.array([16.0, 32.0, 64.0, 128.0])
    max_err = []
    for h in hs:
        traj = simulate(pendulum, GeneralizedAlpha(rho_inf=1.0), t_end, dt=h)
        assert traj.status == "completed"
        dE = np.abs(
            [
                total_energy(pendulum, q, v) - E0
                for q, v in zip(traj.q, traj.v, strict=True)
            ]
        )
        dE /= abs(E0)
        quarter = len(dE) // 4
        # bounded: no secular drift, the last quarter is no worse than the first
        # (a drifting method would grow linearly, 4x over the run); factor 1.5 allows
        # for
        # the phase of the oscillating error at the window ends
        assert dE[-quarter:].max() <= 1.5 * dE[:quarter].max()
        max_err.append(dE.max())
    assert abs(fitted_slope(hs, max_err) - 2.0) <= 0.2, max_err


def test_duffing_chain_energy_error_shrinks_as_h_squared():
    chain = DuffingChain()
    q0, v0 = chain.initial_state()
    E0 = total_energy(chain, q0, v0)
    hs = np.array([0.04, 0.02, 0.01, 0.005])
    max_err = []
    for h in hs:
        traj = simulate(chain, GeneralizedAlpha(rho_inf=1.0), 2.0, dt=h)
        dE = [
            abs(total_energy(chain, q, v) - E0) / E0
            for q, v in zip(traj.q, traj.v, strict=True)
        ]
        max_err.append(max(dE))
    assert abs(fitted_slope(hs, max_err) - 2.0) <= 0.2, max_err


def amplification_matrix(integrator, system, h, n_state):
    """One-step map of a 1-DOF linear system, column j = step from the j-th unit state.

    State scaled to (q, h v, h^2 abar) for generalized-alpha (a = -omega^2 q is
    implied),
    (q, h v) for RK; the scaling is a similarity and leaves the spectrum unchanged.
    """
    A = np.zeros((n_state, n_state))
    for j in range(n_state):
        e = np.eye(n_state)[j]
        state = integrator.init(system, 0.0, e[:1], e[1:2] / h, t_end=10 * h, dt=h)
        if n_state == 3:
            state.abar = e[2:3] / h**2
        assert integrator.step(state, 10 * h).ok
        col = [state.q[0], state.v[0] * h]
        if n_state == 3:
            col.append(state.abar[0] * h**2)
        A[:, j] = col
    return A


@pytest.mark.parametrize("rho", [0.0, 0.3, 0.5, 0.8, 1.0])
def test_spectral_radius_at_infinity_equals_rho_inf(rho):
    # [CH93]: rho(A) -> rho_inf as omega h -> infinity; the measured approach is
    # O(1 / (omega h)) (1e-4 at omega h = 1e6), so at omega h = 1e8 atol 1e-5
    A = amplification_matrix(GeneralizedAlpha(rho_inf=rho), oscillator(1.0), 1e8, 3)
    assert abs(max(abs(np.linalg.eigvals(A))) - rho) <= 1e-5


def test_generalized_alpha_low_frequency_nearly_undamped():
    # second-order accuracy: at omega h = 0.01 the principal roots have |z| = 1 -
    # O((omega h)^4)
    # [CH93, Fig. 1]; rho_inf = 0 is the most dissipative case
    A = amplification_matrix(GeneralizedAlpha(rho_inf=0.0), oscillator(1.0), 0.01, 3)
    assert abs(max(abs(np.linalg.eigvals(A))) - 1.0) <= 1e-6


def test_rk4_stability_limit_on_imaginary_axis():
    # [HW] IV.2: |R(i y)| <= 1 iff y <= 2 sqrt(2) for RK4
    rk4 = ExplicitRungeKutta(method="rk4")
    system = oscillator(1.0)

    def radius(h):
        return max(abs(np.linalg.eigvals(amplification_matrix(rk4, system, h, 2))))

    lo, hi = 2.0, 3.5
    assert radius(lo) < 1.0 < radius(hi)
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if radius(mid) <= 1.0 + 1e-13 else (lo, mid)
    np.testing.assert_allclose(lo, 2 * np.sqrt(2), rtol=1e-6)


def test_explicit_blowup_is_reported_with_time_and_partial_result():
    system = oscillator(10.0)
    h = 0.3  # omega h = 3 > 2.83: |R| = 1.505 per step, 1e6 growth after ~34 steps
    traj = simulate(system, ExplicitRungeKutta(method="rk4"), 100.0, dt=h)
    assert traj.status == "failed"
    assert "blew up at t = " in traj.message
    assert 20 < traj.stats.steps < 60 and traj.t.size == traj.stats.steps + 1
    with pytest.raises(SolutionBlewUp) as info:
        for _ in iter_steps(system, ExplicitRungeKutta(method="rk4"), 100.0, dt=h):
            pass
    np.testing.assert_allclose(info.value.t, traj.t[-1] + h, rtol=1e-12)
    # below the limit the same oscillator runs to the end: omega h = 2.7
    ok = simulate(system, ExplicitRungeKutta(method="rk4"), 10.0, dt=0.27)
    assert ok.status == "completed"


# --------------------------------------------------------------------------------------
# -
# Failures keep the result so far and name the time
# --------------------------------------------------------------------------------------
# -
def test_failed_newton_names_time_and_keeps_partial_result():
    system = FailingSystem(t_fail=0.505)  # between steps, away from round-off in t
    h = 0.01
    traj = simulate(system, GeneralizedAlpha(rho_inf=0.8), 1.0, dt=h)
    assert traj.status == "failed"
    assert "Newton did not converge at t = 0.51" in traj.message
    np.testing.assert_allclose(traj.t[-1], 0.5, rtol=1e-12)
    assert traj.q.shape == (51, system.n_dof) and np.all(np.isfinite(traj.q))
    with pytest.raises(NewtonDidNotConverge) as info:
        list(iter_steps(system, GeneralizedAlpha(rho_inf=0.8), 1.0, dt=h))
    np.testing.assert_allclose(info.value.t, 0.51, rtol=1e-12)


def test_newton_iteration_limit_raises():
    chain = DuffingChain(amplitude=1.0)
    integ = GeneralizedAlpha(newton=NewtonOptions(max_iterations=1))
    with pytest.raises(NewtonDidNotConverge, match="in 1 iterations"):
        list(iter_steps(chain, integ, 1.0, dt=0.1))


def test_singular_tangent_is_a_failed_step():
    # q'' = c_a q with c_a = da1/dq1 of the step h: the iteration matrix
    # S = c_a M + c_v C + K = c_a - c_a is exactly 0, so splu refuses it; the step must
    # fail as a Newton failure naming the singular tangent (it used to raise
    # "ValueError: too many values to unpack" from inside the integrator)
    h = 0.1
    integ = GeneralizedAlpha(rho_inf=0.8)
    c_a, _ = integ.scheme.iteration_coefficients(h)
    system = LinearSystem([[1.0]], [[0.0]], [[-c_a]], [0.0], 0.0, [1.0], [0.0])
    traj = simulate(system, integ, 1.0, dt=h)
    assert traj.status == "failed" and "singular tangent" in traj.message
    assert traj.t.tolist() == [0.0]
    with pytest.raises(NewtonDidNotConverge, match="singular tangent"):
        list(iter_steps(system, integ, 1.0, dt=h))


def test_adaptive_failure_is_step_size_collapse():
    system = FailingSystem(t_fail=0.5)
    integ = GeneralizedAlpha(control=StepControlOptions(h_min=1e-6))
    traj = simulate(system, integ, 1.0, rtol=1e-5)
    assert traj.status == "failed" and "step size collapsed at t = " in traj.message
    assert 0.49 < traj.t[-1] <= 0.5
    with pytest.raises(StepSizeCollapsed) as info:
        list(iter_steps(system, integ, 1.0, rtol=1e-5))
    np.testing.assert_allclose(info.value.t, traj.t[-1], rtol=1e-12)


def test_interrupt_keeps_partial_result():
    system = two_dof_system()

    def interrupt(record):
        if record.t >= 0.3:
            raise KeyboardInterrupt

    traj = simulate(system, GeneralizedAlpha(), 1.0, dt=0.01, callback=interrupt)
    assert traj.status == "interrupted" and "interrupted" in traj.message
    np.testing.assert_allclose(traj.t[-1], 0.3, rtol=1e-9)
    stopped = simulate(
        system, GeneralizedAlpha(), 1.0, dt=0.01, callback=lambda r: r.t >= 0.2
    )
    assert stopped.status == "interrupted" and stopped.t[-1] == pytest.approx(
        0.2, rel=1e-9
    )


def test_progress_hook_and_attrs():
    seen = []
    traj = simulate(
        two_dof_system(),
        GeneralizedAlpha(rho_inf=0.6),
        1.0,
        dt=0.1,
        progress=lambda t, t_end: seen.append((t, t_end)),
    )
    assert [s[1] for s in seen] == [1.0] * 11
    assert np.all(np.diff([s[0] for s in seen]) > 0) and seen[-1][0] == pytest.approx(
        1.0
    )
    attrs = traj.attrs()
    assert attrs["status"] == "completed" and attrs["steps"] == 10
    assert (
        attrs["integrator"] == "generalized_alpha"
        and attrs["integrator_rho_inf"] == 0.6
    )
    assert all(isinstance(v, (int, float, str)) for v in attrs.values())
    assert traj.stats.cpu_time >= 0 and traj.stats.wall_time > 0


def test_modified_newton_matches_full_newton_with_fewer_factorizations():
    chain = DuffingChain()
    full = simulate(chain, GeneralizedAlpha(rho_inf=0.8), 2.0, dt=0.01)
    modified = simulate(
        chain,
        GeneralizedAlpha(rho_inf=0.8, newton=NewtonOptions(modified=True)),
        2.0,
        dt=0.01,
    )
    # both converge to the Newton tolerance 1e-10 (relative increment); the difference
    # propagates through 200 steps of a stable system
    np.testing.assert_allclose(modified.q, full.q, rtol=0, atol=1e-8)
    assert modified.stats.factorizations < 0.5 * full.stats.factorizations


# --------------------------------------------------------------------------------------
# -
# Code-generable step functions (CONTRACTS.md step-function contract)
# --------------------------------------------------------------------------------------
# -
from ancf_core.solvers.integrators.step_codegen import (  # noqa: E402
    build_multistep_function,
    build_step_functions,
)


def python_step(system, rho, x, t, h):
    """One step of the Python GeneralizedAlpha from x = [q, v, a, abar] at t."""
    n = system.n_dof
    ga = GeneralizedAlpha(
        rho_inf=rho, newton=NewtonOptions(increment_rtol=1e-14, increment_atol=1e-15)
    )
    state = ga.init(system, t, x[:n], x[n : 2 * n], t_end=t + 10 * h, dt=h)
    state.a, state.abar = x[2 * n : 3 * n].copy(), x[3 * n :].copy()
    assert ga.step(state, t + 10 * h).ok
    return np.concatenate([state.q, state.v, state.a, state.abar])


@pytest.mark.parametrize("solver", ["newton", "fast_newton"])
@pytest.mark.parametrize("rho", [1.0, 0.6])
def test_generated_step_equals_python_step(solver, rho):
    chain = DuffingChain(amplitude=0.4)
    n = chain.n_dof
    fns = build_step_functions(
        chain.force_function(),
        chain.mass_matrix(),
        0,
        q0=chain.q0,
        v0=chain.v0,
        rho_inf=rho,
        newton_iterations=8,
        solver=solver,
    )
    p = chain.parameter_vector()
    x0 = np.array(fns.init([], p, 0.0)).ravel()
    a0 = np.linalg.solve(
        chain.mass_matrix().toarray(), chain.force(chain.q0, chain.v0, 0.0)
    )
    np.testing.assert_allclose(
        x0, np.concatenate([chain.q0, chain.v0, a0, a0]), rtol=1e-14, atol=1e-14
    )
    rng = np.random.default_rng(4)
    x = x0 + 0.05 * rng.normal(size=4 * n)  # a state off the trajectory, abar != a
    h = 0.05
    x1, y, res, floor = fns.step(x, [], p, 0.3, h)
    x1 = np.array(x1).ravel()
    np.testing.assert_allclose(
        x1, python_step(chain, rho, x, 0.3, h), rtol=1e-10, atol=1e-10
    )
    np.testing.assert_allclose(
        np.array(y).ravel(), x1[:n], rtol=0, atol=0
    )  # default y = q
    assert float(res) < 1e-9  # converged: |M a - f| at round-off of forces ~ 10 N


def test_generated_step_with_inputs_and_multistep():
    chain = DuffingChain()
    n = chain.n_dof
    fns = build_step_functions(
        chain.force_function_with_input(),
        chain.mass_matrix(),
        1,
        q0=chain.q0,
        v0=chain.v0,
        rho_inf=0.8,
        newton_iterations=6,
    )
    assert (fns.n_x, fns.n_u, fns.n_p, fns.n_y) == (4 * n, 1, 2, n)
    p, u, h = chain.parameter_vector(), np.array([2.0]), 0.01

    class Driven(DuffingChain):
        def force(self, q, v, t):
            f = super().force(q, v, t)
            f[-1] += u[0] * np.cos(3 * t)
            return f

    driven = Driven()
    # 20 generated steps (mapaccum) against the Python integrator on the driven chain
    multi = build_multistep_function(fns, 20)
    x0 = fns.init(u, p, 0.0)
    xN, Y, res_max, res_above = multi(x0, u, p, 0.0, h)
    traj = simulate(
        driven,
        GeneralizedAlpha(
            rho_inf=0.8,
            newton=NewtonOptions(increment_rtol=1e-14, increment_atol=1e-15),
        ),
        20 * h,
        dt=h,
    )
    np.testing.assert_allclose(
        np.array(xN).ravel()[:n], traj.q[-1], rtol=1e-10, atol=1e-10
    )
    np.testing.assert_allclose(np.array(Y).T, traj.q[1:], rtol=1e-10, atol=1e-10)
    assert float(res_max) < 1e-9
    assert 0.0 <= float(res_above) <= float(res_max)


def test_generated_step_compiles_to_c(tmp_path):
    # the contract's point: the step is plain C (qr linsol, no Python callbacks)
    chain = DuffingChain(n=3)
    fns = build_step_functions(
        chain.force_function(),
        chain.mass_matrix(),
        0,
        q0=chain.q0[:3],
        v0=chain.v0[:3],
        rho_inf=0.9,
        newton_iterations=5,
    )
    gen = ca.CodeGenerator("ga_step.c", {"with_header": False})
    gen.add(fns.step)
    gen.generate(str(tmp_path) + "/")
    import subprocess

    lib = tmp_path / "ga_step.so"
    subprocess.run(
        [
            "gcc",
            "-shared",
            "-fPIC",
            "-O1",
            "-o",
            str(lib),
            str(tmp_path / "ga_step.c"),
            "-lm",
        ],
        check=True,
    )
    compiled = ca.external("step", str(lib))
    x0 = np.array(fns.init([], chain.parameter_vector(), 0.0)).ravel()
    out_c = compiled(x0, [], chain.parameter_vector(), 0.1, 0.02)
    out_py = fns.step(x0, [], chain.parameter_vector(), 0.1, 0.02)
    np.testing.assert_allclose(
        np.array(out_c[0]), np.array(out_py[0]), rtol=1e-13, atol=1e-14
    )


def test_build_step_functions_validates():
    chain = DuffingChain()
    with pytest.raises(ValueError, match="n_u"):
        build_step_functions(
            chain.force_function(), chain.mass_matrix(), 2, q0=chain.q0, v0=chain.v0
        )
    with pytest.raises(ValueError, match="M has shape"):
        build_step_functions(
            chain.force_function(), np.eye(3), 0, q0=chain.q0, v0=chain.v0
        )
    with pytest.raises(ValueError, match="newton_iterations"):
        build_step_functions(
            chain.force_function(),
            chain.mass_matrix(),
            0,
            q0=chain.q0,
            v0=chain.v0,
            newton_iterations=0,
        )
    with pytest.raises(ValueError, match="q0"):
        build_step_functions(chain.force_function(), chain.mass_matrix(), 0)


def test_generated_integrator_compiled_equals_python(tmp_path):
    chain = DuffingChain()
    tight = NewtonOptions(increment_rtol=1e-14, increment_atol=1e-15)
    ref = simulate(chain, GeneralizedAlpha(rho_inf=0.9, newton=tight), 1.0, dt=0.01)
    gen = GeneratedGeneralizedAlpha(
        rho_inf=0.9, newton_iterations=6, steps_per_call=10, cache_dir=str(tmp_path)
    )
    traj = simulate(chain, gen, 1.0, dt=0.01, output_times=np.linspace(0.1, 1.0, 10))
    assert traj.status == "completed" and traj.stats.steps == 100
    # the same scheme and Newton root: agreement to round-off accumulated over 100 steps
    np.testing.assert_allclose(traj.q, ref.q[::10], rtol=0, atol=1e-11)
    assert any(tmp_path.iterdir())  # compiled library cached where asked


def test_generated_integrator_reports_unconverged_residual():
    chain = DuffingChain(amplitude=1.0)
    gen = GeneratedGeneralizedAlpha(newton_iterations=1, compile=False)
    traj = simulate(chain, gen, 1.0, dt=0.1)
    assert traj.status == "failed"
    assert "Newton did not converge at t <= 0.1 s" in traj.message
    assert traj.t.size == 1  # only the initial state


def test_generated_reinit_restores_equation_of_motion():
    chain = DuffingChain()
    fns = build_step_functions(
        chain.force_function_with_input(),
        chain.mass_matrix(),
        1,
        q0=chain.q0,
        v0=chain.v0,
    )
    p = chain.parameter_vector()
    x = np.array(fns.init([0.0], p, 0.0)).ravel()
    x = np.array(fns.reinit(x, [5.0], p, 0.0)).ravel()  # u changed from 0 to 5 N
    f = chain.force(chain.q0, chain.v0, 0.0)
    f[-1] += 5.0  # cos(3 t) = 1 at t = 0
    a = f / chain.m
    np.testing.assert_allclose(
        x, np.concatenate([chain.q0, chain.v0, a, a]), rtol=1e-13, atol=1e-13
    )


@pytest.mark.parametrize("method", ["cvodes", "idas"])
def test_flow_map_sensitivity_is_matrix_exponential(method):
    from ancf_core.solvers.integrators import build_flow_map

    # autonomous damped 2-DOF system: Phi_T(x0) = expm(A T) x0, d Phi / d x0 = expm(A T)
    base = two_dof_system()
    system = LinearSystem(base.M, base.C, base.K, [0.0, 0.0], 0.0, base.q0, base.v0)
    T = 1.3
    flow = build_flow_map(system, T, rtol=1e-10, atol=1e-12, method=method)
    n = system.n_dof
    Minv = np.linalg.inv(system.M.toarray())
    A = np.block(
        [
            [np.zeros((n, n)), np.eye(n)],
            [-Minv @ system.K.toarray(), -Minv @ system.C.toarray()],
        ]
    )
    x0 = np.concatenate([system.q0, system.v0])
    p = system.parameter_vector()
    xT = np.array(flow(x0, p, 0.0)).ravel()
    np.testing.assert_allclose(xT, sla.expm(A * T) @ x0, rtol=0, atol=1e-8)
    jac = ca.Function(
        "J", [flow.mx_in(0)], [ca.jacobian(flow(flow.mx_in(0), p, 0.0), flow.mx_in(0))]
    )
    # sensitivities are integrated with the same tolerances: 1e-7 absolute
    np.testing.assert_allclose(np.array(jac(x0)), sla.expm(A * T), rtol=0, atol=1e-7)


class BlowUp:
    """q'' = q^2, q0 = 1, v0 = sqrt(2/3); q = 6 / (sqrt(6) - t)^2, singular at 2.45."""

    n_dof = 1

    def mass_matrix(self):
        return sp.csc_matrix([[1.0]])

    def force(self, q, v, t):
        return q**2

    def force_jacobians(self, q, v, t):
        return sp.csc_matrix([[-2.0 * q[0]]]), sp.csc_matrix((1, 1))

    def initial_state(self):
        return np.array([1.0]), np.array([np.sqrt(2.0 / 3.0)])

    def force_function(self):
        q, v, t, p = ca.SX.sym("q"), ca.SX.sym("v"), ca.SX.sym("t"), ca.SX.sym("p", 0)
        return ca.Function("f", [q, v, t, p], [q**2])

    def parameter_vector(self):
        return np.zeros(0)


@pytest.mark.parametrize("method", ["cvodes", "idas"])
def test_sundials_failure_keeps_outputs_before_it(method):
    system = BlowUp()
    integ = Sundials(method=method, chunk_size=10, max_num_steps=2000)
    times = np.linspace(0.0, 4.0, 81)
    traj = simulate(system, integ, 4.0, rtol=1e-8, output_times=times)
    assert traj.status == "failed"
    assert f"SUNDIALS {method} failed between t = 2.4 s and t = 2.45 s" in traj.message
    # every output before the singularity at sqrt(6) = 2.449 s is kept (t <= 2.4 s)
    np.testing.assert_allclose(traj.t, times[:49], rtol=0, atol=1e-14)
    q_exact = 6.0 / (np.sqrt(6.0) - traj.t) ** 2
    # rtol 1e-8 per step, but the problem is unstable, perturbations grow like
    # (sqrt(6) - t)^-3: measured 1e-4 relative at t = 2.4 s, 1e-5 up to t = 2 s
    np.testing.assert_allclose(traj.q[:, 0], q_exact, rtol=1e-3)
    np.testing.assert_allclose(traj.q[:41, 0], q_exact[:41], rtol=5e-5)


@pytest.mark.parametrize("rho", [1.0, 0.5, 0.0])
def test_local_error_estimate_matches_true_local_error(rho):
    # the estimate c h^2 (a1 - a0), c = 1/12 + (alpha_f - alpha_m)^2 / 4, is the leading
    # local displacement error when abar_0 = a(t0 + (alpha_m - alpha_f) h), the value
    # abar tracks in steady state [AB07]; reference: q = cos t of q'' = -q
    ga = GeneralizedAlpha(rho_inf=rho)
    t0, h = 0.7, 1e-3
    shift = ga.alpha_m - ga.alpha_f
    state = ga.init(
        oscillator(1.0),
        t0,
        np.array([np.cos(t0)]),
        np.array([-np.sin(t0)]),
        t_end=t0 + 1.0,
        dt=h,
    )
    state.abar = np.array([-np.cos(t0 + shift * h)])
    a0 = state.a.copy()
    assert ga.step(state, t0 + 1.0).ok
    true_error = state.q[0] - np.cos(t0 + h)
    estimate = ga.error_constant * h**2 * (state.a[0] - a0[0])
    # next-order terms are O(h) relative: measured 6e-4 at h = 1e-3
    np.testing.assert_allclose(estimate, true_error, rtol=2e-3)


@pytest.mark.slow
def test_generalized_alpha_order_on_flexible_pendulum_scene():
    # integration check on a real ANCF model (Berzeri-Shabana pendulum, 4 elements,
    # 0.5 s): reference IDAS at rtol 1e-11; depends on the scene API, hence slow
    from ancf_core.scenes import get_scene

    model = get_scene("pendulum").make({"n_elements": 4}).model
    t_end = 0.5
    ref = simulate(
        model,
        Sundials(method="idas", atol=1e-11),
        t_end,
        rtol=1e-11,
        output_times=[t_end],
    )
    assert ref.status == "completed"
    hs = 2e-3 * 0.5 ** np.arange(5)
    errs = []
    for h in hs:
        traj = simulate(
            model, GeneralizedAlpha(rho_inf=0.9), t_end, dt=h, output_times=[t_end]
        )
        assert traj.status == "completed", traj.message
        errs.append(np.max(np.abs(traj.q[-1] - ref.q[-1])))
    # errors 3e-3 .. 1e-5 m, far above the reference's ~1e-9
    assert abs(fitted_slope(hs, errs) - 2.0) <= 0.2, errs


def test_generated_step_with_explicit_tangent_equals_ad_tangent():
    # the iteration matrix from (K, C) must give the same Newton iterates as AD of r
    chain = DuffingChain(amplitude=0.4)
    n = chain.n_dof
    f = chain.force_function()
    q, v = ca.SX.sym("q", n), ca.SX.sym("v", n)
    t, p = ca.SX.sym("t"), ca.SX.sym("p", 2)
    fx = f(q, v, t, p)
    tangent = ca.Function(
        "tangent", [q, v, t, p], [-ca.jacobian(fx, q), -ca.jacobian(fx, v)]
    )
    common = dict(q0=chain.q0, v0=chain.v0, rho_inf=0.7, newton_iterations=3)
    ad = build_step_functions(f, chain.mass_matrix(), 0, **common)
    explicit = build_step_functions(
        f, chain.mass_matrix(), 0, tangent_fn=tangent, **common
    )
    pv = chain.parameter_vector()
    x0 = ad.init([], pv, 0.0)
    out_ad = ad.step(x0, [], pv, 0.2, 0.05)
    out_explicit = explicit.step(x0, [], pv, 0.2, 0.05)
    # after 3 iterations the iterates are not converged, so this compares the matrices
    np.testing.assert_allclose(
        np.array(out_explicit[0]), np.array(out_ad[0]), rtol=1e-13, atol=1e-13
    )
    with pytest.raises(ValueError, match="tangent_fn"):
        build_step_functions(f, chain.mass_matrix(), 0, tangent_fn=f, **common)


def test_generated_integrator_uses_optional_tangent_function():
    class ChainWithTangent(DuffingChain):
        calls = 0

        def tangent_function(self):
            type(self).calls += 1
            n = self.n_dof
            q, v = ca.SX.sym("q", n), ca.SX.sym("v", n)
            t, p = ca.SX.sym("t"), ca.SX.sym("p", 2)
            f = self._symbolic(q, p)
            return ca.Function(
                "tangent", [q, v, t, p], [-ca.jacobian(f, q), ca.SX(n, n)]
            )

    gen = GeneratedGeneralizedAlpha(rho_inf=0.8, newton_iterations=5, compile=False)
    plain = simulate(DuffingChain(), gen, 0.5, dt=0.01)
    with_tangent = simulate(ChainWithTangent(), gen, 0.5, dt=0.01)
    assert ChainWithTangent.calls == 1
    # same Newton root to round-off after 5 iterations
    np.testing.assert_allclose(with_tangent.q, plain.q, rtol=0, atol=1e-12)
