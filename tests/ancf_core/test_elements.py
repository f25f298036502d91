"""Element properties of the 2D ANCF beam (and the shared Hermite tables).

References: the paper's eq. 1-2 (shape functions, mass matrix mu l / 420 [...], generalized
gravity); rigid-body invariance and AD Jacobian checks are exact properties.
"""

import numpy as np
import pytest

from ancf_core.elements.beam2d import Beam2D
from ancf_core.elements.hermite import hermite, scaled_hermite

BEAMS = [
    Beam2D(),
    Beam2D(curvature="exact"),
    Beam2D(axial="green"),
    Beam2D(n_gauss_axial=2),
]
IDS = ["gerstmayr-norm", "exact-norm", "gerstmayr-green", "reduced-axial"]
PARAMS = np.array([0.3, 1e4, 2.0])  # l [m], EA [N], EI [N m2]


def rotation(phi):
    c, s = np.cos(phi), np.sin(phi)
    return np.array([[c, -s], [s, c]])


def straight(l, R=np.eye(2), offset=(0.0, 0.0)):
    t = R @ np.array([1.0, 0.0])
    o = np.asarray(offset)
    return np.concatenate([o, t, o + l * t, t])


def bent(l, rng):
    """A deformed element: circular arc of curvature ~1/l with stretch and noise."""
    e = straight(l)
    e = e + rng.normal(scale=0.05 * l, size=8) * np.array([1, 1, 1 / l, 1 / l] * 2)
    return e


def test_hermite_nodality_and_partition_of_unity():
    """h1(0) = 1, h3(1) = 1, slope functions vanish at the nodes; s1 + s3 = 1."""
    h0, h1 = hermite(0.0), hermite(1.0)
    np.testing.assert_allclose(h0, [1, 0, 0, 0], atol=1e-15)
    np.testing.assert_allclose(h1, [0, 0, 1, 0], atol=1e-15)
    d0, d1 = hermite(0.0, 1), hermite(1.0, 1)
    np.testing.assert_allclose(d0, [0, 1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(d1, [0, 0, 0, 1], atol=1e-15)
    x = np.linspace(0, 1, 7)
    s = scaled_hermite(x, 0.7)
    np.testing.assert_allclose(s[0] + s[2], 1.0, atol=1e-15)


def test_mass_matrix_is_the_papers():
    """M = mu l / 420 [156 22l 54 -13l; 22l 4l^2 13l -3l^2; ...] (x) I2, paper eq. 2."""
    l, mu = 0.37, 2.5
    blk = np.array([
        [156, 22 * l, 54, -13 * l],
        [22 * l, 4 * l**2, 13 * l, -3 * l**2],
        [54, 13 * l, 156, -22 * l],
        [-13 * l, -3 * l**2, -22 * l, 4 * l**2],
    ])
    expected = mu * l / 420 * np.kron(blk, np.eye(2))
    M = Beam2D().mass_matrix(np.array([l, 1.0, 1.0]), mu)
    np.testing.assert_allclose(M, expected, rtol=1e-14, atol=1e-16)


def test_mass_symmetric_positive_definite_total_mass():
    l, mu = 0.37, 2.5
    M = Beam2D().mass_matrix(np.array([l, 1.0, 1.0]), mu)
    np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-15)
    assert np.linalg.eigvalsh(M).min() > 0
    tx = straight(l) - straight(l, offset=(-1.0, 0.0))  # unit rigid translation in x
    np.testing.assert_allclose(tx @ M @ tx, mu * l, rtol=1e-14)


def test_gravity_is_the_papers():
    """Q^g = (mu g l/2, mu g l^2/12, mu g l/2, -mu g l^2/12), paper eq. 2."""
    l, mu, g = 0.37, 2.5, np.array([0.0, -9.81])
    Qg = Beam2D().gravity_force(np.array([l, 1.0, 1.0]), mu, g)
    expected = np.concatenate([mu * g * l / 2, mu * g * l**2 / 12, mu * g * l / 2,
                               -mu * g * l**2 / 12])
    np.testing.assert_allclose(Qg, expected, rtol=1e-14, atol=1e-16)


@pytest.mark.parametrize("element", BEAMS, ids=IDS)
@pytest.mark.parametrize("phi", [0.0, 0.7, -2.4])
def test_rigid_motion_gives_zero_force(element, phi):
    """U and Q vanish for any rigid rotation plus translation (objectivity)."""
    l = PARAMS[0]
    e = straight(l, rotation(phi), offset=(0.3, -1.2))
    k = element.kernels
    U = float(k.energy(e, PARAMS))
    Q = np.asarray(k.force(e, PARAMS)).ravel()
    # round-off of sqrt(|r'|^2) - 1 ~ 1e-16 times EA = 1e4 gives force ~ 1e-12
    assert abs(U) < 1e-20
    np.testing.assert_allclose(Q, 0.0, atol=1e-10)


@pytest.mark.parametrize("element", BEAMS, ids=IDS)
def test_jacobian_matches_central_differences(element):
    rng = np.random.default_rng(7)
    l = PARAMS[0]
    k = element.kernels
    for _ in range(3):
        e = bent(l, rng)
        K = np.asarray(k.tangent(e, PARAMS))
        np.testing.assert_allclose(K, K.T, rtol=1e-12, atol=1e-9 * abs(K).max())
        h = 1e-6
        Kfd = np.column_stack([
            (np.asarray(k.force(e + h * d, PARAMS)) - np.asarray(k.force(e - h * d, PARAMS))
             ).ravel() / (2 * h)
            for d in np.eye(8)
        ])
        # central differences: truncation O(h^2) ~ 1e-12 times the third derivative scale
        np.testing.assert_allclose(K, Kfd, rtol=1e-6, atol=1e-6 * abs(K).max())


@pytest.mark.parametrize("curvature", ["gerstmayr", "exact"])
@pytest.mark.parametrize("axial", ["norm", "green"])
def test_higher_quadrature_changes_force_only_at_roundoff(curvature, axial):
    """The default 5-point rules are converged: 7 and 9 points change Q by < 1e-8 rel.

    With Green's strain and either curvature the integrands are polynomial up to terms of
    relative size (strain)^2, so the change is round-off (6e-12: EA = 1e7 times eps_machine cancellation); the norm strain
    |r'| - 1 adds a sqrt whose series terms of degree 11 the 5-point rule misses by
    about (strain)^2 ~ 1e-9 relative here, a thousandth of the 32-element
    discretization error.

    The configuration is an element of the k = 10 cantilever elastica meshed with 16
    elements (curvature ~ 2.5/L over l = L/16), perturbed by 1e-5 l (axial strains of
    1e-5, ten times the elastica's P / EA = 1e-6).
    """
    rng = np.random.default_rng(3)
    l = 1.0 / 16
    kappa = 2.5
    th = kappa * np.array([0.0, l])
    r0 = np.zeros(2)
    rl = np.array([np.sin(th[1]), 1 - np.cos(th[1])]) / kappa
    e = np.concatenate([r0, [np.cos(th[0]), np.sin(th[0])], rl, [np.cos(th[1]), np.sin(th[1])]])
    e = e + rng.normal(scale=1e-5 * l, size=8)
    params = np.array([l, 1e7, 1.0])
    Q5 = np.asarray(Beam2D(axial, curvature).kernels.force(e, params)).ravel()
    for n in (7, 9):
        Qn = np.asarray(Beam2D(axial, curvature, n, n).kernels.force(e, params)).ravel()
        tol = 1e-10 if axial == "green" else 1e-8
        np.testing.assert_allclose(Qn, Q5, rtol=0, atol=tol * abs(Q5).max())


def test_bad_options_are_refused():
    with pytest.raises(ValueError, match="axial"):
        Beam2D(axial="bogus")
    with pytest.raises(ValueError, match="curvature"):
        Beam2D(curvature="bogus")
    with pytest.raises(ValueError, match="positive integer"):
        Beam2D(n_gauss_axial=0)
