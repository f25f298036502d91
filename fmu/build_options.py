"""Build options recorded in an FMU's description, so that a check can rebuild its run.

This module owns the one spelling of the recorded build options: ``describe`` appends
them after `BUILD_TAG` to the modelDescription's description, ``parse_build_options``
reads them back (``ancf fmu check`` rebuilds the native run of the same scene from
them). It knows nothing of scenes.
"""

from __future__ import annotations

from collections.abc import Mapping

__all__ = ["BUILD_TAG", "describe", "parse_build_options"]

# The build options travel in the modelDescription description after this tag.
BUILD_TAG = "build options:"


def describe(text: str, options: Mapping[str, float]) -> str:
    """Return a description line that records the build options (see BUILD_TAG)."""
    opts = " ".join(f"{k}={float(v)!r}" for k, v in sorted(options.items()))
    return f"{text}; {BUILD_TAG} {opts}"


def parse_build_options(description: str) -> dict[str, float]:
    """Return the build options recorded by `describe` ({} if there are none).

    Examples
    --------
    >>> parse_build_options(describe("chain", {"n_elements": 4}))
    {'n_elements': 4.0}
    """
    _, sep, rest = (description or "").partition(BUILD_TAG)
    if not sep:
        return {}
    out: dict[str, float] = {}
    for item in rest.split():
        name, _, value = item.partition("=")
        out[name] = float(value)
    return out
