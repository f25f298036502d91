"""Rayleigh damping coefficients from an identified modal fit, with uncertainties.

This module owns turning the two lowest identified modes into Rayleigh alpha and beta
(paper eq. 4) and propagating the fit's covariance to them. The relation itself lives in
``ancf_core.model.damping``; the fit in ``fit.py``.
"""

from __future__ import annotations

import math

import numpy as np

from ancf_core.identification.fit import ModalFit
from ancf_core.model.damping import rayleigh_coefficients

__all__ = ["rayleigh_from_fit", "rayleigh_std_from_fit"]


def rayleigh_from_fit(fit: ModalFit) -> tuple[float, float]:
    """Return Rayleigh alpha [s-1] and beta [s] matching the fit's two lowest modes.

    Parameters
    ----------
    fit : ModalFit -- with at least two modes; omega_i = 2 pi f_i

    Returns
    -------
    alpha : float -- mass-proportional coefficient [s-1]
    beta : float -- stiffness-proportional coefficient [s]

    Raises
    ------
    ValueError
        If fit has fewer than two modes or a negative damping ratio.

    References
    ----------
    Yoo et al., eq. 4.

    Examples
    --------
    >>> f = np.array([10.0, 30.0]) / (2 * np.pi)
    >>> z = np.array([0.02, 0.02])
    >>> fit = ModalFit(f, z, z, z, z, z, z, z, np.eye(4), z, 0.0, 1.0, 1.0, 2, 2)
    >>> tuple(round(c, 12) for c in rayleigh_from_fit(fit))
    (0.3, 0.001)
    """
    if not isinstance(fit, ModalFit):
        raise ValueError(f"fit must be a ModalFit, got {type(fit).__name__}")
    if fit.n_modes < 2:
        raise ValueError(f"Rayleigh damping needs two modes, fit has {fit.n_modes}")
    omega = 2.0 * np.pi * fit.frequency[:2]
    return rayleigh_coefficients(
        omega[0], omega[1], fit.damping_ratio[0], fit.damping_ratio[1]
    )


def rayleigh_std_from_fit(fit: ModalFit) -> tuple[float, float]:
    """Return standard uncertainties of Rayleigh alpha [s-1] and beta [s] from the fit.

    First-order propagation of the covariance of (f_1, f_2, zeta_1, zeta_2) through eq.
    4, alpha and beta being linear in the damping ratios: (alpha, beta) = A(omega) zeta
    with A = [[1/(2 omega_1), omega_1/2], [1/(2 omega_2), omega_2/2]]^-1.

    Parameters
    ----------
    fit : ModalFit -- with at least two modes

    Returns
    -------
    alpha_std : float -- [s-1]
    beta_std : float -- [s]

    Raises
    ------
    ValueError
        As :func:`rayleigh_from_fit`.

    References
    ----------
    Yoo et al., eq. 4; JCGM 100:2008 (GUM), eq. 13.

    Examples
    --------
    >>> f = np.array([10.0, 30.0]) / (2 * np.pi)
    >>> z = np.array([0.02, 0.02])
    >>> fit = ModalFit(f, z, z, z, z, z, z, z, np.zeros((4, 4)), z, 0.0, 1.0, 1.0, 2, 2)
    >>> rayleigh_std_from_fit(fit)
    (0.0, 0.0)
    """
    alpha, beta = rayleigh_from_fit(fit)
    n = fit.n_modes
    pick = [0, 1, n, n + 1]
    cov = fit.covariance[np.ix_(pick, pick)]
    w1, w2 = 2.0 * np.pi * fit.frequency[:2]
    z1, z2 = fit.damping_ratio[:2]
    d = w2**2 - w1**2
    # Partial derivatives of eq. 4 with respect to (omega_1, omega_2, zeta_1, zeta_2).
    da = np.array(
        [
            2.0 * w2 * (z1 * w2 - 2.0 * z2 * w1) / d + 2.0 * w1 * alpha / d,
            2.0 * w1 * (2.0 * z1 * w2 - z2 * w1) / d - 2.0 * w2 * alpha / d,
            2.0 * w1 * w2**2 / d,
            -2.0 * w1**2 * w2 / d,
        ]
    )
    db = np.array(
        [
            -2.0 * z1 / d + 2.0 * w1 * beta / d,
            2.0 * z2 / d - 2.0 * w2 * beta / d,
            -2.0 * w1 / d,
            2.0 * w2 / d,
        ]
    )
    # d omega / d f = 2 pi for the frequency entries.
    to_f = np.array([2.0 * np.pi, 2.0 * np.pi, 1.0, 1.0])
    da, db = da * to_f, db * to_f
    return float(math.sqrt(max(da @ cov @ da, 0.0))), float(
        math.sqrt(max(db @ cov @ db, 0.0))
    )
