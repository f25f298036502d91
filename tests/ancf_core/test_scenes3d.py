"""Scene-level verification of the spatial cantilever (cables and thin beams).

References, each computed here: the inextensible elastica under a dead tip load (BVP
solved by shooting with SciPy; Mattiasson 1981 tabulates k = 1, 10, REFERENCES.md), the
planar cantilever scene (the 2D ANCF beam), clamped-free Euler-Bernoulli roots beta_n L
(REFERENCES.md) and the clamped-free shaft omega_n = (2n - 1) pi / (2L) sqrt(GJ / rhoIp).
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from scipy import integrate, optimize

from ancf_core.scene_analysis import modal_analysis, static_analysis
from ancf_core.scenes import get_scene
from ancf_core.solvers.static import solve_static

BETA_L = np.array(
    [1.8751040687, 4.6940911330, 7.8547574382, 10.9955407349]
)  # REFERENCES.md


@functools.cache
def elastica(k: float) -> tuple[float, float, float]:
    """Return (u/L, w/L, tip angle) of the inextensible cantilever elastica, k = PL^2/EI.

    theta'' = -k cos(theta) on s in [0, 1], theta(0) = 0, theta'(1) = 0 (moment free
    tip under a dead vertical load), x' = cos(theta), w' = sin(theta); shooting on
    theta'(0).
    """

    def run(c):
        sol = integrate.solve_ivp(
            lambda s, y: [y[1], -k * np.cos(y[0]), np.cos(y[0]), np.sin(y[0])],
            (0.0, 1.0),
            [0.0, c, 0.0, 0.0],
            rtol=1e-12,
            atol=1e-13,
        )
        return sol.y[:, -1]

    c = optimize.brentq(lambda c: run(c)[1], 0.0, k, xtol=1e-14)
    th, _, x, w = run(c)
    return 1.0 - x, w, th


def test_elastica_reference_reproduces_mattiasson_table():
    # Source: Mattiasson (1981) via REFERENCES.md, 5 significant digits.
    for k, u, w in ((1.0, 0.05643, 0.30172), (10.0, 0.55500, 0.81061)):
        ue, we, _ = elastica(k)
        np.testing.assert_allclose([ue, we], [u, w], rtol=0, atol=6e-6)


def outputs(ds):
    return np.array([float(ds.tip_u), float(ds.tip_w), float(ds.tip_angle)])


def test_cable_cantilever_reproduces_planar_cantilever():
    # Source: the planar cantilever scene (2D ANCF beam, identical strain measures); in
    # the x-y plane the cable's energy is the planar beam's, so the equilibria agree up
    # to the Newton tolerance (~1e-10 relative on the residual).
    common = {"tip_force": 10.0, "n_elements": 6}
    ref = outputs(static_analysis("cantilever", common, compiled=False))
    got = static_analysis(
        "cantilever3d", {**common, "element": "cable"}, compiled=False
    )
    np.testing.assert_allclose(outputs(got), ref, rtol=1e-8)
    assert abs(float(got.tip_v)) < 1e-12


@pytest.mark.parametrize("element", ["cable", "beam3d"])
def test_round_section_any_load_direction_gives_planar_elastica(element):
    # Source: elastica (above), k = 10.  A round section (EI_out = EI) is isotropic, so a
    # tip force in any direction bends the beam in the plane of the force.  16 elements:
    # discretization error ~1e-5 of L; EA L^2 / EI = 1e7 adds ~1e-6; so atol 5e-5 [L].
    ds = static_analysis(
        "cantilever3d",
        {
            "element": element,
            "tip_force": 10.0,
            "n_elements": 16,
            "EI_out": 1.0,
            "load_angle": 0.9,
            "GJ": 0.8,
        },
        compiled=False,
    )
    np.testing.assert_allclose(outputs(ds), elastica(10.0), rtol=0, atol=5e-5)
    assert abs(float(ds.tip_v)) < 1e-10


@pytest.mark.parametrize(
    ("load_angle", "EI", "EI_out", "force"),
    [
        (0.0, 22500.0, 1.0, 22500.0 * 3.0),  # stiff plane, k = 3 with EI
        (np.pi / 2, 22500.0, 1.0, 3.0),  # weak plane, k = 3 with EI_out
    ],
)
def test_flat_section_principal_axis_loads_give_the_elastica_of_that_axis(
    load_angle, EI, EI_out, force
):
    # Source: elastica with k = P L^2 / EI_axis = 3 for the loaded principal axis (the
    # strip of DESIGN.md: EI / EI_out = 22500).  The load is in a symmetry plane, so the
    # symmetric solution is followed exactly (tip_v = 0).  EA = 1e11 keeps the axial
    # strain P / EA below 1e-6 for the stiff-plane load; atol as above.
    ds = static_analysis(
        "cantilever3d",
        {
            "element": "beam3d",
            "tip_force": force,
            "n_elements": 16,
            "EI": EI,
            "EI_out": EI_out,
            "EA": 1e11,
            "GJ": 1e3,
            "load_angle": load_angle,
        },
        compiled=False,
    )
    np.testing.assert_allclose(outputs(ds), elastica(3.0), rtol=0, atol=5e-5)
    assert abs(float(ds.tip_v)) < 1e-9


def test_bending_frequencies_about_both_axes():
    # Sources: (a) clamped-free Euler-Bernoulli, omega_n = (beta_n L)^2 sqrt(EI / (mu
    # L^4)), about each principal axis (EI_out = 4 EI doubles the out-of-plane
    # frequencies); 16 cubic elements leave an O(h^4) discretization error of 1.5e-4 at
    # the fourth in-plane mode, hence rtol 2e-4.  (b) the planar cantilever scene on the same
    # mesh, which the in-plane modes must equal to solver round-off.
    ds = modal_analysis(
        "cantilever3d",
        {
            "element": "beam3d",
            "n_elements": 16,
            "EI_out": 4.0,
            "GJ": 1e4,
            "rhoIp": 1e-6,
        },
        count=6,
        compiled=False,
    )
    f0 = BETA_L**2 / (2 * np.pi)
    expected = np.sort(np.concatenate([f0, 2 * f0[:3]]))[:6]
    np.testing.assert_allclose(ds.frequency.values, expected, rtol=2e-4)
    planar = modal_analysis(
        "cantilever", {"n_elements": 16}, count=4, compiled=False
    ).frequency.values
    both = np.sort(np.concatenate([planar, 2 * planar[:3]]))[:6]
    np.testing.assert_allclose(ds.frequency.values, both, rtol=1e-9)


def torsion_frequencies(n_elements: int) -> np.ndarray:
    ds = modal_analysis(
        "cantilever3d",
        {
            "element": "beam3d",
            "n_elements": n_elements,
            "EI": 1e3,
            "EI_out": 1e3,
            "GJ": 1.0,
            "rhoIp": 1e-2,
        },
        count=2,
        compiled=False,
    )
    return 2 * np.pi * ds.frequency.values


def test_torsional_frequencies_of_clamped_free_shaft_and_their_convergence_order():
    # Source: omega_n = (2n - 1) (pi / 2L) sqrt(GJ / rhoIp) (REFERENCES.md); the bending
    # modes (EI = 1e3) lie far above.  The twist is interpolated linearly with a
    # consistent mass: the frequency error is O(h^2) (linear elements, Strang and Fix),
    # checked by the slope of log(error) vs log(h) over 4 meshes.
    exact = np.array([1, 3]) * np.pi / 2 * np.sqrt(1.0 / 1e-2)
    ns = np.array([4, 8, 16, 32])
    err = np.array([abs(torsion_frequencies(n)[0] / exact[0] - 1) for n in ns])
    slope = np.polyfit(np.log(1.0 / ns), np.log(err), 1)[0]
    assert 1.9 < slope < 2.1
    # 32 linear elements: relative error (omega h)^2 / 24 ~ 1e-4 (mode 1), 9e-4 (mode 2)
    np.testing.assert_allclose(torsion_frequencies(32), exact, rtol=1.2e-3)


@pytest.mark.parametrize(
    "values",
    [
        {"element": "rod"},
        {"element": "beam3d", "curvature": "exact"},
        {"EI_out": -1.0},
        {"axial_quadrature": "none"},
    ],
)
def test_bad_input_raises(values):
    with pytest.raises(ValueError):
        get_scene("cantilever3d").make(values, compiled=False)


@functools.cache
def lateral_torsional_coefficient() -> float:
    """Return gamma of the cantilever's critical tip load P = gamma sqrt(EI GJ) / L^2.

    Lateral-torsional buckling of a narrow cantilever strip loaded at the centroid of
    its free end (Timoshenko and Gere, Theory of Elastic Stability, sec. 6.3; gamma =
    4.013): with lam = P^2 L^4 / (EI GJ) the twist obeys phi'' + lam (1 - x)^2 phi = 0 on
    [0, 1], phi(0) = 0, phi'(1) = 0; shooting on lam.
    """

    def end_slope(lam):
        sol = integrate.solve_ivp(
            lambda x, y: [y[1], -lam * (1 - x) ** 2 * y[0]],
            (0.0, 1.0),
            [0.0, 1.0],
            rtol=1e-12,
            atol=1e-14,
        )
        return sol.y[1, -1]

    return float(np.sqrt(optimize.brentq(end_slope, 5.0, 30.0, xtol=1e-13)))


def lowest_tangent_eigenvalue(force: float, n_elements: int) -> float:
    sm = get_scene("cantilever3d").make(
        {
            "element": "beam3d",
            "EI": 22500.0,
            "EI_out": 1.0,
            "GJ": 1.0,
            "EA": 1e9,
            "n_elements": n_elements,
            "tip_force": force,
        },
        compiled=False,
    )
    res = solve_static(sm.model)
    return float(np.linalg.eigvalsh(sm.model.stiffness(res.q_full).toarray())[0])


def test_flat_strip_buckles_laterally_at_the_classical_load():
    # Source: lateral-torsional buckling (above), computed here; REFERENCES.md's strip
    # ratio EI / EI_out = 22500 makes the pre-buckling deflection negligible (P L^2 /
    # EI ~ 2e-4).  The loss of stability of the flat equilibrium is where the lowest
    # eigenvalue of the tangent at the static state crosses zero; interpolated between
    # 0.98 and 1.02 of the classical load.  This exercises the coupling of the twist and
    # the bending about the weak axis through the element frame.  16 elements:
    # discretization error ~1e-3 (measured 1.0008), so rtol 3e-3.
    gamma = lateral_torsional_coefficient()
    np.testing.assert_allclose(gamma, 4.013, rtol=1e-4)  # Timoshenko and Gere
    f = np.array([0.98, 1.02])
    lam = [lowest_tangent_eigenvalue(fi * gamma, 16) for fi in f]
    assert lam[0] > 0 > lam[1]
    crossing = f[0] - lam[0] * (f[1] - f[0]) / (lam[1] - lam[0])
    np.testing.assert_allclose(crossing, 1.0, rtol=3e-3)
