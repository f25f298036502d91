"""A free-decay record: reading it from CSV, its sample step, its normalized form.

This module owns the record's file layout (a ``time`` column [s] and displacement
columns [m]), the check that the samples are uniform, and the normalized record the
estimator works on. It does not estimate poles (``pencil.py``) or fit modes
(``fit.py``).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "MIN_SAMPLES",
    "NormalizedRecord",
    "normalized_record",
    "read_decay_record",
    "sample_step",
]

MIN_SAMPLES = 50
"""Fewest samples accepted: the pencil needs a Hankel matrix several times its order."""

# A sample time may deviate from the uniform grid by this fraction of the step: covers
# times rounded in a CSV (1e-4 s at 30 frames per second is 0.3 %) but not a dropped
# frame (100 %).
_TIME_JITTER = 0.01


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
    rows = _read_rows(p)
    header = _checked_header(p, rows[0][1])
    data = _parse_values(p, rows, header)
    if data.shape[0] < MIN_SAMPLES:
        raise ValueError(
            f"record {str(p)!r} has {data.shape[0]} samples, fewer than {MIN_SAMPLES}"
        )
    time = data[:, header.index("time")].copy()
    sample_step(time, what=f"record {str(p)!r} column 'time'")
    displacements = {
        name: data[:, j].copy() for j, name in enumerate(header) if name != "time"
    }
    return time, displacements


def _read_rows(p: Path) -> list[tuple[int, list[str]]]:
    """Return the (line number, fields) of p's non-blank, non-comment CSV rows."""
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
    return rows


def _checked_header(p: Path, fields: list[str]) -> list[str]:
    """Return the stripped column names; refuse a header without time or data."""
    header = [c.strip() for c in fields]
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
    return header


def _parse_values(
    p: Path, rows: list[tuple[int, list[str]]], header: list[str]
) -> NDArray[np.float64]:
    """Return the rows after the header as a (rows, columns) array of finite floats."""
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
    return data


def sample_step(t: NDArray[np.float64], what: str = "t") -> float:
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


@dataclass(frozen=True)
class NormalizedRecord:
    """A uniformly sampled record shifted to zero mean and scaled to unit deviation.

    Attributes
    ----------
    tau : (N,) ndarray -- time since the first sample [s]
    y : (N,) ndarray -- (record - mean) / scale [1]
    mean : float -- mean of the record [m]
    scale : float -- standard deviation of the record, > 0 [m]
    sample_rate : float -- sampling rate [Hz]
    """

    tau: NDArray[np.float64]
    y: NDArray[np.float64]
    mean: float
    scale: float
    sample_rate: float

    @property
    def duration(self) -> float:
        """Record duration t[-1] - t[0] [s]."""
        return float(self.tau[-1])


def normalized_record(
    t: NDArray[np.float64], y: NDArray[np.float64], sample_rate: float
) -> NormalizedRecord:
    """Return y(t) normalized; raise ValueError if y is constant (no motion).

    Parameters
    ----------
    t : (N,) ndarray -- uniform sample times [s] (checked by :func:`sample_step`)
    y : (N,) ndarray -- finite displacement [m]
    sample_rate : float -- 1 / sample step of t [Hz]
    """
    scale = float(np.std(y))
    # Constant up to round-off: the rounding pattern is not noise and can look periodic.
    if np.ptp(y) <= 1e-12 * float(np.max(np.abs(y))) or scale == 0.0:
        raise ValueError("y is constant: no motion to identify")
    mean = float(np.mean(y))
    return NormalizedRecord(
        tau=t - t[0],
        y=(y - mean) / scale,
        mean=mean,
        scale=scale,
        sample_rate=sample_rate,
    )
