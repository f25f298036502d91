"""The ``ancf identify`` subcommand: modal identification of a measured free-decay
record.

This module owns the subcommand's arguments, its result (a dict for JSON, an xarray
Dataset for ``-o``) and its error reporting. The estimator lives in
``ancf_core.identification``; the model frequency for the Young's modulus fit comes from
``ancf_core.scene_analysis.first_frequency``, looked up only when ``--scene`` is given.
The main parser (``ancf_core.cli.dispatch``) calls :func:`add_identify_parser` and
dispatches to ``args.func(args)``, which returns the exit code.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from ancf_core import __version__
from ancf_core.atomic import check_output_path
from ancf_core.cli.common import emit_json
from ancf_core.cli.types import positive_float, positive_int
from ancf_core.identification import (
    IdentificationOptions,
    ModalFit,
    identify_modes,
    match_youngs_modulus,
    rayleigh_from_fit,
    rayleigh_std_from_fit,
    read_decay_record,
)
from ancf_core.results import NETCDF_SUFFIXES, write_netcdf

__all__ = [
    "add_identify_parser",
    "identify_cli",
    "identify_record",
    "modal_fit_dataset",
]

# the former module path: ``ancf -v identify`` names the logger in its lines
logger = logging.getLogger("ancf_core.identify_cli")

EXIT_USAGE = 2
"""Exit code of a refused input (bad record, too short or coarse, unknown scene)."""

NOMINAL_E = 2.06e11
"""Nominal Young's modulus of spring steel [Pa], the default start of the scene fit."""


def add_identify_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``identify`` subcommand to an argparse subparsers object.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction -- from ``parser.add_subparsers()``

    Returns
    -------
    argparse.ArgumentParser -- the subcommand parser; ``args.func(args)`` returns the
    exit code

    Examples
    --------
    >>> parser = argparse.ArgumentParser(prog="ancf")
    >>> _ = add_identify_parser(parser.add_subparsers())
    >>> args = parser.parse_args(["identify", "rec.csv", "--modes", "2", "--json"])
    >>> args.func is identify_cli, args.modes, args.json
    (True, 2, True)
    """
    p = subparsers.add_parser(
        "identify",
        help="modal frequencies [Hz], damping ratios, Rayleigh alpha [1/s], beta [s]",
        description=(
            "Identify the lowest modes of a free-decay record (matrix pencil, refined "
            "by nonlinear least squares with offset and drift), the Rayleigh "
            "coefficients of the two lowest (paper eq. 4) and, with --scene, the "
            "Young's modulus [Pa] that makes the scene's first frequency match."
        ),
    )
    p.add_argument(
        "measurement",
        help="CSV record: a 'time' column [s] and one or more displacement columns [m]",
    )
    p.add_argument(
        "--modes",
        type=positive_int,
        default=2,
        help="number of lowest modes, >= 2 (default 2)",
    )
    p.add_argument(
        "--column",
        default=None,
        help="displacement column to fit (default: the first one)",
    )
    p.add_argument(
        "--drift-degree",
        type=int,
        default=1,
        help="least degree of the polynomial drift fitted with the modes (default 1)",
    )
    p.add_argument(
        "--scene",
        default=None,
        help="scene whose Young's modulus [Pa] is fitted to the first frequency",
    )
    p.add_argument(
        "--E-start",
        dest="E_start",
        type=positive_float,
        default=NOMINAL_E,
        help=f"Young's modulus [Pa] the scene fit starts from (default {NOMINAL_E:g})",
    )
    p.add_argument(
        "-o", "--output", default=None, help="write the fit as netCDF (dim 'mode')"
    )
    p.add_argument(
        "--json", action="store_true", help="print the result as JSON on stdout"
    )
    p.set_defaults(func=identify_cli)
    return p


def identify_cli(args: argparse.Namespace) -> int:
    """Run ``ancf identify`` from parsed arguments, print the result, return the code.

    Parameters
    ----------
    args : argparse.Namespace -- as produced by the parser of
        :func:`add_identify_parser`

    Returns
    -------
    int -- 0 on success, 2 if the input was refused (the reason is one line on stderr)
    """
    try:
        # before the fit: a bad -o (or -o naming the record itself) loses no work
        output = check_output_path(
            args.output, suffixes=NETCDF_SUFFIXES, inputs=[args.measurement]
        )
        if args.scene is not None:
            from ancf_core.scenes import get_scene

            get_scene(args.scene)  # an unknown name is refused before the fit
        result, fit = identify_record(
            args.measurement,
            n_modes=args.modes,
            column=args.column,
            drift_degree=args.drift_degree,
            scene=args.scene,
            E_start=args.E_start,
        )
        if output is not None:
            try:
                write_netcdf(modal_fit_dataset(fit, result), output)
            except ImportError as exc:  # the netCDF writer's backend (h5py) is missing
                raise OSError(f"cannot write {args.output!r}: {exc}") from None
    except ValueError as exc:
        print(f"ancf identify: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"ancf identify: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_USAGE
    if args.json:
        emit_json(result, indent=2)
    else:
        print(_summary(result))
    return 0


def identify_record(
    path: str | Path,
    *,
    n_modes: int = 2,
    column: str | None = None,
    drift_degree: int = 1,
    scene: str | None = None,
    E_start: float = NOMINAL_E,  # noqa: N803
) -> tuple[dict[str, Any], ModalFit]:
    """Identify a CSV record's modes, Rayleigh coefficients and, given a scene, E.

    Parameters
    ----------
    path : str or Path -- CSV record (see
        :func:`ancf_core.identification.read_decay_record`)
    n_modes : int -- number of lowest modes, >= 2 for Rayleigh coefficients [1]
    column : str or None -- displacement column; None takes the first
    drift_degree : int -- degree of the jointly fitted polynomial drift [1]
    scene : str or None -- scene name for
        ``ancf_core.scene_analysis.first_frequency(scene, E=...)``
    E_start : float -- Young's modulus the scene fit starts from [Pa]

    Returns
    -------
    result : dict -- JSON-ready: ``frequency`` [Hz] and ``damping_ratio`` [1] (lists,
        lowest first), ``alpha`` [s-1], ``beta`` [s], ``E`` [Pa] with a scene, ``*_std``
        standard uncertainties, and details
    fit : ModalFit

    Raises
    ------
    ValueError
        If the record is refused, the column is unknown, n_modes < 2, or the scene is
        not available.
    """
    if isinstance(n_modes, bool) or not isinstance(n_modes, int) or n_modes < 2:
        raise ValueError(
            f"--modes must be an int >= 2 (Rayleigh needs two), got {n_modes!r}"
        )
    # Resolved first so that a missing scene is reported before a long identification.
    frequency_of_E = None if scene is None else _scene_first_frequency(scene)
    time, displacements = read_decay_record(path)
    if column is None:
        column = next(iter(displacements))
        if len(displacements) > 1:
            logger.info("several displacement columns; fitting the first, %r", column)
    elif column not in displacements:
        raise ValueError(
            f"column {column!r} not in record {str(path)!r} (has "
            f"{list(displacements)!r})"
        )
    options = IdentificationOptions(drift_degree=drift_degree)
    fit = identify_modes(time, displacements[column], n_modes=n_modes, options=options)
    alpha, beta = rayleigh_from_fit(fit)
    alpha_std, beta_std = rayleigh_std_from_fit(fit)
    result: dict[str, Any] = {
        "frequency": fit.frequency.tolist(),
        "damping_ratio": fit.damping_ratio.tolist(),
        "alpha": alpha,
        "beta": beta,
        "frequency_std": fit.frequency_std.tolist(),
        "damping_ratio_std": fit.damping_ratio_std.tolist(),
        "alpha_std": alpha_std,
        "beta_std": beta_std,
        "amplitude": fit.amplitude.tolist(),
        "amplitude_std": fit.amplitude_std.tolist(),
        "phase": fit.phase.tolist(),
        "phase_std": fit.phase_std.tolist(),
        "residual_rms": fit.residual_rms,
        "sample_rate": fit.sample_rate,
        "duration": fit.duration,
        "n_samples": fit.n_samples,
        "source": str(path),
        "column": column,
        "method": fit.method,
        "notes": list(fit.notes),
    }
    if frequency_of_E is not None:
        E, f_model = match_youngs_modulus(
            float(fit.frequency[0]), frequency_of_E, E_start
        )
        result["scene"] = scene
        result["E"] = E
        # E is proportional to f1^2 when the model is exact: relative std doubles.
        result["E_std"] = 2.0 * E * float(fit.frequency_std[0] / fit.frequency[0])
        result["model_frequency"] = f_model
    return result, fit


def _scene_first_frequency(scene: str) -> Callable[[float], float]:
    """Return E -> the scene's first natural frequency [Hz]; say why if none."""
    try:
        from ancf_core import scene_analysis
    except ImportError as exc:
        raise ValueError(f"scene {scene!r} not available yet: {exc}") from None
    first_frequency = getattr(scene_analysis, "first_frequency", None)
    if first_frequency is None:
        raise ValueError(
            f"scene {scene!r} not available yet: ancf_core.scene_analysis has no "
            "first_frequency(scene, E=...)"
        )

    def frequency_of_E(E: float) -> float:  # noqa: N802, N803
        try:
            return float(first_frequency(scene, E=E))
        except (KeyError, NotImplementedError) as exc:
            raise ValueError(f"scene {scene!r} not available yet: {exc}") from None

    return frequency_of_E


def modal_fit_dataset(fit: ModalFit, result: dict[str, Any]) -> xr.Dataset:
    """Return the fit as a Dataset on dim ``mode`` with units and long_name everywhere.

    Parameters
    ----------
    fit : ModalFit -- the identified modes
    result : dict -- from :func:`identify_record` (Rayleigh coefficients, E, provenance)

    Returns
    -------
    xr.Dataset
    """
    mode = ("mode",)
    per_mode = {
        "frequency": (fit.frequency, "Hz", "undamped natural frequency"),
        "frequency_std": (fit.frequency_std, "Hz", "standard uncertainty of frequency"),
        "damping_ratio": (fit.damping_ratio, "1", "modal damping ratio"),
        "damping_ratio_std": (
            fit.damping_ratio_std,
            "1",
            "standard uncertainty of damping",
        ),
        "amplitude": (fit.amplitude, "m", "modal amplitude at the first sample"),
        "amplitude_std": (fit.amplitude_std, "m", "standard uncertainty of amplitude"),
        "phase": (fit.phase, "rad", "modal phase at the first sample"),
        "phase_std": (fit.phase_std, "rad", "standard uncertainty of phase"),
    }
    scalars = {
        "alpha": (
            result["alpha"],
            "s-1",
            "Rayleigh mass-proportional coefficient (eq. 4)",
        ),
        "alpha_std": (result["alpha_std"], "s-1", "standard uncertainty of alpha"),
        "beta": (
            result["beta"],
            "s",
            "Rayleigh stiffness-proportional coefficient (eq. 4)",
        ),
        "beta_std": (result["beta_std"], "s", "standard uncertainty of beta"),
        "offset": (float(fit.trend[0]), "m", "record offset at the first sample"),
        "residual_rms": (fit.residual_rms, "m", "root mean square of the fit residual"),
    }
    if "E" in result:
        scalars["E"] = (
            result["E"],
            "Pa",
            "Young's modulus matching the first frequency",
        )
        scalars["E_std"] = (
            result["E_std"],
            "Pa",
            "standard uncertainty of E (model exact)",
        )
    data_vars = {
        name: xr.Variable(mode, np.asarray(v), {"units": u, "long_name": ln})
        for name, (v, u, ln) in per_mode.items()
    }
    data_vars |= {
        name: xr.Variable((), float(v), {"units": u, "long_name": ln})
        for name, (v, u, ln) in scalars.items()
    }
    coords = {
        "mode": xr.Variable(
            mode,
            np.arange(1, fit.n_modes + 1),
            {"units": "1", "long_name": "mode number, lowest frequency first"},
        )
    }
    attrs: dict[str, Any] = {
        "title": "modal identification of a free-decay record",
        "source": str(result["source"]),
        "column": str(result["column"]),
        "method": fit.method,
        "notes": "; ".join(fit.notes),
        "sample_rate": fit.sample_rate,
        "duration": fit.duration,
        "n_samples": fit.n_samples,
        "n_fitted_modes": fit.n_fitted_modes,
        "trend_coefficients": np.asarray(fit.trend),
        "trend_coefficients_units": "m s-j, power j = 0, 1, ... of time since t[0]",
        "package_version": __version__,
        "status": "ok",
    }
    if "scene" in result:
        attrs["scene"] = str(result["scene"])
    return xr.Dataset(data_vars, coords=coords, attrs=attrs)


def _summary(result: dict[str, Any]) -> str:
    lines = []
    for k, (f, fs, z, zs) in enumerate(
        zip(
            result["frequency"],
            result["frequency_std"],
            result["damping_ratio"],
            result["damping_ratio_std"],
            strict=True,
        )
    ):
        lines.append(
            f"mode {k + 1}: f = {f:.6g} +/- {fs:.2g} Hz, zeta = {z:.6g} +/- {zs:.2g}"
        )
    lines.append(f"alpha = {result['alpha']:.6g} +/- {result['alpha_std']:.2g} 1/s")
    lines.append(f"beta = {result['beta']:.6g} +/- {result['beta_std']:.2g} s")
    if "E" in result and math.isfinite(result["E"]):
        lines.append(
            f"E = {result['E']:.6g} +/- {result['E_std']:.2g} Pa ({result['scene']})"
        )
    return "\n".join(lines)
