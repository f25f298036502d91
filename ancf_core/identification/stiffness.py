"""Young's modulus that makes a model's first natural frequency match a measured one.

This module owns the scaling E = E_model (f_measured / f_model)^2 and its fixed-point
iteration for models whose frequency is not proportional to sqrt(E). It does not compute
model frequencies (``ancf_core.solvers.modal`` and the scenes do).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

__all__ = ["fit_youngs_modulus", "match_youngs_modulus"]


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
