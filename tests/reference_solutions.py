"""Independent reference solutions used by the tests (computed here with SciPy).

Nothing in this module uses ancfkit.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy import integrate, optimize

#: Roots of 1 + cos(x) cosh(x) = 0 (clamped-free Euler-Bernoulli beam), REFERENCES.md.
BETA_L_CLAMPED_FREE = np.array([1.8751040687, 4.6940911330, 7.8547574382, 10.9955407349,
                                14.1371683910])


def elastica_tip(k: float) -> tuple[float, float, float]:
    """Return (u/L, w/L, tip angle) of the inextensible cantilever elastica under a dead
    tip load perpendicular to the undeformed axis, k = P L^2 / EI.

    From EI theta'' = -P cos(theta), theta(0) = 0, theta'(L) = 0 (Mattiasson 1981):
    the first integral gives ds = dtheta / sqrt(2k (sin th0 - sin th)) on the unit
    length; substituting u^2 = sin th0 - sin th removes the end singularity:

        1     = (2 / sqrt(2k)) int_0^sqrt(sin th0) du / sqrt(1 - (sin th0 - u^2)^2)
        x/L   = sqrt(2 sin th0 / k)
        w/L   = (2 / sqrt(2k)) int_0^sqrt(sin th0) (sin th0 - u^2) du / sqrt(1 - (...)^2)
    """
    c = 2.0 / np.sqrt(2.0 * k)

    def length(s0: float) -> float:
        f = lambda u: 1.0 / np.sqrt(1.0 - (s0 - u * u) ** 2)  # noqa: E731
        return c * integrate.quad(f, 0.0, np.sqrt(s0), epsabs=1e-14, epsrel=1e-13, limit=200)[0] - 1.0

    with warnings.catch_warnings():
        # the bracket's upper end (sin th0 -> 1) makes the integrand singular; quad warns
        # there, but the root lies well inside the bracket for k <= 20
        warnings.simplefilter("ignore", integrate.IntegrationWarning)
        s0 = optimize.brentq(length, 1e-12, 1.0 - 1e-15, xtol=1e-15, rtol=1e-15)
    g = lambda u: (s0 - u * u) / np.sqrt(1.0 - (s0 - u * u) ** 2)  # noqa: E731
    w = c * integrate.quad(g, 0.0, np.sqrt(s0), epsabs=1e-14, epsrel=1e-13, limit=200)[0]
    x = np.sqrt(2.0 * s0 / k)
    return 1.0 - x, w, float(np.arcsin(s0))


