"""FMI 2.0 and 3.0 co-simulation FMUs generated from the ancf_core models.

Public API (imported lazily, so that ``import fmu`` stays cheap)::

    StepModel, Quantity                  fmu.step_model     what a scene hands over
    build_fmu(step_model, path, fmi_version=2|3) -> Path
                                         fmu.package        C generation, compile, zip
    check_fmu(path, reference) -> dict   fmu.check          fmpy validation + simulation
    simulate_in_process(step_model, ...) fmu.reference      the FMU's Python twin
    step_model_for_scene(name, params)   fmu.scenes         the scene -> StepModel table
    add_fmu_parser(subparsers)           fmu.cli            ``ancf fmu build|check``

A scene author supplies CasADi Functions with the signatures of docs/CONTRACTS.md ("Step
function") plus metadata; see `fmu.step_model` for the exact contract.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "StepModel": "fmu.step_model",
    "Quantity": "fmu.step_model",
    "build_fmu": "fmu.package",
    "check_fmu": "fmu.check",
    "simulate_in_process": "fmu.reference",
    "step_model_for_scene": "fmu.scenes",
    "add_fmu_parser": "fmu.cli",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'fmu' has no attribute {name!r}")
