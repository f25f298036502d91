"""Damped 3D stability of the rotating chain against the Jeffcott (Kimball) rotor.

Reference: the straight chain on the axis is axisymmetric, so each of its string modes
(inertial frequency omega_k, modal internal damping c_i / m, modal external damping
c_e / m) is a Jeffcott rotor in the complex coordinate z = x + i y.  In the inertial
frame m z'' + c_e z' + c_i (z' - i W z) + k z = 0 (internal damping acts on the
velocity relative to the frame spinning at W), so s = i omega_k + delta with, to
first order in the damping,

    delta = -(c_e + c_i) / (2 m) + c_i W / (2 m omega_k):

unstable above the critical speed W_c = omega_k (1 + c_e / c_i); with internal damping
alone, above omega_k (Kimball 1924; Kirillov, Nonconservative Stability Problems of
Modern Physics, 2013, sec. 1.3).  The modal damping of mode 1 is computed here from the
chain at rest (its eigenvector of the symmetric pencil (K, M), projected on the
Kelvin-Voigt matrix), not from the damped eigenproblem under test.
"""

import numpy as np
import pytest
import scipy.linalg as sla

from helicoseir_study.chain import ChainModel, ChainParameters
from helicoseir_study.damped_stability import DampedChainStability, DampingModels
from helicoseir_study.study import StudyOptions, run_study

ETA = 0.02  # the helicoseir scene's Kelvin-Voigt retardation time [s]


@pytest.fixture(scope="module")
def straight():
    """The 3D chain (12 elements), its straight static state, omega_1 and c_i / m."""
    chain = ChainModel(ChainParameters(model="3d", n_elements=12))
    q = chain.straight_state()
    zero = np.zeros_like(q)
    for _ in range(10):  # Newton on the stretch of the hanging chain
        q = q - np.linalg.solve(
            chain.jacobians(q, zero, 0.0)[0].toarray(), -chain.force(q, zero, 0.0)
        )
    K0 = chain.jacobians(q, zero, 0.0)[0].toarray()
    lam, phi = sla.eigh(K0, chain.M.toarray(), subset_by_index=[0, 0])
    D = DampedChainStability(chain, DampingModels(eta=ETA)).matrices(q, 0.0)[1]
    f = phi[:, 0]
    c_i = float(f @ (D @ f)) / float(f @ (chain.M @ f))
    return chain, q, float(np.sqrt(lam[0])), c_i


def growth(chain, q, models, W):
    return DampedChainStability(chain, models).stability(q, W)


def test_internal_damping_growth_is_the_jeffcott_rate(straight):
    """Strain-rate damping alone: delta = c_i (W - omega_1) / (2 omega_1) at 0.9 and
    1.1 omega_1 within 1e-3 (measured 4e-7); undamped, Re s stays at round-off."""
    chain, q, w1, c_i = straight
    for ratio in (0.9, 1.1):
        res = growth(chain, q, DampingModels(eta=ETA), ratio * w1)
        expected = c_i * (ratio - 1.0) / 2.0
        np.testing.assert_allclose(res["max_growth_rate_damped"], expected, rtol=1e-3)
        assert res["stable_damped"] == int(ratio < 1)
    undamped = growth(chain, q, DampingModels(), 1.1 * w1)
    assert undamped["stable_damped"] == 1
    assert abs(undamped["max_growth_rate_damped"]) < 1e-9


def test_inertial_damping_keeps_gyroscopic_stabilization(straight):
    """Air drag alone (c / mu = 0.05 s-1): stable at 1.1 and 2.5 omega_1 (where K_eff
    has 2 and 4 negative eigenvalues), every mode decaying at c / 2 (mass-
    proportional), within 1e-6."""
    chain, q, w1, _ = straight
    for ratio in (1.1, 2.5):
        res = growth(chain, q, DampingModels(drag=0.05), ratio * w1)
        assert res["stable_damped"] == 1
        np.testing.assert_allclose(res["max_growth_rate_damped"], -0.025, rtol=1e-6)


def test_critical_speed_with_both_dampings(straight):
    """c_e = c_i / 2: W_c = 1.5 omega_1; stable at 1.45, unstable at 1.55 omega_1, and
    the growth rates there are -+ c_i 0.05 / 2 within 1e-3 (first order in damping)."""
    chain, q, w1, c_i = straight
    models = DampingModels(eta=ETA, drag=0.5 * c_i)
    below = growth(chain, q, models, 1.45 * w1)
    above = growth(chain, q, models, 1.55 * w1)
    assert below["stable_damped"] == 1 and above["stable_damped"] == 0
    for res, sign in ((below, -1), (above, 1)):
        np.testing.assert_allclose(
            res["max_growth_rate_damped"], sign * 0.025 * c_i, rtol=1e-3
        )


def test_verdict_names_where_the_damping_acts():
    assert "rotating frame" in DampingModels(eta=0.02).verdict
    assert "destroyed" in DampingModels(eta=0.02).verdict
    assert "inertial frame" in DampingModels(drag=0.1).verdict
    assert "kept" in DampingModels(drag=0.1).verdict
    assert "undamped" in DampingModels().verdict
    for bad in ({"eta": -1.0}, {"drag": float("nan")}, {"eta": "x"}):
        with pytest.raises(ValueError, match="DampingModels"):
            DampingModels(**bad)


def test_study_reports_the_damped_verdict_per_point():
    """The study with the scene's strain-rate damping: the straight chain is damped-
    stable below omega_1 and unstable above it (Jeffcott with c_e = 0), though its
    undamped 3D stability is gyroscopic (stable) there; branch 1 stays stable."""
    ds = run_study(
        ChainParameters(n_elements=8),
        StudyOptions(modes=(1,), omega_max=4.5, damping=DampingModels(eta=ETA)),
    )
    assert "Kelvin-Tait-Chetaev" in ds.attrs["stability_verdict"]
    assert ds.stable_damped.attrs["units"] == "1"
    straight_chain = ds.isel(branch=0)
    n = int(straight_chain.n_points)
    w = straight_chain.omega.values[:n]
    w1 = float(ds.attrs["bifurcation_omega"][0])
    stable = straight_chain.stable_damped.values[:n]
    away = np.abs(w / w1 - 1) > 1e-3  # at omega_1 itself the growth rate is 0
    assert np.all(stable[away] == (w[away] < w1))
    assert np.all(straight_chain.stable_3d.values[:n][w > 1.001 * w1] == 1)
    branch1 = ds.isel(branch=1)
    m = int(branch1.n_points)
    assert np.all(branch1.stable_damped.values[:m] == 1)
