"""Rayleigh damping from two damping ratios (paper, eq. 4) in the assembled ANCF model.

Reference: for D = alpha M + beta K the damped eigenvalues of M x'' + D x' + K x = 0 are
lambda = -zeta omega +- i omega sqrt(1 - zeta^2) with zeta(omega) = alpha / (2 omega) +
beta omega / 2, so the two modes used in eq. 4 must show exactly the target ratios.
"""

import numpy as np
import scipy.linalg as la

from ancf_core.scenes import get_scene


def test_damped_model_has_the_target_damping_ratios():
    zeta1, zeta2 = 0.012, 0.0045  # the identified values of the shared decay record
    sm = get_scene("stepped_beam").make(
        {"model": "ancf", "zeta1": zeta1, "zeta2": zeta2, "n_elements_thin": 4,
         "gravity": 0.0}, compiled=False)
    m = sm.model
    K = m.stiffness(m.q_ref).toarray()
    M = m.mass_matrix().toarray()
    D = m.D.toarray()
    n = m.n_dof
    A = np.block([[np.zeros((n, n)), np.eye(n)],
                  [-la.solve(M, K), -la.solve(M, D)]])
    lam = la.eigvals(A)
    lam = lam[lam.imag > 1e-9]
    lam = lam[np.argsort(np.abs(lam))]
    zeta = -lam.real / np.abs(lam)
    # eigenvalue round-off of the 2n state matrix (cond ~ EA/EI): 1e-6 relative
    np.testing.assert_allclose(zeta[:2], [zeta1, zeta2], rtol=1e-5)
