"""Time integrators behind ``AbstractIntegrator`` (see ``base.py`` for the contract)."""

from ancf_core.solvers.integrators.base import (
    AbstractIntegrator,
    IntegratorState,
    StepStatus,
    WorkCounters,
)
from ancf_core.solvers.integrators.explicit_rk import ExplicitRungeKutta
from ancf_core.solvers.integrators.generalized_alpha import GeneralizedAlpha
from ancf_core.solvers.integrators.generated_step import GeneratedGeneralizedAlpha
from ancf_core.solvers.integrators.step_control import StepControlOptions
from ancf_core.solvers.integrators.sundials import Sundials, build_flow_map
from ancf_core.solvers.newton import NewtonOptions

__all__ = [
    "AbstractIntegrator",
    "ExplicitRungeKutta",
    "GeneralizedAlpha",
    "GeneratedGeneralizedAlpha",
    "IntegratorState",
    "NewtonOptions",
    "StepControlOptions",
    "StepStatus",
    "Sundials",
    "WorkCounters",
    "build_flow_map",
]
