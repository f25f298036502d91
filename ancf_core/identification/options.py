"""Options of the modal identification of a free-decay record.

This module owns :class:`IdentificationOptions`, the estimator's tunable thresholds with
their validation. It does not run the estimator (``fit.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["IdentificationOptions"]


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
