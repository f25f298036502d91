"""Shooting on flows with closed-form monodromies and periodic orbits.

References: the flow of x' = A x is expm(A t) (computed with scipy.linalg.expm, an
independent Pade implementation), so dPhi/dT = A expm(A T) x0 and the Floquet
multipliers are exp(lambda_i(A) T). The Hopf normal form r' = r (mu - s r^2), theta' = 1
has the periodic orbit r = sqrt(s mu) of period 2 pi; linearizing in r gives d(dr)/dt =
(mu - 3 s r^2) dr = -2 mu dr, so its multipliers are 1 (phase) and exp(-2 mu T).
"""

import math

import casadi as ca
import numpy as np
import pytest
import scipy.linalg as sla

from helicoseir_study.continuation import (
    ContinuationOptions,
    NewtonOptions,
    continuation,
    continuation_from_branch_point,
)
from helicoseir_study.shooting import (
    CasadiFlowMap,
    PhaseCondition,
    ShootingProblem,
    forward_sensitivities,
)

A = np.array(
    [
        [0.0, 1.0, 0.0, 0.0],
        [-4.0, -0.2, 1.0, 0.0],
        [0.0, 0.0, -0.5, 2.0],
        [0.3, 0.0, -2.0, -0.1],
    ]
)
X0 = np.array([1.0, 0.5, -0.3, 0.2])
# Integrator tolerances 1e-12 (CasadiFlowMap default): monodromy and sensitivities of
# the O(1) flow are then accurate to ~1e-9, hence atol 1e-8 against expm.
ATOL_FLOW = 1e-8


def linear_rhs():
    x = ca.SX.sym("x", 4)
    p = ca.SX.sym("p")
    return ca.Function("f", [x, p], [ca.mtimes(ca.DM(A), x)])


@pytest.mark.parametrize("max_directions", [1, 2, None])
def test_casadi_flow_of_linear_system_is_expm(max_directions):
    """Period T = param: Phi = expm(A T) x0, dPhi/dparam = A expm(A T) x0."""
    flow = CasadiFlowMap(linear_rhs(), lambda p: p, max_directions=max_directions)
    period = 1.3
    state, mono, dpar = flow(X0, period)
    expm = sla.expm(A * period)
    np.testing.assert_allclose(state, expm @ X0, rtol=0, atol=ATOL_FLOW)
    np.testing.assert_allclose(mono, expm, rtol=0, atol=ATOL_FLOW)
    np.testing.assert_allclose(dpar, A @ expm @ X0, rtol=0, atol=ATOL_FLOW)


def test_casadi_monodromy_matches_central_differences_nonlinear():
    """CasADi issue 4383: check the sensitivities of a nonlinear flow (Hopf normal form,
    3 directions: 2 states + param) against central differences, step 1e-5: truncation
    ~1e-10, round-off ~1e-12 / 1e-5 = 1e-7, hence atol 1e-6."""
    flow = CasadiFlowMap(hopf_rhs(1.0), 2 * math.pi)
    x0, mu, h = np.array([0.3, 0.1]), 0.2, 1e-5
    _, mono, dpar = flow(x0, mu)
    fd = np.column_stack(
        [
            (flow(x0 + h * e, mu)[0] - flow(x0 - h * e, mu)[0]) / (2 * h)
            for e in np.eye(2)
        ]
    )
    fd_p = (flow(x0, mu + h)[0] - flow(x0, mu - h)[0]) / (2 * h)
    np.testing.assert_allclose(mono, fd, rtol=0, atol=1e-6)
    np.testing.assert_allclose(dpar, fd_p, rtol=0, atol=1e-6)


@pytest.mark.parametrize("max_directions", [1, 2, None])
def test_batched_forward_sensitivities_on_issue_4383_reproduction(max_directions):
    """The issue's ODE x' = a (1 - t) + b t + c t, x(0) = 0, gives x(1) = (a + b + c) /
    2, so every sensitivity is exactly 1/2 (CasADi's joint jacobian returns 0.768,
    0.232, 0.232 with CasADi 3.8.2); batches of <= 2 forward directions are right."""
    t = ca.SX.sym("t")
    x = ca.SX.sym("x")
    p = ca.SX.sym("p", 3)
    ode = {"t": t, "x": x, "p": p, "ode": p[0] * (1 - t) + p[1] * t + p[2] * t}
    integ = ca.integrator(
        "F", "cvodes", ode, 0.0, 1.0, {"abstol": 1e-12, "reltol": 1e-12}
    )
    xf, sens = forward_sensitivities(
        integ,
        np.zeros(1),
        np.ones(3),
        np.zeros((1, 3)),
        np.eye(3),
        max_directions=max_directions,
    )
    np.testing.assert_allclose(xf, [1.5], rtol=0, atol=1e-10)
    np.testing.assert_allclose(sens, [[0.5, 0.5, 0.5]], rtol=0, atol=1e-10)


def analytic_linear_flow(m):
    """Exact segment flow of x' = A x over T / m with T = param."""

    def flow(x, period):
        e = sla.expm(A * period / m)
        return e @ x, e, A @ e @ x / m

    return flow


def test_multiple_shooting_jacobian_and_floquet_multipliers():
    """Block-cyclic Jacobian against central differences of the residual (the flow is
    linear, so differences with h = 1e-3 are exact up to round-off ~1e-13); the
    monodromy product over 3 segments is expm(A T) and its eigenvalues exp(lambda_i(A)
    T)."""
    m, period = 3, 1.3
    gen = np.array(
        [[0.0, -1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0, 0, 0, 0], [0, 0, 0, 0]]
    )
    pc = PhaseCondition(
        normal=[0.0, 1.0, 0.0, 0.0], reference=np.zeros(4), generator=gen
    )
    prob = ShootingProblem(
        analytic_linear_flow(m), 4, n_segments=m, phase_conditions=[pc]
    )
    u = prob.initial_unknowns(X0, period)
    u[-1] = 0.05  # a nonzero unfolding unknown exercises the sigma * G term
    jac = prob.jacobian(u, period).toarray()
    h = 1e-3
    fd = np.column_stack(
        [
            (prob.residual(u + h * e, period) - prob.residual(u - h * e, period))
            / (2 * h)
            for e in np.eye(u.size)
        ]
    )
    np.testing.assert_allclose(jac, fd, rtol=0, atol=1e-10)
    fd_p = (prob.residual(u, period + h) - prob.residual(u, period - h)) / (2 * h)
    # The flow is not linear in the period: h^2 / 6 |A^3| ~ 1e-6.
    np.testing.assert_allclose(
        prob.dresidual_dparam(u, period), fd_p, rtol=0, atol=1e-5
    )
    np.testing.assert_allclose(
        prob.monodromy(u, period), sla.expm(A * period), rtol=0, atol=1e-12
    )
    n_unstable, mult = prob.stability(u, period)
    ref = np.exp(np.linalg.eigvals(A) * period)
    np.testing.assert_allclose(
        np.sort_complex(mult), np.sort_complex(ref), rtol=0, atol=1e-12
    )
    # One trivial multiplier excluded (the one nearest 1); all others inside the unit
    # circle since every eigenvalue of A has a negative real part.
    assert np.all(np.linalg.eigvals(A).real < 0) and n_unstable == 0


def hopf_rhs(s):
    x = ca.SX.sym("x", 2)
    mu = ca.SX.sym("mu")
    r2 = x[0] ** 2 + x[1] ** 2
    xdot = ca.vertcat(
        mu * x[0] - x[1] - s * x[0] * r2, x[0] + mu * x[1] - s * x[1] * r2
    )
    return ca.Function("hopf", [x, mu], [xdot])


ROTATION = [[0.0, -1.0], [1.0, 0.0]]


def hopf_problem(s, m):
    flow = CasadiFlowMap(hopf_rhs(s), 2 * math.pi, n_segments=m)
    pc = PhaseCondition(normal=[0.0, 1.0], reference=[0.0, 0.0], generator=ROTATION)
    return ShootingProblem(
        flow,
        2,
        n_segments=m,
        phase_conditions=[pc],
        record=lambda x0, mu: {"radius": float(np.hypot(*x0))},
    )


@pytest.mark.parametrize("m", [1, 2])
def test_hopf_normal_form_periodic_orbit_branch(m):
    """Supercritical (s = 1): orbit radius sqrt(mu), multipliers 1 and exp(-4 pi mu)."""
    prob = hopf_problem(1.0, m)
    u0 = prob.initial_unknowns(np.array([math.sqrt(0.2) + 0.02, 0.0]), 0.2)
    opts = ContinuationOptions(
        ds=0.05,
        ds_max=0.2,
        param_min=0.1,
        param_max=1.0,
        newton=NewtonOptions.continuation(tol=1e-10),
    )
    branch = continuation(prob, "arclength", opts, u0=u0, param0=0.2)
    assert branch.status == "completed", branch.message
    assert branch.params[-1] == pytest.approx(1.0, abs=1e-12)
    # Newton tol 1e-10 and integration tol 1e-12: radius to ~1e-9.
    np.testing.assert_allclose(
        branch.recorded("radius"), np.sqrt(branch.params), rtol=0, atol=1e-8
    )
    np.testing.assert_allclose(branch.recorded("shift_0"), 0.0, rtol=0, atol=1e-8)
    for point in branch:
        mult = np.sort(np.abs(point.eigenvalues))
        np.testing.assert_allclose(mult[1], 1.0, rtol=0, atol=1e-8)  # phase multiplier
        np.testing.assert_allclose(
            mult[0], math.exp(-4 * math.pi * point.param), rtol=1e-6, atol=0
        )
        assert point.n_unstable == 0
    assert not branch.special_points()


def test_subcritical_orbit_is_unstable():
    """s = -1: orbit radius sqrt(-mu) for mu < 0 with multiplier exp(-4 pi mu) > 1."""
    prob = hopf_problem(-1.0, 1)
    mu = -0.05
    u0 = prob.initial_unknowns(np.array([math.sqrt(-mu) * 1.05, 0.0]), mu)
    opts = ContinuationOptions(
        ds=0.01,
        ds_max=0.02,
        max_steps=2,
        newton=NewtonOptions.continuation(tol=1e-10),
    )
    branch = continuation(prob, "natural", opts, u0=u0, param0=mu)
    start = branch[0]
    np.testing.assert_allclose(
        start.record["radius"], math.sqrt(-mu), rtol=0, atol=1e-8
    )
    assert start.n_unstable == 1
    np.testing.assert_allclose(
        np.max(np.abs(start.eigenvalues)),
        math.exp(-4 * math.pi * mu),
        rtol=1e-6,
        atol=0,
    )


def test_shooting_validation():
    with pytest.raises(ValueError, match="reference"):
        PhaseCondition(normal=[0.0, 1.0], reference=[0.0], generator=ROTATION)
    with pytest.raises(ValueError, match="generator"):
        PhaseCondition(normal=[0.0, 1.0], reference=[0.0, 0.0], generator=np.ones(3))
    with pytest.raises(ValueError, match="n_segments"):
        ShootingProblem(analytic_linear_flow(1), 4, n_segments=0)
    with pytest.raises(ValueError, match="u has shape"):
        ShootingProblem(analytic_linear_flow(1), 4).residual(np.zeros(3), 1.0)
    with pytest.raises(ValueError, match="plugin"):
        CasadiFlowMap(linear_rhs(), 1.0, plugin="rk4")
    with pytest.raises(ValueError, match="max_directions"):
        CasadiFlowMap(linear_rhs(), 1.0, max_directions=0)
    with pytest.raises(ValueError, match="period"):
        CasadiFlowMap(linear_rhs(), -1.0)


def test_time_shift_generator_callable():
    """Phase condition with the vector field itself as generator (time shift), given as
    a callable: Newton (derivative of sigma g left out, sigma -> 0) still converges onto
    the orbit r = sqrt(mu) at mu = 0.3 (s = 1), with sigma = 0 at the solution."""
    rhs = hopf_rhs(1.0)
    flow = CasadiFlowMap(rhs, 2 * math.pi)
    pc = PhaseCondition(
        normal=[0.0, 1.0],
        reference=[0.0, 0.0],
        generator=lambda x0, mu: np.asarray(rhs(x0, mu)).ravel(),
    )
    prob = ShootingProblem(flow, 2, phase_conditions=[pc])
    mu = 0.3
    u0 = prob.initial_unknowns(np.array([math.sqrt(mu) * 0.9, 0.0]), mu)
    opts = ContinuationOptions(
        max_steps=1, newton=NewtonOptions.continuation(tol=1e-10, max_iter=20)
    )
    start = continuation(prob, "natural", opts, u0=u0, param0=mu)[0]
    np.testing.assert_allclose(start.u[:2], [math.sqrt(mu), 0.0], rtol=0, atol=1e-8)
    np.testing.assert_allclose(start.u[2], 0.0, rtol=0, atol=1e-8)


def test_rotating_pendulum_pitchfork_through_shooting():
    """Pendulum on a vertical axis spinning at omega, in the rotating frame (g / L = 1),
    with damping c: theta'' = sin(theta) (omega^2 cos(theta) - 1) - c theta'. Equilibria
    are fixed points of the flow over any T (here T = 1): theta = 0, and
    cos(theta) = 1 / omega^2 born at omega = 1 in a pitchfork (J = [[0, 1],
    [omega^2 - 1, -c]] singular there). theta = 0 loses stability at omega = 1 (one real
    eigenvalue, one multiplier > 1); the bent branch is stable: its eigenvalues solve
    s^2 + c s + omega^2 sin^2(theta) = 0, Re s < 0."""
    c = 0.5
    x = ca.SX.sym("x", 2)
    omega = ca.SX.sym("omega")
    rhs = ca.Function(
        "pendulum",
        [x, omega],
        [ca.vertcat(x[1], ca.sin(x[0]) * (omega**2 * ca.cos(x[0]) - 1) - c * x[1])],
    )
    prob = ShootingProblem(CasadiFlowMap(rhs, 1.0), 2)
    opts = ContinuationOptions(
        ds=0.1,
        ds_max=0.2,
        param_max=1.5,
        newton=NewtonOptions.continuation(tol=1e-11),
    )
    straight = continuation(prob, "arclength", opts, u0=np.zeros(2), param0=0.5)
    assert straight.status == "completed", straight.message
    (bp,) = straight.special_points("branch_point")
    # located to locate_tol = 1e-10 in arclength; the flow's error moves the singular
    # point by ~ the integration tolerance 1e-12
    np.testing.assert_allclose(bp.param, 1.0, rtol=0, atol=1e-8)
    below = [p.n_unstable for p in straight if p.param < 1 - 1e-6]
    above = [p.n_unstable for p in straight if p.param > 1 + 1e-6]
    assert set(below) == {0} and set(above) == {1}
    bent = continuation_from_branch_point(prob, bp, "arclength", opts)
    assert bent.status == "completed", bent.message
    theta = bent.states[:, 0]
    # Newton tol 1e-11 on the shooting residual: theta to ~1e-9 (cos theta flat near 0)
    np.testing.assert_allclose(
        np.cos(theta[1:]), 1 / bent.params[1:] ** 2, rtol=0, atol=1e-9
    )
    np.testing.assert_allclose(bent.states[:, 1], 0.0, rtol=0, atol=1e-9)
    assert set(bent.n_unstable) == {0}
