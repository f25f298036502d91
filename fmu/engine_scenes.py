"""Engine-backed scene FMUs: a scene's own Model, declared inputs, the compiled engine.

This module owns the generic route from an ancf_core scene to an FMU whose substep is
the compiled engine of ``ancf_core.solvers.engine`` (``engine.c``: modified Newton
with a banded LU kept across iterations, substeps and doSteps), the very engine ``ancf
simulate`` uses by default. From the scene's table in `fmu.scene_io` it builds the
scene's ``Model`` with its load-driving parameters at zero, the load columns of those
parameters and of the conjugate inputs (``ancf_core.model.inputs``), the engine's
generated Functions and band layout for p = [model parameters; inputs], and the C of one
extra FMU source file: the generated code, engine.c, the layout and M's values as static
const data and a small adapter that `fmu/templates/fmu_core.c` calls when HAS_ENGINE is
set (`fmu.engine_c`); the drive scenes (helicoseir, rotating_strip, stepped_beam) are
built by `fmu.drive_scenes` on the same C. There is no formulation per scene here. It
also runs the comparison with the native
run (`check_against_native_engine`). It does not package (`fmu.package`).

The StepModel's CasADi ``step`` is not the engine: it returns the state unchanged with
res_norm = inf (the engine FMU's C never calls it; a CasADi twin of the engine step does
not exist, so `fmu.reference.simulate_in_process` cannot run these FMUs). ``init`` gives
q0, v0 and zero accelerations; the C fills a0 = M^-1 f(q0, v0, t0, p) (banded LU of M).
The FMU parameter ``newton_tolerance`` is the engine's relative Newton increment
tolerance [1] (default ENGINE_NEWTON.increment_rtol, as the native run).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ancf_core.parameters import Parameter
from fmu.build_options import (
    BUILD_TAG,
    INTEGRATOR_OPTIONS,
    build_option,
    describe,
    integrator_defaults,
    parse_build_options,
)
from fmu.engine_c import _CONFIG, _engine_c
from fmu.scene_io import SCENE_IO, ParamInput, SceneIO
from fmu.step_model import Quantity, StepModel

__all__ = [
    "EngineStepModel",
    "engine_step_model",
    "engine_scene_names",
    "is_engine_scene_fmu",
    "check_against_native_engine",
    "AFFINE_RTOL",
]

#: An output is affine in the coordinates when a second-order probe (a random
#: displacement of 1e-3 of the coordinates' scale) matches the linear prediction within
#: this fraction of the output's scale: far above the round-off of positions and means,
#: far below the 1e-7 relative curvature of a tip angle under such a probe.
AFFINE_RTOL = 1e-10


def engine_scene_names() -> list[str]:
    """Return the scenes built by this route (the keys of `fmu.scene_io.SCENE_IO`)."""
    return sorted(SCENE_IO)


@dataclass(frozen=True)
class EngineStepModel(StepModel):
    """A StepModel whose substep is the compiled engine (see the module docstring).

    extra_sources : tuple of (file name, C text) -- added to the FMU's sources/
    config_lines : tuple of str -- appended to model_config.h (HAS_ENGINE, prototypes)
    """

    extra_sources: tuple[tuple[str, str], ...] = ()
    config_lines: tuple[str, ...] = ()
    newton_tolerance_description: str = (
        "Newton increment tolerance of the engine, relative to max|q|"
    )


def _make_option(name: str, default: float) -> Parameter:
    """The schema of a make option (a scene-function keyword beyond its table)."""
    return Parameter(
        name, default, "", "scene keyword of the FMU build (SI)", bound="nonnegative"
    )


def _split_options(
    scene: str, io: SceneIO, options: Mapping[str, float]
) -> tuple[dict[str, Any], float, float]:
    from ancf_core.scenes import get_scene

    spec = get_scene(scene)
    driven = {i.name for i in io.inputs if isinstance(i, ParamInput)}
    numeric = {p.name: p for p in spec.parameters if p.kind != "str"}
    allowed = sorted(
        (set(numeric) - driven) | {"max_step", "rho_inf"} | set(io.make_options)
    )
    opts: dict[str, Any] = {**io.build, **io.make_options}
    integ = integrator_defaults(io.max_step)
    for name, value in options.items():
        if name not in allowed:
            why = (
                " (an FMU input or parameter: set it at run time)"
                if name in driven
                else ""
            )
            raise ValueError(
                f"scene {scene!r} has no build option {name!r}{why} "
                f"(allowed: {', '.join(allowed)})"
            )
        if name in INTEGRATOR_OPTIONS:
            integ[name] = build_option(INTEGRATOR_OPTIONS[name], value)
        elif name in io.make_options:
            opts[name] = build_option(_make_option(name, io.make_options[name]), value)
        else:
            opts[name] = numeric[name].convert(value)
    return opts, integ["max_step"], integ["rho_inf"]


def _make(spec, io: SceneIO, values: Mapping[str, Any]):
    """Return spec.make with the make_options (scene-function keywords) split off."""
    params = {k: v for k, v in values.items() if k not in io.make_options}
    extra = {k: v for k, v in values.items() if k in io.make_options}
    return spec.make(params, **extra)


def _affine_outputs(
    sm, q_ref: NDArray[np.float64]
) -> tuple[list[Any], NDArray[np.float64], NDArray[np.float64]]:
    """Return the affine entries of the scene's output table: (table rows, y_ref, G)."""
    y0 = sm.outputs(q_ref)
    names = [o.name for o in sm.output_table]
    base = np.array([y0[n] for n in names], dtype=float)
    scale = 1e-3 * max(1.0, float(np.abs(q_ref).max()))
    G = np.empty((len(names), q_ref.size))
    for j in range(q_ref.size):
        dq = q_ref.copy()
        dq[j] += scale
        yj = sm.outputs(dq)
        G[:, j] = (np.array([yj[n] for n in names]) - base) / scale
    rng = np.random.default_rng(12)
    d = scale * rng.standard_normal(q_ref.size)
    yd = sm.outputs(q_ref + d)
    pred = base + G @ d
    keep = []
    for i, n in enumerate(names):
        y_scale = max(abs(base[i]), np.abs(G[i]).max() * scale, 1e-300)
        if abs(yd[n] - pred[i]) <= AFFINE_RTOL * max(y_scale, abs(yd[n])):
            keep.append(i)
    return [sm.output_table[i] for i in keep], base[keep], G[keep]


@dataclass
class EngineScene:
    """What the builder made (for the native comparison and the tests)."""

    scene: str
    options: dict[str, Any]
    sm: Any  # SceneModel with the driven parameters at 0
    system: Any  # InputDrivenSystem
    outputs: list[Any]
    io: SceneIO


def build_engine_scene(
    scene: str, options: Mapping[str, float] | None = None
) -> tuple[EngineScene, float, float]:
    """Return the scene's model with its inputs' load columns, max_step and rho_inf."""
    from ancf_core.model.inputs import InputDrivenSystem, load_columns_of
    from ancf_core.scenes import get_scene

    if scene not in SCENE_IO:
        raise ValueError(
            f"scene {scene!r} has no engine FMU "
            f"(engine scenes: {', '.join(engine_scene_names())})"
        )
    io = SCENE_IO[scene]
    opts, max_step, rho_inf = _split_options(scene, io, dict(options or {}))
    spec = get_scene(scene)
    made: dict[tuple, Any] = {}

    def make(values: Mapping[str, float]):
        key = tuple(sorted(values.items()))
        if key not in made:
            made[key] = _make(spec, io, {**opts, **values})
        return made[key]

    pnames = [i.name for i in io.inputs if isinstance(i, ParamInput)]
    model, cols = load_columns_of(lambda v: make(v).model, pnames)
    sm = make({n: 0.0 for n in pnames})
    table, y_ref, G = _affine_outputs(sm, model.q_ref)
    if not table:
        raise ValueError(f"scene {scene!r} has no output affine in the coordinates")
    free = model.elim.free
    out_names = [o.name for o in table]
    B = np.zeros((model.n_dof, len(io.inputs)))
    k = 0
    for j, inp in enumerate(io.inputs):
        if isinstance(inp, ParamInput):
            B[:, j] = cols[:, k]
            k += 1
        else:
            if inp.output not in out_names:
                raise ValueError(
                    f"scene {scene!r}: input {inp.name!r} is conjugate to "
                    f"{inp.output!r}, not an affine output ({out_names})"
                )
            B[:, j] = G[out_names.index(inp.output)][free]
    system = InputDrivenSystem(model, B)
    es = EngineScene(scene, opts, sm, system, table, io)
    es.y_ref, es.G = y_ref, G  # type: ignore[attr-defined]
    return es, max_step, rho_inf


def engine_step_model(
    scene: str, options: Mapping[str, float] | None = None
) -> EngineStepModel:
    """Build the engine-backed StepModel of ``scene`` (see the module docstring).

    Parameters
    ----------
    scene : str -- a key of `fmu.scene_io.SCENE_IO`
    options : mapping -- build options: the scene's numeric parameters other than the
        inputs (mesh size, stiffness, ...), ``max_step`` [s], ``rho_inf`` [1]

    Raises
    ------
    ValueError -- unknown scene or option, a declared input that does not drive a load
    """
    from ancf_core.scenes import get_scene
    from ancf_core.solvers.engine.build import band_layout, build_engine_functions
    from ancf_core.solvers.engine.integrator import ENGINE_NEWTON
    from ancf_core.solvers.integrators.alpha_scheme import AlphaScheme

    if scene in SCENE_IO and SCENE_IO[scene].variables:
        from fmu.drive_scenes import drive_step_model

        return drive_step_model(scene, options)
    es, max_step, rho_inf = build_engine_scene(scene, options)
    io, model, system = es.io, es.system.model, es.system
    spec = get_scene(scene)
    defaults = spec.resolve(
        {k: v for k, v in es.options.items() if k not in io.make_options}
    )
    inputs, params, c_from = _fmu_quantities(io, defaults)
    outputs = tuple(
        Quantity(o.name, _fmi_unit(o.unit), o.long_name) for o in es.outputs
    )
    fns = build_engine_functions(system, AlphaScheme(rho_inf))
    layout = band_layout(fns.pattern)
    n = fns.n
    q0, v0 = es.sm.initial_state or model.initial_state()
    x = ca.MX.sym("x", 4 * n)
    u = ca.MX.sym("u", len(inputs))
    p = ca.MX.sym("p", len(params))
    t, h = ca.MX.sym("t"), ca.MX.sym("h")
    init_fn, step_fn, output_fn = _interface_functions(
        x, u, p, t, h, _affine_output(es, x[:n], t),
        ca.vertcat(ca.DM(q0), ca.DM(v0), ca.DM.zeros(2 * n)),
    )
    prefix = scene
    left_out = [o.name for o in es.sm.output_table if o not in es.outputs]
    text = f"{scene} (ancf_core scene, engine-backed: {spec.description})" + (
        f"; not affine, left out: {', '.join(left_out)}" if left_out else ""
    )
    # string choices come from the table (fixed), numbers are recorded
    build_opts = {k: float(v) for k, v in es.options.items() if not isinstance(v, str)}
    build_opts.update(max_step=max_step, rho_inf=rho_inf)
    sm = EngineStepModel(
        name=prefix,
        init_fn=init_fn,
        step_fn=step_fn,
        output_fn=output_fn,
        inputs=tuple(inputs),
        parameters=tuple(params),
        outputs=outputs,
        max_step=max_step,
        newton_tolerance=ENGINE_NEWTON.increment_rtol,
        description=describe(_xml_safe(text), build_opts),
        stop_time=io.stop_time,
        communication_step=io.communication_step,
        build_options=tuple(sorted(build_opts.items())),
        extra_sources=(
            (
                f"{prefix}_engine.c",
                _engine_c(
                    prefix,
                    fns,
                    layout,
                    system.model.parameter_vector(),
                    c_from,
                    ENGINE_NEWTON,
                ),
            ),
        ),
        config_lines=(_CONFIG.format(p=prefix),),
    )
    return sm


def _fmu_quantities(
    io: SceneIO, defaults: Mapping[str, Any]
) -> tuple[list[Quantity], list[Quantity], list[int]]:
    """Return the FMU inputs, parameters and, per declared input, its index in [u; p].

    A ParamInput starts at the scene parameter's value (tunable: an FMU parameter); a
    conjugate input is an FMU input starting at 0.
    """
    inputs, params, c_from_kind = [], [], []
    for inp in io.inputs:
        if isinstance(inp, ParamInput):
            q = Quantity(inp.name, inp.unit, inp.description, float(defaults[inp.name]))
            (params if inp.tunable else inputs).append(q)
            c_from_kind.append(("p" if inp.tunable else "u", q.name))
        else:
            q = Quantity(inp.name, inp.unit, inp.description, 0.0)
            inputs.append(q)
            c_from_kind.append(("u", q.name))
    u_names, p_names = [q.name for q in inputs], [q.name for q in params]
    c_from = [
        u_names.index(n) if kind == "u" else len(u_names) + p_names.index(n)
        for kind, n in c_from_kind
    ]
    return inputs, params, c_from


def _affine_output(es: EngineScene, q_free: ca.MX, t: ca.MX) -> ca.MX:
    """Return the affine outputs y_ref + G (q - q_ref) of the free coordinates (MX),
    plus G d(t) of the prescribed ones where outputs read a driven attachment."""
    model = es.system.model
    free, fixed = model.elim.free, model.elim.fixed
    y = ca.DM(es.y_ref) + ca.mtimes(
        ca.DM(es.G[:, free]), q_free - ca.DM(model.q_ref[free])
    )
    if fixed.size and np.any(es.G[:, fixed]) and model.elim.has_motion:
        # outputs that read prescribed coordinates (a driven attachment) follow d(t)
        d = model.elim.prescribed_fn(t)[0]
        y = y + ca.mtimes(ca.DM(es.G[:, fixed]), d)
    return y


def _interface_functions(
    x: ca.MX, u: ca.MX, p: ca.MX, t: ca.MX, h: ca.MX, y: ca.MX, x0: ca.MX
) -> tuple[ca.Function, ca.Function, ca.Function]:
    """Return the CasADi (init, step, output) of an engine FMU (module docstring).

    ``output`` is y(x, u, p, t); ``init`` gives x0; ``step`` keeps the state with
    res_norm = inf (the C calls the engine instead).
    """
    output_fn = ca.Function("output", [x, u, p, t], [y], ["x", "u", "p", "t"], ["y"])
    init_fn = ca.Function("init", [u, p, t], [x0], ["u", "p", "t"], ["x0"])
    step_fn = ca.Function(
        "step",
        [x, u, p, t, h],
        [x, output_fn(x, u, p, t + h), ca.MX(math.inf), ca.MX(0.0)],
        ["x", "u", "p", "t", "h"],
        ["x_next", "y", "res_norm", "res_floor"],
    )
    return init_fn, step_fn, output_fn


def _xml_safe(text: str) -> str:
    """Return a description line without '"', '<' and '&' (kept out of C strings)."""
    return text.replace('"', "'").replace("<", " ").replace("&", "and")


def _fmi_unit(unit: str) -> str:
    """Return a UDUNITS unit in the FMI spelling ("N m" -> "N.m")."""
    return ".".join(unit.split()) if unit else "1"


def is_engine_scene_fmu(path: str) -> bool:
    """Return True if path is an FMU of this route (identifier and build options)."""
    try:
        import fmpy

        md = fmpy.read_model_description(str(path))
    except Exception:  # unreadable: check_fmu reports it
        return False
    ident = md.coSimulation.modelIdentifier if md.coSimulation else None
    return (
        ident in SCENE_IO
        and BUILD_TAG in (md.description or "")
        and "engine-backed" in (md.description or "")
    )


#: Largest relative difference (per output, scaled by its largest magnitude) between an
#: engine FMU and the native run at the same step: both run the same engine and Newton
#: test (increments to 1e-9 |q|); they differ in round-off (B c against the scene's own
#: load vector, M^-1 f by banded LU against a sparse LU) that each Newton stop passes on
#: at up to its tolerance, so 1e-6 leaves a margin of a few hundred steps times 1e-9.
NATIVE_RTOL = 1e-6


def native_run(
    scene: str,
    options: Mapping[str, float],
    values: Mapping[str, float],
    times: NDArray[np.float64],
    n_sub: int,
    rho_inf: float,
) -> dict[str, NDArray[np.float64]]:
    """Return the native run's outputs on ``times`` (`simulate_scene` or, for scenes
    without the simulate analysis, its driver on the same SceneModel)."""
    from ancf_core.scenes import get_scene
    from ancf_core.simulation import simulate_scene

    params = {**options, **values}
    h = float(times[1] - times[0]) / n_sub
    t_end = float(times[-1])
    spec = get_scene(scene)
    io = SCENE_IO[scene]
    if "simulate" in spec.analyses and not io.make_options:
        ds = simulate_scene(
            scene,
            params,
            integrator="compiled_alpha",
            rho_inf=rho_inf,
            dt=h,
            t_end=t_end,
        )
    else:
        from ancf_core.simulation import make_integrator, trajectory_dataset
        from ancf_core.solvers.simulate import simulate

        sm = _make(spec, io, params)
        traj = simulate(
            sm.model,
            make_integrator("compiled_alpha", rho_inf),
            t_end,
            dt=h,
            initial_state=sm.initial_state,
        )
        ds = trajectory_dataset(sm, scene, traj, {"t_end": t_end, "dt": h})
    expected = n_sub * (times.size - 1) + 1
    if ds.sizes["time"] != expected:
        raise ValueError(
            f"native run of {scene!r} (status {ds.attrs.get('status')!r}) "
            f"has {ds.sizes['time']} points, expected {expected}"
        )
    rows = np.arange(times.size) * n_sub
    return {v: ds[v].values[rows] for v in ds.data_vars if ds[v].dims == ("time",)}


def check_against_native_engine(
    path: str,
    *,
    stop_time: float | None = None,
    step: float | None = None,
    parameters: Mapping[str, float] | None = None,
) -> dict[str, Any]:
    """Check an engine scene FMU with fmpy against the native run of its scene.

    The inputs are held at their declared check values (`fmu.scene_io`; conjugate
    inputs at 0), the native scene gets the same values as its parameters; the step is
    the FMU's substep. Returns the report of `fmu.check.check_fmu` plus ``scene``,
    ``reference`` ('native') and ``inputs``.
    """
    import fmpy

    from fmu.check import check_fmu
    from fmu.reference import substep_count

    md = fmpy.read_model_description(str(path))
    scene = md.coSimulation.modelIdentifier
    opts = parse_build_options(md.description or "")
    if scene not in SCENE_IO or not opts:
        raise ValueError(
            f"{path!r} is not an engine scene FMU with recorded build options"
        )
    io = SCENE_IO[scene]
    max_step = float((parameters or {}).get("max_step", opts.pop("max_step")))
    rho_inf = opts.pop("rho_inf")
    from ancf_core.scenes import get_scene

    spec = get_scene(scene)
    kinds = {p.name: p for p in spec.parameters}
    options = {k: v for k, v in io.build.items() if isinstance(v, str)}
    options.update(
        {k: v if k in io.make_options else kinds[k].convert(v) for k, v in opts.items()}
    )
    exp = md.defaultExperiment
    t_end = stop_time or float(exp.stopTime)
    h = step or float(exp.stepSize)
    n_steps = max(1, int(round(t_end / h)))
    times = np.arange(n_steps + 1) * h
    values: dict[str, float] = {}
    u_row: list[float] = []
    fmu_params = dict(parameters or {})
    for inp in io.inputs:
        if isinstance(inp, ParamInput):
            v = float(fmu_params.get(inp.name, inp.check))
            values[inp.name] = v
            if inp.tunable:
                fmu_params[inp.name] = v
            else:
                u_row.append(v)
        else:
            u_row.append(0.0)
    inputs = np.tile(np.asarray(u_row, dtype=float), (times.size, 1))
    n_sub = substep_count(h, max_step)
    native = native_run(scene, options, values, times, n_sub, rho_inf)

    def reference(ts, us):
        return native

    report = check_fmu(
        path,
        reference,
        stop_time=float(times[-1]),
        step=h,
        inputs=inputs,
        parameters=fmu_params,
    )
    report.update(scene=scene, reference="native", inputs=values)
    diff = report.get("max_relative_difference")
    if diff is not None and not (math.isfinite(diff) and diff <= NATIVE_RTOL):
        report["problems"].append(
            f"max relative difference to the native run "
            f"{diff:.3g} exceeds {NATIVE_RTOL:g}"
        )
        report["verdict"] = "failed"
    return report
