"""Candidate poles of a free-decay record: matrix pencil and significance screening.

This module owns the total-least-squares matrix pencil (Hua and Sarkar 1990) on the
detrended record, the discarding of poles that cannot be modes (growing, over-damped,
Nyquist-band, sub-half-cycle), and the Wald-test screening of the rest in a joint linear
least-squares fit with the offset and drift. It does not refine the poles (``fit.py``).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ancf_core.identification.options import IdentificationOptions
from ancf_core.identification.record import NormalizedRecord

__all__ = [
    "MAX_PENCIL_WIDTH",
    "linear_design",
    "pencil_poles",
    "screen_poles",
    "significant_poles",
]

MAX_PENCIL_WIDTH = 400
"""Pencil parameter (Hankel width) cap: N/3 is the noise-optimal choice (Hua and Sarkar
1990); the cap bounds the cost of the (L+1)^2 eigenproblem for long records."""

# A pole pair with fewer damped cycles than this over the record is treated as drift.
_MIN_TREND_CYCLES = 0.5
# A pole whose amplitude grows by more than this factor (log) over the record is not
# even screened (huge column).
_MAX_SCREEN_GROWTH = 5.0


def pencil_poles(y: NDArray[np.float64], order: int) -> NDArray[np.complex128]:
    """Return the discrete poles z of y by the total-least-squares matrix pencil."""
    n = y.size
    width = min(n // 3, MAX_PENCIL_WIDTH)
    hankel = np.lib.stride_tricks.sliding_window_view(y, width + 1)
    # Right singular vectors from the Gram matrix: same subspace as the SVD of the
    # Hankel matrix at a fraction of the cost; squaring the condition number is harmless
    # because only the dominant `order` vectors, well above round-off, are used.
    _, vectors = np.linalg.eigh(hankel.T @ hankel)
    signal = vectors[:, ::-1][:, :order]
    shift, *_ = np.linalg.lstsq(signal[:-1], signal[1:], rcond=None)
    return np.linalg.eigvals(shift)


def linear_design(
    tau: NDArray[np.float64], s: NDArray[np.complex128], degree: int, duration: float
) -> NDArray[np.float64]:
    """Columns: cos and sin damped by each pole s, then (tau / duration)^j."""
    cols = []
    for sk in s:
        env = np.exp(sk.real * tau)
        cols += [env * np.cos(sk.imag * tau), env * np.sin(sk.imag * tau)]
    cols += [(tau / duration) ** j for j in range(degree + 1)]
    return np.column_stack(cols)


def significant_poles(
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
        x = linear_design(tau, s, degree, duration)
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


def screen_poles(
    record: NormalizedRecord, order: int, opts: IdentificationOptions
) -> tuple[NDArray[np.complex128], int, int]:
    """Return the significant continuous poles, the drift degree, the candidate count.

    The poles s [rad s-1] are sorted by increasing damped angular frequency s.imag; the
    drift degree is the least in [drift_degree, max_drift_degree] for which no
    significant pole completes fewer than min_cycles cycles (max_drift_degree if none);
    the count is that of the oscillatory poles screened.
    """
    tau, yn, fs = record.tau, record.y, record.sample_rate
    duration = record.duration
    u = tau / duration
    # The pencil sees the record minus the highest allowed drift polynomial: this
    # removes a curved drift that would otherwise show up as a slow spurious pole; it
    # barely touches an oscillation of >= min_cycles cycles, and the joint fits
    # re-estimate everything.
    detrended = yn - np.polyval(np.polyfit(u, yn, opts.max_drift_degree), u)
    s = np.log(pencil_poles(detrended, order).astype(np.complex128)) * fs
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
        candidates, _, _ = significant_poles(
            tau, yn, s[keep], degree, duration, opts.min_significance
        )
        candidates = candidates[np.argsort(candidates.imag)]
        f_d = candidates.imag / (2.0 * np.pi)
        if not (f_d * duration < opts.min_cycles).any():
            break
    return candidates, degree, int(keep.sum())
