"""Time integration of scenes against independent references.

References: small-amplitude free vibration oscillates at the first clamped-free natural
frequency (beta_1 L = 1.8751, and the modal solver); undamped generalized-alpha with
rho_inf = 1 conserves the energy of a conservative system up to O(h^2); the Dataset carries
units and statistics (schema).
"""

import numpy as np
import pytest
from reference_solutions import BETA_L_CLAMPED_FREE

from ancf_core.results import check_units
from ancf_core.scene_analysis import modal_analysis
from ancf_core.scene_simulation import simulate_scene


def zero_crossing_period(t, y):
    s = np.sign(y)
    idx = np.where(s[:-1] * s[1:] < 0)[0]
    tc = t[idx] - y[idx] * (t[idx + 1] - t[idx]) / (y[idx + 1] - y[idx])
    return 2 * np.mean(np.diff(tc))


def test_small_free_vibration_matches_first_modal_frequency():
    """Released from a 1 mm first-mode shape, the tip oscillates at f1 within 0.1%.

    Generalized-alpha with 200 steps per period has a period error of about
    (omega h)^2 / 12 = 8e-5 (measured 8.3e-5 at rho_inf = 0.9). rho_inf = 0.9, not 1: the
    linear mode shape stretches the beam at second order (1e-6 strain at EA = 1e7 N:
    10 N on the slopes, accelerations of 5e4 m/s^2), which rings in the axial modes
    (omega h >> 1); undamped (rho_inf = 1) they make every Newton iteration start 2 m
    off and both integrators fail after 2-3.5 s, while rho_inf = 0.9 removes them in a
    few steps and leaves the first mode undamped to 1e-4 per period.
    """
    params = {"n_elements": 8, "initial_mode": 1, "initial_amplitude": 1e-3}
    f1 = float(modal_analysis("cantilever", {"n_elements": 8}, count=1).frequency[0])
    np.testing.assert_allclose(f1, BETA_L_CLAMPED_FREE[0] ** 2 / (2 * np.pi), rtol=1e-5)
    T = 1 / f1
    ds = simulate_scene("cantilever", params, rho_inf=0.9, dt=T / 200, t_end=3 * T)
    period = zero_crossing_period(ds.time.values, ds.tip_w.values)
    np.testing.assert_allclose(1 / period, f1, rtol=1e-3)


def test_pendulum_energy_drift_shrinks_as_h_squared():
    """Undamped, unforced: |E(t) - E(0)| over 0.2 s falls by ~4x per halving of h."""
    drift = []
    hs = [2e-3, 1e-3, 5e-4]
    for h in hs:
        ds = simulate_scene("pendulum", {"n_elements": 3}, rho_inf=1.0, dt=h, t_end=0.2)
        E = ds.total_energy.values
        scale = float(np.max(np.abs(ds.kinetic_energy.values)))
        drift.append(np.max(np.abs(E - E[0])) / scale)
    slope = np.polyfit(np.log(hs), np.log(drift), 1)[0]
    assert 1.7 < slope < 2.4, (slope, drift)
    assert drift[-1] < 1e-4


def test_simulation_dataset_schema_and_stats():
    ds = simulate_scene("pendulum", {"n_elements": 2}, dt=1e-2, t_end=0.05)
    assert check_units(ds) == []
    assert ds.position.dims == ("time", "node", "component")
    for key in ("steps", "newton_iterations", "wall_time", "cpu_time", "status"):
        assert key in ds.attrs
    assert ds.attrs["status"] == "completed"
    np.testing.assert_allclose(ds.time.values[-1], 0.05, rtol=1e-12)


def test_failed_run_keeps_partial_result():
    """An explicit method far beyond its stability limit blows up; the run says when and
    keeps the steps before the failure."""
    ds = simulate_scene("pendulum", {"n_elements": 8}, integrator="rk4", dt=5e-3, t_end=1.0)
    assert ds.attrs["status"] == "failed"
    assert "t =" in ds.attrs["message"]
    assert 1 < ds.time.size < 201


@pytest.mark.parametrize("kw, needle", [
    ({"integrator": "euler"}, "euler"),
    ({"dt": -1.0}, "dt"),
    ({"t_end": float("nan")}, "t_end"),
    ({"rho_inf": 1.5}, "rho_inf"),
])
def test_bad_simulation_arguments(kw, needle):
    with pytest.raises(ValueError, match=needle):
        simulate_scene("pendulum", {"n_elements": 2}, **kw)


def test_stepped_beam_hybrid_and_ancf_tip_histories_agree():
    """The paper's claim (section 2, Fig. 3): with the stiff part in modal coordinates the
    tip history under base motion differs negligibly from the full ANCF model.  Here:
    2 cm sine base motion at 2 Hz, identified damping; the difference stays below 1% of
    the tip's excursion (observed ~0.1%)."""
    ts = {}
    for model in ("ancf", "hybrid"):
        ds = simulate_scene("stepped_beam", {"model": model}, dt=2e-3, t_end=1.0)
        assert ds.attrs["status"] == "completed", ds.attrs["message"]
        ts[model] = ds.tip_y.values
    excursion = np.ptp(ts["ancf"])
    assert excursion > 0.01
    np.testing.assert_allclose(ts["hybrid"], ts["ancf"], rtol=0, atol=0.01 * excursion)


def test_free_helicoseir_conserves_angular_momentum_about_the_axis():
    """Pinned on the axis, undriven, undamped: gravity (along the axis) and the pin (on
    the axis) exert no torque about it, so L_z is conserved (generalized-alpha with
    rho_inf = 1 conserves it up to O(h^2); the run starts inclined at 0.5 rad, spinning
    at 2 rad/s, so the chain swings and whirls)."""
    ds = simulate_scene("helicoseir", {"drive": "free", "eta": 0.0, "n_elements": 4,
                                       "initial_angle": 0.5, "initial_spin": 2.0},
                        rho_inf=1.0, dt=2e-3, t_end=0.4)
    assert ds.attrs["status"] == "completed", ds.attrs["message"]
    L = ds.angular_momentum_z.values
    assert abs(L[0]) > 0.1
    np.testing.assert_allclose(L, L[0], rtol=1e-4)
    # the chain really moves: the free end swings inward under gravity
    assert np.ptp(ds.free_end_radius.values) > 0.01
