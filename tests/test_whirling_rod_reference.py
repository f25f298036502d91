"""The whirling-rod reference (tests/whirling_rod_reference.py) against analytic limits.

* Kolodner (1955), REFERENCES.md: the inextensible, perfectly flexible chain bifurcates
  at omega_n = (j0_n / 2) sqrt(g / L), j0_n the zeros of J0 (scipy.special.jn_zeros):
  the rod's omega_n tend to it as EI -> 0, at first order in EI with a pinned top, at
  order sqrt(EI) with a clamped one (the slope's boundary layer of width
  sqrt(EI / (mu g L))).
* The rigid uniform rod pinned at the top (EI -> inf) is a conical pendulum: the moments
  about the pivot of gravity, m g (L/2) sin a, and of the centrifugal force,
  int mu omega^2 (s sin a)(s cos a) ds = m omega^2 L^2 sin a cos a / 3, balance at
  cos a = 3 g / (2 omega^2 L); it leaves the axis at omega^2 = 3 g / (2 L).
* A supercritical pitchfork: the free-end radius grows as sqrt(omega - omega_1) near the
  branch point (normal form), so 4x the distance gives 2x the radius.
"""

import math

import numpy as np
import pytest
from scipy.special import jn_zeros

from whirling_rod_reference import Rod, linear_omegas, whirling_shape

G = 9.81


def rod(ei: float, ea: float, top: str = "pinned") -> Rod:
    """Rod of L = 1 m, mu = 1 kg/m with EI = ei mu g L^3 and EA = ea mu g L."""
    return Rod(length=1.0, mu=1.0, EA=ea * G, EI=ei * G, gravity=G, top=top)


def test_omegas_tend_to_kolodner_at_first_order_in_ei():
    """EA / (mu g L) = 1e9 (extension 1e-9), EI / (mu g L^3) = 1e-5, 1e-6, 1e-7:
    pinned, the relative error from Kolodner falls by 10 per decade (first order in EI;
    measured 7.8-9.9 per decade, > 7 asserted) and is below 1e-4 at 1e-7 (measured
    7.2e-5, mode 3); clamped, mode 1 falls by sqrt(10) = 3.16 per decade (measured
    3.17-3.19, [2.8, 3.6] asserted) and all three are below 3e-4 at 1e-7 (measured
    2.3e-4)."""
    kolodner = 0.5 * jn_zeros(0, 3) * math.sqrt(G)
    decades = (1e-5, 1e-6, 1e-7)
    errors = np.array(
        [np.abs(linear_omegas(rod(ei, 1e9)) / kolodner - 1) for ei in decades]
    )
    assert np.all(errors[-1] < 1e-4)
    assert np.all(errors[:-1] / errors[1:] > 7)
    assert np.all(linear_omegas(rod(1e-5, 1e9)) > kolodner)  # bending stiffens
    clamped = np.array(
        [
            np.abs(linear_omegas(rod(ei, 1e9, "clamped")) / kolodner - 1)
            for ei in decades
        ]
    )
    assert np.all(clamped[-1] < 3e-4)
    ratio = clamped[:-1, 0] / clamped[1:, 0]
    assert np.all((2.8 < ratio) & (ratio < 3.6))


def test_stiff_rod_is_the_rigid_conical_pendulum():
    """EI / (mu g L^3) = 1e4, EA / (mu g L) = 1e9: omega_1 = sqrt(3 g / (2 L)) and, at
    omega = 2 sqrt(g / L), cos a = 3/8, free-end radius L sin a = sqrt(55/64) L, depth
    3/8 L, top tension m sqrt(g^2 + (omega^2 L sin(a) / 2)^2) (the centre of mass at
    L/2 turns on radius L sin(a) / 2).  The rod bends by O(mu g L^3 / EI) = 1e-4; the
    measured departures are below 2e-7, rtol 1e-5."""
    stiff = rod(1e4, 1e9)
    np.testing.assert_allclose(linear_omegas(stiff, 1), [math.sqrt(1.5 * G)], rtol=1e-5)
    omega = 2.0 * math.sqrt(G)
    shape = whirling_shape(stiff, omega)
    sin_a = math.sqrt(55.0 / 64.0)
    np.testing.assert_allclose(shape["free_end_radius"], sin_a, rtol=1e-5)
    np.testing.assert_allclose(shape["free_end_depth"], 3.0 / 8.0, rtol=1e-5)
    np.testing.assert_allclose(
        shape["top_tension"], math.hypot(G, omega**2 * sin_a / 2), rtol=1e-5
    )


def test_branch_is_a_supercritical_pitchfork_at_the_linear_omega1():
    """The study's chain (EI / (mu g L^3) = 1e-4, EA / (mu g L) = 1e4): the nonlinear
    solution exists just above the linear omega_1 and its radius doubles when the
    distance to omega_1 is multiplied by 4 (sqrt law; measured ratio 1.999, rtol 1 %).
    """
    chain = rod(1e-4, 1e4)
    omega1 = linear_omegas(chain, 1)[0]
    r1, r4 = (
        whirling_shape(chain, omega1 * (1 + eps))["free_end_radius"]
        for eps in (1e-4, 4e-4)
    )
    assert 0 < r1 < 0.05
    np.testing.assert_allclose(r4 / r1, 2.0, rtol=1e-2)


def test_solution_is_converged_in_the_tolerance():
    """The reference's own tolerance: solve_bvp tol 1e-8 vs 1e-9 agree to 1e-8 for the
    radius at 2 sqrt(g / L), tol 1e-6 vs 1e-8 to 1e-8 for omega_1..3 (measured 3.3e-9):
    three decades below the benchmark's 1e-5 target."""
    chain = rod(1e-4, 1e4)
    np.testing.assert_allclose(
        linear_omegas(chain, 3, tol=1e-6), linear_omegas(chain, 3, tol=1e-8), rtol=1e-8
    )
    omega = 2.0 * math.sqrt(G)
    np.testing.assert_allclose(
        whirling_shape(chain, omega, tol=1e-8)["free_end_radius"],
        whirling_shape(chain, omega, tol=1e-9)["free_end_radius"],
        rtol=1e-8,
    )


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: Rod(1.0, 1.0, 1.0, -1.0), "EI"),
        (lambda: Rod(1.0, 1.0, float("nan"), 1.0), "EA"),
        (lambda: Rod(1.0, 1.0, 1.0, 1.0, top="free"), "top"),
        (lambda: linear_omegas(rod(1e-4, 1e4), 0), "count"),
        (lambda: whirling_shape(rod(1e-4, 1e4), 1.0), "not above omega_1"),
        (lambda: whirling_shape(rod(1e-4, 1e4), float("inf")), "omega"),
    ],
)
def test_bad_input_is_refused(make, match):
    with pytest.raises(ValueError, match=match):
        make()
