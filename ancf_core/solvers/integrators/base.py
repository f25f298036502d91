"""The integrator interface: ``AbstractIntegrator``, its state and its step status.

This module owns the contract every time integrator keeps (``init``, ``step``,
``order``, options as frozen dataclasses) and the shared pieces that are not specific to
one method: the integrator state with its work counters, the step-status value and the
cached factorization of the constant mass matrix. It implements no method; those live in
``generalized_alpha.py``, ``explicit_rk.py`` and ``sundials.py``. The loop over steps is
``ancf_core.solvers.simulate``.

Contract
--------
``state = integrator.init(system, t0, q0, v0, *, t_end, dt, rtol, output_times)``
prepares an explicit state (time, coordinates and whatever the method carries).
``status = integrator.step(state, t_stop)`` advances ``state`` by one accepted step that
ends at or before ``t_stop`` (a step is shortened to land exactly on ``t_stop``); on
failure ``state`` is left untouched and ``status.ok`` is False with a message that names
the time. ``dt`` alone means fixed steps of that size; ``rtol`` means error control
(``dt`` is then the initial step, estimated when None).
"""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from ancf_core.solvers.protocol import MechanicalSystem

__all__ = [
    "AbstractIntegrator",
    "FailureKind",
    "IntegratorState",
    "MassSolver",
    "StepStatus",
    "WorkCounters",
]

FailureKind = Literal["newton", "step_size", "blowup", "solver"]


@dataclass(frozen=True)
class StepStatus:
    """Outcome of one call to ``AbstractIntegrator.step``.

    Attributes
    ----------
    ok : bool -- True when a step was accepted
    t : float -- time reached (ok) or time at which the step failed [s]
    failure : FailureKind | None -- kind of failure; None when ok
    message : str -- description of the failure, naming the time; empty when ok
    """

    ok: bool
    t: float
    failure: FailureKind | None = None
    message: str = ""

    @classmethod
    def accepted(cls, t: float) -> StepStatus:
        """Return the status of an accepted step ending at ``t``."""
        return cls(True, float(t))

    @classmethod
    def failed(cls, failure: FailureKind, t: float, message: str) -> StepStatus:
        """Return the status of a failed step at time ``t``."""
        return cls(False, float(t), failure, message)


@dataclass
class WorkCounters:
    """Cumulative work of a run (all counts since ``init``).

    ``rhs_evaluations`` counts evaluations of f(q, v, t); ``jacobian_evaluations``
    counts calls of ``force_jacobians`` (or SUNDIALS Jacobian setups);
    ``factorizations`` counts sparse LU factorizations of iteration matrices.
    """

    steps: int = 0
    rejected_steps: int = 0
    newton_iterations: int = 0
    rhs_evaluations: int = 0
    jacobian_evaluations: int = 0
    factorizations: int = 0

    def snapshot(self) -> WorkCounters:
        """Return an independent copy."""
        return dataclasses.replace(self)


@dataclass
class IntegratorState:
    """Explicit state of a run; integrators subclass it to add what they carry.

    Attributes
    ----------
    system : MechanicalSystem -- the integrated system
    t : float -- current time [s]
    q, v, a : (n,) ndarray -- coordinates, rates and accelerations at ``t``
    h : float -- step size of the next attempt [s]
    adaptive : bool -- error control on (``rtol`` given) or fixed step
    rtol, atol : float -- relative and absolute tolerances (adaptive only)
    counters : WorkCounters -- work done so far
    """

    system: MechanicalSystem
    t: float
    q: NDArray[np.float64]
    v: NDArray[np.float64]
    a: NDArray[np.float64]
    h: float
    adaptive: bool
    rtol: float = 0.0
    atol: float = 0.0
    counters: WorkCounters = field(default_factory=WorkCounters)


class MassSolver:
    """Sparse LU of the constant mass matrix, factorized once and reused.

    Parameters
    ----------
    M : (n, n) sparse matrix -- mass matrix [kg, kg m, ...]

    Raises
    ------
    ValueError
        If M is not square or is singular.
    """

    def __init__(self, M: sp.spmatrix) -> None:
        M = sp.csc_matrix(M, dtype=float, copy=True)
        # canonical CSC (sorted, no duplicates): CasADi aborts the process on
        # unsorted row indices when the matrix is converted to a DM
        M.sum_duplicates()
        M.sort_indices()
        if M.shape[0] != M.shape[1]:
            raise ValueError(f"mass matrix shape {M.shape} is not square")
        try:
            self._lu = spla.splu(M)
        except RuntimeError as exc:
            raise ValueError(f"mass matrix is singular: {exc}") from exc
        self.M = M

    def solve(self, rhs: NDArray[np.float64]) -> NDArray[np.float64]:
        """Return M^-1 rhs."""
        return self._lu.solve(np.asarray(rhs, dtype=float))


class AbstractIntegrator(ABC):
    """A time integrator for ``M a = f(q, v, t)`` (see the module docstring).

    Concrete integrators are frozen dataclasses whose fields are their options, so a
    variant that differs only in numbers is data (``GeneralizedAlpha(rho_inf=0.8)``).
    """

    name: ClassVar[str]
    supports_fixed_step: ClassVar[bool] = True
    supports_adaptive: ClassVar[bool] = True

    @property
    @abstractmethod
    def order(self) -> int:
        """Return the global order of accuracy in the step size (declared, verified)."""

    @abstractmethod
    def init(
        self,
        system: MechanicalSystem,
        t0: float,
        q0: NDArray[np.float64],
        v0: NDArray[np.float64],
        *,
        t_end: float,
        dt: float | None = None,
        rtol: float | None = None,
        output_times: NDArray[np.float64] | None = None,
    ) -> IntegratorState:
        """Return the initial state of a run from (t0, q0, v0) towards t_end."""

    @abstractmethod
    def step(self, state: IntegratorState, t_stop: float) -> StepStatus:
        """Advance ``state`` by one accepted step ending at or before ``t_stop``."""

    def describe(self) -> dict[str, Any]:
        """Return the integrator name and options as flat netCDF-serializable attrs."""
        out: dict[str, Any] = {"integrator": self.name, "order": int(self.order)}
        for key, value in _flatten(dataclasses.asdict(self)).items():  # type: ignore[call-overload]
            out[f"integrator_{key}"] = value
        return out

    def _check_step_request(
        self, dt: float | None, rtol: float | None, t0: float, t_end: float
    ) -> bool:
        """Validate dt/rtol/t_end for this integrator; return True for adaptive."""
        if not np.isfinite(t0) or not np.isfinite(t_end) or t_end <= t0:
            raise ValueError(
                f"t_end={t_end!r} must be finite and greater than t0={t0!r}"
            )
        if dt is not None and not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt={dt!r} must be a positive finite step size [s]")
        if rtol is not None and not (np.isfinite(rtol) and 0 < rtol < 1):
            raise ValueError(f"rtol={rtol!r} must lie in (0, 1)")
        adaptive = rtol is not None
        if adaptive and not self.supports_adaptive:
            raise ValueError(
                f"rtol={rtol!r}: integrator {self.name!r} has no error control"
            )
        if not adaptive:
            if not self.supports_fixed_step:
                raise ValueError(
                    f"rtol=None: integrator {self.name!r} needs a tolerance"
                )
            if dt is None:
                raise ValueError(
                    "dt=None and rtol=None: give a fixed step dt or a tolerance rtol"
                )
        return adaptive


def _flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in d.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_flatten(value, name + "_"))
        elif value is None:
            out[name] = "none"
        elif isinstance(value, bool):
            out[name] = int(value)
        elif isinstance(value, (int, float, str)):
            out[name] = value
        else:
            out[name] = str(value)
    return out
