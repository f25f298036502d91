"""``CompiledAlpha``: generalized-alpha on the compiled engine, fixed or adaptive steps.

This module owns the integrator behind ``ancf simulate``'s default: the scheme of
``alpha_scheme.py`` stepped by the compiled engine (``engine.c``: modified Newton whose
banded factorization is kept across iterations and steps), with the error control of
``step_control.py`` around it (the same local error estimate and PI controller as the
Python ``GeneralizedAlpha``, which stays the independent reference it is tested
against). Without a C compiler it falls back to that Python integrator with the same
options. It does not own the loop over steps (``simulate.py``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from ancf_core.solvers.engine.runtime import Engine, build_engine
from ancf_core.solvers.integrators.alpha_scheme import AlphaScheme
from ancf_core.solvers.integrators.base import (
    AbstractIntegrator,
    IntegratorState,
    StepStatus,
)
from ancf_core.solvers.integrators.generalized_alpha import GeneralizedAlpha
from ancf_core.solvers.integrators.step_control import (
    StepControlOptions,
    error_norm,
    propose_step,
)
from ancf_core.solvers.newton import NewtonOptions
from ancf_core.solvers.protocol import MechanicalSystem

__all__ = ["CompiledAlpha", "CompiledAlphaState", "ENGINE_NEWTON"]

#: Newton options of the engine: modified Newton, a refresh whenever the contraction
#: rate exceeds 0.1. Measured on the 64-element pendulum, h = 5e-4 s (one run): 126
#: us/step at 0.1 against 157 at 0.2 and 164 at 0.5 (fewer iterations outweigh the
#: tangent evaluations, which cost about 2 residuals there); tip difference 2e-8 m.
#: Increments to 1e-9 |q| (3.5 instead of 3.8 iterations per step there): a Newton
#: error of ~1e-9 m against time-discretization errors of 1e-6..1e-3 m at the steps
#: this package uses.
ENGINE_NEWTON = NewtonOptions(max_iterations=25, modified=True, contraction_limit=0.1,
                              increment_rtol=1e-9)

#: Where a tangent costs more than EXPENSIVE_TANGENT residual evaluations (Beam3D's
#: forward-derivative tangents: about 40), the engine tolerates a slower contraction,
#: EXPENSIVE_CONTRACTION_LIMIT, before evaluating it again. Measured on the 16-element
#: rotating strip, rtol 1e-4, 10 s (one run): 0.50 s CPU at 0.3 against 0.56 s at 0.1.
EXPENSIVE_TANGENT = 10.0
EXPENSIVE_CONTRACTION_LIMIT = 0.3

#: With error control, Newton stops at an increment of NEWTON_PER_LOCAL_ERROR times the
#: local error tolerance (when that is looser than NewtonOptions.increment_rtol): its
#: error then stays three decades below what the step-size control admits.
NEWTON_PER_LOCAL_ERROR = 1e-3


@dataclass
class CompiledAlphaState(IntegratorState):
    """State of a compiled-engine run: x = [q, v, a, abar] and the engine."""

    x: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    engine: Engine | None = None
    err_prev: float | None = None
    fallback: Any = None  # GeneralizedAlphaState when no compiler is present
    base_counters: dict[str, int] = field(default_factory=dict)
    setup_time: float = 0.0
    compile_time: float = 0.0
    compile_cpu_time: float = 0.0


@dataclass(frozen=True)
class CompiledAlpha(AbstractIntegrator):
    """Generalized-alpha ([CH93], [AB07]) stepped by the compiled engine.

    Parameters
    ----------
    rho_inf : float -- spectral radius at infinity in [0, 1] [1]
    newton : NewtonOptions | None -- Newton iteration (the same convergence test as
        ``GeneralizedAlpha``, evaluated in C); None: ``ENGINE_NEWTON`` with the
        contraction limit raised to ``EXPENSIVE_CONTRACTION_LIMIT`` where the measured
        tangent costs more than ``EXPENSIVE_TANGENT`` residuals, and with error control
        an increment tolerance of ``NEWTON_PER_LOCAL_ERROR`` rtol
    control : StepControlOptions -- error control (used when ``rtol`` is given)
    element_tangent : {"auto", "kernel", "forward"} -- element tangents of the
        iteration matrix (``Model.tangent_function``)
    cache_dir : str | None -- directory of compiled libraries (None: the user cache)
    """

    name: ClassVar[str] = "compiled_alpha"
    #: with error control, output times do not cut steps short (the driver
    #: interpolates: ``simulate.hermite_output``)
    dense_output: ClassVar[bool] = True

    rho_inf: float = 0.8
    newton: NewtonOptions | None = None
    control: StepControlOptions = StepControlOptions()
    element_tangent: str = "auto"
    cache_dir: str | None = None

    def __post_init__(self) -> None:
        AlphaScheme(self.rho_inf)  # validates rho_inf
        if self.newton is not None and not isinstance(self.newton, NewtonOptions):
            raise TypeError(f"newton={self.newton!r} must be a NewtonOptions or None")
        if self.newton is not None and self.newton.residual_atol != 0:
            raise ValueError(f"newton.residual_atol={self.newton.residual_atol!r}: "
                             "the compiled engine has no absolute residual tolerance "
                             "(must be 0)")
        if not isinstance(self.control, StepControlOptions):
            raise TypeError(f"control={self.control!r} must be a StepControlOptions")
        if self.element_tangent not in ("auto", "kernel", "forward"):
            raise ValueError(f"element_tangent={self.element_tangent!r}; allowed: "
                             "'auto', 'kernel', 'forward'")

    @property
    def order(self) -> int:
        return 2

    @property
    def scheme(self) -> AlphaScheme:
        return AlphaScheme(self.rho_inf)

    def python_reference(self) -> GeneralizedAlpha:
        """Return the Python integrator with the same scheme and options."""
        return GeneralizedAlpha(rho_inf=self.rho_inf,
                                newton=self.newton or ENGINE_NEWTON,
                                control=self.control)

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
    ) -> CompiledAlphaState:
        """Build (or load) the engine; x0 = [q0, v0, a0, a0], a0 = M^-1 f(q0, v0, t0)."""
        adaptive = self._check_step_request(dt, rtol, t0, t_end)
        w0 = time.perf_counter()
        engine = build_engine(
            system, self.scheme, element_tangent=self.element_tangent,
            cache_dir=None if self.cache_dir is None else Path(self.cache_dir))
        build_wall = time.perf_counter() - w0
        q = np.array(q0, dtype=float)
        v = np.array(v0, dtype=float)
        # a0 = M^-1 f(q0, v0, t0), the tolerances and the first step: the Python
        # reference's own init (one home for them)
        ref = self.python_reference().init(system, t0, q, v, t_end=t_end, dt=dt,
                                           rtol=rtol, output_times=output_times)
        if engine is None:  # no C compiler: the Python scheme with the same options
            state = CompiledAlphaState(system=system, t=ref.t, q=ref.q, v=ref.v,
                                       a=ref.a, h=ref.h, adaptive=ref.adaptive,
                                       rtol=ref.rtol, atol=ref.atol, fallback=ref,
                                       counters=ref.counters)
            return state
        opts = self.newton
        if opts is None:
            opts = ENGINE_NEWTON
            if engine.tangent_cost_ratio > EXPENSIVE_TANGENT:
                opts = replace(opts, contraction_limit=EXPENSIVE_CONTRACTION_LIMIT)
            if adaptive:
                opts = replace(opts, increment_rtol=max(
                    opts.increment_rtol, NEWTON_PER_LOCAL_ERROR * float(rtol)))
        engine.configure(opts)
        a = ref.a
        state = CompiledAlphaState(
            system=system, t=float(t0), q=q, v=v, a=a, h=ref.h, adaptive=adaptive,
            rtol=ref.rtol, atol=ref.atol,
            x=np.concatenate([q, v, a, a]), engine=engine,
            base_counters=engine.counters(),
            setup_time=build_wall - engine.library.compile_wall,
            compile_time=engine.library.compile_wall,
            compile_cpu_time=engine.library.compile_cpu,
        )
        state.counters.rhs_evaluations = ref.counters.rhs_evaluations
        return state

    def describe_costs(self, state: IntegratorState) -> dict[str, float]:
        """Return set-up and compile costs of the run [s] (C compiler CPU included)."""
        assert isinstance(state, CompiledAlphaState)
        return {"setup_time": state.setup_time, "compile_time": state.compile_time,
                "compile_cpu_time": state.compile_cpu_time}

    def _sync_counters(self, state: CompiledAlphaState) -> None:
        assert state.engine is not None
        now = state.engine.counters()
        c = state.counters
        base = state.base_counters
        c.newton_iterations = now["newton_iterations"] - base["newton_iterations"]
        c.jacobian_evaluations = (now["jacobian_evaluations"]
                                  - base["jacobian_evaluations"])
        c.factorizations = now["factorizations"] - base["factorizations"]
        c.rhs_evaluations = 1 + now["rhs_evaluations"] - base["rhs_evaluations"]

    def _accept(self, state: CompiledAlphaState, x1: NDArray[np.float64],
                t1: float) -> None:
        n = state.q.size
        state.x = x1.copy()
        state.q = state.x[:n]
        state.v = state.x[n:2 * n]
        state.a = state.x[2 * n:3 * n]
        state.t = t1
        state.counters.steps += 1
        self._sync_counters(state)

    def step(self, state: IntegratorState, t_stop: float) -> StepStatus:
        """Advance by one accepted step ending at or before ``t_stop``."""
        assert isinstance(state, CompiledAlphaState)
        if state.fallback is not None:
            ref = self.python_reference()
            status = ref.step(state.fallback, t_stop)
            fb = state.fallback
            state.t, state.q, state.v, state.a, state.h = fb.t, fb.q, fb.v, fb.a, fb.h
            return status
        engine = state.engine
        assert engine is not None
        ctrl = self.control
        rejections = 0
        while True:
            remaining = t_stop - state.t
            h = state.h
            clipped = False
            if remaining <= h * (1.0 + 1e-9):
                h, clipped = remaining, True
            code, x1, e = engine.step(state.x, state.t, h)
            if code != 0:
                message = engine.describe_failure(code, state.t, h)
                self._sync_counters(state)
                if not state.adaptive:
                    return StepStatus.failed("newton", state.t + h, message)
                state.counters.rejected_steps += 1
                rejections += 1
                state.h = h * 0.25
                if state.h < ctrl.h_min or rejections > ctrl.max_rejections:
                    return StepStatus.failed(
                        "step_size", state.t,
                        f"step size collapsed at t = {state.t:.10g} s: h = "
                        f"{state.h:.3g} s (h_min = {ctrl.h_min:.3g} s) after "
                        f"{rejections} rejections; last: {message}")
                continue
            h_next = state.h
            if state.adaptive:
                n = state.q.size
                err = error_norm(e, state.q, x1[:n], state.rtol, state.atol)
                if err > 1.0:
                    state.counters.rejected_steps += 1
                    rejections += 1
                    state.h = propose_step(h, err, None, 3, ctrl, accepted=False)
                    if state.h < ctrl.h_min or rejections > ctrl.max_rejections:
                        return StepStatus.failed(
                            "step_size", state.t,
                            f"step size collapsed at t = {state.t:.10g} s: h = "
                            f"{state.h:.3g} s (h_min = {ctrl.h_min:.3g} s), error "
                            f"norm {err:.3g} after {rejections} rejections")
                    continue
                h_next = propose_step(h, err, state.err_prev, 3, ctrl, accepted=True)
                state.err_prev = err
                if clipped:
                    h_next = max(h_next, state.h)
            self._accept(state, x1, t_stop if clipped else state.t + h)
            state.h = h_next
            return StepStatus.accepted(state.t)

    def advance_fixed(self, state: IntegratorState, n_steps: int
                      ) -> tuple[NDArray[np.float64], NDArray[np.float64], StepStatus]:
        """Take up to ``n_steps`` fixed steps of size ``state.h`` in one C call.

        Returns (t, x) of the accepted steps, (k,) times [s] and (k, 4n) states, and
        the status (failed if fewer than n_steps were taken). Fixed steps only.
        """
        assert isinstance(state, CompiledAlphaState)
        if state.fallback is not None or state.adaptive:
            raise ValueError("advance_fixed needs the compiled engine and fixed steps")
        engine = state.engine
        assert engine is not None
        n = state.q.size
        hist = np.empty((n_steps, 4 * n))
        x = state.x.copy()
        t0, h = state.t, state.h
        taken, code = engine.run(x, t0, h, n_steps, hist)
        times = t0 + h * np.arange(1, taken + 1)
        if taken:
            state.counters.steps += taken - 1
            self._accept(state, hist[taken - 1], float(times[-1]))
        else:
            self._sync_counters(state)
        if code != 0:
            t_fail = t0 + h * taken
            return times, hist[:taken], StepStatus.failed(
                "newton", t_fail + h, engine.describe_failure(code, t_fail, h))
        return times, hist[:taken], StepStatus.accepted(state.t)

