"""Modal fit of a free-decay record: the lowest modes with standard uncertainties.

This module owns :class:`ModalFit` and :func:`identify_modes`: after the pencil's
screening (``pencil.py``), the kept modes, offset and polynomial drift are refined
jointly by nonlinear least squares (``scipy.optimize.least_squares``) over damped
sinusoids; the drift degree is raised while an F-test finds a significant higher-degree
polynomial in the residual. Standard uncertainties come from the Jacobian at the
optimum, covariance = s^2 (J^T J)^-1 with s^2 the residual variance; they assume white,
uncorrelated measurement noise. It does not read records (``record.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares
from scipy.stats import f as f_distribution

from ancf_core.identification.options import IdentificationOptions
from ancf_core.identification.pencil import (
    MAX_PENCIL_WIDTH,
    linear_design,
    screen_poles,
)
from ancf_core.identification.record import (
    MIN_SAMPLES,
    NormalizedRecord,
    normalized_record,
    sample_step,
)

__all__ = ["METHOD", "ModalFit", "identify_modes"]

# Raise the drift degree when the residual's higher-degree polynomial part has a smaller
# F-test p-value: 1e-3 makes a needless raise rare, and a needless raise costs little.
_DRIFT_P_VALUE = 1e-3
# A pole whose amplitude grows by more than this factor (log) over the record is
# unstable (pencil.py does not even screen one growing much faster).
_MAX_LOG_GROWTH = 0.05

METHOD = (
    "matrix pencil (total least squares) initial poles, Wald-test screening; joint "
    "nonlinear least squares (scipy.optimize.least_squares, trf) of damped sinusoids "
    "plus offset and polynomial drift (degree raised by F-test); covariance "
    "s^2 (J^T J)^-1"
)


@dataclass(frozen=True)
class ModalFit:
    """Identified modes of a free-decay record, lowest natural frequency first.

    Each mode is y_k(t) = A exp(-zeta omega tau) cos(omega sqrt(1 - zeta^2) tau + phi)
    with omega = 2 pi f the undamped natural angular frequency and tau = t - t[0]; the
    record is the sum of the modes plus trend(tau) = sum_j trend[j] tau^j plus noise.

    Attributes
    ----------
    frequency : (n,) ndarray -- undamped natural frequency f [Hz]
    damping_ratio : (n,) ndarray -- modal damping ratio zeta [1]
    amplitude : (n,) ndarray -- amplitude A at tau = 0 [units of the record, m]
    phase : (n,) ndarray -- phase phi at tau = 0, in (-pi, pi] [rad]
    frequency_std, damping_ratio_std, amplitude_std, phase_std : (n,) ndarray --
        standard uncertainties from the Jacobian [Hz], [1], [m], [rad]
    covariance : (2n, 2n) ndarray -- covariance of (f_1..f_n, zeta_1..zeta_n)
        [Hz^2, Hz, 1]
    trend : (d+1,) ndarray -- offset and drift coefficients of tau^j [m s-j]
    residual_rms : float -- root mean square of the fit residual [m]
    sample_rate : float -- sampling rate of the record [Hz]
    duration : float -- record duration t[-1] - t[0] [s]
    n_samples : int -- number of samples [1]
    n_fitted_modes : int -- modes in the nonlinear fit (returned plus higher
        significant) [1]
    method : str -- the estimator, in words
    notes : tuple of str -- what was discarded or is doubtful
    """

    frequency: NDArray[np.float64]
    damping_ratio: NDArray[np.float64]
    amplitude: NDArray[np.float64]
    phase: NDArray[np.float64]
    frequency_std: NDArray[np.float64]
    damping_ratio_std: NDArray[np.float64]
    amplitude_std: NDArray[np.float64]
    phase_std: NDArray[np.float64]
    covariance: NDArray[np.float64]
    trend: NDArray[np.float64]
    residual_rms: float
    sample_rate: float
    duration: float
    n_samples: int
    n_fitted_modes: int
    method: str = METHOD
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def n_modes(self) -> int:
        """Number of returned modes."""
        return int(self.frequency.size)

    @property
    def damped_frequency(self) -> NDArray[np.float64]:
        """Damped frequency f sqrt(1 - zeta^2) [Hz], the oscillation actually seen."""
        return self.frequency * np.sqrt(1.0 - self.damping_ratio**2)


def identify_modes(
    t: ArrayLike,
    y: ArrayLike,
    n_modes: int = 2,
    options: IdentificationOptions | None = None,
) -> ModalFit:
    """Identify the lowest modes of a free-decay record with standard uncertainties.

    Matrix pencil on the polynomially detrended record for candidate poles, statistical
    screening, then joint nonlinear least squares of the damped sinusoids, offset and
    drift (see the module docstring). The n_modes lowest significant modes are returned;
    higher significant modes are fitted too, so that they do not bias the lower ones.

    Refusal rules: the record is too short if a significant oscillation below the lowest
    returned mode, or that mode itself, completes fewer than ``options.min_cycles``
    damped cycles over the record (it cannot be separated from offset and drift); too
    coarse if a returned mode's damped frequency is at or above
    ``options.max_frequency_fraction`` times the sampling rate, or fewer than n_modes
    significant modes are found. A mode aliased from above the Nyquist frequency cannot
    be recognized from the samples alone.

    Parameters
    ----------
    t : (N,) array_like -- sample times, strictly increasing and uniform [s]
    y : (N,) array_like -- displacement of the tracked point [m]
    n_modes : int -- number of lowest modes to return, >= 1 [1]
    options : IdentificationOptions or None -- estimator options; None uses the defaults

    Returns
    -------
    ModalFit -- frequencies, damping ratios, amplitudes, phases and their uncertainties

    Raises
    ------
    ValueError
        If t or y is malformed, or the record is too short, too coarse or too noisy for
        n_modes modes (the message says which and why).

    References
    ----------
    Hua, Sarkar, "Matrix pencil method for estimating parameters of exponentially
    damped/undamped sinusoids in noise", IEEE Trans. ASSP 38(5), 1990, eq. 20-24.

    Examples
    --------
    >>> t = np.arange(2000) * 2e-3
    >>> omega, zeta = 2 * np.pi * 2.5, 0.01
    >>> y = 0.02 * np.exp(-zeta * omega * t) * np.cos(omega * np.sqrt(1 - zeta**2) * t)
    >>> fit = identify_modes(t, y + 1e-3 + 2e-4 * t, n_modes=1)
    >>> round(float(fit.frequency[0]), 9), round(float(fit.damping_ratio[0]), 9)
    (2.5, 0.01)
    """
    opts = IdentificationOptions() if options is None else options
    if not isinstance(opts, IdentificationOptions):
        raise ValueError(f"options must be an IdentificationOptions, got {options!r}")
    n_modes, t, y = _checked_arrays(t, y, n_modes)
    fs = 1.0 / sample_step(t)
    order = _pencil_order(n_modes, t.size, opts)
    record = normalized_record(t, y, fs)
    candidates, degree, n_oscillatory = screen_poles(record, order, opts)
    notes = [
        f"pencil order {order}: {n_oscillatory} candidate oscillatory poles, "
        f"{candidates.size} significant (Wald statistic >= {opts.min_significance})"
    ]
    candidates = _checked_candidates(candidates, n_modes, record, opts, notes)
    refined = _refine_with_drift(record, candidates, degree, opts, notes)
    return _modal_fit(record, refined, n_modes, opts, notes)


def _checked_arrays(
    t: ArrayLike, y: ArrayLike, n_modes: int
) -> tuple[int, NDArray[np.float64], NDArray[np.float64]]:
    """Return n_modes, t and y as int and float arrays; refuse malformed input."""
    if (
        isinstance(n_modes, bool)
        or not isinstance(n_modes, int | np.integer)
        or n_modes < 1
    ):
        raise ValueError(f"n_modes must be an int >= 1, got {n_modes!r}")
    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if t.ndim != 1 or y.ndim != 1 or t.shape != y.shape:
        raise ValueError(
            f"t and y must be 1-D of equal length, got shapes {t.shape}, {y.shape}"
        )
    if t.size < MIN_SAMPLES:
        raise ValueError(f"record has {t.size} samples, fewer than {MIN_SAMPLES}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
        raise ValueError("t and y must be finite (found NaN or inf)")
    return int(n_modes), t, y


def _pencil_order(n_modes: int, n: int, opts: IdentificationOptions) -> int:
    """Return the pencil's model order; refuse one wider than an n-sample record."""
    order = 2 * n_modes + 10 if opts.pencil_order is None else opts.pencil_order
    width = min(n // 3, MAX_PENCIL_WIDTH)
    if order > width:
        raise ValueError(
            f"pencil_order {order} exceeds the pencil width {width} a {n}-sample "
            "record allows"
        )
    return order


def _checked_candidates(
    candidates: NDArray[np.complex128],
    n_modes: int,
    record: NormalizedRecord,
    opts: IdentificationOptions,
    notes: list[str],
) -> NDArray[np.complex128]:
    """Return the screened poles without growing ones; refuse a too short or coarse
    record or too few modes. Appends what it discards to notes."""
    fs, duration = record.sample_rate, record.duration
    growing = candidates.real * duration > _MAX_LOG_GROWTH
    f_d = candidates.imag / (2.0 * np.pi)
    short = f_d * duration < opts.min_cycles
    if short.any():
        k = int(np.argmax(short))
        raise ValueError(
            f"record too short: an oscillation at {f_d[k]:.4g} Hz completes only "
            f"{f_d[k] * duration:.2f} cycles in the {duration:.4g} s record, at least "
            f"{opts.min_cycles:g} cycles of the lowest mode are needed to separate it "
            "from the offset and drift (a drift polynomial of degree <= "
            f"{opts.max_drift_degree} does not absorb it)"
        )
    if growing.any():
        notes.append(
            f"discarded {int(growing.sum())} significant unstable (growing) poles"
        )
        candidates = candidates[~growing]
        f_d = f_d[~growing]
    if candidates.size == 0:
        raise ValueError(
            f"no significant oscillation found (0 of {n_modes} requested modes): the "
            "record is too noisy, too coarse, or the modes are not excited"
        )
    if candidates.size < n_modes:
        raise ValueError(
            f"only {candidates.size} significant mode(s) found (at "
            f"{np.round(f_d, 4).tolist()} Hz), {n_modes} requested: the record is too "
            f"coarse (sampling rate {fs:.4g} Hz), too noisy, or the higher modes are "
            "not excited"
        )
    too_fast = f_d[:n_modes] >= opts.max_frequency_fraction * fs
    if too_fast.any():
        k = int(np.argmax(too_fast))
        raise ValueError(
            f"record too coarse: mode {k + 1} at {f_d[k]:.4g} Hz is at or above "
            f"{opts.max_frequency_fraction:g} x the sampling rate {fs:.4g} Hz (Nyquist "
            f"{fs / 2:.4g} Hz); sample faster"
        )
    return candidates


@dataclass(frozen=True)
class _Refined:
    """Jointly refined modes and drift (see :func:`_refine` for the layout)."""

    params: NDArray[np.float64]
    covariance: NDArray[np.float64]
    rss: float
    degree: int
    n_modes: int


def _refine_with_drift(
    record: NormalizedRecord,
    candidates: NDArray[np.complex128],
    degree: int,
    opts: IdentificationOptions,
    notes: list[str],
) -> _Refined:
    """Refine all candidate modes and the drift, raising the drift degree while the
    residual has a significant higher-degree part. Appends what it does to notes."""
    tau, yn, fs, duration = record.tau, record.y, record.sample_rate, record.duration
    u = tau / duration
    m = candidates.size
    x0 = _initial_parameters(tau, yn, candidates, degree, duration)
    while True:
        params, cov, rss, status = _refine(tau, yn, x0, m, degree, fs)
        if degree == opts.max_drift_degree:
            break
        p_value = _drift_lack_of_fit(
            yn - _modes_and_jacobian(params, tau, u, m, degree)[0],
            u,
            degree,
            opts.max_drift_degree,
            params.size,
        )
        if p_value >= _DRIFT_P_VALUE:
            break
        notes.append(
            f"drift degree raised to {degree + 1}: the residual has a significant "
            f"higher-degree polynomial part (F-test p = {p_value:.2g})"
        )
        x0 = np.append(params, 0.0)
        degree += 1
    if status <= 0:
        notes.append("nonlinear least squares stopped at its evaluation limit")
    return _Refined(params, cov, rss, degree, m)


def _modal_fit(
    record: NormalizedRecord,
    refined: _Refined,
    n_modes: int,
    opts: IdentificationOptions,
    notes: list[str],
) -> ModalFit:
    """Return the n_modes lowest refined modes in SI units, with the doubts in notes."""
    params, cov, m = refined.params, refined.covariance, refined.n_modes
    fs, duration, scale = record.sample_rate, record.duration, record.scale
    rank = np.argsort(params[0 : 4 * m : 4])
    sel = rank[:n_modes]
    idx_f, idx_z, idx_a, idx_p = (4 * sel + i for i in range(4))
    std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    frequency, damping = params[idx_f], params[idx_z]
    f_damped = frequency * np.sqrt(1.0 - damping**2)
    if np.any(f_damped >= opts.max_frequency_fraction * fs):
        k = int(np.argmax(f_damped >= opts.max_frequency_fraction * fs))
        raise ValueError(
            f"record too coarse: mode {k + 1} at {f_damped[k]:.4g} Hz is at or above "
            f"{opts.max_frequency_fraction:g} x the sampling rate {fs:.4g} Hz; sample "
            "faster"
        )
    if np.any(damping < 0.0):
        notes.append(
            "a fitted damping ratio is negative: the record grows or is undamped"
        )
    amp_rel = params[idx_a] / np.maximum(std[idx_a], np.finfo(float).tiny)
    if np.any(amp_rel < 3.0):
        notes.append("a returned mode's amplitude is below 3 standard uncertainties")
    if np.any(np.diff(frequency) < 3.0 * np.hypot(std[idx_f][1:], std[idx_f][:-1])):
        notes.append(
            "two returned modes are within 3 standard uncertainties in frequency"
        )
    pair = np.concatenate([idx_f, idx_z])
    trend = params[4 * m :] * scale / duration ** np.arange(refined.degree + 1)
    trend[0] += record.mean
    return ModalFit(
        frequency=_frozen(frequency),
        damping_ratio=_frozen(damping),
        amplitude=_frozen(params[idx_a] * scale),
        phase=_frozen(params[idx_p]),
        frequency_std=_frozen(std[idx_f]),
        damping_ratio_std=_frozen(std[idx_z]),
        amplitude_std=_frozen(std[idx_a] * scale),
        phase_std=_frozen(std[idx_p]),
        covariance=_frozen(cov[np.ix_(pair, pair)]),
        trend=_frozen(trend),
        residual_rms=math.sqrt(refined.rss / record.tau.size) * scale,
        sample_rate=fs,
        duration=duration,
        n_samples=int(record.tau.size),
        n_fitted_modes=int(m),
        method=METHOD,
        notes=tuple(notes),
    )


def _frozen(a: NDArray[np.float64]) -> NDArray[np.float64]:
    out = np.array(a, dtype=np.float64)
    out.setflags(write=False)
    return out


def _initial_parameters(
    tau: NDArray[np.float64],
    y: NDArray[np.float64],
    poles: NDArray[np.complex128],
    degree: int,
    duration: float,
) -> NDArray[np.float64]:
    """Return (f, zeta, A, phi) per pole and trend coefficients from a linear fit."""
    x = linear_design(tau, poles, degree, duration)
    coef, *_ = np.linalg.lstsq(x, y, rcond=None)
    m = poles.size
    x0 = np.empty(4 * m + degree + 1)
    x0[0 : 4 * m : 4] = np.abs(poles) / (2.0 * np.pi)
    # Inside the bounds of _refine; the screening has already limited zeta.
    x0[1 : 4 * m : 4] = np.clip(-poles.real / np.abs(poles), -0.45, 0.9)
    b, c = coef[0 : 2 * m : 2], coef[1 : 2 * m : 2]
    x0[2 : 4 * m : 4] = np.hypot(b, c)
    x0[3 : 4 * m : 4] = np.arctan2(-c, b)
    x0[4 * m :] = coef[2 * m :]
    return x0


def _drift_lack_of_fit(
    resid: NDArray[np.float64],
    u: NDArray[np.float64],
    degree: int,
    max_degree: int,
    p: int,
) -> float:
    """Return the F-test p-value of powers degree+1..max_degree of u in the residual."""
    x = np.column_stack([u**j for j in range(max_degree + 1)])
    coef, *_ = np.linalg.lstsq(x, resid, rcond=None)
    rss0 = float(resid @ resid)
    r1 = resid - x @ coef
    rss1 = float(r1 @ r1)
    q = max_degree - degree
    dof = resid.size - p - q
    if rss1 <= 0.0 or dof <= 0:
        return 1.0
    return float(f_distribution.sf((rss0 - rss1) / q / (rss1 / dof), q, dof))


def _refine(
    tau: NDArray[np.float64],
    y: NDArray[np.float64],
    x0: NDArray[np.float64],
    m: int,
    degree: int,
    fs: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64], float, int]:
    """Jointly refine m modes and the trend from x0; return params, covariance, RSS,
    status.

    params holds (f [Hz], zeta, A, phi) per mode, then the coefficients of
    (tau/duration)^j, in the units of y; phases are wrapped to (-pi, pi] with A >= 0.
    """
    lower = np.full(x0.size, -np.inf)
    upper = np.full(x0.size, np.inf)
    lower[0 : 4 * m : 4], upper[0 : 4 * m : 4] = 0.0, fs / 2.0
    lower[1 : 4 * m : 4], upper[1 : 4 * m : 4] = -0.5, 0.95
    u = tau / tau[-1]

    def residual(p: NDArray[np.float64]) -> NDArray[np.float64]:
        return _modes_and_jacobian(p, tau, u, m, degree)[0] - y

    def jacobian(p: NDArray[np.float64]) -> NDArray[np.float64]:
        return _modes_and_jacobian(p, tau, u, m, degree)[1]

    sol = least_squares(
        residual,
        x0,
        jac=jacobian,
        bounds=(lower, upper),
        method="trf",
        x_scale="jac",
        ftol=1e-12,
        xtol=1e-12,
        gtol=1e-12,
        max_nfev=200,
    )
    p = sol.x.copy()
    _, jac = _modes_and_jacobian(p, tau, u, m, degree)
    r = residual(p)
    rss = float(r @ r)
    dof = max(y.size - p.size, 1)
    _, sv, vt = np.linalg.svd(jac, full_matrices=False)
    keep = sv > sv[0] * 1e-12
    cov = (vt[keep].T / sv[keep] ** 2) @ vt[keep] * (rss / dof)
    flip = p[2 : 4 * m : 4] < 0.0
    p[2 : 4 * m : 4] = np.abs(p[2 : 4 * m : 4])
    p[3 : 4 * m : 4] += np.where(flip, np.pi, 0.0)
    p[3 : 4 * m : 4] = np.pi - np.mod(np.pi - p[3 : 4 * m : 4], 2.0 * np.pi)
    return p, cov, rss, int(sol.status)


def _modes_and_jacobian(
    params: NDArray[np.float64],
    tau: NDArray[np.float64],
    u: NDArray[np.float64],
    n_modes: int,
    degree: int,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Evaluate the model and its Jacobian.

    params = (f, zeta, A, phi) per mode, then the coefficients of u^j with
    u = tau / duration (scaled so that the Jacobian's columns are comparable).
    """
    model = np.zeros_like(tau)
    jac = np.empty((tau.size, params.size))
    for k in range(n_modes):
        f, zeta, amp, phi = params[4 * k : 4 * k + 4]
        omega = 2.0 * np.pi * f
        root = math.sqrt(1.0 - zeta**2)
        env = np.exp(-zeta * omega * tau)
        theta = omega * root * tau + phi
        c, s = env * np.cos(theta), env * np.sin(theta)
        model += amp * c
        jac[:, 4 * k] = 2.0 * np.pi * amp * tau * (-zeta * c - root * s)
        jac[:, 4 * k + 1] = amp * omega * tau * (-c + zeta / root * s)
        jac[:, 4 * k + 2] = c
        jac[:, 4 * k + 3] = -amp * s
    for j in range(degree + 1):
        basis = u**j
        model += params[4 * n_modes + j] * basis
        jac[:, 4 * n_modes + j] = basis
    return model, jac
