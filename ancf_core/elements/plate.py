"""The Kirchhoff ANCF plate element with 48 coordinates (bicubic Hermite, paper section 3).

A rectangular element of reference size a x b (material coordinates p1 in [0, a], p2 in
[0, b], x1 = p1 / a, x2 = p2 / b) with four nodes, counterclockwise (0, 0), (a, 0),
(a, b), (0, b), each carrying r, r_1 = dr/dp1, r_2 = dr/dp2 and r_12 = d2r/dp1dp2 (12
coordinates).  The position field is the tensor product of the beam's cubic Hermite
functions (paper eq. 5: a p1-beam whose nodal vectors are p2-beams), so that r, r_1 and
r_2 are continuous across element edges (C1 in the reference configuration).

Strain energy of a thin plate of thickness h, Young's modulus E, Poisson's ratio nu:

    U = 1/2 int C [e11^2 + e22^2 + 2 nu e11 e22 + 2 (1 - nu) e12^2] dA        (membrane)
      + 1/2 int D [k11^2 + k22^2 + 2 nu k11 k22 + 2 (1 - nu) k12^2] dA        (bending)

with C = E h / (1 - nu^2), D = E h^3 / (12 (1 - nu^2)), Green strains
e_ij = (r_i . r_j - delta_ij) / 2 and curvatures k_ij = r_ij . n, n = r_1 x r_2 / |r_1 x
r_2| (second derivatives against the unit normal; exact for rigid motions: r_ij = 0 and
e_ij = 0, so U = 0).  Mass per reference area rho h (``density`` of the mesh); M and the
generalized gravity are constant.

Convergence (tests/ancf_core/test_plate.py, references in tests/plate_reference.py): the
element is conforming and its quadratures are exact for the linearized energies (bending
integrand of degree 6 per direction, 5 points; mass, 4 points), so natural frequencies
converge at h^4 where the exact modes are smooth (simply supported plate against Navier,
the nu = 0 cantilever's beam modes).  A cantilevered plate with nu > 0 converges at
about h^2.1 instead: its clamped-free corners carry the solutions w ~ r^(1 + lambda),
lambda = 1.069 + 0.439 i at nu = 0.3 (Williams 1952), which bound every conforming
element on a uniform mesh to a frequency error h^(2 Re lambda); only mesh grading
towards those corners (or singular enrichment) recovers h^4.  Holding the in-plane
components of r_1 and r_12 along a clamp (``clamped_dofs``) over-constrains the membrane
only; the bending frequencies are the same to all printed digits with those four
coordinates free.

This module owns the element data and energy; structured meshes are in
:mod:`ancf_core.model.plate_mesh`.

References
----------
Yoo, Dmitrochenko, Park, Moon, section 3, eq. 5 (bicubic position field, 48 DOF).
Dmitrochenko, Pogorelov, Multibody Syst. Dyn. 10 (2003) 17-43 (ANCF plate elements).
Timoshenko, Woinowsky-Krieger, Theory of Plates and Shells, ch. 1-4 (Kirchhoff energy).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ancf_core.elements.base import (
    AbstractElement,
    ElementKernels,
    GaussRule,
    ViscousKernels,
    point_viscous_kernels,
)
from ancf_core.elements.hermite import hermite

#: Node corners (x1, x2) in element order, counterclockwise.
CORNERS = ((0, 0), (1, 0), (1, 1), (0, 1))


def _hermite_pair(x, corner: int, derivative: int) -> tuple[object, object]:
    """Return (value function, slope function) of the unscaled 1D Hermite basis at the
    end ``corner`` (0 or 1), or their ``derivative``-th x-derivatives."""
    h = hermite(x, derivative)
    return (h[0], h[1]) if corner == 0 else (h[2], h[3])


def plate_basis(x1, x2, a, b, d1: int = 0, d2: int = 0) -> list[object]:
    """Return the 16 scalar shape functions (4 per node: r, r_1, r_2, r_12 coefficients)
    differentiated d1 times in p1 and d2 times in p2 [1, m, m, m2 before differentiation].
    """
    out = []
    for c1, c2 in CORNERS:
        v1, s1 = _hermite_pair(x1, c1, d1)
        v2, s2 = _hermite_pair(x2, c2, d2)
        f1 = a ** (-d1)
        f2 = b ** (-d2)
        out += [
            v1 * v2 * f1 * f2,
            a * s1 * v2 * f1 * f2,
            v1 * b * s2 * f1 * f2,
            a * s1 * b * s2 * f1 * f2,
        ]
    return out


@dataclass(frozen=True, eq=False)
class KirchhoffPlate(AbstractElement):
    """Bicubic ANCF Kirchhoff plate (48 DOF), parameters (a, b, E, nu, h).

    Parameters
    ----------
    n_gauss : int -- Gauss points per direction for both energies.  The membrane
        integrand is a polynomial of degree 12 per direction (7 points integrate it
        exactly); the bending one is rational through the unit normal.  The default 5
        changes Q by round-off only at moderate element deformation (the strains and
        curvatures a mesh fine enough to be accurate has per element), see
        tests/ancf_core/test_plate.py.

    Examples
    --------
    >>> KirchhoffPlate().n_dof
    48
    """

    n_gauss: int = 5

    name = "plate"
    dim = 3
    n_nodes = 4
    node_dof_names = (
        "rx",
        "ry",
        "rz",
        "r1x",
        "r1y",
        "r1z",
        "r2x",
        "r2y",
        "r2z",
        "r12x",
        "r12y",
        "r12z",
    )
    param_names = ("a", "b", "E", "nu", "h")

    def __post_init__(self) -> None:
        GaussRule(self.n_gauss)

    def cache_tag(self) -> str:
        return f"plate_{self.n_gauss}"

    def node_on_plane(
        self, r: NDArray[np.float64], t1: NDArray[np.float64], t2: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Return one node's coordinates at r on a flat plate with unit axes t1, t2."""
        return np.concatenate([r, t1, t2, np.zeros(3)]).astype(float)

    def slope_dofs(self) -> NDArray[np.int64]:
        """Return the indices of r_1 and r_2 (the first derivatives)."""
        return np.arange(3, 9)

    def clamped_dofs(self) -> NDArray[np.int64]:
        """Return all 12: a clamped node holds r, r_1, r_2 and the twist r_12."""
        return np.arange(12)

    # ---------------------------------------------------------------- symbolic
    @staticmethod
    def _field(e: ca.SX, basis: list[object]) -> ca.SX:
        return sum(basis[k] * e[3 * k : 3 * k + 3] for k in range(16))

    def energy_density(self, e: ca.SX, params: ca.SX, x1: object, x2: object) -> ca.SX:
        """Return the strain energy per reference area at (x1, x2) [J m-2] (symbolic)."""
        a, b, E, nu, h = (params[i] for i in range(5))
        C = E * h / (1 - nu**2)
        D = E * h**3 / (12 * (1 - nu**2))
        e11, e22, e12, k11, k22, k12 = self._strain_components(e, a, b, x1, x2)
        membrane = e11**2 + e22**2 + 2 * nu * e11 * e22 + 2 * (1 - nu) * e12**2
        bending = k11**2 + k22**2 + 2 * nu * k11 * k22 + 2 * (1 - nu) * k12**2
        return 0.5 * (C * membrane + D * bending)

    def _strain_components(
        self, e: ca.SX, a: object, b: object, x1: object, x2: object
    ) -> tuple[ca.SX, ...]:
        """Return the Green membrane strains e11, e22, e12 and the curvatures k11, k22,
        k12 (second derivatives projected on the unit normal) at (x1, x2)."""
        r1 = self._field(e, plate_basis(x1, x2, a, b, 1, 0))
        r2 = self._field(e, plate_basis(x1, x2, a, b, 0, 1))
        r11 = self._field(e, plate_basis(x1, x2, a, b, 2, 0))
        r22 = self._field(e, plate_basis(x1, x2, a, b, 0, 2))
        r12 = self._field(e, plate_basis(x1, x2, a, b, 1, 1))
        e11 = 0.5 * (ca.dot(r1, r1) - 1)
        e22 = 0.5 * (ca.dot(r2, r2) - 1)
        e12 = 0.5 * ca.dot(r1, r2)
        nrm = ca.cross(r1, r2)
        n = nrm / ca.sqrt(ca.dot(nrm, nrm))
        return e11, e22, e12, ca.dot(r11, n), ca.dot(r22, n), ca.dot(r12, n)

    def point_strains(
        self, e: ca.SX, params: ca.SX, x1: object, x2: object
    ) -> tuple[ca.SX, ca.SX]:
        """Return membrane and bending strain vectors s_m, s_b (3,) at (x1, x2).

        Factored so that |s|^2 is the quadratic form of the energy density:
        e11^2 + e22^2 + 2 nu e11 e22 + 2 (1 - nu) e12^2 = (1 + nu) / 2 (e11 + e22)^2 +
        (1 - nu) / 2 (e11 - e22)^2 + 2 (1 - nu) e12^2 (likewise with the curvatures k),
        W = 1/2 (C |s_m|^2 + D |s_b|^2).  A strain-rate stress of the same isotropic
        form (Poisson's ratio nu) is Kelvin-Voigt damping on these vectors.
        """
        a, b, nu = params[0], params[1], params[3]
        e11, e22, e12, k11, k22, k12 = self._strain_components(e, a, b, x1, x2)
        fp, fm, fs = ca.sqrt((1 + nu) / 2), ca.sqrt((1 - nu) / 2), ca.sqrt(2 * (1 - nu))

        def factored(s11, s22, s12):
            return ca.vertcat(fp * (s11 + s22), fm * (s11 - s22), fs * s12)

        return factored(e11, e22, e12), factored(k11, k22, k12)

    def _point_terms(
        self, e: ca.SX, params: ca.SX, x1: object, x2: object, w: object
    ) -> list[tuple[ca.SX, ca.SX]]:
        a, b, E, nu, h = (params[i] for i in range(5))
        C = E * h / (1 - nu**2)
        D = E * h**3 / (12 * (1 - nu**2))
        s_m, s_b = self.point_strains(e, params, x1, x2)
        return [(s_m, C * w * a * b), (s_b, D * w * a * b)]

    def strain_terms(self, e: ca.SX, params: ca.SX) -> list[tuple[ca.SX, ca.SX]]:
        """Return (s_m, C w a b) and (s_b, D w a b) at the n_gauss^2 Gauss points, w the
        product weight: U = 1/2 sum c |s|^2 equals ``strain_energy``
        (tests/ancf_core/test_kelvin_voigt.py)."""
        terms = []
        for (x1, x2), w in self._area_rule(self.n_gauss):
            terms += self._point_terms(e, params, x1, x2, w)
        return terms

    @functools.cached_property
    def viscous_kernels(self) -> ViscousKernels:
        """Generate the Kelvin-Voigt kernels as sums of Gauss-point kernels (as
        :attr:`kernels`; :func:`~ancf_core.elements.base.point_viscous_kernels`)."""
        XW = np.array([[x1, x2, w] for (x1, x2), w in self._area_rule(self.n_gauss)]).T

        def terms_at(e, params, xw):
            return self._point_terms(e, params, xw[0], xw[1], xw[2])

        return point_viscous_kernels(
            self.cache_tag(), self.n_dof, self.n_params, [(terms_at, XW)]
        )

    def strain_energy(self, e: ca.SX, params: ca.SX) -> ca.SX:
        xs, ws = GaussRule(self.n_gauss).points_weights
        U = 0
        for x1, w1 in zip(xs, ws, strict=True):
            for x2, w2 in zip(xs, ws, strict=True):
                U += self.energy_density(e, params, x1, x2) * w1 * w2
        return U * params[0] * params[1]

    @functools.cached_property
    def point_kernel(self) -> ca.Function:
        """Return the Gauss-point kernel (e, params, (x1, x2, w)) -> w a b (W, dW, d2W).

        W is the energy density; its gradient and Hessian in e come from CasADi's AD.
        """
        return self._point_kernels[2]

    @functools.cached_property
    def _point_kernels(self) -> tuple[ca.Function, ca.Function, ca.Function]:
        """Point kernels returning W, dW and d2W separately (so that a force call does
        not evaluate the Hessian inside the mapped loop)."""
        e = ca.SX.sym("e", self.n_dof)
        params = ca.SX.sym("params", self.n_params)
        xw = ca.SX.sym("xw", 3)
        scale = xw[2] * params[0] * params[1]
        W = self.energy_density(e, params, xw[0], xw[1])
        dW = ca.gradient(W, e)
        tag = self.cache_tag()
        outs = (scale * W, scale * dW, scale * ca.jacobian(dW, e))
        return tuple(
            ca.Function(f"W{k}_{tag}", [e, params, xw], [out])
            for k, out in enumerate(outs)
        )

    @functools.cached_property
    def kernels(self) -> ElementKernels:
        """Generate U, Q = dU/de and dQ/de as sums over the Gauss points.

        The AD of the whole element in SX gives a tangent of ~8e5 instructions (25
        points, dense 48 x 48), whose C takes many minutes to compile.  Here each point
        kernel (AD of the energy density) is mapped over the points in MX with its output
        summed (``Function.map`` with a reduced output): the same numbers, since the
        quadrature sum is linear, from ~4e4 instructions of C per kernel.
        """
        xs, ws = GaussRule(self.n_gauss).points_weights
        XW = np.array(
            [
                [x1, x2, w1 * w2]
                for x1, w1 in zip(xs, ws, strict=True)
                for x2, w2 in zip(xs, ws, strict=True)
            ]
        ).T
        tag = self.cache_tag()
        em = ca.MX.sym("e", self.n_dof)
        pm = ca.MX.sym("params", self.n_params)
        io = (["e", "params"],)
        fns = []
        for k, (name, out) in enumerate((("U", "U"), ("Q", "Q"), ("K", "K"))):
            summed = self._point_kernels[k].map(
                f"{name}sum_{tag}", "serial", XW.shape[1], [0, 1], [0]
            )
            fns.append(
                ca.Function(
                    f"{name}_{tag}", [em, pm], [summed(em, pm, ca.DM(XW))], *io, [out]
                )
            )
        return ElementKernels(energy=fns[0], force=fns[1], tangent=fns[2])

    # ----------------------------------------------------------------- numeric
    def shape_matrix(
        self, x: tuple[float, float], l: tuple[float, float]
    ) -> NDArray[np.float64]:
        """Return S (3, 48) at x = (x1, x2) for sizes l = (a, b): r = S e."""
        s = plate_basis(x[0], x[1], l[0], l[1])
        return np.hstack([sk * np.eye(3) for sk in s])

    def _area_rule(self, n: int):
        xs, ws = GaussRule(n).points_weights
        return [
            ((x1, x2), w1 * w2)
            for x1, w1 in zip(xs, ws, strict=True)
            for x2, w2 in zip(xs, ws, strict=True)
        ]

    def mass_matrix(
        self, params: NDArray[np.float64], density: float
    ) -> NDArray[np.float64]:
        """Return rho h int S^T S dA; S is bicubic, so 4 x 4 Gauss points are exact."""
        a, b = float(params[0]), float(params[1])
        M = sum(
            w * self.shape_matrix(x, (a, b)).T @ self.shape_matrix(x, (a, b))
            for x, w in self._area_rule(4)
        )
        return density * a * b * M

    def gravity_force(
        self, params: NDArray[np.float64], density: float, g: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Return rho h int S^T g dA (2 x 2 Gauss points are exact for bicubic S)."""
        a, b = float(params[0]), float(params[1])
        S = sum(w * self.shape_matrix(x, (a, b)) for x, w in self._area_rule(2))
        return density * a * b * S.T @ np.asarray(g, dtype=float)

    def position(self, x, e, l) -> NDArray[np.float64]:
        """Return r at x = (x1, x2) for element sizes l = (a, b) [m]."""
        return self.shape_matrix(x, l) @ np.asarray(e, dtype=float)
