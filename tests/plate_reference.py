"""Independent reference solutions of the linear Kirchhoff plate (for test_plate.py).

Nothing here uses ancf_core.  Three references, each from its own theory:

* ``cantilever_ritz``: Rayleigh-Ritz natural frequencies of a rectangular plate clamped
  along x = 0 and free elsewhere, tensor basis xi^2 P_i(2 xi - 1) P_j(2 eta - 1)
  (Legendre P, evaluated by NumPy's Legendre series, not through monomials, so that the
  basis stays well conditioned up to degree ~30).  Being a Ritz method it converges from
  above, but only algebraically: the clamped-free corners carry the singular terms of
  ``corner_exponent``.
* ``simply_supported_lambdas``: Navier's closed form for the simply supported rectangle,
  omega_mn = pi^2 ((m / a)^2 + (n / b)^2) sqrt(D / (rho h)) (Timoshenko and
  Woinowsky-Krieger, Theory of Plates and Shells, sec. 28; Leissa, Vibration of Plates,
  NASA SP-160, 1969, eq. 4.20).  Its eigenfunctions sin sin are smooth.
* ``corner_exponent``: the exponent lambda of the corner solutions w = r^(1 + lambda)
  F(theta) of the biharmonic equation in a wedge with clamped or free edges (Williams,
  J. Appl. Mech. 19 (1952) 526-528): w lies in H^(2 + Re lambda), which limits any
  conforming element on a uniform mesh to an energy error h^min(Re lambda, p - 1) and a
  frequency error of twice that order (Babuska, Osborn, Handbook of Numerical Analysis
  II, 1991, sec. 8-10; Strang, Fix, An Analysis of the Finite Element Method, ch. 6).
* ``cantilever_beam_lambdas``: the Euler-Bernoulli clamped-free roots of cos(b) cosh(b)
  = -1, lambda = b^2.  With nu = 0 a cantilever plate has these cylindrical-bending
  modes exactly (w independent of y satisfies the plate equation and all its free-edge
  conditions when nu = 0).

All frequencies are returned as lambda = omega a^2 sqrt(rho h / D) [1], a the length of
the free sides normal to the clamp (the plate's x extent).
"""

from __future__ import annotations

import functools

import numpy as np
import scipy.linalg as la
from numpy.polynomial import Legendre
from scipy.optimize import brentq


def _basis_integrals(n: int, clamped: bool) -> dict[tuple[int, int], np.ndarray]:
    """Return A[p, q]_ij = int_0^1 u_i^(p) u_j^(q) dxi for p, q <= 2 (Gauss, exact).

    u_i = P_i(2 xi - 1), times xi^2 if ``clamped`` (w = dw/dxi = 0 at xi = 0).
    """
    xg, wg = np.polynomial.legendre.leggauss(n + 8)
    x, w = 0.5 * (xg + 1.0), 0.5 * wg
    rows = []
    for i in range(n):
        p = Legendre.basis(i, domain=[0.0, 1.0])
        P = [p(x), p.deriv(1)(x), p.deriv(2)(x)]
        if clamped:  # product rule for xi^2 P
            P = [
                x**2 * P[0],
                2 * x * P[0] + x**2 * P[1],
                2 * P[0] + 4 * x * P[1] + x**2 * P[2],
            ]
        rows.append(P)
    D = np.array(rows)  # (n, 3, n_quad)
    return {(a, b): (D[:, a] * w) @ D[:, b].T for a in range(3) for b in range(3)}


@functools.cache
def cantilever_ritz(
    aspect: float, nu: float, n: int = 28, count: int = 6
) -> np.ndarray:
    """Return the ``count`` lowest lambda of the plate clamped along x = 0 (Ritz).

    Parameters
    ----------
    aspect : float -- a / b, length normal to the clamp over its width [1]
    nu : float -- Poisson's ratio [1]
    n : int -- Legendre terms per direction (n^2 unknowns)

    Energy in xi = x / a, eta = y / b, with r = a / b (Kirchhoff plate, Timoshenko and
    Woinowsky-Krieger eq. 114): a^2 / D x U = 1/2 int [w_xixi^2 + r^4 w_etaeta^2 + 2 nu
    r^2 w_xixi w_etaeta + 2 (1 - nu) r^2 w_xieta^2], so lambda^2 are the eigenvalues of
    that quadratic form against int w^2.  Measured convergence (aspect 2, nu = 0.3): the
    first four lambda change by at most 8e-6 relative from n = 24 to 28 (the corner
    singularity makes it algebraic, about n^-4); with nu = 0 the beam-like modes agree
    with ``cantilever_beam_lambdas`` to 1e-8.
    """
    A = _basis_integrals(n, clamped=True)
    B = _basis_integrals(n, clamped=False)
    r2 = aspect**2
    K = (
        np.kron(A[2, 2], B[0, 0])
        + r2**2 * np.kron(A[0, 0], B[2, 2])
        + nu * r2 * (np.kron(A[2, 0], B[0, 2]) + np.kron(A[0, 2], B[2, 0]))
        + 2 * (1 - nu) * r2 * np.kron(A[1, 1], B[1, 1])
    )
    M = np.kron(A[0, 0], B[0, 0])
    # The inverse pencil M x = mu K x: its largest mu = 1 / lambda^2 are accurate to
    # round-off, while the direct one loses the low modes to cond(K) ~ n^8 (1e-5 at
    # n = 28).
    mu = la.eigh(
        M, K, eigvals_only=True, subset_by_index=[K.shape[0] - count, K.shape[0] - 1]
    )
    return np.sort(1.0 / np.sqrt(mu))


def simply_supported_lambdas(aspect: float, count: int) -> np.ndarray:
    """Return the ``count`` lowest lambda = pi^2 (m^2 + n^2 aspect^2) of the simply
    supported rectangle (Navier; see the module docstring)."""
    vals = sorted(
        np.pi**2 * (m**2 + (k * aspect) ** 2)
        for m in range(1, 12)
        for k in range(1, 12)
    )
    return np.array(vals[:count])


def cantilever_beam_lambdas(count: int) -> np.ndarray:
    """Return (beta_n L)^2 of the clamped-free Euler-Bernoulli beam (1.8751^2, ...)."""

    def f(b):
        return np.cos(b) * np.cosh(b) + 1.0

    # one root in each (k pi, (k + 1) pi): f(0) = 2, then f alternates sign at k pi
    roots = [brentq(f, k * np.pi + 1e-9, (k + 1) * np.pi) for k in range(count)]
    return np.array(roots) ** 2


def _edge_rows(kind: str, lam: complex, nu: float, theta: float) -> np.ndarray:
    """Return the two boundary conditions of edge ``theta`` on the coefficients of
    F = c1 cos((l+1) t) + c2 sin((l+1) t) + c3 cos((l-1) t) + c4 sin((l-1) t) / (l-1).

    w = r^(l+1) F gives, per power of r: w, dw/dtheta ~ F, F'; the radial-edge moment
    M_theta ~ F'' + (1 + nu l)(l + 1) F; the Kirchhoff shear V_theta ~ F''' +
    ((l + 1)^2 + (1 - nu) l (l - 1)) F' (Q_theta + dM_rtheta/dr in polar coordinates).
    The fourth basis function is divided by l - 1 so that it stays independent at l = 1.
    """
    a, b = lam + 1, lam - 1
    bb = b if abs(b) > 1e-12 else 1e-12
    ca_, sa, cb, sb = (
        np.cos(a * theta),
        np.sin(a * theta),
        np.cos(b * theta),
        np.sin(b * theta),
    )
    F = np.array(
        [
            [ca_, sa, cb, sb / bb],
            [-a * sa, a * ca_, -b * sb, cb],
            [-a * a * ca_, -a * a * sa, -b * b * cb, -b * sb],
            [a**3 * sa, -(a**3) * ca_, b**3 * sb, -b * b * cb],
        ],
        dtype=complex,
    )
    if kind == "clamped":
        return F[:2]
    if kind == "free":
        moment = F[2] + (1 + nu * lam) * (lam + 1) * F[0]
        shear = F[3] + ((lam + 1) ** 2 + (1 - nu) * lam * (lam - 1)) * F[1]
        return np.array([moment, shear])
    raise ValueError(f"_edge_rows: kind must be 'clamped' or 'free', got {kind!r}")


def corner_exponent(
    nu: float, edges: tuple[str, str] = ("clamped", "free"), angle: float = np.pi / 2
) -> complex:
    """Return the corner exponent lambda with the smallest non-integer real part > 0.5.

    Roots of det(boundary conditions) = 0 by Newton from a grid of starts.  Integer
    roots are left out: they give polynomial corner solutions (w = y^2 at a clamped-free
    corner with nu = 0), which a bicubic field holds.  Values (right angle,
    clamped-free): nu = 0.3: 1.0687 + 0.4386 i; nu = 0: 1.3523 (Williams 1952 gives the
    clamped-free corner as regular up to about 95 degrees, i.e. Re lambda > 1 at 90
    degrees).
    """

    def det(z):
        return np.linalg.det(
            np.vstack(
                [_edge_rows(edges[0], z, nu, 0.0), _edge_rows(edges[1], z, nu, angle)]
            )
        )

    found = []
    for x0 in np.linspace(0.6, 3.0, 9):
        for y0 in (0.0, 0.5):
            z = complex(x0, y0)
            for _ in range(80):
                h = 1e-7
                slope = (det(z + h) - det(z - h)) / (2 * h)
                if slope == 0:
                    break
                step = det(z) / slope
                z -= step
                if abs(step) < 1e-14:
                    break
            on_integer = abs(z.imag) < 1e-8 and abs(z.real - round(z.real)) < 1e-6
            if abs(det(z)) < 1e-9 and 0.5 < z.real and not on_integer:
                found.append(complex(z.real, abs(z.imag)))
    if not found:
        raise ValueError(
            f"corner_exponent: no root found for nu={nu!r}, edges={edges!r}"
        )
    return min(found, key=lambda z: z.real)
