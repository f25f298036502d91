"""The Kirchhoff ANCF plate element, its structured meshes and the plate scenes.

References, each computed or cited here: rigid-motion invariance and the constant mass
(element contract, STYLE.md section 6); the membrane patch test (affine deformation,
exact Green strains); small-deflection beam theory P L^3 / (3 EI) for the strip (nu =
0); the inextensible elastica at k = 4 for the large-deflection strip (Sze, Liu, Lo
2004, section 3.1, tabulates W = 6.698, U = 3.286; REFERENCES.md); cantilevered square
plate frequencies from an independent Legendre-polynomial Ritz solution
(tests/plate_reference.py, and Leissa's published 3.49, 8.53 within their spread);
convergence orders in frequency against Navier's simply supported plate and the
Euler-Bernoulli beam modes (h^4, smooth solutions) and against the Ritz solution of the
clamped-free plate, whose corner singularity (Williams' exponent, computed in
tests/plate_reference.py) limits every conforming element to 2 Re lambda = 2.14 at nu =
0.3.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from plate_reference import (
    cantilever_beam_lambdas,
    cantilever_ritz,
    corner_exponent,
    simply_supported_lambdas,
)
from reference_solutions import elastica_tip as elastica  # elliptic integrals, SciPy
from scipy.spatial.transform import Rotation

from ancf_core.elements.plate import KirchhoffPlate
from ancf_core.model.constraints import NodeConstraint
from ancf_core.model.model import Model
from ancf_core.model.plate_mesh import (
    DEFAULT_PLATE,
    PlateProperties,
    edge_nodes,
    edge_weights,
    rectangular_mesh,
)
from ancf_core.scene_analysis import modal_analysis, static_analysis
from ancf_core.scenes import get_scene
from ancf_core.solvers.modal import solve_modes

A, B = 0.6, 0.4  # element size [m]
PARAMS = np.array([A, B, 2e9, 0.3, 0.01])  # a, b, E, nu, h
RHO_H = 7.0  # mass per area [kg m-2]


def flat_element(el=DEFAULT_PLATE):
    mesh = rectangular_mesh(A, B, 1, 1, PlateProperties(2e9, 0.3, 0.01), element=el)
    return mesh.nodes[mesh.connectivity[0]].ravel()


def affine(e, F, c):
    """Map positions by X -> F X + c and derivatives by F (an affine deformation)."""
    out = e.reshape(4, 4, 3).copy()
    out[:, 0] = out[:, 0] @ F.T + c
    out[:, 1:] = out[:, 1:] @ F.T
    return out.ravel()


def test_nodality_and_partition_of_unity():
    # Source: bicubic Hermite interpolation (paper eq. 5): S at a corner picks that
    # node's r, and the position functions sum to one everywhere.
    el = DEFAULT_PLATE
    for node, (x1, x2) in enumerate(((0, 0), (1, 0), (1, 1), (0, 1))):
        S = el.shape_matrix((x1, x2), (A, B))
        expected = np.zeros_like(S)
        expected[:, 12 * node : 12 * node + 3] = np.eye(3)
        np.testing.assert_allclose(S, expected, rtol=0, atol=1e-14)
    rng = np.random.default_rng(0)
    for x in rng.uniform(0, 1, (5, 2)):
        S = el.shape_matrix(tuple(x), (A, B))
        total = sum(S[:, 12 * k : 12 * k + 3] for k in range(4))
        np.testing.assert_allclose(total, np.eye(3), rtol=0, atol=1e-14)


def test_rigid_motion_gives_zero_energy_and_force():
    # Source: frame indifference: r_ij = 0 and r_i . r_j = delta_ij under a rigid motion.
    rng = np.random.default_rng(1)
    k = DEFAULT_PLATE.kernels
    e = flat_element()
    scale = float(np.abs(np.asarray(k.tangent(e, PARAMS))).max())
    for _ in range(3):
        R = Rotation.from_rotvec(rng.standard_normal(3)).as_matrix()
        e2 = affine(e, R, rng.standard_normal(3))
        assert abs(float(k.energy(e2, PARAMS))) <= 1e-12 * scale * A * B
        np.testing.assert_allclose(
            np.asarray(k.force(e2, PARAMS)).ravel(), 0.0, rtol=0, atol=1e-11 * scale * A
        )


def test_mass_matrix_symmetric_positive_definite_with_total_mass():
    # Source: M = rho h int S^T S dA; a unit rigid translation has mass rho h a b.
    el = DEFAULT_PLATE
    M = el.mass_matrix(PARAMS, RHO_H)
    np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-15 * np.abs(M).max())
    assert np.linalg.eigvalsh(M).min() > 0
    for u in np.eye(3):
        T = np.tile(np.r_[u, np.zeros(9)], 4)
        np.testing.assert_allclose(T @ M @ T, RHO_H * A * B, rtol=1e-13)
        np.testing.assert_allclose(
            T @ el.gravity_force(PARAMS, RHO_H, 9.81 * u),
            RHO_H * A * B * 9.81,
            rtol=1e-13,
        )


def moderately_deformed(rng):
    """An element bent by ~1 degree and strained by ~1e-3 (a fine mesh's element)."""
    return flat_element() + 2e-3 * rng.standard_normal(48) * np.tile(
        np.r_[A * np.ones(3), np.ones(9)], 4
    )


def test_higher_gauss_order_changes_force_at_round_off():
    # Source: Gauss quadrature of the membrane integrand (a degree-12 polynomial per
    # direction) and of the smooth bending integrand converges exponentially; at an
    # accurate mesh's element deformation 5 points per direction are converged.
    # 1e-8 relative: the quadrature error of the rational bending term at 5 points.
    rng = np.random.default_rng(2)
    e = moderately_deformed(rng)
    Q5 = np.asarray(DEFAULT_PLATE.kernels.force(e, PARAMS)).ravel()
    Q6 = np.asarray(KirchhoffPlate(n_gauss=6).kernels.force(e, PARAMS)).ravel()
    np.testing.assert_allclose(Q5, Q6, rtol=0, atol=1e-8 * np.abs(Q6).max())


def test_generated_derivatives_against_central_differences():
    # Source: central differences, O(h^2) truncation ~1e-8 relative with h = 1e-6.
    rng = np.random.default_rng(3)
    k = DEFAULT_PLATE.kernels
    e = flat_element() + 0.02 * rng.standard_normal(48)
    Q = np.asarray(k.force(e, PARAMS)).ravel()
    K = np.asarray(k.tangent(e, PARAMS))
    h = 1e-6
    I = np.eye(48) * h
    Qfd = np.array(
        [
            (float(k.energy(e + d, PARAMS)) - float(k.energy(e - d, PARAMS))) / (2 * h)
            for d in I
        ]
    )
    Kfd = np.column_stack(
        [
            (
                np.asarray(k.force(e + d, PARAMS)).ravel()
                - np.asarray(k.force(e - d, PARAMS)).ravel()
            )
            / (2 * h)
            for d in I
        ]
    )
    # 1e-6 of the largest entry: truncation and cancellation 1e-16 |U| / h.
    np.testing.assert_allclose(Q, Qfd, rtol=0, atol=1e-6 * np.abs(Q).max())
    np.testing.assert_allclose(K, Kfd, rtol=0, atol=1e-6 * np.abs(K).max())
    np.testing.assert_allclose(K, K.T, rtol=0, atol=1e-10 * np.abs(K).max())


def test_membrane_patch_test():
    # Source: an affine deformation r = F X has uniform Green strain (F^T F - I) / 2
    # and no curvature, which the bicubic field represents exactly: the energy is
    # 1/2 C [e11^2 + e22^2 + 2 nu e11 e22 + 2 (1 - nu) e12^2] L W, and every node not on
    # the boundary is in equilibrium (zero assembled force).
    E, nu, h, L, W = 2e9, 0.3, 0.01, 1.2, 0.8
    mesh = rectangular_mesh(L, W, 3, 2, PlateProperties(E, nu, h))
    model = Model(mesh, compiled=False)
    F = np.array([[1.02, 0.01, 0.0], [-0.015, 0.97, 0.0], [0.0, 0.0, 1.0]])
    q = mesh.nodes.copy().reshape(-1, 12)
    q[:, 0:3] = q[:, 0:3] @ F.T
    for s in (slice(3, 6), slice(6, 9)):
        q[:, s] = q[:, s] @ F.T
    q = q.ravel()
    G = 0.5 * (F.T @ F - np.eye(3))
    C = E * h / (1 - nu**2)
    U = (
        0.5
        * C
        * (
            G[0, 0] ** 2
            + G[1, 1] ** 2
            + 2 * nu * G[0, 0] * G[1, 1]
            + 2 * (1 - nu) * G[0, 1] ** 2
        )
        * L
        * W
    )
    np.testing.assert_allclose(model.strain_energy(q), U, rtol=1e-12)
    Qn = model.elastic_force(q).reshape(-1, 12)
    boundary = np.unique(
        np.concatenate([edge_nodes(mesh, s) for s in ("x0", "x1", "y0", "y1")])
    )
    interior = np.setdiff1d(np.arange(mesh.n_nodes), boundary)
    assert interior.size == 2
    np.testing.assert_allclose(Qn[interior], 0.0, rtol=0, atol=1e-10 * np.abs(Qn).max())


def test_edge_weights_integrate_cubics_exactly():
    # Source: int_0^W f dy for f = y^3 by the Hermite edge interpolation (exact for
    # cubics on each element): W^4 / 4.
    mesh = rectangular_mesh(1.0, 0.9, 1, 3, PlateProperties(1e6, 0.0, 0.01))
    w = edge_weights(mesh, "x1")
    y = mesh.nodes[edge_nodes(mesh, "x1"), 1]
    np.testing.assert_allclose(
        w[:, 0] @ y**3 + w[:, 1] @ (3 * y**2), 0.9**4 / 4, rtol=1e-14
    )


def test_strip_small_deflection_equals_beam_theory():
    # Source: Euler-Bernoulli cantilever, w = P L^3 / (3 EI), EI = E b h^3 / 12 (nu = 0:
    # no anticlastic coupling, the strip is a beam); the bicubic field holds the cubic
    # solution exactly.  P L^2 / EI = 1e-6: geometric nonlinearity ~1e-12; rtol 1e-6 is
    # the Newton tolerance relative to this small load.
    P = 1e-4
    ds = static_analysis(
        "plate_strip", {"tip_force": P, "n_elements_length": 2}, compiled=False
    )
    EI = 1.2e6 * 1.0 * 0.1**3 / 12
    np.testing.assert_allclose(float(ds.tip_w), P * 10.0**3 / (3 * EI), rtol=1e-6)


def test_strip_large_deflection_against_elastica():
    # Source: inextensible elastica at k = P L^2 / EI = 4 (W/L = 0.6700, U/L = 0.3289;
    # Sze et al.'s shell-element table gives 6.698, 3.286).  Mesh 8 x 1 elements (192
    # free DOF): 0.1% from the elastica; the target is 1%.
    ds = static_analysis(
        "plate_strip", {"tip_force": 4.0, "n_elements_length": 8}, compiled=False
    )
    u, w, _ = elastica(4.0)
    np.testing.assert_allclose(
        [float(ds.tip_u), float(ds.tip_w)], [10 * u, 10 * w], rtol=1e-2
    )
    np.testing.assert_allclose(float(ds.tip_w), 10 * w, rtol=2e-3)


@pytest.mark.slow
def test_strip_large_deflection_converged():
    # Source: elastica as above; 16 x 2 elements converge to 2e-4 relative (the membrane
    # strain P / (E b h) ~ 3e-5 and discretization make the rest).
    ds = static_analysis(
        "plate_strip",
        {"tip_force": 4.0, "n_elements_length": 16, "n_elements_width": 2},
        compiled=False,
    )
    u, w, _ = elastica(4.0)
    np.testing.assert_allclose(
        [float(ds.tip_u), float(ds.tip_w)], [10 * u, 10 * w], rtol=5e-4
    )


#: Sze, Liu and Lo (2004), section 3.1, via REFERENCES.md: P -> (-U_tip, W_tip).
SZE_TABLE = {
    0.8: (0.381, 2.493),
    1.6: (1.184, 4.292),
    2.4: (2.002, 5.444),
    3.2: (2.705, 6.190),
    4.0: (3.286, 6.698),
}


@pytest.mark.slow
@pytest.mark.parametrize("P", sorted(SZE_TABLE))
def test_strip_against_sze_table(P):
    # Source: Sze et al.'s tabulated tip deflections (3 significant digits, from their
    # shell model).  16 x 1 elements differ by at most 3.5e-3 (U at P = 4, where the
    # elastica gives 3.289 against the table's 3.286): the table's rounding plus the
    # shell model's own error; atol 5e-3 (0.05% of L).
    ds = static_analysis(
        "plate_strip", {"tip_force": P, "n_elements_length": 16}, compiled=False
    )
    u, w = SZE_TABLE[P]
    np.testing.assert_allclose(
        [float(ds.tip_u), float(ds.tip_w)], [u, w], rtol=0, atol=5e-3
    )


def cantilever_lambdas(
    n_length: int,
    n_width: int,
    nu: float,
    length: float = 0.4,
    width: float = 0.2,
    count: int = 4,
) -> np.ndarray:
    """Return lambda = omega a^2 sqrt(rho h / D) of the ``plate`` scene without weight
    (clamped along x = 0, a = length), steel 0.4 mm thick, on n_length x n_width
    elements."""
    return _cantilever_lambdas(n_length, n_width, nu, length, width, count)


@functools.cache
def _cantilever_lambdas(n_length, n_width, nu, length, width, count):
    E, h, rho = 2.06e11, 4e-4, 7850.0
    ds = modal_analysis(
        "plate",
        {
            "length": length,
            "width": width,
            "thickness": h,
            "E": E,
            "nu": nu,
            "density": rho,
            "tip_mass": 0.0,
            "n_elements_length": n_length,
            "n_elements_width": n_width,
        },
        count=count,
        compiled=False,
    )
    D = E * h**3 / (12 * (1 - nu**2))
    return 2 * np.pi * ds.frequency.values * np.sqrt(rho * h / D) * length**2


def observed_order(meshes, errors):
    """Return the slope of log(error) against log(h) (np.polyfit), per column."""
    h = 1.0 / np.asarray(meshes, dtype=float)
    err = np.asarray(errors)
    return np.array(
        [np.polyfit(np.log(h), np.log(err[:, k]), 1)[0] for k in range(err.shape[1])]
    )


def test_ritz_reference_agrees_with_leissa():
    # Source: Leissa (1969/1973) via REFERENCES.md: 3.49 and 8.53 "about", published
    # values differ by a few tenths of a percent: 1% tolerance.  (The converged Ritz
    # values are 3.4711, 8.5070.)
    np.testing.assert_allclose(
        cantilever_ritz(1.0, 0.3, 12, 5)[:2], [3.49, 8.53], rtol=1e-2
    )


def test_ritz_reference_holds_the_beam_modes_without_poisson_coupling():
    # Source: with nu = 0 the cantilever plate's cylindrical-bending modes are the
    # Euler-Bernoulli roots (plate_reference docstring); the Ritz basis holds them (the
    # beam modes are smooth), so they agree to the eigensolver's round-off.
    ritz = cantilever_ritz(2.0, 0.0, 24, 4)
    np.testing.assert_allclose(ritz[[0, 2]], cantilever_beam_lambdas(2), rtol=1e-8)


def test_corner_exponents_against_the_special_case_nu_zero():
    # Source: at nu = 0 the clamped-free right angle has the polynomial corner solution
    # w = y^2 (lambda = 1, left out as integer) and the first singular one at 1.3523;
    # nu = 0.3 gives the complex pair 1.0687 +- 0.4386 i (computed here by Newton on the
    # 4 x 4 determinant; Williams 1952's regular range up to ~95 degrees means
    # Re lambda > 1 at 90 degrees).  Free-free right angles are smoother (1.63, 1.76).
    np.testing.assert_allclose(corner_exponent(0.0), 1.3523173, rtol=1e-6)
    np.testing.assert_allclose(corner_exponent(0.3), 1.0686975 + 0.4385767j, rtol=1e-6)
    for nu in (0.0, 0.3):
        assert corner_exponent(nu, ("free", "free")).real > corner_exponent(nu).real


def simply_supported_lambdas_fe(n_length, n_width, nu=0.3, count=4):
    """Return lambda of the simply supported steel plate 0.4 x 0.2 x 4e-4 m: every
    boundary node holds r and the derivative along its edge (w = 0 on the edges,
    in-plane immovable), the normal slope and the twist r_12 free."""
    E, h, rho, L = 2.06e11, 4e-4, 7850.0, 0.4
    mesh = rectangular_mesh(L, 0.2, n_length, n_width, PlateProperties(E, nu, h, rho))
    held: dict[int, set[int]] = {}
    for edge, along in (("x0", 6), ("x1", 6), ("y0", 3), ("y1", 3)):
        for node in edge_nodes(mesh, edge):
            held.setdefault(int(node), set()).update(
                (0, 1, 2, along, along + 1, along + 2)
            )
    model = Model(
        mesh,
        [NodeConstraint(k, "dofs", tuple(sorted(v))) for k, v in held.items()],
        compiled=False,
    )
    D = E * h**3 / (12 * (1 - nu**2))
    return solve_modes(model, count=count).omega * np.sqrt(rho * h / D) * L**2


def test_simply_supported_plate_converges_at_fourth_order():
    # Source: Navier's closed form pi^2 (m^2 + 4 n^2) for the simply supported 2:1
    # rectangle, modes (1,1), (2,1), (3,1), (1,2) (plate_reference), whose sin sin modes
    # are smooth.  A conforming bicubic element (energy error h^2) converges in
    # frequency at h^4: measured slopes 3.97, 3.98, 3.98, 4.4 (mode 4 is still
    # pre-asymptotic at 4 x 2) and errors 1.1e-5 ... 2.3e-4 at 16 x 8.  The band 3.5 ...
    # 5 fails for any quadrature, constraint or strain crime that spoils the rate (order
    # 2 or worse).
    meshes = (4, 8, 16)
    ref = simply_supported_lambdas(2.0, 4)
    errors = [np.abs(simply_supported_lambdas_fe(n, n // 2) / ref - 1) for n in meshes]
    slopes = observed_order(meshes, errors)
    assert np.all((slopes > 3.5) & (slopes < 5.0)), slopes


def test_cantilever_plate_without_poisson_coupling_converges_at_fourth_order():
    # Source: Euler-Bernoulli roots cos b cosh b = -1 (plate_reference): with nu = 0 the
    # issue's clamped-free plate (0.4 x 0.2 x 4e-4 m steel) has the beam's smooth
    # cylindrical modes 1 and 3; measured slopes 3.93, 3.37 on 2 x 1 ... 8 x 4 (3.98,
    # 3.92 on 4 x 2 ... 16 x 8, errors 1.3e-7 and 5e-6 there).  Mode 3 at 2 x 1 is
    # pre-asymptotic, hence 3.3 as the lower end of the band on these fast meshes.
    meshes = (2, 4, 8)
    ref = cantilever_beam_lambdas(2)
    errors = [
        np.abs(cantilever_lambdas(n, n // 2 if n > 1 else 1, 0.0)[[0, 2]] / ref - 1)
        for n in meshes
    ]
    slopes = observed_order(meshes, errors)
    assert np.all(slopes > 3.3), slopes


@pytest.mark.parametrize(("nu", "modes"), [(0.3, [0, 1, 2, 3]), (0.0, [1])])
def test_cantilever_plate_converges_at_the_corner_singularity_order(nu, modes):
    # Source: independent Legendre Ritz solution (plate_reference, 24^2 terms; its
    # remaining error, estimated from n = 24 ... 32, is below 6 % of the FE error at
    # 16 x 8) and the corner exponent lambda of the clamped-free right angle
    # (plate_reference.corner_exponent): w ~ r^(1 + lambda) there, so any conforming
    # element on uniform meshes converges in frequency at 2 Re lambda = 2.14 (nu = 0.3)
    # and 2.70 (nu = 0, where only the torsional modes carry the corner term).  This is
    # the order 2 the issue measured (errors 5.7e-4 and 1.9e-4 at 8 x 4 and 16 x 8
    # here): the exact solution's regularity, not a variational crime (the same element
    # gives h^4 on the simply supported plate and on the beam modes above).  Measured
    # slopes on 4 x 2 ... 16 x 8: 2.05, 1.96, 2.05, 2.47 (nu = 0.3), 2.79 (nu = 0); the
    # band +- 0.4 allows the log-periodic modulation of the complex exponent
    # (r^(0.44 i)) and the pre-asymptotic mode 4.
    meshes = (4, 8, 16)
    ref = cantilever_ritz(2.0, nu, 24, 4)[modes]
    errors = [
        np.abs(cantilever_lambdas(n, n // 2, nu)[modes] / ref - 1) for n in meshes
    ]
    slopes = observed_order(meshes, errors)
    expected = 2 * corner_exponent(nu).real
    np.testing.assert_allclose(slopes, expected, rtol=0, atol=0.4)


def square_plate_lambda(n):
    return cantilever_lambdas(n, n, 0.3, length=1.0, width=1.0, count=5)


def test_cantilevered_square_plate_frequencies():
    # Source: independent Ritz solution (plate_reference, 12 x 12 Legendre terms,
    # converged to 1e-4).  3 x 3 plate elements: discretization error 0.20% at mode 1
    # and 0.24% at mode 2 (converging from above; modes 3-5 need finer meshes, see the
    # slow test), so rtol 4e-3 on the first two.
    np.testing.assert_allclose(
        square_plate_lambda(3)[:2], cantilever_ritz(1.0, 0.3, 12, 5)[:2], rtol=4e-3
    )


@pytest.mark.slow
def test_cantilevered_square_plate_frequencies_converged():
    # Source: as above.  The corner solutions r^2.07 at the clamped-free corners limit
    # the convergence to about h^2.1 (test_cantilever_plate_converges_at_the_corner_
    # singularity_order; mode 1: 0.43%, 0.11%, 0.05% at 2, 4, 6 elements per side; the
    # Ritz reference converges slowly for the same reason, ~1e-4): 6 x 6 elements are
    # within 1e-3 on all five modes (measured 8.5e-4 at mode 5).
    np.testing.assert_allclose(
        square_plate_lambda(6), cantilever_ritz(1.0, 0.3, 12, 5), rtol=1e-3
    )


def test_plate_scene_total_mass_includes_the_weight():
    # Source: a rigid translation carries the plate's mass rho h L W plus the weight.
    sm = get_scene("plate").make({}, compiled=False)
    model = sm.model
    T = np.zeros(model.mesh.n_coordinates)
    T[2::12] = 1.0
    mass = float(T @ (model.M_full @ T))
    np.testing.assert_allclose(mass, 7850 * 4e-4 * 0.4 * 0.204 + 0.26, rtol=1e-12)


@pytest.mark.parametrize(
    ("scene", "values"),
    [
        ("plate", {"tip_mass_position": 0.05}),
        ("plate", {"nu": 0.5}),
        ("plate_strip", {"n_elements_width": 0}),
        ("plate_strip", {"thickness": -0.1}),
    ],
)
def test_bad_input_raises(scene, values):
    with pytest.raises(ValueError):
        get_scene(scene).make(values, compiled=False)
