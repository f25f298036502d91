"""Cubic Hermite shape functions on the unit interval, as data shared by all ANCF elements.

With x = p / l and the slope functions scaled by the element length l (paper, eq. 1),

    s1 = 1 - 3x^2 + 2x^3,  s2 = l (x - 2x^2 + x^3),  s3 = 3x^2 - 2x^3,  s4 = l (x^3 - x^2),

so that r(p) = s1 r0 + s2 r0' + s3 rl + s4 rl'.  The functions here are the unscaled
polynomials h_k(x) (h2, h4 without the factor l) and their x-derivatives; they accept
numbers, NumPy arrays and CasADi expressions alike, since they are polynomials.
"""

from __future__ import annotations

from typing import Any

# Coefficients of h_k(x) = c0 + c1 x + c2 x^2 + c3 x^3, k = 1..4 (h2, h4 without l).
HERMITE_COEFFICIENTS: tuple[tuple[float, float, float, float], ...] = (
    (1.0, 0.0, -3.0, 2.0),
    (0.0, 1.0, -2.0, 1.0),
    (0.0, 0.0, 3.0, -2.0),
    (0.0, 0.0, -1.0, 1.0),
)

# Which of the four functions carry the factor l (the slope functions).
SLOPE_SCALED = (False, True, False, True)


def hermite(x: Any, derivative: int = 0) -> list[Any]:
    """Return [h1, h2, h3, h4] or their ``derivative``-th x-derivative at x.

    Parameters
    ----------
    x : float, ndarray or casadi expression -- x = p / l [1]
    derivative : int -- 0, 1, 2 or 3

    Returns
    -------
    list of four values of the same kind as x
    """
    if derivative not in (0, 1, 2, 3):
        raise ValueError(f"hermite: derivative must be 0..3, got {derivative!r}")
    out = []
    for c in HERMITE_COEFFICIENTS:
        if derivative == 0:
            out.append(c[0] + c[1] * x + c[2] * x**2 + c[3] * x**3)
        elif derivative == 1:
            out.append(c[1] + 2 * c[2] * x + 3 * c[3] * x**2)
        elif derivative == 2:
            out.append(2 * c[2] + 6 * c[3] * x)
        else:
            out.append(6 * c[3] + 0 * x)
    return out


def scaled_hermite(x: Any, l: Any, derivative: int = 0) -> list[Any]:
    """Return the paper's s_k, or their derivatives with respect to p, at x = p / l.

    d^n s_k / dp^n = l^(-n) d^n h_k / dx^n, times l for the slope functions.
    """
    h = hermite(x, derivative)
    return [
        hk * (l if scaled else 1) / l**derivative
        for hk, scaled in zip(h, SLOPE_SCALED, strict=True)
    ]
