"""Inertial forces of a frame spinning about the vertical axis at a prescribed rate.

In a frame rotating at omega(t) about the axis e_axis, the kinetic energy
T = 1/2 int mu |r' + Omega x r|^2 of an ANCF body (r = S e, S = s (x) I) gives
generalized forces that are linear in the coordinates:

    F = omega^2 M P q  -  2 omega M J v  -  (d omega / dt) M J q

(centrifugal, Coriolis, Euler), with M the constant mass matrix, P the projection of each
nodal vector (position and slopes alike) onto the plane normal to the axis, and J the
cross product e_axis x (.) applied to each nodal vector.  Scalar nodal coordinates (twist
angles) get none of these terms (their rotational inertia couples to the frame's spin only
at the order of the section size squared, neglected as in the thin beam's mass matrix).

In 2D ("planar" mode: the rotating vertical plane of a chain) only the centrifugal force
acts in the plane; the Coriolis and Euler forces act out of it and are dropped, which is
exact for steady rotation of planar shapes and for their in-plane stability up to the
gyroscopic coupling that planar motions do not have.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.sparse as sp

from ancf_core.model.assembly import to_dm
from ancf_core.model.mesh import Mesh


@dataclass(frozen=True, eq=False)
class RotatingFrameForces:
    """Centrifugal, Coriolis and Euler forces of a frame spinning about one axis.

    Parameters
    ----------
    mesh : Mesh
    M_full : sparse -- the model's mass matrix on all mesh coordinates
    omega : callable t -> angular speed [rad s-1], written with CasADi-compatible
        operations (it is differentiated for the Euler term); or a float
    axis : int -- index of the rotation axis component (2 in 3D: z; 1 in 2D: y)
    """

    mesh: Mesh
    M_full: sp.spmatrix
    omega: Callable[[object], object] | float
    axis: int = 2

    def __post_init__(self) -> None:
        dim = self.mesh.element.dim
        if not 0 <= self.axis < dim:
            raise ValueError(f"RotatingFrameForces: axis {self.axis} invalid in {dim}D")
        comp = np.tile(self.mesh.element.vector_components(), self.mesh.n_nodes)
        n = comp.size
        radial = (comp >= 0) & (comp != self.axis)
        P = sp.diags(radial.astype(float), format="csc")
        J = sp.csc_matrix((n, n))
        if dim == 3:
            a, b = [c for c in range(3) if c != self.axis]
            ia, ib = np.flatnonzero(comp == a), np.flatnonzero(comp == b)
            sign = 1.0 if (self.axis, a, b) in ((2, 0, 1), (0, 1, 2), (1, 2, 0)) else -1.0
            # e_axis x v: component a gets -v_b, component b gets +v_a (right-handed)
            rows = np.r_[ia, ib]
            cols = np.r_[ib, ia]
            vals = sign * np.r_[-np.ones(ia.size), np.ones(ib.size)]
            J = sp.csc_matrix((vals, (rows, cols)), shape=(n, n))
        t = ca.SX.sym("t")
        w = self.omega(t) if callable(self.omega) else self.omega + 0 * t
        w = ca.SX(w)
        fn = ca.Function("omega", [t], [w, ca.jacobian(w, t)])
        object.__setattr__(self, "_MP", (self.M_full @ P).tocsc())
        object.__setattr__(self, "_MJ", (self.M_full @ J).tocsc())
        object.__setattr__(self, "_omega_fn", fn)

    def rate(self, t: float) -> tuple[float, float]:
        """Return (omega, d omega/dt) at t."""
        w, dw = self._omega_fn(t)
        return float(w), float(dw)

    def force(self, q, v, t):
        w, dw = self.rate(t)
        return w * w * (self._MP @ q) - 2 * w * (self._MJ @ v) - dw * (self._MJ @ q)

    def jacobians(self, q, v, t):
        w, dw = self.rate(t)
        return (-(w * w) * self._MP + dw * self._MJ).tocsc(), (2 * w * self._MJ).tocsc()

    def symbolic(self, q: ca.MX, v: ca.MX, t: ca.MX) -> ca.MX:
        w, dw = self._omega_fn(t)
        MP, MJ = to_dm(self._MP), to_dm(self._MJ)
        return w * w * ca.mtimes(MP, q) - 2 * w * ca.mtimes(MJ, v) - dw * ca.mtimes(MJ, q)


def smooth_spin_up(omega_final: float, spin_up_time: float):
    """Return (omega(t), theta(t)) of a C1 spin-up from rest to ``omega_final``.

    omega = omega_final * s(t / T) with the smoothstep s(x) = 3x^2 - 2x^3 for t < T, then
    constant; theta is its integral (angle [rad]).  Both accept floats and CasADi symbols.
    """
    W, T = float(omega_final), float(spin_up_time)
    if not np.isfinite(W):
        raise ValueError(f"omega={omega_final!r} must be finite")
    if not (np.isfinite(T) and T >= 0):
        raise ValueError(f"spin_up_time={spin_up_time!r} must be >= 0")

    def omega(t):
        if T == 0:
            return W + 0 * t
        x = t / T
        return ca.if_else(t < T, W * (3 * x**2 - 2 * x**3), W)

    def theta(t):
        if T == 0:
            return W * t
        x = t / T
        return ca.if_else(t < T, W * T * (x**3 - 0.5 * x**4), W * T / 2 + W * (t - T))

    return omega, theta
