"""The time-integration driver: ``iter_steps`` yields steps, ``simulate`` collects them.

This module owns the loop over steps of any ``AbstractIntegrator``, the choice of which
steps are recorded, run statistics and the status of a run (their types, in
``trajectory.py``, are re-exported here). It turns a failed step (a
``StepStatus`` value) into an exception (``NewtonDidNotConverge``,
``StepSizeCollapsed``, ...) in ``iter_steps``; ``simulate`` catches it and returns the
trajectory computed so far with ``status`` 'failed' or 'interrupted'. It does not build
xarray Datasets or write files (the scene/CLI layer does, from ``Trajectory.attrs()``).

Ctrl-C: while ``simulate`` runs in the main thread, SIGINT only sets a flag
(``ancf_core.solvers.interrupt.DeferredInterrupt``, re-exported here), checked between
steps (a compiled integrator's call of several steps is one step here).  The run then
stops at the last recorded point with ``status`` 'interrupted'.  A second Ctrl-C raises
KeyboardInterrupt at once, for a step that never returns; it too is caught and the
points recorded so far are returned.  Before the first step, ``simulate`` refuses a run
whose fixed steps or recorded memory exceed ``ancf_core.limits.SizeLimits``.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ancf_core.limits import DEFAULT_LIMITS, SizeLimits
from ancf_core.solvers.errors import IntegratorError, error_from_status
from ancf_core.solvers.integrators.base import AbstractIntegrator, WorkCounters
from ancf_core.solvers.interrupt import DeferredInterrupt
from ancf_core.solvers.protocol import MechanicalSystem, check_system
from ancf_core.solvers.trajectory import RunStats, Status, StepRecord, Trajectory

__all__ = [
    "DeferredInterrupt",
    "RunInterrupted",
    "RunStats",
    "StepLimitExceeded",
    "StepRecord",
    "Trajectory",
    "check_run_size",
    "iter_steps",
    "simulate",
]

logger = logging.getLogger(__name__)


def _output_grid(
    t0: float, t_end: float, output_times: NDArray[np.float64] | None
) -> NDArray[np.float64] | None:
    if output_times is None:
        return None
    grid = np.asarray(output_times, dtype=float).ravel()
    if grid.size == 0 or not np.all(np.isfinite(grid)):
        raise ValueError(
            f"output_times={output_times!r} must be a non-empty finite array"
        )
    if np.any(np.diff(grid) <= 0):
        raise ValueError("output_times must be strictly increasing")
    if grid[0] < t0 or grid[-1] > t_end * (1 + 1e-12) + 1e-300:
        raise ValueError(
            f"output_times span [{grid[0]!r}, {grid[-1]!r}] lies outside "
            f"[t0={t0!r}, t_end={t_end!r}]"
        )
    return grid


class RunInterrupted(Exception):
    """Raised by ``iter_steps`` between steps when its ``stop_requested()`` is True."""


class StepLimitExceeded(IntegratorError):
    """A run took more steps than its limit (error-controlled steps shrinking away)."""


def check_run_size(
    n_dof: int,
    t_end: float,
    *,
    t0: float = 0.0,
    dt: float | None = None,
    rtol: float | None = None,
    n_records: int | None = None,
    limits: SizeLimits = DEFAULT_LIMITS,
) -> None:
    """Refuse a run whose fixed steps or recorded memory exceed ``limits``.

    Parameters
    ----------
    n_dof : int -- coordinates of the system [1]
    t_end, t0 : float -- final and initial time [s]
    dt : float | None -- step [s]; fixed without ``rtol``
    rtol : float | None -- relative tolerance (steps then unknown up front)
    n_records : int | None -- recorded points (None: one per fixed step)
    limits : SizeLimits

    Raises
    ------
    ValueError -- naming the estimate, the limit and how to lift it

    Examples
    --------
    >>> check_run_size(10, 1.0, dt=1e-3)
    >>> check_run_size(10, 1.0, dt=1e-12)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: t_end - t0 = 1 s at dt = 1e-12 s is 1e+12 steps, ... max_steps=1e+07;...
    """
    span = float(t_end) - float(t0)
    steps = None
    if dt is not None and not dt > 4 * np.finfo(float).eps * max(abs(t0), abs(t_end)):
        # not a size question: time would not advance (t + dt == t in floating point)
        raise ValueError(
            f"dt = {dt:.3g} s is below the floating-point resolution of time at "
            f"t = {max(abs(t0), abs(t_end)):.6g} s: time would not advance"
        )
    if dt is not None and rtol is None:
        steps = math.ceil(span / dt) if dt > 0 else math.inf
        limits.check(
            "max_steps",
            steps,
            f"t_end - t0 = {span:.6g} s at dt = {dt:.6g} s is {steps:.3g} steps, which",
        )
    records = n_records
    if records is None and steps is not None:
        records = steps + 1
    if records is not None:
        # q, v, a and about as many nodal position components, 8 bytes each
        nbytes = float(records) * 4 * n_dof * 8
        limits.check(
            "max_memory",
            nbytes,
            f"recording {records:.6g} points of {n_dof} coordinates takes about "
            f"{nbytes / 1e9:.3g} GB, which",
        )


#: Largest number of fixed steps per ``advance_fixed`` call: bounds the latency of a
#: Ctrl-C (checked between calls) and the history buffer (FIXED_CHUNK x 4n doubles).
FIXED_CHUNK = 256


def iter_steps(
    system: MechanicalSystem,
    integrator: AbstractIntegrator,
    t_end: float,
    *,
    t0: float = 0.0,
    initial_state: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
    dt: float | None = None,
    rtol: float | None = None,
    output_times: NDArray[np.float64] | None = None,
    stop_requested: Callable[[], bool] | None = None,
    costs: dict[str, float] | None = None,
    max_steps: int | None = None,
) -> Iterator[StepRecord]:
    """Yield the recorded points of a run, the initial state first.

    Without ``output_times`` every accepted step is yielded; with them, steps are
    shortened to land on each output time and only those points are yielded, and the run
    ends at the last output time. The initial state is always yielded first.

    Parameters
    ----------
    system : MechanicalSystem
    integrator : AbstractIntegrator
    t_end : float -- final time [s]
    t0 : float -- initial time [s]
    initial_state : (q0, v0) | None -- start here instead of ``system.initial_state()``
    dt : float | None -- fixed step [s] (without rtol) or initial/output step [s]
    rtol : float | None -- relative tolerance; turns on error control
    output_times : (m,) ndarray | None -- increasing times in [t0, t_end] [s]
    stop_requested : callable () -> bool | None -- checked before every step; True
        raises ``RunInterrupted`` (the state is then that of the last accepted step)
    max_steps : int | None -- accepted steps allowed; more raise ``StepLimitExceeded``
        (fixed-step runs are refused up front by ``check_run_size`` instead)
    costs : dict | None -- receives ``setup_time``, ``setup_cpu_time`` [s] of the
        integrator's init and, from integrators that compile, ``compile_time`` and
        ``compile_cpu_time`` [s]

    An integrator with ``advance_fixed`` (the compiled engine) takes runs of fixed
    steps in one call of at most ``FIXED_CHUNK`` steps; the records of one call share
    the work counters of its end.

    Raises
    ------
    RunInterrupted
        When ``stop_requested()`` turned True.
    StepLimitExceeded
        After ``max_steps`` accepted steps, before t_end.
    NewtonDidNotConverge, StepSizeCollapsed, SolutionBlewUp, SundialsFailure
        When a step fails, after every point before it has been yielded.
    ValueError, TypeError
        On invalid arguments.
    """
    check_system(system)
    if not isinstance(integrator, AbstractIntegrator):
        raise TypeError(f"integrator={integrator!r} is not an AbstractIntegrator")
    t0 = float(t0)
    t_end = float(t_end)
    if not (np.isfinite(t_end) and t_end > t0):
        raise ValueError(f"t_end={t_end!r} must be finite and greater than t0={t0!r}")
    grid = _output_grid(t0, t_end, output_times)
    q0, v0 = _initial_state(system, initial_state)
    w0, c0 = time.perf_counter(), time.process_time()
    state = integrator.init(
        system, t0, q0, v0, t_end=t_end, dt=dt, rtol=rtol, output_times=grid
    )
    if costs is not None:
        _record_costs(costs, integrator, state, w0, c0)
    run = _Run(integrator, state, t_end, stop_requested, max_steps)
    logger.info(
        "integrating from t = %g to %g s (%s)",
        t0,
        t_end,
        integrator.describe().get("integrator", type(integrator).__name__),
    )
    yield run.record()
    if grid is None:
        yield from run.every_step()
    elif getattr(integrator, "dense_output", False) and getattr(
        state, "adaptive", False
    ):
        yield from run.interpolated_points(grid, t0)
    else:
        yield from run.grid_points(grid, t0)


def _initial_state(
    system: MechanicalSystem,
    initial_state: tuple[NDArray[np.float64], NDArray[np.float64]] | None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return (q0, v0): the given ones or the system's, refusing a wrong shape."""
    q0, v0 = system.initial_state() if initial_state is None else initial_state
    q0 = np.asarray(q0, dtype=float)
    v0 = np.asarray(v0, dtype=float)
    if q0.shape != (system.n_dof,) or v0.shape != (system.n_dof,):
        raise ValueError(
            f"initial_state shapes {q0.shape}, {v0.shape} do not match "
            f"n_dof={system.n_dof}"
        )
    return q0, v0


def _record_costs(
    costs: dict[str, float],
    integrator: AbstractIntegrator,
    state: Any,
    wall0: float,
    cpu0: float,
) -> None:
    """Store the integrator's init time [s] since (wall0, cpu0) and compile costs."""
    costs["setup_time"] = time.perf_counter() - wall0
    costs["setup_cpu_time"] = time.process_time() - cpu0
    describe_costs = getattr(integrator, "describe_costs", None)
    if callable(describe_costs):
        extra = describe_costs(state)
        costs["compile_time"] = float(extra.get("compile_time", 0.0))
        costs["compile_cpu_time"] = float(extra.get("compile_cpu_time", 0.0))


@dataclass
class _Run:
    """One run of ``iter_steps`` after init: its state, the steps and what they yield.

    Every step is preceded by ``check_stop`` (``stop_requested``, ``max_steps``); a
    failed step raises the error of its status after the points before it.
    """

    integrator: AbstractIntegrator
    state: Any
    t_end: float
    stop_requested: Callable[[], bool] | None
    max_steps: int | None
    batched: bool = field(init=False)  # fixed steps in ``advance_fixed`` calls

    def __post_init__(self) -> None:
        # decided once, after init (a later fallback keeps the run's choice)
        state = self.state
        self.batched = (
            callable(getattr(self.integrator, "advance_fixed", None))
            and not getattr(state, "adaptive", True)
            and getattr(state, "fallback", None) is None
        )

    def record(self) -> StepRecord:
        state = self.state
        return StepRecord(
            state.t,
            state.q.copy(),
            state.v.copy(),
            state.a.copy(),
            state.counters.snapshot(),
        )

    def check_stop(self) -> None:
        state, max_steps = self.state, self.max_steps
        if self.stop_requested is not None and self.stop_requested():
            raise RunInterrupted(f"stopped after t = {state.t:.10g} s")
        if max_steps is not None and state.counters.steps >= max_steps:
            raise StepLimitExceeded(
                f"{state.counters.steps} steps by t = {state.t:.10g} s reach the limit "
                f"max_steps={max_steps:.6g} before t_end = {self.t_end:.6g} s (steps "
                "too small for the tolerance?); pass --allow-large to lift the limit",
                t=state.t,
            )

    def step(self, t_stop: float) -> None:
        """Take one step that does not pass t_stop [s]; raise if it fails."""
        self.check_stop()
        status = self.integrator.step(self.state, t_stop)
        if not status.ok:
            raise _error(status)

    def whole_steps(self, t_target: float) -> int:
        # fixed steps that end before t_target (the last one lands by ``step``)
        state = self.state
        return max(0, math.ceil((t_target - state.t) / state.h * (1 - 1e-9)) - 1)

    def batch_records(self, t_target: float) -> Iterator[StepRecord]:
        """Yield the fixed steps before t_target, FIXED_CHUNK per call at most."""
        state = self.state
        n = state.q.size
        while (k := min(self.whole_steps(t_target), FIXED_CHUNK)) > 0:
            self.check_stop()
            times, hist, status = self.integrator.advance_fixed(state, k)
            counters = state.counters.snapshot()
            for ti, xi in zip(times, hist, strict=False):
                yield StepRecord(
                    float(ti),
                    xi[:n].copy(),
                    xi[n : 2 * n].copy(),
                    xi[2 * n : 3 * n].copy(),
                    counters,
                )
            if not status.ok:
                raise _error(status)

    def every_step(self) -> Iterator[StepRecord]:
        """Yield every accepted step up to t_end."""
        if self.batched:
            yield from self.batch_records(self.t_end)
        while self.state.t < self.t_end:
            self.step(self.t_end)
            yield self.record()

    def interpolated_points(
        self, grid: NDArray[np.float64], t0: float
    ) -> Iterator[StepRecord]:
        """Yield the grid's points interpolated within free error-controlled steps.

        An output time does not cut a step short (that would disturb the step-size
        sequence); the points between steps are interpolated (``hermite_output``).
        """
        state = self.state
        prev = (state.t, state.q.copy(), state.v.copy(), state.a.copy())
        for t_out in grid:
            if t_out <= t0:
                continue
            while state.t < t_out:
                prev = (state.t, state.q.copy(), state.v.copy(), state.a.copy())
                self.step(self.t_end)
            if t_out >= state.t:
                yield self.record()
            else:
                q, v, a = hermite_output(
                    *prev, state.t, state.q, state.v, state.a, float(t_out)
                )
                yield StepRecord(float(t_out), q, v, a, state.counters.snapshot())

    def grid_points(self, grid: NDArray[np.float64], t0: float) -> Iterator[StepRecord]:
        """Yield the grid's points, steps shortened to land on each."""
        for t_out in grid:
            if t_out <= t0:
                continue
            if self.batched:
                for _ in self.batch_records(float(t_out)):
                    pass  # steps between output times are not recorded
            while self.state.t < t_out:
                self.step(float(t_out))
            yield self.record()


def _error(status: Any) -> IntegratorError:
    """Return the exception of a failed step's status."""
    assert status.failure is not None
    return error_from_status(status.failure, status.message, status.t)


def hermite_output(
    t0: float,
    q0: NDArray[np.float64],
    v0: NDArray[np.float64],
    a0: NDArray[np.float64],
    t1: float,
    q1: NDArray[np.float64],
    v1: NDArray[np.float64],
    a1: NDArray[np.float64],
    t: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Return (q, v, a) at t in [t0, t1] interpolated within one step.

    q: the cubic Hermite interpolant of (q, v) at both ends; v: that of (v, a); a:
    linear. Each is exact for cubics (local error O(h^4), below the O(h^3) local
    error of a second-order step), so the recorded points keep the method's order.

    Examples
    --------
    >>> import numpy as np
    >>> z = np.zeros(1)
    >>> q, v, a = hermite_output(0.0, z, z, 2 + z, 1.0, 1 + z, 2 + z, 2 + z, 0.5)
    >>> float(q[0]), float(v[0]), float(a[0])
    (0.25, 1.0, 2.0)
    """
    h = t1 - t0
    s = (t - t0) / h
    h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
    h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
    q = h00 * q0 + h * h10 * v0 + h01 * q1 + h * h11 * v1
    v = h00 * v0 + h * h10 * a0 + h01 * v1 + h * h11 * a1
    a = (1 - s) * a0 + s * a1
    return q, v, a


def simulate(
    system: MechanicalSystem,
    integrator: AbstractIntegrator,
    t_end: float,
    *,
    dt: float | None = None,
    rtol: float | None = None,
    output_times: NDArray[np.float64] | None = None,
    t0: float = 0.0,
    initial_state: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
    callback: Callable[[StepRecord], bool | None] | None = None,
    progress: Callable[[float, float], None] | None = None,
    limits: SizeLimits = DEFAULT_LIMITS,
) -> Trajectory:
    """Integrate ``system`` from t0 to t_end and return what was computed.

    A failed step or Ctrl-C does not raise: the trajectory up to the last recorded point
    is returned with ``status`` 'failed' (``message`` names the time and cause) or
    'interrupted'.

    Parameters
    ----------
    system, integrator, t_end, dt, rtol, output_times, t0, initial_state
        As in ``iter_steps``.
    callback : callable | None -- called with every ``StepRecord``; returning True stops
        the run (status 'interrupted', message 'stopped by callback')
    progress : callable | None -- ``progress(t, t_end)`` after every recorded point (the
        CLI wires a tqdm bar here)
    limits : SizeLimits -- refuse, before the first step, more fixed steps or recorded
        memory than these (``check_run_size``)

    Returns
    -------
    Trajectory

    Raises
    ------
    ValueError, TypeError
        On invalid arguments or a run beyond ``limits`` (before any step).

    Examples
    --------
    See ``tests/ancf_core/test_integrators.py`` for toy systems; a scene's model is used
    as ``simulate(model, GeneralizedAlpha(rho_inf=0.8), 1.0, dt=1e-3)``.
    """
    check_system(system)
    if not isinstance(limits, SizeLimits):
        raise TypeError(f"limits={limits!r} is not a SizeLimits")
    # without output times every step is recorded: one per fixed step, unknown
    # up front for adaptive steps (then only the output grid's size is checked)
    n_records = None if output_times is None else int(np.size(output_times)) + 1
    check_run_size(
        system.n_dof,
        float(t_end),
        t0=float(t0),
        dt=dt,
        rtol=rtol,
        n_records=n_records,
        limits=limits,
    )
    records: list[StepRecord] = []
    wall0, cpu0 = time.perf_counter(), time.process_time()
    costs: dict[str, float] = {}
    with DeferredInterrupt() as sigint:
        steps = iter_steps(
            system,
            integrator,
            t_end,
            t0=t0,
            initial_state=initial_state,
            dt=dt,
            rtol=rtol,
            output_times=output_times,
            stop_requested=lambda: sigint.requested,
            max_steps=None if limits.max_steps is None else int(limits.max_steps),
            costs=costs,
        )
        status, message = _collect(
            steps, records, float(t_end), sigint, callback, progress
        )
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    counters = records[-1].counters if records else WorkCounters()

    def stack(name: str) -> NDArray[np.float64]:
        if not records:
            return np.zeros((0, system.n_dof))
        return np.array([getattr(r, name) for r in records])

    return Trajectory(
        t=np.array([r.t for r in records]),
        q=stack("q"),
        v=stack("v"),
        a=stack("a"),
        stats=_run_stats(counters, wall, cpu, costs),
        status=status,
        message=message,
        integrator=integrator.describe(),
    )


def _collect(
    steps: Iterator[StepRecord],
    records: list[StepRecord],
    t_end: float,
    sigint: DeferredInterrupt,
    callback: Callable[[StepRecord], bool | None] | None,
    progress: Callable[[float, float], None] | None,
) -> tuple[Status, str]:
    """Append the run's records to ``records``; return its status and message.

    A failed step, the callback's True, Ctrl-C (the flag or a second one raising
    KeyboardInterrupt) end the collection; the points recorded so far stay.
    """

    def interrupted_message() -> str:
        t_last = records[-1].t if records else float("nan")
        logger.info("simulation interrupted at t = %g s", t_last)
        return f"interrupted by user after t = {t_last:.10g} s"

    try:
        for rec in steps:
            records.append(rec)
            if progress is not None:
                progress(rec.t, t_end)
            if callback is not None and callback(rec):
                return "interrupted", f"stopped by callback at t = {rec.t:.10g} s"
            if sigint.requested:
                return "interrupted", interrupted_message()
    except IntegratorError as exc:
        logger.info("simulation failed: %s", exc)  # the status says so
        return "failed", str(exc)
    except (RunInterrupted, KeyboardInterrupt):
        # KeyboardInterrupt: a second Ctrl-C inside a step that did not return;
        # the recorded points are consistent copies, the state in flight is not.
        return "interrupted", interrupted_message()
    return "completed", ""


def _run_stats(
    counters: WorkCounters, wall: float, cpu: float, costs: dict[str, float]
) -> RunStats:
    """Return the run's statistics: the solve's times [s] are the run's less setup."""
    setup_wall = costs.get("setup_time", 0.0)
    setup_cpu = costs.get("setup_cpu_time", 0.0)
    return RunStats(
        **asdict(counters),
        wall_time=wall - setup_wall,
        cpu_time=cpu - setup_cpu,
        setup_time=setup_wall,
        setup_cpu_time=setup_cpu,
        compile_time=costs.get("compile_time", 0.0),
        compile_cpu_time=costs.get("compile_cpu_time", 0.0),
    )
