"""Build options recorded in an FMU's description, so that a check can rebuild its run.

This module owns the one spelling of the recorded build options: ``describe`` appends
them after `BUILD_TAG` to the modelDescription's description, ``parse_build_options``
reads them back (``ancf fmu check`` rebuilds the native run of the same scene from
them). It knows nothing of scenes.

It also holds the schema of the build options every FMU shares (`MAX_STEP`,
`RHO_INF`, ...): each is an ``ancf_core.parameters.Parameter``, the library's one
parameter schema, whose ``convert`` is the one check of a value (a scene's own options
are its scene parameters, checked by the same schema); `build_option` spells a refusal
the way the build options always have, ``NAME=VALUE must be REQUIREMENT``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ancf_core.parameters import Bounds, Parameter

__all__ = [
    "BUILD_TAG",
    "MAX_STEP",
    "NEWTON_ITERATIONS",
    "RHO_INF",
    "TORQUE_INPUT",
    "INTEGRATOR_OPTIONS",
    "build_option",
    "integrator_defaults",
    "describe",
    "parse_build_options",
]

#: The default FMU parameter max_step: the longest substep of the FMU's integrator.
MAX_STEP = Parameter(
    "max_step", 1e-3, "s", "longest substep (default of the FMU parameter)",
    bound="positive",
)
#: The spectral radius at infinity of the FMU's generalized-alpha (fixed in the C).
RHO_INF = Parameter(
    "rho_inf", 0.8, "1", "generalized-alpha spectral radius at infinity",
    bound=Bounds(0.0, 1.0),
)
#: A drive scene built with the shaft speed as a state driven by an input torque.
TORQUE_INPUT = Parameter(
    "torque_input", 0, "1", "1: the frame rate is a shaft driven by an input torque",
    kind="int", bound=Bounds(0, 1),
)
#: The most Newton iterations per substep of a CasADi rootfinder (fixed in the C).
NEWTON_ITERATIONS = Parameter(
    "newton_iterations", 20, "1", "most Newton iterations per substep",
    kind="int", bound=Bounds(1, 1000),
)


#: The integrator's build options every scene FMU takes, by name.
INTEGRATOR_OPTIONS: dict[str, Parameter] = {p.name: p for p in (MAX_STEP, RHO_INF)}


def integrator_defaults(max_step: float) -> dict[str, float]:
    """Return the integrator options' values before any build option: the scene's
    ``max_step`` [s] and `RHO_INF`'s default."""
    return {MAX_STEP.name: max_step, RHO_INF.name: RHO_INF.default}


def build_option(parameter: Parameter, value: Any) -> Any:
    """Return ``value`` converted by ``parameter`` (its schema's one check).

    Raises
    ------
    ValueError
        One line, ``NAME=VALUE must be REQUIREMENT`` (the requirement from the schema).

    Examples
    --------
    >>> build_option(MAX_STEP, "5e-4")
    0.0005
    >>> build_option(RHO_INF, 1.5)
    Traceback (most recent call last):
    ...
    ValueError: rho_inf=1.5 must be in [0, 1]
    """
    try:
        return parameter.convert(value)
    except ValueError:
        raise ValueError(
            f"{parameter.name}={value!r} must be {parameter.requirement}"
        ) from None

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
