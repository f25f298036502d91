"""In-process run of a `StepModel`: the reference its FMU must reproduce.

This module owns the Python twin of the wrapper's doStep algorithm
(fmu/templates/fmu_core.c): the same substep count ceil(H / max_step - 1e-9), the same
substep times, the same acceptance test (finite values, res_norm <=
max(newton_tolerance, res_floor)), the same halving of failed substeps, the same budget
of max_substeps step evaluations per communication step and the same reinit after a
change of the inputs or parameters, evaluated with CasADi's own virtual machine instead
of the generated C. It does not build FMUs.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import xarray as xr
from numpy.typing import ArrayLike, NDArray

from fmu.step_model import StepModel

__all__ = ["simulate_in_process", "substep_count"]


def substep_count(communication_step: float, max_step: float) -> int:
    """Return the number of equal substeps the FMU takes for one communication step.

    Examples
    --------
    >>> substep_count(0.01, 1e-3), substep_count(0.0105, 1e-3)
    (10, 11)
    """
    if not (communication_step > 0 and max_step > 0):
        raise ValueError(
            f"communication_step={communication_step} and max_step={max_step} "
            "must be > 0"
        )
    # -1e-9: a communication step that is a multiple of max_step up to round-off must
    # not
    # get an extra substep (same expression as in the C wrapper).
    return max(1, int(math.ceil(communication_step / max_step - 1e-9)))


def simulate_in_process(
    step_model: StepModel,
    times: ArrayLike,
    inputs: ArrayLike | None = None,
    *,
    parameters: Mapping[str, float] | None = None,
    max_step: float | None = None,
    newton_tolerance: float | None = None,
    max_substep_halvings: int | None = None,
    max_substeps: int | None = None,
    parameter_changes: Mapping[int, Mapping[str, float]] | None = None,
) -> xr.Dataset:
    """Run a step model over a communication grid with zero-order-held inputs.

    Parameters
    ----------
    step_model : StepModel
    times : (n,) array_like
        Communication points [s], strictly increasing, n >= 1.
    inputs : (n, nu) array_like, optional
        Input values; row k is held over [times[k], times[k+1]] (row 0 is also the value
        in
        initialization). Default: the start values.
    parameters : mapping, optional
        Parameter values by name (others at their start values).
    max_step, newton_tolerance, max_substep_halvings, max_substeps : optional
        The FMU's wrapper parameters (defaults from the step model).
    parameter_changes : mapping of int to mapping, optional
        ``{k: {name: value}}``: tunable parameters set before communication step k (as
        an
        importer's fmi2SetReal between doSteps).

    Returns
    -------
    xarray.Dataset
        One variable per output on dim ``time`` (units in attrs); attrs ``status``
        ('ok' or 'discard: ...'), ``last_successful_time`` and ``substeps``. After a
        failure
        the remaining rows are NaN.

    Raises
    ------
    ValueError
        On a bad grid, wrongly shaped inputs or an unknown parameter name.

    Examples
    --------
    >>> from fmu.scenes import oscillator_step_model
    >>> ds = simulate_in_process(oscillator_step_model(), [0.0, 0.01])
    >>> float(ds["position"][0])
    0.1
    """
    if not isinstance(step_model, StepModel):
        raise ValueError(
            f"step_model must be a StepModel, got {type(step_model).__name__}"
        )
    t_grid = _communication_grid(times)
    u_all = _input_rows(step_model, inputs, t_grid.size)
    p = _with_parameters(
        step_model,
        np.asarray(step_model.start_parameters(), dtype=float),
        parameters or {},
        tunable_only=False,
    )
    changes_at = dict(parameter_changes or {})
    h_max, tol, halvings, budget = _wrapper_settings(
        step_model, max_step, newton_tolerance, max_substep_halvings, max_substeps
    )
    stepper = _Substepper(step_model, tol=tol, halvings=halvings, budget=budget)
    y, status, t_reached, substeps = _run_grid(
        stepper, t_grid, u_all, p, changes_at, h_max
    )
    return _output_dataset(
        step_model,
        t_grid,
        y,
        attrs={
            "status": status,
            "last_successful_time": t_reached,
            "substeps": substeps,
            "model": step_model.name,
            "max_step": h_max,
            "newton_tolerance": tol,
        },
    )


def _wrapper_settings(
    step_model: StepModel,
    max_step: float | None,
    newton_tolerance: float | None,
    max_substep_halvings: int | None,
    max_substeps: int | None,
) -> tuple[float, float, int, int]:
    """Return (max_step, newton_tolerance, halvings, budget), None -> the model's."""
    h_max = step_model.max_step if max_step is None else float(max_step)
    tol = (
        step_model.newton_tolerance
        if newton_tolerance is None
        else float(newton_tolerance)
    )
    halvings = (
        step_model.max_substep_halvings
        if max_substep_halvings is None
        else int(max_substep_halvings)
    )
    budget = step_model.max_substeps if max_substeps is None else int(max_substeps)
    return h_max, tol, halvings, budget


def _run_grid(
    stepper: _Substepper,
    t_grid: NDArray[np.float64],
    u_all: NDArray[np.float64],
    p: NDArray[np.float64],
    changes_at: Mapping[int, Mapping[str, float]],
    h_max: float,
) -> tuple[NDArray[np.float64], str, float, int]:
    """Run the communication steps as the wrapper's doStep does.

    Returns the (n, ny) outputs (NaN after a failure), the status, the last time
    reached and the number of accepted substeps.
    """
    step_model, budget, n = stepper.step_model, stepper.budget, t_grid.size
    y = np.full((n, step_model.ny), np.nan)
    x = np.asarray(step_model.init_fn(u_all[0], p, t_grid[0])).ravel()
    last_up = np.concatenate([u_all[0], p])
    y[0] = np.asarray(step_model.output_fn(x, u_all[0], p, t_grid[0])).ravel()
    status, t_reached, substeps = "ok", float(t_grid[0]), 0
    for k in range(n - 1):
        u = u_all[k]
        if k in changes_at:
            p = _with_parameters(step_model, p, changes_at[k], tunable_only=True)
        t0 = float(t_grid[k])
        H = float(t_grid[k + 1]) - t0
        if math.ceil(H / h_max - 1e-9) > budget:  # the C wrapper's up-front refusal
            status = f"discard: {H / h_max:.6g} substeps exceed max_substeps={budget}"
            t_reached = t0
            break
        up = np.concatenate([u, p])
        if not np.array_equal(up, last_up):
            if step_model.reinit_fn is not None:
                x = np.asarray(step_model.reinit_fn(x, u, p, t_grid[k])).ravel()
            last_up = up
        ok, x, y_last, t_reached, ns, message = stepper.communication_step(
            x, u, p, t0, H, substep_count(H, h_max)
        )
        substeps += ns
        if not ok:
            status = "discard: " + message
            break
        y[k + 1] = y_last
        t_reached = float(t_grid[k + 1])
    return y, status, t_reached, substeps


def _communication_grid(times: ArrayLike) -> NDArray[np.float64]:
    """Return the communication points as floats (finite, >= 1, strictly increasing)."""
    t_grid = np.asarray(times, dtype=float)
    if t_grid.ndim != 1 or t_grid.size < 1 or not np.all(np.isfinite(t_grid)):
        raise ValueError(
            "times must be a finite 1-D array with >= 1 entry, "
            f"got shape {t_grid.shape}"
        )
    if np.any(np.diff(t_grid) <= 0):
        raise ValueError("times must be strictly increasing")
    return t_grid


def _input_rows(
    step_model: StepModel, inputs: ArrayLike | None, n: int
) -> NDArray[np.float64]:
    """Return the (n, nu) held input rows (the start values if ``inputs`` is None)."""
    nu = step_model.nu
    if inputs is None:
        return np.tile(np.asarray(step_model.start_inputs(), dtype=float), (n, 1))
    u_all = np.asarray(inputs, dtype=float).reshape(n, nu) if nu else np.zeros((n, 0))
    if not np.all(np.isfinite(u_all)):
        raise ValueError("inputs must be finite")
    return u_all


def _with_parameters(
    step_model: StepModel,
    p_old: NDArray[np.float64],
    changes: Mapping[str, float],
    tunable_only: bool,
) -> NDArray[np.float64]:
    """Return a copy of the parameter vector with ``changes`` (by name) applied."""
    names = [q.name for q in step_model.parameters]
    p_new = p_old.copy()
    for key, value in changes.items():
        if key not in names:
            raise ValueError(f"unknown parameter {key!r} (parameters: {names})")
        if tunable_only and not step_model.parameters[names.index(key)].tunable:
            raise ValueError(
                f"parameter {key!r} is fixed and cannot change during the run"
            )
        p_new[names.index(key)] = float(value)
    return p_new


class _Substepper:
    """The wrapper's substeps of one communication step: acceptance, halving, budget."""

    def __init__(
        self, step_model: StepModel, *, tol: float, halvings: int, budget: int
    ) -> None:
        self.step_model = step_model
        self.tol = tol
        self.halvings = halvings
        self.budget = budget
        self.evaluations = 0  # step evaluations in the current communication step
        self.p = np.zeros(0)  # the parameters of the current communication step

    def communication_step(self, x, u, p, t0: float, H: float, m: int):
        """Take ``m`` equal substeps over [t0, t0 + H].

        Returns (ok, x, y_last, t_reached, n_steps, message).
        """
        self.p = p
        hs = H / m
        self.evaluations = 0
        y_last = None
        t_reached, substeps, message = t0, 0, ""
        for j in range(m):
            ok, x, y_new, t_reached, ns, message = self.advance(
                x, u, t0 + j * hs, hs, 0
            )
            substeps += ns
            if y_new is not None:
                y_last = y_new
            if not ok:
                return False, x, y_last, t_reached, substeps, message
        return True, x, y_last, t_reached, substeps, message

    def try_step(
        self, x0: NDArray[np.float64], u: NDArray[np.float64], t: float, h: float
    ):
        """Return (ok, x_next, y, res_norm) of one step evaluation."""
        xn, yn, res, floor = self.step_model.step_fn(x0, u, self.p, t, h)
        xn, yn, res = np.asarray(xn).ravel(), np.asarray(yn).ravel(), float(res)
        # the C wrapper's test: a residual at its round-off floor counts as converged
        ok = bool(
            np.all(np.isfinite(xn))
            and np.all(np.isfinite(yn))
            and math.isfinite(res)
            and (res <= self.tol or res <= float(floor))
        )
        return ok, xn, yn, res

    def advance(self, x0, u, t, h, depth):
        """Step over [t, t + h], halving on failure.

        Returns (ok, x, y, t_reached, n_steps, message).
        """
        if self.evaluations >= self.budget:
            return (
                False, x0, None, t, 0, f"max_substeps={self.budget} used up at t={t!r}"
            )
        self.evaluations += 1
        ok, xn, yn, res = self.try_step(x0, u, t, h)
        if ok:
            return True, xn, yn, t + h, 1, ""
        if depth >= self.halvings:
            return (
                False,
                x0,
                None,
                t,
                0,
                f"substep at t={t!r} h={h!r} failed (res_norm={res})",
            )
        ok1, x1, y1, t1, n1, m1 = self.advance(x0, u, t, 0.5 * h, depth + 1)
        if not ok1:
            return False, x1, y1, t1, n1, m1
        ok2, x2, y2, t2, n2, m2 = self.advance(x1, u, t + 0.5 * h, 0.5 * h, depth + 1)
        return ok2, x2, (y2 if y2 is not None else y1), t2, n1 + n2, m2


def _output_dataset(
    step_model: StepModel,
    t_grid: NDArray[np.float64],
    y: NDArray[np.float64],
    attrs: dict,
) -> xr.Dataset:
    """Return one variable per output on dim ``time`` with the run's ``attrs``."""
    data = {
        q.name: (
            "time",
            y[:, i],
            {"units": q.unit, "long_name": q.description or q.name},
        )
        for i, q in enumerate(step_model.outputs)
    }
    return xr.Dataset(
        data,
        coords={
            "time": ("time", t_grid, {"units": "s", "long_name": "communication point"})
        },
        attrs=attrs,
    )
