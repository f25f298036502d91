"""The planar Euler-Bernoulli ANCF beam element with 8 coordinates (paper, eq. 1-2).

Nodal coordinates e = (r0, r0', rl, rl') in the plane; cubic Hermite interpolation; constant
mass matrix and generalized gravity; strain energy

    U = 1/2 int_0^l EA eps^2 dp + 1/2 int_0^l EI kappa^2 dp.

Strain measures (options, formulas in :mod:`ancf_core.elements.strains`, shared with the
spatial cable):

* axial ``"norm"`` (default): eps = |r'| - 1; ``"green"``: eps = (|r'|^2 - 1) / 2.
* curvature ``"gerstmayr"`` (default): K = e3 . (r' x r'') / |r'|^2 (Gerstmayr and Irschik
  2008, as Exudyn's ANCFCable2D, so that results compare one to one); ``"exact"``: the
  geometric curvature (r' x r'') / |r'|^3.

This module owns the element's data and energy; forces and Jacobians are generated in the
base class, assembly lives in :mod:`ancf_core.model`.
"""

from __future__ import annotations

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


@dataclass(frozen=True, eq=False)
class Beam2D(AbstractElement):
    """Planar ANCF Euler-Bernoulli beam (8 DOF), parameters (l, EA, EI).

    Parameters
    ----------
    axial : {"norm", "green"}
        Axial strain measure.
    curvature : {"gerstmayr", "exact"}
        Bending strain measure.
    n_gauss_axial, n_gauss_bending : int
        Gauss points per element.  The energy integrands are rational in x; with the
        default 5 points (exact for degree 9; Exudyn's ANCFCable2D, by default, integrates
        the axial term at order 9 (5 points) and bending at order 5 (3 points; its
        ``useReducedOrderIntegration``): ``n_gauss_bending=3`` compares one to one, as
        reports/bench_simulate.py does), raising either
        order changes Q by round-off only for elements of a mesh fine enough to be
        accurate (tests/ancf_core/test_elements.py).  ``n_gauss_axial=2`` is selective
        reduced integration: free of membrane locking for slender beams, but with a
        zero-energy axial mode (uniform slope stretch, nodes fixed) wherever a slope is
        not held, so use it only for clamped beams.

    References
    ----------
    Yoo, Dmitrochenko, Park, Moon, eq. 1-2 (shape functions, mass matrix, gravity).
    Gerstmayr, Irschik, J. Sound Vib. 318 (2008) 461-487 (curvature measure).
    """

    axial: AxialStrain = "norm"
    curvature: Curvature = "gerstmayr"
    n_gauss_axial: int = 5
    n_gauss_bending: int = 5

    name = "beam2d"
    dim = 2
    n_nodes = 2
    node_dof_names = ("rx", "ry", "drx", "dry")
    param_names = ("l", "EA", "EI")

    def __post_init__(self) -> None:
        check_measures("Beam2D", self.axial, self.curvature)
        GaussRule(self.n_gauss_axial)
        GaussRule(self.n_gauss_bending)

    def cache_tag(self) -> str:
        return (
            f"beam2d_{self.axial}_{self.curvature}"
            f"_{self.n_gauss_axial}_{self.n_gauss_bending}"
        )

    # ---------------------------------------------------------------- symbolic
    @staticmethod
    def _derivative(e: ca.SX, x: float, l: ca.SX, order: int) -> ca.SX:
        s = scaled_hermite(x, l, order)
        return sum(s[k] * e[2 * k : 2 * k + 2] for k in range(4))

    def strain_terms(self, e: ca.SX, params: ca.SX) -> list[tuple[ca.SX, ca.SX]]:
        """Axial strains and signed curvatures at the Gauss points (strains.py)."""
        l, EA, EI = params[0], params[1], params[2]
        return line_strain_terms(
            lambda x, order: self._derivative(e, x, l, order),
            l,
            EA,
            EI,
            self.axial,
            self.curvature,
            self.n_gauss_axial,
            self.n_gauss_bending,
        )

    def strain_energy(self, e: ca.SX, params: ca.SX) -> ca.SX:
        return energy_of_terms(self.strain_terms(e, params))

    # ----------------------------------------------------------------- numeric
    def shape_matrix(self, x: float, l: float) -> NDArray[np.float64]:
        s = scaled_hermite(x, l, 0)
        return np.hstack([sk * np.eye(2) for sk in s])

    def mass_matrix(
        self, params: NDArray[np.float64], density: float
    ) -> NDArray[np.float64]:
        """Return mu int S^T S dp, the paper's mu l / 420 [...] (eq. 2) [kg, kg m, kg m^2]."""
        l = float(params[0])
        # S^T S is a degree-6 polynomial: 4 Gauss points integrate it exactly.
        xs, ws = GaussRule(4).points_weights
        M = sum(
            w * self.shape_matrix(x, l).T @ self.shape_matrix(x, l)
            for x, w in zip(xs, ws, strict=True)
        )
        return density * l * M

    def gravity_force(
        self, params: NDArray[np.float64], density: float, g: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Return mu int S^T g dp (paper, eq. 2) [N, N m]."""
        l = float(params[0])
        xs, ws = GaussRule(2).points_weights
        S = sum(w * self.shape_matrix(x, l) for x, w in zip(xs, ws, strict=True))
        return density * l * S.T @ np.asarray(g, dtype=float)
