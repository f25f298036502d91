"""Scene specifications: named SI parameters with units, defaults and validation.

A scene is a function of keyword-only SI parameters returning a :class:`SceneModel` (the
assembled model plus its outputs of interest).  This module owns the scene's parameter
table (:class:`SceneSpec`: names, defaults, resolution of ``--set NAME=VALUE``); each
entry is the library's one parameter schema, :class:`ancf_core.parameters.Parameter`
(re-exported here), whose ``convert`` is the one check of a value.  The scene table
itself is the explicit dict in :mod:`ancf_core.scenes`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ancf_core.parameters import Bounds, Parameter

__all__ = [
    "Bounds",
    "Output",
    "Parameter",
    "SceneModel",
    "SceneSpec",
    "parse_assignments",
]


@dataclass(frozen=True)
class Output:
    """An output of interest: name, unit, long name."""

    name: str
    unit: str
    long_name: str


@dataclass
class SceneModel:
    """What a scene builds: the model, its outputs and what a solver needs to know.

    Attributes
    ----------
    model : the assembled model (MechanicalSystem)
    outputs : callable q_full -> dict name -> float (the outputs of interest)
    output_table : tuple of Output -- names, units, long names, in order
    params : dict -- the validated SI parameters
    info : dict -- scene facts worth recording (DOF counts, modelling choices)
    dynamic_outputs : callable (q_full, v_full, a_full, t) -> dict, optional -- outputs
        that need rates or accelerations (reaction forces, drive torques)
    dynamic_output_table : tuple of Output -- their names, units, long names
    t_end, dt : float, optional -- the scene's default simulated time and step [s]
    rtol : float, optional -- the scene's default relative tolerance [1]: error-controlled
        steps by default (with an integrator that has them; else fixed steps of ``dt``)
    integrator : str -- the scene's default integrator name (``ancf simulate``)
    initial_state : (q0, v0), optional -- start of a simulation (default: model's)
    """

    model: Any
    outputs: Callable[[NDArray[np.float64]], dict[str, float]]
    output_table: tuple[Output, ...]
    params: dict[str, Any]
    info: dict[str, Any] = field(default_factory=dict)
    dynamic_outputs: Callable[..., dict[str, float]] | None = None
    dynamic_output_table: tuple[Output, ...] = ()
    t_end: float | None = None
    dt: float | None = None
    rtol: float | None = None
    integrator: str = "compiled_alpha"
    initial_state: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None


@dataclass(frozen=True)
class SceneSpec:
    """A named scene: its parameter table, outputs and builder."""

    name: str
    description: str
    parameters: tuple[Parameter, ...]
    build: Callable[..., SceneModel]
    analyses: tuple[str, ...] = ("static", "modes")

    def parameter(self, name: str) -> Parameter:
        """Return the parameter called ``name`` or raise ValueError listing the known."""
        for p in self.parameters:
            if p.name == name:
                return p
        known = ", ".join(p.name for p in self.parameters)
        raise ValueError(f"scene {self.name}: unknown parameter {name!r} (known: {known})")

    def resolve(self, values: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """Return all parameters: defaults overridden by ``values``, each validated."""
        values = dict(values or {})
        out = {p.name: p.default for p in self.parameters}
        for name, v in values.items():
            out[name] = self.parameter(name).convert(v)
        return out

    def make(self, values: Mapping[str, Any] | None = None, **options: Any) -> SceneModel:
        """Validate the parameters and build the scene."""
        params = self.resolve(values)
        return self.build(**params, **options)


def parse_assignments(items: list[str] | None) -> dict[str, str]:
    """Parse ``NAME=VALUE`` strings; raise ValueError naming a malformed one."""
    out: dict[str, str] = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        if not sep or not name.strip() or not value.strip():
            raise ValueError(f"--set {item!r}: expected NAME=VALUE")
        if name.strip() in out:
            raise ValueError(f"--set: parameter {name.strip()!r} given twice")
        out[name.strip()] = value.strip()
    return out
