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
(the cable's Kelvin-Voigt strains) therefore damps the rate of the magnitude |k| (zero
for every rigid motion), with the same energy EI |k|^2, wherever the element bends by
more than ``STRAIGHT_ANGLE``; towards a straight configuration it blends smoothly into
the vector rate, so that about a straight, stress-free cable the damping is still eta K0
(modal damping zeta_k = eta omega_k / 2).  The blend is not a choice of convenience: a
dissipation that is continuous in q and objective cannot damp the bending of a straight
cable without torsion at first order (the rigid rotation about the axis of a cable bent
by epsilon delta has velocity epsilon W delta, so D(q0) W delta = 0 for every bending
shape delta in the limit).  Consequences: planar motions are damped exactly as by the
vector rate (k stays normal to the plane, d|k|/dt = |dk/dt|); once curved, the rate at
which the bending plane turns about the tangent is not damped (a rigid whirl of a bent
shape must not be, and a torsion-free cable cannot tell it from deformation).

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


#: |k| l [rad] below which a spatial curvature is blended towards the vector rate: far
#: above the round-off of a straight element's r'' (~1e-15 relative), small against the
#: bending a simulation resolves, large enough that the blend is smooth on Newton's
#: scale (a switch at 1e-8 made the helicoseir's compiled step stall where the chain
#: leaves the straight state).  Below it the rate of rigid rotation is damped by at most
#: the weight w of the vector term, i.e. |omega x k| < omega STRAIGHT_ANGLE / l.
STRAIGHT_ANGLE = 1e-3


def objective_bending_strains(k: ca.SX, l: ca.SX) -> list[tuple[ca.SX, ca.SX]]:
    """Return [(k, w), (|k|, 1 - w)]: strains with weights of the bending coefficient.

    w = (1 - u)^3 for u = |k|^2 l^2 / STRAIGHT_ANGLE^2 < 1, else 0 (C^2 in k).  The
    energy is w |k|^2 + (1 - w) |k|^2 = |k|^2 exactly; the dissipation is
    (k^ . dk/dt)^2 + w |dk/dt - (k^ . dk/dt) k^|^2 (k^ = k / |k|): the full rate in any
    planar motion (dk/dt parallel to k), the rate of |k| alone, which vanishes for rigid
    motions, once the element bends by more than STRAIGHT_ANGLE, and the full vector
    rate about a straight cable (w = 1: eta K0).  The square root sees only a guarded
    argument, so derivatives stay finite at k = 0 (where its weight is 0).
    """
    kk = ca.dot(k, k)
    u = kk * l**2 / STRAIGHT_ANGLE**2
    w = ca.if_else(u < 1, (1 - u) ** 3, 0)
    nonzero = kk > 0
    magnitude = ca.if_else(nonzero, ca.sqrt(ca.if_else(nonzero, kk, 1)), 0)
    return [(k, w), (magnitude, 1 - w)]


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
    objective : bool -- write a spatial curvature vector as the two weighted strains
        of :func:`objective_bending_strains` (same U, rates invariant under rigid motion
        once curved; for Kelvin-Voigt damping; the coefficients then depend on e).  A
        planar curvature is a scalar invariant already.
    """
    terms = []
    xs, ws = GaussRule(n_gauss_axial).points_weights
    for x, w in zip(xs, ws, strict=True):
        terms.append((axial_strain(derivative(x, 1), axial), EA * w * l))
    xs, ws = GaussRule(n_gauss_bending).points_weights
    for x, w in zip(xs, ws, strict=True):
        k = curvature_vector(derivative(x, 1), derivative(x, 2), curvature)
        if objective and k.shape[0] == 3:
            terms += [(s, EI * w * l * f) for s, f in objective_bending_strains(k, l)]
        else:
            terms.append((k, EI * w * l))
    return terms


def energy_of_terms(terms: list[tuple[ca.SX, ca.SX]]) -> ca.SX:
    """Return U = 1/2 sum c |strain|^2 of (strain, coefficient) pairs [J]."""
    return sum(0.5 * c * ca.dot(s, s) for s, c in terms)
