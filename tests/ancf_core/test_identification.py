"""Tests of modal identification (ancf_core.identification), Rayleigh damping relations
(ancf_core.model.damping) and the ``ancf identify`` subcommand (ancf_core.cli.identify).

References: synthetic free-decay records generated here with known modal parameters
(seeded ``np.random.default_rng``), the Rayleigh relation zeta = alpha/(2 omega) + beta
omega/2 (paper eq. 3 with the modal equation), the complex eigenvalues of a small damped
system, and the Euler-Bernoulli cantilever frequency f_1 = (1.8751^2 / (2 pi L^2))
sqrt(E I / (rho A)).
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np
import pytest
import scipy.linalg
import xarray as xr

import ancf_core.scene_analysis
from ancf_core.identification import (
    MIN_SAMPLES,
    IdentificationOptions,
    ModalFit,
    fit_youngs_modulus,
    identify_modes,
    match_youngs_modulus,
    rayleigh_from_fit,
    rayleigh_std_from_fit,
    read_decay_record,
)
from ancf_core.cli.identify import add_identify_parser, modal_fit_dataset
from ancf_core.model.damping import modal_damping_ratio, rayleigh_coefficients

# Reference record, like the shared stepped-beam record: 500 Hz camera, 8 s, first mode
# 2.5 Hz; offset and drift of the camera's reference line of the order of millimetres.
FS = 500.0
DURATION = 8.0
F1 = 2.5
ZETA = (0.01, 0.005)
AMPLITUDE = (0.02, 0.006)
PHASE = (0.3, -1.0)
OFFSET = 3.0e-3
DRIFT = 5.0e-4


def synthesize(
    rng: np.random.Generator,
    frequency,
    zeta=ZETA,
    amplitude=AMPLITUDE,
    phase=PHASE,
    *,
    fs: float = FS,
    duration: float = DURATION,
    noise: float = 0.01,
    offset: float = OFFSET,
    drift: float = DRIFT,
    curvature: float = 0.0,
):
    """Return (t, y): damped modes x'' + 2 zeta omega x' + omega^2 x = 0 plus trend and
    white noise of standard deviation ``noise`` times the initial amplitude, the sum of
    the modal amplitudes."""
    t = np.arange(int(round(duration * fs))) / fs
    y = offset + drift * t + curvature * (t / duration) ** 2
    for f, z, a, p in zip(frequency, zeta, amplitude, phase, strict=True):
        omega = 2.0 * np.pi * f
        y = y + a * np.exp(-z * omega * t) * np.cos(
            omega * math.sqrt(1.0 - z**2) * t + p
        )
    return t, y + rng.normal(0.0, noise * float(np.sum(amplitude)), t.size)


# ---------------------------------------------------------------- Rayleigh coefficients


def test_rayleigh_hand_example():
    # Eq. 4 by hand: omega = (10, 30) rad/s, zeta = (0.02, 0.02):
    # alpha = 2*10*30*(0.02*30 - 0.02*10)/(900 - 100) = 0.3,
    # beta = 2*(0.02*30 - 0.02*10)/(900 - 100) = 0.001.
    alpha, beta = rayleigh_coefficients(10.0, 30.0, 0.02, 0.02)
    assert alpha == pytest.approx(0.3, rel=1e-14, abs=0.0)
    assert beta == pytest.approx(0.001, rel=1e-14, abs=0.0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rayleigh_reproduces_targets(seed):
    rng = np.random.default_rng(seed)
    w1 = rng.uniform(1.0, 100.0)
    w2 = w1 * rng.uniform(1.5, 10.0)
    z1, z2 = rng.uniform(0.001, 0.05, 2)
    alpha, beta = rayleigh_coefficients(w1, w2, z1, z2)
    # Closed form: the modal relation of eq. 3 gives back the two targets.
    np.testing.assert_allclose(
        modal_damping_ratio(np.array([w1, w2]), alpha, beta),
        [z1, z2],
        rtol=1e-12,
        atol=0.0,
    )
    # Independent: the 2x2 linear system zeta_i = alpha/(2 w_i) + beta w_i/2.
    a = np.array([[1.0 / (2.0 * w1), w1 / 2.0], [1.0 / (2.0 * w2), w2 / 2.0]])
    np.testing.assert_allclose(
        [alpha, beta], np.linalg.solve(a, [z1, z2]), rtol=1e-10, atol=0.0
    )


def test_rayleigh_damped_eigenvalues():
    # A 3-DOF spring-mass chain with D = alpha M + beta K: the complex eigenvalues
    # lambda of the first-order form give zeta = -Re(lambda)/|lambda| for every mode,
    # exactly the Rayleigh relation; the two lowest are the targets.
    m = np.diag([1.0, 2.0, 1.5])
    k = 1.0e4 * np.array([[2.0, -1.0, 0.0], [-1.0, 2.0, -1.0], [0.0, -1.0, 1.0]])
    omega = np.sqrt(scipy.linalg.eigh(k, m, eigvals_only=True))
    alpha, beta = rayleigh_coefficients(omega[0], omega[1], 0.02, 0.01)
    d = alpha * m + beta * k
    n = m.shape[0]
    a = np.block(
        [
            [np.zeros((n, n)), np.eye(n)],
            [-np.linalg.solve(m, k), -np.linalg.solve(m, d)],
        ]
    )
    lam = np.linalg.eigvals(a)
    lam = np.sort_complex(lam[lam.imag > 0])
    lam = lam[np.argsort(np.abs(lam))]
    zeta = -lam.real / np.abs(lam)
    # Eigenvalues of a 6x6 non-symmetric matrix: accurate to ~1e-13 relative.
    np.testing.assert_allclose(zeta[:2], [0.02, 0.01], rtol=1e-10, atol=0.0)
    np.testing.assert_allclose(
        zeta[2], modal_damping_ratio(omega[2], alpha, beta), rtol=1e-10
    )
    np.testing.assert_allclose(np.abs(lam), omega, rtol=1e-10)


@pytest.mark.parametrize(
    ("args", "name"),
    [
        ((0.0, 2.0, 0.01, 0.01), "omega1"),
        ((3.0, 3.0, 0.01, 0.01), "omega2"),
        ((3.0, 2.0, 0.01, 0.01), "omega2"),
        ((1.0, 2.0, -0.01, 0.01), "zeta1"),
        ((1.0, 2.0, 0.01, float("nan")), "zeta2"),
        (("a", 2.0, 0.01, 0.01), "omega1"),
    ],
)
def test_rayleigh_rejects(args, name):
    with pytest.raises(ValueError, match=name):
        rayleigh_coefficients(*args)


def test_modal_damping_ratio_rejects():
    with pytest.raises(ValueError, match="omega"):
        modal_damping_ratio([1.0, 0.0], 0.1, 0.01)
    with pytest.raises(ValueError, match="beta"):
        modal_damping_ratio(1.0, 0.1, float("inf"))


def _fit_with(frequency, zeta, covariance) -> ModalFit:
    z = np.zeros(2)
    return ModalFit(
        np.asarray(frequency),
        np.asarray(zeta),
        z,
        z,
        z,
        z,
        z,
        z,
        np.asarray(covariance),
        z,
        0.0,
        FS,
        DURATION,
        4000,
        2,
    )


def test_rayleigh_std_against_central_differences():
    # First-order propagation with the Jacobian of eq. 4 taken by central differences of
    # rayleigh_coefficients (independent of the analytic partial derivatives).
    rng = np.random.default_rng(7)
    f = np.array([2.5, 14.0])
    z = np.array([0.012, 0.0045])
    g = rng.normal(size=(4, 4))
    cov = 1e-8 * g @ g.T
    x0 = np.concatenate([f, z])

    def coefficients(x):
        return np.array(
            rayleigh_coefficients(2 * np.pi * x[0], 2 * np.pi * x[1], x[2], x[3])
        )

    jac = np.empty((2, 4))
    for i in range(4):
        step = 1e-6 * x0[i]
        e = np.zeros(4)
        e[i] = step
        jac[:, i] = (coefficients(x0 + e) - coefficients(x0 - e)) / (2 * step)
    expected = np.sqrt(np.diag(jac @ cov @ jac.T))
    # Central differences with a 1e-6 relative step: truncation ~1e-12, round-off
    # ~1e-10.
    np.testing.assert_allclose(
        rayleigh_std_from_fit(_fit_with(f, z, cov)), expected, rtol=1e-6
    )
    np.testing.assert_allclose(
        rayleigh_from_fit(_fit_with(f, z, cov)), coefficients(x0), rtol=1e-14, atol=0.0
    )


# ---------------------------------------------------------------- identification


def assert_trend(fit, t, expected):
    # The fitted offset + drift polynomial, evaluated over the record, against the
    # truth. Its standard uncertainty is ~ sigma sqrt((d + 1) / N) <= 2.6e-4 m * 0.03 =
    # 8e-6 m at 1 % noise; 6e-5 m allows for its correlation with the slowly decaying
    # first mode.
    fitted = np.polynomial.polynomial.polyval(t - t[0], fit.trend)
    np.testing.assert_allclose(fitted, expected, rtol=0.0, atol=6e-5)


@pytest.mark.parametrize("noise", [0.001, 0.01])
@pytest.mark.parametrize("ratio", [3.0, 5.0, 6.3])
def test_identify_recovers_truth(ratio, noise):
    # Issue 7: frequencies within 0.1 %, damping ratios within 5 % at 1 % noise, modes 3
    # or more apart (6.3: the stepped beam's ratio is about 6), offset and drift added.
    rng = np.random.default_rng(int(ratio * 10 + noise * 1000))
    f = np.array([F1, F1 * ratio])
    t, y = synthesize(rng, f, noise=noise)
    fit = identify_modes(t, y, n_modes=2)
    np.testing.assert_allclose(fit.frequency, f, rtol=1e-3, atol=0.0)
    np.testing.assert_allclose(fit.damping_ratio, ZETA, rtol=0.05, atol=0.0)
    # The stated uncertainties are honest: truth within 5 standard uncertainties (a
    # 5-sigma miss has probability 6e-7 per number if the covariance is right).
    assert np.all(np.abs(fit.frequency - f) < 5 * fit.frequency_std)
    assert np.all(np.abs(fit.damping_ratio - ZETA) < 5 * fit.damping_ratio_std)
    assert np.all(np.abs(fit.amplitude - AMPLITUDE) < 5 * fit.amplitude_std)
    assert_trend(fit, t, OFFSET + DRIFT * t)
    # Residual rms is the noise level (white noise, 4000 samples: 2 % sampling error).
    np.testing.assert_allclose(fit.residual_rms, noise * sum(AMPLITUDE), rtol=0.05)
    assert fit.n_modes == 2 and "matrix pencil" in fit.method


def test_identify_time_origin_invariant():
    # The model is written in tau = t - t[0]: a record whose clock starts at 1000 s
    # identifies the same modes (up to the round-off of t at 1000 s, ~1e-13 s).
    rng = np.random.default_rng(21)
    t, y = synthesize(rng, [F1, 5 * F1])
    fit0 = identify_modes(t, y, n_modes=2)
    fit1 = identify_modes(t + 1000.0, y, n_modes=2)
    np.testing.assert_allclose(fit1.frequency, fit0.frequency, rtol=1e-9, atol=0.0)
    np.testing.assert_allclose(fit1.damping_ratio, fit0.damping_ratio, rtol=1e-6)
    np.testing.assert_allclose(fit1.amplitude, fit0.amplitude, rtol=1e-6)


def test_identify_separates_close_modes():
    # Two lightly damped modes only 15 % apart (about 3 frequency resolutions 1/T
    # apart): the pencil plus least squares resolves them; same accuracy targets as
    # above.
    rng = np.random.default_rng(11)
    f = np.array([F1, 1.15 * F1])
    t, y = synthesize(rng, f, amplitude=(0.02, 0.01))
    fit = identify_modes(t, y, n_modes=2)
    np.testing.assert_allclose(fit.frequency, f, rtol=1e-3, atol=0.0)
    np.testing.assert_allclose(fit.damping_ratio, ZETA, rtol=0.05, atol=0.0)


def test_identify_returns_lowest_modes_and_fits_higher():
    # Three modes in the record, two requested: the two lowest come back, the third is
    # fitted too (so that it does not bias them).
    rng = np.random.default_rng(12)
    f = np.array([F1, 5 * F1, 14 * F1])
    t, y = synthesize(
        rng, f, (0.01, 0.005, 0.004), (0.02, 0.006, 0.004), (0.3, -1.0, 2.0)
    )
    fit = identify_modes(t, y, n_modes=2)
    np.testing.assert_allclose(fit.frequency, f[:2], rtol=1e-3, atol=0.0)
    np.testing.assert_allclose(fit.damping_ratio, ZETA, rtol=0.05, atol=0.0)
    assert fit.n_fitted_modes == 3


@pytest.mark.parametrize("curvature", [2e-3, 2e-2])
def test_identify_curved_drift(curvature):
    # A curved drift (2 and 20 mm over the record, 8 and 80 noise std) is not linear:
    # the F-test on the residual raises the drift degree to 2 and the modes stay as
    # accurate.
    rng = np.random.default_rng(13)
    f = np.array([F1, 5 * F1])
    t, y = synthesize(rng, f, curvature=curvature)
    fit = identify_modes(t, y, n_modes=2)
    np.testing.assert_allclose(fit.frequency, f, rtol=1e-3, atol=0.0)
    np.testing.assert_allclose(fit.damping_ratio, ZETA, rtol=0.05, atol=0.0)
    assert any("drift degree raised to 2" in note for note in fit.notes)
    assert_trend(fit, t, OFFSET + DRIFT * t + curvature * (t / DURATION) ** 2)


@pytest.mark.parametrize("duration", [0.6, 1.0])
def test_identify_refuses_too_short(duration):
    # 1.5 and 2.5 cycles of the 2.5 Hz mode: below the 3-cycle rule.
    rng = np.random.default_rng(14)
    t, y = synthesize(rng, [F1, 5 * F1], duration=duration)
    with pytest.raises(ValueError, match="too short"):
        identify_modes(t, y, n_modes=2)


def test_identify_accepts_just_long_enough():
    # 1.3 s = 3.25 cycles of the first mode: accepted; accuracy is lower than for 8 s,
    # so only the frequency (0.1 %) is asserted.
    rng = np.random.default_rng(15)
    t, y = synthesize(rng, [F1, 5 * F1], duration=1.3, noise=0.001)
    fit = identify_modes(t, y, n_modes=2)
    np.testing.assert_allclose(fit.frequency, [F1, 5 * F1], rtol=1e-3, atol=0.0)


@pytest.mark.parametrize(
    ("fs", "n_modes", "match"),
    [
        # 15 Hz / 36 Hz = 0.42 fs, above the 0.4 fs rule
        (36.0, 2, "too coarse"),
        # 15 Hz exactly at the Nyquist frequency: not identifiable
        (30.0, 2, "only 1 significant mode"),
        # a third mode requested that is not in the record
        (FS, 3, "only 2 significant mode"),
    ],
)
def test_identify_refuses_too_coarse(fs, n_modes, match):
    rng = np.random.default_rng(16)
    t, y = synthesize(rng, [F1, 6 * F1], fs=fs)
    with pytest.raises(ValueError, match=match):
        identify_modes(t, y, n_modes=n_modes)


def test_identify_refuses_pure_noise():
    rng = np.random.default_rng(17)
    t = np.arange(4000) / FS
    with pytest.raises(ValueError, match="no significant oscillation"):
        identify_modes(t, rng.normal(size=t.size), n_modes=1)


@pytest.mark.parametrize(
    ("t", "y", "n_modes", "match"),
    [
        (np.arange(100.0), np.zeros(99), 1, "equal length"),
        (np.arange(10.0), np.ones(10), 1, "fewer than"),
        (np.arange(100.0), np.r_[np.ones(99), np.nan], 1, "finite"),
        (np.r_[np.arange(50.0), np.arange(51.0, 101.0)], np.ones(100), 1, "uniformly"),
        (np.arange(100.0)[::-1], np.ones(100), 1, "increasing"),
        (np.arange(100.0), np.ones(100), 1, "constant"),
        (np.arange(100.0), np.sin(np.arange(100.0)), 0, "n_modes"),
    ],
)
def test_identify_validates_inputs(t, y, n_modes, match):
    with pytest.raises(ValueError, match=match):
        identify_modes(t, y, n_modes=n_modes)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"drift_degree": -1}, "drift_degree"),
        ({"pencil_order": 1}, "pencil_order"),
        ({"min_cycles": 0.5}, "min_cycles"),
        ({"max_frequency_fraction": 0.6}, "max_frequency_fraction"),
        ({"min_significance": 0.0}, "min_significance"),
        ({"max_damping_ratio": 1.0}, "max_damping_ratio"),
    ],
)
def test_options_validate(kwargs, name):
    with pytest.raises(ValueError, match=name):
        IdentificationOptions(**kwargs)


def test_rayleigh_round_trip():
    # Modes damped by known Rayleigh coefficients (zeta_i from eq. 3's modal relation);
    # identification then eq. 4 gives alpha, beta back within 5 standard uncertainties
    # and within 5 % (alpha, beta are linear in the damping ratios, identified within ~1
    # %).
    alpha, beta = 0.3, 1.2e-4
    f = np.array([F1, 6 * F1])
    zeta = modal_damping_ratio(2 * np.pi * f, alpha, beta)
    t, y = synthesize(np.random.default_rng(18), f, zeta, noise=0.001)
    fit = identify_modes(t, y, n_modes=2)
    est = np.array(rayleigh_from_fit(fit))
    std = np.array(rayleigh_std_from_fit(fit))
    assert np.all(np.abs(est - [alpha, beta]) < 5 * std)
    np.testing.assert_allclose(est, [alpha, beta], rtol=0.05, atol=0.0)


@pytest.mark.slow
def test_uncertainty_calibrated():
    # Monte Carlo over 60 seeded records: the errors divided by the stated standard
    # uncertainties must have unit standard deviation; with 60 draws the sample standard
    # deviation itself scatters by 1/sqrt(120) = 9 %, so [0.7, 1.3] is beyond 3 sigma.
    f = np.array([F1, 5 * F1])
    z_scores = []
    for seed in range(60):
        t, y = synthesize(np.random.default_rng(1000 + seed), f)
        fit = identify_modes(t, y, n_modes=2)
        z_scores.append(
            np.r_[
                (fit.frequency - f) / fit.frequency_std,
                (fit.damping_ratio - ZETA) / fit.damping_ratio_std,
            ]
        )
    spread = np.std(np.array(z_scores), axis=0)
    assert np.all((spread > 0.7) & (spread < 1.3)), spread


# ---------------------------------------------------------------- Young's modulus


def cantilever_frequency(E, L=0.4, d=0.6e-3, rho=7850.0):
    """Euler-Bernoulli clamped-free first frequency [Hz] of a round rod, beta_1 L =
    1.8751."""
    area = np.pi * d**2 / 4
    inertia = np.pi * d**4 / 64
    return (
        1.875104068711961**2 / (2 * np.pi * L**2) * np.sqrt(E * inertia / (rho * area))
    )


def test_fit_youngs_modulus_cantilever():
    # f_1 is proportional to sqrt(E) (closed form above): one step recovers E exactly.
    e_true, e_model = 1.93e11, 2.06e11
    e = fit_youngs_modulus(
        cantilever_frequency(e_true), cantilever_frequency(e_model), e_model
    )
    assert e == pytest.approx(e_true, rel=1e-12, abs=0.0)


def test_match_youngs_modulus_prestressed():
    # f^2 = a E + b (a prestress adds b): the root E* = (f^2 - b) / a; the fixed-point
    # iteration converges to rtol 1e-10 in frequency, i.e. 2e-10 relative in E (times
    # f^2 / (a E*) = 1.25 here).
    a, b, f = 3.0e-11, 1.5, 3.0
    e, f_model = match_youngs_modulus(
        f, lambda E: math.sqrt(a * E + b), 2.06e11, rtol=1e-10
    )
    assert e == pytest.approx((f**2 - b) / a, rel=1e-9, abs=0.0)
    assert f_model == pytest.approx(f, rel=1e-10, abs=0.0)


@pytest.mark.parametrize(
    ("args", "name"),
    [
        ((0.0, 1.0, 1.0), "f_measured"),
        ((1.0, -1.0, 1.0), "f_model"),
        ((1.0, 1.0, np.nan), "E_model"),
    ],
)
def test_fit_youngs_modulus_rejects(args, name):
    with pytest.raises(ValueError, match=name):
        fit_youngs_modulus(*args)


# ---------------------------------------------------------------- CSV records


def write_csv(path, header, rows):
    path.write_text(header + "\n" + "".join(",".join(r) + "\n" for r in rows))
    return path


def good_rows(n=200, fs=100.0):
    t = np.arange(n) / fs
    return [(f"{ti:.4f}", f"{0.01 * np.cos(2 * np.pi * ti):.7e}", "0.5") for ti in t]


def test_read_decay_record(tmp_path):
    path = write_csv(
        tmp_path / "r.csv", "# camera track\ntime, tip_y ,tip_x", good_rows()
    )
    t, disp = read_decay_record(path)
    assert list(disp) == ["tip_y", "tip_x"]
    np.testing.assert_allclose(t, np.arange(200) / 100.0, rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(disp["tip_x"], 0.5, rtol=0.0, atol=0.0)


def _bad_layouts():
    rows = good_rows()
    yield "no_time", "t,tip_y,tip_x", rows, "no 'time' column"
    yield "only_time", "time", [r[:1] for r in rows], "no displacement column"
    yield "duplicate", "time,tip_y,tip_y", rows, "duplicate"
    yield (
        "text",
        "time,tip_y,tip_x",
        rows[:10] + [(rows[10][0], "abc", "0")] + rows[11:],
        ("line 12 column 'tip_y': non-numeric"),
    )
    yield (
        "nan",
        "time,tip_y,tip_x",
        rows[:5] + [(rows[5][0], "nan", "0")] + rows[6:],
        "non-finite",
    )
    yield "ragged", "time,tip_y,tip_x", rows[:3] + [rows[3][:2]] + rows[4:], "2 fields"
    yield "short", "time,tip_y,tip_x", rows[: MIN_SAMPLES - 1], "fewer than"
    yield (
        "unsorted",
        "time,tip_y,tip_x",
        [rows[1], rows[0]] + rows[2:],
        "strictly increasing",
    )
    yield (
        "dropped_frame",
        "time,tip_y,tip_x",
        rows[:50] + rows[51:],
        "not uniformly sampled",
    )


@pytest.mark.parametrize(("case", "header", "rows", "match"), list(_bad_layouts()))
def test_read_decay_record_refuses(tmp_path, case, header, rows, match):
    path = write_csv(tmp_path / f"{case}.csv", header, rows)
    with pytest.raises(ValueError, match=match):
        read_decay_record(path)


def test_read_decay_record_missing_and_empty(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        read_decay_record(tmp_path / "absent.csv")
    (tmp_path / "empty.csv").write_text("\n")
    with pytest.raises(ValueError, match="empty"):
        read_decay_record(tmp_path / "empty.csv")


# ---------------------------------------------------------------- CLI


def run_cli(argv, capsys):
    parser = argparse.ArgumentParser(prog="ancf")
    add_identify_parser(parser.add_subparsers(required=True))
    args = parser.parse_args(argv)
    code = args.func(args)
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture
def record(tmp_path):
    f = [F1, 6 * F1]
    t, y = synthesize(np.random.default_rng(19), f, noise=0.005)
    rows = [(f"{ti:.4f}", f"{yi:.7e}") for ti, yi in zip(t, y, strict=True)]
    return write_csv(tmp_path / "decay.csv", "time,tip_y", rows), np.array(f)


def test_cli_json(record, capsys):
    path, f = record
    code, out, err = run_cli(["identify", str(path), "--json"], capsys)
    assert code == 0, err
    result = json.loads(out)
    assert {"frequency", "damping_ratio", "alpha", "beta", "frequency_std"} <= set(
        result
    )
    np.testing.assert_allclose(result["frequency"], f, rtol=1e-3, atol=0.0)
    np.testing.assert_allclose(result["damping_ratio"], ZETA, rtol=0.05, atol=0.0)
    # alpha, beta are eq. 4 of the printed frequencies and ratios (the JSON is
    # consistent).
    expected = rayleigh_coefficients(
        2 * np.pi * result["frequency"][0],
        2 * np.pi * result["frequency"][1],
        *result["damping_ratio"][:2],
    )
    np.testing.assert_allclose([result["alpha"], result["beta"]], expected, rtol=1e-12)
    assert "E" not in result


def test_cli_bad_record_one_line_exit_2(tmp_path, capsys):
    path = write_csv(tmp_path / "bad.csv", "t,tip_y", good_rows())
    code, out, err = run_cli(["identify", str(path), "--json"], capsys)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and "no 'time' column" in err


def test_cli_scene_not_available(record, capsys, monkeypatch):
    monkeypatch.delattr(ancf_core.scene_analysis, "first_frequency", raising=False)
    code, _, err = run_cli(
        ["identify", str(record[0]), "--scene", "stepped_beam"], capsys
    )
    assert code == 2 and "scene 'stepped_beam' not available yet" in err


def test_cli_scene_youngs_modulus(record, capsys, monkeypatch):
    # A stand-in scene whose first frequency is the Euler-Bernoulli cantilever's with
    # the length chosen so that E = 1.9e11 Pa gives the record's 2.5 Hz: E must come
    # back.
    length = math.sqrt(cantilever_frequency(1.9e11, L=1.0) / F1)
    calls = []

    def first_frequency(scene, *, E):
        calls.append(scene)
        return cantilever_frequency(E, L=length)

    monkeypatch.setattr(
        ancf_core.scene_analysis, "first_frequency", first_frequency, raising=False
    )
    code, out, err = run_cli(
        ["identify", str(record[0]), "--scene", "stepped_beam", "--json"], capsys
    )
    assert code == 0, err
    result = json.loads(out)
    assert set(calls) == {"stepped_beam"}
    # E follows f_1^2: the identified f_1 is within ~1e-5 of 2.5 Hz, so E within ~3e-5.
    np.testing.assert_allclose(result["E"], 1.9e11, rtol=1e-4)
    np.testing.assert_allclose(
        result["E"], 1.9e11 * (result["frequency"][0] / F1) ** 2, rtol=1e-8
    )
    assert result["E_std"] > 0


def test_dataset_schema(record, tmp_path):
    path, _ = record
    from ancf_core.cli.identify import identify_record

    result, fit = identify_record(path)
    ds = modal_fit_dataset(fit, result)
    assert ds.sizes == {"mode": 2}
    for name, var in {**ds.data_vars, **ds.coords}.items():
        assert "units" in var.attrs and "long_name" in var.attrs, name
    assert (
        ds["frequency"].attrs["units"] == "Hz" and ds["alpha"].attrs["units"] == "s-1"
    )
    np.testing.assert_allclose(
        ds["frequency"].values, result["frequency"], rtol=0, atol=0
    )
    # Serializable as netCDF (scipy's netCDF3 writer: this environment lacks h5py).
    out = tmp_path / "fit.nc"
    ds.to_netcdf(out, engine="scipy")
    with xr.open_dataset(out, engine="scipy") as back:
        xr.testing.assert_allclose(back, ds, rtol=1e-12, atol=0)


def test_cli_output_file(record, tmp_path, capsys, monkeypatch):
    # -o hands the Dataset to the package's netCDF writer; the writer is replaced by
    # scipy's netCDF3 one because this environment lacks h5py (h5netcdf's backend).
    def write_netcdf(ds, path):
        ds.to_netcdf(path, engine="scipy")

    monkeypatch.setattr("ancf_core.cli.identify.write_netcdf", write_netcdf)
    out = tmp_path / "fit.nc"
    code, stdout, err = run_cli(
        ["identify", str(record[0]), "-o", str(out), "--json"], capsys
    )
    assert code == 0, err
    result = json.loads(stdout)
    with xr.open_dataset(out, engine="scipy") as ds:
        np.testing.assert_allclose(ds["frequency"], result["frequency"], rtol=1e-15)
        np.testing.assert_allclose(float(ds["beta"]), result["beta"], rtol=1e-15)
        assert ds["damping_ratio"].attrs["units"] == "1"


def test_cli_column_choice(tmp_path, capsys):
    # Two displacement columns: --column picks the oscillating one; a constant column
    # is refused (nothing to identify); an unknown column name is refused by name.
    t, y = synthesize(np.random.default_rng(20), [F1, 6 * F1])
    rows = [(f"{ti:.4f}", "1.0e-3", f"{yi:.7e}") for ti, yi in zip(t, y, strict=True)]
    path = write_csv(tmp_path / "two.csv", "time,tip_x,tip_y", rows)
    code, out, err = run_cli(
        ["identify", str(path), "--column", "tip_y", "--json"], capsys
    )
    assert code == 0, err
    np.testing.assert_allclose(json.loads(out)["frequency"], [F1, 6 * F1], rtol=1e-3)
    code, _, err = run_cli(["identify", str(path), "--json"], capsys)
    assert code == 2 and "constant" in err
    code, _, err = run_cli(["identify", str(path), "--column", "tip_z"], capsys)
    assert code == 2 and "'tip_z' not in record" in err
