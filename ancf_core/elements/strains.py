"""Strain measures of Hermite line elements (the planar beam and the spatial cable).

This module owns the axial strain and the bending strain (curvature) written from the
centerline derivatives r' (``d1``) and r'' (``d2``), in the plane and in space, and the
list of (strain, coefficient) pairs at the Gauss points from which a line element's
strain energy U = 1/2 sum c |strain|^2 and its Kelvin-Voigt damping are both built
(:meth:`~ancf_core.elements.base.AbstractElement.strain_terms`).  It does not know any
element's coordinates: the caller passes a function giving r' and r'' at x = p / l.

Measures (option names shared by :class:`~ancf_core.elements.beam2d.Beam2D` and
:class:`~ancf_core.elements.cable3d.Cable3D`, so that a planar deformation of the cable
gives the planar beam's energy exactly):

* axial ``"norm"``: eps = |r'| - 1; ``"green"``: eps = (|r'|^2 - 1) / 2.
* curvature ``"gerstmayr"``: k = (r' x r'') / |r'|^2 (Gerstmayr and Irschik 2008, as
  Exudyn's ANCFCable2D and ANCFCable); ``"exact"``: the geometric curvature
  k = (r' x r'') / |r'|^3.  In the plane r' x r'' is the scalar e3 . (r' x r'') (signed
  curvature), in space a vector with |k| the curvature.

Strain-rate damping needs strains that a rigid motion leaves unchanged.  The axial
strain and the planar (signed) curvature are such scalars; the spatial curvature vector
k is not: it turns with the body (dk/dt = omega x k under a rigid rotation), so its rate
resists the rigid rotation of a curved cable.  ``line_strain_terms(objective=True)``
(the cable's Kelvin-Voigt strains) therefore writes the spatial bending strain as its
magnitude |k|, whose rate k . dk/dt / |k| vanishes for every rigid motion, with the same
energy EI |k|^2.  At a straight configuration (|k| l below ``STRAIGHT_ANGLE``) it keeps
the vector k instead, so that about a straight, stress-free cable the damping is still
eta K0 (modal damping zeta_k = eta omega_k / 2).  The switch is not a choice of
convenience: a dissipation that is continuous in q and objective cannot damp the bending
of a straight cable without torsion at first order (the rigid rotation about the axis of
a cable bent by epsilon delta has velocity epsilon W delta, so D(q0) W delta = 0 for
every bending shape delta in the limit).  Consequences: planar motions are damped
exactly as before (k stays normal to the plane, d|k|/dt = |dk/dt|); the rate at which
the bending plane turns about the tangent is not damped (a rigid whirl of a bent shape
must not be, and a torsion-free cable cannot tell it from deformation).

References
----------
Gerstmayr, Irschik, J. Sound Vib. 318 (2008) 461-487 (curvature measure).
Truesdell, Noll, The Non-Linear Field Theories of Mechanics, sec. 19 (objectivity).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

import casadi as ca

from ancf_core.elements.base import GaussRule

AxialStrain = Literal["norm", "green"]
Curvature = Literal["gerstmayr", "exact"]

AXIAL_STRAINS: tuple[str, ...] = ("norm", "green")
CURVATURES: tuple[str, ...] = ("gerstmayr", "exact")


def check_measures(owner: str, axial: str, curvature: str) -> None:
    """Raise ValueError naming ``owner`` if ``axial`` or ``curvature`` is unknown."""
    if axial not in AXIAL_STRAINS:
        raise ValueError(f"{owner}: axial must be 'norm' or 'green', got {axial!r}")
    if curvature not in CURVATURES:
        raise ValueError(
            f"{owner}: curvature must be 'gerstmayr' or 'exact', got {curvature!r}"
        )


def _cross(d1: ca.SX, d2: ca.SX) -> ca.SX:
    """Return r' x r'': the scalar e3 . (r' x r'') in the plane, the vector in space."""
    if d1.shape[0] == 2:
        return d1[0] * d2[1] - d1[1] * d2[0]
    return ca.cross(d1, d2)


def axial_strain(d1: ca.SX, axial: str) -> ca.SX:
    """Return the axial strain from r' (any dimension) for the ``axial`` measure."""
    n2 = ca.dot(d1, d1)
    return ca.sqrt(n2) - 1 if axial == "norm" else 0.5 * (n2 - 1)


def curvature_vector(d1: ca.SX, d2: ca.SX, curvature: str) -> ca.SX:
    """Return k = (r' x r'') / |r'|^(2 or 3): scalar in the plane, 3-vector in space.

    U uses |k|^2, no square root of |r' x r''|: smooth at zero curvature, so straight
    configurations and inflection points are regular.
    """
    n2 = ca.dot(d1, d1)
    return _cross(d1, d2) / (n2 if curvature == "gerstmayr" else n2**1.5)


#: |k| l below which a spatial curvature counts as straight [rad]: far above the
#: round-off of a straight element's r'' (~1e-15 relative), far below any bending a
#: simulation resolves; below it the damping is the non-objective vector rate, whose
#: rigid-rotation force is then at most omega x k, i.e. 1e-8 of omega / l.
STRAIGHT_ANGLE = 1e-8


def objective_bending_strains(k: ca.SX, l: ca.SX) -> list[ca.SX]:
    """Return strains (|k|, k_straight) with |k|^2 + |k_straight|^2 = |k|^2 exactly.

    Curved (|k| l > ``STRAIGHT_ANGLE``): |k| and a zero vector, the rate of |k| vanishes
    for rigid motions.  Straight: 0 and k, so the damping about a straight cable is the
    full eta EI |dk/dt|^2 (module docstring).  The square root sees only its curved
    branch (a guarded argument), so its derivatives are finite everywhere.
    """
    kk = ca.dot(k, k)
    curved = kk * l**2 > STRAIGHT_ANGLE**2
    magnitude = ca.if_else(curved, ca.sqrt(ca.if_else(curved, kk, 1)), 0)
    return [magnitude, ca.if_else(curved, 0, 1) * k]


def line_strain_terms(
    derivative: Callable[[float, int], ca.SX],
    l: ca.SX,
    EA: ca.SX,
    EI: ca.SX,
    axial: str,
    curvature: str,
    n_gauss_axial: int,
    n_gauss_bending: int,
    objective: bool = False,
) -> list[tuple[ca.SX, ca.SX]]:
    """Return the (strain, coefficient) pairs of a Hermite line element.

    Axial strains at ``n_gauss_axial`` points with c = EA w l, then curvatures at
    ``n_gauss_bending`` points with c = EI w l (w the Gauss weights on [0, 1]), so that
    U = 1/2 sum c |strain|^2 = 1/2 int EA eps^2 + EI |k|^2 dp by Gauss quadrature.

    Parameters
    ----------
    derivative : callable (x, order) -> SX -- d^order r / dp^order at x = p / l
    l, EA, EI : SX -- length [m], axial [N] and bending [N m2] stiffness
    axial, curvature : str -- measures, see the module docstring
    n_gauss_axial, n_gauss_bending : int -- Gauss points per element
    objective : bool -- write a spatial curvature vector as the two strains of
        :func:`objective_bending_strains` (same U, rates invariant under rigid motion;
        for Kelvin-Voigt damping).  A planar curvature is a scalar invariant already.
    """
    terms = []
    xs, ws = GaussRule(n_gauss_axial).points_weights
    for x, w in zip(xs, ws, strict=True):
        terms.append((axial_strain(derivative(x, 1), axial), EA * w * l))
    xs, ws = GaussRule(n_gauss_bending).points_weights
    for x, w in zip(xs, ws, strict=True):
        k = curvature_vector(derivative(x, 1), derivative(x, 2), curvature)
        if objective and k.shape[0] == 3:
            terms += [(s, EI * w * l) for s in objective_bending_strains(k, l)]
        else:
            terms.append((k, EI * w * l))
    return terms


def energy_of_terms(terms: list[tuple[ca.SX, ca.SX]]) -> ca.SX:
    """Return U = 1/2 sum c |strain|^2 of (strain, coefficient) pairs [J]."""
    return sum(0.5 * c * ca.dot(s, s) for s, c in terms)
