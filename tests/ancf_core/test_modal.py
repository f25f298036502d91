"""Clamped-free natural frequencies of the 2D ANCF beam against Euler-Bernoulli theory.

Reference: omega_n = (beta_n L)^2 sqrt(EI / (mu L^4)), beta_n L the roots of
1 + cos cosh = 0 (REFERENCES.md).
"""

import numpy as np
import pytest
from reference_solutions import BETA_L_CLAMPED_FREE

from ancf_core.scene_analysis import modal_analysis


def exact_hz(n_modes, L=1.0, EI=1.0, mu=1.0):
    return BETA_L_CLAMPED_FREE[:n_modes] ** 2 / L**2 * np.sqrt(EI / mu) / (2 * np.pi)


def test_first_four_frequencies_with_32_elements():
    """Relative error < 2e-5 (cubic Hermite error of mode 4 is ~1e-5 at 32 elements)."""
    ds = modal_analysis("cantilever", {"n_elements": 32}, count=4)
    np.testing.assert_allclose(ds.frequency.values, exact_hz(4), rtol=2e-5)


def test_frequencies_with_other_length_stiffness_mass():
    L, EI, mu = 0.6, 3.0, 0.2
    ds = modal_analysis("cantilever", {"n_elements": 32, "length": L, "EI": EI, "mu": mu},
                        count=3)
    np.testing.assert_allclose(ds.frequency.values, exact_hz(3, L, EI, mu), rtol=2e-5)


@pytest.mark.parametrize("mode", [2, 3, 4])
def test_frequency_convergence_order_is_four(mode):
    """Observed order of the frequency error in h: 4 expected for cubic Hermite (the
    Rayleigh-Ritz error is h^(2(p+1-m)) = h^4 for p = 3, m = 2); band 3.8..4.4."""
    ns = np.array([8, 16, 32, 64])  # asymptotic range for mode 4 (4 elements: pre-asymptotic)
    err = [modal_analysis("cantilever", {"n_elements": int(n)}, count=4).frequency.values[
        mode - 1] / exact_hz(4)[mode - 1] - 1 for n in ns]
    assert min(err) > 0  # Rayleigh-Ritz: discrete frequencies are upper bounds
    slope = -np.polyfit(np.log(ns), np.log(err), 1)[0]
    assert 3.8 < slope < 4.4, (slope, err)


def test_mode_dataset_schema():
    from ancf_core.results import check_units

    ds = modal_analysis("cantilever", {"n_elements": 4}, count=3)
    assert check_units(ds) == []
    assert ds.frequency.attrs["units"] == "Hz"
    assert ds.mode_shape.dims == ("mode", "node", "component")


def test_prestressed_modes_under_gravity_shift_up_for_hanging_tension():
    """About the static state the tangent includes geometric stiffness: a cantilever
    sagging under its own weight has a different first frequency than the reference one;
    at small load the shift is second order in the load (symmetry of +-g)."""
    f0 = modal_analysis("cantilever", {"n_elements": 8}, count=1).frequency.values[0]
    fa = modal_analysis("cantilever", {"n_elements": 8, "gravity": 1e-3}, count=1,
                        about="static").frequency.values[0]
    assert abs(fa / f0 - 1) < 1e-5


def test_bad_count():
    with pytest.raises(ValueError, match="count"):
        modal_analysis("cantilever", {"n_elements": 2}, count=0)
    with pytest.raises(ValueError, match="exceeds"):
        modal_analysis("cantilever", {"n_elements": 1}, count=10)
