"""Independent reference of the whirling heavy rod: the continuum, solved with SciPy.

Nothing in this module uses ancfkit.  It is the reference of the helicoseir
speed-against-accuracy benchmark (reports/bench_helicoseir.py) and is checked in
tests/test_whirling_rod_reference.py against analytic limits.

The rod
-------
A heavy planar Kirchhoff rod of length L (reference arclength p from the top, p = 0,
to the free end, p = L), mass per length mu, axial stiffness EA, bending stiffness EI,
hangs from a point of the vertical axis and turns about it at omega.  In the rotating
plane (x radial, y vertical up), with r' = lambda (cos theta, sin theta) and the
contact force n exerted by the part beyond p on the part before it:

    n' = -mu (omega^2 x, -g),   m' = -(r' x n) . e_z,   m = EI theta',
    lambda = 1 + (n . t) / EA,   t = (cos theta, sin theta),

i.e. the energy 1/2 int EA (|r'| - 1)^2 + EI theta'^2 dp: extension |r'| - 1 and the
bending strain theta' per reference length.  Top p = 0: x = y = 0 and m = 0 (pinned) or
theta = -pi/2 (clamped); free end p = L: n = 0, m = 0.  The straight chain is
x = 0, theta = -pi/2 with tension mu g (L - p); its linearization in the slope phi =
theta + pi/2 is

    x' = lambda0 phi,  phi' = m / EI,  m' = -lambda0 (nx - mu g (L - p) phi),
    nx' = -mu omega^2 x,  lambda0 = 1 + mu g (L - p) / EA,

an eigenproblem in omega^2 (the branch points omega_n of the study).  Both problems are
solved by :func:`scipy.integrate.solve_bvp` (4th-order collocation, adaptive mesh) in
units of L, mu g L and sqrt(g / L).

Limits (REFERENCES.md, the tests): EI -> 0, EA -> inf: Kolodner's string, omega_n =
(j0_n / 2) sqrt(g / L); EI -> inf: the rigid conical pendulum of a uniform rod,
cos(angle) = 3 g / (2 omega^2 L), born at omega^2 = 3 g / (2 L).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_bvp
from scipy.special import j0, j1, jn_zeros


@dataclass(frozen=True)
class Rod:
    """The rod in SI units: length [m], mu [kg m-1], EA [N], EI [N m2], gravity [m s-2],
    top "pinned" or "clamped"."""

    length: float
    mu: float
    EA: float
    EI: float
    gravity: float = 9.81
    top: str = "pinned"

    def __post_init__(self) -> None:
        for name in ("length", "mu", "EA", "EI", "gravity"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ValueError(f"Rod: {name} must be finite and > 0, got {v!r}")
        if self.top not in ("pinned", "clamped"):
            raise ValueError(
                f"Rod: top must be 'pinned' or 'clamped', got {self.top!r}"
            )

    @property
    def omega_scale(self) -> float:
        """sqrt(g / L) [rad s-1]."""
        return math.sqrt(self.gravity / self.length)

    @property
    def ei(self) -> float:
        """EI / (mu g L^3) [1]."""
        return self.EI / (self.mu * self.gravity * self.length**3)

    @property
    def ea(self) -> float:
        """EA / (mu g L) [1]."""
        return self.EA / (self.mu * self.gravity * self.length)


def _mesh(n: int = 400) -> np.ndarray:
    """Nodes on [0, 1] crowded at both ends (the bending boundary layers)."""
    return 0.5 * (1.0 - np.cos(np.linspace(0.0, math.pi, n)))


def _solve(fun, bc, s, y, p=None, tol=1e-8):
    sol = solve_bvp(fun, bc, s, y, p=p, tol=tol, bc_tol=tol, max_nodes=200_000)
    if not sol.success:
        raise RuntimeError(f"solve_bvp: {sol.message}")
    return sol


def _linear_solution(rod: Rod, j: float, tol: float):
    """solve_bvp solution of the linearized rod from Kolodner's mode with the J0 zero
    ``j`` (y = x, phi, m, nx in units of L, mu g L; p = omega^2 L / g; x(L) = L)."""
    ei, ea = rod.ei, rod.ea

    def fun(s, y, p):
        X, phi, M, Nx = y
        lam0 = 1.0 + (1.0 - s) / ea
        return np.vstack(
            [lam0 * phi, M / ei, -lam0 * (Nx - (1.0 - s) * phi), -p[0] * X]
        )

    def bc(ya, yb, p):
        top = ya[2] if rod.top == "pinned" else ya[1]
        return np.array([ya[0], top, yb[3], yb[2], yb[0] - 1.0])

    s = _mesh()
    z = j * np.sqrt(1.0 - s)
    with np.errstate(invalid="ignore", divide="ignore"):
        phi = np.where(s < 1.0, j1(z) * j / (2.0 * np.sqrt(1.0 - s)), j**2 / 4.0)
    y = np.vstack([j0(z), phi, np.zeros_like(s), (1.0 - s) * phi])
    return _solve(fun, bc, s, y, p=[j**2 / 4.0], tol=tol)


def linear_omegas(rod: Rod, count: int = 3, tol: float = 1e-8) -> np.ndarray:
    """Return the first ``count`` branch points omega_n of the straight rod [rad s-1].

    Each is the eigenvalue omega^2 of the linearized rod (module docstring), found by
    solve_bvp from Kolodner's string mode J0(j0_n sqrt(1 - p / L)) with the free-end
    normalization x(L) = L; ``tol`` is solve_bvp's residual tolerance.
    """
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise ValueError(f"linear_omegas: count must be an integer >= 1, got {count!r}")
    omegas = np.array(
        [math.sqrt(_linear_solution(rod, j, tol).p[0]) for j in jn_zeros(0, count)]
    ) * rod.omega_scale
    if np.any(np.diff(omegas) <= 0):
        raise RuntimeError(f"linear_omegas: modes not in order: {omegas}")
    return omegas


def _rod_rhs(ei: float, ea: float, omega2: float | None = None):
    """Right-hand side of the nonlinear rod (y = x, y, theta, m, nx, ny in units of L,
    mu g L); omega^2 L / g is ``omega2`` or, if None, solve_bvp's unknown p[0]."""

    def fun(s, y, p=None):
        X, Y, th, M, Nx, Ny = y
        w2 = p[0] if omega2 is None else omega2
        c, sn = np.cos(th), np.sin(th)
        lam = 1.0 + (Nx * c + Ny * sn) / ea
        return np.vstack(
            [lam * c, lam * sn, M / ei, -lam * (c * Ny - sn * Nx), -w2 * X,
             np.ones_like(s)]
        )

    return fun


def whirling_shape(
    rod: Rod, omega: float, steps: int = 24, tol: float = 1e-8
) -> dict[str, float | np.ndarray]:
    """Return the mode-1 relative equilibrium of the rod at ``omega`` [rad s-1].

    The branch is followed from the linear mode at omega_1 by the free-end radius R
    (omega^2 an unknown of solve_bvp, R a boundary condition), in ``steps`` geometric
    steps of R from 1e-3 L until omega is passed (solve_bvp tolerance 1e-5), then solved
    at the given omega with ``tol``.
    Returns ``free_end_radius`` [m], ``free_end_depth`` [m] (below the top),
    ``top_tension`` [N], ``omega`` [rad s-1] and the solution arrays ``p`` [m]
    (reference arclength), ``x``, ``y`` [m].
    """
    if not (isinstance(omega, int | float) and math.isfinite(omega) and omega > 0):
        raise ValueError(f"whirling_shape: omega must be finite and > 0, got {omega!r}")
    lin = _linear_solution(rod, jn_zeros(0, 1)[0], tol)
    omega1 = math.sqrt(lin.p[0]) * rod.omega_scale
    if omega <= omega1:
        raise ValueError(
            f"whirling_shape: omega={omega!r} rad/s is not above omega_1={omega1:.6g}"
        )
    target2 = (omega / rod.omega_scale) ** 2
    pinned = rod.top == "pinned"

    def bc_common(ya, yb):
        top = ya[3] if pinned else ya[2] + math.pi / 2
        return [ya[0], ya[1], top, yb[4], yb[5], yb[3]]

    # the linear mode 1 (x(L) = L) scaled to the first radius
    s = _mesh()
    X1, phi1, M1, Nx1 = lin.sol(s)
    radii = np.geomspace(1e-3, 0.999, steps)
    R = radii[0]
    y = np.vstack([R * X1, -s, -math.pi / 2 + R * phi1, R * M1, R * Nx1, -(1.0 - s)])
    p = [lin.p[0]]
    prev = None
    free = _rod_rhs(rod.ei, rod.ea)
    for R in radii:
        sol = _solve(
            free, lambda ya, yb, p, R=R: np.array([*bc_common(ya, yb), yb[0] - R]),
            s, y, p=p, tol=max(tol, 1e-5),
        )
        if sol.p[0] >= target2:
            break
        prev, s, y, p = sol, sol.x, sol.y, sol.p
    else:
        raise RuntimeError(
            f"whirling_shape: the branch did not reach omega={omega!r} rad/s"
        )
    s = sol.x
    y = sol.y
    if prev is not None:  # interpolate the bracketing solutions in omega^2
        w = (target2 - prev.p[0]) / (sol.p[0] - prev.p[0])
        y = (1 - w) * prev.sol(s) + w * sol.y
    final = _solve(
        _rod_rhs(rod.ei, rod.ea, target2),
        lambda ya, yb: np.array(bc_common(ya, yb)), s, y, tol=tol,
    )
    X, Y, th, M, Nx, Ny = final.y
    L = rod.length
    return {
        "omega": float(omega),
        "free_end_radius": float(X[-1] * L),
        "free_end_depth": float(-Y[-1] * L),
        "top_tension": float(math.hypot(Nx[0], Ny[0]) * rod.mu * rod.gravity * L),
        "p": final.x * L,
        "x": X * L,
        "y": Y * L,
    }
