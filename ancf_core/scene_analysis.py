"""Static and modal analyses of a scene, returning xarray Datasets.

The public Python API behind ``ancf static`` and ``ancf modes``, and the first natural
frequency as a function of Young's modulus behind ``ancf identify --scene``. This module
owns building a scene for an analysis and turning the solvers' results into Datasets;
the Newton and eigen solves on a Model live in ``ancf_core.solvers.static`` and
``ancf_core.solvers.modal``, time integration of a scene in
``ancf_core.scene_simulation``.

>>> ds = static_analysis("cantilever", {"tip_force": 1e-3, "n_elements": 2})
>>> round(float(ds.tip_w), 6)
0.000333
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import xarray as xr

from ancf_core.results import base_attrs, node_coords, output_variables, positions_variable
from ancf_core.scenes import get_scene
from ancf_core.solvers.modal import solve_modes
from ancf_core.solvers.static import StaticOptions, solve_static

#: A mode is rigid when its angular frequency is below this fraction of the highest of
#: the computed modes: the eigensolver returns round-off (about 1e-8 of the scale) for a
#: true zero, far below any elastic ratio among a structure's lowest modes.
RIGID_RTOL = 1e-6


def build_scene(scene: str, params: Mapping[str, Any] | None = None, analysis: str = "static",
                **options):
    """Validate ``params`` for ``scene`` and build its SceneModel."""
    spec = get_scene(scene)
    if analysis not in spec.analyses:
        raise ValueError(f"scene {scene!r} does not support the {analysis} analysis "
                         f"(supports: {', '.join(spec.analyses)})")
    return spec.make(params, **options)


def static_analysis(
    scene: str,
    params: Mapping[str, Any] | None = None,
    options: StaticOptions = StaticOptions(),
    compiled: bool = True,
) -> xr.Dataset:
    """Solve the static equilibrium of ``scene`` with ``params`` (SI) and return a Dataset.

    Raises
    ------
    ValueError -- unknown scene or parameter, invalid value
    StaticSolveFailed -- Newton failed; the message names the load factor reached
    """
    sm = build_scene(scene, params, "static", compiled=compiled)
    res = solve_static(sm.model, options)
    out = sm.outputs(res.q_full)
    model = sm.model
    pos = model.node_positions(res.q_full)
    stats = {
        "load_steps": res.load_steps,
        "newton_iterations": res.newton_iterations,
        "residual_norm": res.residual_norm,
        "wall_time": res.wall_time,
        "n_dof": model.n_dof,
        "compiled": int(model.assembler.compiled),
    }
    data = output_variables(sm.output_table, out)
    data["position"] = positions_variable(pos)
    ds = xr.Dataset(data, coords=node_coords(pos.shape[0], pos.shape[1]),
                    attrs=base_attrs("static", scene, sm.params, {**stats, **sm.info}))
    return ds


def modal_analysis(
    scene: str,
    params: Mapping[str, Any] | None = None,
    count: int = 6,
    about: str = "reference",
    compiled: bool = True,
) -> xr.Dataset:
    """Natural frequencies [Hz] and mode shapes of ``scene`` about a configuration.

    Parameters
    ----------
    about : {"reference", "static"} -- linearize about the undeformed configuration or
        about the static equilibrium under the scene's loads (prestressed modes)

    Rigid-body modes (angular frequency below ``RIGID_RTOL`` times the highest of the
    computed modes, a few more than ``count`` being computed for the comparison) are
    reported with frequency 0 and ``rigid = 1``: their computed frequency is round-off.
    """
    if about not in ("reference", "static"):
        raise ValueError(f"modal_analysis: about must be 'reference' or 'static', got {about!r}")
    sm = build_scene(scene, params, "modes", compiled=compiled)
    model = sm.model
    q_full = model.q_ref
    if about == "static":
        q_full = solve_static(model).q_full
    if isinstance(count, bool) or not isinstance(count, int | np.integer) or count < 1:
        raise ValueError(f"modal_analysis: count must be a positive integer, got {count!r}")
    if count > model.n_dof:
        raise ValueError(f"modal_analysis: count={count} exceeds the {model.n_dof} DOF of "
                         f"scene {scene!r}")
    res = solve_modes(model, q_full, count=min(count + 6, model.n_dof))
    rigid = res.omega[:count] < RIGID_RTOL * np.max(res.omega)
    pos = model.node_positions(q_full)
    n_nodes, dim = pos.shape
    shapes = np.zeros((count, n_nodes, dim))
    for k in range(count):
        # node positions are affine in the full coordinates (for the hybrid beam too)
        dq = model.expand_displacement(res.shapes[:, k])
        shapes[k] = model.node_positions(q_full + dq) - pos
    coords = node_coords(n_nodes, dim)
    coords["mode"] = xr.Variable("mode", np.arange(1, count + 1),
                                 {"units": "1", "long_name": "mode number"})
    data = {
        "frequency": xr.Variable("mode", np.where(rigid, 0.0, res.frequency[:count]),
                                 {"units": "Hz", "long_name": "natural frequency (0 for a "
                                  "rigid-body mode)"}),
        "omega": xr.Variable("mode", np.where(rigid, 0.0, res.omega[:count]),
                             {"units": "rad s-1", "long_name": "angular natural frequency"}),
        "rigid": xr.Variable("mode", rigid.astype(np.int8),
                             {"units": "1", "long_name": "1: rigid-body mode (computed "
                              f"frequency below {RIGID_RTOL:g} of the highest computed, "
                              "reported as 0)"}),
        "mode_shape": xr.Variable(("mode", "node", "component"), shapes,
                                  {"units": "1", "long_name": "mass-normalized mode shape, "
                                   "nodal position part"}),
        "position": positions_variable(pos),
    }
    attrs = base_attrs("modes", scene, sm.params,
                       {"linearized_about": about, "n_dof": model.n_dof, **sm.info})
    return xr.Dataset(data, coords=coords, attrs=attrs)


def first_frequency(scene: str, *, E: float, about: str = "reference", **params) -> float:
    """Return the lowest natural frequency [Hz] of ``scene`` with Young's modulus ``E``.

    Linearized about the undeformed state by default; ``about="static"`` linearizes about
    the static equilibrium under the scene's loads (gravity sag).  For the stepped beam's
    decay record (``reports/data/stepped_beam_decay.csv``) the reference linearization
    reproduces the second measured frequency too (within 0.02% with E fitted on the
    first), the sagged one does not (1.3% low; the numbers are in
    ``reports/identification/identification.json``), so the reference is the default.
    Used by ``ancf identify --scene`` to fit E.
    """
    spec = get_scene(scene)
    spec.parameter("E")  # the scene must have a Young's modulus to fit
    ds = modal_analysis(scene, {**params, "E": E}, count=1, about=about)
    return float(ds.frequency.values[0])
