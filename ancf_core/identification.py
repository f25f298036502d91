"""Modal identification of free-decay records: frequencies, damping ratios, stiffness.

This module owns reading a measured free-decay record (CSV), estimating the lowest
modes' natural frequencies and damping ratios with standard uncertainties, turning the
two lowest into Rayleigh coefficients (paper eq. 4), and scaling a model's Young's
modulus so that its first frequency matches. It does not compute model frequencies
(``ancf_core.solvers.modal`` and the scenes do), does not assemble damping matrices
(``ancf_core.model``), and does not parse the command line (``ancf_core.identify_cli``).

Method: a matrix pencil (Hua and Sarkar 1990, total-least-squares form) on the record
minus a least-squares cubic gives candidate poles; strongly growing, over-damped,
Nyquist-band and sub-half-cycle poles are discarded and the rest are kept only if their
amplitudes are statistically significant (Wald test) in a joint linear least-squares fit
with the offset and drift. The kept modes, offset and polynomial drift are then refined
jointly by nonlinear least squares (``scipy.optimize.least_squares``) over damped
sinusoids; the drift degree is raised while an F-test finds a significant higher-degree
polynomial in the residual. Standard uncertainties come from the Jacobian at the
optimum, covariance = s^2 (J^T J)^-1 with s^2 the residual variance; they assume white,
uncorrelated measurement noise.
"""

from __future__ import annotations

import csv
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares
from scipy.stats import f as f_distribution

from ancf_core.model.damping import rayleigh_coefficients

__all__ = [
    "MIN_SAMPLES",
    "IdentificationOptions",
    "ModalFit",
    "fit_youngs_modulus",
    "identify_modes",
    "match_youngs_modulus",
    "rayleigh_from_fit",
    "rayleigh_std_from_fit",
    "read_decay_record",
]

logger = logging.getLogger(__name__)

MIN_SAMPLES = 50
"""Fewest samples accepted: the pencil needs a Hankel matrix several times its order."""

# A sample time may deviate from the uniform grid by this fraction of the step: covers
# times rounded in a CSV (1e-4 s at 30 frames per second is 0.3 %) but not a dropped
# frame (100 %).
_TIME_JITTER = 0.01
# Pencil parameter (Hankel width) cap: N/3 is the noise-optimal choice (Hua and Sarkar
# 1990); the cap bounds the cost of the (L+1)^2 eigenproblem for long records.
_MAX_PENCIL_WIDTH = 400
# A pole pair with fewer damped cycles than this over the record is treated as drift.
_MIN_TREND_CYCLES = 0.5
# Raise the drift degree when the residual's higher-degree polynomial part has a smaller
# F-test p-value: 1e-3 makes a needless raise rare, and a needless raise costs little.
_DRIFT_P_VALUE = 1e-3
# A pole whose amplitude grows by more than this factor (log) over the record is
# unstable; one growing by more than the second is not even screened (huge column).
_MAX_LOG_GROWTH = 0.05
_MAX_SCREEN_GROWTH = 5.0

METHOD = (
    "matrix pencil (total least squares) initial poles, Wald-test screening; joint "
    "nonlinear least squares (scipy.optimize.least_squares, trf) of damped sinusoids "
    "plus offset and polynomial drift (degree raised by F-test); covariance "
    "s^2 (J^T J)^-1"
)


@dataclass(frozen=True)
class IdentificationOptions:
    """Options of :func:`identify_modes`.

    Parameters
    ----------
    drift_degree : int -- least degree of the polynomial drift fitted jointly (0: offset
        only); raised up to max_drift_degree while the residual shows a significant
        higher-degree part (F-test) or a slow pole needs it [1]
    max_drift_degree : int -- highest drift degree [1]
    pencil_order : int or None -- matrix-pencil model order (number of poles); None uses
        2 n_modes + 10 so that spare poles absorb noise [1]
    min_cycles : float -- fewest damped cycles of the lowest mode in the record [1]
    max_frequency_fraction : float -- highest returned damped frequency as a fraction of
        the sampling rate, below the Nyquist limit 0.5 [1]
    min_significance : float -- least Wald statistic sqrt(b^T C^-1 b) of a mode's cosine
        and sine amplitudes for it to count as physical; pure noise gives about 1-3 [1]
    max_damping_ratio : float -- poles more damped than this are discarded as noise [1]
    """

    drift_degree: int = 1
    max_drift_degree: int = 3
    pencil_order: int | None = None
    min_cycles: float = 3.0
    max_frequency_fraction: float = 0.4
    min_significance: float = 10.0
    max_damping_ratio: float = 0.3

    def __post_init__(self) -> None:
        if not isinstance(self.drift_degree, int) or not 0 <= self.drift_degree <= 5:
            raise ValueError(
                f"drift_degree must be an int in [0, 5], got {self.drift_degree!r}"
            )
        if not isinstance(self.max_drift_degree, int) or not (
            self.drift_degree <= self.max_drift_degree <= 5
        ):
            raise ValueError(
                "max_drift_degree must be an int in "
                f"[drift_degree={self.drift_degree}, 5], "
                f"got {self.max_drift_degree!r}"
            )
        if self.pencil_order is not None and (
            not isinstance(self.pencil_order, int) or self.pencil_order < 2
        ):
            raise ValueError(
                f"pencil_order must be None or an int >= 2, got {self.pencil_order!r}"
            )
        if not 1.0 <= self.min_cycles <= 1000.0:
            raise ValueError(
                f"min_cycles must be in [1, 1000], got {self.min_cycles!r}"
            )
        if not 0.0 < self.max_frequency_fraction <= 0.5:
            raise ValueError(
                "max_frequency_fraction must be in (0, 0.5], got "
                f"{self.max_frequency_fraction!r}"
            )
        if not self.min_significance > 0.0:
            raise ValueError(
                f"min_significance must be > 0, got {self.min_significance!r}"
            )
        if not 0.0 < self.max_damping_ratio < 1.0:
            raise ValueError(
                f"max_damping_ratio must be in (0, 1), got {self.max_damping_ratio!r}"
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


def read_decay_record(
    path: str | Path,
) -> tuple[NDArray[np.float64], dict[str, NDArray]]:
    """Read a free-decay record: a ``time`` column [s] and displacement columns [m].

    The file is comma-separated with one header row naming the columns; blank lines and
    lines starting with ``#`` are skipped. Every other layout is refused.

    Parameters
    ----------
    path : str or Path -- CSV file

    Returns
    -------
    time : (N,) ndarray -- sample times, strictly increasing and uniform [s]
    displacements : dict of str to (N,) ndarray -- one entry per displacement column, in
        file order [m]

    Raises
    ------
    ValueError
        If the file is missing or empty, has no ``time`` column or no other column, has
        duplicate or empty names, ragged rows, a non-numeric or non-finite value, fewer
        than ``MIN_SAMPLES`` rows, or times that are not strictly increasing and uniform
        (each within 1 % of the step from a uniform grid).

    Examples
    --------
    >>> import tempfile, os
    >>> rows = "time,tip_y\\n" + "".join(f"{0.01 * i},{0.0}\\n" for i in range(60))
    >>> with tempfile.TemporaryDirectory() as d:
    ...     p = os.path.join(d, "r.csv")
    ...     _ = open(p, "w").write(rows)
    ...     t, disp = read_decay_record(p)
    >>> t.shape, list(disp)
    ((60,), ['tip_y'])
    """
    p = Path(path)
    if p.is_dir():
        raise ValueError(f"record {str(p)!r} is a directory, expected a CSV file")
    if not p.is_file():
        raise ValueError(f"record {str(p)!r} does not exist")
    # utf-8-sig: a byte-order mark (spreadsheet exports) is not part of the header
    try:
        with p.open(newline="", encoding="utf-8-sig") as fh:
            rows = [
                (i + 1, r)
                for i, r in enumerate(csv.reader(fh))
                if r and any(c.strip() for c in r) and not r[0].lstrip().startswith("#")
            ]
    except UnicodeDecodeError as exc:
        raise ValueError(
            f"record {str(p)!r} is not UTF-8 text (byte {exc.start}): expected a CSV file"
        ) from None
    if not rows:
        raise ValueError(f"record {str(p)!r} is empty")
    header = [c.strip() for c in rows[0][1]]
    if "time" not in header:
        raise ValueError(
            f"record {str(p)!r} has no 'time' column (header: {header!r}); expected "
            "'time' in s "
            "and one or more displacement columns in m"
        )
    if any(not c for c in header):
        raise ValueError(
            f"record {str(p)!r} has an empty column name in header {header!r}"
        )
    if len(set(header)) != len(header):
        raise ValueError(
            f"record {str(p)!r} has duplicate column names in header {header!r}"
        )
    if len(header) < 2:
        raise ValueError(
            f"record {str(p)!r} has only a 'time' column, no displacement column"
        )
    data = np.empty((len(rows) - 1, len(header)))
    for k, (line, row) in enumerate(rows[1:]):
        if len(row) != len(header):
            raise ValueError(
                f"record {str(p)!r} line {line} has {len(row)} fields, header has "
                f"{len(header)}"
            )
        for j, cell in enumerate(row):
            try:
                data[k, j] = float(cell)
            except ValueError:
                raise ValueError(
                    f"record {str(p)!r} line {line} column {header[j]!r}: non-numeric "
                    "value "
                    f"{cell.strip()!r}"
                ) from None
    bad = ~np.isfinite(data)
    if bad.any():
        k, j = np.argwhere(bad)[0]
        raise ValueError(
            f"record {str(p)!r} line {rows[k + 1][0]} column {header[j]!r}: "
            f"non-finite value {float(data[k, j])!r} ({int(bad.sum())} non-finite in "
            "total)"
        )
    if data.shape[0] < MIN_SAMPLES:
        raise ValueError(
            f"record {str(p)!r} has {data.shape[0]} samples, fewer than {MIN_SAMPLES}"
        )
    time = data[:, header.index("time")].copy()
    _sample_step(time, what=f"record {str(p)!r} column 'time'")
    displacements = {
        name: data[:, j].copy() for j, name in enumerate(header) if name != "time"
    }
    return time, displacements


def _sample_step(t: NDArray[np.float64], what: str = "t") -> float:
    """Return the uniform sample step of t [s]; raise ValueError if t is not uniform."""
    dt = np.diff(t)
    if np.any(dt <= 0.0):
        i = int(np.argmax(dt <= 0.0))
        raise ValueError(
            f"{what} is not strictly increasing: sample {i + 1} is {t[i + 1]!r} after "
            f"{t[i]!r}"
        )
    index = np.arange(t.size, dtype=np.float64)
    h, t0 = np.polyfit(index, t, 1)
    deviation = np.abs(t - (t0 + h * index))
    if deviation.max() > _TIME_JITTER * h:
        i = int(np.argmax(deviation))
        raise ValueError(
            f"{what} is not uniformly sampled: sample {i} at {t[i]!r} s is "
            f"{deviation[i] / h:.3g} steps off the uniform grid of step {h!r} s "
            f"(allowed {_TIME_JITTER}); resample or split the record"
        )
    return float(h)


def _pencil_poles(y: NDArray[np.float64], order: int) -> NDArray[np.complex128]:
    """Return the discrete poles z of y by the total-least-squares matrix pencil."""
    n = y.size
    width = min(n // 3, _MAX_PENCIL_WIDTH)
    hankel = np.lib.stride_tricks.sliding_window_view(y, width + 1)
    # Right singular vectors from the Gram matrix: same subspace as the SVD of the
    # Hankel matrix at a fraction of the cost; squaring the condition number is harmless
    # because only the dominant `order` vectors, well above round-off, are used.
    _, vectors = np.linalg.eigh(hankel.T @ hankel)
    signal = vectors[:, ::-1][:, :order]
    shift, *_ = np.linalg.lstsq(signal[:-1], signal[1:], rcond=None)
    return np.linalg.eigvals(shift)


def _linear_design(
    tau: NDArray[np.float64], s: NDArray[np.complex128], degree: int, duration: float
) -> NDArray[np.float64]:
    """Columns: cos and sin damped by each pole s, then (tau / duration)^j."""
    cols = []
    for sk in s:
        env = np.exp(sk.real * tau)
        cols += [env * np.cos(sk.imag * tau), env * np.sin(sk.imag * tau)]
    cols += [(tau / duration) ** j for j in range(degree + 1)]
    return np.column_stack(cols)


def _significant_poles(
    tau: NDArray[np.float64],
    y: NDArray[np.float64],
    s: NDArray[np.complex128],
    degree: int,
    duration: float,
    threshold: float,
) -> tuple[NDArray[np.complex128], NDArray[np.float64], NDArray[np.float64]]:
    """Drop the least significant pole until all pass; return poles, Wald, coefs."""
    s = np.asarray(s)
    while True:
        x = _linear_design(tau, s, degree, duration)
        coef, *_ = np.linalg.lstsq(x, y, rcond=None)
        resid = y - x @ coef
        dof = max(y.size - x.shape[1], 1)
        sigma2 = max(float(resid @ resid) / dof, np.finfo(float).tiny)
        inv = np.linalg.pinv(x.T @ x)
        wald = np.empty(s.size)
        for k in range(s.size):
            b = coef[2 * k : 2 * k + 2]
            c = sigma2 * inv[2 * k : 2 * k + 2, 2 * k : 2 * k + 2]
            wald[k] = math.sqrt(max(float(b @ np.linalg.pinv(c) @ b), 0.0))
        if s.size == 0 or wald.min() >= threshold:
            return s, wald, coef
        s = np.delete(s, int(np.argmin(wald)))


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
    if (
        isinstance(n_modes, bool)
        or not isinstance(n_modes, int | np.integer)
        or n_modes < 1
    ):
        raise ValueError(f"n_modes must be an int >= 1, got {n_modes!r}")
    n_modes = int(n_modes)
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
    h = _sample_step(t)
    fs = 1.0 / h
    n = t.size
    tau = t - t[0]
    duration = float(tau[-1])
    degree = opts.drift_degree
    order = 2 * n_modes + 10 if opts.pencil_order is None else opts.pencil_order
    width = min(n // 3, _MAX_PENCIL_WIDTH)
    if order > width:
        raise ValueError(
            f"pencil_order {order} exceeds the pencil width {width} a {n}-sample "
            "record allows"
        )
    scale = float(np.std(y))
    # Constant up to round-off: the rounding pattern is not noise and can look periodic.
    if np.ptp(y) <= 1e-12 * float(np.max(np.abs(y))) or scale == 0.0:
        raise ValueError("y is constant: no motion to identify")
    yn = (y - np.mean(y)) / scale
    u = tau / duration
    # The pencil sees the record minus the highest allowed drift polynomial: this
    # removes a curved drift that would otherwise show up as a slow spurious pole; it
    # barely touches an oscillation of >= min_cycles cycles, and the joint fits below
    # re-estimate everything.
    detrended = yn - np.polyval(np.polyfit(u, yn, opts.max_drift_degree), u)
    notes: list[str] = []

    s = np.log(_pencil_poles(detrended, order).astype(np.complex128)) * fs
    cycles = s.imag / (2.0 * np.pi) * duration
    zeta = -s.real / np.abs(s)
    keep = (s.imag > 0.0) & (cycles >= _MIN_TREND_CYCLES)
    keep &= (s.imag < np.pi * fs * (1.0 - 1e-9)) & (zeta <= opts.max_damping_ratio)
    # Strongly growing poles are noise; mildly growing ones take part in the screening,
    # since a mode seen over too few cycles often looks like one, but are never
    # returned.
    keep &= s.real * duration < _MAX_SCREEN_GROWTH
    # A significant slow pole (< min_cycles) is either a curved drift, absorbed by a
    # higher drift degree, or a mode the record is too short for.
    for degree in range(opts.drift_degree, opts.max_drift_degree + 1):
        candidates, _, _ = _significant_poles(
            tau, yn, s[keep], degree, duration, opts.min_significance
        )
        candidates = candidates[np.argsort(candidates.imag)]
        growing = candidates.real * duration > _MAX_LOG_GROWTH
        f_d = candidates.imag / (2.0 * np.pi)
        short = f_d * duration < opts.min_cycles
        if not short.any():
            break
    notes.append(
        f"pencil order {order}: {int(keep.sum())} candidate oscillatory poles, "
        f"{candidates.size} significant (Wald statistic >= {opts.min_significance})"
    )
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

    x0 = _initial_parameters(tau, yn, candidates, degree, duration)
    while True:
        params, cov, rss, status = _refine(tau, yn, x0, candidates.size, degree, fs)
        if degree == opts.max_drift_degree:
            break
        p_value = _drift_lack_of_fit(
            yn - _modes_and_jacobian(params, tau, u, candidates.size, degree)[0],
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
    rank = np.argsort(params[0 : 4 * candidates.size : 4])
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
    n_trend = 4 * candidates.size
    trend = params[n_trend:] * scale / duration ** np.arange(degree + 1)
    trend[0] += float(np.mean(y))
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
        residual_rms=math.sqrt(rss / n) * scale,
        sample_rate=fs,
        duration=duration,
        n_samples=n,
        n_fitted_modes=int(candidates.size),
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
    x = _linear_design(tau, poles, degree, duration)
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


def rayleigh_from_fit(fit: ModalFit) -> tuple[float, float]:
    """Return Rayleigh alpha [s-1] and beta [s] matching the fit's two lowest modes.

    Parameters
    ----------
    fit : ModalFit -- with at least two modes; omega_i = 2 pi f_i

    Returns
    -------
    alpha : float -- mass-proportional coefficient [s-1]
    beta : float -- stiffness-proportional coefficient [s]

    Raises
    ------
    ValueError
        If fit has fewer than two modes or a negative damping ratio.

    References
    ----------
    Yoo et al., eq. 4.

    Examples
    --------
    >>> f = np.array([10.0, 30.0]) / (2 * np.pi)
    >>> z = np.array([0.02, 0.02])
    >>> fit = ModalFit(f, z, z, z, z, z, z, z, np.eye(4), z, 0.0, 1.0, 1.0, 2, 2)
    >>> tuple(round(c, 12) for c in rayleigh_from_fit(fit))
    (0.3, 0.001)
    """
    if not isinstance(fit, ModalFit):
        raise ValueError(f"fit must be a ModalFit, got {type(fit).__name__}")
    if fit.n_modes < 2:
        raise ValueError(f"Rayleigh damping needs two modes, fit has {fit.n_modes}")
    omega = 2.0 * np.pi * fit.frequency[:2]
    return rayleigh_coefficients(
        omega[0], omega[1], fit.damping_ratio[0], fit.damping_ratio[1]
    )


def rayleigh_std_from_fit(fit: ModalFit) -> tuple[float, float]:
    """Return standard uncertainties of Rayleigh alpha [s-1] and beta [s] from the fit.

    First-order propagation of the covariance of (f_1, f_2, zeta_1, zeta_2) through eq.
    4, alpha and beta being linear in the damping ratios: (alpha, beta) = A(omega) zeta
    with A = [[1/(2 omega_1), omega_1/2], [1/(2 omega_2), omega_2/2]]^-1.

    Parameters
    ----------
    fit : ModalFit -- with at least two modes

    Returns
    -------
    alpha_std : float -- [s-1]
    beta_std : float -- [s]

    Raises
    ------
    ValueError
        As :func:`rayleigh_from_fit`.

    References
    ----------
    Yoo et al., eq. 4; JCGM 100:2008 (GUM), eq. 13.

    Examples
    --------
    >>> f = np.array([10.0, 30.0]) / (2 * np.pi)
    >>> z = np.array([0.02, 0.02])
    >>> fit = ModalFit(f, z, z, z, z, z, z, z, np.zeros((4, 4)), z, 0.0, 1.0, 1.0, 2, 2)
    >>> rayleigh_std_from_fit(fit)
    (0.0, 0.0)
    """
    alpha, beta = rayleigh_from_fit(fit)
    n = fit.n_modes
    pick = [0, 1, n, n + 1]
    cov = fit.covariance[np.ix_(pick, pick)]
    w1, w2 = 2.0 * np.pi * fit.frequency[:2]
    z1, z2 = fit.damping_ratio[:2]
    d = w2**2 - w1**2
    # Partial derivatives of eq. 4 with respect to (omega_1, omega_2, zeta_1, zeta_2).
    da = np.array(
        [
            2.0 * w2 * (z1 * w2 - 2.0 * z2 * w1) / d + 2.0 * w1 * alpha / d,
            2.0 * w1 * (2.0 * z1 * w2 - z2 * w1) / d - 2.0 * w2 * alpha / d,
            2.0 * w1 * w2**2 / d,
            -2.0 * w1**2 * w2 / d,
        ]
    )
    db = np.array(
        [
            -2.0 * z1 / d + 2.0 * w1 * beta / d,
            2.0 * z2 / d - 2.0 * w2 * beta / d,
            -2.0 * w1 / d,
            2.0 * w2 / d,
        ]
    )
    # d omega / d f = 2 pi for the frequency entries.
    to_f = np.array([2.0 * np.pi, 2.0 * np.pi, 1.0, 1.0])
    da, db = da * to_f, db * to_f
    return float(math.sqrt(max(da @ cov @ da, 0.0))), float(
        math.sqrt(max(db @ cov @ db, 0.0))
    )


def fit_youngs_modulus(
    f_measured: float,
    f_model: float,
    E_model: float,  # noqa: N803
) -> float:
    """Return the Young's modulus that moves a model's frequency to the measured one.

    In a linear modal analysis about an unstressed state K is proportional to E and M
    does not depend on it, so omega^2 = eig(K, M) scales with E: E = E_model (f_measured
    / f_model)^2.

    Parameters
    ----------
    f_measured : float -- measured natural frequency [Hz], > 0
    f_model : float -- model natural frequency of the same mode at E_model [Hz], > 0
    E_model : float -- Young's modulus the model frequency was computed with [Pa], > 0

    Returns
    -------
    E : float -- [Pa]

    Raises
    ------
    ValueError
        If an argument is not finite and positive.

    Examples
    --------
    >>> fit_youngs_modulus(2.0, 1.0, 1.0e11)
    400000000000.0
    """
    for name, value in (
        ("f_measured", f_measured),
        ("f_model", f_model),
        ("E_model", E_model),
    ):
        if not (
            isinstance(value, int | float | np.floating)
            and math.isfinite(value)
            and value > 0
        ):
            raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return float(E_model) * (float(f_measured) / float(f_model)) ** 2


def match_youngs_modulus(
    f_measured: float,
    first_frequency: Callable[[float], float],
    E_start: float,  # noqa: N803
    *,
    rtol: float = 1e-8,
    max_iter: int = 20,
) -> tuple[float, float]:
    """Iterate E <- E (f_measured / f_model(E))^2 until the model's frequency matches.

    One step is exact when K is proportional to E (:func:`fit_youngs_modulus`); the
    iteration also converges when a prestress (gravity sag) makes the frequency depend
    on E otherwise.

    Parameters
    ----------
    f_measured : float -- measured first natural frequency [Hz], > 0
    first_frequency : callable E [Pa] -> f [Hz] -- the model's first natural frequency
    E_start : float -- starting Young's modulus [Pa], > 0
    rtol : float -- relative frequency mismatch accepted [1], > 0
    max_iter : int -- most model evaluations [1], >= 1

    Returns
    -------
    E : float -- matching Young's modulus [Pa]
    f_model : float -- the model's first frequency at E [Hz]

    Raises
    ------
    ValueError
        If an argument is invalid, the model returns a non-positive frequency, or the
        mismatch is still above rtol after max_iter evaluations.

    Examples
    --------
    >>> E, f = match_youngs_modulus(3.0, lambda E: 1e-5 * E**0.5, 1.0e10)
    >>> round(E / 9e10, 12), round(f, 12)
    (1.0, 3.0)
    """
    if not callable(first_frequency):
        raise ValueError(f"first_frequency must be callable, got {first_frequency!r}")
    if not (isinstance(rtol, int | float) and rtol > 0):
        raise ValueError(f"rtol must be > 0, got {rtol!r}")
    if not (isinstance(max_iter, int) and max_iter >= 1):
        raise ValueError(f"max_iter must be an int >= 1, got {max_iter!r}")
    E = fit_youngs_modulus(f_measured, 1.0, E_start)  # validates; equals E_start
    for _ in range(max_iter):
        f_model = float(first_frequency(E))
        if not (math.isfinite(f_model) and f_model > 0):
            raise ValueError(
                f"model first frequency at E={E!r} Pa is {f_model!r}, not > 0"
            )
        if abs(f_model - f_measured) <= rtol * f_measured:
            return E, f_model
        E = fit_youngs_modulus(f_measured, f_model, E)
    raise ValueError(
        f"Young's modulus did not converge in {max_iter} model evaluations: last "
        f"E={E!r} Pa "
        f"gives f={f_model!r} Hz, measured {f_measured!r} Hz"
    )
