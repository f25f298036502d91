"""Which scenes can become FMUs: the scene name -> `StepModel` table.

This module owns the one explicit table of FMU-capable scenes and the toy scene
``oscillator`` that the FMU machinery is built and tested against (its
generalized-alpha coefficients from ``ancf_core.solvers.integrators.alpha_scheme``).
Every ancf_core scene is built by the one engine route `fmu.engine_scenes` from its
interface table `fmu.scene_io` (``helicoseir``, ``rotating_strip``, ``stepped_beam``
with their drive as the FMU input); ``dc_motor`` by `fmu.motor`. It does not build ANCF
models itself.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping

import casadi as ca

from fmu.build_options import MAX_STEP, NEWTON_ITERATIONS, build_option
from fmu.step_model import Quantity, StepModel

__all__ = [
    "step_model_for_scene",
    "scene_names",
    "oscillator_step_model",
]


def oscillator_step_model(
    *, newton_iterations: int = 20, max_step: float = 1e-3
) -> StepModel:
    """Build the toy FMU scene: a force-driven Duffing oscillator, generalized-alpha.

    m q'' + c q' + k q + k3 q^3 = F(t), with the drive force F as the FMU input and the
    spring force k q + k3 q^3 (the reaction the support feels) among the outputs. For
    k3 = 0 it is the linear damped oscillator with a closed-form solution under
    piecewise-constant forcing, which is what the tests compare with.

    The step is the Arnold-Bruels form of Chung-Hulbert generalized-alpha; the state is
    x = (q, v, a, abar). The unknown a_{n+1} solves the equation of motion at t + h with
    CasADi's code-generable 'fast_newton' rootfinder (at most ``newton_iterations``
    iterations); res_norm is the absolute residual of the equation of motion at the
    returned iterate [N]. ``reinit`` recomputes a (and abar = a) from the equation of
    motion after a change of F or of a tunable parameter, so that a jump of the
    zero-order-held input does not cost the method its second order.

    Parameters
    ----------
    newton_iterations : int
        Maximum Newton iterations per substep (a build option: fixed in the C code).
    max_step : float
        Default FMU parameter max_step [s].

    Returns
    -------
    StepModel

    Raises
    ------
    ValueError
        If newton_iterations is not an int in [1, 1000] or max_step is not > 0.

    Examples
    --------
    >>> sm = oscillator_step_model()
    >>> (sm.nx, sm.nu, sm.np, sm.ny)
    (4, 1, 7, 4)
    """
    if isinstance(newton_iterations, bool) or not isinstance(newton_iterations, int):
        raise ValueError(
            f"newton_iterations={newton_iterations!r} must be "
            f"{NEWTON_ITERATIONS.requirement}"
        )
    newton_iterations = build_option(NEWTON_ITERATIONS, newton_iterations)
    max_step = build_option(MAX_STEP, max_step)

    inputs, parameters, outputs = _oscillator_variables()
    x = ca.SX.sym("x", 4)
    u = ca.SX.sym("u", 1)
    p = ca.SX.sym("p", len(parameters))
    t = ca.SX.sym("t")
    h = ca.SX.sym("h")
    m, c, k, k3, q0, v0, rho_inf = (p[i] for i in range(len(parameters)))
    force = u[0]

    def spring(q: ca.SX) -> ca.SX:
        return k * q + k3 * q**3

    def acceleration(q: ca.SX, v: ca.SX, f: ca.SX) -> ca.SX:
        return (f - c * v - spring(q)) / m

    def outputs_of(xs: ca.SX) -> ca.SX:
        return ca.vertcat(xs[0], xs[1], xs[2], spring(xs[0]))

    step_fn = _alpha_step_function(
        x,
        u,
        p,
        h,
        rho_inf,
        lambda a1, q1, v1: m * a1 + c * v1 + spring(q1) - force,
        ca.Function("outputs_of", [x, p], [outputs_of(x)]),
        newton_iterations,
    )
    a0 = acceleration(q0, v0, force)
    init_fn = ca.Function(
        "init", [u, p, t], [ca.vertcat(q0, v0, a0, a0)], ["u", "p", "t"], ["x0"]
    )
    output_fn = ca.Function(
        "output", [x, u, p, t], [outputs_of(x)], ["x", "u", "p", "t"], ["y"]
    )
    a_cons = acceleration(x[0], x[1], force)
    reinit_fn = ca.Function(
        "reinit",
        [x, u, p, t],
        [ca.vertcat(x[0], x[1], a_cons, a_cons)],
        ["x", "u", "p", "t"],
        ["x_new"],
    )
    return StepModel(
        name="oscillator",
        init_fn=init_fn,
        step_fn=step_fn,
        output_fn=output_fn,
        reinit_fn=reinit_fn,
        inputs=inputs,
        parameters=parameters,
        outputs=outputs,
        max_step=max_step,
        # The residual is a force [N]; 1e-9 N is far above round-off for forces
        # O(1..100) N
        # and far below anything the toy's outputs resolve.
        newton_tolerance=1e-9,
        description="Force-driven Duffing oscillator, generalized-alpha (toy scene)",
        stop_time=10.0,
        communication_step=1e-2,
        build_options=(("newton_iterations", newton_iterations),),
    )


def _oscillator_variables() -> tuple[
    tuple[Quantity, ...], tuple[Quantity, ...], tuple[Quantity, ...]
]:
    """Return the oscillator's inputs, parameters and outputs."""
    inputs = (Quantity("force", "N", "drive force on the mass", 0.0),)
    parameters = (
        Quantity("mass", "kg", "mass", 1.0, min=1e-12),
        Quantity("damping", "N.s/m", "viscous damping coefficient", 0.1, min=0.0),
        Quantity(
            "stiffness", "N/m", "linear spring stiffness", 4.0 * math.pi**2, min=0.0
        ),
        Quantity("cubic_stiffness", "N/m3", "cubic (Duffing) spring stiffness", 0.0),
        Quantity("q0", "m", "initial position", 0.1, tunable=False),
        Quantity("v0", "m/s", "initial velocity", 0.0, tunable=False),
        Quantity(
            "rho_inf",
            "1",
            "generalized-alpha spectral radius at infinity",
            0.9,
            min=0.0,
            max=1.0,
            tunable=False,
        ),
    )
    outputs = (
        Quantity("position", "m", "position of the mass"),
        Quantity("velocity", "m/s", "velocity of the mass"),
        Quantity("acceleration", "m/s2", "acceleration of the mass"),
        Quantity("spring_force", "N", "spring force on the support, k q + k3 q^3"),
    )
    return inputs, parameters, outputs


def _alpha_step_function(
    x: ca.SX,
    u: ca.SX,
    p: ca.SX,
    h: ca.SX,
    rho_inf: ca.SX,
    residual_of: Callable[[ca.SX, ca.SX, ca.SX], ca.SX],
    outputs_fn: ca.Function,
    newton_iterations: int,
) -> ca.Function:
    """Return the oscillator's generalized-alpha step function (contract: step_fn).

    [x, u, p, t, h] -> [x_next, y, res_norm]; ``residual_of(a_new, q_new, v_new)`` is
    the equation of motion at t + h [N], solved for a_new by CasADi's 'fast_newton'.
    """
    q, v, a, abar = x[0], x[1], x[2], x[3]
    from ancf_core.solvers.integrators.alpha_scheme import AlphaScheme

    scheme = AlphaScheme(rho_inf)  # a symbol: the tunable rho_inf of the FMU
    co = {k: getattr(scheme, k) for k in ("alpha_m", "alpha_f", "gamma", "beta")}
    a_new = ca.SX.sym("a_new")

    def update(a1: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
        abar1 = (
            (1.0 - co["alpha_f"]) * a1 + co["alpha_f"] * a - co["alpha_m"] * abar
        ) / (1.0 - co["alpha_m"])
        q1 = q + h * v + h**2 * ((0.5 - co["beta"]) * abar + co["beta"] * abar1)
        v1 = v + h * ((1.0 - co["gamma"]) * abar + co["gamma"] * abar1)
        return q1, v1, abar1

    q1, v1, abar1 = update(a_new)
    residual = residual_of(a_new, q1, v1)
    known = ca.vertcat(x, u, p, h)
    residual_fn = ca.Function("residual", [a_new, known], [residual])
    solver = ca.rootfinder(
        "newton",
        "fast_newton",
        residual_fn,
        # abstol: stop once the residual is at round-off of the forces involved;
        # error_on_fail False: the C code never raises, the VM must behave the same.
        {
            "max_iter": newton_iterations,
            "abstol": 1e-13,
            "abstolStep": 0.0,
            "error_on_fail": False,
        },
    )
    # The step graph is MX: a rootfinder is an MX-level call node (SX cannot embed it).
    n_p = p.size1()
    xm, um, pm = ca.MX.sym("x", 4), ca.MX.sym("u", 1), ca.MX.sym("p", n_p)
    tm, hm = ca.MX.sym("t"), ca.MX.sym("h")
    known_m = ca.vertcat(xm, um, pm, hm)
    a1 = solver(xm[2], known_m)  # predictor: the old acceleration
    sub = ca.Function("update", [a_new, known], [ca.vertcat(*update(a_new))])
    q1v1abar1 = sub(a1, known_m)
    x_next = ca.vertcat(q1v1abar1[0], q1v1abar1[1], a1, q1v1abar1[2])
    res_norm = ca.fabs(residual_fn(a1, known_m))
    return ca.Function(
        "step",
        [xm, um, pm, tm, hm],
        [x_next, outputs_fn(x_next, pm), res_norm],
        ["x", "u", "p", "t", "h"],
        ["x_next", "y", "res_norm"],
    )


def _build_oscillator(params: Mapping[str, float]) -> StepModel:
    allowed = {"newton_iterations", "max_step"}
    unknown = sorted(set(params) - allowed)
    if unknown:
        raise ValueError(
            f"scene 'oscillator' has no build option {unknown[0]!r} "
            f"(allowed: {sorted(allowed)})"
        )
    schema = {p.name: p for p in (NEWTON_ITERATIONS, MAX_STEP)}
    kwargs = {k: build_option(schema[k], v) for k, v in params.items()}
    return oscillator_step_model(**kwargs)


def _build_dc_motor(params: Mapping[str, float]) -> StepModel:
    from fmu.motor import motor_step_model

    unknown = sorted(set(params) - {"max_step"})
    if unknown:
        raise ValueError(
            f"scene 'dc_motor' has no build option {unknown[0]!r} (allowed: "
            "['max_step']; the motor's constants are FMU parameters)"
        )
    if "max_step" in params:
        return motor_step_model(max_step=build_option(MAX_STEP, params["max_step"]))
    return motor_step_model()


def _engine_builder(scene: str) -> Callable[[Mapping[str, float]], StepModel]:
    def build(params: Mapping[str, float]) -> StepModel:
        from fmu.engine_scenes import engine_step_model

        return engine_step_model(scene, params)

    return build


# The one explicit table (STYLE.md: no self-registration). ANCF scenes are added here;
# their builder (fmu.engine_scenes) imports ancf_core lazily.
_SCENES: dict[str, Callable[[Mapping[str, float]], StepModel]] = {
    "oscillator": _build_oscillator,
    "helicoseir": _engine_builder("helicoseir"),
    "rotating_strip": _engine_builder("rotating_strip"),
    "stepped_beam": _engine_builder("stepped_beam"),
    "dc_motor": _build_dc_motor,
    # the scene's own Model + fmu.scene_io's declared inputs, the compiled engine inside
    "cantilever": _engine_builder("cantilever"),
    "cantilever3d": _engine_builder("cantilever3d"),
    "pendulum": _engine_builder("pendulum"),
    "plate_strip": _engine_builder("plate_strip"),
    "plate": _engine_builder("plate"),
    "plate_weight": _engine_builder("plate_weight"),
}
# Scenes of the issue planned as FMUs; every ancf_core scene also counts as known.
_SCENES_WITHOUT_FMU: tuple[str, ...] = ()


def _known_scene_names() -> set[str]:
    names = set(_SCENES_WITHOUT_FMU)
    try:  # lazily: fmu -> ancf_core is the allowed direction, but keep fmu usable alone
        from ancf_core.scenes import SCENES
    except ImportError:
        return names
    return names | set(SCENES)


def scene_names() -> list[str]:
    """Return the names of the scenes that can be built as FMUs."""
    return sorted(_SCENES)


def step_model_for_scene(
    name: str, params: Mapping[str, float] | None = None
) -> StepModel:
    """Return the `StepModel` of a named scene with build-time parameters.

    Parameters
    ----------
    name : str
        Scene name (see `scene_names`).
    params : mapping of str to float, optional
        Build-time options of the scene (SI); unknown names raise.

    Returns
    -------
    StepModel

    Raises
    ------
    ValueError
        If the scene is unknown or has no FMU yet, or an option is not accepted.

    Examples
    --------
    >>> step_model_for_scene("oscillator", {"newton_iterations": 5}).name
    'oscillator'
    """
    if not isinstance(name, str):
        raise ValueError(f"scene name must be a str, got {name!r}")
    if name not in _SCENES:
        if name in _known_scene_names():
            raise ValueError(
                f"scene {name!r} has no FMU yet "
                f"(FMU scenes: {', '.join(scene_names())})"
            )
        raise ValueError(
            f"unknown scene {name!r} (FMU scenes: {', '.join(scene_names())})"
        )
    return _SCENES[name](dict(params or {}))
