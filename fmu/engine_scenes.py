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
set. There is no formulation per scene here. It also runs the comparison with the native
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
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from fmu.build_options import BUILD_TAG, describe, parse_build_options
from fmu.scene_io import (
    SCENE_IO,
    ElementScale,
    FrameRate,
    KelvinVoigt,
    Load,
    MassScale,
    ParamInput,
    Rayleigh,
    SceneIO,
    Servo,
)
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
    max_step, rho_inf = io.max_step, 0.8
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
        if name == "max_step":
            max_step = float(value)
            if not (math.isfinite(max_step) and max_step > 0):
                raise ValueError(f"max_step={value!r} must be finite and > 0")
        elif name == "rho_inf":
            rho_inf = float(value)
            if not 0.0 <= rho_inf <= 1.0:
                raise ValueError(f"rho_inf={value!r} must be in [0, 1]")
        elif name in io.make_options:
            opts[name] = float(value)
            if not (math.isfinite(opts[name]) and opts[name] >= 0):
                raise ValueError(f"{name}={value!r} must be finite and >= 0")
        else:
            opts[name] = numeric[name].convert(value)
    return opts, max_step, rho_inf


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


def _c_array(ctype: str, name: str, values: Any, fmt=repr) -> str:
    vals = list(values)
    body = ", ".join(fmt(v) for v in vals) if vals else "0"
    return f"static const {ctype} {name}[{max(1, len(vals))}] = {{{body}}};\n"


_ENGINE_PREAMBLE = """/* ancfkit engine of FMU "{prefix}": generated Functions,
 * engine.c, layout.
 * Written by fmu/engine_scenes.py from the scene's Model; do not edit. */
#define CASADI_CODEGEN_PREFIX
#define CODEGEN_PREFIX {prefix}_eg_
#ifndef CASADI_SYMBOL_EXPORT
#if defined(__GNUC__) && !defined(_WIN32) && !defined(__CYGWIN__)
#define CASADI_SYMBOL_EXPORT __attribute__((visibility("hidden")))
#else
#define CASADI_SYMBOL_EXPORT
#endif
#endif
"""

# The adapter after engine.c (same translation unit: it uses the Engine struct and the
# static helpers eval_res, band_factor, solve_increment).
_ADAPTER = r"""
/* ---- FMU adapter ---- */
#if defined(__GNUC__) && !defined(_WIN32) && !defined(__CYGWIN__)
#define ENG_FMU_API __attribute__((visibility("hidden")))
#else
#define ENG_FMU_API
#endif
#define ENG_N {n}LL
#define ENG_NP {np}LL
#define ENG_NP_MODEL {np_model}LL
#define ENG_NC {nc}LL
#define ENG_NNZ {nnz}LL
#define ENG_KL {kl}LL
#define ENG_KU {ku}LL
#define ENG_NAUX {n_aux}
#define ENG_AUX_RATE {aux_rate}LL
#define ENG_EXTRA_BYTES {extra_bytes}
{arrays}
static long long eng_bytes(void) {{
    return 8 * ((eng_size(ENG_N, ENG_NP, ENG_NNZ, ENG_KL, ENG_KU) + 7) / 8);
}}

/* Bytes of one engine plus its scratch (error vector, parameter vector). */
ENG_FMU_API long long {prefix}_engine_size(void) {{
    return eng_bytes() + 8 * (2 * ENG_N + ENG_NP + 2) + ENG_EXTRA_BYTES;
}}

static double* eng_scratch(void* mem) {{ return (double*)((char*)mem + eng_bytes()); }}

/* Lay out the engine in mem (engine_size bytes, zeroed, 8-byte aligned). */
ENG_FMU_API void {prefix}_engine_new(void* mem) {{
    double* p = eng_scratch(mem) + 2 * ENG_N;
    Engine* e;
    long long i;
    for (i = 0; i < ENG_NP_MODEL; ++i) p[i] = ENG_P_MODEL[i];
    for (i = ENG_NP_MODEL; i < ENG_NP; ++i) p[i] = 0.0;
    e = eng_init(mem, ENG_N, ENG_NP, ENG_NNZ, ENG_KL, ENG_KU, ENG_PERM, ENG_BANDPOS,
                 ENG_COLIND, ENG_ROW, p, ENG_MVAL);
    e->info.max_iterations = {max_iterations};
    e->info.modified = {modified};
    e->info.increment_rtol = {increment_rtol};
    e->info.increment_atol = {increment_atol};
    e->info.residual_rtol = {residual_rtol};
    e->info.contraction_limit = {contraction_limit};
}}

/* The inputs and parameters of the FMU (r + VR_U: u then p) into the engine's p; the
 * kept tangent and factorization are dropped (replay from any state is
 * bit-identical). */
ENG_FMU_API void {prefix}_engine_set_inputs(void* mem, const double* up) {{
    double* p = eng_scratch(mem) + 2 * ENG_N;
    long long i;
    for (i = 0; i < ENG_NP_MODEL; ++i) p[i] = ENG_P_MODEL[i];
    for (i = 0; i < ENG_NC; ++i)
        if (ENG_C_FROM[i] >= 0) p[ENG_NP_MODEL + i] = up[ENG_C_FROM[i]];
    eng_set_parameters((Engine*)mem, p);
}}

ENG_FMU_API void {prefix}_engine_invalidate(void* mem) {{
    eng_invalidate((Engine*)mem);
}}

/* x (4n) = [q, v, a, abar]: a = abar = M^-1 f(q, v, t) (banded LU of M). Returns 0 on
 * success. */
ENG_FMU_API int {prefix}_engine_consistent(void* mem, double* x, double t) {{
    Engine* e = (Engine*)mem;
    long long k, i, n = ENG_N, ldab = e->info.ldab;
    memcpy(e->q1, x, sizeof(double) * n);
    memcpy(e->v1, x + n, sizeof(double) * n);
    memset(e->a1, 0, sizeof(double) * n);
    if (eval_res(e, t) != 0) return 1;
    memset(e->ab, 0, sizeof(double) * ldab * n);
    for (k = 0; k < ENG_NNZ; ++k) e->ab[e->bandpos[k]] += e->mval[k];
    e->info.have_lu = 0; /* ab is about to hold M, not S */
    if (band_factor(e->ab, e->piv, n, e->info.kl, e->info.ku, ldab) != 0) return 1;
    solve_increment(e); /* dq = -M^-1 r = M^-1 f */
    for (i = 0; i < n; ++i) {{
        if (!isfinite(e->dq[i])) return 1;
        x[2 * n + i] = e->dq[i];
        x[3 * n + i] = e->dq[i];
    }}
    return 0;
}}

{step}
{jump}

ENG_FMU_API long long {prefix}_engine_iterations(void* mem) {{
    return ((Engine*)mem)->info.last_iterations;
}}
"""

_CONFIG = """/* the compiled engine replaces the CasADi step (fmu/engine_scenes.py) */
#define HAS_ENGINE 1
MODEL_HIDDEN long long {p}_engine_size(void);
MODEL_HIDDEN void {p}_engine_new(void* mem);
MODEL_HIDDEN void {p}_engine_set_inputs(void* mem, const double* up);
MODEL_HIDDEN void {p}_engine_invalidate(void* mem);
MODEL_HIDDEN int {p}_engine_consistent(void* mem, double* x, double t);
MODEL_HIDDEN int {p}_engine_step(void* mem, const double* x, double t, double h,
                                 double rtol, double* x_next);
#define MODEL_ENGINE_SIZE {p}_engine_size
#define MODEL_ENGINE_NEW {p}_engine_new
#define MODEL_ENGINE_SET_INPUTS {p}_engine_set_inputs
#define MODEL_ENGINE_INVALIDATE {p}_engine_invalidate
#define MODEL_ENGINE_CONSISTENT {p}_engine_consistent
#define MODEL_ENGINE_STEP {p}_engine_step"""


_STEP = r"""/* One engine step of size h from x at t into x_next with the relative Newton increment
 * tolerance rtol; returns ENG_OK (0) or an ENG_* failure code. */
ENG_FMU_API int {prefix}_engine_step(void* mem, const double* x, double t, double h,
                                     double rtol, double* x_next) {{
    Engine* e = (Engine*)mem;
    int rc;
    e->info.increment_rtol = rtol;
    rc = eng_step(e, x, t, h, x_next, eng_scratch(mem));
#if ENG_NAUX
    /* the frame angle: the integral of the held rate, exact */
    x_next[4 * ENG_N] = x[4 * ENG_N] + h * eng_scratch(mem)[2 * ENG_N + ENG_NP_MODEL + ENG_AUX_RATE];
#endif
    return rc;
}}
"""

# The torque-driven variant's substep (fmu.engine_scenes.drive_step_model): the shaft
# speed w = x[4n + 1] and its angle x[4n] are states; staggered shaft update, the
# inertial velocity kept, a = abar = M^-1 f at the new rate, then the engine step.
_TORQUE_STEP = r"""
static double eng_tq_eval(void* mem, const double* x, double t, const double* p, int* rc) {{
    char* base = (char*)eng_scratch(mem) + 8 * (2 * ENG_N + ENG_NP + 2 + 4 * ENG_N + 2);
    casadi_int na, nr, ni, nw;
    const casadi_real** arg;
    casadi_real** res;
    casadi_int* iw;
    casadi_real* wk;
    double out = 0.0;
    eng_torque_work(&na, &nr, &ni, &nw);
    arg = (const casadi_real**)base;
    res = (casadi_real**)(base + sizeof(void*) * (na + 1));
    iw = (casadi_int*)(base + sizeof(void*) * (na + nr + 2));
    wk = (casadi_real*)((char*)iw + 8 * ((sizeof(casadi_int) * (ni + 1) + 7) / 8));
    arg[0] = x;
    arg[1] = &t;
    arg[2] = p;
    res[0] = &out;
    *rc = eng_torque(arg, res, iw, wk, 0);
    return out;
}}

ENG_FMU_API int {prefix}_engine_step(void* mem, const double* x, double t, double h,
                                     double rtol, double* x_next) {{
    Engine* e = (Engine*)mem;
    double* scr = eng_scratch(mem);
    double* p = scr + 2 * ENG_N;
    double* xm = p + ENG_NP + 2;
    long long i, k;
    int rc = 0;
    double w = x[4 * ENG_N + 1], tau, w1, dw;
    p[ENG_NP_MODEL + ENG_TQ_RATE] = w;
    tau = eng_tq_eval(mem, x, t, p, &rc);
    if (rc != 0 || !isfinite(tau)) return 90;
    w1 = w + h * (p[ENG_NP_MODEL + ENG_TQ_TORQUE] - tau) / p[ENG_NP_MODEL + ENG_TQ_INERTIA];
    if (!isfinite(w1)) return 90;
    dw = w1 - w;
    memcpy(xm, x, sizeof(double) * (4 * ENG_N + 2));
    for (i = 0; i < ENG_N; ++i) {{
        double s = ENG_J0[i];
        for (k = ENG_JP[i]; k < ENG_JP[i + 1]; ++k) s += ENG_JV[k] * x[ENG_JI[k]];
        xm[ENG_N + i] -= dw * s;
    }}
    p[ENG_NP_MODEL + ENG_TQ_RATE] = w1;
    eng_set_parameters(e, p);
    if ({prefix}_engine_consistent(mem, xm, t) != 0) return 90;
    e->info.increment_rtol = rtol;
    rc = eng_step(e, xm, t, h, x_next, scr);
    x_next[4 * ENG_N] = x[4 * ENG_N] + h * w1;
    x_next[4 * ENG_N + 1] = w1;
    return rc;
}}
"""

_JUMP = r"""
/* A jump of the frame rate (input up[ENG_JUMP_UP]) keeps the inertial velocity of the
 * free coordinates: v -= (w_new - w_old) (J q + j0), J = e_z x (.) on the nodal vectors. */
ENG_FMU_API void {prefix}_engine_jump(void* mem, double* x, const double* up_old,
                                      const double* up_new) {{
    long long i, k;
    double dw = up_new[ENG_JUMP_UP] - up_old[ENG_JUMP_UP];
    (void)mem;
    if (dw == 0.0) return;
    for (i = 0; i < ENG_N; ++i) {{
        double s = ENG_J0[i];
        for (k = ENG_JP[i]; k < ENG_JP[i + 1]; ++k) s += ENG_JV[k] * x[ENG_JI[k]];
        x[ENG_N + i] -= dw * s;
    }}
}}
"""

_TQ_BYTES = r"""
/* 8-byte words of the torque Function's work arrays (after the engine's scratch) */
static long long eng_torque_bytes(void) {
    casadi_int na, nr, ni, nw;
    eng_torque_work(&na, &nr, &ni, &nw);
    return (long long)(na + nr + 2) + ((long long)sizeof(casadi_int) * (ni + 1) + 7) / 8 +
           (long long)(nw + 1) + 8;
}
"""

_CONFIG_JUMP = """
MODEL_HIDDEN void {p}_engine_jump(void* mem, double* x, const double* up_old,
                                  const double* up_new);
#define MODEL_ENGINE_JUMP {p}_engine_jump"""


def _engine_c(
    prefix: str, fns, layout, p_model, c_from, newton, *, n_aux: int = 0,
    aux_rate: int | None = None, jump=None, extra_functions=(), torque=None,
) -> str:
    from ancf_core.solvers.engine.build import engine_source

    src = engine_source(fns, tuple(extra_functions)).decode()
    # every engine symbol (generated Functions, engine.c's API) gets the model prefix,
    # so that several FMUs in one process never clash, also in an importer's build
    src = re.sub(r"\beng_", f"{prefix}_eng_", src)
    idx = lambda v: f"{int(v)}LL"  # noqa: E731
    arrays = "".join(
        [
            _c_array("casadi_int", "ENG_PERM", layout.perm, idx),
            _c_array("casadi_int", "ENG_BANDPOS", layout.bandpos, idx),
            _c_array("casadi_int", "ENG_COLIND", layout.colind, idx),
            _c_array("casadi_int", "ENG_ROW", layout.row, idx),
            _c_array("double", "ENG_MVAL", fns.mass_values, lambda v: repr(float(v))),
            _c_array("double", "ENG_P_MODEL", p_model, lambda v: repr(float(v))),
            _c_array("int", "ENG_C_FROM", c_from, lambda v: str(int(v))),
        ]
    )
    jump_c = ""
    if jump is not None:
        J, j0, up_index = jump
        arrays += "".join([
            f"#define ENG_JUMP_UP {int(up_index)}\n",
            _c_array("long long", "ENG_JP", J.indptr, idx),
            _c_array("long long", "ENG_JI", J.indices, idx),
            _c_array("double", "ENG_JV", J.data, lambda v: repr(float(v))),
            _c_array("double", "ENG_J0", j0, lambda v: repr(float(v))),
        ])
        if up_index >= 0:
            jump_c = _JUMP.format(prefix=prefix)
    extra_bytes = "0"
    if torque is not None:
        i_rate, i_torque, i_inertia = torque
        arrays += (f"#define ENG_TQ_RATE {int(i_rate)}LL\n"
                   f"#define ENG_TQ_TORQUE {int(i_torque)}LL\n"
                   f"#define ENG_TQ_INERTIA {int(i_inertia)}LL\n")
        extra_bytes = ("(8 * (4 * ENG_N + 2) + 8 * eng_torque_bytes())")
        arrays += _TQ_BYTES
    step = (_TORQUE_STEP if torque is not None else _STEP).format(prefix=prefix)
    adapter = _ADAPTER.format(
        prefix=prefix,
        n=fns.n,
        np=fns.n_p,
        np_model=len(p_model),
        nc=len(c_from),
        nnz=layout.nnz,
        kl=layout.kl,
        ku=layout.ku,
        arrays=arrays,
        max_iterations=int(newton.max_iterations),
        modified=1 if newton.modified else 0,
        increment_rtol=repr(float(newton.increment_rtol)),
        increment_atol=repr(float(newton.increment_atol)),
        residual_rtol=repr(float(newton.residual_rtol)),
        contraction_limit=repr(float(newton.contraction_limit)),
        n_aux=int(n_aux),
        aux_rate=int(aux_rate or 0),
        jump=jump_c,
        step=step,
        extra_bytes=extra_bytes,
    )
    adapter = re.sub(r"\beng_", f"{prefix}_eng_", adapter)
    return _ENGINE_PREAMBLE.format(prefix=prefix) + src + adapter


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
        return drive_step_model(scene, options)
    es, max_step, rho_inf = build_engine_scene(scene, options)
    io, model, system = es.io, es.system.model, es.system
    spec = get_scene(scene)
    defaults = spec.resolve(
        {k: v for k, v in es.options.items() if k not in io.make_options}
    )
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
    outputs = tuple(
        Quantity(o.name, _fmi_unit(o.unit), o.long_name) for o in es.outputs
    )
    fns = build_engine_functions(system, AlphaScheme(rho_inf))
    layout = band_layout(fns.pattern)
    n = fns.n
    q0, v0 = es.sm.initial_state or model.initial_state()
    free, fixed = model.elim.free, model.elim.fixed
    x = ca.MX.sym("x", 4 * n)
    u = ca.MX.sym("u", len(inputs))
    p = ca.MX.sym("p", len(params))
    t, h = ca.MX.sym("t"), ca.MX.sym("h")
    y = ca.DM(es.y_ref) + ca.mtimes(
        ca.DM(es.G[:, free]), x[:n] - ca.DM(model.q_ref[free])
    )
    if fixed.size and np.any(es.G[:, fixed]) and model.elim.has_motion:
        # outputs that read prescribed coordinates (a driven attachment) follow d(t)
        d = model.elim.prescribed_fn(t)[0]
        y = y + ca.mtimes(ca.DM(es.G[:, fixed]), d)
    output_fn = ca.Function("output", [x, u, p, t], [y], ["x", "u", "p", "t"], ["y"])
    x0 = ca.vertcat(ca.DM(q0), ca.DM(v0), ca.DM.zeros(2 * n))
    init_fn = ca.Function("init", [u, p, t], [x0], ["u", "p", "t"], ["x0"])
    step_fn = ca.Function(
        "step",
        [x, u, p, t, h],
        [x, output_fn(x, u, p, t + h), ca.MX(math.inf), ca.MX(0.0)],
        ["x", "u", "p", "t", "h"],
        ["x_next", "y", "res_norm", "res_floor"],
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
        description=describe(
            text.replace('"', "'").replace("<", " ").replace("&", "and"), build_opts
        ),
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



# ------------------------------------------------------------------ drive scenes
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


def _drive_options(
    scene: str, io: SceneIO, options: Mapping[str, float]
) -> tuple[dict[str, Any], dict[str, float], float, float]:
    from ancf_core.scenes import get_scene

    spec = get_scene(scene)
    numeric = {p.name: p for p in spec.parameters if p.kind != "str"}
    torque_opts = {"torque_input", io.torque.inertia.name} if io.torque else set()
    allowed = sorted(
        (set(numeric) - set(io.fixed) - {"t_end"})
        | {"max_step", "rho_inf"}
        | set(io.check_options)
        | torque_opts
    )
    opts: dict[str, Any] = dict(io.build)
    check = {k: float(d) for k, (_, d) in io.check_options.items()}
    max_step, rho_inf = io.max_step, 0.8
    for name, value in options.items():
        if name not in allowed:
            raise ValueError(
                f"scene {scene!r} has no build option {name!r} "
                f"(allowed: {', '.join(allowed)})"
            )
        if name == "max_step":
            max_step = float(value)
            if not (math.isfinite(max_step) and max_step > 0):
                raise ValueError(f"max_step={value!r} must be finite and > 0")
        elif name == "rho_inf":
            rho_inf = float(value)
            if not 0.0 <= rho_inf <= 1.0:
                raise ValueError(f"rho_inf={value!r} must be in [0, 1]")
        elif name == "torque_input":
            if float(value) not in (0.0, 1.0):
                raise ValueError(f"torque_input={value!r} must be 0 or 1")
            check[name] = float(value)
        elif name in torque_opts:
            check[name] = float(value)
            if not (math.isfinite(check[name]) and check[name] > 0):
                raise ValueError(f"{name}={value!r} must be finite and > 0")
        elif name in io.check_options:
            check[name] = float(value)
            if not math.isfinite(check[name]):
                raise ValueError(f"{name}={value!r} must be finite")
        else:
            opts[name] = numeric[name].convert(value)
    return opts, check, max_step, rho_inf


def build_drive_scene(
    scene: str, options: Mapping[str, float] | None = None
) -> tuple[DriveScene, float, float]:
    """Return the drive scene's input-driven system (see `fmu.scene_io`), max_step
    and rho_inf."""
    from ancf_core.model.inputs import (
        InputDrivenSystem,
        frame_rate_term,
        kelvin_voigt_term,
        load_columns_of,
        rayleigh_term,
    )
    from ancf_core.model.rotating_frame import RotatingFrameForces
    from ancf_core.scenes import get_scene

    io = SCENE_IO[scene]
    opts, check, max_step, rho_inf = _drive_options(scene, io, dict(options or {}))
    spec = get_scene(scene)
    pnames = {p.name for p in spec.parameters}
    fixed_params = {k: v for k, v in io.fixed.items() if k in pnames}
    keywords = {k: v for k, v in io.fixed.items() if k not in pnames}
    made: dict[tuple, Any] = {}

    def make(values: Mapping[str, float]):
        key = tuple(sorted(values.items()))
        if key not in made:
            made[key] = spec.make({**opts, **fixed_params, **values}, **keywords)
        return made[key]

    torque = io.torque if check.get("torque_input", 0.0) else None
    variables = io.variables + ((torque.torque, torque.inertia) if torque else ())
    names = [v.name for v in variables]
    var = {v.name: v for v in variables}
    load_vars = [r.var for r in io.roles if isinstance(r, Load)]
    model, cols = load_columns_of(
        lambda vals: make(vals).model, [var[n].param for n in load_vars], full=True
    )
    sm = make({var[n].param: 0.0 for n in load_vars})
    resolved = spec.resolve(opts)
    starts: dict[str, float] = {}
    for v in variables:
        if v.param.startswith("info:"):
            starts[v.name] = float(sm.info[v.param[5:]])
        elif v.param:
            starts[v.name] = float(resolved[v.param])
        else:
            starts[v.name] = float(v.start or 0.0)
    L_full = np.zeros((model.elim.n, len(names)))
    for k, n in enumerate(load_vars):
        L_full[:, names.index(n)] = cols[:, k]
    ix = names.index

    def ratio(name: str):
        i, ref = ix(name), starts[name]
        return lambda c: c[i] / ref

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

    terms, rate, servo = [], None, None
    for r in io.roles:
        if isinstance(r, FrameRate):
            frames = [f for f in model.extra_forces if isinstance(f, RotatingFrameForces)]
            if len(frames) != 1:
                raise ValueError(f"scene {scene!r}: FrameRate needs one rotating frame")
            fr = frames[0]
            rate = ix(r.var)
            terms.append(frame_rate_term(fr.mesh, fr.M_full, fr.axis, rate, mass_factor))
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
    from ancf_core.model.inputs import axis_cross_matrix
    from ancf_core.scenes import get_scene
    from ancf_core.solvers.engine.build import band_layout, build_engine_functions
    from ancf_core.solvers.engine.integrator import ENGINE_NEWTON
    from ancf_core.solvers.integrators.alpha_scheme import AlphaScheme

    ds, max_step, rho_inf = build_drive_scene(scene, options)
    io, system, model = ds.io, ds.system, ds.system.model
    torque = ds.torque
    inputs, params = [], []
    for v in ds.variables:
        if torque and v.name == torque.rate:
            continue  # a state of the torque-driven variant
        kw = {"min": v.min, "max": v.max}
        q = Quantity(v.name, v.unit, v.description, ds.starts[v.name],
                     **{k: x for k, x in kw.items() if x is not None})
        (params if v.tunable else inputs).append(q)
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
    output_fn = ca.Function("output", [x, u, p, t], [y], ["x", "u", "p", "t"], ["y"])
    x0 = ca.vertcat(ca.DM(q0), ca.DM(v0), ca.DM.zeros(2 * n + n_aux))
    init_fn = ca.Function("init", [u, p, t], [x0], ["u", "p", "t"], ["x0"])
    step_fn = ca.Function(
        "step",
        [x, u, p, t, h],
        [x, output_fn(x, u, p, t + h), ca.MX(math.inf), ca.MX(0.0)],
        ["x", "u", "p", "t", "h"],
        ["x_next", "y", "res_norm", "res_floor"],
    )
    jump, extra_functions = None, ()
    if ds.rate is not None:
        # v_rel -= dw (e_z x e) on the free coordinates: the inertial velocity is kept
        elim = model.elim
        J = axis_cross_matrix(model.mesh)
        ref = np.zeros(elim.n)
        ref[elim.fixed] = elim.fixed_reference
        Jf = J[elim.free]
        rate_up = -1 if torque else up_names.index(ds.variables[ds.rate].name)
        jump = (Jf[:, elim.free].tocsr(), np.asarray(Jf @ ref).ravel(), rate_up)
    torque_idx = None
    if torque:
        # T_chain(x, t, [p_model; c]) for the adapter's staggered shaft
        xs, ts = ca.MX.sym("x", 4 * n + 2), ca.MX.sym("t")
        pc = ca.MX.sym("p", fns.n_p)
        n_pm = fns.n_p - len(ds.variables)
        chain = next(o for o in io.outputs if o.kind == "axial_torque")
        tq = _drive_outputs(ds, xs, pc[n_pm:], ts, (chain,))
        extra_functions = (ca.Function("eng_torque", [xs, ts, pc], [tq]),)
        names = [v.name for v in ds.variables]
        torque_idx = (names.index(torque.rate), names.index(torque.torque.name),
                      names.index(torque.inertia.name))
    build_opts = {k: float(v) for k, v in ds.options.items() if not isinstance(v, str)}
    build_opts.update(ds.check)
    build_opts.update(max_step=max_step, rho_inf=rho_inf)
    spec = get_scene(scene)
    name = f"{scene}_torque" if torque else scene
    text = (f"{io.description}{', torque input' if torque else ''}, {model.n_dof} "
            f"free coordinates, compiled engine (drive-scene: {spec.description})")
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
        description=describe(
            text.replace('"', "'").replace("<", " ").replace("&", "and"), build_opts
        ),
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
