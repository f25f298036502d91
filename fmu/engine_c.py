"""The C of an engine-backed FMU's extra source file: generated Functions, engine.c,
layout, adapter.

This module owns the text of ``sources/<model>_engine.c`` and the lines it adds to
``model_config.h``: the engine's generated Functions and ``engine.c``
(``ancf_core.solvers.engine.build.engine_source``) with every symbol prefixed by the
model identifier, the band layout, M's values and the model parameters as static const
data, and the adapter that ``fmu/templates/fmu_core.c`` calls when HAS_ENGINE is set
(engine memory, inputs into the engine's p, consistent accelerations, the substep with
the frame angle, the frame-rate jump, the torque-driven shaft). It builds no model
(`fmu.engine_scenes`, `fmu.drive_scenes`).
"""

from __future__ import annotations

import re
from typing import Any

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
