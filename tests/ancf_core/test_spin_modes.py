"""Modes at hub speed (``ancf modes SCENE --spin OMEGA``) against independent refs.

References (each computed here, nothing from ancfkit):

* A spinning two-degree-of-freedom oscillator in its rotating frame,
  x'' - 2 W y' + (k1 - W^2) x = 0, y'' + 2 W x' + (k2 - W^2) y = 0: the characteristic
  polynomial s^4 + (k1 + k2 + 2 W^2) s^2 + (k1 - W^2)(k2 - W^2) = 0 (Meirovitch,
  Methods of Analytical Dynamics, 1970, sec. 6.9: gyroscopic stabilization when both
  k - W^2 < 0 and the discriminant is positive; divergence when one is negative).
* The clamped-free Euler-Bernoulli beam at rest, beta_n L from 1 + cos cosh = 0
  (``BETA_L_CLAMPED_FREE``).
* The rotating Euler-Bernoulli beam clamped at hub radius r0 under centrifugal tension
  T(x) = rho A W^2 (r0 (L - x) + (L^2 - x^2) / 2), written in this file:
  out of the rotation plane EI w'''' - (T w')' = rho A w^2 w; in the plane the lateral
  component of the centrifugal force softens, EI v'''' - (T v')' - rho A W^2 v =
  rho A w^2 v (inextensible: the Coriolis coupling to the axial motion drops out);
  Chebyshev collocation in the dimensionless form (Trefethen, Spectral Methods in
  MATLAB, 2000, ch. 7).
* Kinematics of the straight chain on the axis: a line on the axis does not feel the
  rotation, so in the co-rotating frame its modes are the non-rotating hanging chain's
  omega_k shifted by -+ W (z = x + i y: s = i (omega_k - W)); omega_k from the scene's
  ordinary modal analysis at rest (a different code path: symmetric eigenproblem about
  the static equilibrium without any rotating-frame force).
"""

import json

import numpy as np
import pytest
import scipy.linalg as sla
from reference_solutions import BETA_L_CLAMPED_FREE

from ancf_core.cli import main
from ancf_core.scene_analysis import modal_analysis
from ancf_core.scenes.rotating_strip import section_properties
from ancf_core.solvers.gyroscopic import solve_gyroscopic_modes
from ancf_core.spin_analysis import spin_modal_analysis

# The rotating strip's defaults (paper, section 5): L, width, thickness, density, E, nu,
# hub radius.
L, B, T, RHO, E, NU, R0 = 0.7, 0.015, 1e-4, 750.0, 1e7, 0.3, 0.02


def cheb(N):
    """Chebyshev points x_j = cos(pi j / N) and differentiation matrix (Trefethen)."""
    x = np.cos(np.pi * np.arange(N + 1) / N)
    c = np.hstack([2.0, np.ones(N - 1), 2.0]) * (-1.0) ** np.arange(N + 1)
    X = np.tile(x, (N + 1, 1)).T
    D = np.outer(c, 1.0 / c) / (X - X.T + np.eye(N + 1))
    return D - np.diag(D.sum(axis=1)), x


def rotating_beam_omegas(EI, rhoA, length, r0, spin, in_plane, N=40, count=4):
    """Lowest frequencies [rad/s] of the rotating clamped-free beam (module docstring).

    Dimensionless: x = s / L, lambda = omega^2 rho A L^4 / EI, W~^2 = W^2 rho A L^4 / EI
    (the boundary rows and the fourth derivative then have comparable scale; in SI
    units EI = 1e-8 N m^2 makes QZ return spurious roots).  N = 40 is converged to
    1e-9 (N = 60 gives the same digits).
    """
    unit2 = EI / (rhoA * length**4)
    w2 = spin**2 / unit2
    a = r0 / length
    D, x = cheb(N)
    s = (1.0 - x) / 2.0  # index 0: the clamp; index N: the free end
    D1 = -2.0 * D
    D2 = D1 @ D1
    D3 = D2 @ D1
    tension = w2 * (a * (1 - s) + (1 - s**2) / 2)
    dtension = -w2 * (a + s)
    A = D3 @ D1 - np.diag(tension) @ D2 - np.diag(dtension) @ D1
    if in_plane:
        A = A - w2 * np.eye(N + 1)
    Bm = np.eye(N + 1)
    eye = np.eye(N + 1)
    for row, values in {0: eye[0], 1: D1[0], N - 1: D2[N], N: D3[N]}.items():
        A[row], Bm[row] = values, 0.0
    lam = sla.eigvals(A, Bm)
    lam = lam[np.isfinite(lam)]
    lam = np.sort(lam.real[(abs(lam.imag) < 1e-8 * abs(lam.real)) & (lam.real > 0)])
    return np.sqrt(lam[:count] * unit2)


def polarization(ds):
    """Return the dominant displacement component (x, y, z) of every mode."""
    shape = ds.mode_shape_real.values + 1j * ds.mode_shape_imag.values
    amplitude = np.abs(shape).sum(axis=1)  # (mode, component)
    return np.array([str(c) for c in ds.component.values])[amplitude.argmax(axis=1)]


# ------------------------------------------------------------- the eigen solve
@pytest.mark.parametrize(
    "k1, k2, W, stable",
    [
        (4.0, 9.0, 0.5, True),  # K positive definite
        (4.0, 9.0, 3.5, True),  # both k - W^2 < 0: gyroscopically stabilized
        (4.0, 9.0, 2.2, False),  # k1 - W^2 < 0 < k2 - W^2: divergence
    ],
)
def test_two_dof_spinning_oscillator(k1, k2, W, stable):
    """Eigenvalues match the roots of the characteristic quartic to 1e-12."""
    M = np.eye(2)
    G = np.array([[0.0, -2 * W], [2 * W, 0.0]])
    K = np.diag([k1 - W**2, k2 - W**2])
    res = solve_gyroscopic_modes(M, G, K, count=2)
    roots = np.roots([1, 0, k1 + k2 + 2 * W**2, 0, (k1 - W**2) * (k2 - W**2)])
    expected = roots[
        (roots.imag > 1e-9) | ((abs(roots.imag) <= 1e-9) & (roots.real > 0))
    ]
    expected = expected[np.argsort(abs(expected))]
    np.testing.assert_allclose(res.eigenvalues, expected, rtol=1e-12, atol=1e-12)
    assert bool(np.all(res.growth_rate < 1e-12)) == stable


def test_solver_refuses_bad_count():
    with pytest.raises(ValueError, match="count"):
        solve_gyroscopic_modes(np.eye(2), np.zeros((2, 2)), np.eye(2), count=3)
    with pytest.raises(ValueError, match="count"):
        solve_gyroscopic_modes(np.eye(2), np.zeros((2, 2)), np.eye(2), count=0)


# ------------------------------------------------------------ the rotating strip
def strip_section():
    EA, EI_weak, EI_strong, _, _ = section_properties(B, T, E, NU, RHO)
    return EI_weak, EI_strong, RHO * B * T


def test_strip_at_zero_spin_is_the_cantilever():
    """Spin 0, no gravity: the lateral (weak, edgewise: in the rotation plane) bending
    frequencies are beta_n^2 sqrt(EI / (rho A L^4)), 16 elements within 2e-4 (the
    mesh: measured 1.5e-4 for mode 4, 4e-5 for mode 3)."""
    EI_weak, _, rhoA = strip_section()
    ds = spin_modal_analysis("rotating_strip", {"gravity": 0.0}, 0.0, count=4)
    assert list(polarization(ds)) == ["y"] * 4
    exact = BETA_L_CLAMPED_FREE[:4] ** 2 * np.sqrt(EI_weak / (rhoA * L**4))
    np.testing.assert_allclose(ds.omega.values, exact, rtol=2e-4)
    assert int(ds.attrs["n_unstable"]) == 0


def test_strip_out_of_plane_modes_stiffen_like_the_rotating_beam():
    """Vertical (strong) bending at W = 0.5 and 2 rad/s: centrifugal stiffening, no
    softening; the first vertical mode within 1e-4 of the rotating beam (measured 4e-6
    and 4e-5) -- and it rose by 1.2 % and 18 % from rest."""
    _, EI_strong, rhoA = strip_section()
    rest = rotating_beam_omegas(EI_strong, rhoA, L, R0, 0.0, in_plane=False)[0]
    for spin, rise in ((0.5, 0.01), (2.0, 0.15)):
        ds = spin_modal_analysis("rotating_strip", {"gravity": 0.0}, spin, count=10)
        vertical = ds.omega.values[polarization(ds) == "z"]
        ref = rotating_beam_omegas(EI_strong, rhoA, L, R0, spin, in_plane=False)[0]
        np.testing.assert_allclose(vertical[0], ref, rtol=1e-4)
        assert ref / rest - 1 > rise


def test_strip_in_plane_modes_converge_to_the_rotating_beam():
    """Lateral (in the rotation plane) bending at W = 0.5 rad/s: the centrifugal
    boundary layer sqrt(EI / T) ~ 0.02 L at the clamp needs the mesh; 16 -> 32 elements
    cuts every error by more than 4 (measured 6.2) to below 5e-3 for mode 1 and 5e-4
    for modes 2-4 (measured 3.5e-3, 2.8e-4).  The in-plane softening is essential: the
    out-of-plane equation with the same EI is off by a factor > 1.3 for mode 1."""
    EI_weak, _, rhoA = strip_section()
    spin = 0.5
    ref = rotating_beam_omegas(EI_weak, rhoA, L, R0, spin, in_plane=True)
    errors = []
    for n_elements in (16, 32):
        ds = spin_modal_analysis(
            "rotating_strip", {"gravity": 0.0, "n_elements": n_elements}, spin, count=6
        )
        lateral = ds.omega.values[polarization(ds) == "y"][:4]
        errors.append(np.abs(lateral / ref - 1))
    assert np.all(errors[1] < errors[0] / 4)
    assert errors[1][0] < 5e-3 and np.all(errors[1][1:] < 5e-4)
    flap = rotating_beam_omegas(EI_weak, rhoA, L, R0, spin, in_plane=False)
    assert flap[0] / ref[0] > 1.3


# ------------------------------------------------------------------ helicoseir
def test_straight_chain_on_the_axis_sees_the_frame_shift():
    """Chain pinned on the axis (attachment_radius 0) at W = 3 rad/s (below omega_1):
    the co-rotating frequencies are |omega_k - W| and omega_k + W of the chain at rest
    (1e-7: both from the same mesh; measured 1e-10)."""
    params = {"attachment_radius": 0.0, "n_elements": 8}
    spin = 3.0
    rest = modal_analysis(
        "helicoseir", {**params, "omega": 0.0}, count=10, about="static"
    ).omega.values[::2]  # the x / y pairs of the axisymmetric chain
    ds = spin_modal_analysis("helicoseir", params, spin, count=6)
    expected = np.sort(np.concatenate([np.abs(rest - spin), rest + spin]))[:6]
    np.testing.assert_allclose(np.sort(ds.omega.values), expected, rtol=1e-7)
    assert ds.attrs["param_model"] == "3d_rotating" and ds.attrs["spin"] == spin


# ------------------------------------------------------------------------- CLI
def test_cli_spin_json(capsys, tmp_path):
    out = tmp_path / "spin.nc"
    code = main(
        [
            "modes",
            "rotating_strip",
            "--spin",
            "0.5",
            "--count",
            "2",
            "--set",
            "gravity=0",
            "-o",
            str(out),
            "--json",
        ]
    )
    assert code == 0
    res = json.loads(capsys.readouterr().out)
    assert res["spin"] == 0.5 and len(res["frequency"]) == 2
    EI_weak, _, rhoA = strip_section()
    ref = rotating_beam_omegas(EI_weak, rhoA, L, R0, 0.5, in_plane=True)[0] / (
        2 * np.pi
    )
    np.testing.assert_allclose(res["frequency"][0], ref, rtol=3e-2)  # 16 elements
    assert out.exists()


@pytest.mark.parametrize(
    "args, needle",
    [
        (["modes", "cantilever", "--spin", "1"], "scene 'cantilever' has no hub speed"),
        (["modes", "rotating_strip", "--spin", "nan"], "--spin must be finite"),
        (["modes", "rotating_strip", "--spin", "inf"], "--spin must be finite"),
        (["modes", "rotating_strip", "--spin", "1", "--set", "omega=2"], "--set omega"),
        (
            ["modes", "rotating_strip", "--spin", "1", "--about", "static"],
            "--about static",
        ),
        (["modes", "helicoseir", "--spin", "1", "--set", "drive=free"], "drive='free'"),
    ],
)
def test_cli_spin_bad_input(args, needle, capsys):
    assert main(args) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
