"""Exceptions raised by the time-integration driver when a step fails.

This module owns the failure vocabulary of the integrators: an integrator reports a
failed step as a value (:class:`ancf_core.solvers.integrators.base.StepStatus`), and the
driver (:mod:`ancf_core.solvers.simulate`) turns that value into one of the exceptions
below with :func:`error_from_status`. Every exception names the simulated time at which
the failure happened (attribute ``t`` [s]); a Newton failure outside time stepping (the
continuation corrector) has ``t`` None.
"""

from __future__ import annotations

__all__ = [
    "IntegratorError",
    "NewtonDidNotConverge",
    "SolutionBlewUp",
    "StepSizeCollapsed",
    "SundialsFailure",
]


class IntegratorError(RuntimeError):
    """Base class of every time-step failure; ``t`` [s] is where it happened."""

    def __init__(self, message: str, *, t: float) -> None:
        super().__init__(message)
        self.t = float(t)


class NewtonDidNotConverge(IntegratorError):
    """A Newton iteration diverged, stalled, met a singular system or produced NaN.

    The one Newton failure of the package: an implicit time step's (``t`` [s] is where
    it happened) and, through the subclass
    ``helicoseir_study.continuation.NewtonDidNotConverge`` that is also a
    ``ContinuationError``, the continuation corrector's (no time: ``t`` is None).
    """

    def __init__(self, message: str, *, t: float | None = None) -> None:
        RuntimeError.__init__(self, message)
        self.t = None if t is None else float(t)


class StepSizeCollapsed(IntegratorError):
    """Error control (or repeated Newton failures) drove the step below ``h_min``."""


class SolutionBlewUp(IntegratorError):
    """An explicit method produced NaN or a state that grew beyond the blow-up bound."""


class SundialsFailure(IntegratorError):
    """A SUNDIALS integrator (IDAS/CVODES, through CasADi) reported an error."""


_ERROR_TYPES: dict[str, type[IntegratorError]] = {
    "newton": NewtonDidNotConverge,
    "step_size": StepSizeCollapsed,
    "blowup": SolutionBlewUp,
    "solver": SundialsFailure,
}


def error_from_status(failure: str, message: str, t: float) -> IntegratorError:
    """Build the exception matching a failed step's ``failure`` kind.

    Parameters
    ----------
    failure : str -- one of 'newton', 'step_size', 'blowup', 'solver'
    message : str -- human-readable description (should name the time)
    t : float -- simulated time of the failure [s]

    Raises
    ------
    ValueError
        If ``failure`` is not a known kind.
    """
    try:
        cls = _ERROR_TYPES[failure]
    except KeyError:
        raise ValueError(
            f"failure={failure!r} is not one of {sorted(_ERROR_TYPES)}"
        ) from None
    return cls(message, t=t)
