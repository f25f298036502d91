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
