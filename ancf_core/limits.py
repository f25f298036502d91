"""Size limits: refuse up front a computation that cannot finish or would fill memory.

This module owns the limits (one frozen option object, ``SizeLimits``) and the estimates
checked against them before any work starts: the element count of a scene, the number
of fixed time steps, the memory of the recorded trajectory and the number of sweep
points.  Each refusal is a ValueError naming the value, the limit and how to lift it
(``--allow-large`` on the command line, ``SizeLimits.unlimited()`` from Python).  It
computes no physics.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

__all__ = ["DEFAULT_LIMITS", "SizeLimits", "check_elements"]

_HOW_TO_RAISE = "pass --allow-large to lift the limit"


@dataclass(frozen=True)
class SizeLimits:
    """Upper bounds on the size of one computation.

    Parameters
    ----------
    max_elements : int -- elements of a scene (the product of its ``n_elements*``
        parameters, an upper bound of the count for meshes of several parts) [1].
        10 000 planar beam elements are 40 000 coordinates: a static solve of minutes.
    max_steps : int -- fixed time steps of one run [1]; 1e7 steps at the compiled
        step's ~20 us are minutes, at the Python step's ~1 ms hours
    max_memory : float -- memory of the recorded trajectory (q, v, a and nodal
        positions of every recorded point) [B]; 2 GB
    max_points : int -- points of one sweep [1]; each is at least one solve, and the
        store holds one file per point
    """

    max_elements: int | None = 10_000
    max_steps: int | None = 10_000_000
    max_memory: float | None = 2e9
    max_points: int | None = 100_000

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if v is not None and not (
                isinstance(v, int | float) and not isinstance(v, bool) and v > 0
            ):
                raise ValueError(f"SizeLimits.{f.name}={v!r}: must be positive or None")

    @classmethod
    def unlimited(cls) -> SizeLimits:
        """Return limits that refuse nothing (``--allow-large``)."""
        return cls(max_elements=None, max_steps=None, max_memory=None, max_points=None)

    def check(self, name: str, value: float, what: str) -> None:
        """Raise ValueError if ``value`` exceeds the limit ``name`` (None: no limit)."""
        limit = getattr(self, name)
        if limit is not None and value > limit:
            raise ValueError(
                f"{what} exceeds the limit {name}={limit:.6g}; {_HOW_TO_RAISE}"
            )


DEFAULT_LIMITS = SizeLimits()


def check_elements(
    params: Mapping[str, Any], limits: SizeLimits = DEFAULT_LIMITS
) -> None:
    """Refuse scene parameters asking for more elements than ``limits.max_elements``.

    Parameters
    ----------
    params : mapping -- scene parameters; every ``n_elements*`` entry is a count

    Raises
    ------
    ValueError -- naming the parameters, the estimate and the limit

    Examples
    --------
    >>> check_elements({"n_elements": 8})
    >>> check_elements({"n_elements": 10**7})  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: n_elements=10000000 gives about 1e+07 elements, ...max_elements=10000...
    """
    counts = {}
    for k, v in params.items():
        if not str(k).startswith("n_elements"):
            continue
        try:
            counts[str(k)] = float(v)
        except (TypeError, ValueError):
            continue  # not a number: the scene's own validation names it
    if not counts:
        return
    total = math.prod(max(c, 1.0) for c in counts.values())
    named = ", ".join(f"{k}={v:.10g}" for k, v in counts.items())
    limits.check(
        "max_elements", total, f"{named} gives about {total:.3g} elements, which"
    )
