"""The spatial ANCF cable element with 12 coordinates: stretching and bending, no torsion.

Nodal coordinates e = (r0, r0', rl, rl') in space, cubic Hermite interpolation of the
centerline as in the planar beam (paper, eq. 1, with I the 3x3 identity); constant mass
matrix and generalized gravity; strain energy

    U = 1/2 int_0^l EA eps^2 dp + 1/2 int_0^l EI kappa^2 dp.

Strain measures (options, the planar beam's, both written once in
:mod:`ancf_core.elements.strains`, so that a planar deformation of the cable gives the
planar beam's energy exactly):

* axial ``"norm"`` (default): eps = |r'| - 1; ``"green"``: eps = (|r'|^2 - 1) / 2.
* curvature ``"gerstmayr"`` (default): the vector k = (r' x r'') / |r'|^2 (Gerstmayr and
  Irschik 2008; Exudyn's ANCFCable uses the same form), kappa^2 = |k|^2; ``"exact"``: the
  geometric curvature k = (r' x r'') / |r'|^3.

The energy uses |k|^2, no square root of |r' x r''|: smooth at zero curvature, so straight
configurations and inflection points are regular.  The Kelvin-Voigt strains
(``strain_terms``) are the axial strain and the curvature magnitude |k| (blended into
the vector k where the element is nearly straight), whose rates a rigid motion leaves at
zero; the vector k turns with the body and its rate would resist the rigid rotation of
a curved cable (:mod:`ancf_core.elements.strains` says what this costs: the rate at
which the bending plane turns about the tangent is not damped).

The module also holds the centerline helpers shared by every Hermite line element in
space (``centerline``, ``line_mass_matrix``, ``line_gravity_force``).  Forces and
Jacobians are generated in the base class; assembly lives in :mod:`ancf_core.model`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ancf_core.elements.base import AbstractElement, GaussRule
from ancf_core.elements.hermite import scaled_hermite
from ancf_core.elements.strains import (
    AxialStrain,
    Curvature,
    check_measures,
    energy_of_terms,
    line_strain_terms,
)


def centerline(e: ca.SX, x: object, l: object, order: int, n_node_dof: int) -> ca.SX:
    """Return d^order r / dp^order at x = p / l for a two-node Hermite line element.

    Parameters
    ----------
    e : (2 n_node_dof,) SX -- element coordinates, each node starting with r (3), r' (3)
    x : float or SX -- x = p / l [1]
    l : SX -- element length [m]
    order : int -- 0..3
    n_node_dof : int -- coordinates per node (6 for the cable, 7 with a twist angle)
    """
    s = scaled_hermite(x, l, order)
    offsets = (0, 3, n_node_dof, n_node_dof + 3)
    return sum(s[k] * e[o : o + 3] for k, o in enumerate(offsets))


def line_mass_matrix(
    shape_matrix: Callable[[float, float], NDArray[np.float64]],
    l: float,
    density: float,
    n_gauss: int = 4,
) -> NDArray[np.float64]:
    """Return density * int_0^l S^T S dp by Gauss quadrature [kg, kg m, kg m2].

    ``n_gauss = 4`` integrates the degree-6 polynomial S^T S of cubic Hermite fields
    exactly.
    """
    xs, ws = GaussRule(n_gauss).points_weights
    M = sum(
        w * shape_matrix(x, l).T @ shape_matrix(x, l)
        for x, w in zip(xs, ws, strict=True)
    )
    return density * l * M


def line_gravity_force(
    shape_matrix: Callable[[float, float], NDArray[np.float64]],
    l: float,
    density: float,
    g: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Return density * int_0^l S^T g dp [N, N m] (cubic S: 2 Gauss points are exact)."""
    xs, ws = GaussRule(2).points_weights
    S = sum(w * shape_matrix(x, l) for x, w in zip(xs, ws, strict=True))
    return density * l * S.T @ np.asarray(g, dtype=float)


@dataclass(frozen=True, eq=False)
class Cable3D(AbstractElement):
    """Spatial ANCF cable (12 DOF), parameters (l, EA, EI).

    Parameters
    ----------
    axial : {"norm", "green"}
        Axial strain measure.
    curvature : {"gerstmayr", "exact"}
        Bending strain measure.
    n_gauss_axial, n_gauss_bending : int
        Gauss points per element.  The integrands are rational in x; 5 points each (the
        planar beam's choice) make a further order change Q by round-off only on meshes
        fine enough to be accurate (tests/ancf_core/test_elements3d.py).

    References
    ----------
    Yoo, Dmitrochenko, Park, Moon, eq. 1-2 (shape functions, mass matrix, gravity).
    Gerstmayr, Irschik, J. Sound Vib. 318 (2008) 461-487 (curvature measure).

    Examples
    --------
    >>> el = Cable3D()
    >>> el.n_dof, el.param_names
    (12, ('l', 'EA', 'EI'))
    """

    axial: AxialStrain = "norm"
    curvature: Curvature = "gerstmayr"
    n_gauss_axial: int = 5
    n_gauss_bending: int = 5

    name = "cable3d"
    dim = 3
    n_nodes = 2
    node_dof_names = ("rx", "ry", "rz", "drx", "dry", "drz")
    param_names = ("l", "EA", "EI")

    def __post_init__(self) -> None:
        check_measures("Cable3D", self.axial, self.curvature)
        GaussRule(self.n_gauss_axial)
        GaussRule(self.n_gauss_bending)

    def cache_tag(self) -> str:
        return (
            f"cable3d_{self.axial}_{self.curvature}"
            f"_{self.n_gauss_axial}_{self.n_gauss_bending}"
        )

    # ---------------------------------------------------------------- symbolic
    def _line_terms(
        self, e: ca.SX, params: ca.SX, objective: bool
    ) -> list[tuple[ca.SX, ca.SX]]:
        l, EA, EI = params[0], params[1], params[2]
        return line_strain_terms(
            lambda x, order: centerline(e, x, l, order, self.n_node_dof),
            l,
            EA,
            EI,
            self.axial,
            self.curvature,
            self.n_gauss_axial,
            self.n_gauss_bending,
            objective=objective,
        )

    def strain_terms(self, e: ca.SX, params: ca.SX) -> list[tuple[ca.SX, ca.SX]]:
        """Axial strains and curvature magnitudes at the Gauss points (strains.py).

        The curvature enters as |k| (blended into the vector k where the element bends
        by less than ``strains.STRAIGHT_ANGLE``), not as the vector k, which turns with
        the body: the Kelvin-Voigt damping built on these strains does not resist rigid
        motion of a bent cable (:func:`~ancf_core.elements.strains.
        objective_bending_strains`); 1/2 sum c |s|^2 is the strain energy.
        """
        return self._line_terms(e, params, objective=True)

    def strain_energy(self, e: ca.SX, params: ca.SX) -> ca.SX:
        """Return U = 1/2 sum c |s|^2 with the vector curvature (smooth |k|^2)."""
        return energy_of_terms(self._line_terms(e, params, objective=False))

    # ----------------------------------------------------------------- numeric
    def shape_matrix(self, x: float, l: float) -> NDArray[np.float64]:
        s = scaled_hermite(x, l, 0)
        return np.hstack([sk * np.eye(3) for sk in s])

    def mass_matrix(
        self, params: NDArray[np.float64], density: float
    ) -> NDArray[np.float64]:
        """Return mu int S^T S dp (paper, eq. 2, with I the 3x3 identity)."""
        return line_mass_matrix(self.shape_matrix, float(params[0]), density)

    def gravity_force(
        self, params: NDArray[np.float64], density: float, g: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Return mu int S^T g dp (paper, eq. 2) [N, N m]."""
        return line_gravity_force(self.shape_matrix, float(params[0]), density, g)
