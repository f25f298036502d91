"""BDF integration with error control through CasADi's SUNDIALS (IDAS, CVODES).

This module owns the translation of a ``MechanicalSystem``'s symbolic force into a
SUNDIALS problem and the chunked calls that keep a long run interruptible:

- IDAS (default): the semi-explicit index-1 DAE with differential x = (q, v) and
  algebraic z = a: q' = v, v' = a, 0 = M a - f(q, v, t, p). No inverse of M is formed;
  IDAS' Newton iteration factorizes the sparse DAE Jacobian (CasADi's csparse).
- CVODES: the ODE x' = (v, M^-1 f) with a dense M^-1 formed once, so only for small n
  (``cvodes_max_dof``).

Both are variable-order BDF (orders 1..``max_order``) with local error control; there is
no fixed-step mode. Results come at the requested output times from the integrator's
output grid (no interpolation here). The module also builds the flow map with its
sensitivities (``build_flow_map``) for shooting. It does not own the loop over steps.

References
----------
.. [SUN] A. C. Hindmarsh et al., SUNDIALS: suite of nonlinear and differential/algebraic
   equation solvers, ACM TOMS 31 (2005) 363-396.
.. [CAS] J. A. E. Andersson et al., CasADi: a software framework for nonlinear
   optimization and optimal control, Math. Prog. Comp. 11 (2019) 1-36;
   ``casadi.integrator(name, plugin, dae, t0, tout, opts)`` (CasADi >= 3.6).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ancf_core.solvers.integrators.base import (
    AbstractIntegrator,
    IntegratorState,
    MassSolver,
    StepStatus,
)
from ancf_core.solvers.protocol import MechanicalSystem

__all__ = ["Sundials", "SundialsState", "build_flow_map"]

# Relative grids are cached by their values rounded to this many significant digits, so
# a uniform output grid builds one integrator for the whole run.
_GRID_DIGITS = 12


@dataclass
class SundialsState(IntegratorState):
    """State of a SUNDIALS run: output grid, buffered chunk results, built
    integrators."""

    grid: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    grid_index: int = 0
    buffer: list[tuple[float, NDArray[np.float64], NDArray[np.float64]]] = field(
        default_factory=list
    )
    cache: dict[tuple[float, ...], ca.Function] = field(default_factory=dict)
    p: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    mass: MassSolver | None = None


@dataclass(frozen=True)
class Sundials(AbstractIntegrator):
    """Variable-order BDF with error control: SUNDIALS IDAS or CVODES through CasADi.

    Parameters
    ----------
    method : {'idas', 'cvodes'} -- the DAE form (any n) or the ODE form (small n)
    atol : float | None -- absolute tolerance on (q, v) [m, m/s, ...]; None: equal to
        rtol (coordinates of order one)
    max_order : int -- highest BDF order, 1..5
    max_num_steps : int -- SUNDIALS internal steps allowed per output interval chunk
    chunk_size : int -- output times integrated per CasADi call; a smaller chunk reacts
        faster to Ctrl-C, a larger one restarts SUNDIALS less often
    default_outputs : int -- number of uniform output intervals when neither
        ``output_times`` nor ``dt`` is given
    cvodes_max_dof : int -- largest n for which CVODES' dense M^-1 is formed
    suppress_algebraic : bool -- IDAS: leave a out of the error test (error control on
        q and v only). Measured on the 8-element cantilever (EA = 1e4 N, rtol 1e-6):
        4651 instead of 16510 steps for the same tip position to 2e-6 m, because the
        accelerations carry the high axial frequencies at large amplitude
    linear_solver : str -- CasADi linear solver plugin for the Newton systems
        ('csparse': sparse LU; 'qr': CasADi's default sparse QR)

    Notes
    -----
    ``order`` is ``max_order``: BDF adapts its order, so the error is controlled through
    rtol rather than a step size, and the verified property is tolerance
    proportionality.
    Work counters come from ``Function.stats()`` (nsteps, nfevals, nniters, netfails,
    nncfails, nlinsetups).
    """

    name: ClassVar[str] = "sundials"
    supports_fixed_step: ClassVar[bool] = False

    method: Literal["idas", "cvodes"] = "idas"
    atol: float | None = None
    max_order: int = 5
    max_num_steps: int = 100_000
    chunk_size: int = 50
    default_outputs: int = 100
    cvodes_max_dof: int = 200
    suppress_algebraic: bool = True
    linear_solver: str = "csparse"

    def __post_init__(self) -> None:
        if self.method not in ("idas", "cvodes"):
            raise ValueError(f"method={self.method!r} must be 'idas' or 'cvodes'")
        if self.atol is not None and not (np.isfinite(self.atol) and self.atol > 0):
            raise ValueError(f"atol={self.atol!r} must be positive and finite, or None")
        if not (isinstance(self.max_order, int) and 1 <= self.max_order <= 5):
            raise ValueError(f"max_order={self.max_order!r} must be an int in 1..5")
        for name in (
            "max_num_steps",
            "chunk_size",
            "default_outputs",
            "cvodes_max_dof",
        ):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ValueError(f"{name}={value!r} must be an int >= 1")
        if self.linear_solver not in ("csparse", "qr", "ma27", "lapacklu", "lapackqr"):
            raise ValueError(
                f"linear_solver={self.linear_solver!r} must be a CasADi linsol plugin "
                "('csparse', 'qr', 'lapacklu', 'lapackqr', 'ma27')"
            )

    @property
    def order(self) -> int:
        return self.max_order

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
    ) -> SundialsState:
        """Return the initial state; the output grid is fixed here."""
        self._check_step_request(dt, rtol, t0, t_end)
        assert rtol is not None
        n = system.n_dof
        if self.method == "cvodes" and n > self.cvodes_max_dof:
            raise ValueError(
                f"method='cvodes' forms a dense M^-1, n_dof={n} exceeds "
                f"cvodes_max_dof={self.cvodes_max_dof}; use method='idas'"
            )
        if output_times is not None:
            grid = np.asarray(output_times, dtype=float)
            grid = grid[grid > t0]
        elif dt is not None:
            count = int(np.ceil((t_end - t0) / dt * (1 - 1e-12)))
            grid = np.minimum(t0 + dt * np.arange(1, count + 1), t_end)
        else:
            grid = np.linspace(t0, t_end, self.default_outputs + 1)[1:]
        if grid.size == 0 or abs(grid[-1] - t_end) > 1e-12 * max(1.0, abs(t_end)):
            grid = np.append(grid, t_end)
        mass = MassSolver(system.mass_matrix())
        q = np.array(q0, dtype=float)
        v = np.array(v0, dtype=float)
        a = mass.solve(system.force(q, v, t0))
        state = SundialsState(
            system=system,
            t=float(t0),
            q=q,
            v=v,
            a=a,
            h=float("nan"),
            adaptive=True,
            rtol=float(rtol),
            atol=float(rtol if self.atol is None else self.atol),
            grid=grid,
            p=np.asarray(system.parameter_vector(), dtype=float).ravel(),
            mass=mass,
        )
        state.counters.rhs_evaluations += 1
        return state

    def step(self, state: IntegratorState, t_stop: float) -> StepStatus:
        """Return the next output point (<= ``t_stop``); integrate a chunk if needed."""
        assert isinstance(state, SundialsState)
        if state.buffer and state.buffer[0][0] > t_stop * (1 + 1e-12) + 1e-300:
            # the caller asks for a time off the grid: drop the look-ahead
            state.buffer.clear()
            state.grid_index = int(np.searchsorted(state.grid, state.t, side="right"))
        if not state.buffer:
            status = self._integrate_chunk(state, t_stop)
            if status is not None:
                return status
        t1, x1, z1 = state.buffer.pop(0)
        n = state.q.size
        state.q, state.v, state.a = x1[:n].copy(), x1[n:].copy(), z1.copy()
        state.t = t1
        return StepStatus.accepted(t1)

    def _integrate_chunk(
        self, state: SundialsState, t_stop: float
    ) -> StepStatus | None:
        start = state.grid_index
        stop = min(start + self.chunk_size, state.grid.size)
        times = state.grid[start:stop]
        times = times[times <= t_stop * (1 + 1e-12)]
        if times.size == 0:
            times = np.array([t_stop])
        x0 = np.concatenate([state.q, state.v])
        try:
            xs, zs = self._call(state, state.t, times, x0, state.a)
        except RuntimeError as exc:
            if times.size == 1:
                return StepStatus.failed(
                    "solver",
                    state.t,
                    f"SUNDIALS {self.method} failed between t = {state.t:.10g} s and "
                    f"t = {times[0]:.10g} s: {_last_line(exc)}",
                )
            # integrate interval by interval to keep every output before the failure
            t_prev, x_prev, z_prev = state.t, x0, state.a
            for t_next in times:
                try:
                    x_i, z_i = self._call(
                        state, t_prev, np.array([t_next]), x_prev, z_prev
                    )
                except RuntimeError as exc_i:
                    if state.buffer:
                        break  # report the failure when the buffer is drained
                    return StepStatus.failed(
                        "solver",
                        t_prev,
                        f"SUNDIALS {self.method} failed between "
                        f"t = {t_prev:.10g} s and "
                        f"t = {t_next:.10g} s: {_last_line(exc_i)}",
                    )
                state.buffer.append((float(t_next), x_i[:, 0], z_i[:, 0]))
                t_prev, x_prev, z_prev = float(t_next), x_i[:, 0], z_i[:, 0]
                state.grid_index += 1
            return None
        for j, t_j in enumerate(times):
            state.buffer.append((float(t_j), xs[:, j], zs[:, j]))
        state.grid_index = int(np.searchsorted(state.grid, times[-1], side="right"))
        return None

    def _call(
        self,
        state: SundialsState,
        t0: float,
        times: NDArray[np.float64],
        x0: NDArray[np.float64],
        a0: NDArray[np.float64],
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        rel = times - t0
        key = tuple(float(f"{r:.{_GRID_DIGITS}g}") for r in rel)
        fn = state.cache.get(key)
        if fn is None:
            fn = self._build(state.system, state.mass, rel, state.rtol, state.atol)
            state.cache[key] = fn
        p_aug = np.append(state.p, t0)
        n = state.q.size
        if self.method == "idas":
            out = fn(x0=x0, z0=a0, p=p_aug)
            xs = np.array(out["xf"]).reshape(2 * n, -1)
            zs = np.array(out["zf"]).reshape(n, -1)
        else:
            out = fn(x0=x0, p=p_aug)
            xs = np.array(out["xf"]).reshape(2 * n, -1)
            assert state.mass is not None
            zs = np.column_stack(
                [
                    state.mass.solve(state.system.force(xs[:n, j], xs[n:, j], t))
                    for j, t in enumerate(times)
                ]
            )
            state.counters.rhs_evaluations += len(times)
        self._add_stats(state, fn.stats())
        return xs, zs

    def _build(
        self,
        system: MechanicalSystem,
        mass: MassSolver | None,
        rel: NDArray[np.float64],
        rtol: float,
        atol: float,
    ) -> ca.Function:
        assert mass is not None
        opts: dict[str, Any] = {
            "reltol": rtol,
            "abstol": atol,
            "max_num_steps": self.max_num_steps,
            "max_order": self.max_order,
            "linear_solver": self.linear_solver,
        }
        if self.method == "idas" and self.suppress_algebraic:
            opts["suppress_algebraic"] = True
        dae, _ = _dae(system, mass, self.method)
        return ca.integrator(
            "bdf", self.method, dae, 0.0, [float(r) for r in rel], opts
        )

    @staticmethod
    def _add_stats(state: SundialsState, stats: dict[str, Any]) -> None:
        c = state.counters
        c.steps += int(stats.get("nsteps", 0))
        c.rejected_steps += int(stats.get("netfails", 0)) + int(
            stats.get("nncfails", 0)
        )
        c.newton_iterations += int(stats.get("nniters", 0))
        c.rhs_evaluations += int(stats.get("nfevals", 0))
        c.jacobian_evaluations += int(stats.get("n_call_jacF", 0))
        c.factorizations += int(stats.get("nlinsetups", 0))


def _dae(
    system: MechanicalSystem, mass: MassSolver, method: str
) -> tuple[dict[str, ca.MX], int]:
    """Return the CasADi DAE with p_aug = (p, t_offset) and time tau = t - t_offset."""
    n = system.n_dof
    force_fn = system.force_function()
    n_p = int(force_fn.size1_in(3))
    q = ca.MX.sym("q", n)
    v = ca.MX.sym("v", n)
    tau = ca.MX.sym("tau")
    p = ca.MX.sym("p", n_p)
    t_off = ca.MX.sym("t_offset")
    f = force_fn(q, v, t_off + tau, p)
    x = ca.vertcat(q, v)
    if method == "idas":
        a = ca.MX.sym("a", n)
        M = ca.DM(mass.M)
        dae = {
            "x": x,
            "z": a,
            "p": ca.vertcat(p, t_off),
            "t": tau,
            "ode": ca.vertcat(v, a),
            "alg": ca.mtimes(M, a) - f,
        }
    else:
        M_inv = ca.DM(np.linalg.inv(mass.M.toarray()))
        dae = {
            "x": x,
            "p": ca.vertcat(p, t_off),
            "t": tau,
            "ode": ca.vertcat(v, ca.mtimes(M_inv, f)),
        }
    return dae, n_p


def build_flow_map(
    system: MechanicalSystem,
    duration: float,
    *,
    rtol: float = 1e-10,
    atol: float | None = None,
    method: Literal["idas", "cvodes"] = "cvodes",
    max_num_steps: int = 100_000,
) -> ca.Function:
    """Return the flow map 'flow': [x0 (2n), p (n_p), t0 (1)] -> [xT (2n)], x = (q, v).

    The Function is differentiable (SUNDIALS forward/adjoint sensitivities through
    CasADi), so ``flow.jacobian()`` gives the monodromy matrix for shooting.

    Parameters
    ----------
    system : MechanicalSystem
    duration : float -- T, integration time [s]
    rtol, atol : float -- tolerances (atol None: equal to rtol)
    method : {'cvodes', 'idas'} -- cvodes forms a dense M^-1 (small n only)

    Raises
    ------
    ValueError
        If duration or the tolerances are not positive.
    """
    if not (np.isfinite(duration) and duration > 0):
        raise ValueError(f"duration={duration!r} must be positive and finite [s]")
    if not (np.isfinite(rtol) and 0 < rtol < 1):
        raise ValueError(f"rtol={rtol!r} must lie in (0, 1)")
    if method not in ("idas", "cvodes"):
        raise ValueError(f"method={method!r} must be 'idas' or 'cvodes'")
    mass = MassSolver(system.mass_matrix())
    dae, n_p = _dae(system, mass, method)
    opts = {
        "reltol": rtol,
        "abstol": rtol if atol is None else atol,
        "max_num_steps": max_num_steps,
    }
    integ = ca.integrator("flow_bdf", method, dae, 0.0, [float(duration)], opts)
    n = system.n_dof
    x0 = ca.MX.sym("x0", 2 * n)
    p = ca.MX.sym("p", n_p)
    t0 = ca.MX.sym("t0")
    args: dict[str, ca.MX] = {"x0": x0, "p": ca.vertcat(p, t0)}
    if method == "idas":
        # consistent algebraic guess z0 = M^-1 f(q0, v0, t0); IDAS refines it
        force_fn = system.force_function()
        args["z0"] = ca.solve(ca.DM(mass.M.toarray()), force_fn(x0[:n], x0[n:], t0, p))
    xT = integ(**args)["xf"]
    return ca.Function("flow", [x0, p, t0], [xT], ["x0", "p", "t0"], ["xT"])


def _last_line(exc: BaseException) -> str:
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    return lines[-1] if lines else type(exc).__name__
