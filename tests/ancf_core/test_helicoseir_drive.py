"""The helicoseir scene's drive options for the higher whirls: drag, shape, spin-up.

References: linear drag D = c M on the absolute velocity of a chain pinned on the
axis removes angular momentum about the axis at exactly dL_z/dt = -c L_z (gravity is
along the axis, the pin on it, internal and Kelvin-Voigt forces are torque-free), so
L_z(t) = L_z(0) exp(-c t); the straight hanging chain's mode n is J0(j0_n sqrt(h / L))
(Kolodner 1955), with n - 1 sign changes below the top.
"""

import numpy as np
import pytest
from scipy.special import j0, jn_zeros

from ancf_core.scene_simulation import simulate_scene
from ancf_core.scenes import get_scene


def test_air_drag_removes_angular_momentum_at_rate_c():
    """drive=free, drag c = 0.5 s-1: L_z(t) / L_z(0) = exp(-c t) up to t = 0.4 s; the
    step h = 2e-3 s gives an O((c h)^2) = 1e-6 relative rate error, the tolerance 1e-4
    covers the O(h^2) error of the whirling, swinging motion (as the undamped
    conservation test in test_simulation.py)."""
    c = 0.5
    ds = simulate_scene(
        "helicoseir",
        {
            "drive": "free",
            "eta": 0.0,
            "n_elements": 4,
            "initial_angle": 0.5,
            "initial_spin": 2.0,
            "drag": c,
        },
        rho_inf=1.0,
        dt=2e-3,
        t_end=0.4,
    )
    assert ds.attrs["status"] == "completed", ds.attrs["message"]
    L = ds.angular_momentum_z.values
    t = ds.time.values
    assert abs(L[0]) > 0.1
    np.testing.assert_allclose(L / L[0], np.exp(-c * t), rtol=1e-4)
    assert L[-1] / L[0] < np.exp(-c * 0.4) + 1e-3  # the drag did act (18 % down)


@pytest.mark.parametrize("mode", [1, 2, 3])
def test_initial_mode_shape_is_the_bessel_mode_unstretched(mode):
    """Nodes on a*e_x + A J0(j0_n sqrt(h / L)) e_x + z e_z; n - 1 sign changes of the
    offset below the top; unit slopes (unstretched chain); the free end at offset A."""
    A, L, a = 0.04, 1.0, 0.01
    sm = get_scene("helicoseir").make(
        {"n_elements": 24, "initial_mode": mode, "initial_amplitude": A}
    )
    qf = sm.model.expand(sm.initial_state[0], 0.0)
    pos = sm.model.node_positions(qf)
    s = np.linspace(0.0, L, pos.shape[0])
    expected = A * j0(jn_zeros(0, mode)[-1] * np.sqrt((L - s) / L))
    np.testing.assert_allclose(pos[:, 0] - a, expected, atol=1e-12)
    np.testing.assert_allclose(pos[:, 1], 0.0, atol=0)
    offset = pos[1:, 0] - a
    assert int(np.sum(np.diff(np.sign(offset)) != 0)) == mode - 1
    slopes = qf.reshape(-1, 6)[:, 3:]
    np.testing.assert_allclose(np.linalg.norm(slopes, axis=1), 1.0, rtol=1e-12)
    # the polyline through the nodes is shorter than the chain by the chord error only
    # (24 elements: O(l^2 kappa^2) < 1e-3)
    chord = np.sum(np.linalg.norm(np.diff(pos, axis=0), axis=1))
    assert 1 - 1e-3 < chord / L <= 1.0


def test_bad_drive_options_are_refused():
    spec = get_scene("helicoseir")
    with pytest.raises(ValueError, match="drag=0.1 needs model='3d'"):
        spec.make({"model": "2d", "drag": 0.1})
    with pytest.raises(ValueError, match="initial_amplitude=0.5 is too large"):
        spec.make({"initial_mode": 2, "initial_amplitude": 0.5})
    with pytest.raises(ValueError, match="drag"):
        spec.make({"drag": -1.0})


def test_spin_up_start_turns_the_crank_from_that_speed():
    """spin_up_start w0 -> omega W over T: the crank angle is w0 t + (W - w0) T (x^3 -
    x^4 / 2), x = t / T (integral of the smoothstep 3x^2 - 2x^3), so theta(T) = w0 T +
    (W - w0) T / 2 and theta grows at W after T; the top node sits at a (cos, sin)."""
    w0, W, T, a = 9.0, 12.0, 4.0, 0.01
    sm = get_scene("helicoseir").make(
        {
            "n_elements": 2,
            "spin_up_start": w0,
            "omega": W,
            "spin_up_time": T,
            "attachment_radius": a,
        }
    )
    q0 = sm.model.initial_state()[0]
    for t in (0.3, T, T + 0.7):
        x = min(t / T, 1.0)
        theta = w0 * t + (W - w0) * T * (x**3 - 0.5 * x**4) + (W - w0) * max(t - T, 0.0)
        top = sm.model.expand(q0, t)[:3]
        np.testing.assert_allclose(
            top, [a * np.cos(theta), a * np.sin(theta), 0.0], atol=1e-14
        )
