"""Explicit Runge-Kutta integration of the first-order form, with blow-up detection.

This module owns explicit Runge-Kutta methods given as Butcher tableaux (data): the
classical RK4 (fixed step) and Dormand-Prince 5(4) (fixed step or error-controlled). The
first-order form is y = (q, v), y' = (v, M^-1 f(q, v, t)) with a sparse LU of the
constant M computed once. The methods are here for comparison with the implicit ones and
to show where an explicit method fails: its step is bounded by the highest frequency of
the mesh (RK4 on an undamped oscillator: omega h <= 2 sqrt(2)).

References
----------
.. [HNW] E. Hairer, S. P. Norsett, G. Wanner, Solving Ordinary Differential Equations I,
   2nd ed., Springer 1993: Table II.1.2 (RK4), Table II.5.2 (Dormand-Prince 5(4)),
   Sec. IV.2 of vol. II for stability domains.
.. [DP80] J. R. Dormand, P. J. Prince, A family of embedded Runge-Kutta formulae,
   J. Comput. Appl. Math. 6 (1980) 19-26.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar, Literal

import numpy as np
from numpy.typing import NDArray

from ancf_core.solvers.integrators.base import (
    AbstractIntegrator,
    IntegratorState,
    MassSolver,
    StepStatus,
)
from ancf_core.solvers.integrators.step_control import (
    StepControlOptions,
    error_norm,
    initial_step_size,
    propose_step,
)
from ancf_core.solvers.protocol import MechanicalSystem

__all__ = [
    "TABLEAUX",
    "ButcherTableau",
    "ExplicitRungeKutta",
    "ExplicitRungeKuttaState",
]


@dataclass(frozen=True)
class ButcherTableau:
    """An explicit Runge-Kutta method as data.

    Attributes
    ----------
    c : (s,) tuple -- nodes; A : (s, s) lower-triangular tuple of rows; b : (s,) weights
    b_error : (s,) tuple | None -- b minus the embedded weights (local error estimate)
    order : int -- order of the propagated solution
    error_exponent : int -- exponent of the local error estimate in h
    fsal : bool -- the last stage is f at the new point (first same as last)
    """

    c: tuple[float, ...]
    A: tuple[tuple[float, ...], ...]
    b: tuple[float, ...]
    b_error: tuple[float, ...] | None
    order: int
    error_exponent: int
    fsal: bool


_RK4 = ButcherTableau(
    c=(0.0, 0.5, 0.5, 1.0),
    A=((), (0.5,), (0.0, 0.5), (0.0, 0.0, 1.0)),
    b=(1 / 6, 1 / 3, 1 / 3, 1 / 6),
    b_error=None,
    order=4,
    error_exponent=5,
    fsal=False,
)

_DP_B = (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0.0)
_DP_BHAT = (
    5179 / 57600,
    0.0,
    7571 / 16695,
    393 / 640,
    -92097 / 339200,
    187 / 2100,
    1 / 40,
)
_DOPRI5 = ButcherTableau(
    c=(0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0),
    A=(
        (),
        (1 / 5,),
        (3 / 40, 9 / 40),
        (44 / 45, -56 / 15, 32 / 9),
        (19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729),
        (9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656),
        _DP_B[:6],
    ),
    b=_DP_B,
    b_error=tuple(b - bh for b, bh in zip(_DP_B, _DP_BHAT, strict=True)),
    order=5,
    # The embedded solution is 4th order: its local error is O(h^5).
    error_exponent=5,
    fsal=True,
)

TABLEAUX: dict[str, ButcherTableau] = {"rk4": _RK4, "dopri5": _DOPRI5}


@dataclass
class ExplicitRungeKuttaState(IntegratorState):
    """State of an explicit RK run: adds y = (q, v), y' at t, and the blow-up bound."""

    y: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    dy: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    mass: MassSolver | None = None
    y_bound: float = np.inf
    err_prev: float | None = None


@dataclass(frozen=True)
class ExplicitRungeKutta(AbstractIntegrator):
    """Explicit Runge-Kutta method on y = (q, v), y' = (v, M^-1 f).

    Parameters
    ----------
    method : {'rk4', 'dopri5'} -- classical RK4 (fixed step only) or Dormand-Prince 5(4)
        (fixed step, or error control when ``rtol`` is given)
    control : StepControlOptions -- error control
    blowup_factor : float -- a state with ||y||_inf > blowup_factor max(1, ||y0||_inf)
        (SI units: m, m/s, ...) or a non-finite state ends the run as a blow-up [1]

    Examples
    --------
    >>> ExplicitRungeKutta(method="rk4").order
    4
    """

    name: ClassVar[str] = "explicit_rk"

    method: Literal["rk4", "dopri5"] = "dopri5"
    control: StepControlOptions = StepControlOptions()
    blowup_factor: float = 1e6

    def __post_init__(self) -> None:
        if self.method not in TABLEAUX:
            raise ValueError(
                f"method={self.method!r} must be one of {sorted(TABLEAUX)}"
            )
        if not isinstance(self.control, StepControlOptions):
            raise TypeError(f"control={self.control!r} must be a StepControlOptions")
        if not (np.isfinite(self.blowup_factor) and self.blowup_factor > 1):
            raise ValueError(
                f"blowup_factor={self.blowup_factor!r} must be finite and > 1"
            )

    @property
    def tableau(self) -> ButcherTableau:
        return TABLEAUX[self.method]

    @property
    def order(self) -> int:
        return self.tableau.order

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
    ) -> ExplicitRungeKuttaState:
        """Return the initial state (M factorized once, y' evaluated at t0)."""
        adaptive = self._check_step_request(dt, rtol, t0, t_end)
        if adaptive and self.tableau.b_error is None:
            raise ValueError(
                f"rtol={rtol!r}: method={self.method!r} has no embedded error "
                "estimate; "
                "use method='dopri5' or a fixed step dt"
            )
        mass = MassSolver(system.mass_matrix())
        q = np.array(q0, dtype=float)
        v = np.array(v0, dtype=float)
        y = np.concatenate([q, v])
        state = ExplicitRungeKuttaState(
            system=system,
            t=float(t0),
            q=q,
            v=v,
            a=np.zeros_like(q),
            h=0.0,
            adaptive=adaptive,
            rtol=float(rtol) if adaptive else 0.0,
            atol=self.control.resolve_atol(rtol) if adaptive else 0.0,
            y=y,
            mass=mass,
            y_bound=self.blowup_factor * max(1.0, float(np.max(np.abs(y)))),
        )
        state.dy = self._rhs(state, state.t, y)
        state.a = state.dy[q.size :].copy()
        if dt is not None:
            state.h = float(dt)
        else:
            state.h = initial_step_size(
                lambda t, yy: self._rhs(state, t, yy),
                t0,
                y,
                state.dy,
                self.order,
                state.rtol,
                state.atol,
                t_end - t0,
            )
        return state

    def _rhs(
        self, state: ExplicitRungeKuttaState, t: float, y: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        n = state.q.size
        assert state.mass is not None
        state.counters.rhs_evaluations += 1
        f = state.system.force(y[:n], y[n:], t)
        return np.concatenate([y[n:], state.mass.solve(f)])

    def step(self, state: IntegratorState, t_stop: float) -> StepStatus:
        """Advance by one accepted step ending at or before ``t_stop``."""
        assert isinstance(state, ExplicitRungeKuttaState)
        tab = self.tableau
        ctrl = self.control
        rejections = 0
        while True:
            remaining = t_stop - state.t
            h = state.h
            clipped = False
            if remaining <= h * (1.0 + 1e-9):
                h, clipped = remaining, True
            k = [state.dy]
            for i in range(1, len(tab.c)):
                yi = state.y + h * sum(
                    (
                        aij * kj
                        for aij, kj in zip(tab.A[i], k, strict=False)
                        if aij != 0.0
                    ),
                    start=np.zeros_like(state.y),
                )
                k.append(self._rhs(state, state.t + tab.c[i] * h, yi))
            y1 = state.y + h * sum(
                (bj * kj for bj, kj in zip(tab.b, k, strict=True) if bj != 0.0),
                start=np.zeros_like(state.y),
            )
            h_next = state.h
            if state.adaptive:
                assert tab.b_error is not None
                e = h * sum(
                    (
                        ej * kj
                        for ej, kj in zip(tab.b_error, k, strict=True)
                        if ej != 0.0
                    ),
                    start=np.zeros_like(state.y),
                )
                err = error_norm(e, state.y, y1, state.rtol, state.atol)
                if err > 1.0:
                    state.counters.rejected_steps += 1
                    rejections += 1
                    state.h = propose_step(
                        h, err, None, tab.error_exponent, ctrl, accepted=False
                    )
                    if state.h < ctrl.h_min or rejections > ctrl.max_rejections:
                        return StepStatus.failed(
                            "step_size",
                            state.t,
                            f"step size collapsed at t = {state.t:.10g} s: "
                            f"h = {state.h:.3g} s (h_min = {ctrl.h_min:.3g} s), error "
                            f"norm {err:.3g} after {rejections} rejections",
                        )
                    continue
                h_next = propose_step(
                    h, err, state.err_prev, tab.error_exponent, ctrl, accepted=True
                )
                state.err_prev = err
                if clipped:
                    h_next = max(h_next, state.h)
            t1 = t_stop if clipped else state.t + h
            y_norm = float(np.max(np.abs(y1)))
            if not np.isfinite(y_norm) or y_norm > state.y_bound:
                return StepStatus.failed(
                    "blowup",
                    t1,
                    f"solution blew up at t = {t1:.10g} s (h = {h:.3g} s): "
                    f"||y||_inf = {y_norm:.3g} exceeds {state.y_bound:.3g}; "
                    "the step is "
                    "probably beyond the explicit stability limit",
                )
            dy1 = k[-1] if tab.fsal else self._rhs(state, t1, y1)
            n = state.q.size
            state.y, state.dy = y1, dy1
            state.q, state.v, state.a = y1[:n].copy(), y1[n:].copy(), dy1[n:].copy()
            state.t = t1
            state.h = h_next
            state.counters.steps += 1
            return StepStatus.accepted(t1)
