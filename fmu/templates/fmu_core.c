/* ancfkit FMU core: instance, variables, doStep, FMU state, directional derivatives.
 * Shared by fmi2_api.c and fmi3_api.c; see fmu_core.h for the contract.
 *
 * Behaviour (mirrored in Python by fmu/reference.py):
 * - All state lives in the instance (several instances per process); the CasADi work arrays
 *   are allocated per instance. The serializable part is the plain struct Snapshot (only
 *   8-byte members, no pointers, no padding), so get/set/serialize of the FMU state is a
 *   memcpy and replays bit-identically. A restored state is checked first: its magic, size,
 *   GUID, mode, flags, integer parameters within their ranges and every double finite
 *   (NaN time or absurd counters are refused).
 * - doStep integrates [t, t + H] with n = ceil(H / max_step - 1e-9) equal substeps. A substep
 *   is accepted if every entry of x_next and y is finite and res_norm <= newton_tolerance
 *   or res_norm <= res_floor (the residual's round-off floor, below which no Newton
 *   iteration can push it: the acceptance of ancf_core's Python integrator).
 *   A rejected substep is replaced by two of half the size, recursively, at most
 *   max_substep_halvings times. One doStep evaluates the step function at most max_substeps
 *   times (accepted and rejected substeps): if n alone exceeds it, nothing is computed.
 *   On any failure the instance keeps the last accepted state, reports Terminated = true
 *   and LastSuccessfulTime = the time reached, logs the reason and returns Discard.
 * - Inputs are held constant over a communication step. If an input or a parameter differs
 *   (bitwise) from the values of the previous communication step, reinit makes the state
 *   consistent again at the start of the step.
 * - A rejected call (wrong mode, unknown value reference, NaN or out-of-range value, fixed
 *   parameter after initialization) logs the reason, returns Error and changes nothing.
 * - Communication points are compared with the tolerance 1e-9 * max(1, |t|) s: far above the
 *   round-off an importer accumulates with t += h, far below any sensible step.
 */
#include "fmu_core.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

/* HAS_ENGINE (model_config.h of fmu/engine_scenes.py): the substep is the compiled engine
 * (engine.c: modified Newton, banded LU kept across substeps and doSteps in the instance)
 * instead of the CasADi step; its kept tangent and factorization are dropped whenever the
 * inputs or parameters change and when an FMU state is got or set, so that a replay from
 * any state is bit-identical. */
#ifndef HAS_ENGINE
#define HAS_ENGINE 0
#endif

#define STATE_MAGIC 0x32554d4643464e41LL /* "ANCFCFMU2" little endian, version 2 */
#define GUID_BYTES 48
#define TIME_RTOL 1e-9

/* The serializable state. Only 8-byte members: no padding, so memcpy is a bit-exact copy. */
typedef struct {
    long long magic;
    long long size;
    char guid[GUID_BYTES];
    long long mode;
    long long terminated;
    long long outputs_valid;
    long long stop_time_defined;
    long long ints[N_INT];
    double time;
    double start_time;
    double stop_time;
    double last_successful_time;
    double x[NX];
    double r[N_REAL];
    /* u and p as used by the last init / reinit (+1: no zero-length arrays) */
    double last_up[NU + NP + 1];
} Snapshot;

struct Instance {
    Snapshot s;
    CoreHost host;
    char* name;
    int logging_on;
    int category_on[N_CATEGORIES];
    /* CasADi work arrays, sized for the largest of the functions */
    const casadi_real** arg;
    casadi_real** res;
    casadi_int* iw;
    casadi_real* w;
    double x_trial[NX];
    double y_trial[NY];
    double dx_seed[NX];
    double du_seed[NU + 1];
    double res_norm;
    double res_floor;
    long long evaluations; /* step evaluations in the current doStep */
    void* engine;          /* HAS_ENGINE: the engine's memory (MODEL_ENGINE_SIZE bytes) */
};

/* ---------------------------------------------------------------- logging */

static int category_index(const char* category) {
    int i;
    for (i = 0; i < N_CATEGORIES; ++i)
        if (strcmp(category, CATEGORY_NAME[i]) == 0) return i;
    return -1;
}

/* Errors, discards and warnings are always logged; info messages only when debug logging is on
 * for their category. The message is formatted here and passed without format arguments, and
 * any '%' is replaced, so that importers that printf the message and those that do not agree. */
void core_log(Instance* c, int status, const char* category, const char* fmt, ...) {
    char buf[1024];
    va_list ap;
    char* p;
    int i;
    if (c == NULL || c->host.log == NULL || c->host.logger == NULL) return;
    if (status == CORE_OK) {
        i = category_index(category);
        if (!c->logging_on || i < 0 || !c->category_on[i]) return;
    }
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    for (p = buf; *p; ++p)
        if (*p == '%') *p = '?';
    c->host.log(&c->host, c->name, status, category, buf);
}

static const char* mode_name(long long mode) {
    switch (mode) {
        case MODE_INSTANTIATED: return "instantiated";
        case MODE_INITIALIZATION: return "initializationMode";
        case MODE_STEP_COMPLETE: return "stepMode";
        case MODE_STEP_FAILED: return "stepFailed";
        case MODE_TERMINATED: return "terminated";
        default: return "unknown";
    }
}

int core_allowed(Instance* c, const char* function, int mask) {
    if (c == NULL) return 0;
    if (!(mask & (1 << c->s.mode))) {
        CORE_LOG_ERROR(c, "%s: not allowed in state %s", function, mode_name(c->s.mode));
        return 0;
    }
    return 1;
}

long long core_mode(const Instance* c) { return c->s.mode; }

/* ---------------------------------------------------------------- CasADi calls */

static int all_finite(const double* v, int n) {
    int i;
    for (i = 0; i < n; ++i)
        if (!isfinite(v[i])) return 0;
    return 1;
}

static int eval_init(Instance* c, double* x_out) {
    c->arg[0] = c->s.r + VR_U;
    c->arg[1] = c->s.r + VR_P;
    c->arg[2] = &c->s.time;
    c->res[0] = x_out;
    if (MODEL_INIT(c->arg, c->res, c->iw, c->w, 0) != 0) return 0;
#if HAS_ENGINE
    /* init gives q0, v0; the engine the consistent accelerations a = abar = M^-1 f */
    MODEL_ENGINE_SET_INPUTS(c->engine, c->s.r + VR_U);
    if (MODEL_ENGINE_CONSISTENT(c->engine, x_out, c->s.time) != 0) return 0;
#endif
    return all_finite(x_out, NX);
}

static int eval_output(Instance* c) {
    c->arg[0] = c->s.x;
    c->arg[1] = c->s.r + VR_U;
    c->arg[2] = c->s.r + VR_P;
    c->arg[3] = &c->s.time;
    c->res[0] = c->y_trial;
    if (MODEL_OUTPUT(c->arg, c->res, c->iw, c->w, 0) != 0) return 0;
    memcpy(c->s.r + VR_Y, c->y_trial, sizeof(double) * NY);
    c->s.outputs_valid = 1;
    return 1;
}

/* The one call a future time-step engine replaces: x_trial, y_trial, res_norm, res_floor
 * from the state at t and a step h. */
static int eval_step(Instance* c, double t, double h) {
#if HAS_ENGINE
    double t1 = t + h;
    int rc;
    c->evaluations += 1;
    rc = MODEL_ENGINE_STEP(c->engine, c->s.x, t, h, c->s.r[VR_NEWTON_TOLERANCE], c->x_trial);
    /* res_norm: the engine's failure code for the log (0: converged) */
    c->res_norm = (double)rc;
    c->res_floor = 0.0;
    if (rc != 0 || !all_finite(c->x_trial, NX)) return 0;
    c->arg[0] = c->x_trial;
    c->arg[1] = c->s.r + VR_U;
    c->arg[2] = c->s.r + VR_P;
    c->arg[3] = &t1;
    c->res[0] = c->y_trial;
    if (MODEL_OUTPUT(c->arg, c->res, c->iw, c->w, 0) != 0) return 0;
    return all_finite(c->y_trial, NY);
#else
    c->arg[0] = c->s.x;
    c->arg[1] = c->s.r + VR_U;
    c->arg[2] = c->s.r + VR_P;
    c->arg[3] = &t;
    c->arg[4] = &h;
    c->res[0] = c->x_trial;
    c->res[1] = c->y_trial;
    c->res[2] = &c->res_norm;
    c->res[3] = &c->res_floor;
    c->evaluations += 1;
    if (MODEL_STEP(c->arg, c->res, c->iw, c->w, 0) != 0) return 0;
    /* the same test as fmu/reference.py; a NaN floor compares false */
    return all_finite(c->x_trial, NX) && all_finite(c->y_trial, NY) && isfinite(c->res_norm) &&
           (c->res_norm <= c->s.r[VR_NEWTON_TOLERANCE] || c->res_norm <= c->res_floor);
#endif
}

static int eval_reinit(Instance* c) {
#if HAS_ENGINE
    memcpy(c->x_trial, c->s.x, sizeof(double) * NX);
#ifdef MODEL_ENGINE_JUMP
    /* a jump of a frame rate: the inertial velocity kept (fmu/engine_scenes.py) */
    MODEL_ENGINE_JUMP(c->engine, c->x_trial, c->s.last_up, c->s.r + VR_U);
#endif
    MODEL_ENGINE_SET_INPUTS(c->engine, c->s.r + VR_U);
    if (MODEL_ENGINE_CONSISTENT(c->engine, c->x_trial, c->s.time) != 0 ||
        !all_finite(c->x_trial, NX))
        return 0;
    memcpy(c->s.x, c->x_trial, sizeof(double) * NX);
#elif HAS_REINIT
    c->arg[0] = c->s.x;
    c->arg[1] = c->s.r + VR_U;
    c->arg[2] = c->s.r + VR_P;
    c->arg[3] = &c->s.time;
    c->res[0] = c->x_trial;
    if (MODEL_REINIT(c->arg, c->res, c->iw, c->w, 0) != 0 || !all_finite(c->x_trial, NX)) return 0;
    memcpy(c->s.x, c->x_trial, sizeof(double) * NX);
#endif
    memcpy(c->s.last_up, c->s.r + VR_U, sizeof(double) * (NU + NP));
    return 1;
}

/* dy = d(output)/dx dx + d(output)/du du at the current state, u, p and t. */
static int eval_output_fwd(Instance* c, double* dy) {
    c->arg[0] = c->s.x;
    c->arg[1] = c->s.r + VR_U;
    c->arg[2] = c->s.r + VR_P;
    c->arg[3] = &c->s.time;
    c->arg[4] = c->dx_seed;
    c->arg[5] = c->du_seed;
    c->res[0] = dy;
    return MODEL_OUTPUT_FWD(c->arg, c->res, c->iw, c->w, 0) == 0;
}

/* ---------------------------------------------------------------- instance life cycle */

static void set_start_values(Instance* c) {
    memset(&c->s, 0, sizeof(Snapshot));
    c->s.magic = STATE_MAGIC;
    c->s.size = (long long)sizeof(Snapshot);
    strncpy(c->s.guid, MODEL_GUID, GUID_BYTES - 1);
    c->s.mode = MODE_INSTANTIATED;
    memcpy(c->s.ints, INT_START, sizeof(long long) * N_INT);
    memcpy(c->s.r, REAL_START, sizeof(double) * N_REAL);
}

static void* alloc_zero(const CoreHost* host, size_t n, size_t size) {
    void* p;
    if (n == 0) n = 1;
    p = host->alloc(n, size);
    if (p) memset(p, 0, n * size);
    return p;
}

void core_free(Instance* c) {
    void (*free_fn)(void*);
    if (c == NULL) return;
    free_fn = c->host.free;
    if (free_fn == NULL) return;
    if (c->arg) free_fn((void*)c->arg);
    if (c->res) free_fn(c->res);
    if (c->iw) free_fn(c->iw);
    if (c->w) free_fn(c->w);
    if (c->engine) free_fn(c->engine);
    if (c->name) free_fn(c->name);
    free_fn(c);
}

static void work_size(casadi_int* arg, casadi_int* res, casadi_int* iw, casadi_int* w,
                      int (*work)(casadi_int*, casadi_int*, casadi_int*, casadi_int*)) {
    casadi_int a = 0, r = 0, i = 0, v = 0;
    work(&a, &r, &i, &v);
    if (a > *arg) *arg = a;
    if (r > *res) *res = r;
    if (i > *iw) *iw = i;
    if (v > *w) *w = v;
}

Instance* core_new(const CoreHost* host, const char* name, int logging_on) {
    Instance* c;
    casadi_int n_arg = 6, n_res = 4, n_iw = 0, n_w = 0;
    int i;
    if (host == NULL || host->alloc == NULL || host->free == NULL) return NULL;
    if (name == NULL) name = "";
    c = (Instance*)alloc_zero(host, 1, sizeof(Instance));
    if (c == NULL) return NULL;
    c->host = *host;
    c->name = (char*)alloc_zero(host, strlen(name) + 1, 1);
    if (c->name) strcpy(c->name, name);
    c->logging_on = logging_on ? 1 : 0;
    for (i = 0; i < N_CATEGORIES; ++i) c->category_on[i] = 1;
    work_size(&n_arg, &n_res, &n_iw, &n_w, MODEL_INIT_WORK);
    work_size(&n_arg, &n_res, &n_iw, &n_w, MODEL_STEP_WORK);
    work_size(&n_arg, &n_res, &n_iw, &n_w, MODEL_OUTPUT_WORK);
    work_size(&n_arg, &n_res, &n_iw, &n_w, MODEL_OUTPUT_FWD_WORK);
#if HAS_REINIT
    work_size(&n_arg, &n_res, &n_iw, &n_w, MODEL_REINIT_WORK);
#endif
    c->arg = (const casadi_real**)alloc_zero(host, (size_t)n_arg, sizeof(casadi_real*));
    c->res = (casadi_real**)alloc_zero(host, (size_t)n_res, sizeof(casadi_real*));
    c->iw = (casadi_int*)alloc_zero(host, (size_t)n_iw, sizeof(casadi_int));
    c->w = (casadi_real*)alloc_zero(host, (size_t)n_w, sizeof(casadi_real));
    if (c->name == NULL || c->arg == NULL || c->res == NULL || c->iw == NULL || c->w == NULL) {
        core_free(c);
        return NULL;
    }
#if HAS_ENGINE
    c->engine = alloc_zero(host, (size_t)MODEL_ENGINE_SIZE(), 1);
    if (c->engine == NULL) {
        core_free(c);
        return NULL;
    }
    MODEL_ENGINE_NEW(c->engine);
#endif
    set_start_values(c);
    return c;
}

int core_set_debug_logging(Instance* c, const char* function, int on, size_t n,
                           const char* const categories[]) {
    size_t k;
    int i, flags[N_CATEGORIES];
    if (n > 0 && categories == NULL) {
        CORE_LOG_ERROR(c, "%s: categories is NULL", function);
        return CORE_ERROR;
    }
    for (i = 0; i < N_CATEGORIES; ++i) flags[i] = n == 0 ? 1 : 0;
    for (k = 0; k < n; ++k) {
        i = categories[k] ? category_index(categories[k]) : -1;
        if (i < 0) {
            CORE_LOG_ERROR(c, "%s: unknown log category '%s'", function,
                           categories[k] ? categories[k] : "(null)");
            return CORE_ERROR;
        }
        flags[i] = 1;
    }
    c->logging_on = on ? 1 : 0;
    memcpy(c->category_on, flags, sizeof flags);
    return CORE_OK;
}

int core_setup_experiment(Instance* c, const char* function, double start_time,
                          int stop_time_defined, double stop_time) {
    if (!isfinite(start_time)) {
        CORE_LOG_ERROR(c, "%s: startTime = %g is not finite", function, start_time);
        return CORE_ERROR;
    }
    if (stop_time_defined && !(isfinite(stop_time) && stop_time >= start_time)) {
        CORE_LOG_ERROR(c, "%s: stopTime = %.17g is not finite or < startTime = %.17g", function,
                       stop_time, start_time);
        return CORE_ERROR;
    }
    c->s.start_time = start_time;
    c->s.time = start_time;
    c->s.stop_time_defined = stop_time_defined ? 1 : 0;
    c->s.stop_time = stop_time_defined ? stop_time : 0.0;
    return CORE_OK;
}

int core_enter_initialization(Instance* c, const char* function) {
    (void)function;
    c->s.time = c->s.start_time;
    c->s.mode = MODE_INITIALIZATION;
    c->s.outputs_valid = 0;
    return CORE_OK;
}

int core_exit_initialization(Instance* c, const char* function) {
    if (!eval_init(c, c->s.x)) {
        CORE_LOG_ERROR(c, "%s: init gave a non-finite state at t = %.17g", function, c->s.time);
        return CORE_ERROR;
    }
    memcpy(c->s.last_up, c->s.r + VR_U, sizeof(double) * (NU + NP));
    if (!eval_output(c) || !all_finite(c->s.r + VR_Y, NY)) {
        CORE_LOG_ERROR(c, "%s: outputs are not finite at t = %.17g", function, c->s.time);
        return CORE_ERROR;
    }
    c->s.last_successful_time = c->s.time;
    c->s.mode = MODE_STEP_COMPLETE;
    return CORE_OK;
}

int core_terminate(Instance* c, const char* function) {
    (void)function;
    c->s.mode = MODE_TERMINATED;
    return CORE_OK;
}

int core_reset(Instance* c, const char* function) {
    (void)function;
    set_start_values(c);
#if HAS_ENGINE
    MODEL_ENGINE_INVALIDATE(c->engine);
#endif
    return CORE_OK;
}

/* ---------------------------------------------------------------- get / set */

static int check_vrs(Instance* c, const char* function, const unsigned int vr[], size_t n,
                     const void* value, unsigned int lo, unsigned int hi) {
    size_t k;
    if (n > 0 && (vr == NULL || value == NULL)) {
        CORE_LOG_ERROR(c, "%s: vr or value is NULL", function);
        return 0;
    }
    for (k = 0; k < n; ++k) {
        if (vr[k] < lo || vr[k] >= hi) {
            CORE_LOG_ERROR(c, "%s: unknown value reference %u", function, vr[k]);
            return 0;
        }
    }
    return 1;
}

int core_no_variables(Instance* c, const char* function, const unsigned int vr[], size_t n,
                      const void* value) {
    return check_vrs(c, function, vr, n, value, 0, 0) ? CORE_OK : CORE_ERROR;
}

static int is_time_vr(unsigned int vr) {
#if HAS_TIME_VARIABLE
    return vr == VR_TIME;
#else
    (void)vr;
    return 0;
#endif
}

static int is_state_vr(unsigned int vr) { return vr >= VR_X0 && vr < VR_X0 + NX; }

/* Known Float64 value references; read_only admits the state and time (get only). */
static int check_real_vrs(Instance* c, const char* function, const unsigned int vr[], size_t n,
                          const void* value, int read_only) {
    size_t k;
    if (n > 0 && (vr == NULL || value == NULL)) {
        CORE_LOG_ERROR(c, "%s: vr or value is NULL", function);
        return 0;
    }
    for (k = 0; k < n; ++k) {
        if (!read_only && (is_state_vr(vr[k]) || is_time_vr(vr[k]))) {
            CORE_LOG_ERROR(c, "%s: vr %u is the state or the time and cannot be set", function,
                           vr[k]);
            return 0;
        }
        if (vr[k] >= N_REAL && !is_state_vr(vr[k]) && !is_time_vr(vr[k])) {
            CORE_LOG_ERROR(c, "%s: unknown value reference %u", function, vr[k]);
            return 0;
        }
    }
    return 1;
}

static double real_value(const Instance* c, unsigned int vr) {
    if (is_time_vr(vr)) return c->s.time;
    if (is_state_vr(vr)) return c->s.x[vr - VR_X0];
    return c->s.r[vr];
}

int core_get_float(Instance* c, const char* function, const unsigned int vr[], size_t n,
                   double value[]) {
    size_t k;
    int wants_output = 0;
    if (!check_real_vrs(c, function, vr, n, value, 1)) return CORE_ERROR;
    for (k = 0; k < n; ++k)
        if (vr[k] < N_REAL && REAL_KIND[vr[k]] == KIND_OUTPUT) wants_output = 1;
        else if (is_state_vr(vr[k]) && c->s.mode == MODE_INITIALIZATION) wants_output = 1;
    if (wants_output && !c->s.outputs_valid) {
        /* In initialization mode the state is the one init gives for the current values;
         * later, the outputs follow the current state and any input set since doStep. */
        if (c->s.mode == MODE_INITIALIZATION && !eval_init(c, c->s.x)) {
            CORE_LOG_ERROR(c, "%s: init gave a non-finite state at t = %.17g", function,
                           c->s.time);
            return CORE_ERROR;
        }
        if (!eval_output(c)) {
            CORE_LOG_ERROR(c, "%s: evaluation of the outputs failed at t = %.17g", function,
                           c->s.time);
            return CORE_ERROR;
        }
    }
    for (k = 0; k < n; ++k) value[k] = real_value(c, vr[k]);
    return CORE_OK;
}

int core_set_float(Instance* c, const char* function, const unsigned int vr[], size_t n,
                   const double value[]) {
    size_t k;
    int kind;
    if (!check_real_vrs(c, function, vr, n, value, 0)) return CORE_ERROR;
    /* Validate everything first: a rejected call changes nothing. */
    for (k = 0; k < n; ++k) {
        kind = REAL_KIND[vr[k]];
        if (kind == KIND_OUTPUT) {
            CORE_LOG_ERROR(c, "%s: %s (vr %u) is an output and cannot be set", function,
                           REAL_NAME[vr[k]], vr[k]);
            return CORE_ERROR;
        }
        if (kind == KIND_FIXED && c->s.mode == MODE_STEP_COMPLETE) {
            CORE_LOG_ERROR(c, "%s: %s (vr %u) is a fixed parameter and cannot be set after "
                           "initialization", function, REAL_NAME[vr[k]], vr[k]);
            return CORE_ERROR;
        }
        if (!isfinite(value[k]) || value[k] < REAL_MIN[vr[k]] || value[k] > REAL_MAX[vr[k]]) {
            CORE_LOG_ERROR(c, "%s: %s = %.17g is not finite or outside [%.17g, %.17g]", function,
                           REAL_NAME[vr[k]], value[k], REAL_MIN[vr[k]], REAL_MAX[vr[k]]);
            return CORE_ERROR;
        }
    }
    for (k = 0; k < n; ++k) c->s.r[vr[k]] = value[k];
    if (n > 0) c->s.outputs_valid = 0;
    return CORE_OK;
}

int core_get_int(Instance* c, const char* function, const unsigned int vr[], size_t n,
                 long long value[]) {
    size_t k;
    if (!check_vrs(c, function, vr, n, value, VR_INT0, VR_INT0 + N_INT)) return CORE_ERROR;
    for (k = 0; k < n; ++k) value[k] = c->s.ints[vr[k] - VR_INT0];
    return CORE_OK;
}

int core_set_int(Instance* c, const char* function, const unsigned int vr[], size_t n,
                 const long long value[]) {
    size_t k;
    unsigned int i;
    if (!check_vrs(c, function, vr, n, value, VR_INT0, VR_INT0 + N_INT)) return CORE_ERROR;
    for (k = 0; k < n; ++k) {
        i = vr[k] - VR_INT0;
        if (value[k] < INT_MIN_VALUE[i] || value[k] > INT_MAX_VALUE[i]) {
            CORE_LOG_ERROR(c, "%s: %s = %lld is outside [%lld, %lld]", function, INT_NAME[i],
                           value[k], INT_MIN_VALUE[i], INT_MAX_VALUE[i]);
            return CORE_ERROR;
        }
    }
    for (k = 0; k < n; ++k) c->s.ints[vr[k] - VR_INT0] = value[k];
    return CORE_OK;
}

/* ---------------------------------------------------------------- doStep */

/* Advance the state over [t, t + h]; on failure, by two halves, at most max_substep_halvings
 * deep, within the budget of max_substeps evaluations of the step function. */
static int advance(Instance* c, const char* function, double t, double h, long long depth) {
    if (c->evaluations >= c->s.ints[INT_MAX_SUBSTEPS]) {
        core_log(c, CORE_DISCARD, "logStatusDiscard",
                 "%s: max_substeps = %lld step evaluations used up at t = %.17g; stopping "
                 "there (raise max_substeps or max_step)", function,
                 c->s.ints[INT_MAX_SUBSTEPS], t);
        return 0;
    }
    if (eval_step(c, t, h)) {
        memcpy(c->s.x, c->x_trial, sizeof(double) * NX);
        memcpy(c->s.r + VR_Y, c->y_trial, sizeof(double) * NY);
        c->s.time = t + h;
        return 1;
    }
    if (depth >= c->s.ints[INT_MAX_HALVINGS]) {
        core_log(c, CORE_DISCARD, "logStatusDiscard",
                 "%s: substep at t = %.17g with h = %.6g failed after %d halvings "
                 "(res_norm = %.6g, newton_tolerance = %.6g, res_floor = %.6g, or a "
                 "non-finite state); stopping at t = %.17g", function, t, h, (int)depth,
                 c->res_norm, c->s.r[VR_NEWTON_TOLERANCE], c->res_floor, t);
        return 0;
    }
    core_log(c, CORE_OK, "logSubsteps",
             "%s: substep at t = %.17g with h = %.6g failed (res_norm = %.6g); retrying "
             "with h/2", function, t, h, c->res_norm);
    return advance(c, function, t, 0.5 * h, depth + 1) &&
           advance(c, function, t + 0.5 * h, 0.5 * h, depth + 1);
}

static int discard(Instance* c) {
    c->s.mode = MODE_STEP_FAILED;
    c->s.terminated = 1;
    c->s.last_successful_time = c->s.time;
    c->s.outputs_valid = 1;
    return CORE_DISCARD;
}

int core_do_step(Instance* c, const char* function, double t, double H) {
    double tol, t_end, hs, n_real;
    long long n, k;
    if (c->s.mode == MODE_STEP_FAILED) {
        CORE_LOG_ERROR(c, "%s: the previous step failed at t = %.17g; reset the instance or "
                       "restore an FMU state", function, c->s.last_successful_time);
        return CORE_ERROR;
    }
    if (!isfinite(t) || !isfinite(H) || H <= 0.0) {
        CORE_LOG_ERROR(c, "%s: currentCommunicationPoint = %.17g, communicationStepSize = %.17g: "
                       "need finite values and a step > 0", function, t, H);
        return CORE_ERROR;
    }
    tol = TIME_RTOL * fmax(1.0, fabs(c->s.time));
    if (fabs(t - c->s.time) > tol) {
        CORE_LOG_ERROR(c, "%s: invalid currentCommunicationPoint = %.17g, expected %.17g",
                       function, t, c->s.time);
        return CORE_ERROR;
    }
    t_end = t + H;
    if (c->s.stop_time_defined && t_end > c->s.stop_time + tol) {
        CORE_LOG_ERROR(c, "%s: step to t = %.17g goes past stopTime = %.17g", function, t_end,
                       c->s.stop_time);
        return CORE_ERROR;
    }
    c->s.time = t; /* follow the importer's clock (within tol) */
    n_real = ceil(H / c->s.r[VR_MAX_STEP] - 1e-9);
    if (n_real > (double)c->s.ints[INT_MAX_SUBSTEPS]) {
        /* compared as doubles: H / max_step may exceed any integer type */
        core_log(c, CORE_DISCARD, "logStatusDiscard",
                 "%s: communicationStepSize / max_step = %.6g substeps exceed max_substeps = "
                 "%lld; nothing computed, stopping at t = %.17g (raise max_substeps or "
                 "max_step, or take shorter communication steps)", function, n_real,
                 c->s.ints[INT_MAX_SUBSTEPS], t);
        return discard(c);
    }
    n = n_real < 1.0 ? 1 : (long long)n_real;
    if (memcmp(c->s.last_up, c->s.r + VR_U, sizeof(double) * (NU + NP)) != 0) {
        if (!eval_reinit(c)) {
            core_log(c, CORE_DISCARD, "logStatusDiscard",
                     "%s: reinit after an input change gave a non-finite state at t = %.17g",
                     function, t);
            return discard(c);
        }
    }
    c->evaluations = 0;
    hs = H / (double)n;
    for (k = 0; k < n; ++k) {
        if (!advance(c, function, t + (double)k * hs, hs, 0)) return discard(c);
    }
    c->s.time = t_end;
    c->s.last_successful_time = t_end;
    c->s.outputs_valid = 1;
    return CORE_OK;
}

double core_last_successful_time(const Instance* c) { return c->s.last_successful_time; }

int core_terminated(const Instance* c) { return c->s.terminated ? 1 : 0; }

/* ---------------------------------------------------------------- directional derivatives */

int core_directional_derivative(Instance* c, const char* function, const unsigned int unknowns[],
                                size_t n_unknowns, const unsigned int knowns[], size_t n_knowns,
                                const double seed[], double sensitivity[]) {
    double dy[NY];
    size_t k;
    if ((n_unknowns > 0 && (unknowns == NULL || sensitivity == NULL)) ||
        (n_knowns > 0 && (knowns == NULL || seed == NULL))) {
        CORE_LOG_ERROR(c, "%s: a value reference, seed or sensitivity array is NULL", function);
        return CORE_ERROR;
    }
    for (k = 0; k < n_unknowns; ++k) {
        if (unknowns[k] >= N_REAL || REAL_KIND[unknowns[k]] != KIND_OUTPUT) {
            CORE_LOG_ERROR(c, "%s: unknown %u is not an output", function, unknowns[k]);
            return CORE_ERROR;
        }
    }
    memset(c->dx_seed, 0, sizeof c->dx_seed);
    memset(c->du_seed, 0, sizeof c->du_seed);
    for (k = 0; k < n_knowns; ++k) {
        if (!is_state_vr(knowns[k]) &&
            (knowns[k] >= N_REAL || REAL_KIND[knowns[k]] != KIND_INPUT)) {
            CORE_LOG_ERROR(c, "%s: known %u is not an input or a state", function, knowns[k]);
            return CORE_ERROR;
        }
        if (!isfinite(seed[k])) {
            CORE_LOG_ERROR(c, "%s: seed %g of known %u is not finite", function, seed[k],
                           knowns[k]);
            return CORE_ERROR;
        }
        if (is_state_vr(knowns[k]))
            c->dx_seed[knowns[k] - VR_X0] += seed[k];
        else
            c->du_seed[knowns[k] - VR_U] += seed[k];
    }
    if (c->s.mode == MODE_INITIALIZATION && !eval_init(c, c->s.x)) {
        CORE_LOG_ERROR(c, "%s: init gave a non-finite state at t = %.17g", function, c->s.time);
        return CORE_ERROR;
    }
    if (!eval_output_fwd(c, dy)) {
        CORE_LOG_ERROR(c, "%s: evaluation of the derivative failed at t = %.17g", function,
                       c->s.time);
        return CORE_ERROR;
    }
    for (k = 0; k < n_unknowns; ++k) sensitivity[k] = dy[unknowns[k] - VR_Y];
    return CORE_OK;
}

/* ---------------------------------------------------------------- FMU state */

static int valid_snapshot(Instance* c, const char* function, const Snapshot* s) {
    int i;
    if (s == NULL) {
        CORE_LOG_ERROR(c, "%s: FMU state is NULL", function);
        return 0;
    }
    if (s->magic != STATE_MAGIC || s->size != (long long)sizeof(Snapshot) ||
        strncmp(s->guid, MODEL_GUID, GUID_BYTES) != 0) {
        CORE_LOG_ERROR(c, "%s: not an FMU state of this model (" MODEL_GUID ")", function);
        return 0;
    }
    if (s->mode < MODE_INSTANTIATED || s->mode > MODE_TERMINATED ||
        (s->terminated | s->outputs_valid | s->stop_time_defined) & ~1LL) {
        CORE_LOG_ERROR(c, "%s: damaged FMU state (mode %lld, flags %lld %lld %lld)", function,
                       s->mode, s->terminated, s->outputs_valid, s->stop_time_defined);
        return 0;
    }
    for (i = 0; i < N_INT; ++i) {
        if (s->ints[i] < INT_MIN_VALUE[i] || s->ints[i] > INT_MAX_VALUE[i]) {
            CORE_LOG_ERROR(c, "%s: damaged FMU state: %s = %lld is outside [%lld, %lld]",
                           function, INT_NAME[i], s->ints[i], INT_MIN_VALUE[i],
                           INT_MAX_VALUE[i]);
            return 0;
        }
    }
    if (!isfinite(s->time) || !isfinite(s->start_time) || !isfinite(s->stop_time) ||
        !isfinite(s->last_successful_time) ||
        s->time < s->start_time - TIME_RTOL * fmax(1.0, fabs(s->start_time)) ||
        (s->stop_time_defined && s->stop_time < s->start_time)) {
        CORE_LOG_ERROR(c, "%s: damaged FMU state: time = %.17g, startTime = %.17g, stopTime = "
                       "%.17g, last successful time = %.17g", function, s->time, s->start_time,
                       s->stop_time, s->last_successful_time);
        return 0;
    }
    for (i = 0; i < N_REAL; ++i) {
        if (!isfinite(s->r[i]) ||
            (REAL_KIND[i] != KIND_OUTPUT && (s->r[i] < REAL_MIN[i] || s->r[i] > REAL_MAX[i]))) {
            CORE_LOG_ERROR(c, "%s: damaged FMU state: %s = %.17g", function, REAL_NAME[i],
                           s->r[i]);
            return 0;
        }
    }
    if (!all_finite(s->x, NX) || !all_finite(s->last_up, NU + NP)) {
        CORE_LOG_ERROR(c, "%s: damaged FMU state: a non-finite model state", function);
        return 0;
    }
    return 1;
}

int core_get_state(Instance* c, const char* function, void** state) {
    Snapshot* s;
    if (state == NULL) {
        CORE_LOG_ERROR(c, "%s: FMUstate is NULL", function);
        return CORE_ERROR;
    }
    s = (Snapshot*)*state;
    if (s == NULL) {
        s = (Snapshot*)alloc_zero(&c->host, 1, sizeof(Snapshot));
        if (s == NULL) {
            CORE_LOG_ERROR(c, "%s: out of memory", function);
            return CORE_ERROR;
        }
    } else if (!valid_snapshot(c, function, s)) {
        return CORE_ERROR;
    }
    memcpy(s, &c->s, sizeof(Snapshot));
    *state = s;
#if HAS_ENGINE
    MODEL_ENGINE_INVALIDATE(c->engine); /* continue as a restore of s would */
#endif
    return CORE_OK;
}

int core_set_state(Instance* c, const char* function, const void* state) {
    if (!valid_snapshot(c, function, (const Snapshot*)state)) return CORE_ERROR;
    memcpy(&c->s, state, sizeof(Snapshot));
#if HAS_ENGINE
    /* the engine's p follows last_up (the values of the last init / reinit); this also
     * drops the kept factorization */
    MODEL_ENGINE_SET_INPUTS(c->engine, c->s.last_up);
#endif
    return CORE_OK;
}

int core_free_state(Instance* c, const char* function, void** state) {
    (void)function;
    if (state == NULL || *state == NULL) return CORE_OK;
    c->host.free(*state);
    *state = NULL;
    return CORE_OK;
}

int core_serialized_size(Instance* c, const char* function, const void* state, size_t* size) {
    if (!valid_snapshot(c, function, (const Snapshot*)state)) return CORE_ERROR;
    if (size == NULL) {
        CORE_LOG_ERROR(c, "%s: size is NULL", function);
        return CORE_ERROR;
    }
    *size = sizeof(Snapshot);
    return CORE_OK;
}

int core_serialize(Instance* c, const char* function, const void* state, unsigned char buf[],
                   size_t size) {
    if (!valid_snapshot(c, function, (const Snapshot*)state)) return CORE_ERROR;
    if (buf == NULL || size < sizeof(Snapshot)) {
        CORE_LOG_ERROR(c, "%s: buffer is NULL or smaller than %u bytes", function,
                       (unsigned)sizeof(Snapshot));
        return CORE_ERROR;
    }
    memcpy(buf, state, sizeof(Snapshot));
    return CORE_OK;
}

int core_deserialize(Instance* c, const char* function, const unsigned char buf[], size_t size,
                     void** state) {
    Snapshot tmp;
    Snapshot* s;
    if (buf == NULL || state == NULL || size != sizeof(Snapshot)) {
        CORE_LOG_ERROR(c, "%s: expected %u bytes, got %u", function, (unsigned)sizeof(Snapshot),
                       (unsigned)size);
        return CORE_ERROR;
    }
    memcpy(&tmp, buf, sizeof(Snapshot));
    if (!valid_snapshot(c, function, &tmp)) return CORE_ERROR;
    s = (Snapshot*)*state;
    if (s == NULL) {
        s = (Snapshot*)alloc_zero(&c->host, 1, sizeof(Snapshot));
        if (s == NULL) {
            CORE_LOG_ERROR(c, "%s: out of memory", function);
            return CORE_ERROR;
        }
    }
    memcpy(s, &tmp, sizeof(Snapshot));
    *state = s;
    return CORE_OK;
}
