"""Inertial-frame shooting (T = 2 pi / omega) against independent references.

References:

* Derivatives of the generalized-alpha flow map: central finite differences of the
  same map (exact discrete sensitivities must agree to the FD truncation error).
* Two implementations of the same discrete flow: the compiled engine's
  (``EngineFlow``, the default of ``InertialChainShooting``) and the Python
  ``AlphaFlow`` (dense LAPACK, its own Newton): the maps, their derivatives and the
  shooting fixed points agree to the Newton tolerances.
* Generalized-alpha (Chung & Hulbert, J. Appl. Mech. 60 (1993) 371-375): second-order
  accurate, so the multipliers of a harmonic oscillator over one period approach
  exp(+-i nu T) = 1 with error ratio 4 per halving of h; all roots tend to -rho_inf as
  nu h -> infinity (the parameters are chosen so), so a stiff mode's multiplier over N
  steps has modulus rho_inf^N.
* The direct method (rotating-frame static equilibrium, verified in test_chain.py
  against the linearized rod, Kolodner and the inextensible string): the inertial
  fixed point must converge to it at second order in the step.
* Angular momentum: ``Model.angular_momentum`` of ancf_core (an independent
  implementation of int mu r x r').
* Gyroscopic eigenvalues s of the rotating-frame linearization (chain.py): the
  Floquet multipliers over T are exp(s T) (the coordinate change between the frames is
  T-periodic and the identity after one revolution).
"""

import math

import numpy as np
import pytest
import scipy.sparse as sp

from helicoseir_study.alpha_flow import AlphaFlow
from helicoseir_study.chain import ChainModel, ChainParameters, gyroscopic_stability
from helicoseir_study.continuation import NewtonOptions, solve_at
from helicoseir_study.inertial import InertialChainShooting, rotation_generator
from helicoseir_study.study import StudyOptions, quasi_equilibria_at, run_study


# --------------------------------------------------------------- the flow map
def _toy_flow(state):
    """A damped, nonlinear 2-DOF system with a parameter in force and period."""
    M = sp.diags([1.0, 2.0]).tocsc()

    def force(q, v, p):
        return np.array(
            [
                -q[0] - q[0] ** 3 - 0.1 * v[0] + p * q[1],
                -2.0 * q[1] + 0.5 * q[0] ** 2 - 0.2 * v[1] * q[0],
            ]
        )

    def jacobians(q, v, p):
        dfdq = np.array([[-1.0 - 3.0 * q[0] ** 2, p], [q[0] - 0.2 * v[1], -2.0]])
        dfdv = np.array([[-0.1, 0.0], [0.0, -0.2 * q[0]]])
        return sp.csc_matrix(-dfdq), sp.csc_matrix(-dfdv)

    def dforce(q, v, p):
        return np.array([q[1], 0.0])

    def period(p):
        return 1.0 + 0.1 * p, 0.1

    return AlphaFlow(
        M, force, jacobians, dforce, period, n_steps=12, rho_inf=0.6, state=state
    )


@pytest.mark.parametrize("state", ["qv", "full"])
def test_alpha_flow_sensitivities_against_finite_differences(state):
    flow = _toy_flow(state)
    x0 = np.array([0.7, -0.3, 0.2, 0.5])
    if state == "full":
        x0 = np.concatenate([x0, [0.1, -0.2, 0.15, -0.1]])
    p = 0.8
    res = flow(x0, p)
    h = 1e-6
    fd = np.column_stack(
        [
            (flow(x0 + h * e, p).state - flow(x0 - h * e, p).state) / (2 * h)
            for e in np.eye(x0.size)
        ]
    )
    # Truncation O(h^2 |Phi'''|) ~ 1e-12; Newton stops at 1e-14 relative increments.
    np.testing.assert_allclose(res.monodromy, fd, rtol=0, atol=1e-7)
    fdp = (flow(x0, p + h).state - flow(x0, p - h).state) / (2 * h)
    np.testing.assert_allclose(res.dparam, fdp, rtol=0, atol=1e-7)


def _oscillator(nu, n_steps, rho_inf=0.7, period=None, state="qv"):
    return AlphaFlow(
        sp.identity(1, format="csc"),
        lambda q, v, p: -nu * nu * q,
        lambda q, v, p: (nu * nu * sp.identity(1, format="csc"), sp.csc_matrix((1, 1))),
        None,
        2.0 * math.pi / nu if period is None else period,
        n_steps=n_steps,
        rho_inf=rho_inf,
        state=state,
    )


def test_alpha_flow_is_second_order_and_damps_at_rho_inf():
    nu = 3.0
    errors = []
    for n in (25, 50, 100):
        mono = _oscillator(nu, n)(np.array([1.0, 0.0]), 0.0).monodromy
        errors.append(np.max(np.abs(np.linalg.eigvals(mono) - 1.0)))
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    np.testing.assert_allclose(ratios, 4.0, rtol=0.1)
    # nu h = 1e7: the three roots of the one-step map are -rho_inf to O(1 / (nu h))
    # (a near-triple root: splitting ~ (nu h)^(-1/3)); on the whole state (q, v, a,
    # abar) the map over N steps has them to the power N, and 0 (a follows q, v).
    stiff = _oscillator(1e7, 3, rho_inf=0.7, period=3.0, state="full")
    x = stiff.consistent_state(np.array([1e-12]), np.array([0.0]), 0.0)
    moduli = np.sort(np.abs(np.linalg.eigvals(stiff(x, 0.0).monodromy)))[::-1]
    np.testing.assert_allclose(moduli[:3], 0.7**3, rtol=1e-3)
    assert moduli[3] < 1e-12


def test_alpha_flow_refuses_bad_input():
    with pytest.raises(ValueError, match="rho_inf"):
        _oscillator(1.0, 4, rho_inf=1.0)
    with pytest.raises(ValueError, match="n_steps"):
        _oscillator(1.0, 0)
    with pytest.raises(ValueError, match="state"):
        AlphaFlow(sp.identity(1), None, None, None, 1.0, state="qva")
    with pytest.raises(ValueError, match="NaN"):
        _oscillator(1.0, 4)(np.array([np.nan, 0.0]), 0.0)
    with pytest.raises(ValueError, match="shape"):
        _oscillator(1.0, 4)(np.zeros(3), 0.0)


# ------------------------------------------------------------- the chain
@pytest.fixture(scope="module")
def mode1():
    """The 4-element chain's mode-1 shape at 1.5 sqrt(g/L), by the direct method."""
    p = ChainParameters(n_elements=4)
    omega = 1.5 * p.omega_scale
    shape = quasi_equilibria_at(p, 1, [omega], StudyOptions(stability_3d=False))[0]
    c2, c3 = ChainModel(p), ChainModel(p.with_model("3d"))
    q3 = c2.embed_3d(c2.model.expand(shape["q"]))[c3.model.elim.free]
    return c3, q3, omega, shape


def _solve(shooting, q, omega):
    u, _ = solve_at(
        shooting,
        shooting.initial_unknowns(q, omega),
        omega,
        NewtonOptions.continuation(tol=1e-10, max_iter=20),
    )
    return u


def test_rotation_generator_and_angular_momentum(mode1):
    c3, q3, omega, _ = mode1
    J = rotation_generator(c3)
    np.testing.assert_allclose((J + J.T).toarray(), 0.0, atol=0)
    pos = c3.node_positions(q3)
    rotated = c3.node_positions(q3 + 1e-6 * (J @ q3))  # positions are linear in q
    np.testing.assert_allclose(
        (rotated - pos) / 1e-6,
        np.column_stack([-pos[:, 1], pos[:, 0], 0 * pos[:, 0]]),
        atol=1e-9,
    )
    shooting = InertialChainShooting(c3, q3, omega, n_steps=8)
    x = shooting.state(q3, omega)
    n = c3.n_dof
    L = c3.model.angular_momentum(
        c3.model.expand(x[:n]), c3.model.expand_velocity(x[n : 2 * n])
    )
    np.testing.assert_allclose(shooting.angular_momentum(x), L[2], rtol=1e-12)
    # dL_z against its gradient, the unfolding direction of the shooting problem
    rng = np.random.default_rng(0)
    d = np.concatenate([rng.standard_normal(2 * n), np.zeros(2 * n)])
    h = 1e-6
    fd = (
        shooting.angular_momentum(x + h * d) - shooting.angular_momentum(x - h * d)
    ) / (2 * h)
    grad = shooting.angular_momentum_gradient @ x
    np.testing.assert_allclose(grad @ d, fd, rtol=1e-8)


def test_engine_flow_equals_the_python_flow_on_the_chain(mode1):
    """The same scheme (rho_inf 0.7, 32 steps per revolution, state (q, v, c a, c
    abar)) by the compiled engine and by AlphaFlow from the same state."""
    c3, q3, omega, _ = mode1
    engine = InertialChainShooting(c3, q3, omega, n_steps=32)
    python = InertialChainShooting(c3, q3, omega, n_steps=32, flow="python")
    assert engine.flow_kind == "engine" and python.flow_kind == "python"
    x = engine.state(q3, omega)
    np.testing.assert_allclose(python.state(q3, omega), x, rtol=1e-13, atol=1e-13)
    a, b = engine.flows[0](x, omega), python.flows[0](x, omega)
    # Newton stops at 1e-13 |q| (engine) and 1e-12 (AlphaFlow): positions ~1 m
    np.testing.assert_allclose(a.state, b.state, rtol=0, atol=1e-10)
    # the monodromy's entries reach ~1e3 (derivatives in the scaled accelerations);
    # the two iterates' tolerances, amplified by the stiff axial terms, leave ~1e-9
    # of that (measured 8e-10 at 64 steps)
    scale = float(np.max(np.abs(b.monodromy)))
    np.testing.assert_allclose(a.monodromy, b.monodromy, rtol=0, atol=1e-8 * scale)
    np.testing.assert_allclose(
        a.dparam, b.dparam, rtol=0, atol=1e-8 * float(np.max(np.abs(b.dparam)))
    )
    # the same discrete fixed-point problem: the same solution to the shooting
    # Newton's tolerance (1e-10)
    u_engine, u_python = _solve(engine, q3, omega), _solve(python, q3, omega)
    n = c3.n_dof
    np.testing.assert_allclose(u_engine[: 4 * n], u_python[: 4 * n], rtol=0, atol=1e-9)


def test_inertial_shooting_converges_to_the_direct_equilibrium(mode1):
    """Free-end radius: error ratio 4 per doubling of the steps (second order), the
    Richardson extrapolation equals the direct solution; the unfolding sigma and the
    two trivial multipliers' distance from 1 vanish with the step."""
    c3, q3, omega, shape = mode1
    direct = shape["free_end_radius"]
    radius, sigma, trivial = [], [], []
    for n_steps in (32, 64, 128):
        shooting = InertialChainShooting(c3, q3, omega, n_steps=n_steps)
        u = _solve(shooting, q3, omega)
        rec = shooting.problem.record(u, omega)
        radius.append(rec["free_end_radius"])
        sigma.append(abs(rec["shift_0"]))
        n_unstable, mult = shooting.problem.stability(u, omega)
        assert n_unstable == 0  # the mode-1 branch is stable in 3D (gyroscopic too)
        trivial.append(np.sort(np.abs(mult - 1.0))[1])
    err = np.abs(np.array(radius) - direct)
    np.testing.assert_allclose(err[:-1] / err[1:], 4.0, rtol=0.1)
    richardson = (4.0 * radius[2] - radius[1]) / 3.0
    assert abs(richardson - direct) < 1e-5 * direct
    assert sigma[0] > 2.0 * sigma[1] > 4.0 * sigma[2]
    assert trivial[0] > 2.0 * trivial[1] > 4.0 * trivial[2]
    assert trivial[2] < 1e-3


def test_clamped_top_converges_at_second_order():
    """The clamped top (tangent held along the axis) keeps the rotational symmetry and
    the conservation of L_z (the clamp's moment has no axial component)."""
    p = ChainParameters(n_elements=4, top="clamped")
    omega = 1.5 * p.omega_scale
    shape = quasi_equilibria_at(p, 1, [omega], StudyOptions(stability_3d=False))[0]
    c2, c3 = ChainModel(p), ChainModel(p.with_model("3d"))
    q3 = c2.embed_3d(c2.model.expand(shape["q"]))[c3.model.elim.free]
    err = []
    for n_steps in (64, 128):
        shooting = InertialChainShooting(c3, q3, omega, n_steps=n_steps)
        u = _solve(shooting, q3, omega)
        rec = shooting.problem.record(u, omega)
        err.append(abs(rec["free_end_radius"] - shape["free_end_radius"]))
    np.testing.assert_allclose(err[0] / err[1], 4.0, rtol=0.1)


def test_multiple_shooting_is_the_same_discrete_problem(mode1):
    """Two segments of 16 steps pass the scheme's whole state: same fixed point."""
    c3, q3, omega, _ = mode1
    single = InertialChainShooting(c3, q3, omega, n_steps=32)
    double = InertialChainShooting(c3, q3, omega, n_steps=32, n_segments=2)
    u1 = _solve(single, q3, omega)
    u2 = _solve(double, q3, omega)
    n = c3.n_dof
    np.testing.assert_allclose(u2[: 4 * n], u1[: 4 * n], rtol=0, atol=1e-9)
    np.testing.assert_allclose(
        np.abs(single.problem.stability(u1, omega)[1][:6]),
        np.abs(double.problem.stability(u2, omega)[1][:6]),
        atol=1e-7,
    )


def test_floquet_multipliers_match_the_gyroscopic_eigenvalues():
    """Default 20-element chain, mode 2 at 4.45 sqrt(g/L): the gyroscopic analysis
    finds a flutter pair (Re s > 0); the inertial shooting's multipliers must count it
    and have |mu| = exp(Re s T) to the scheme's accuracy (N = 128: ~0.2 %)."""
    p = ChainParameters()
    omega = 4.45 * p.omega_scale
    shape = quasi_equilibria_at(p, 2, [omega], StudyOptions(stability_3d=False))[0]
    c2, c3 = ChainModel(p), ChainModel(p.with_model("3d"))
    q3 = c2.embed_3d(c2.model.expand(shape["q"]))[c3.model.elim.free]
    gyro = gyroscopic_stability(c3, q3, omega)
    assert gyro["n_unstable"] == 2
    shooting = InertialChainShooting(c3, q3, omega, n_steps=128)
    u = _solve(shooting, q3, omega)
    n_unstable, mult = shooting.problem.stability(u, omega)
    assert n_unstable == 2
    growth = math.exp(float(gyro["eigenvalues"][0].real) * 2.0 * math.pi / omega)
    np.testing.assert_allclose(np.abs(mult[:2]), growth, rtol=5e-3)


def test_inertial_shooting_refuses_bad_input(mode1):
    c3, q3, omega, _ = mode1
    with pytest.raises(ValueError, match="axis"):
        InertialChainShooting(c3, c3.straight_state(), omega)
    with pytest.raises(ValueError, match="multiple"):
        InertialChainShooting(c3, q3, omega, n_steps=33, n_segments=2)
    with pytest.raises(ValueError, match="omega_ref"):
        InertialChainShooting(c3, q3, -1.0)
    with pytest.raises(ValueError, match="flow must be"):
        InertialChainShooting(c3, q3, omega, flow="fortran")
    planar = ChainModel(c3.params, planar=True)
    with pytest.raises(ValueError, match="planar"):
        rotation_generator(planar)
    with pytest.raises(ValueError, match="frame"):
        StudyOptions(frame="inertial")  # needs method='shooting'
    with pytest.raises(ValueError, match="model='3d'"):
        run_study(
            ChainParameters(n_elements=2),
            StudyOptions(method="shooting", frame="inertial"),
        )


def test_inertial_study_follows_the_mode1_branch():
    """The study's inertial branch: stable in 3D, on the direct branch to the scheme's
    O(h^2) error (5e-3 of the radius at 32 steps per revolution, measured above)."""
    p = ChainParameters(n_elements=4, model="3d")
    options = StudyOptions(
        modes=(1,),
        method="shooting",
        frame="inertial",
        omega_max=1.5 * p.omega_scale,
        stability_3d=False,
        ds_max=0.3,
        inertial_steps=32,
    )
    ds = run_study(p, options)
    b = ds.isel(branch=1)
    n = int(b["n_points"])
    assert str(b["status"].values) == "completed" and n >= 3
    assert np.all(b["stable"].values[:n] == 1)
    w = b["omega"].values[:n]
    # The direct branch of the same chain, finely stepped, interpolated at those w.
    direct = run_study(
        p.with_model("2d"),
        StudyOptions(
            modes=(1,), omega_max=1.55 * p.omega_scale, stability_3d=False, ds_max=0.01
        ),
    ).isel(branch=1)
    m = int(direct["n_points"])
    ref = np.interp(w, direct["omega"].values[:m], direct["free_end_radius"].values[:m])
    radius = b["free_end_radius"].values[:n]
    # Near omega_1 the radius grows like sqrt(omega - omega_1): the scheme's O(h^2)
    # shift of the branch point dominates there (measured: 0.023 L at 1.06 omega_1
    # with 32 steps); further out the relative error is the 32-step error measured
    # above (5e-3 at 1.5 sqrt(g/L), 8e-3 at 1.15 omega_1).
    np.testing.assert_allclose(radius, ref, rtol=0, atol=3e-2 * p.length)
    far = w > 1.15 * float(ds.attrs["bifurcation_omega"][0])
    assert np.count_nonzero(far) >= 2
    np.testing.assert_allclose(radius[far], ref[far], rtol=1e-2)
    assert ds["eigenvalue_real"].attrs["units"] == "1"
    assert "3D" in ds["stable"].attrs["long_name"]


def test_cli_refuses_the_inertial_frame_without_the_3d_shooting(capsys):
    from ancf_core.cli import main

    for extra in (["--method", "direct"], ["--model", "2d"]):
        code = main(["helicoseir", "--frame", "inertial", *extra, "--quiet"])
        assert code == 2
        err = capsys.readouterr().err
        assert "--frame inertial needs --method shooting and --model 3d" in err
        assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("mode, omega_scaled, steps", [(2, 3.6, 32), (3, 5.0, 64)])
def test_inertial_shooting_of_modes_2_and_3_converges_to_the_direct_equilibrium(
    mode, omega_scaled, steps
):
    """Modes 2 and 3 of the 6-element chain at 1.3 and 1.12 omega_n (Kolodner:
    omega_2 = 2.76, omega_3 = 4.33 sqrt(g/L); this chain's 2.78 and 4.46): the
    free-end radius of the inertial fixed point approaches the direct (rotating-frame)
    equilibrium of the same chain at second order in the step (error ratio 4 per
    doubling). Mode 3 starts at 64 steps per revolution (at 32 a step's Newton fails
    on the faster shape); a Newton started from the direct shape at 5.4 sqrt(g/L)
    diverges at every step count (the continuation reaches such speeds along the
    branch)."""
    p = ChainParameters(n_elements=6)
    omega = omega_scaled * p.omega_scale
    shape = quasi_equilibria_at(p, mode, [omega], StudyOptions(stability_3d=False))[0]
    c2, c3 = ChainModel(p), ChainModel(p.with_model("3d"))
    q3 = c2.embed_3d(c2.model.expand(shape["q"]))[c3.model.elim.free]
    assert shape["n_axis_crossings"] == mode - 1  # the mode's shape, not another
    err = []
    for n_steps in (steps, 2 * steps, 4 * steps):
        shooting = InertialChainShooting(c3, q3, omega, n_steps=n_steps)
        rec = shooting.problem.record(_solve(shooting, q3, omega), omega)
        err.append(abs(rec["free_end_radius"] - shape["free_end_radius"]))
    np.testing.assert_allclose(np.array(err[:-1]) / np.array(err[1:]), 4.0, rtol=0.15)
    assert err[1] < 1e-2 * shape["free_end_radius"]


@pytest.mark.parametrize(
    "given, values, expected",
    [
        ({}, {}, ("shooting", "inertial", "3d")),  # the default
        ({"method": "direct"}, {}, ("direct", "rotating", None)),  # its cross-check
        ({}, {"model": "2d"}, ("direct", "rotating", "2d")),
        ({"method": "shooting"}, {"model": "2d"}, ("shooting", "rotating", "2d")),
        ({"frame": "rotating"}, {}, ("shooting", "rotating", None)),
        ({"method": "shooting"}, {"model": "3d"}, ("shooting", "inertial", "3d")),
    ],
)
def test_cli_defaults_to_inertial_shooting(given, values, expected):
    import argparse

    from helicoseir_study.cli import _resolve_method

    args = argparse.Namespace(**{"method": None, "frame": None, **given})
    values = dict(values)
    _resolve_method(args, values)
    assert (args.method, args.frame, values.get("model")) == expected
