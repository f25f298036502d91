"""Modes at hub speed: ``ancf modes SCENE --spin OMEGA`` (Campbell diagrams).

A rotating scene is written in the frame turning with its hub or shaft
(:mod:`ancf_core.model.rotating_frame`).  At a constant hub speed OMEGA the scene has a
steady relative equilibrium q_e (centrifugal force and gravity against the elastic
forces, a static solve in that frame); small motions about it obey

    M x'' + G x' + K x = 0,   G = 2 OMEGA M J (Coriolis),
    K = K_t(q_e) - OMEGA^2 M P (tangent with the centrifugal prestress, softening),

whose gyroscopic eigenproblem
(:func:`ancf_core.solvers.gyroscopic.solve_gyroscopic_modes`) gives the frequencies in
the co-rotating frame.  Damping is left out (the undamped gyroscopic problem; the
scene's damping models set the decay rates, and shift the frequencies only at second
order in the damping ratios).

Rotating scenes are data (:data:`SPIN_SCENES`): the parameter that sets the hub speed,
the spin-up time set to 0 (constant speed from t = 0) and the parameter values that
select the rotating-frame formulation (the helicoseir's ``model="3d"`` is the inertial
formulation of the same chain: its ``3d_rotating`` twin is used).

This module owns that scene-level analysis and its Dataset; the eigen solve lives in
:mod:`ancf_core.solvers.gyroscopic`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import xarray as xr

from ancf_core.model.rotating_frame import RotatingFrameForces
from ancf_core.results import base_attrs, node_coords, positions_variable
from ancf_core.scene_analysis import build_scene
from ancf_core.scenes import get_scene
from ancf_core.solvers.gyroscopic import solve_gyroscopic_modes, split_velocity_jacobian
from ancf_core.solvers.static import solve_static

#: Scenes written in a rotating frame: the hub-speed parameter, the spin-up parameter
#: and per-parameter substitutions that select the rotating-frame formulation.
SPIN_SCENES: dict[str, dict[str, Any]] = {
    "rotating_strip": {
        "speed": "omega",
        "spin_up": "spin_up_time",
        "frame": {},
        "refuse": {},
    },
    "helicoseir": {
        "speed": "omega",
        "spin_up": "spin_up_time",
        "frame": {"model": {"3d": "3d_rotating"}},
        "refuse": {"drive": ("free", "an undriven chain has no shaft speed")},
    },
}


def spin_modal_analysis(
    scene: str,
    params: Mapping[str, Any] | None,
    spin: float,
    count: int = 6,
    compiled: bool = True,
) -> xr.Dataset:
    """Modes of ``scene`` about its relative equilibrium at hub speed ``spin``.

    Parameters
    ----------
    scene : str -- a rotating scene (``rotating_strip``, ``helicoseir``)
    params : mapping -- scene parameters (SI); the hub speed and spin-up time are set
        here and must not be given
    spin : float -- hub speed OMEGA [rad s-1], finite (sign: sense of rotation)
    count : int -- modes, >= 1

    Returns
    -------
    xarray.Dataset -- ``frequency`` [Hz] and ``omega`` [rad s-1] (|Im s|, co-rotating
    frame), ``growth_rate`` [s-1] (Re s), ``unstable`` [1], ``mode_shape_real`` /
    ``mode_shape_imag`` (mode, node, component) [1], ``position`` of the relative
    equilibrium [m]; attrs
    ``spin`` [rad s-1], ``n_unstable`` (growing modes in the whole spectrum, also
    those beyond ``count``), ``max_growth_rate`` [s-1], ``linearized_about`` =
    "relative_equilibrium".

    Raises
    ------
    ValueError -- a scene without a hub speed, a non-finite spin, the hub-speed
        parameter given in ``params``.
    StaticSolveFailed -- no relative equilibrium found (load stepping collapsed).

    Examples
    --------
    >>> ds = spin_modal_analysis("rotating_strip", {"n_elements": 2, "gravity": 0.0},
    ...                          spin=0.5, count=1)
    >>> ds.frequency.attrs["units"], float(ds.attrs["spin"])
    ('Hz', 0.5)
    """
    values = _spin_values(scene, params, spin)
    sm = build_scene(scene, values, "modes", compiled=compiled)
    model = sm.model
    if not any(isinstance(f, RotatingFrameForces) for f in model.extra_forces):
        raise ValueError(
            f"--spin: scene {scene!r} with {values} is not written in a rotating frame"
        )
    static = solve_static(model)
    # The spin-up is instantaneous (spin_up_time = 0): omega(t) = spin for all t >= 0.
    K, G, _ = split_velocity_jacobian(model, static.q, 0.0)
    res = solve_gyroscopic_modes(model.mass_matrix(), G, K, count=count)
    pos = model.node_positions(static.q_full)
    n_nodes, dim = pos.shape
    coords = node_coords(n_nodes, dim)
    coords["mode"] = xr.Variable(
        "mode", np.arange(1, count + 1), {"units": "1", "long_name": "mode number"}
    )
    data = _mode_variables(res, _complex_shapes(model, static.q_full, res, count))
    data["position"] = positions_variable(pos)
    # the scene's own at-rest frequencies would be mistaken for these
    info = {k: v for k, v in sm.info.items() if k != "mode_frequencies_hz"}
    attrs = base_attrs(
        "modes",
        scene,
        sm.params,
        {
            "linearized_about": "relative_equilibrium",
            "spin": float(spin),
            "spin_units": "rad s-1",
            "frame": "co-rotating with the hub",
            "n_dof": model.n_dof,
            "n_unstable": res.n_unstable,
            "max_growth_rate": res.max_growth_rate,
            "load_steps": static.load_steps,
            "newton_iterations": static.newton_iterations,
            **info,
        },
    )
    return xr.Dataset(data, coords=coords, attrs=attrs)


def _spin_values(
    scene: str, params: Mapping[str, Any] | None, spin: float
) -> dict[str, Any]:
    """Return the scene parameters at constant hub speed ``spin`` [rad s-1].

    Refuses a scene without a hub speed, a bad spin, the hub-speed or spin-up
    parameter in ``params`` and a refused choice (``SPIN_SCENES``); substitutes the
    rotating-frame formulation.
    """
    if scene not in SPIN_SCENES:
        raise ValueError(
            f"--spin: scene {scene!r} has no hub speed; rotating scenes: "
            f"{', '.join(SPIN_SCENES)}"
        )
    if isinstance(spin, bool) or not isinstance(spin, int | float | np.number):
        raise ValueError(f"--spin must be a number [rad s-1], got {spin!r}")
    if not math.isfinite(spin):
        raise ValueError(f"--spin must be finite [rad s-1], got {spin!r}")
    entry = SPIN_SCENES[scene]
    values = dict(params or {})
    for key in (entry["speed"], entry["spin_up"]):
        if key in values:
            raise ValueError(
                f"--spin sets {scene}'s {key}; do not also give --set {key}=..."
            )
    spec_defaults = {p.name: p.default for p in get_scene(scene).parameters}
    for key, (bad, why) in entry["refuse"].items():
        if str(values.get(key, spec_defaults.get(key))) == bad:
            raise ValueError(f"--spin: {scene} with {key}={bad!r}: {why}")
    for key, mapping in entry["frame"].items():
        current = str(values.get(key, spec_defaults.get(key)))
        values[key] = mapping.get(current, current)
    values[entry["speed"]] = float(spin)
    values[entry["spin_up"]] = 0.0
    return values


def _complex_shapes(model: Any, q_full: np.ndarray, res: Any, count: int) -> np.ndarray:
    """Return the complex mode shapes as nodal positions, (count, node, component) [1].

    Node positions are affine in the coordinates, so a complex mode's shape is the
    position change along its real part plus i times that along its imaginary part.
    """
    pos = model.node_positions(q_full)
    shapes = np.zeros((count, *pos.shape), dtype=complex)
    for k in range(count):
        re = model.node_positions(
            q_full + model.expand_displacement(res.shapes[:, k].real)
        )
        im = model.node_positions(
            q_full + model.expand_displacement(res.shapes[:, k].imag)
        )
        shapes[k] = (re - pos) + 1j * (im - pos)
    return shapes


def _mode_variables(res: Any, shapes: np.ndarray) -> dict[str, xr.Variable]:
    """Return the per-mode variables: frequencies, growth, stability and shapes."""
    shape_dims = ("mode", "node", "component")
    return {
        "frequency": xr.Variable(
            "mode",
            res.frequency,
            {
                "units": "Hz",
                "long_name": "frequency in the co-rotating frame |Im s|/2pi",
            },
        ),
        "omega": xr.Variable(
            "mode",
            res.omega,
            {"units": "rad s-1", "long_name": "angular frequency |Im s| (co-rotating)"},
        ),
        "unstable": xr.Variable(
            "mode",
            res.unstable.astype(np.int8),
            {
                "units": "1",
                "long_name": "1 where the mode grows (Re s above round-off)",
            },
        ),
        "growth_rate": xr.Variable(
            "mode",
            res.growth_rate,
            {"units": "s-1", "long_name": "growth rate Re s (> 0: unstable)"},
        ),
        "mode_shape_real": xr.Variable(
            shape_dims,
            shapes.real,
            {
                "units": "1",
                "long_name": "complex mode shape, real part (nodal positions)",
            },
        ),
        "mode_shape_imag": xr.Variable(
            shape_dims,
            shapes.imag,
            {"units": "1", "long_name": "complex mode shape, imaginary part"},
        ),
    }
