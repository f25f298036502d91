"""Damping models for the equations of motion M q'' + D q' + Q(q, t) = F(t).

This module owns the Rayleigh (mass- and stiffness-proportional) damping relations of
the paper's eq. 3-4: the coefficients alpha, beta from two target modal damping ratios,
and the modal damping ratio those coefficients give at any angular frequency. It does
not assemble D (that is ``model.py``'s job) and does not identify damping ratios from
measurements (that is ``ancf_core.identification``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["modal_damping_ratio", "rayleigh_coefficients"]


def _finite_scalar(name: str, value: float) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a real number, got {value!r}") from exc
    if not np.isfinite(x):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return x


def rayleigh_coefficients(
    omega1: float, omega2: float, zeta1: float, zeta2: float
) -> tuple[float, float]:
    """Return Rayleigh coefficients that give two target modal damping ratios.

    With D = alpha M + beta K (paper eq. 3) the modal damping ratio at undamped angular
    frequency omega is zeta(omega) = alpha / (2 omega) + beta omega / 2; requiring
    zeta(omega1) = zeta1 and zeta(omega2) = zeta2 gives the paper's eq. 4.

    Parameters
    ----------
    omega1 : float -- undamped angular frequency of the first mode [rad s-1], > 0
    omega2 : float -- undamped angular frequency of the second mode [rad s-1], > omega1
    zeta1 : float -- target damping ratio of the first mode [1], >= 0
    zeta2 : float -- target damping ratio of the second mode [1], >= 0

    Returns
    -------
    alpha : float -- mass-proportional coefficient [s-1]
    beta : float -- stiffness-proportional coefficient [s]

    Raises
    ------
    ValueError
        If a value is not finite, omega1 <= 0, omega2 <= omega1, or a ratio is negative.

    References
    ----------
    Yoo, Dmitrochenko, Park, Moon, "Physical experiments and computer simulations for
    large deformation problems", eq. 3 (D = alpha M + beta C) and eq. 4 (alpha, beta).

    Examples
    --------
    >>> alpha, beta = rayleigh_coefficients(10.0, 30.0, 0.02, 0.02)
    >>> round(alpha, 12), round(beta, 12)
    (0.3, 0.001)
    """
    w1 = _finite_scalar("omega1", omega1)
    w2 = _finite_scalar("omega2", omega2)
    z1 = _finite_scalar("zeta1", zeta1)
    z2 = _finite_scalar("zeta2", zeta2)
    if w1 <= 0.0:
        raise ValueError(f"omega1 must be > 0 rad/s, got {w1!r}")
    if w2 <= w1:
        raise ValueError(
            f"omega2 must be > omega1 (two distinct modes), got omega1={w1!r}, "
            f"omega2={w2!r}"
        )
    if z1 < 0.0:
        raise ValueError(f"zeta1 must be >= 0, got {z1!r}")
    if z2 < 0.0:
        raise ValueError(f"zeta2 must be >= 0, got {z2!r}")
    denominator = w2**2 - w1**2
    alpha = 2.0 * w1 * w2 * (z1 * w2 - z2 * w1) / denominator
    beta = 2.0 * (z2 * w2 - z1 * w1) / denominator
    return alpha, beta


def modal_damping_ratio(
    omega: ArrayLike, alpha: float, beta: float
) -> float | NDArray[np.float64]:
    """Return the modal damping ratio Rayleigh damping gives at angular frequency omega.

    Parameters
    ----------
    omega : float or (n,) array_like -- undamped angular frequency [rad s-1], > 0
    alpha : float -- mass-proportional coefficient [s-1]
    beta : float -- stiffness-proportional coefficient [s]

    Returns
    -------
    zeta : float or (n,) ndarray -- alpha / (2 omega) + beta omega / 2 [1]

    Raises
    ------
    ValueError
        If omega is not finite and positive, or alpha or beta is not finite.

    References
    ----------
    Yoo et al., eq. 3 with the modal equation x'' + 2 zeta omega x' + omega^2 x = 0.

    Examples
    --------
    >>> round(modal_damping_ratio(10.0, 0.3, 0.001), 12)
    0.02
    """
    a = _finite_scalar("alpha", alpha)
    b = _finite_scalar("beta", beta)
    w = np.asarray(omega, dtype=np.float64)
    if not np.all(np.isfinite(w)) or np.any(w <= 0.0):
        raise ValueError(f"omega must be finite and > 0 rad/s, got {omega!r}")
    zeta = a / (2.0 * w) + b * w / 2.0
    if zeta.ndim == 0:
        return float(zeta)
    return zeta
