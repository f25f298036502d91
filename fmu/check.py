"""Check an FMU: fmpy validation, own checks, a driven simulation, a comparison.

This module owns `check_fmu`, the function behind ``ancf fmu check``: the problems
fmpy's
validator finds, what this project additionally requires of its FMUs (a linux binary,
listed sources present, state handling declared), a simulation with fmpy under a driving
input and, given a reference, the largest relative difference of the outputs. It does
not
build FMUs.
"""

from __future__ import annotations

import math
import os
import zipfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr
from numpy.typing import NDArray

from fmu.step_model import StepModel

__all__ = [
    "check_fmu",
    "default_input",
    "simulate_fmu_driven",
    "max_relative_difference",
]

Reference = (
    StepModel
    | xr.Dataset
    | Callable[[NDArray[np.float64], NDArray[np.float64]], Mapping[str, Any]]
)


def default_input(
    times: NDArray[np.float64],
    starts: list[float],
    mins: list[float | None],
    maxs: list[float | None],
) -> NDArray[np.float64]:
    """Return the default driving input: a sine about each start value, in range.

    u_i(t) = start_i + A_i sin(2 pi t / T), A_i = 0.1 max(|start_i|, 1), T = half the
    run,
    clipped to [min_i, max_i].

    Returns
    -------
    (n, nu) ndarray
    """
    t = np.asarray(times, dtype=float)
    period = max(0.5 * (t[-1] - t[0]), 1e-300) if t.size > 1 else 1.0
    cols = []
    for s, lo, hi in zip(starts, mins, maxs, strict=True):
        col = s + 0.1 * max(abs(s), 1.0) * np.sin(2.0 * np.pi * (t - t[0]) / period)
        cols.append(
            np.clip(col, -np.inf if lo is None else lo, np.inf if hi is None else hi)
        )
    return np.stack(cols, axis=1) if cols else np.zeros((t.size, 0))


def _default_input_of(
    ins: list[Any], times: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Return `default_input` for fmpy's input variables (their start, min, max)."""
    return default_input(
        times,
        [float(v.start) for v in ins],
        [None if v.min is None else float(v.min) for v in ins],
        [None if v.max is None else float(v.max) for v in ins],
    )


def simulate_fmu_driven(
    path: str | os.PathLike[str],
    times: NDArray[np.float64],
    inputs: NDArray[np.float64] | None = None,
    *,
    parameters: Mapping[str, float] | None = None,
) -> tuple[np.ndarray, Any]:
    """Simulate an FMU with fmpy on a communication grid with zero-order-held inputs.

    Parameters
    ----------
    path : path
        The ``.fmu``.
    times : (n,) ndarray
        Communication grid [s]: start + k h (fmpy's own grid for output_interval h).
    inputs : (n, nu) ndarray, optional
        Row k is applied at times[k]; default `default_input`.
    parameters : mapping, optional
        Start values to set by name.

    Returns
    -------
    (structured ndarray, ModelDescription)
        fmpy's result (field ``time`` and one per output) and the parsed description.
    """
    import fmpy

    md = fmpy.read_model_description(str(path))
    ins = [v for v in md.modelVariables if v.causality == "input"]
    t = np.asarray(times, dtype=float)
    if inputs is None:
        inputs = _default_input_of(ins, t)
    signal = None
    if ins:
        signal = np.zeros(
            t.size, dtype=[("time", float)] + [(v.name, float) for v in ins]
        )
        signal["time"] = t
        for i, v in enumerate(ins):
            signal[v.name] = inputs[:, i]
    h = float(t[1] - t[0]) if t.size > 1 else 1.0
    result = fmpy.simulate_fmu(
        str(path),
        start_time=float(t[0]),
        stop_time=float(t[-1]),
        output_interval=h,
        input=signal,
        start_values=dict(parameters or {}),
        validate=False,
    )
    return result, md


def max_relative_difference(
    result: Mapping[str, NDArray[np.float64]] | np.ndarray,
    reference: Mapping[str, Any],
    names: list[str],
) -> float:
    """Return max over outputs of max_t |y - y_ref| / max_t |y_ref|.

    Each output is scaled by its own largest magnitude (a pointwise relative difference
    explodes at zero crossings); an output whose reference is identically zero is
    compared
    absolutely.
    """
    worst = 0.0
    for name in names:
        y = np.asarray(result[name], dtype=float)
        y_ref = np.asarray(reference[name], dtype=float)
        if y.shape != y_ref.shape:
            return math.inf
        scale = float(np.max(np.abs(y_ref))) if y_ref.size else 0.0
        diff = float(np.max(np.abs(y - y_ref))) if y.size else 0.0
        if not math.isfinite(diff):
            return math.inf
        worst = max(worst, diff / scale if scale > 0 else diff)
    return worst


def _structural_problems(path: Path) -> list[str]:
    import fmpy

    from fmu.package import binary_path

    problems = []
    md = fmpy.read_model_description(str(path))
    if md.fmiVersion not in ("2.0", "3.0"):
        return [f"fmiVersion is {md.fmiVersion}, expected 2.0 or 3.0"]
    version = int(md.fmiVersion[0])
    cs = md.coSimulation
    if cs is None:
        return problems + ["the FMU has no CoSimulation interface"]
    # fmpy reads FMI 3.0's canGetAndSetFMUState into the FMI 2.0 attribute names
    for flag in (
        "canGetAndSetFMUstate",
        "canSerializeFMUstate",
        "canHandleVariableCommunicationStepSize",
    ):
        if not getattr(cs, flag):
            problems.append(f"CoSimulation does not declare {flag}=true")
    with zipfile.ZipFile(path) as zf:
        names = set(zf.namelist())
    binary = binary_path(cs.modelIdentifier, version)
    if binary not in names:
        problems.append(f"the FMU has no {binary}")
    if version == 3 and "sources/buildDescription.xml" not in names:
        problems.append("the FMI 3.0 FMU has no sources/buildDescription.xml")
    sources = [
        f
        for bc in md.buildConfigurations
        if bc.modelIdentifier == cs.modelIdentifier
        for fs in bc.sourceFileSets
        for f in fs.sourceFiles
    ]
    if not sources:
        problems.append("CoSimulation lists no SourceFiles")
    for s in sources:
        if f"sources/{s}" not in names:
            problems.append(f"SourceFiles lists {s}, which is not in sources/")
    return problems


def check_fmu(
    path: str | os.PathLike[str],
    reference: Reference | None = None,
    *,
    stop_time: float | None = None,
    step: float | None = None,
    inputs: NDArray[np.float64] | None = None,
    parameters: Mapping[str, float] | None = None,
) -> dict[str, Any]:
    """Validate an FMU, simulate it under a driving input and compare with a reference.

    Parameters
    ----------
    path : path
        The ``.fmu``.
    reference : StepModel, xarray.Dataset or callable, optional
        What the outputs must match: a StepModel (run in process with
        `fmu.reference.simulate_in_process` on the same grid and input), a Dataset with
        a
        ``time`` coordinate equal to the grid and one variable per output, or a callable
        ``(times, inputs) -> mapping of output name to (n,) array``.
    stop_time, step : float, optional
        Grid [s]: 0, step, ..., stop_time. Defaults: the DefaultExperiment.
    inputs : (n, nu) ndarray, optional
        Input rows on the grid (default `default_input`).
    parameters : mapping, optional
        Parameter start values by name, for the FMU and a StepModel reference alike.

    Returns
    -------
    dict
        ``problems`` (list of str, empty if all is well), ``max_relative_difference``
        (float, None without reference), ``stop_time``, ``step``, ``n_steps``,
        ``outputs`` (names), ``final_time`` (where the simulation ended),
        ``fmi_version`` ('2.0' or '3.0', None if unreadable), ``verdict`` ('ok' or
        'failed').

    Raises
    ------
    ValueError
        If path is not an existing file, or stop_time / step are not > 0.
    """
    import fmpy.validation

    fmu_path = Path(path)
    if not fmu_path.is_file():
        raise ValueError(f"FMU {str(path)!r} does not exist")
    for label, value in (("stop_time", stop_time), ("step", step)):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise ValueError(f"{label}={value!r} must be finite and > 0")
    problems = list(fmpy.validation.validate_fmu(str(fmu_path)))
    report: dict[str, Any] = {
        "problems": problems,
        "max_relative_difference": None,
        "fmi_version": None,
    }
    try:
        problems += _structural_problems(fmu_path)
    except Exception as exc:  # a broken archive is a finding, not a crash
        problems.append(f"cannot read the FMU: {exc}")
        report["verdict"] = "failed"
        return report
    import fmpy

    md = fmpy.read_model_description(str(fmu_path))
    report["fmi_version"] = md.fmiVersion
    times, h, n_steps = _grid(md, stop_time, step)
    out_names = [v.name for v in md.modelVariables if v.causality == "output"]
    ins = [v for v in md.modelVariables if v.causality == "input"]
    if inputs is None:
        inputs = _default_input_of(ins, times)
    report.update(
        stop_time=float(times[-1]), step=h, n_steps=n_steps, outputs=out_names
    )
    try:
        result, _ = simulate_fmu_driven(fmu_path, times, inputs, parameters=parameters)
    except Exception as exc:
        problems.append(f"fmpy simulation failed: {exc}")
        report["verdict"] = "failed"
        return report
    report["final_time"] = float(result["time"][-1])
    problems += _simulation_problems(result, times, out_names)
    if reference is not None and not problems:
        ref = _reference_outputs(reference, times, inputs, parameters)
        missing = [n for n in out_names if n not in ref]
        if missing:
            problems.append(f"the reference lacks outputs {missing}")
        elif len(result) != len(times):
            problems.append(f"fmpy returned {len(result)} rows, expected {len(times)}")
        else:
            report["max_relative_difference"] = max_relative_difference(
                result, ref, out_names
            )
    report["verdict"] = "ok" if not problems else "failed"
    return report


def _grid(
    md: Any, stop_time: float | None, step: float | None
) -> tuple[NDArray[np.float64], float, int]:
    """Return the grid 0, h, ..., the step h and the number of steps.

    stop_time and step default to the DefaultExperiment (1 s and stop / 100 without).
    """
    exp = md.defaultExperiment
    t_end = stop_time or (float(exp.stopTime) if exp and exp.stopTime else 1.0)
    h = step or (float(exp.stepSize) if exp and exp.stepSize else t_end / 100)
    n_steps = max(1, int(round(t_end / h)))
    return np.arange(n_steps + 1) * h, h, n_steps


def _simulation_problems(
    result: np.ndarray, times: NDArray[np.float64], out_names: list[str]
) -> list[str]:
    """Return what is wrong with a finished simulation (early stop, non-finite)."""
    problems = []
    final_time = float(result["time"][-1])
    if not math.isclose(final_time, times[-1], rel_tol=1e-9, abs_tol=1e-12):
        problems.append(
            f"the simulation stopped at t = {final_time} before {times[-1]}"
        )
    for name in out_names:
        if not np.all(np.isfinite(result[name])):
            problems.append(f"output {name} is not finite")
    return problems


def _reference_outputs(
    reference: Reference,
    times: NDArray[np.float64],
    inputs: NDArray[np.float64],
    parameters: Mapping[str, float] | None,
) -> Mapping[str, Any]:
    """Return the reference's outputs on the grid under the same input."""
    if isinstance(reference, StepModel):
        from fmu.reference import simulate_in_process

        return simulate_in_process(reference, times, inputs, parameters=parameters)
    if isinstance(reference, xr.Dataset):
        return reference
    if callable(reference):
        return reference(times, inputs)
    raise ValueError(
        "reference must be a StepModel, Dataset or callable, "
        f"got {type(reference).__name__}"
    )
