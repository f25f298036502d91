"""The stepped cantilever in both models (ANCF, hybrid modal + ANCF) against references.

References computed here: exact stepped-beam frequencies from the transfer matrix of the
Euler-Bernoulli equation with continuity of w, w', EI w'', EI w''' at the step; the
small-deflection tip deflection of a stepped cantilever under a tip load (moment-area
method); the clamped-free modes' orthogonality and frequencies (beta_n L, REFERENCES.md);
and the equivalence of a uniformly accelerated base with a larger gravity.
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np
import pytest
from scipy import optimize

from ancf_core.model.hybrid import HybridBeam, ModalSegment, clamped_free_roots
from ancf_core.model.model import RayleighDamping
from ancf_core.scene_analysis import modal_analysis, static_analysis
from ancf_core.scenes import get_scene
from ancf_core.solvers.protocol import check_system
from ancf_core.solvers.static import solve_static

E, RHO = 2.06e11, 7850.0
L1, D1, L2, D2 = 0.2, 1.4e-3, 0.4, 0.6e-3


def section(d):
    A = np.pi * d**2 / 4
    return E * np.pi * d**4 / 64, RHO * A  # EI, mu


def krylov_transfer(beta: float, length: float, EI: float) -> np.ndarray:
    """Field transfer matrix of [w, w', EI w'', EI w'''] over a uniform segment.

    With Krylov's functions S, T, U, V of z = beta x (S = (cosh + cos)/2, T = (sinh +
    sin)/2, U = (cosh - cos)/2, V = (sinh - sin)/2), w(x) = S w0 + T w0'/b + U w0''/b^2 +
    V w0'''/b^3 solves w'''' = b^4 w.
    """
    z = beta * length
    S = (np.cosh(z) + np.cos(z)) / 2
    T = (np.sinh(z) + np.sin(z)) / 2
    U = (np.cosh(z) - np.cos(z)) / 2
    V = (np.sinh(z) - np.sin(z)) / 2
    b = beta
    A = np.array(
        [  # on [w, w', w'', w''']
            [S, T / b, U / b**2, V / b**3],
            [b * V, S, T / b, U / b**2],
            [b**2 * U, b * V, S, T / b],
            [b**3 * T, b**2 * U, b * V, S],
        ]
    )
    scale = np.diag([1.0, 1.0, EI, EI])
    return scale @ A @ np.linalg.inv(scale)


@functools.cache
def exact_stepped_frequencies(n: int = 3) -> np.ndarray:
    """Return the first n natural frequencies [Hz] of the clamped-free stepped beam."""
    (EI1, mu1), (EI2, mu2) = section(D1), section(D2)

    def det(omega):
        P = krylov_transfer((mu2 * omega**2 / EI2) ** 0.25, L2, EI2) @ krylov_transfer(
            (mu1 * omega**2 / EI1) ** 0.25, L1, EI1
        )
        # clamp: w = w' = 0 at x = 0, free: EI w'' = EI w''' = 0 at the tip
        return np.linalg.det(P[2:, 2:])

    grid = 2 * np.pi * np.linspace(0.1, 80.0, 4000)
    vals = np.array([det(w) for w in grid])
    roots = [
        optimize.brentq(det, grid[i], grid[i + 1], xtol=1e-13, rtol=1e-15)
        for i in np.nonzero(np.sign(vals[:-1]) != np.sign(vals[1:]))[0]
    ]
    return np.array(roots[:n]) / (2 * np.pi)


def test_transfer_matrix_reproduces_uniform_cantilever():
    # Source: for equal sections the stepped beam is a uniform cantilever of length
    # L1 + L2, omega_n = (beta_n L)^2 sqrt(EI / mu) / L^2 (REFERENCES.md).
    EI, mu = section(D2)

    def det(omega):
        b = (mu * omega**2 / EI) ** 0.25
        P = krylov_transfer(b, L2, EI) @ krylov_transfer(b, L1, EI)
        return np.linalg.det(P[2:, 2:])

    exact = 1.8751040687**2 * np.sqrt(EI / mu) / (L1 + L2) ** 2
    root = optimize.brentq(det, 0.8 * exact, 1.2 * exact, xtol=1e-13)
    np.testing.assert_allclose(root, exact, rtol=1e-9)


# The smallest models found that reach 0.5% on the first three modes (max error):
# ANCF 1 + 4 elements, 20 DOF (0.40%); hybrid with 1 clamped-free mode + 2 static joint
# shapes + 3 ANCF elements, 16 DOF (0.36%); hybrid with clamped-free modes only, 3 modes +
# 5 elements, 24 DOF (0.44%: the clamped-free basis converges slowly, ~n^-3).
@pytest.mark.parametrize(
    ("values", "n_dof"),
    [
        ({"model": "ancf", "n_elements_stiff": 1, "n_elements_thin": 4}, 20),
        ({"model": "hybrid", "n_modes": 1, "n_elements_thin": 3}, 16),
        (
            {
                "model": "hybrid",
                "n_modes": 3,
                "n_elements_thin": 5,
                "modal_basis": "clamped_free",
            },
            24,
        ),
    ],
    ids=["ancf", "hybrid-augmented", "hybrid-clamped-free"],
)
def test_stepped_beam_frequencies_against_transfer_matrix(values, n_dof):
    # Source: exact_stepped_frequencies (transfer matrix, above).  Tolerance 0.5%: the
    # issue's accuracy target, met by the smallest models; what remains is the
    # discretization error of the cubic elements and the modal truncation.
    ds = modal_analysis("stepped_beam", values, count=3, compiled=False)
    assert int(ds.attrs["n_dof"]) == n_dof
    np.testing.assert_allclose(
        ds.frequency.values, exact_stepped_frequencies(), rtol=5e-3
    )


def test_refined_models_converge_to_transfer_matrix():
    # Source: as above.  Cubic elements converge as h^4: ANCF 4 + 16 elements and the
    # augmented hybrid with 3 modes + 16 elements are within 3e-5 (measured 2.4e-5 and
    # 6e-6 at mode 3), so rtol 5e-5 checks the convergence, not just the 0.5% target.
    exact = exact_stepped_frequencies()
    for values in (
        {"model": "ancf", "n_elements_stiff": 4, "n_elements_thin": 16},
        {"model": "hybrid", "n_modes": 3, "n_elements_thin": 16},
    ):
        ds = modal_analysis("stepped_beam", values, count=3, compiled=False)
        np.testing.assert_allclose(ds.frequency.values, exact, rtol=5e-5)


@pytest.mark.parametrize(
    ("values", "rtol"),
    [
        ({"model": "ancf"}, 1e-7),
        ({"model": "hybrid", "n_modes": 1}, 1e-7),
        ({"model": "hybrid", "n_modes": 4, "modal_basis": "clamped_free"}, 1e-2),
    ],
    ids=["ancf", "hybrid-augmented", "hybrid-clamped-free"],
)
def test_small_tip_load_deflection_of_stepped_cantilever(values, rtol):
    # Source: moment-area method for a stepped cantilever under a tip load P:
    # w = P [L2^3 / (3 EI2) + (L1^3 / 3 + L1^2 L2 + L1 L2^2) / EI1].  P = 1e-6 N keeps
    # w / L ~ 1e-7 (geometric nonlinearity ~1e-14), so 1e-7 is the Newton tolerance.
    # Cubic Hermite elements are exact for this load, and so is the augmented modal
    # basis (it contains the joint force and moment shapes); clamped-free modes alone
    # cannot carry the joint moment (zero curvature at their free end): with 4 modes the
    # deflection is 0.49% short, the reason for the augmented basis.
    (EI1, _), (EI2, _) = section(D1), section(D2)
    P = 1e-6
    exact = P * (L2**3 / (3 * EI2) + (L1**3 / 3 + L1**2 * L2 + L1 * L2**2) / EI1)
    ds = static_analysis(
        "stepped_beam",
        {
            **values,
            "gravity": 0.0,
            "tip_force": P,
            "n_elements_stiff": 2,
            "n_elements_thin": 4,
        },
        compiled=False,
    )
    np.testing.assert_allclose(-float(ds.tip_y), exact, rtol=rtol)


def test_modal_segment_orthonormality_and_frequencies():
    # Source: clamped-free modes are M- and K-orthogonal, int phi^2 = L, and
    # omega_n = (beta_n L)^2 sqrt(EI / (mu L^4)) (REFERENCES.md table).
    np.testing.assert_allclose(
        clamped_free_roots(5),
        [1.8751040687, 4.6940911330, 7.8547574382, 10.9955407349, 14.1371683910],
        rtol=1e-10,
    )
    seg = ModalSegment(0.3, 2.0, 0.5, 6)
    M, K, _ = seg.matrices()
    np.testing.assert_allclose(M, 0.5 * 0.3 * np.eye(6), rtol=0, atol=1e-12 * 0.15)
    omega2 = clamped_free_roots(6) ** 4 * 2.0 / (0.5 * 0.3**4)
    np.testing.assert_allclose(
        K, np.diag(omega2 * 0.15), rtol=0, atol=1e-11 * omega2.max() * 0.15
    )


@pytest.mark.parametrize("model", ["ancf", "hybrid"])
def test_accelerated_base_equals_larger_gravity(model):
    # Source: Einstein's equivalence in a translating frame: with the base accelerated
    # upward by a, the static shape under gravity g + a, carried along with the base,
    # moves rigidly with acceleration a.  So f(q*(t), v*(t), t) = M a* with a* the
    # uniform acceleration of every position coordinate (slopes and modal coordinates
    # unaccelerated).  f - M a* is the static residual of the g + a problem at its
    # Newton solution, ~1e-8 of the load: tolerance 1e-7 of |M a*|.
    g, a, t = 9.81, 3.0, 0.7
    spec = get_scene("stepped_beam")
    # undamped: mass-proportional Rayleigh damping would resist the rigid translation
    common = {"model": model, "n_elements_thin": 4, "n_modes": 3, "zeta1": 0.0,
              "zeta2": 0.0}
    ref = spec.make({**common, "gravity": g + a}, compiled=False)
    q_s = solve_static(ref.model).q
    moving = spec.make(
        {**common, "gravity": g},
        compiled=False,
        base_motion=lambda tt: (0.0, 0.5 * a * tt**2),
    )
    sysm = moving.model
    # free coordinates that are nodal y positions (global mesh index % 4 == 1)
    if model == "ancf":
        y_free = (sysm.elim.free % 4 == 1).astype(float)
    else:
        y_free = np.r_[np.zeros(sysm.n_modes), sysm.mesh_free % 4 == 1].astype(float)
    q = q_s + 0.5 * a * t**2 * y_free
    v = a * t * y_free
    f = sysm.force(q, v, t)
    np.testing.assert_allclose(
        sysm.mass_matrix() @ (a * y_free),
        f,
        rtol=0,
        atol=1e-7 * np.abs(sysm.mass_matrix() @ (a * y_free)).max(),
    )
    # and the CasADi force function agrees (MechanicalSystem contract)
    fn = sysm.force_function()
    np.testing.assert_allclose(
        np.asarray(fn(q, v, t, sysm.parameter_vector())).ravel(),
        f,
        rtol=0,
        atol=1e-12 * np.abs(f).max(),
    )


@pytest.mark.parametrize(
    "values",
    [
        {"model": "modal"},
        {"model": "hybrid", "n_modes": 9},
        {"n_elements_thin": 0},
        {"E": -1.0},
    ],
)
def test_bad_input_raises(values):
    with pytest.raises(ValueError):
        get_scene("stepped_beam").make(values, compiled=False)


def test_hybrid_is_a_mechanical_system_with_consistent_jacobians():
    # Source: MechanicalSystem contract (docs/CONTRACTS.md) and central differences of
    # f (error O(h^2) ~ 1e-8 of |K| with h = 1e-7 m on a 1e-3 m state perturbation).
    base = (
        get_scene("stepped_beam")
        .make({"model": "hybrid", "n_elements_thin": 3}, compiled=False)
        .model
    )
    sysm = HybridBeam(
        base.modal,
        base.mesh,
        gravity=(0.0, -9.81),
        base_motion=lambda t: (1e-4 * t**2, 1e-3 * ca.sin(5 * t)),
        damping=RayleighDamping(0.1, 1e-4),
        compiled=False,
    )
    check_system(sysm)
    rng = np.random.default_rng(7)
    q = sysm.initial_state()[0] + 1e-3 * rng.standard_normal(sysm.n_dof)
    v = 1e-2 * rng.standard_normal(sysm.n_dof)
    t = 0.3
    f = sysm.force(q, v, t)
    fn = sysm.force_function()
    np.testing.assert_allclose(
        np.asarray(fn(q, v, t, sysm.parameter_vector())).ravel(),
        f,
        rtol=0,
        atol=1e-12 * np.abs(f).max(),
    )
    K, C = sysm.force_jacobians(q, v, t)
    h = 1e-7
    Kfd = np.column_stack(
        [
            (sysm.force(q - h * e, v, t) - sysm.force(q + h * e, v, t)) / (2 * h)
            for e in np.eye(sysm.n_dof)
        ]
    )
    Cfd = np.column_stack(
        [
            (sysm.force(q, v - h * e, t) - sysm.force(q, v + h * e, t)) / (2 * h)
            for e in np.eye(sysm.n_dof)
        ]
    )
    Kd = K.toarray()
    np.testing.assert_allclose(Kd, Kfd, rtol=0, atol=1e-6 * np.abs(Kd).max())
    np.testing.assert_allclose(
        C.toarray(), Cfd, rtol=0, atol=1e-6 * np.abs(Kd).max() * 1e-4
    )
    M = sysm.mass_matrix().toarray()
    np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-15 * np.abs(M).max())
    assert np.linalg.eigvalsh(M).min() > 0


def test_hybrid_and_ancf_agree_on_the_large_gravity_sag():
    # Source: the two models of the same beam.  Under its own weight the thin part sags
    # by ~10% of its length (geometrically nonlinear), while the stiff part deflects by
    # ~1% of its length with a joint slope w' ~ 0.02.  The hybrid's linear modal
    # kinematics neglects the stiff part's foreshortening int w'^2 / 2 dp ~ 1.3e-5 m,
    # which shifts tip_x by that much; tip_y agrees to the discretization (~1e-6 m) with
    # converged meshes (ANCF 4 + 16, hybrid 2 modes + 16).
    a = static_analysis(
        "stepped_beam",
        {"model": "ancf", "n_elements_stiff": 4, "n_elements_thin": 16},
        compiled=False,
    )
    b = static_analysis(
        "stepped_beam",
        {"model": "hybrid", "n_modes": 2, "n_elements_thin": 16},
        compiled=False,
    )
    assert float(a.tip_y) < -0.05  # a large deflection indeed
    np.testing.assert_allclose(
        [float(b.tip_x), float(b.tip_y)],
        [float(a.tip_x), float(a.tip_y)],
        rtol=0,
        atol=3e-5,
    )
    np.testing.assert_allclose(float(b.tip_y), float(a.tip_y), rtol=0, atol=5e-6)
