"""The rotating chain on ancf_core against independent references.

References (each computed here, nothing from ancfkit):

* Kolodner (1955), REFERENCES.md: the inextensible, perfectly flexible chain bifurcates
  at omega_n = (j0_n / 2) sqrt(g / L), j0_n from ``scipy.special.jn_zeros``.
* The linearized planar rod with the same EI, (EI w'')'' - (T w')' = mu omega^2 w with
  T = mu g s (s from the free end), pinned top w = EI w'' = 0 (clamped: w = w' = 0),
  free end w'' = w''' = 0: solved by Chebyshev collocation (Trefethen, Spectral Methods
  in MATLAB, 2000, ch. 6-7).
* The inextensible string's relative equilibria, (T r')' + mu omega^2 x e_x - mu g e_z
  = 0, |r'| = 1, T(free end) = 0, x(top) = 0, by shooting along the arclength from the
  free end with scipy's DOP853 and Brent on the free-end radius (Coomer et al. 2001).
* Statics of the straight chain: top tension mu g L, stretch mu g L^2 / (2 EA).
* Rigid-body kinematics: the centrifugal force on a straight chain inclined by theta
  is mu omega^2 L^2 sin(theta) / 2; the Coriolis force of a uniform velocity v is
  -2 mu L omega e_z x v; the rotating-frame eigenvalues of an axisymmetric chain are the
  inertial ones shifted by -i omega (z = x + i y).
"""

import math

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.integrate import solve_ivp
from scipy.optimize import brentq
from scipy.special import jn_zeros

from helicoseir_study.chain import (
    ChainEquilibrium,
    ChainModel,
    ChainParameters,
    chain_shooting_problem,
    gyroscopic_eigenvalues,
    kolodner_omegas,
)
from helicoseir_study.study import (
    StudyOptions,
    located_bifurcations,
    quasi_equilibria_at,
)

G = 9.81


# ----------------------------------------------------------------- references
def cheb(N):
    """Chebyshev points x_j = cos(pi j / N) and differentiation matrix (Trefethen)."""
    x = np.cos(np.pi * np.arange(N + 1) / N)
    c = np.hstack([2.0, np.ones(N - 1), 2.0]) * (-1.0) ** np.arange(N + 1)
    X = np.tile(x, (N + 1, 1)).T
    D = np.outer(c, 1.0 / c) / (X - X.T + np.eye(N + 1))
    return D - np.diag(D.sum(axis=1)), x


def rod_omegas(EI, mu=1.0, g=G, L=1.0, top="pinned", N=80, count=3):
    """First omegas of the linearized whirling rod by Chebyshev collocation [rad/s]."""
    D, x = cheb(N)
    s = (x + 1.0) * L / 2.0  # index 0: s = L (top); index N: s = 0 (free end)
    D1 = D * 2.0 / L
    D2 = D1 @ D1
    A = EI * D2 @ D2 - mu * g * np.diag(s) @ D2 - mu * g * D1
    B = mu * np.eye(N + 1)
    eye = np.eye(N + 1)
    A[0], A[1] = eye[0], (D2[0] if top == "pinned" else D1[0])
    A[N - 1], A[N] = D2[N], (D2 @ D1)[N]
    B[[0, 1, N - 1, N]] = 0.0
    lam = sla.eigvals(A, B)
    lam = lam[np.isfinite(lam)]
    lam = np.sort(lam.real[(abs(lam.imag) < 1e-8 * abs(lam.real)) & (lam.real > 0)])
    return np.sqrt(lam[:count])


def string_shape(x0, omega, g=G, L=1.0):
    """Integrate the string from the free end (s = 0, radius x0) to s = L.

    State (x, z, Fx, Fz) with F = T r' / mu the tension per mass: F' = (-omega^2 x, g),
    r' = F / |F|; F(0) = 0, so start at s = eps on the series F = s F'(0).
    """

    def rhs(s, y):
        T = math.hypot(y[2], y[3])
        return [y[2] / T, y[3] / T, -(omega**2) * y[0], g]

    eps = 1e-9 * L
    t = np.array([-(omega**2) * x0, g])
    t /= np.linalg.norm(t)
    y0 = [x0 + eps * t[0], eps * t[1], -(omega**2) * x0 * eps, g * eps]
    return solve_ivp(rhs, (eps, L), y0, method="DOP853", rtol=1e-12, atol=1e-14)


def string_free_end_radius(omega, g=G, L=1.0):
    """Free-end radius of the mode-1 string shape (largest root, no axis crossing)."""
    xs = np.linspace(0.02, 1.0 - 1e-6, 25) * L
    f = np.array([string_shape(x, omega, g, L).y[0, -1] for x in xs])
    i = np.flatnonzero(np.sign(f[1:]) != np.sign(f[:-1]))[-1]
    x0 = brentq(
        lambda x: string_shape(x, omega, g, L).y[0, -1], xs[i], xs[i + 1], xtol=1e-14
    )
    assert np.all(string_shape(x0, omega, g, L).y[0] > -1e-9)  # mode 1: no crossing
    return x0


# ---------------------------------------------------------------- parameters
@pytest.mark.parametrize(
    "values, match",
    [
        ({"EI": "-1"}, "EI"),
        ({"n_elements": "0"}, "n_elements"),
        ({"stiffness": "3"}, "unknown chain parameter"),
        ({"model": "4d"}, "model"),
        ({"top": "free"}, "top"),
        ({"mu": "abc"}, "mu"),
    ],
)
def test_parameters_are_validated(values, match):
    with pytest.raises(ValueError, match=match):
        ChainParameters.from_mapping(values)


def test_default_stiffness_scales_with_the_chain():
    """Defaults: EA = 1e4 mu g L, EI = 1e-4 mu g L^3 (the stated regime)."""
    p = ChainParameters.from_mapping({"length": "2", "mu": "0.5"})
    np.testing.assert_allclose(p.EA, 1e4 * 0.5 * G, rtol=1e-15)
    np.testing.assert_allclose(p.EI, 1e-4 * 0.5 * G * 4.0, rtol=1e-15)


# ------------------------------------------------------------ rotating frame
def test_centrifugal_force_on_an_inclined_chain():
    """Sum of the nodal radial forces = mu omega^2 int x ds = mu omega^2 L^2 sin / 2."""
    chain = ChainModel(ChainParameters(n_elements=4), compiled=False)
    theta, omega = 0.3, 2.5
    t = np.array([math.sin(theta), -math.cos(theta)])
    s = chain.arclength
    q = np.column_stack([np.outer(s, t), np.tile(t, (s.size, 1))]).ravel()
    F = chain.rotation_force(omega).force(q, np.zeros_like(q), 0.0).reshape(-1, 4)
    expected = 1.0 * omega**2 * 1.0**2 * math.sin(theta) / 2
    np.testing.assert_allclose(F[:, 0].sum(), expected, rtol=1e-13)
    np.testing.assert_allclose(F[:, 1].sum(), 0.0, atol=1e-14)


def test_coriolis_force_and_force_protocol():
    """3D: uniform v gives -2 mu L omega e_z x v; force == symbolic; jacobians."""
    import casadi as ca

    chain = ChainModel(ChainParameters(n_elements=3, model="3d"), compiled=False)
    omega = 1.7
    force = chain.rotation_force(omega)
    n = chain.centrifugal.shape[0]
    v = np.zeros((n // 6, 6))
    v[:, :3] = [0.3, -0.2, 0.5]  # rigid translation velocity
    v = v.ravel()
    rng = np.random.default_rng(1)
    q = rng.standard_normal(n)
    F = force.force(np.zeros(n), v, 0.0).reshape(-1, 6)
    expected = -2.0 * 1.0 * 1.0 * omega * np.cross([0.0, 0.0, 1.0], [0.3, -0.2, 0.5])
    np.testing.assert_allclose(F[:, :3].sum(axis=0), expected, rtol=1e-13, atol=1e-14)
    qs, vs, ts = ca.MX.sym("q", n), ca.MX.sym("v", n), ca.MX.sym("t")
    sym = ca.Function("F", [qs, vs, ts], [force.symbolic(qs, vs, ts)])
    np.testing.assert_allclose(
        sym(q, v, 0.0).full().ravel(), force.force(q, v, 0.0), rtol=1e-13, atol=1e-13
    )
    K, C = force.jacobians(q, v, 0.0)
    # The force is linear: one difference is exact up to round-off.
    dq = rng.standard_normal(n)
    np.testing.assert_allclose(
        -(K @ dq),
        force.force(q + dq, v, 0) - force.force(q, v, 0),
        rtol=1e-12,
        atol=1e-12,
    )
    np.testing.assert_allclose((C + C.T).toarray(), 0.0, atol=1e-15)  # gyroscopic


def test_direct_problem_derivatives_against_central_differences():
    chain = ChainModel(ChainParameters(n_elements=6))
    problem = ChainEquilibrium(chain)
    rng = np.random.default_rng(7)
    u = chain.straight_state() + 0.05 * rng.standard_normal(chain.n_dof)
    omega = 4.1
    J = problem.jacobian(u, omega).toarray()
    h = 1e-6
    fd = np.column_stack(
        [
            (problem.residual(u + h * e, omega) - problem.residual(u - h * e, omega))
            / (2 * h)
            for e in np.eye(chain.n_dof)
        ]
    )
    # Central differences: truncation h^2 |R'''| ~ 1e-12 EA, round-off eps |R| / h
    # ~ 1e-10 EA relative to the largest entries ~ EA / l.
    np.testing.assert_allclose(J, fd, rtol=0, atol=1e-7 * abs(J).max())
    # R is quadratic in omega: a central difference of any step is exact; with
    # hw = 0.5 rad/s round-off is eps |R| / hw ~ 1e-12 N.
    hw = 0.5
    dw = (problem.residual(u, omega + hw) - problem.residual(u, omega - hw)) / (2 * hw)
    np.testing.assert_allclose(
        problem.dresidual_dparam(u, omega), dw, rtol=1e-9, atol=1e-10
    )


def test_straight_chain_statics():
    """Top tension = weight mu g L; depth = L + mu g L^2 / (2 EA) (linear strain)."""
    p = ChainParameters(EA=50.0 * G, n_elements=6)
    chain = ChainModel(p)
    problem = ChainEquilibrium(chain)
    from ancf_core.solvers.newton import solve_newton

    res = solve_newton(
        lambda u: problem.residual(u, 2.0),
        lambda u: problem.jacobian(u, 2.0),
        chain.straight_state(),
    )
    assert res.converged
    obs = chain.observables(res.u, 2.0)
    np.testing.assert_allclose(obs["top_tension"], G, rtol=1e-10)
    # Hermite cubics hold the quadratic displacement exactly; the norm strain
    # eps = |r'| - 1 is exactly the linear one, so only Newton's tolerance remains.
    np.testing.assert_allclose(
        obs["free_end_depth"], 1.0 + G / (2 * 50.0 * G), rtol=1e-9
    )
    assert obs["free_end_radius"] == 0.0 and obs["n_axis_crossings"] == 0


# ------------------------------------------------------------ branch points
def test_branch_points_match_the_linearized_rod():
    """Default chain (EI / (mu g L^3) = 1e-4, 20 elements, pinned) vs collocation.

    The rod model is inextensible; EA / (mu g L) = 1e4 lowers the ANCF values by
    O(mu g L / EA) = 1e-4 (the chain stretches); 20 cubic elements add < 1e-5.  Bending
    stiffness shifts omega_3 by ~3 % from Kolodner's value, so this is the test that
    resolves EI.
    """
    p = ChainParameters()
    located = located_bifurcations(p, omega_max=4.7 * p.omega_scale)
    reference = rod_omegas(p.EI, top="pinned")
    assert located.size == 3
    np.testing.assert_allclose(located, reference, rtol=2e-4)
    assert located[2] / kolodner_omegas(p, 3)[2] - 1 > 0.02  # EI shifts mode 3


def test_clamped_branch_points_converge_to_the_linearized_rod():
    """Clamped top: the bending boundary layer sqrt(EI / (mu g L)) = 0.01 L needs a
    finer mesh; 20 -> 40 elements cuts the error by more than 4 (measured 5.4), and at
    40 elements it is below 5e-4 (measured 2.8e-4)."""
    reference = rod_omegas(1e-4 * G, top="clamped")
    errors = [
        np.abs(located_bifurcations(p, omega_max=4.7 * p.omega_scale) / reference - 1)
        for p in (ChainParameters(top="clamped", n_elements=n) for n in (20, 40))
    ]
    assert np.all(errors[1] < errors[0] / 4)
    assert np.all(errors[1] < 5e-4)


def test_branch_points_approach_kolodner():
    """Nearly inextensible, nearly flexible: omega_n -> (j0_n / 2) sqrt(g / L).

    Along EI / (mu g L^3) = 1e-5, 1e-6, 1e-7 (EA / (mu g L) = 1e5, 10 elements: the
    mesh error is below the EI effect, test_clamped/pinned) the error of the
    first three decreases, the last within 0.5 % (Kolodner; measured 8e-5).  Mode 1
    sits at the extension floor O(mu g L / EA) ~ 3e-6 throughout.
    """
    kol = 0.5 * jn_zeros(0, 3) * math.sqrt(G)
    errors = []
    for ratio in (1e-5, 1e-6, 1e-7):
        p = ChainParameters(EI=ratio * G, EA=1e5 * G, n_elements=10)
        w = located_bifurcations(p, omega_max=4.5 * p.omega_scale)
        errors.append(np.abs(w[:3] / kol - 1))
    errors = np.array(errors)
    assert np.all(errors[-1] < 5e-3)
    assert np.all(errors[0] > errors[-1])
    assert np.all(np.diff(errors[:, 1:], axis=0) < 0)  # modes 2, 3: EI dominates
    assert np.all(errors[:, 0] < 1e-4)  # mode 1: only extension, ~3e-6


def test_mode1_radius_matches_the_string():
    """Free-end radius on branch 1 at omega / sqrt(g/L) = 1.25, 1.5, 2, 3 vs the string.

    EI / (mu g L^3) = 1e-5 and EA / (mu g L) = 1e4: the departures from the string are
    about 3e-4 (measured), well inside the 1 % of the issue; rtol 2e-3 keeps margin.
    """
    p = ChainParameters(EI=1e-5 * G)
    targets = np.array([1.25, 1.5, 2.0, 3.0]) * p.omega_scale
    points = quasi_equilibria_at(p, 1, targets)
    radius = np.array([pt["free_end_radius"] for pt in points])
    reference = np.array([string_free_end_radius(w) for w in targets])
    np.testing.assert_allclose(radius, reference, rtol=2e-3)
    assert all(pt["n_axis_crossings"] == 0 for pt in points)


# ------------------------------------------------------------------ shooting
def test_shooting_monodromy_against_finite_differences():
    """Backward Euler flow: dPhi/dx0 and dPhi/domega vs central differences."""
    chain = ChainModel(ChainParameters(n_elements=3))
    problem = chain_shooting_problem(chain, period=0.2, n_steps=3)
    flow = problem.flows[0]
    rng = np.random.default_rng(3)
    n = chain.n_dof
    x0 = np.concatenate(
        [
            chain.straight_state() + 0.003 * rng.standard_normal(n),
            0.01 * rng.standard_normal(n),
        ]
    )
    omega = 3.3
    state, mono, dpar = flow(x0, omega)
    h = 1e-6
    fd = np.column_stack(
        [
            (flow(x0 + h * e, omega).state - flow(x0 - h * e, omega).state) / (2 * h)
            for e in np.eye(2 * n)
        ]
    )
    # Exact discrete derivatives: only FD truncation and Newton's 1e-12 increment test.
    np.testing.assert_allclose(mono, fd, rtol=0, atol=1e-6 * abs(mono).max())
    # In omega a larger step: the Newton floor (1e-12 |q|) divided by the step must
    # stay below the tolerance; truncation is O(hw^2) = 1e-6 relative.
    hw = 1e-3
    fdw = (flow(x0, omega + hw).state - flow(x0, omega - hw).state) / (2 * hw)
    np.testing.assert_allclose(dpar, fdw, rtol=0, atol=1e-5 * abs(dpar).max())


def test_gyroscopic_eigenvalues_of_the_straight_chain():
    """3D rotating frame about the straight chain: s = i (+-w_k - omega).

    w_k from the planar model's in-plane modal problem at omega = 0 (independent of the
    3D element and of the Coriolis matrix).
    """
    p = ChainParameters(n_elements=6)
    c2, c3 = ChainModel(p), ChainModel(p.with_model("3d"))
    from ancf_core.solvers.newton import solve_newton

    def straight(chain):
        pr = ChainEquilibrium(chain)
        return solve_newton(
            lambda u: pr.residual(u, 0.0),
            lambda u: pr.jacobian(u, 0.0),
            chain.straight_state(),
        ).u

    q2, q3 = straight(c2), straight(c3)
    k = sla.eigh(
        c2.jacobians(q2, np.zeros(c2.n_dof), 0.0)[0].toarray(),
        c2.M.toarray(),
        eigvals_only=True,
    )
    w = np.sqrt(k[:3])  # the three lowest pendulum modes
    omega = 2.0
    s = gyroscopic_eigenvalues(c3, q3, omega)
    np.testing.assert_allclose(s.real, 0.0, atol=1e-6 * np.abs(s).max())
    imag = np.sort(s.imag)
    for wk in w:
        for target in (wk - omega, -wk - omega, wk + omega, -wk + omega):
            # |s| up to 1e4 rad/s (axial): round-off ~1e-9 relative to that.
            assert np.min(np.abs(imag - target)) < 1e-6 * (1 + abs(target))


def test_planar_3d_model_reproduces_the_2d_branch_points():
    """The cable restricted to y = 0 has the planar beam's energy: same omega_n."""
    p = ChainParameters()
    w2 = located_bifurcations(p, omega_max=3.0 * p.omega_scale)
    w3 = located_bifurcations(p.with_model("3d"), omega_max=3.0 * p.omega_scale)
    np.testing.assert_allclose(w3, w2, rtol=1e-9)


def test_trivial_multipliers_of_the_3d_rotating_frame_shooting():
    """A planar mode-1 shape in the unconstrained 3D model: rotation about the axis is a
    symmetry, so the monodromy has multiplier 1 (its generator E q is a fixed vector),
    and the shape is a fixed point."""
    p = ChainParameters(n_elements=4)
    omega = 1.5 * p.omega_scale
    shape = quasi_equilibria_at(p, 1, [omega], StudyOptions(stability_3d=False))[0]
    c2, c3 = ChainModel(p), ChainModel(p.with_model("3d"))
    q3 = c2.embed_3d(c2.model.expand(shape["q"]))
    q3_free = q3[c3.model.elim.free]
    problem = chain_shooting_problem(c3, period=0.3, n_steps=3)
    x0 = np.concatenate([q3_free, np.zeros(c3.n_dof)])
    # Newton's residual tolerance in the 2D solve (1e-9 mu g L) bounds the fixed-point
    # residual of the (exact) equilibrium to ~1e-10 m.
    np.testing.assert_allclose(problem.residual(x0, omega), 0.0, atol=1e-9)
    mono = problem.monodromy(x0, omega)
    nodes = q3.reshape(-1, 6)
    Eq = np.column_stack(
        [
            -nodes[:, 1],
            nodes[:, 0],
            0 * nodes[:, 0],
            -nodes[:, 4],
            nodes[:, 3],
            0 * nodes[:, 0],
        ]
    ).ravel()
    g = np.concatenate([Eq[c3.model.elim.free], np.zeros(c3.n_dof)])  # e_z x (r, r')
    np.testing.assert_allclose(mono @ g, g, atol=1e-8 * np.linalg.norm(g))
    mult = np.linalg.eigvals(mono)
    assert np.min(np.abs(mult - 1.0)) < 1e-6
