"""Element-level checks of the spatial ANCF elements (cable, thin beam with twist).

Every element in ELEMENTS passes the same contract checks (STYLE.md section 6): Hermite
nodality, shape functions summing to one, zero energy and force under rigid motions, a
symmetric positive definite mass matrix of total mass mu l, quadrature convergence, and
generated Jacobians against central differences at seeded random states.  Then the
elements' own physics: the cable and the thin beam reduce to the planar beam in a plane,
and the thin beam with equal bending stiffnesses reduces to the cable.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ancf_core.elements.beam2d import Beam2D
from ancf_core.elements.beam3d import Beam3D
from ancf_core.elements.cable3d import Cable3D

L_EL = 0.4  # element length [m]
MU = 2.5  # mass per length [kg m-1]

# (element, parameter row in param_names order)
ELEMENTS = [
    pytest.param(Cable3D(), np.array([L_EL, 1e4, 2.0]), id="cable3d"),
    pytest.param(
        Cable3D(axial="green", curvature="exact"),
        np.array([L_EL, 1e4, 2.0]),
        id="cable3d-green-exact",
    ),
    pytest.param(Beam3D(), np.array([L_EL, 1e4, 2.0, 0.5, 0.7, 1e-3]), id="beam3d"),
    pytest.param(
        Beam3D(t0=(0.0, 0.0, 1.0), n0=(1.0, 0.0, 0.0)),
        np.array([L_EL, 1e4, 2.0, 0.5, 0.7, 1e-3]),
        id="beam3d-z",
    ),
]


def straight_element(el, direction=(1.0, 0.0, 0.0)):
    """Return coordinates of a straight, unstretched element along ``direction``."""
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    return np.concatenate(
        [el.node_on_line(np.zeros(3), d), el.node_on_line(L_EL * d, d)]
    )


def reference_direction(el):
    return np.asarray(getattr(el, "t0", (1.0, 0.0, 0.0)), float)


def perturbed(el, rng, scale=0.05):
    """Return a seeded, moderately deformed state about the straight reference."""
    e = straight_element(el, reference_direction(el))
    return e + scale * rng.standard_normal(e.size)


def rigidly_moved(el, e, R, c):
    """Apply x -> R x + c to positions, R to slopes; twist angles unchanged."""
    out = e.copy()
    k = el.n_node_dof
    for node in range(2):
        o = node * k
        out[o : o + 3] = R @ e[o : o + 3] + c
        out[o + 3 : o + 6] = R @ e[o + 3 : o + 6]
    return out


def position_coefficient_columns(el, node, what):
    """Return the element coordinate indices of a node's position or slope."""
    k = el.n_node_dof
    return node * k + (np.arange(3) if what == "r" else 3 + np.arange(3))


@pytest.mark.parametrize(("el", "p"), ELEMENTS)
def test_hermite_nodality_and_partition_of_unity(el, p):
    # Source: cubic Hermite interpolation (paper eq. 1): S(0) picks r0, S(1) picks rl,
    # and the position functions s1 + s3 = 1.
    for x, node in ((0.0, 0), (1.0, 1)):
        S = el.shape_matrix(x, L_EL)
        expected = np.zeros_like(S)
        expected[:, position_coefficient_columns(el, node, "r")] = np.eye(3)
        np.testing.assert_allclose(S, expected, rtol=0, atol=1e-14)
    for x in np.linspace(0, 1, 7):
        S = el.shape_matrix(x, L_EL)
        cols = np.concatenate(
            [position_coefficient_columns(el, n, "r") for n in (0, 1)]
        )
        np.testing.assert_allclose(
            S[:, cols[:3]] + S[:, cols[3:]], np.eye(3), rtol=0, atol=1e-14
        )


@pytest.mark.parametrize(("el", "p"), ELEMENTS)
def test_rigid_motion_gives_zero_energy_and_force(el, p):
    # Source: frame indifference; a rigidly moved straight element is unstrained.
    rng = np.random.default_rng(1)
    k = el.kernels
    e = straight_element(el, reference_direction(el))
    scale = float(
        np.max(np.abs(np.asarray(k.tangent(e, p))))
    )  # stiffness scale [N m-1]
    for _ in range(3):
        R = Rotation.from_rotvec(2.5 * rng.standard_normal(3) / np.sqrt(3)).as_matrix()
        if reference_direction(el) @ R @ reference_direction(el) < -0.9:
            continue  # the thin beam's frame is undefined for a tangent reversal
        e2 = rigidly_moved(el, e, R, rng.standard_normal(3))
        if el.n_node_dof == 7:  # rigid twist of the whole beam
            e2[[6, 13]] = rng.uniform(-np.pi, np.pi)
        assert abs(float(k.energy(e2, p))) <= 1e-12 * scale * L_EL**2
        np.testing.assert_allclose(
            np.asarray(k.force(e2, p)).ravel(), 0.0, rtol=0, atol=1e-11 * scale * L_EL
        )


@pytest.mark.parametrize(("el", "p"), ELEMENTS)
def test_mass_matrix_symmetric_positive_definite_with_total_mass(el, p):
    # Source: M = mu int S^T S dp (paper eq. 2); a unit rigid translation u carries
    # kinetic energy 1/2 mu l |u|^2.
    M = el.mass_matrix(p, MU)
    np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-15 * np.abs(M).max())
    assert np.linalg.eigvalsh(M).min() > 0
    for u in np.eye(3):
        T = np.zeros(el.n_dof)
        for node in (0, 1):
            T[position_coefficient_columns(el, node, "r")] = u
        np.testing.assert_allclose(T @ M @ T, MU * L_EL, rtol=1e-13)
        g = el.gravity_force(p, MU, 9.81 * u)
        np.testing.assert_allclose(T @ g, MU * L_EL * 9.81, rtol=1e-13)


def with_gauss(el, n):
    """Return the same element with every quadrature order raised to n."""
    if isinstance(el, Cable3D):
        return Cable3D(el.axial, el.curvature, n, n)
    return Beam3D(el.t0, el.n0, n_gauss=n, n_gauss_axial=n)


@pytest.mark.parametrize(("el", "p"), ELEMENTS)
def test_higher_gauss_order_changes_force_at_round_off(el, p):
    # Source: Gauss quadrature of a smooth integrand converges exponentially.  The
    # integrands are polynomials times functions of |r'| (sqrt, 1/|r'|^4): near the
    # reference (strains and rotations ~1e-3 per element) 5 points are exact to
    # round-off; at a few degrees of rotation per element the non-polynomial part is
    # of relative size ~strain ~3e-3 and 5 points leave ~5e-5 of max|Q| (measured),
    # far below the discretization error of such a mesh.
    rng = np.random.default_rng(2)
    e = straight_element(el, reference_direction(el))
    e_small = e + 1e-3 * rng.standard_normal(el.n_dof)
    k = el.n_node_dof
    e_bent = e.copy()
    for node, rotvec in ((0, [0.0, 0.0, -2.0]), (1, [0.0, 3.0, 1.0])):
        R = Rotation.from_rotvec(np.deg2rad(rotvec)).as_matrix()
        e_bent[node * k + 3 : node * k + 6] = R @ e[node * k + 3 : node * k + 6]
    e_bent += 1e-3 * rng.standard_normal(el.n_dof)
    fine = with_gauss(el, 9).kernels.force
    # 1e-9 relative (small state): round-off of the large axial term EA = 1e4 against
    # bending 2; 1e-4 (bent state): the quadrature error stated above.
    for state, tol in ((e_small, 1e-9), (e_bent, 1e-4)):
        Q5 = np.asarray(el.kernels.force(state, p)).ravel()
        Q9 = np.asarray(fine(state, p)).ravel()
        np.testing.assert_allclose(Q5, Q9, rtol=0, atol=tol * np.abs(Q9).max())


@pytest.mark.parametrize(("el", "p"), ELEMENTS)
def test_generated_derivatives_against_central_differences(el, p):
    # Source: central differences, error O(h^2) ~ 1e-8 relative with h = 1e-5.
    rng = np.random.default_rng(3)
    k = el.kernels
    for _ in range(2):
        e = perturbed(el, rng)
        Q = np.asarray(k.force(e, p)).ravel()
        K = np.asarray(k.tangent(e, p))
        h = 1e-5
        Qfd = np.empty(el.n_dof)
        Kfd = np.empty((el.n_dof, el.n_dof))
        for i in range(el.n_dof):
            d = np.zeros(el.n_dof)
            d[i] = h
            Qfd[i] = (float(k.energy(e + d, p)) - float(k.energy(e - d, p))) / (2 * h)
            Kfd[:, i] = (
                np.asarray(k.force(e + d, p)).ravel()
                - np.asarray(k.force(e - d, p)).ravel()
            ) / (2 * h)
        # 1e-6 of the largest entry: truncation h^2 |d3Q| and cancellation 1e-16 |Q| / h.
        np.testing.assert_allclose(Q, Qfd, rtol=0, atol=1e-6 * np.abs(Q).max())
        np.testing.assert_allclose(K, Kfd, rtol=0, atol=1e-6 * np.abs(K).max())
        np.testing.assert_allclose(K, K.T, rtol=0, atol=1e-10 * np.abs(K).max())


def planar_to_spatial(el, e2d):
    """Embed a planar beam state (x-y plane) into a spatial element's coordinates."""
    e = np.zeros(el.n_dof)
    k = el.n_node_dof
    for node in range(2):
        e[node * k + np.array([0, 1, 3, 4])] = e2d[4 * node : 4 * node + 4]
    return e


@pytest.mark.parametrize(
    ("el", "p", "planar"),
    [
        (Cable3D(), [L_EL, 1e4, 2.0], Beam2D()),
        (
            Cable3D(axial="green", curvature="exact"),
            [L_EL, 1e4, 2.0],
            Beam2D(axial="green", curvature="exact"),
        ),
        # thin beam: planar bending in the x-y plane is bending about d3 (EI3 = 2)
        (Beam3D(), [L_EL, 1e4, 0.3, 2.0, 0.7, 1e-3], Beam2D()),
    ],
    ids=["cable3d", "cable3d-green-exact", "beam3d"],
)
def test_planar_states_reproduce_the_planar_beam(el, p, planar):
    # Source: the planar beam (Beam2D) with the same strain measures; for a state in the
    # x-y plane |r' x r''| is the planar cross product and the thin beam's base frame
    # does not twist, so energies and forces agree to round-off.
    rng = np.random.default_rng(4)
    p2 = [L_EL, 1e4, 2.0]
    for _ in range(3):
        e2d = np.array([0, 0, 1, 0, L_EL, 0, 1, 0]) + 0.2 * rng.standard_normal(8)
        e = planar_to_spatial(el, e2d)
        np.testing.assert_allclose(
            float(el.kernels.energy(e, p)),
            float(planar.kernels.energy(e2d, p2)),
            rtol=1e-12,
        )
        Q = np.asarray(el.kernels.force(e, p)).ravel()
        Q2 = np.asarray(planar.kernels.force(e2d, p2)).ravel()
        k = el.n_node_dof
        idx = np.concatenate([n * k + np.array([0, 1, 3, 4]) for n in range(2)])
        np.testing.assert_allclose(Q[idx], Q2, rtol=0, atol=1e-11 * np.abs(Q2).max())


def test_round_thin_beam_bending_equals_cable():
    # Source: for EI2 = EI3 the bending energy EI (kappa2^2 + kappa3^2) = EI |k|^2 does
    # not depend on the section frame; with GJ = 0 the thin beam is the cable, at any
    # twist angles.
    rng = np.random.default_rng(5)
    beam, cable = Beam3D(), Cable3D()
    for _ in range(3):
        e = perturbed(cable, rng, 0.15)
        e14 = np.insert(e, [6, 12], rng.uniform(-3, 3, 2))
        np.testing.assert_allclose(
            float(beam.kernels.energy(e14, [L_EL, 1e4, 2.0, 2.0, 0.0, 1e-3])),
            float(cable.kernels.energy(e, [L_EL, 1e4, 2.0])),
            rtol=1e-12,
        )


def test_quarter_twist_swaps_bending_stiffnesses():
    # Source: rotating the section by theta = pi/2 about t maps d2 -> d3, d3 -> -d2, so
    # a bent state with EI2, EI3 has the energy of the untwisted state with EI3, EI2.
    rng = np.random.default_rng(6)
    beam = Beam3D()
    for _ in range(2):
        e = perturbed(beam, rng, 0.15)
        e[[6, 13]] = 0.0
        et = e.copy()
        et[[6, 13]] = np.pi / 2
        np.testing.assert_allclose(
            float(beam.kernels.energy(et, [L_EL, 1e4, 2.0, 0.5, 0.7, 1e-3])),
            float(beam.kernels.energy(e, [L_EL, 1e4, 0.5, 2.0, 0.7, 1e-3])),
            rtol=1e-12,
        )


def test_twist_energy_of_uniform_torsion():
    # Source: uniform torsion of a straight beam, U = GJ (dtheta)^2 / (2 l).
    beam = Beam3D()
    e = straight_element(beam)
    e[13] = 0.3
    np.testing.assert_allclose(
        float(beam.kernels.energy(e, [L_EL, 1e4, 2, 0.5, 0.7, 1])),
        0.7 * 0.3**2 / (2 * L_EL),
        rtol=1e-13,
    )


@pytest.mark.parametrize(
    "bad",
    [
        lambda: Cable3D(axial="log"),
        lambda: Cable3D(curvature="frenet"),
        lambda: Cable3D(n_gauss_axial=0),
        lambda: Beam3D(t0=(0.0, 0.0, 0.0)),
        lambda: Beam3D(n0=(1.0, 0.0, 0.0)),
        lambda: Beam3D(n_gauss=0),
    ],
)
def test_bad_element_options_raise(bad):
    with pytest.raises(ValueError):
        bad()


def test_thin_beam_energy_is_objective_for_bent_states():
    # Source: frame indifference of the strain energy.  A rigid rotation R of a bent,
    # twisted element maps every section to R times itself; the nodal angles describing
    # the rotated sections are theta' = angle from the new nodal base director to R d2.
    # The energy must be unchanged (exactly: the element frame is built from nodal
    # directors and tangents by parallel transport, which commutes with R).
    import casadi as ca

    beam = Beam3D()
    p = [L_EL, 1e4, 1.0, 1.3, 0.7, 1e-3]
    rng = np.random.default_rng(8)

    def director(slope, theta):
        t, d = beam.nodal_director(ca.SX(ca.DM(slope)), ca.SX(theta))
        return np.array(ca.evalf(t)).ravel(), np.array(ca.evalf(d)).ravel()

    e = perturbed(beam, rng, 0.05)
    e[[6, 13]] = [0.3, -0.2]
    U0 = float(beam.kernels.energy(e, p))
    assert U0 > 1.0  # bent and twisted indeed
    for _ in range(3):
        R = Rotation.from_rotvec(2.5 * rng.standard_normal(3) / np.sqrt(3)).as_matrix()
        e2 = rigidly_moved(beam, e, R, rng.standard_normal(3))
        for o in (0, 7):
            _, d = director(e[o + 3 : o + 6], e[o + 6])
            t2, b2 = director(e2[o + 3 : o + 6], 0.0)
            e2[o + 6] = np.arctan2(np.cross(b2, R @ d) @ t2, b2 @ (R @ d))
        np.testing.assert_allclose(float(beam.kernels.energy(e2, p)), U0, rtol=1e-12)
