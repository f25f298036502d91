"""Modes of a gyroscopic system: M x'' + (G + D) x' + K x = 0 about an equilibrium.

In a frame spinning at a constant rate the linearization about a relative equilibrium
has a skew gyroscopic matrix G (Coriolis, 2 omega M J), a symmetric K that contains the
centrifugal softening -omega^2 M P and the geometric (centrifugal tension) stiffening,
and possibly damping D.  Its modes are x = phi e^(s t) with

    (s^2 M + s (G + D) + K) phi = 0,

solved in the first-order form [[0, I], [-K, -(G + D)]] y = s diag(I, M) y.  Without
damping the spectrum is symmetric under s -> -s and s -> conj(s): a stable system has
s = +- i omega (Kelvin-Tait-Chetaev: stable when K is positive definite; gyroscopic
stabilization possible with an even number of negative eigenvalues of K).

This module owns the eigen solve and the split of a model's velocity Jacobian into its
gyroscopic and damping parts; it does not build scenes or Datasets
(:mod:`ancf_core.spin_analysis`).

References
----------
Meirovitch, Methods of Analytical Dynamics (1970), ch. 6; Tisseur and Meerbergen, SIAM
Review 43 (2001) 235-286 (quadratic eigenproblems, linearizations).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from ancf_core.model.rotating_frame import RotatingFrameForces


@dataclass(frozen=True)
class GyroscopicModes:
    """Modes of M x'' + C x' + K x = 0, one per conjugate pair, by increasing |s|.

    Attributes
    ----------
    eigenvalues : (k,) complex ndarray -- s [rad s-1], Im s >= 0 (a real s > 0 for a
        divergence)
    omega : (k,) ndarray -- |Im s| [rad s-1]
    frequency : (k,) ndarray -- |Im s| / (2 pi) [Hz]
    growth_rate : (k,) ndarray -- Re s [s-1] (> 0: unstable)
    shapes : (n, k) complex ndarray -- phi, largest component real and 1
    unstable : (k,) bool ndarray -- Re s > 1e-6 |s| + 1e-12 max |s| (round-off bound)
    n_unstable : int -- unstable modes in the whole computed spectrum
        (dense solve: all of it; an unstable mode of large |s| is counted even when it
        is not among the ``count`` returned)
    max_growth_rate : float -- largest Re s of the computed spectrum [s-1]
    """

    eigenvalues: NDArray[np.complex128]
    omega: NDArray[np.float64]
    frequency: NDArray[np.float64]
    growth_rate: NDArray[np.float64]
    shapes: NDArray[np.complex128]
    unstable: NDArray[np.bool_]
    n_unstable: int = 0
    max_growth_rate: float = 0.0


def split_velocity_jacobian(model, q: NDArray[np.float64], t: float = 0.0):
    """Return (K, G, D) of ``model`` at free coordinates q, zero velocity, time t.

    K = -df/dq, G = the part of -df/dv from :class:`RotatingFrameForces` (Coriolis,
    skew), D = the rest of -df/dv (Rayleigh, Kelvin-Voigt damping), all on the free
    coordinates.
    """
    K, C = model.force_jacobians(q, np.zeros(model.n_dof), t)
    free = model.elim.free
    qf = model.expand(q, t)
    vf = np.zeros_like(qf)
    n = model.n_dof
    G = sp.csc_matrix((n, n))
    for force in model.extra_forces:
        if isinstance(force, RotatingFrameForces):
            G = G + sp.csc_matrix(force.jacobians(qf, vf, t)[1])[free][:, free]
    return K.tocsc(), G.tocsc(), (C - G).tocsc()


def solve_gyroscopic_modes(
    M,
    G,
    K,
    count: int = 6,
    D=None,
    dense_limit: int = 1500,
) -> GyroscopicModes:
    """Return the ``count`` modes of smallest |s| of s^2 M + s (G + D) + K.

    Parameters
    ----------
    M, G, K : (n, n) dense or sparse -- mass [kg], gyroscopic [kg s-1] (skew),
        stiffness [N m-1] (in the model's coordinate units)
    count : int -- modes (conjugate pairs), >= 1
    D : (n, n), optional -- damping [kg s-1]
    dense_limit : int -- dense QZ up to this n, shift-invert Arnoldi above

    Raises
    ------
    ValueError -- bad count or shapes.

    Examples
    --------
    A spinning isotropic oscillator (x'' - 2 W y' + (k - W^2) x = 0, ...): the
    rotating-frame frequencies are |sqrt(k) -+ W|.

    >>> W, k = 0.5, 4.0
    >>> G = np.array([[0.0, -2 * W], [2 * W, 0.0]])
    >>> res = solve_gyroscopic_modes(np.eye(2), G, (k - W**2) * np.eye(2), count=2)
    >>> [round(float(w), 12) for w in res.omega]
    [1.5, 2.5]
    """
    n = M.shape[0]
    if isinstance(count, bool) or not isinstance(count, int | np.integer) or count < 1:
        raise ValueError(
            f"solve_gyroscopic_modes: count must be a positive integer, got {count!r}"
        )
    if count > n:
        raise ValueError(
            f"solve_gyroscopic_modes: count {count} exceeds the {n} coordinates"
        )
    for name, mat in (("G", G), ("K", K), ("D", D)):
        if mat is not None and mat.shape != (n, n):
            raise ValueError(
                f"solve_gyroscopic_modes: {name} has shape {mat.shape}, expected "
                f"({n}, {n})"
            )
    C = sp.csc_matrix(G) + (sp.csc_matrix(D) if D is not None else 0)
    Ks, Ms = sp.csc_matrix(K), sp.csc_matrix(M)
    A = sp.bmat([[None, sp.identity(n)], [-Ks, -C]], format="csc")
    B = sp.block_diag([sp.identity(n), Ms], format="csc")
    if n <= dense_limit:
        s, vec = la.eig(A.toarray(), B.toarray())
    else:
        # Shift just off 0: a rigid mode would make A singular at 0.
        scale = float(np.sqrt(abs(Ks).max() / max(abs(Ms).max(), 1e-300)))
        k = min(2 * count + 4, 2 * n - 2)
        s, vec = spla.eigs(A, k=k, M=B, sigma=1e-6 * scale, which="LM")
    finite = np.isfinite(s)
    s, vec = s[finite], vec[:, finite]
    # One eigenvalue per conjugate pair (Im s > 0), and the growing one of a real pair
    # (the undamped spectrum is symmetric under s -> -s).  Round-off in Im s of a real
    # eigenvalue is ~eps |s| times the conditioning: 1e-9 |s|.
    tol = 1e-9 * np.maximum(np.abs(s), 1e-300)
    real = np.abs(s.imag) <= tol
    keep = (s.imag > tol) | (real & (s.real >= 0))
    s, vec = s[keep], vec[:n, keep]
    s = np.where(real[keep], s.real + 0j, s)
    # Re s of a neutral mode carries the round-off of the 2n linearization: measured
    # ~1e-8 |s| for the strip's bending modes when its axial modes reach |s| ~ 1e4
    # (eps |s_max|^2 / |s|).  Growth below 1e-6 |s| + 1e-12 |s_max| (a time constant of
    # more than 1e5 periods) is not counted as unstable.
    s_max = float(np.max(np.abs(s))) if s.size else 0.0
    growing = s.real > 1e-6 * np.abs(s) + 1e-12 * s_max
    n_unstable = int(np.sum(growing))
    max_growth = float(np.max(s.real)) if s.size else 0.0
    order = np.lexsort((-s.real, np.round(np.abs(s), 12)))
    if order.size < count:
        raise ValueError(
            f"solve_gyroscopic_modes: only {order.size} modes found, {count} requested"
        )
    order = order[:count]
    s, vec, growing = s[order], vec[:, order], growing[order]
    big = np.argmax(np.abs(vec), axis=0)
    vec = vec / vec[big, np.arange(vec.shape[1])]
    w = np.abs(s.imag)
    return GyroscopicModes(
        s, w, w / (2 * np.pi), s.real.copy(), vec, growing, n_unstable, max_growth
    )
