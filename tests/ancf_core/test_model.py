"""Model assembly: energies, forces and tangents are mutually consistent; reactions balance.

References: Q = dU/dq and K = dQ/dq (definitions, checked by central differences); static
support reactions equal the applied loads (equilibrium of the whole body).
"""

import numpy as np

from ancf_core.scene_analysis import build_scene
from ancf_core.solvers.static import solve_static


def test_energy_force_tangent_consistency():
    sm = build_scene("pendulum", {"n_elements": 3}, "simulate")
    m = sm.model
    rng = np.random.default_rng(5)
    q = m.q_ref + 0.01 * rng.normal(size=m.q_ref.size)
    a = m.assembler
    np.testing.assert_allclose(a.energy(q, m.params), a.element_energies(q, m.params).sum(),
                               rtol=1e-13)
    h = 1e-6
    eye = np.eye(q.size)
    grad = np.array([(a.energy(q + h * d, m.params) - a.energy(q - h * d, m.params)) / (2 * h)
                     for d in eye])
    F = m.elastic_force(q)
    # central differences of an energy of size ~1 J: truncation + round-off ~1e-8
    np.testing.assert_allclose(grad, F, rtol=0, atol=1e-7 * abs(F).max())
    K = m.tangent_full(q).toarray()
    Kfd = np.column_stack([(m.elastic_force(q + h * d) - m.elastic_force(q - h * d)) / (2 * h)
                           for d in eye])
    np.testing.assert_allclose(K, Kfd, rtol=0, atol=1e-6 * abs(K).max())


def test_force_function_matches_numeric_force():
    sm = build_scene("pendulum", {"n_elements": 3}, "simulate")
    m = sm.model
    rng = np.random.default_rng(2)
    q = m.initial_state()[0] + 0.01 * rng.normal(size=m.n_dof)
    v = rng.normal(size=m.n_dof)
    f_sym = np.asarray(m.force_function()(q, v, 0.3, m.parameter_vector())).ravel()
    np.testing.assert_allclose(f_sym, m.force(q, v, 0.3), rtol=1e-12, atol=1e-9)


def test_static_reaction_balances_the_load():
    """Clamped cantilever with tip load P and weight mu g L: the clamp carries both."""
    P, mu, g, L = 2.0, 0.5, 3.0, 1.0
    sm = build_scene("cantilever", {"tip_force": P, "mu": mu, "gravity": g,
                                    "n_elements": 4}, "static")
    m = sm.model
    res = solve_static(m)
    z = np.zeros(m.n_dof)
    R = m.constraint_forces(res.q, z, z, 0.0)  # fixed: x0, y0, x0', y0'
    np.testing.assert_allclose(R[1], P + mu * g * L, rtol=1e-9)
    np.testing.assert_allclose(R[0], 0.0, atol=1e-7)


def test_force_function_of_rotating_frame_scene():
    """The rotating strip's symbolic force (centrifugal, Coriolis, Euler, Rayleigh) equals
    the numeric one; it used to abort CasADi on unsorted sparse indices."""
    # CasADi's evaluator: this test is about the formulas, not the C compilation
    sm = build_scene("rotating_strip", {"n_elements": 3}, "simulate", compiled=False)
    m = sm.model
    rng = np.random.default_rng(4)
    q = m.initial_state()[0] + 1e-3 * rng.normal(size=m.n_dof)
    v = 1e-2 * rng.normal(size=m.n_dof)
    f_sym = np.asarray(m.force_function()(q, v, 0.7, m.parameter_vector())).ravel()
    f_num = m.force(q, v, 0.7)
    np.testing.assert_allclose(f_sym, f_num, rtol=1e-10, atol=1e-12 * abs(f_num).max())
