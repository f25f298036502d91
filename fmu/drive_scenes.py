"""Drive-scene FMUs: the scene's own Model with its drive and tunable physics as inputs.

This module owns the builder of the FMUs of the drive scenes of `fmu.scene_io`
(``helicoseir``, ``rotating_strip``, ``stepped_beam``, and the torque-driven chain):
from the scene's table (variables, roles, outputs) it builds the scene's Model with the
drives at zero (``fixed``), the input-driven system of ``ancf_core.model.inputs`` (load
columns, frame rate, element and mass scales, Rayleigh, Kelvin-Voigt and servo terms)
whose parameter vector [p; c] carries every FMU variable, the outputs as CasADi
expressions of the state (scene outputs, rotated by the frame angle, support reactions
and torques, the servo force), and the engine's C (`fmu.engine_c`). No formulation per
scene. The native comparison is `fmu.native`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ancf_core.parameters import Parameter
from fmu.build_options import (
    INTEGRATOR_OPTIONS,
    TORQUE_INPUT,
    build_option,
    describe,
    integrator_defaults,
)
from fmu.engine_c import _CONFIG, _CONFIG_JUMP, _engine_c
from fmu.engine_scenes import EngineStepModel, _interface_functions, _xml_safe
from fmu.scene_io import (
    SCENE_IO,
    ElementScale,
    FrameRate,
    KelvinVoigt,
    Load,
    MassScale,
    Rayleigh,
    SceneIO,
    Servo,
)
from fmu.step_model import Quantity

__all__ = ["DriveScene", "build_drive_scene", "drive_step_model"]


@dataclass
class DriveScene:
    """What the builder of a drive scene made (module docstring of fmu.scene_io)."""

    scene: str
    options: dict[str, Any]  # scene parameters of the build (without fixed ones)
    check: dict[str, float]  # build options of the native comparison (omega, ...)
    sm: Any  # SceneModel as built for the FMU (drives at zero)
    system: Any  # InputDrivenSystem, c = the FMU variables in declared order
    io: SceneIO
    starts: dict[str, float]  # start value per FMU variable
    rate: int | None  # index of the FrameRate variable in c
    servo: Any  # the scene's ServoSpring or None
    variables: tuple = ()  # the FMU variables in c order (io.variables + torque's)
    torque: Any = None  # TorqueDrive of the torque-driven variant, else None


def _own_options(io: SceneIO) -> dict[str, Parameter]:
    """The schema of the drive scene's build options that are no scene parameters:
    the native comparison's constant inputs and the torque-driven variant's."""
    own: dict[str, Parameter] = {}
    units = {v.name: v.unit for v in io.variables}
    for name, (var, default) in io.check_options.items():
        own[name] = Parameter(
            name, default, units.get(var, ""), f"constant {var} of the native check"
        )
    if io.torque is not None:
        inertia = io.torque.inertia
        own[TORQUE_INPUT.name] = TORQUE_INPUT
        own[inertia.name] = Parameter(
            inertia.name, inertia.start, inertia.unit, inertia.description,
            bound="positive",
        )
    return own


def _drive_options(
    scene: str, io: SceneIO, options: Mapping[str, float]
) -> tuple[dict[str, Any], dict[str, float], float, float]:
    from ancf_core.scenes import get_scene

    spec = get_scene(scene)
    numeric = {p.name: p for p in spec.parameters if p.kind != "str"}
    own = _own_options(io)
    torque_opts = {"torque_input", io.torque.inertia.name} if io.torque else set()
    # a variable's scene parameter is a build option too: its start value
    starts = {v.param for v in io.variables if v.param in numeric}
    allowed = sorted(
        ((set(numeric) - set(io.fixed)) | starts) - {"t_end"}
        | {"max_step", "rho_inf"}
        | set(io.check_options)
        | torque_opts
    )
    opts: dict[str, Any] = dict(io.build)
    check = {k: float(d) for k, (_, d) in io.check_options.items()}
    integ = integrator_defaults(io.max_step)
    for name, value in options.items():
        if name not in allowed:
            raise ValueError(
                f"scene {scene!r} has no build option {name!r} "
                f"(allowed: {', '.join(allowed)})"
            )
        if name in INTEGRATOR_OPTIONS:
            integ[name] = build_option(INTEGRATOR_OPTIONS[name], value)
        elif name in own:
            check[name] = float(build_option(own[name], value))
        else:
            opts[name] = numeric[name].convert(value)
    return opts, check, integ["max_step"], integ["rho_inf"]


def build_drive_scene(
    scene: str, options: Mapping[str, float] | None = None
) -> tuple[DriveScene, float, float]:
    """Return the drive scene's input-driven system (see `fmu.scene_io`), max_step
    and rho_inf."""
    from ancf_core.model.inputs import InputDrivenSystem, load_columns_of
    from ancf_core.scenes import get_scene

    io = SCENE_IO[scene]
    opts, check, max_step, rho_inf = _drive_options(scene, io, dict(options or {}))
    spec = get_scene(scene)
    make = _scene_maker(spec, io, opts)
    torque = io.torque if check.get("torque_input", 0.0) else None
    variables = io.variables + ((torque.torque, torque.inertia) if torque else ())
    names = [v.name for v in variables]
    var = {v.name: v for v in variables}
    load_vars = [r.var for r in io.roles if isinstance(r, Load)]
    model, cols = load_columns_of(
        lambda vals: make(vals).model, [var[n].param for n in load_vars], full=True
    )
    sm = make({var[n].param: 0.0 for n in load_vars})
    starts = _start_values(variables, sm, spec.resolve(opts))
    L_full = np.zeros((model.elim.n, len(names)))
    for k, n in enumerate(load_vars):
        L_full[:, names.index(n)] = cols[:, k]
    ix = names.index

    def ratio(name: str):
        i, ref = ix(name), starts[name]
        return lambda c: c[i] / ref

    element_factors, mass_factor = _scale_factors(io, model, ratio)
    terms, rate, servo = _input_terms(
        scene, io, model, sm, ix, ratio, element_factors, mass_factor
    )
    system = InputDrivenSystem(
        model, L_full[model.elim.free], [starts[n] for n in names], terms=terms,
        element_factors=element_factors, mass_factor=mass_factor, loads_full=L_full,
    )
    if torque:
        starts[torque.inertia.name] = float(
            check.get(torque.inertia.name, torque.inertia.start))
        starts[torque.rate] = 0.0  # the shaft starts at rest
        system.c[ix(torque.rate)] = 0.0
        system.c[ix(torque.inertia.name)] = starts[torque.inertia.name]
    ds = DriveScene(scene, opts, check, sm, system, io, starts, rate, servo,
                    tuple(variables), torque)
    return ds, max_step, rho_inf


def _scene_maker(spec: Any, io: SceneIO, opts: Mapping[str, Any]):
    """Return ``make(values) -> SceneModel``: the scene with the build options, the
    fixed drives and ``values``, each distinct set of values made once."""
    pnames = {p.name for p in spec.parameters}
    fixed_params = {k: v for k, v in io.fixed.items() if k in pnames}
    keywords = {k: v for k, v in io.fixed.items() if k not in pnames}
    made: dict[tuple, Any] = {}

    def make(values: Mapping[str, float]):
        key = tuple(sorted(values.items()))
        if key not in made:
            made[key] = spec.make({**opts, **fixed_params, **values}, **keywords)
        return made[key]

    return make


def _start_values(
    variables: tuple, sm: Any, resolved: Mapping[str, Any]
) -> dict[str, float]:
    """Return each FMU variable's start: a scene info entry, its scene parameter's
    resolved value or its own start (0 without)."""
    starts: dict[str, float] = {}
    for v in variables:
        if v.param.startswith("info:"):
            starts[v.name] = float(sm.info[v.param[5:]])
        elif v.param:
            starts[v.name] = float(resolved[v.param])
        else:
            starts[v.name] = float(v.start or 0.0)
    return starts


def _scale_factors(io: SceneIO, model: Any, ratio):
    """Return (element_factors, mass_factor) of the ElementScale / MassScale roles.

    element_factors(c) is the column of factors on the element's parameter rows (None
    without a scale role); mass_factor(c) the mass scale (None without MassScale).
    """
    rows = list(model.element.param_names)
    factors: dict[str, list] = {}
    mass_factor = None
    for r in io.roles:
        if isinstance(r, ElementScale | MassScale):
            for row in r.rows:
                factors.setdefault(row, []).append(ratio(r.var))
        if isinstance(r, MassScale):
            mass_factor = ratio(r.var)
    element_factors = None
    if factors:
        def element_factors(c):
            out = []
            for row in rows:
                f = 1.0
                for g in factors.get(row, ()):
                    f = f * g(c)
                out.append(f)
            return ca.vertcat(*out)

    return element_factors, mass_factor


def _input_terms(scene, io, model, sm, ix, ratio, element_factors, mass_factor):
    """Return the force terms of the FrameRate, KelvinVoigt, Rayleigh and Servo roles,
    the index of the frame rate in c (or None) and the scene's servo spring (or None).
    """
    from ancf_core.model.inputs import (
        frame_rate_term,
        kelvin_voigt_term,
        rayleigh_term,
    )
    from ancf_core.model.rotating_frame import RotatingFrameForces

    terms, rate, servo = [], None, None
    for r in io.roles:
        if isinstance(r, FrameRate):
            frames = [
                f for f in model.extra_forces if isinstance(f, RotatingFrameForces)
            ]
            if len(frames) != 1:
                raise ValueError(f"scene {scene!r}: FrameRate needs one rotating frame")
            fr = frames[0]
            rate = ix(r.var)
            terms.append(
                frame_rate_term(fr.mesh, fr.M_full, fr.axis, rate, mass_factor)
            )
        elif isinstance(r, KelvinVoigt):
            terms.append(kelvin_voigt_term(model.mesh, ix(r.var), element_factors))
        elif isinstance(r, Rayleigh):
            w12 = 2 * np.pi * np.asarray(sm.info["mode_frequencies_hz"], float)[:2]
            terms.append(rayleigh_term(
                model, (float(w12[0]), float(w12[1])), (ix(r.zeta1), ix(r.zeta2)),
                ratio(r.stiffness) if r.stiffness else None, mass_factor))
        elif isinstance(r, Servo):
            servos = [f for f in model.extra_forces if hasattr(f, "symbolic_with")]
            if len(servos) != 1:
                raise ValueError(f"scene {scene!r}: Servo needs one servo spring")
            servo = servos[0]
            i_u, i_k, i_c = ix(r.command), ix(r.stiffness), ix(r.damping)
            terms.append(lambda qf, vf, t, c, s=servo, i=(i_u, i_k, i_c):
                         s.symbolic_with(qf, vf, c[i[0]], c[i[1]], c[i[2]]))
    return terms, rate, servo


def _rotation(theta, x, y):
    return ca.cos(theta) * x - ca.sin(theta) * y, ca.sin(theta) * x + ca.cos(theta) * y


def _drive_outputs(ds: DriveScene, x, c, t, outputs=None):
    """Return the FMU outputs (MX) of a drive scene from the state x = [q, v, a, abar,
    (theta, (shaft speed))] and the FMU variables c (declared order); ``outputs``:
    the `fmu.scene_io.Out` rows (default: the scene's)."""
    from ancf_core.model.inputs import axis_cross_matrix

    system, model = ds.system, ds.system.model
    n = model.n_dof
    elim = model.elim
    q, v, a = x[:n], x[n : 2 * n], x[2 * n : 3 * n]
    theta = x[4 * n] if ds.rate is not None else ca.MX(0.0)
    qf, vf = system.full_state(q, v)
    af = system.full_state(q, a)[1]  # the free accelerations, zero on the held rows
    sm = ds.sm
    names = [o.name for o in sm.output_table]
    y0 = sm.outputs(model.q_ref)
    scale = 1e-3 * max(1.0, float(np.abs(model.q_ref).max()))
    cache: dict[str, Any] = {}

    def scene_out(name: str):
        if name not in cache:
            if name not in names:
                raise ValueError(f"scene {ds.scene!r} has no output {name!r}")
            g = np.empty(elim.n)
            for j in range(elim.n):
                dq = model.q_ref.copy()
                dq[j] += scale
                g[j] = (sm.outputs(dq)[name] - y0[name]) / scale
            cache[name] = y0[name] + ca.dot(ca.DM(g), qf - ca.DM(model.q_ref))
        return cache[name]

    reaction = None

    def R():
        nonlocal reaction
        if reaction is None:
            pc = ca.vertcat(ca.DM(model.parameter_vector()), c)
            F = system.full_force_function()(q, v, t, pc)
            s = system._mass(c)
            reaction = s * ca.mtimes(ca.DM(model.M_full), af) - F
        return reaction

    ys = []
    for o in ds.io.outputs if outputs is None else outputs:
        if o.kind == "scene":
            ys.append(scene_out(o.args[0]))
        elif o.kind in ("inertial_x", "inertial_y"):
            X, Y = _rotation(theta, scene_out(o.args[0]), scene_out(o.args[1]))
            ys.append(X if o.kind == "inertial_x" else Y)
        elif o.kind == "radius":
            X, Y = scene_out(o.args[0]), scene_out(o.args[1])
            ys.append(ca.sqrt(X * X + Y * Y))
        elif o.kind == "angle":
            ys.append(theta)
        elif o.kind == "rate":
            ys.append(x[4 * n + 1])
        elif o.kind == "reaction":
            node, comp, frame = o.args
            dofs = model.mesh.node_dofs(node)
            if frame == "inertial":
                X, Y = _rotation(theta, R()[int(dofs[0])], R()[int(dofs[1])])
                ys.append(X if comp == 0 else Y)
            else:
                ys.append(R()[int(dofs[comp])])
        elif o.kind == "axial_torque":
            held = np.zeros(elim.n)
            held[elim.fixed] = 1.0
            J = ca.DM(axis_cross_matrix(model.mesh).tocsc())
            ys.append(ca.dot(ca.mtimes(J, qf), R() * ca.DM(held)))
        elif o.kind == "servo_force":
            r = next(r for r in ds.io.roles if isinstance(r, Servo))
            ix = [v.name for v in ds.variables].index
            ys.append(ds.servo.value(qf, vf, c[ix(r.command)], c[ix(r.stiffness)],
                                     c[ix(r.damping)]))
        else:
            raise ValueError(f"unknown output kind {o.kind!r}")
    return ca.vertcat(*ys)


def drive_step_model(
    scene: str, options: Mapping[str, float] | None = None
) -> EngineStepModel:
    """Build the engine-backed StepModel of a drive scene (`fmu.scene_io`: helicoseir,
    rotating_strip, stepped_beam): the scene's Model, its inputs in the engine's p.

    With ``torque_input=1`` (a scene with a `fmu.scene_io.TorqueDrive`) the frame rate
    is the speed of a shaft of inertia J_s driven by the input torque T, staggered as
    the former hand-written FMU (first order in the coupling, in the engine adapter's
    substep): w_{n+1} = w_n + h (T - T_chain(x_n, w_n)) / J_s, then the inertial
    velocities kept across the rate change and a = abar = M^-1 f at w_{n+1}, then the
    engine step at w_{n+1}. Stable while J_s exceeds the tiny inertia the crank point
    carries (its share of the consistent mass times a^2); the shaft starts at rest.
    """
    from ancf_core.solvers.engine.build import band_layout, build_engine_functions
    from ancf_core.solvers.engine.integrator import ENGINE_NEWTON
    from ancf_core.solvers.integrators.alpha_scheme import AlphaScheme

    ds, max_step, rho_inf = build_drive_scene(scene, options)
    io, system, model = ds.io, ds.system, ds.system.model
    torque = ds.torque
    inputs, params = _fmu_quantities(ds)
    up_names = [q.name for q in inputs] + [q.name for q in params]
    # -1: the shaft speed, from the state (torque variant)
    c_from = [up_names.index(v.name) if v.name in up_names else -1
              for v in ds.variables]
    fns = build_engine_functions(system, AlphaScheme(rho_inf))
    layout = band_layout(fns.pattern)
    n = fns.n
    n_aux = (1 if ds.rate is not None else 0) + (1 if torque else 0)
    q0, v0 = ds.sm.initial_state or model.initial_state()
    x = ca.MX.sym("x", 4 * n + n_aux)
    u = ca.MX.sym("u", len(inputs))
    p = ca.MX.sym("p", len(params))
    t, h = ca.MX.sym("t"), ca.MX.sym("h")
    up = ca.vertcat(u, p)
    c = ca.vertcat(*[up[k] if k >= 0 else x[4 * n + 1] for k in c_from])
    out_rows = io.outputs + ((torque.output,) if torque else ())
    y = _drive_outputs(ds, x, c, t, out_rows)
    init_fn, step_fn, output_fn = _interface_functions(
        x, u, p, t, h, y, ca.vertcat(ca.DM(q0), ca.DM(v0), ca.DM.zeros(2 * n + n_aux))
    )
    jump = _rate_jump(ds, up_names)
    extra_functions, torque_idx = _shaft_torque(ds, fns, n)
    name = f"{scene}_torque" if torque else scene
    build_opts, text = _build_record(ds, max_step, rho_inf)
    config = _CONFIG.format(p=name)
    if jump and not torque:
        config += _CONFIG_JUMP.format(p=name)
    return EngineStepModel(
        name=name,
        init_fn=init_fn,
        step_fn=step_fn,
        output_fn=output_fn,
        inputs=tuple(inputs),
        parameters=tuple(params),
        outputs=tuple(Quantity(o.name, o.unit, o.description) for o in out_rows),
        max_step=max_step,
        newton_tolerance=ENGINE_NEWTON.increment_rtol,
        description=describe(_xml_safe(text), build_opts),
        stop_time=io.stop_time,
        communication_step=io.communication_step,
        build_options=tuple(sorted(build_opts.items())),
        extra_sources=(
            (f"{name}_engine.c",
             _engine_c(name, fns, layout, model.parameter_vector(), c_from,
                       ENGINE_NEWTON, n_aux=n_aux, aux_rate=ds.rate, jump=jump,
                       extra_functions=extra_functions, torque=torque_idx)),
        ),
        config_lines=(config,),
    )


def _fmu_quantities(ds: DriveScene) -> tuple[list[Quantity], list[Quantity]]:
    """Return the FMU inputs (non-tunable variables) and parameters (tunable ones);
    the torque variant's shaft speed is a state, neither."""
    inputs, params = [], []
    for v in ds.variables:
        if ds.torque and v.name == ds.torque.rate:
            continue  # a state of the torque-driven variant
        kw = {"min": v.min, "max": v.max}
        q = Quantity(v.name, v.unit, v.description, ds.starts[v.name],
                     **{k: x for k, x in kw.items() if x is not None})
        (params if v.tunable else inputs).append(q)
    return inputs, params


def _rate_jump(ds: DriveScene, up_names: list[str]):
    """Return the engine's jump of the relative velocities at a frame-rate change.

    v_rel -= dw (e_z x e) on the free coordinates (the inertial velocity is kept):
    (J_ff, J_f ref, index of the rate in [u; p], -1 for the torque variant's state),
    or None without a frame rate.
    """
    from ancf_core.model.inputs import axis_cross_matrix

    if ds.rate is None:
        return None
    model = ds.system.model
    elim = model.elim
    J = axis_cross_matrix(model.mesh)
    ref = np.zeros(elim.n)
    ref[elim.fixed] = elim.fixed_reference
    Jf = J[elim.free]
    rate_up = -1 if ds.torque else up_names.index(ds.variables[ds.rate].name)
    return (Jf[:, elim.free].tocsr(), np.asarray(Jf @ ref).ravel(), rate_up)


def _shaft_torque(ds: DriveScene, fns: Any, n: int):
    """Return the torque variant's extra engine Function T_chain(x, t, [p_model; c])
    and the indices (rate, torque, inertia) in c; ((), None) without it."""
    torque = ds.torque
    if not torque:
        return (), None
    xs, ts = ca.MX.sym("x", 4 * n + 2), ca.MX.sym("t")
    pc = ca.MX.sym("p", fns.n_p)
    n_pm = fns.n_p - len(ds.variables)
    chain = next(o for o in ds.io.outputs if o.kind == "axial_torque")
    tq = _drive_outputs(ds, xs, pc[n_pm:], ts, (chain,))
    extra_functions = (ca.Function("eng_torque", [xs, ts, pc], [tq]),)
    names = [v.name for v in ds.variables]
    torque_idx = (names.index(torque.rate), names.index(torque.torque.name),
                  names.index(torque.inertia.name))
    return extra_functions, torque_idx


def _build_record(
    ds: DriveScene, max_step: float, rho_inf: float
) -> tuple[dict[str, float], str]:
    """Return the build options recorded in the FMU and its description text."""
    from ancf_core.scenes import get_scene

    build_opts = {k: float(v) for k, v in ds.options.items() if not isinstance(v, str)}
    build_opts.update(ds.check)
    build_opts.update(max_step=max_step, rho_inf=rho_inf)
    spec = get_scene(ds.scene)
    torque = ds.torque
    text = (f"{ds.io.description}{', torque input' if torque else ''}, "
            f"{ds.system.model.n_dof} free coordinates, compiled engine "
            f"(drive-scene: {spec.description})")
    return build_opts, text
