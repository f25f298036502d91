"""Rigid-body modes are reported as 0 Hz and marked rigid (issue 14).

Reference: counting, not the code's output.  A planar beam pinned at one end has exactly
one rigid-body mode (rotation about the pin); a clamped one has none.  The pin's rigid
mode is a true zero, which the eigensolver returns as round-off (about 1e-8 Hz here).
"""

import numpy as np
import pytest

from ancf_core.scene_analysis import modal_analysis


def test_pinned_pendulum_has_one_rigid_mode_at_zero():
    ds = modal_analysis("pendulum", {"n_elements": 2}, count=3)
    np.testing.assert_array_equal(ds["rigid"].values, [1, 0, 0])
    assert ds.frequency.values[0] == 0.0
    assert np.all(ds.frequency.values[1:] > 0)


def test_clamped_cantilever_has_no_rigid_mode():
    ds = modal_analysis("cantilever", {"n_elements": 2}, count=2)
    np.testing.assert_array_equal(ds["rigid"].values, [0, 0])
    # first clamped-free bending frequency (1.8751^2 / (2 pi)) sqrt(EI / (mu L^4)) for
    # the scene's EI = 1 N m2, mu = 1 kg/m, L = 1 m; 2 cubic elements: within 0.1%
    np.testing.assert_allclose(ds.frequency.values[0], 1.8751041**2 / (2 * np.pi),
                               rtol=1e-3)


def test_count_is_checked():
    with pytest.raises(ValueError, match="count"):
        modal_analysis("pendulum", {"n_elements": 2}, count=0)


@pytest.mark.parametrize("n_elements", [8, 16, 32])
def test_pinned_free_beam_frequencies_converge_to_the_analytic_ones(n_elements):
    """The pinned pendulum about its straight reference (no gravity in K) is a pinned-free
    Euler-Bernoulli beam: omega_k = (beta_k L)^2 sqrt(EI / (rho A L^4)), beta_k L the
    roots of tan x = tanh x (3.9266, 7.0686, 10.2102, 13.3518; Blevins, Formulas for
    Natural Frequency and Mode Shape, table 8-1).  The cubic element's frequency error
    falls as h^4: measured 3.9e-5, 2.5e-6, 1.6e-7 on mode 2 for 8, 16, 32 elements,
    4.7e-3, 3.3e-4, 2.1e-5 on mode 5; the tolerance 2 x (8 / n)^4 x 4.7e-3 keeps that
    order.  A singular K made the frequencies 3 % wrong before (issue 14's rigid mode)."""
    from scipy.optimize import brentq

    from ancf_core.scenes import get_scene
    from ancf_core.solvers.modal import solve_modes

    sm = get_scene("pendulum").make({"n_elements": n_elements})
    p = sm.params
    c = np.sqrt(p["E"] * p["inertia"] / (p["density"] * p["area"]))
    roots = [
        brentq(lambda x: np.tan(x) - np.tanh(x), (k + 0.25) * np.pi - 0.3,
               (k + 0.25) * np.pi + 0.3)
        for k in (1, 2, 3, 4)
    ]
    exact = np.array(roots) ** 2 * c / (2 * np.pi * p["length"] ** 2)
    freq = solve_modes(sm.model, count=5).frequency
    assert abs(freq[0]) < 1e-6 * exact[0]  # the rigid rotation about the pin
    err = freq[1:] / exact - 1
    assert np.all(err > 0)  # a conforming element: from above (Rayleigh-Ritz)
    assert np.all(err < 2 * (8 / n_elements) ** 4 * 4.7e-3), err
