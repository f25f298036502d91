"""The compiled engine (``ancf_core.solvers.engine``) against independent references.

References:
- the closed-form solution of a forced, damped linear system (variation of constants,
  ``LinearSystem.exact`` of test_integrators.py, scipy's expm): second order in h;
- the Python ``GeneralizedAlpha`` with the same scheme and Newton options: a second
  implementation of the same discrete method (splu instead of the engine's banded LU,
  NumPy instead of generated C), so the trajectories agree to the Newton tolerance
  (increment_rtol 1e-10 relative to |q|) and the iteration counts agree;
- a dense LU solve (numpy.linalg.solve) of a linear step whose iteration matrix needs
  row pivoting: one step of a linear system is one linear solve.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from ancf_core.solvers.engine.integrator import ENGINE_NEWTON, CompiledAlpha
from ancf_core.solvers.engine.build import band_layout, build_engine_functions
from ancf_core.solvers.integrators import GeneralizedAlpha
from ancf_core.solvers.integrators.alpha_scheme import AlphaScheme
from ancf_core.solvers.simulate import simulate
from tests.ancf_core.test_integrators import (  # the toy systems, one home
    DuffingChain,
    FailingSystem,
    LinearSystem,
    fitted_slope,
    two_dof_system,
)


def test_engine_second_order_against_closed_form():
    system = two_dof_system()
    t_end = 2.0
    q_ref, v_ref = system.exact([t_end])
    hs = 0.02 * 0.5 ** np.arange(5)
    errs = []
    for h in hs:
        traj = simulate(system, CompiledAlpha(rho_inf=0.8), t_end, dt=h,
                        output_times=[t_end])
        assert traj.status == "completed", traj.message
        errs.append(np.max(np.abs(np.concatenate([traj.q[-1] - q_ref[0],
                                                  traj.v[-1] - v_ref[0]]))))
    assert min(errs) > 1e-12  # above the closed form's round-off
    assert abs(fitted_slope(hs, errs) - 2.0) <= 0.2, errs


@pytest.mark.parametrize("rho", [1.0, 0.8, 0.0])
def test_engine_equals_python_generalized_alpha_on_nonlinear_chain(rho):
    # Duffing chain (hardening springs): Newton needs several iterations per step
    system = DuffingChain(n=6, amplitude=0.4)
    integ = CompiledAlpha(rho_inf=rho)
    a = simulate(system, integ, 1.0, dt=0.01)
    b = simulate(system, integ.python_reference(), 1.0, dt=0.01)
    assert a.status == b.status == "completed"
    # same discrete method and Newton tolerance (1e-10 |q|, |q| ~ 0.4)
    np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.v, b.v, rtol=0, atol=1e-7)
    # the same iteration: counts agree up to round-off decisions at the tolerance
    assert abs(a.stats.newton_iterations - b.stats.newton_iterations) <= 0.02 * max(
        1, b.stats.newton_iterations)
    assert a.stats.factorizations <= b.stats.factorizations + 2


def test_engine_keeps_factorization_across_steps():
    # modified Newton on a mildly nonlinear chain: far fewer factorizations than steps
    system = DuffingChain(n=6, amplitude=0.05)
    traj = simulate(system, CompiledAlpha(rho_inf=0.8), 1.0, dt=0.005)
    assert traj.status == "completed"
    assert traj.stats.factorizations <= traj.stats.steps / 10
    assert traj.stats.newton_iterations >= traj.stats.steps


def test_engine_banded_lu_pivots():
    # One step of a linear system at a large h: S = c_a M + K with an indefinite K
    # whose diagonal is tiny next to its off-diagonals, so row interchanges are
    # needed; the step must equal the dense solve of the same linear equations.
    n = 6
    rng = np.random.default_rng(3)
    K = np.zeros((n, n))
    for i in range(n - 1):
        K[i, i + 1] = K[i + 1, i] = 50.0 + rng.random()
    K[np.arange(n), np.arange(n)] = 1e-3 * rng.random(n)
    M = np.eye(n)
    C = np.zeros((n, n))
    q0 = rng.standard_normal(n)
    system = LinearSystem(M, C, K, np.zeros(n), 0.0, q0, np.zeros(n))
    h = 10.0
    scheme = AlphaScheme(0.5)
    traj = simulate(system, CompiledAlpha(rho_inf=0.5), h, dt=h)
    assert traj.status == "completed", traj.message
    # dense reference: a1 solves M a1 + K q1(a1) = 0 with q1 linear in a1
    a0 = np.linalg.solve(M, -K @ q0)
    q_lin, _, _ = scheme.predict(q0, np.zeros(n), a0, a0, h, np.zeros(n))
    c_a, _ = scheme.iteration_coefficients(h)
    # q1 = q_lin + dq1/da1 a1 with dq1/da1 = 1 / c_a
    a1 = np.linalg.solve(M + K / c_a, -K @ q_lin)
    q1 = q_lin + a1 / c_a
    np.testing.assert_allclose(traj.q[-1], q1, rtol=1e-9, atol=1e-12)


def test_band_layout_reduces_bandwidth_of_a_shuffled_chain():
    # a tridiagonal pattern in shuffled order has bandwidth ~n; RCM restores 1
    import casadi as ca

    n = 30
    perm = np.random.default_rng(0).permutation(n)
    A = sp.diags([1.0, 1.0, 1.0], [-1, 0, 1], shape=(n, n)).tocsc()[perm][:, perm]
    A = sp.csc_matrix(A)
    A.sort_indices()
    sparsity = ca.Sparsity(n, n, A.indptr.tolist(), A.indices.tolist())
    layout = band_layout(sparsity)
    assert layout.kl == 1 and layout.ku == 1
    assert sorted(layout.perm.tolist()) == list(range(n))


def test_engine_functions_are_the_scheme():
    # the generated predictor and update are alpha_scheme's formulas
    system = DuffingChain(n=3)
    scheme = AlphaScheme(0.7)
    fns = build_engine_functions(system, scheme)
    rng = np.random.default_rng(1)
    x = rng.standard_normal(12)
    h = 0.013
    q, v, a, abar = np.split(x, 4)
    q1, v1, _ = scheme.predict(q, v, a, abar, h, a)
    out = fns.predict(x, h)
    np.testing.assert_allclose(np.asarray(out[0]).ravel(), q1, rtol=1e-15, atol=1e-15)
    np.testing.assert_allclose(np.asarray(out[1]).ravel(), v1, rtol=1e-15, atol=1e-15)
    c_a, c_v = scheme.iteration_coefficients(h)
    ca_, cv_ = fns.coef(h)
    assert float(ca_) == pytest.approx(c_a, rel=1e-15)
    assert float(cv_) == pytest.approx(c_v, rel=1e-15)


def test_engine_adaptive_error_control():
    # error at t_end within a few hundred rtol and falling with rtol; mean step
    # ~ rtol^(1/3) (local error estimate O(h^3))
    system = two_dof_system()
    t_end = 2.0
    q_ref, _ = system.exact([t_end])
    rtols = 10.0 ** -np.arange(3, 7)
    errs, h_mean = [], []
    for rtol in rtols:
        traj = simulate(system, CompiledAlpha(rho_inf=0.9), t_end, rtol=float(rtol),
                        output_times=[t_end])
        assert traj.status == "completed", traj.message
        errs.append(np.max(np.abs(traj.q[-1] - q_ref[0])))
        h_mean.append(t_end / traj.stats.steps)
        assert errs[-1] <= 300 * rtol
    assert np.all(np.diff(errs) < 0)
    assert abs(fitted_slope(rtols, h_mean) - 1.0 / 3.0) <= 0.1 / 3.0


class SymbolicFailingSystem(FailingSystem):
    """FailingSystem whose generated force turns NaN after t_fail too."""

    def force_function(self):
        import casadi as ca

        f = super().force_function()
        q, v = ca.SX.sym("q", self.n_dof), ca.SX.sym("v", self.n_dof)
        t, p = ca.SX.sym("t"), ca.SX.sym("p", 2)
        out = ca.if_else(t > self.t_fail, np.nan * ca.DM.ones(self.n_dof),
                         f(q, v, t, p))
        return ca.Function("f", [q, v, t, p], [out], ["q", "v", "t", "p"], ["f"])


def test_engine_failure_names_time_and_keeps_partial_result():
    traj = simulate(SymbolicFailingSystem(t_fail=0.3), CompiledAlpha(), 1.0, dt=0.01)
    assert traj.status == "failed"
    assert "t = 0.3" in traj.message
    assert traj.t[-1] == pytest.approx(0.3, abs=0.011)
    assert traj.t.size > 25


def test_engine_newton_options_default_is_modified():
    assert ENGINE_NEWTON.modified
    assert CompiledAlpha().newton is None
    assert CompiledAlpha().python_reference().newton == ENGINE_NEWTON
    with pytest.raises(ValueError, match="rho_inf"):
        CompiledAlpha(rho_inf=1.5)
    with pytest.raises(ValueError, match="element_tangent"):
        CompiledAlpha(element_tangent="dense")


def test_python_reference_is_the_same_scheme():
    ga = CompiledAlpha(rho_inf=0.6).python_reference()
    assert isinstance(ga, GeneralizedAlpha)
    s = AlphaScheme(0.6)
    assert (ga.alpha_m, ga.alpha_f, ga.beta, ga.gamma) == pytest.approx(
        (s.alpha_m, s.alpha_f, s.beta, s.gamma), rel=1e-15)


def test_adaptive_output_points_are_interpolated_to_the_method_accuracy():
    # error-controlled steps run past output times; the recorded points come from
    # the cubic Hermite interpolant (simulate.hermite_output) and must be as accurate
    # as the steps themselves (global error within a few hundred rtol, as above)
    system = two_dof_system()
    grid = np.linspace(0.0, 2.0, 41)
    rtol = 1e-5
    traj = simulate(system, CompiledAlpha(rho_inf=0.9), 2.0, rtol=rtol,
                    output_times=grid)
    assert traj.status == "completed", traj.message
    np.testing.assert_allclose(traj.t, grid, rtol=0, atol=1e-12)
    q_ref, v_ref = system.exact(grid)
    assert np.max(np.abs(traj.q - q_ref)) <= 300 * rtol
    assert np.max(np.abs(traj.v - v_ref)) <= 3000 * rtol  # v ~ 10 |q| here
    # the steps were not cut at the 40 output times: fewer steps than outputs + steps
    free = simulate(system, CompiledAlpha(rho_inf=0.9), 2.0, rtol=rtol,
                    output_times=[2.0])
    assert traj.stats.steps <= free.stats.steps + 1


# Every scene that simulates, on a small mesh: the engine and the Python
# generalized-alpha are two implementations of the same discrete method (same scheme,
# Newton options and tolerance), so their trajectories agree to the Newton tolerance
# (increments to 1e-9 |q|; accumulated over 20 steps: 1e-7 max|q| leaves room).
SCENE_CASES = {
    "pendulum": {"n_elements": 4},
    "cantilever": {"n_elements": 4},
    "helicoseir": {"n_elements": 3},
    "stepped_beam": {"n_elements_thin": 2},
    "rotating_strip": {"n_elements": 2},
    "plate_weight": {"n_elements_length": 2, "n_elements_width": 1},
}


@pytest.mark.parametrize("scene", list(SCENE_CASES))
def test_engine_equals_python_generalized_alpha_on_every_scene(scene):
    from ancf_core.scenes import get_scene

    sm = get_scene(scene).make(SCENE_CASES[scene])
    dt = sm.dt or 1e-3
    integ = CompiledAlpha(rho_inf=0.8)
    # 2 x 1 plate elements: Newton stalls in both implementations at t = 0.038 s
    # (h = 2e-3 s); the mesh is for this comparison only
    t_end = (10 if scene == "plate_weight" else 20) * dt
    a = simulate(sm.model, integ, t_end, dt=dt, initial_state=sm.initial_state)
    b = simulate(sm.model, integ.python_reference(), t_end, dt=dt,
                 initial_state=sm.initial_state)
    assert a.status == b.status == "completed", (a.message, b.message)
    scale = float(np.max(np.abs(b.q)))
    np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-7 * scale)
    np.testing.assert_allclose(a.t, b.t, rtol=0, atol=1e-12)


def test_engine_tolerance_holds_on_a_fine_mesh_with_coarse_steps():
    # issue 12: a residual tolerance relative to a nodal gravity load made modified
    # Newton fail at 16+ elements with h = 2e-3 s; the engine's increment test does
    # not depend on the mesh: 32 elements, h = 2e-3 s, same result as the Python
    # integrator with full Newton (a different iteration, the same discrete solution)
    from ancf_core.scenes import get_scene
    from ancf_core.solvers.integrators import NewtonOptions

    sm = get_scene("pendulum").make({"n_elements": 32})
    a = simulate(sm.model, CompiledAlpha(rho_inf=0.8), 0.1, dt=2e-3)
    b = simulate(sm.model, GeneralizedAlpha(rho_inf=0.8, newton=NewtonOptions()), 0.1,
                 dt=2e-3)
    assert a.status == b.status == "completed", (a.message, b.message)
    assert a.stats.factorizations < b.stats.factorizations
    np.testing.assert_allclose(a.q[-1], b.q[-1], rtol=0, atol=1e-7)
