"""Continuation engine on closed-form problems.

Every reference value is derived in the test's docstring or comment from the closed-form
problem; none comes from an earlier run of the code.
"""

import math

import numpy as np
import pytest
import scipy.sparse as sp

from helicoseir_study.continuation import (
    CallableProblem,
    ContinuationOptions,
    Natural,
    NewtonDidNotConverge,
    NewtonOptions,
    PseudoArclength,
    bifurcating_direction,
    continuation,
    continuation_both_directions,
    continuation_from_branch_point,
    iter_branch,
    switch_branch,
)

# Newton tolerance 1e-13 on O(1) residuals: located parameters then carry at most ~1e-13
# from Newton; the location itself is to an arclength interval of LOCATE (1e-10).
NEWTON = NewtonOptions.continuation(tol=1e-13)
LOCATE = 1e-10


def options(**kw):
    base = dict(ds=0.05, ds_min=1e-9, ds_max=0.2, locate_tol=LOCATE, newton=NEWTON)
    base.update(kw)
    return ContinuationOptions(**base)


def scalar_problem(f, fx, fp, stability=False, sparse=False):
    """Wrap scalar closed forms; stability of x' = f: n_unstable = [f_x > 0]."""

    def jac(x, p):
        value = np.array([[fx(x[0], p)]])
        return sp.csc_matrix(value) if sparse else value

    stab = None
    if stability:

        def stab(x, p):
            ev = np.array([fx(x[0], p)])
            return int(np.sum(ev > 0)), ev

    return CallableProblem(
        lambda x, p: np.array([f(x[0], p)]),
        jac,
        lambda x, p: np.array([fp(x[0], p)]),
        stability_fn=stab,
    )


FOLD = scalar_problem(
    lambda x, p: p + x - x**3 / 3, lambda x, p: 1 - x**2, lambda x, p: 1.0
)


def test_fold_of_cubic_located_and_passed():
    """param + x - x^3/3 = 0: param = x^3/3 - x, dparam/dx = x^2 - 1 = 0 at x = -1
    (param = 2/3) and x = 1 (param = -2/3). Start on x = -2 (param = -8/3 + 2 =
    -2/3)."""
    branch = continuation(
        FOLD,
        PseudoArclength(),
        options(param_min=-1.0, param_max=1.0),
        u0=[-2.1],
        param0=-2 / 3,
    )
    assert branch.status == "completed", branch.message
    folds = branch.special_points("fold")
    assert len(folds) == 2
    for point, x_ref, p_ref in zip(folds, (-1.0, 1.0), (2 / 3, -2 / 3), strict=True):
        # x is linear in the arclength at a fold: error <= locate_tol times |dx/ds| <= 1
        np.testing.assert_allclose(point.u[0], x_ref, rtol=0, atol=1e-8)
        # param is quadratic in x there, so only Newton's residual tolerance shows
        np.testing.assert_allclose(point.param, p_ref, rtol=0, atol=1e-12)
        assert abs(point.tangent[-1]) < 1e-6  # the test function vanishes at the fold
    # Orientation kept through both folds: the branch is a graph over x, x increases.
    assert np.all(np.diff(branch.states[:, 0]) > 0)
    # Start corrected onto the exact root x = -2; end exactly at the bound param = 1.
    np.testing.assert_allclose(branch[0].u[0], -2.0, rtol=0, atol=1e-12)
    assert branch[-1].point_type == "endpoint"
    np.testing.assert_allclose(branch[-1].param, 1.0, rtol=0, atol=1e-14)
    for point in branch:
        res = point.param + point.u[0] - point.u[0] ** 3 / 3
        assert abs(res) <= 1e-13


def test_fold_of_x3_minus_x_plus_lambda_with_sparse_jacobian():
    """x^3 - x + lambda = 0: 3x^2 = 1 at x = +-1/sqrt(3), lambda = x - x^3 = +-2/(3 sqrt
    3)."""
    prob = scalar_problem(
        lambda x, p: x**3 - x + p,
        lambda x, p: 3 * x**2 - 1,
        lambda x, p: 1.0,
        sparse=True,
    )
    branch = continuation(
        prob,
        "arclength",
        options(param_min=-2.0, param_max=2.0),
        u0=[1.5],
        param0=-1.875,
    )
    assert branch.status == "completed", branch.message
    folds = branch.special_points("fold")
    xs = sorted(p.u[0] for p in folds)
    np.testing.assert_allclose(
        xs, [-1 / math.sqrt(3), 1 / math.sqrt(3)], rtol=0, atol=1e-8
    )
    for p in folds:
        np.testing.assert_allclose(p.param, p.u[0] - p.u[0] ** 3, rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        sorted(p.param for p in folds),
        [-2 / (3 * math.sqrt(3)), 2 / (3 * math.sqrt(3))],
        rtol=0,
        atol=1e-12,
    )


def test_natural_continuation_stops_at_the_fold():
    """Natural continuation from x = -2 in increasing param cannot pass param = 2/3."""
    branch = continuation(
        FOLD, Natural(), options(param_max=1.0), u0=[-2.0], param0=-2 / 3
    )
    assert branch.status == "fold"
    assert "fold" in branch.message
    # It gets up to the fold: the step collapsed (ds_min = 1e-9) just before param =
    # 2/3.
    assert 2 / 3 - 1e-6 < branch.params[-1] <= 2 / 3 + 1e-12
    # Points before the fold are on the exact branch (x in [-2, -1]).
    xs = branch.states[:, 0]
    np.testing.assert_allclose(branch.params, xs**3 / 3 - xs, rtol=0, atol=1e-12)
    assert np.all(xs <= -1 + 1e-2)


PITCHFORK = scalar_problem(
    lambda x, lam: x * (lam - x**2),
    lambda x, lam: lam - 3 * x**2,
    lambda x, lam: x,
    stability=True,
)


def test_pitchfork_branch_point_and_switching():
    """x (lambda - x^2) = 0: trivial branch x = 0, f_x = lambda changes sign at lambda =
    0; bifurcating branch lambda = x^2, where f_x = -2 lambda < 0 (stable)."""
    trivial = continuation(
        PITCHFORK, "arclength", options(param_max=1.0), u0=[0.0], param0=-1.0
    )
    assert trivial.status == "completed"
    (bp,) = trivial.special_points("branch_point")
    np.testing.assert_allclose(bp.param, 0.0, rtol=0, atol=LOCATE)
    before = [p.n_unstable for p in trivial if p.param < -1e-6]
    after = [p.n_unstable for p in trivial if p.param > 1e-6]
    assert set(before) == {0} and set(after) == {1}
    signs = []
    for direction in (1, -1):
        new = continuation_from_branch_point(
            PITCHFORK, bp, "arclength", options(param_max=1.0), direction=direction
        )
        assert new.status == "completed", new.message
        x, lam = new.states[:, 0], new.params
        np.testing.assert_allclose(lam, x**2, rtol=0, atol=1e-12)
        np.testing.assert_allclose(abs(x[-1]), 1.0, rtol=0, atol=1e-12)
        assert set(new.n_unstable) == {0}
        signs.append(np.sign(x[-1]))
    assert sorted(signs) == [-1, 1]


def test_transcritical_exchange_of_stability():
    """x (lambda - x) = 0: branches x = 0 and x = lambda cross at lambda = 0; on x =
    lambda f_x = lambda - 2x = -lambda, so it is unstable for lambda < 0 and stable for
    lambda > 0."""
    prob = scalar_problem(
        lambda x, lam: x * (lam - x),
        lambda x, lam: lam - 2 * x,
        lambda x, lam: x,
        stability=True,
    )
    opts = options(param_min=-1.0, param_max=1.0)
    trivial = continuation(prob, "arclength", opts, u0=[0.0], param0=-1.0)
    (bp,) = trivial.special_points("branch_point")
    np.testing.assert_allclose(bp.param, 0.0, rtol=0, atol=LOCATE)
    ends = []
    for direction in (1, -1):
        new = continuation_from_branch_point(
            prob, bp, "arclength", opts, direction=direction
        )
        assert new.status == "completed", new.message
        np.testing.assert_allclose(new.states[:, 0], new.params, rtol=0, atol=1e-12)
        for p in new:
            assert p.n_unstable == (1 if p.param < 0 else 0)
        ends.append(new.params[-1])
    np.testing.assert_allclose(sorted(ends), [-1.0, 1.0], rtol=0, atol=1e-14)


@pytest.mark.parametrize("sparse", [False, True])
def test_two_dimensional_pitchfork_null_vector_path(sparse):
    """F(u) = Q G(Q^T u), G(v) = (v1 (lambda - v1^2), v2 + v1^2), Q a rotation by 0.4
    rad, with the weighted metric a . diag(1, 4) b. Trivial branch u = 0; at lambda = 0
    the kernel of [J, F_p] adds Q e1 (in u; 0 in lambda); bifurcating branch v1^2 =
    lambda, v2 = -lambda.
    """
    th = 0.4
    q = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    w = np.diag([1.0, 4.0])

    class Rotated:
        def residual(self, u, lam):
            v = q.T @ u
            return q @ np.array([v[0] * (lam - v[0] ** 2), v[1] + v[0] ** 2])

        def jacobian(self, u, lam):
            v = q.T @ u
            jac = q @ np.array([[lam - 3 * v[0] ** 2, 0.0], [2 * v[0], 1.0]]) @ q.T
            # sparse: exercises the splu determinant sign and inverse-iteration kernel
            return sp.csc_matrix(jac) if sparse else jac

        def dresidual_dparam(self, u, lam):
            v = q.T @ u
            return q @ np.array([v[0], 0.0])

        def inner(self, a, b):
            return float(a @ w @ b)

    prob = Rotated()
    trivial = continuation(
        prob, "arclength", options(param_max=1.0), u0=[0.0, 0.0], param0=-1.0
    )
    (bp,) = trivial.special_points("branch_point")
    np.testing.assert_allclose(bp.param, 0.0, rtol=0, atol=LOCATE)
    phi = bifurcating_direction(prob, bp)
    kernel = np.append(q[:, 0], 0.0)
    cos = abs(phi @ kernel) / np.linalg.norm(phi)
    np.testing.assert_allclose(cos, 1.0, rtol=0, atol=1e-9)
    u, lam, tangent = switch_branch(prob, bp, options(), amplitude=0.05)
    assert lam > 0
    new = continuation(
        prob, "arclength", options(param_max=1.0), u0=u, param0=lam, tangent=tangent
    )
    assert new.status == "completed", new.message
    v = new.states @ q  # rows: (Q^T u)^T
    np.testing.assert_allclose(v[:, 0] ** 2, new.params, rtol=0, atol=1e-12)
    np.testing.assert_allclose(v[:, 1], -new.params, rtol=0, atol=1e-12)


def test_hopf_of_equilibrium_is_a_stability_change():
    """u' = [[mu, -1], [1, mu]] u: eigenvalues mu +- i cross the imaginary axis at mu =
    0, det J = mu^2 + 1 > 0 (no branch point, no fold): n_unstable 0 -> 2 at mu = 0."""

    def jac(u, m):
        return np.array([[m, -1.0], [1.0, m]])

    def stab(u, m):
        ev = np.linalg.eigvals(jac(u, m))
        return int(np.sum(ev.real > 0)), ev

    prob = CallableProblem(
        lambda u, m: jac(u, m) @ u, jac, lambda u, m: u.copy(), stability_fn=stab
    )
    branch = continuation(
        prob, "arclength", options(param_max=1.0), u0=[0.0, 0.0], param0=-1.0
    )
    assert [p.point_type for p in branch.special_points()] == ["stability_change"]
    (hopf,) = branch.special_points()
    # Located by bisection to locate_tol in arclength = parameter on this straight
    # branch.
    np.testing.assert_allclose(hopf.param, 0.0, rtol=0, atol=LOCATE)
    assert hopf.n_unstable == 2 and branch[0].n_unstable == 0


def test_problem_raising_midway_keeps_points():
    class Breaks:
        def residual(self, u, p):
            if p > 0.5:
                raise RuntimeError("model blew up at p > 0.5")
            return u - p

        def jacobian(self, u, p):
            return np.eye(1)

        def dresidual_dparam(self, u, p):
            return -np.ones(1)

        def inner(self, a, b):
            return float(a @ b)

    branch = continuation(
        Breaks(), "arclength", options(param_max=2.0), u0=[0.0], param0=0.0
    )
    assert branch.status == "error"
    assert "RuntimeError" in branch.message and "blew up" in branch.message
    assert len(branch) > 3 and np.all(branch.params <= 0.5)
    # x = p exactly on every kept point.
    np.testing.assert_allclose(branch.states[:, 0], branch.params, rtol=0, atol=1e-13)
    # The bare iterator yields the same points, then raises the problem's own exception.
    seen = []
    with pytest.raises(RuntimeError, match="blew up"):
        for p in iter_branch(
            Breaks(), "arclength", options(param_max=2.0), u0=[0.0], param0=0.0
        ):
            seen.append(p.param)
    np.testing.assert_allclose(seen, branch.params, rtol=0, atol=0)


def test_step_size_collapse_and_growth():
    """u = p with NaN residuals beyond p = 0.3: steps grow to ds_max while Newton
    converges in one iteration, then halve until ds_min, and the status says so."""
    prob = CallableProblem(
        lambda u, p: u - p if p <= 0.3 else np.full(1, np.nan),
        lambda u, p: np.eye(1),
        lambda u, p: -np.ones(1),
    )
    opts = options(ds=0.01, ds_max=0.04, ds_min=1e-6)
    branch = continuation(prob, "arclength", opts, u0=[0.0], param0=0.0)
    assert branch.status == "step_size_collapsed", branch.message
    ds = [p.ds for p in branch.points[1:]]
    assert ds[0] == pytest.approx(0.01, rel=1e-15)
    assert max(ds) == pytest.approx(0.04, rel=1e-15)
    # Collapse within ds_min of p = 0.3 in arclength (the branch has slope 1: factor
    # sqrt 2).
    assert 0.3 - 2 * math.sqrt(2) * 1e-6 <= branch.params[-1] <= 0.3


def test_max_steps_both_directions_and_newton_failure_at_start():
    line = CallableProblem(
        lambda u, p: u - 2 * p, lambda u, p: np.eye(1), lambda u, p: -2 * np.ones(1)
    )
    branch = continuation(
        line, "natural", options(ds=0.1, ds_max=0.1, max_steps=4), u0=[0.0], param0=0.0
    )
    assert branch.status == "max_steps" and len(branch) == 5
    assert branch[-1].point_type == "endpoint"
    np.testing.assert_allclose(
        branch.params, [0.0, 0.1, 0.2, 0.3, 0.4], rtol=0, atol=1e-14
    )
    fwd, bwd = continuation_both_directions(
        line, "arclength", options(param_min=-1.0, param_max=1.0), u0=[0.3], param0=0.0
    )
    assert fwd.params[-1] == pytest.approx(1.0, abs=1e-14)
    assert bwd.params[-1] == pytest.approx(-1.0, abs=1e-14)
    np.testing.assert_allclose(bwd.states[:, 0], 2 * bwd.params, rtol=0, atol=1e-13)
    nowhere = CallableProblem(
        lambda u, p: u**2 + 1, lambda u, p: np.diag(2 * u), lambda u, p: np.zeros(1)
    )
    failed = continuation(nowhere, "arclength", options(), u0=[1.0], param0=0.0)
    assert failed.status == "newton_failed" and len(failed) == 0
    with pytest.raises(NewtonDidNotConverge):
        next(iter_branch(nowhere, "arclength", options(), u0=[1.0], param0=0.0))


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        (dict(ds=1.0, ds_max=0.5), "ds="),
        (dict(ds_min=0.0), "ds_min="),
        (dict(direction=0), "direction="),
        (dict(param_min=1.0, param_max=0.0), "param_max="),
        (dict(max_steps=0), "max_steps="),
        (dict(shrink_factor=1.0), "shrink_factor="),
    ],
)
def test_options_validation_names_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        ContinuationOptions(**kwargs)


def test_input_validation():
    with pytest.raises(ValueError, match="tol="):
        NewtonOptions.continuation(tol=-1.0)
    with pytest.raises(ValueError, match="algorithm="):
        continuation(FOLD, "newton", options(), u0=[0.0], param0=0.0)
    with pytest.raises(ValueError, match="u0"):
        continuation(FOLD, "arclength", options(), u0=[np.nan], param0=0.0)
    with pytest.raises(ValueError, match="tangent"):
        continuation(FOLD, "arclength", options(), u0=[0.0], param0=0.0, tangent=[1.0])
    with pytest.raises(ValueError, match="param0"):
        continuation(FOLD, "arclength", options(param_max=-1.0), u0=[0.0], param0=0.0)
    with pytest.raises(TypeError, match="lacks"):
        continuation(object(), "arclength", options(), u0=[0.0], param0=0.0)
    with pytest.raises(ValueError, match="param_weight"):
        PseudoArclength(param_weight=0.0)


def test_natural_continuation_detects_pitchfork_by_det_j():
    """On x = 0, det J = lambda changes sign at lambda = 0 (natural continuation passes
    a branch point, unlike a fold); located to locate_tol in the parameter."""
    branch = continuation(
        PITCHFORK, Natural(), options(param_max=1.0), u0=[0.0], param0=-1.0
    )
    assert branch.status == "completed"
    (bp,) = branch.special_points("branch_point")
    np.testing.assert_allclose(bp.param, 0.0, rtol=0, atol=LOCATE)


def test_branch_tables_norm_bound_and_explicit_kernel_vector():
    """Pitchfork again: switching along the known kernel (1, 0) (x, then lambda) gives
    the branch lambda = x^2; |u| = |x| > 0.5 ends it at the first point beyond 0.5."""
    trivial = continuation(
        PITCHFORK, "arclength", options(param_max=1.0), u0=[0.0], param0=-1.0
    )
    assert (
        trivial.point_types[0] == "endpoint" and "branch_point" in trivial.point_types
    )
    table = trivial.eigenvalue_table()
    assert table.shape == (len(trivial), 1)
    # eigenvalue of x' = x (lambda - x^2) on x = 0 is lambda itself
    np.testing.assert_allclose(table[:, 0].real, trivial.params, rtol=0, atol=1e-12)
    (bp,) = trivial.special_points("branch_point")
    new = continuation_from_branch_point(
        PITCHFORK,
        bp,
        "arclength",
        options(param_max=1.0, u_norm_max=0.5),
        kernel_vector=np.array([2.0, 0.0]),
        direction=-1,
    )
    assert new.status == "u_norm_bound", new.message
    x = new.states[:, 0]
    assert np.all(x < 0) and abs(x[-1]) > 0.5 and np.all(np.abs(x[:-1]) <= 0.5)
    np.testing.assert_allclose(new.params, x**2, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="kernel_vector"):
        switch_branch(PITCHFORK, bp, options(), kernel_vector=np.zeros(2))


def test_docstring_examples_run():
    """The public docstring examples are executed (they assert closed-form values)."""
    import doctest

    import helicoseir_study.continuation.branch as branch_module
    import helicoseir_study.continuation.corrector as corrector_module
    import helicoseir_study.continuation.protocol as protocol_module
    import helicoseir_study.continuation.switching as switching_module
    import helicoseir_study.shooting as shooting_module

    modules = (
        branch_module,
        corrector_module,
        protocol_module,
        switching_module,
        shooting_module,
    )
    for module in modules:
        result = doctest.testmod(module)
        assert result.failed == 0 and result.attempted > 0, module.__name__


def test_discrete_elastica_branch_points_and_buckled_branch():
    """u'' + lambda sin u = 0, u(0) = u(1) = 0, central differences on N interior nodes.
    On u = 0, J = D2 + lambda I is singular at the eigenvalues of -D2,
    lambda_k = (4 / h^2) sin^2(k pi h / 2), with kernel sin(k pi x_i) (the discrete sine
    transform, exact for the tridiagonal matrix). The stability of u_t = F(u) counts the
    positive eigenvalues lambda - lambda_j of J: one more after each branch point."""
    n = 30
    h = 1.0 / (n + 1)
    xs = h * np.arange(1, n + 1)
    d2 = sp.diags([np.ones(n - 1), -2 * np.ones(n), np.ones(n - 1)], [-1, 0, 1]) / h**2
    d2 = sp.csc_matrix(d2)

    def stab(u, lam):
        ev = np.linalg.eigvalsh((d2 + lam * sp.diags(np.cos(u))).toarray())
        return int(np.sum(ev > 0)), ev

    prob = CallableProblem(
        lambda u, lam: d2 @ u + lam * np.sin(u),
        lambda u, lam: sp.csc_matrix(d2 + lam * sp.diags(np.cos(u))),
        lambda u, lam: np.sin(u),
        stability_fn=stab,
    )
    exact = 4 / h**2 * np.sin(np.arange(1, 3) * np.pi * h / 2) ** 2  # 9.86..., 39.3...
    opts = options(ds=0.5, ds_max=4.0, param_max=45.0)
    trivial = continuation(prob, "arclength", opts, u0=np.zeros(n), param0=1.0)
    assert trivial.status == "completed", trivial.message
    bps = trivial.special_points("branch_point")
    np.testing.assert_allclose([p.param for p in bps], exact, rtol=0, atol=LOCATE)
    counts = trivial.n_unstable
    params = trivial.params
    assert set(counts[params < exact[0] - 1e-6]) == {0}
    assert set(counts[(params > exact[0] + 1e-6) & (params < exact[1] - 1e-6)]) == {1}
    phi = bifurcating_direction(prob, bps[0])
    mode = np.append(np.sin(np.pi * xs), 0.0)
    # sign convention: largest entry positive, here the middle of the positive hump
    cos = (phi @ mode) / (np.linalg.norm(phi) * np.linalg.norm(mode))
    np.testing.assert_allclose(cos, 1.0, rtol=0, atol=1e-9)
    # Residual entries are sums of terms ~ |u| / h^2 ~ 1e3: round-off ~1e-13, so the
    # Newton tolerance is 1e-10 here (relative 1e-13).
    buckled = continuation_from_branch_point(
        prob,
        bps[0],
        "arclength",
        options(
            ds=0.1,
            ds_max=1.0,
            param_max=15.0,
            newton=NewtonOptions.continuation(tol=1e-10),
        ),
    )
    assert buckled.status == "completed", buckled.message
    # Supercritical: lambda grows with amplitude; one-signed shape; stable (no positive
    # eigenvalue) as the first buckled elastica is.
    assert np.all(np.diff(buckled.params) > 0)
    assert np.all(buckled.states[-1] > 0)  # direction=1 follows +phi: positive hump
    assert set(buckled.n_unstable) == {0}
    for point in buckled:
        res = d2 @ point.u + point.param * np.sin(point.u)
        assert np.max(np.abs(res)) <= 1e-10
