"""Kelvin-Voigt (strain-rate) damping on every element family that exposes its strains.

References (independent of the code under test):
- objectivity: a rigid motion (translation plus rotation at constant angular velocity,
  v = omega x r for every nodal vector) leaves every strain unchanged, so the
  strain-rate force is zero, also in a deformed configuration;
- derivatives: the exact Jacobians (-dF/dq, -dF/dv) equal central differences of the
  force itself;
- linearization: about the stress-free reference the tangent is K0 = sum c J^T J, so the
  damping is D = eta K0 (Rayleigh's stiffness-proportional term, beta = eta) and the
  modal damping ratios are zeta_k = eta omega_k / 2 (paper, eq. 4), exactly for the
  discrete model, which the complex eigenvalues of the damped model must show;
- the plate_weight scene's "kelvin_voigt" option: no dissipation on a rigid swing,
  where mass-proportional damping dissipates at exactly alpha and beta K0 far more;
- strain terms: 1/2 sum c |s|^2 equals the strain energy the plate (with Poisson's
  coupling), the thin 3D beam and the cable write independently;
- the cable in planar motion: Beam2D's force (scalar curvature, objective in the
  plane); a rigidly whirling bent cable: no dissipation, where the rate of the curvature
  vector would dissipate 2 eta omega^2 U_bending.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import scipy.linalg as sla

from ancf_core.elements.beam2d import Beam2D
from ancf_core.elements.beam3d import Beam3D
from ancf_core.elements.cable3d import Cable3D
from ancf_core.elements.plate import KirchhoffPlate
from ancf_core.elements.strains import energy_of_terms
from ancf_core.model.constraints import NodeConstraint
from ancf_core.model.kelvin_voigt import KelvinVoigtDamping
from ancf_core.model.mesh import Segment, line_mesh
from ancf_core.model.model import Model
from ancf_core.model.plate_mesh import PlateProperties, edge_nodes, rectangular_mesh
from ancf_core.scenes import get_scene
from ancf_core.solvers.modal import solve_modes

BEAM3D_PROPS = {"EA": 1e5, "EI2": 2.0, "EI3": 0.3, "GJ": 0.5, "rhoIp": 1e-3}


def one_element_mesh(el):
    """Return a mesh of one element of each family (moderate, unequal stiffnesses)."""
    if isinstance(el, KirchhoffPlate):
        return rectangular_mesh(
            0.2, 0.1, 1, 1, PlateProperties(2e11, 0.3, 1e-3, 7850.0)
        )
    props = {
        "beam2d": {"EA": 1e5, "EI": 2.0},
        "cable3d": {"EA": 1e5, "EI": 2.0},
        "beam3d": BEAM3D_PROPS,
    }[el.name]
    return line_mesh(el, [Segment(0.3, 1, props, 1.0)])


ELEMENTS = [Beam2D(), Cable3D(), Beam3D(), KirchhoffPlate()]
IDS = [el.name for el in ELEMENTS]


def deformed_state(el, seed):
    """Return (mesh, e, params): the reference element plus a seeded perturbation of
    about 5 % of its coordinates (strains of a few percent, all modes excited)."""
    mesh = one_element_mesh(el)
    e0 = mesh.reference_coordinates()[mesh.element_dofs[0]]
    scale = 0.05 * max(1.0, float(np.max(np.abs(e0))))
    e = e0 + scale * np.random.default_rng(seed).standard_normal(e0.size)
    return mesh, e, mesh.params[0]


def rigid_motion(el, e, omega, v_trans):
    """Return (e(s), de/ds) at s = 0.4 of e rotated by R(omega s) and translated by
    v_trans s: every nodal vector turns with R; Beam3D's twist angles follow from the
    rotated nodal director (the angle that describes the rotated section).

    v = de/ds comes from CasADi's forward AD of this explicit motion, independent of the
    element's strain kernels.
    """
    s = ca.SX.sym("s")
    w = np.asarray(omega, float)
    u = w / np.linalg.norm(w)
    W = ca.DM([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
    ang = np.linalg.norm(w) * s
    R = ca.DM.eye(3) + ca.sin(ang) * W + (1 - ca.cos(ang)) * ca.mtimes(W, W)
    comp = el.vector_components()
    k = el.n_node_dof
    out = []
    for node in range(el.n_nodes):
        block = e[node * k : (node + 1) * k]
        new = [None] * k
        for start in np.flatnonzero(comp == 0):
            vec = ca.mtimes(R, ca.DM(block[start : start + 3]))
            if start == 0:  # the position also translates
                vec = vec + s * ca.DM(v_trans)
            for i in range(3):
                new[start + i] = vec[i]
        if isinstance(el, Beam3D):
            _, d2 = el.nodal_director(ca.DM(block[3:6]), block[6])
            t_new = ca.mtimes(R, ca.DM(block[3:6]))
            t_hat, b = el.nodal_director(t_new, 0.0)
            d2_new = ca.mtimes(R, d2)
            new[6] = ca.atan2(ca.dot(t_hat, ca.cross(b, d2_new)), ca.dot(b, d2_new))
        out += new
    q = ca.vertcat(*out)
    fn = ca.Function("motion", [s], [q, ca.jacobian(q, s)])
    qs, vs = fn(0.4)
    return np.asarray(qs).ravel(), np.asarray(vs).ravel()


@pytest.mark.parametrize("el", ELEMENTS, ids=IDS)
def test_rigid_motion_gives_no_damping_force(el):
    """Translation plus rotation at constant omega in a deformed state: F = 0.

    Scale: |D v_rigid| against |D| |v|, the force a velocity of the same size that
    strains the element would give; measured ~1e-17 (round-off of the cancelling
    sums J v), hence 1e-12.  The second assertion shows the test can fail: the
    Rayleigh matrix K0 of the undeformed reference does not annihilate this v.
    """
    mesh, e, params = deformed_state(el, seed=11)
    if el.dim == 2:  # planar: rotation about z, translation in the plane
        q, v = rigid_motion_planar(e, omega=2.6, v_trans=(0.5, 1.5))
    else:
        q, v = rigid_motion(el, e, omega=(0.7, -1.9, 2.6), v_trans=(0.5, 1.5, -2.0))
    vk = el.viscous_kernels
    F = np.asarray(vk.force(q, v, params)).ravel()
    D = np.asarray(vk.matrix(q, params))
    assert np.linalg.norm(F) <= 1e-12 * np.linalg.norm(D, 2) * np.linalg.norm(v)
    # the same velocity in the undeformed reference (D = eta K0 there) is damped by the
    # Rayleigh term beta K0 once the body has turned: the test can tell them apart
    K0 = np.asarray(
        el.kernels.tangent(mesh.reference_coordinates()[mesh.element_dofs[0]], params)
    )
    assert np.linalg.norm(K0 @ v) > 1e-3 * np.linalg.norm(K0, 2) * np.linalg.norm(v)


def test_planar_cable_motion_is_damped_as_the_planar_beam():
    """A planar state and velocity of Cable3D give Beam2D's Kelvin-Voigt force.

    Reference: Beam2D's strains are scalars (axial strain, signed curvature e3 . (r' x
    r'') / |r'|^2), objective in the plane; in a planar motion the cable's curvature
    vector stays normal to the plane, so the rate of |k| is the rate of the signed
    curvature up to sign and the forces agree to round-off (1e-12 of the largest entry).
    """
    rng = np.random.default_rng(7)
    _, e2, p = deformed_state(Beam2D(), seed=8)
    v2 = rng.standard_normal(e2.size)
    lift = np.zeros((12, 8))
    for k in range(4):  # (x, y) of each planar vector into (x, y, 0)
        lift[3 * k : 3 * k + 2, 2 * k : 2 * k + 2] = np.eye(2)
    F2 = np.asarray(Beam2D().viscous_kernels.force(e2, v2, p)).ravel()
    F3 = np.asarray(Cable3D().viscous_kernels.force(lift @ e2, lift @ v2, p)).ravel()
    np.testing.assert_allclose(F3, lift @ F2, rtol=0, atol=1e-12 * np.abs(F2).max())


def test_rigid_spin_of_a_bent_cable_dissipates_nothing():
    """A cable bent into a planar arc in the x-z plane, spinning rigidly about z (the
    helicoseir's whirl): P = -v . F = 0, where the vector curvature rate dissipated
    P = eta omega^2 sum c |k|^2 = 2 eta omega^2 U_bending (dk/dt = omega x k with k
    normal to the plane, so |dk/dt| = omega |k|; computed here from the vector strains
    of strains.line_strain_terms, the test's reference that the state is not trivial).
    Tolerance: round-off of the cancelling sums, 1e-12 of the vector-rate power
    (measured: exactly 0; the vector rate gives 0.3016 W = 2 eta omega^2 U_b).
    """
    from ancf_core.elements.cable3d import centerline
    from ancf_core.elements.strains import line_strain_terms

    n_el, R, eta, omega = 6, 0.5, 0.02, 4.0
    mesh = line_mesh(
        Cable3D(), [Segment(R * np.pi / 2, n_el, {"EA": 1e4, "EI": 0.3}, 1.0)]
    )
    s = np.linspace(0.0, np.pi / 2, n_el + 1)
    nodes = np.column_stack(  # quarter circle r = R (sin s, 0, -cos s), unit slopes
        [R * np.sin(s), 0 * s, -R * np.cos(s), np.cos(s), 0 * s, np.sin(s)]
    )
    q = nodes.ravel()
    W = omega * np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    v = (q.reshape(-1, 3) @ W.T).ravel()
    kv = KelvinVoigtDamping(mesh, eta, compiled=False)
    P = -v @ kv.force(q, v, 0.0)
    el = mesh.element
    es, ps = ca.SX.sym("e", 12), ca.SX.sym("p", 3)
    terms = line_strain_terms(
        lambda x, order: centerline(es, x, ps[0], order, 6),
        ps[0],
        0.0,
        ps[2],
        el.axial,
        el.curvature,
        el.n_gauss_axial,
        el.n_gauss_bending,
    )
    bending = ca.Function(
        "Ub", [es, ps], [sum(0.5 * c * ca.dot(k, k) for k, c in terms)]
    )
    U_b = sum(
        float(bending(q[dofs], mesh.params[i]))
        for i, dofs in enumerate(mesh.element_dofs)
    )
    P_vector_rate = 2 * eta * omega**2 * U_b
    # the arc's EI L / (2 R^2); cubic Hermite slopes on 15-degree elements: 6.5e-6
    np.testing.assert_allclose(U_b, 0.3 * (R * np.pi / 2) / (2 * R**2), rtol=1e-4)
    assert abs(P) <= 1e-12 * P_vector_rate


def rigid_motion_planar(e, omega, v_trans):
    """Planar rigid motion of Beam2D coordinates (r0, r0', rl, rl'): rotation by
    omega s about z, translation v_trans s; (e(s), de/ds) at s = 0.4."""
    s = 0.4
    c, sn = np.cos(omega * s), np.sin(omega * s)
    R = np.array([[c, -sn], [sn, c]])
    dR = omega * np.array([[-sn, -c], [c, -sn]])
    vecs = e.reshape(-1, 2)
    q = (vecs @ R.T).copy()
    v = vecs @ dR.T
    q[0::2] += s * np.asarray(v_trans)
    v[0::2] += np.asarray(v_trans)
    return q.ravel(), v.ravel()


def central_differences(fun, x, h):
    cols = []
    for i in range(x.size):
        dx = np.zeros(x.size)
        dx[i] = h
        cols.append((fun(x + dx) - fun(x - dx)) / (2 * h))
    return np.array(cols).T


@pytest.mark.parametrize("el", ELEMENTS, ids=IDS)
def test_element_viscous_jacobians_match_central_differences(el):
    """(-dF/de, -dF/dve) of the element kernel against central differences of F.

    Large velocity (|ve| ~ 10 per unit coordinate, strain rates ~ 1e2 s-1) so that
    -dF/de, O(|ve|), is not negligible.  Step 1e-6 of coordinates of order 0.1-1:
    truncation ~1e-12, round-off ~1e-10 relative to the largest entry, hence 1e-7.
    """
    _, e, params = deformed_state(el, seed=5)
    ve = 10.0 * np.random.default_rng(6).standard_normal(e.size)
    vk = el.viscous_kernels
    Kq, D = (np.asarray(m) for m in vk.jacobians(e, ve, params))

    def force(e_, ve_):
        return np.asarray(vk.force(e_, ve_, params)).ravel()

    Kq_fd = -central_differences(lambda x: force(x, ve), e, 1e-6)
    D_fd = -central_differences(lambda x: force(e, x), ve, 1e-6)
    np.testing.assert_allclose(Kq, Kq_fd, rtol=0, atol=1e-7 * np.abs(Kq_fd).max())
    np.testing.assert_allclose(D, D_fd, rtol=0, atol=1e-7 * np.abs(D_fd).max())
    np.testing.assert_allclose(
        np.asarray(vk.matrix(e, params)), D, rtol=1e-12, atol=1e-12 * np.abs(D).max()
    )


def test_cable_viscous_jacobians_inside_the_straight_band():
    """Cable3D's viscous Jacobians against central differences where the element bends
    by 5e-4 rad (u = 0.25 in strains.objective_bending_strains: both weighted strains
    active, the coefficients depending on e).

    A planar arc of one element plus a seeded out-of-plane perturbation of 1e-5, random
    velocities.  Step 1e-8: the blend varies on the curvature scale 1e-3 / l, so the
    truncation error is ~(1e-8 * 6 / l^2 / 1.7e-3)^2 ~ 1e-9 relative, round-off ~1e-8;
    hence 1e-6 of the largest entry.
    """
    el = Cable3D()
    length, angle = 0.3, 5e-4  # element length [m], bending over the element [rad]
    c, s = np.cos(angle / 2), np.sin(angle / 2)
    R = length / angle
    e = np.array(
        [-R * s, R * (c - 1), 0.0, c, s, 0.0, R * s, R * (c - 1), 0.0, c, -s, 0.0]
    )
    rng = np.random.default_rng(12)
    e = e + 1e-5 * rng.standard_normal(12)
    ve = rng.standard_normal(12)
    params = np.array([length, 1e5, 2.0])
    vk = el.viscous_kernels
    Kq, D = (np.asarray(m) for m in vk.jacobians(e, ve, params))

    def force(e_, ve_):
        return np.asarray(vk.force(e_, ve_, params)).ravel()

    Kq_fd = -central_differences(lambda x: force(x, ve), e, 1e-8)
    D_fd = -central_differences(lambda x: force(e, x), ve, 1e-8)
    np.testing.assert_allclose(Kq, Kq_fd, rtol=0, atol=1e-6 * np.abs(Kq_fd).max())
    np.testing.assert_allclose(D, D_fd, rtol=0, atol=1e-6 * np.abs(D_fd).max())


def test_model_force_jacobians_match_central_differences_at_large_velocity():
    """Model.force_jacobians of a clamped Kelvin-Voigt beam against central differences
    of Model.force at a seeded state with |v| ~ 20 m/s.

    Before d(D_v v)/dq was included this state showed an O(1) relative error in K (the
    neglected term is O(eta |v|)); the tolerance is that of central differences, as in
    tests/ancf_core/test_tangent_function.py.
    """
    mesh = line_mesh(Beam2D(), [Segment(1.0, 4, {"EA": 1e4, "EI": 1.0}, 1.0)])
    model = Model(
        mesh,
        [NodeConstraint(0, "clamped")],
        extra_forces=[KelvinVoigtDamping(mesh, 0.05)],
    )
    rng = np.random.default_rng(0)
    q0, _ = model.initial_state()
    q = q0 + 0.1 * rng.standard_normal(q0.size)
    v = 20.0 * rng.standard_normal(q0.size)
    K, C = model.force_jacobians(q, v, 0.0)
    K_fd = -central_differences(lambda x: model.force(x, v, 0.0), q, 1e-6)
    C_fd = -central_differences(lambda x: model.force(q, x, 0.0), v, 1e-6)
    np.testing.assert_allclose(
        K.toarray(), K_fd, rtol=0, atol=1e-7 * np.abs(K_fd).max()
    )
    np.testing.assert_allclose(
        C.toarray(), C_fd, rtol=0, atol=1e-7 * np.abs(C_fd).max()
    )


@pytest.mark.parametrize(
    "el", [Beam3D(), KirchhoffPlate(), Cable3D()], ids=["beam3d", "plate", "cable3d"]
)
def test_strain_terms_reproduce_the_strain_energy(el):
    """1/2 sum c |s|^2 of ``strain_terms`` equals ``strain_energy``, which these three
    elements write on their own (the cable's damping strains are the curvature
    magnitudes |k|, its energy uses the vector k; Beam2D builds its energy from the
    terms, so for it the identity holds by construction)."""
    _, e, params = deformed_state(el, seed=3)
    es, ps = ca.SX.sym("e", el.n_dof), ca.SX.sym("p", el.n_params)
    U = ca.Function("U", [es, ps], [energy_of_terms(el.strain_terms(es, ps))])
    np.testing.assert_allclose(
        float(U(e, params)), float(el.kernels.energy(e, params)), rtol=1e-12
    )


def complex_damping_ratios(model, count):
    """Return (|lambda|, zeta = -Re lambda / |lambda|) of the ``count`` lowest
    oscillatory modes of M a + C v + K q = 0 linearized about the reference at rest.

    Eigenvalues of the inverted pencil (1/lambda): the stiffness is ill-conditioned
    (membrane / bending ~ (L/h)^2) and the lowest modes are the largest |1/lambda|.
    """
    q0, v0 = model.initial_state()
    K, C = (m.toarray() for m in model.force_jacobians(q0, v0, 0.0))
    M = model.mass_matrix().toarray()
    n = M.shape[0]
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-K, -C]])
    B = np.block([[np.eye(n), np.zeros((n, n))], [np.zeros((n, n)), M]])
    mu = sla.eig(B, A, right=False)
    lam = 1.0 / mu[np.abs(mu) > 0]
    lam = lam[lam.imag > 0]
    lam = lam[np.argsort(np.abs(lam))][:count]
    return np.abs(lam), -lam.real / np.abs(lam)


def cantilever_plate_kv(eta, compiled=False):
    mesh = rectangular_mesh(0.4, 0.2, 4, 2, PlateProperties(2.06e11, 0.3, 4e-4, 7850.0))
    clamp = [NodeConstraint(int(n), "clamped") for n in edge_nodes(mesh, "x0")]
    return Model(mesh, clamp, extra_forces=[KelvinVoigtDamping(mesh, eta, compiled=compiled)])


def cantilever_beam3d_kv(eta, compiled=False):
    mesh = line_mesh(Beam3D(), [Segment(1.0, 6, BEAM3D_PROPS, 1.0)])
    return Model(
        mesh,
        [NodeConstraint(0, "clamped")],
        extra_forces=[KelvinVoigtDamping(mesh, eta, compiled=compiled)],
    )


def cantilever_cable_kv(eta, compiled=False):
    mesh = line_mesh(Cable3D(), [Segment(1.0, 6, {"EA": 1e5, "EI": 2.0}, 1.0)])
    return Model(
        mesh,
        [NodeConstraint(0, "clamped")],
        extra_forces=[KelvinVoigtDamping(mesh, eta, compiled=compiled)],
    )


@pytest.mark.parametrize(
    "make",
    [cantilever_plate_kv, cantilever_beam3d_kv, cantilever_cable_kv],
    ids=["plate", "beam3d", "cable3d"],
)
def test_modal_damping_ratios_are_eta_omega_over_two(make):
    """Complex eigenvalues of the linearized damped cantilever: zeta_k = eta omega_k / 2
    and |lambda_k| = omega_k (the undamped frequency), Rayleigh's beta term with
    beta = eta.  The lowest 6 modes include bending in both planes and torsion (beam:
    EI2 / EI3 = 6.7, and the first torsion mode sqrt(GJ / rhoIp) / (4 L) = 5.6 Hz is the
    6th; plate: bending and twisting modes).

    Cable: bending in both planes (equal pairs) about the straight reference, where its
    damping strains are the curvature vectors (weight w = 1 in
    strains.objective_bending_strains).

    eta gives zeta_1 = 1 % (zeta_6 = 18 % on the beam, 27 % on the plate); proportional
    damping makes the relation exact for the discrete model, so the tolerance is that
    of the eigensolvers (measured 3e-10 relative; 1e-7 allows for the stiffness
    condition number, membrane / bending ~ (L / h)^2).
    """
    probe = make(0.0)
    omega = solve_modes(probe, count=6).omega
    eta = 2 * 0.01 / omega[0]
    mag, zeta = complex_damping_ratios(make(eta), count=6)
    np.testing.assert_allclose(mag, omega, rtol=1e-7)
    np.testing.assert_allclose(zeta, eta * omega / 2, rtol=1e-7)


@pytest.mark.slow
@pytest.mark.parametrize(
    "make",
    [cantilever_plate_kv, cantilever_beam3d_kv, cantilever_cable_kv],
    ids=["plate", "beam3d", "cable3d"],
)
def test_free_vibration_decays_at_eta_omega_squared_over_two(make):
    """A small free vibration in mode 1 decays at zeta_1 omega_1 = eta omega_1^2 / 2.

    Decay envelope: peaks of the largest coordinate of the mode over 4 periods of the
    time-integrated nonlinear model (trapezoidal generalized-alpha, rho_inf = 1, no
    numerical damping), amplitude 1e-6 of the mode's largest entry (linear regime).
    The step T / 100 changes the discrete decay rate by O((omega h)^2) ~ 4e-4
    (measured on both), hence 1 %.  Slow: ~20 s (beam) and ~50 s (plate).  The cable's
    amplitude keeps it in the straight band of strains.objective_bending_strains (the
    vector rate); in a planar motion the blend gives that rate at every curvature
    (test_planar_cable_motion_is_damped_as_the_planar_beam).
    """
    from ancf_core.solvers.integrators import GeneralizedAlpha
    from ancf_core.solvers.simulate import simulate

    modes = solve_modes(make(0.0), count=1)
    w1 = modes.omega[0]
    eta = 2 * 0.01 / w1
    model = make(eta, compiled=True)  # C kernels for the time integration
    phi = modes.shapes[:, 0]
    k = int(np.argmax(np.abs(phi)))
    q_rest = model.initial_state()[0]
    T = 2 * np.pi / w1
    traj = simulate(
        model,
        GeneralizedAlpha(rho_inf=1.0),
        4 * T,
        dt=T / 100,
        initial_state=(q_rest + 1e-6 / abs(phi[k]) * phi, np.zeros(model.n_dof)),
    )
    assert traj.status == "completed", traj.message
    x = np.abs(traj.q[:, k] - q_rest[k])
    peaks = [
        x[i] for i in range(1, len(x) - 1) if x[i] >= x[i - 1] and x[i] >= x[i + 1]
    ]
    decay = np.log(peaks[0] / peaks[-1]) / ((len(peaks) - 1) * T / 2)
    np.testing.assert_allclose(decay, eta * w1**2 / 2, rtol=0.01)


def rigid_swing_decay_rate(scene_model, angle=1.0, omega=3.0):
    """Return P / (2 T) [s-1] of the scene's damping on a rigid swing of the whole
    plate about its clamped edge (the y axis): q turned by ``angle`` [rad],
    v = omega x (every nodal vector), P the dissipated power, T the kinetic energy."""
    m = scene_model.model
    c, s = np.cos(angle), np.sin(angle)
    R = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    W = omega * np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    vecs = m.q_ref.reshape(-1, 3) @ R.T  # plate nodes carry 4 vectors each
    q, v = vecs.ravel(), (vecs @ W.T).ravel()
    F = np.zeros_like(q) if m.D_full is None else -(m.D_full @ v)
    for ef in m.extra_forces:
        F = F + ef.force(q, v, 0.0)
    return -(v @ F) / (v @ (m.M_full @ v))


def test_plate_weight_kelvin_voigt_does_not_damp_a_rigid_swing():
    """plate_weight with damping="kelvin_voigt": no dissipation on a rigid swing.

    References: mass-proportional damping dissipates P = alpha v^T M v exactly (rate
    alpha); beta K0 about the flat plate sees the turned plate's rigid velocity as
    membrane strain rate and dissipates far more (the scene docstring's over-damping);
    the strain rate of a rigid motion is zero, so Kelvin-Voigt dissipates nothing
    (round-off, measured 3e-27 s-1 against alpha = 0.11 s-1).
    """
    scene = get_scene("plate_weight")
    rates = {
        d: rigid_swing_decay_rate(scene.make({"damping": d}))
        for d in ("mass", "rayleigh", "kelvin_voigt")
    }
    alpha = scene.make({"damping": "mass"}).info["rayleigh_alpha"]
    np.testing.assert_allclose(rates["mass"], alpha, rtol=1e-12)
    assert rates["rayleigh"] > 100 * alpha
    assert abs(rates["kelvin_voigt"]) < 1e-12 * alpha


def test_plate_weight_kelvin_voigt_gives_zeta1_at_mode_1():
    """Linearized about the flat plate, eta = 2 zeta1 / omega1 gives zeta1 at mode 1 and
    zeta1 omega2 / omega1 at mode 2 (complex eigenvalues; exact for the discrete model,
    eigensolver tolerance as in test_modal_damping_ratios_are_eta_omega_over_two).
    """
    # VM-evaluated kernels (compiled=False): an eigenproblem needs no C, and the
    # compile of the plate's Kelvin-Voigt kernel took 79 s of a cold suite
    sm = get_scene("plate_weight").make(
        {"damping": "kelvin_voigt", "zeta1": 0.02}, compiled=False
    )
    w12 = 2 * np.pi * sm.info["mode_frequencies_hz"]
    mag, zeta = complex_damping_ratios(sm.model, count=2)
    np.testing.assert_allclose(mag, w12, rtol=1e-7)
    np.testing.assert_allclose(zeta, 0.02 * w12 / w12[0], rtol=1e-7)


def test_plate_weight_rejects_unknown_damping():
    with pytest.raises(ValueError, match="damping='viscous'.*kelvin_voigt"):
        get_scene("plate_weight").make({"damping": "viscous"})
