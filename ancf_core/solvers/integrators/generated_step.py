"""Generalized-alpha stepping through the generated (optionally compiled) step Function.

This module owns an integrator that runs the CasADi step of ``step_codegen.py`` instead
of the Python Newton loop of ``generalized_alpha.py``: the whole step (predictor, a
fixed number of Newton iterations with a sparse QR solve, update) is one Function call,
compiled to C and cached by ``ancf_core.compile.compile_function`` when a compiler is
present, and ``steps_per_call`` steps are taken per call (``Function.mapaccum``), as
DESIGN.md (Performance) asks. Fixed step only; a step whose final residual ||M a -
f||_inf exceeds both the tolerance and its round-off floor (the step's ``res_floor``
output, the Python integrator's floor estimate) fails (``NewtonDidNotConverge``),
because generated code cannot report non-convergence itself. It does not own code
generation or the cache.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, ClassVar

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ancf_core.solvers.integrators.base import (
    AbstractIntegrator,
    IntegratorState,
    MassSolver,
    StepStatus,
)
from ancf_core.solvers.integrators.generalized_alpha import GeneralizedAlpha
from ancf_core.solvers.integrators.step_codegen import (
    StepFunctions,
    build_multistep_function,
    build_step_functions,
)
from ancf_core.solvers.protocol import MechanicalSystem

__all__ = ["GeneratedGeneralizedAlpha", "GeneratedStepState"]


@dataclass
class GeneratedStepState(IntegratorState):
    """State of a generated-step run: x = [q, v, a, abar] and the Functions."""

    x: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    p: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    functions: StepFunctions | None = None
    single: Any = None
    multi: Any = None
    force_scale: float = 0.0
    M: Any = None


@dataclass(frozen=True)
class GeneratedGeneralizedAlpha(AbstractIntegrator):
    """Fixed-step generalized-alpha ([CH93], [AB07]), one generated Function per call.

    Parameters
    ----------
    rho_inf : float -- spectral radius at infinity in [0, 1] [1]
    newton_iterations : int -- fixed full-Newton iterations per step (predictor a_n)
    residual_rtol : float -- a step is accepted when
        ||M a - f||_inf <= max(residual_rtol * F + residual_atol, res_floor), F the
        largest ||M a||_inf and ||f(q0, v0, t0)||_inf seen so far, res_floor the
        residual's round-off floor 1e3 eps max|S| ||q||_inf (S the iteration matrix,
        as ``GeneralizedAlpha``) [1]; 1e-8 is well above the round-off of assembled
        ANCF forces (~1e-13 relative) unless the structure is stiff and lightly loaded
        (steel: eps |K| |q| > 1e-8 |f|), where the floor decides
    residual_atol : float -- absolute residual tolerance [N]
    jacobian_updates : int | None -- iterations that evaluate the iteration matrix;
        the rest reuse it (modified Newton); None: every iteration
    steps_per_call : int -- steps per Function call (``mapaccum``); the driver records
        one point per call
    compile : bool -- compile to C (cached; falls back to CasADi's evaluator without a
        compiler)

    A system that also has ``tangent_function()`` -> 'tangent'(q, v, t, p) -> (K, C)
    (K = -df/dq, C = -df/dv) gets its iteration matrix from it instead of from AD of
    ``force_function``'s graph.
    element_tangent : {"auto", "kernel", "forward"} -- passed to
        ``Model.tangent_function`` unless "auto": "kernel" gives the fastest steps once
        compiled, "forward" the least C (Beam3D rotating_strip, 16 elements: compile
        9.5 s instead of 236 s, steps 1.7x slower; "auto" picks "forward" only for
        element kernels over ``TANGENT_KERNEL_MAX_INSTRUCTIONS``)
    cache_dir : str | None -- directory of compiled libraries; None: the user cache of
        ``ancf_core.compile.default_cache_dir``
    """

    name: ClassVar[str] = "generalized_alpha_generated"
    supports_adaptive: ClassVar[bool] = False

    rho_inf: float = 1.0
    newton_iterations: int = 4
    residual_rtol: float = 1e-8
    residual_atol: float = 0.0
    jacobian_updates: int | None = None
    steps_per_call: int = 1
    compile: bool = True
    cache_dir: str | None = None
    element_tangent: str = "auto"

    def __post_init__(self) -> None:
        GeneralizedAlpha(rho_inf=self.rho_inf)  # validates rho_inf
        if self.element_tangent not in ("auto", "kernel", "forward"):
            raise ValueError(
                f"element_tangent={self.element_tangent!r}; allowed: 'auto', "
                "'kernel', 'forward'"
            )
        if not (
            isinstance(self.newton_iterations, int) and self.newton_iterations >= 1
        ):
            raise ValueError(
                f"newton_iterations={self.newton_iterations!r} must be an int >= 1"
            )
        if self.jacobian_updates is not None and not (
            isinstance(self.jacobian_updates, int)
            and not isinstance(self.jacobian_updates, bool)
            and self.jacobian_updates >= 1
        ):
            raise ValueError(
                f"jacobian_updates={self.jacobian_updates!r} must be None or an "
                "int >= 1"
            )
        if not (isinstance(self.steps_per_call, int) and self.steps_per_call >= 1):
            raise ValueError(
                f"steps_per_call={self.steps_per_call!r} must be an int >= 1"
            )
        for name in ("residual_rtol", "residual_atol"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"{name}={value!r} must be finite and >= 0")

    @property
    def order(self) -> int:
        return 2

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
    ) -> GeneratedStepState:
        """Build (and compile) the step Functions; x0 = [q0, v0, a0, a0]."""
        self._check_step_request(dt, rtol, t0, t_end)
        assert dt is not None
        q = np.array(q0, dtype=float)
        v = np.array(v0, dtype=float)
        # optional extension of the protocol: a symbolic tangent avoids AD of the force
        # graph inside the generated Newton iteration (see build_step_functions)
        tangent = getattr(system, "tangent_function", None)
        fns = build_step_functions(
            system.force_function(),
            system.mass_matrix(),
            0,
            q0=q,
            v0=v,
            rho_inf=self.rho_inf,
            newton_iterations=self.newton_iterations,
            tangent_fn=(
                None
                if not callable(tangent)
                else tangent()
                if self.element_tangent == "auto"
                else tangent(self.element_tangent)
            ),
            jacobian_updates=self.jacobian_updates,
        )
        single, multi = fns.step, None
        if self.compile:
            from pathlib import Path

            from ancf_core.compile import compile_function

            cache = None if self.cache_dir is None else Path(self.cache_dir)
            single = compile_function(single, cache_dir=cache)
        if self.steps_per_call > 1:
            # the N-step Function (CasADi's evaluator) calls the compiled one-step
            # Function: one C library to build, not two, each holding the element
            # kernels (measured: 547 s for both on the 16-element rotating strip)
            multi = build_multistep_function(
                replace(fns, step=single), self.steps_per_call
            )
        mass = MassSolver(system.mass_matrix())
        f0 = system.force(q, v, t0)
        a = mass.solve(f0)
        state = GeneratedStepState(
            system=system,
            t=float(t0),
            q=q,
            v=v,
            a=a,
            h=float(dt),
            adaptive=False,
            x=np.concatenate([q, v, a, a]),
            p=np.asarray(system.parameter_vector(), dtype=float).ravel(),
            functions=fns,
            single=single,
            multi=multi,
            force_scale=float(np.max(np.abs(f0))),
            M=mass.M,
        )
        state.counters.rhs_evaluations += 1
        return state

    def step(self, state: IntegratorState, t_stop: float) -> StepStatus:
        """Advance by steps_per_call steps (or one, or a shortened last step)."""
        assert isinstance(state, GeneratedStepState)
        h = state.h
        remaining = t_stop - state.t
        n_full = int(np.floor(remaining / h * (1.0 + 1e-9)))
        empty = ca.DM.zeros(0, 1)
        if state.multi is not None and n_full >= self.steps_per_call:
            x1, _, res, above = state.multi(state.x, empty, state.p, state.t, h)
            n_steps, t1 = self.steps_per_call, state.t + self.steps_per_call * h
            res, above = float(res), float(above)
        else:
            if remaining <= h * (1.0 + 1e-9):
                h = remaining
            x1, _, res, floor = state.single(state.x, empty, state.p, state.t, h)
            n_steps, t1 = 1, state.t + h
            res = float(res)
            above = res if res > float(floor) else 0.0
        if abs(t1 - t_stop) <= 1e-9 * state.h:
            t1 = t_stop
        x1 = np.asarray(x1, dtype=float).ravel()
        n = state.q.size
        M = state.M
        scale = max(state.force_scale, float(np.max(np.abs(M @ x1[2 * n : 3 * n]))))
        tol = self.residual_rtol * scale + self.residual_atol
        # res_norm at or below its round-off floor counts as converged (``above`` = 0)
        if not (np.isfinite(res) and np.all(np.isfinite(x1)) and above <= tol):
            return StepStatus.failed(
                "newton",
                t1,
                f"Newton did not converge at t <= {t1:.10g} s (h = {h:.3g} s, "
                f"{n_steps} steps from t = {state.t:.10g} s): residual {above:.3g} > "
                f"{tol:.3g} and above its round-off floor after "
                f"{self.newton_iterations} iterations",
            )
        state.force_scale = scale
        state.x = x1
        state.q, state.v, state.a = (
            x1[:n].copy(),
            x1[n : 2 * n].copy(),
            x1[2 * n : 3 * n].copy(),
        )
        state.t = t1
        c = state.counters
        c.steps += n_steps
        c.newton_iterations += n_steps * self.newton_iterations
        c.rhs_evaluations += n_steps * (self.newton_iterations + 1)
        updates = self.newton_iterations
        if self.jacobian_updates is not None:
            updates = min(updates, self.jacobian_updates)
        c.jacobian_evaluations += n_steps * updates
        return StepStatus.accepted(t1)
