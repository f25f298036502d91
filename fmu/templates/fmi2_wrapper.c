/* ancfkit FMI 2.0 Co-Simulation wrapper around a CasADi-generated step function.
 *
 * Generic: everything model-specific comes from model_config.h (written from the variable
 * table of fmu/model_description.py) and the CasADi functions
 *   init  : [u, p, t]       -> [x0]
 *   step  : [x, u, p, t, h] -> [x_next, y, res_norm, res_floor]
 *   output: [x, u, p, t]    -> [y]
 *   reinit: [x, u, p, t]    -> [x]          (optional, HAS_REINIT)
 * of docs/CONTRACTS.md.
 *
 * Behaviour (see also fmu/codegen.py):
 * - All state lives in the instance (several instances per process); the CasADi work arrays
 *   are allocated per instance. The serializable part is the plain struct Snapshot (only
 *   8-byte members, no pointers, no padding), so get/set/serialize of the FMU state is a
 *   memcpy and replays bit-identically.
 * - doStep integrates [t, t + H] with n = ceil(H / max_step - 1e-9) equal substeps. A substep
 *   is accepted if every entry of x_next and y is finite and res_norm <= newton_tolerance
 *   or res_norm <= res_floor (the residual's round-off floor, below which no Newton
 *   iteration can push it: the acceptance of ancf_core's Python integrator).
 *   A rejected substep is replaced by two of half the size, recursively, at most
 *   max_substep_halvings times; if that still fails, the instance keeps the last accepted
 *   state, reports Terminated = true and LastSuccessfulTime = the time reached, logs the
 *   reason and returns fmi2Discard.
 * - Inputs are held constant over a communication step. If an input or a parameter differs
 *   (bitwise) from the values of the previous communication step, reinit makes the state
 *   consistent again at the start of the step.
 * - A rejected call (wrong mode, unknown value reference, NaN or out-of-range value, fixed
 *   parameter after initialization) logs the reason, returns fmi2Error and changes nothing.
 * - Communication points are compared with the tolerance 1e-9 * max(1, |t|) s: far above the
 *   round-off an importer accumulates with t += h, far below any sensible step.
 */
#include <math.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"
#include "model_config.h"

#define STATE_MAGIC 0x31554d4643464e41LL /* "ANCFCFMU1" little endian, version 1 */
#define GUID_BYTES 48
#define TIME_RTOL 1e-9
#define MAX_SUBSTEPS 1000000000.0

typedef enum {
    MODE_INSTANTIATED = 1,
    MODE_INITIALIZATION = 2,
    MODE_STEP_COMPLETE = 3,
    MODE_STEP_FAILED = 4,
    MODE_TERMINATED = 5
} Mode;

#define M_INST (1 << MODE_INSTANTIATED)
#define M_INIT (1 << MODE_INITIALIZATION)
#define M_STEP (1 << MODE_STEP_COMPLETE)
#define M_FAIL (1 << MODE_STEP_FAILED)
#define M_TERM (1 << MODE_TERMINATED)
#define M_ANY (M_INST | M_INIT | M_STEP | M_FAIL | M_TERM)

/* The serializable state. Only 8-byte members: no padding, so memcpy is a bit-exact copy. */
typedef struct {
    long long magic;
    long long size;
    char guid[GUID_BYTES];
    long long mode;
    long long terminated;
    long long outputs_valid;
    long long stop_time_defined;
    long long max_halvings;
    double time;
    double start_time;
    double stop_time;
    double last_successful_time;
    double x[NX];
    double r[N_REAL];
    /* u and p as used by the last init / reinit (+1: no zero-length arrays) */
    double last_up[NU + NP + 1];
} Snapshot;

typedef struct {
    Snapshot s;
    fmi2CallbackFunctions cb;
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
    double res_norm;
    double res_floor;
} Instance;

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
static void log_msg(Instance* c, fmi2Status status, const char* category, const char* fmt, ...) {
    char buf[1024];
    va_list ap;
    char* p;
    int i;
    if (c == NULL || c->cb.logger == NULL) return;
    if (status == fmi2OK) {
        i = category_index(category);
        if (!c->logging_on || i < 0 || !c->category_on[i]) return;
    }
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    for (p = buf; *p; ++p)
        if (*p == '%') *p = '?';
    c->cb.logger(c->cb.componentEnvironment, c->name, status, category, buf);
}

#define LOG_ERROR(c, ...) log_msg((c), fmi2Error, "logStatusError", __VA_ARGS__)

static const char* mode_name(long long mode) {
    switch (mode) {
        case MODE_INSTANTIATED: return "instantiated";
        case MODE_INITIALIZATION: return "initializationMode";
        case MODE_STEP_COMPLETE: return "stepComplete";
        case MODE_STEP_FAILED: return "stepFailed";
        case MODE_TERMINATED: return "terminated";
        default: return "unknown";
    }
}

static int allowed(Instance* c, const char* function, int mask) {
    if (c == NULL) return 0;
    if (!(mask & (1 << c->s.mode))) {
        LOG_ERROR(c, "%s: not allowed in state %s", function, mode_name(c->s.mode));
        return 0;
    }
    return 1;
}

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
    return MODEL_INIT(c->arg, c->res, c->iw, c->w, 0) == 0 && all_finite(x_out, NX);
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

static int eval_step(Instance* c, double t, double h) {
    c->arg[0] = c->s.x;
    c->arg[1] = c->s.r + VR_U;
    c->arg[2] = c->s.r + VR_P;
    c->arg[3] = &t;
    c->arg[4] = &h;
    c->res[0] = c->x_trial;
    c->res[1] = c->y_trial;
    c->res[2] = &c->res_norm;
    c->res[3] = &c->res_floor;
    if (MODEL_STEP(c->arg, c->res, c->iw, c->w, 0) != 0) return 0;
    /* the same test as fmu/reference.py; a NaN floor compares false */
    return all_finite(c->x_trial, NX) && all_finite(c->y_trial, NY) && isfinite(c->res_norm) &&
           (c->res_norm <= c->s.r[VR_NEWTON_TOLERANCE] || c->res_norm <= c->res_floor);
}

static int eval_reinit(Instance* c) {
#if HAS_REINIT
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

/* ---------------------------------------------------------------- instance life cycle */

static void set_start_values(Instance* c) {
    memset(&c->s, 0, sizeof(Snapshot));
    c->s.magic = STATE_MAGIC;
    c->s.size = (long long)sizeof(Snapshot);
    strncpy(c->s.guid, MODEL_GUID, GUID_BYTES - 1);
    c->s.mode = MODE_INSTANTIATED;
    c->s.max_halvings = MAX_HALVINGS_START;
    memcpy(c->s.r, REAL_START, sizeof(double) * N_REAL);
}

static void* alloc_zero(const fmi2CallbackFunctions* cb, size_t n, size_t size) {
    void* p;
    if (n == 0) n = 1;
    p = cb->allocateMemory(n, size);
    if (p) memset(p, 0, n * size);
    return p;
}

static void free_instance(Instance* c) {
    fmi2CallbackFreeMemory free_fn;
    if (c == NULL) return;
    free_fn = c->cb.freeMemory;
    if (free_fn == NULL) return;
    if (c->arg) free_fn((void*)c->arg);
    if (c->res) free_fn(c->res);
    if (c->iw) free_fn(c->iw);
    if (c->w) free_fn(c->w);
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

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char* fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions* functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    Instance* c;
    casadi_int n_arg = 5, n_res = 3, n_iw = 0, n_w = 0;
    const char* name = instanceName ? instanceName : "";
    int i;
    (void)fmuResourceLocation;
    (void)visible;
    if (functions == NULL || functions->allocateMemory == NULL || functions->freeMemory == NULL)
        return NULL;
    if (fmuType != fmi2CoSimulation) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, name, fmi2Error, "logStatusError",
                              "fmi2Instantiate: this FMU supports Co-Simulation only");
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, MODEL_GUID) != 0) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, name, fmi2Error, "logStatusError",
                              "fmi2Instantiate: GUID does not match this binary (" MODEL_GUID ")");
        return NULL;
    }
    c = (Instance*)alloc_zero(functions, 1, sizeof(Instance));
    if (c == NULL) return NULL;
    c->cb = *functions;
    c->name = (char*)alloc_zero(functions, strlen(name) + 1, 1);
    if (c->name) strcpy(c->name, name);
    c->logging_on = loggingOn ? 1 : 0;
    for (i = 0; i < N_CATEGORIES; ++i) c->category_on[i] = 1;
    work_size(&n_arg, &n_res, &n_iw, &n_w, MODEL_INIT_WORK);
    work_size(&n_arg, &n_res, &n_iw, &n_w, MODEL_STEP_WORK);
    work_size(&n_arg, &n_res, &n_iw, &n_w, MODEL_OUTPUT_WORK);
#if HAS_REINIT
    work_size(&n_arg, &n_res, &n_iw, &n_w, MODEL_REINIT_WORK);
#endif
    c->arg = (const casadi_real**)alloc_zero(functions, (size_t)n_arg, sizeof(casadi_real*));
    c->res = (casadi_real**)alloc_zero(functions, (size_t)n_res, sizeof(casadi_real*));
    c->iw = (casadi_int*)alloc_zero(functions, (size_t)n_iw, sizeof(casadi_int));
    c->w = (casadi_real*)alloc_zero(functions, (size_t)n_w, sizeof(casadi_real));
    if (c->name == NULL || c->arg == NULL || c->res == NULL || c->iw == NULL || c->w == NULL) {
        free_instance(c);
        return NULL;
    }
    set_start_values(c);
    return (fmi2Component)c;
}

void fmi2FreeInstance(fmi2Component comp) { free_instance((Instance*)comp); }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    Instance* c = (Instance*)comp;
    size_t k;
    int i, on[N_CATEGORIES];
    if (!allowed(c, "fmi2SetDebugLogging", M_ANY)) return fmi2Error;
    if (nCategories > 0 && categories == NULL) {
        LOG_ERROR(c, "fmi2SetDebugLogging: categories is NULL");
        return fmi2Error;
    }
    for (i = 0; i < N_CATEGORIES; ++i) on[i] = nCategories == 0 ? 1 : 0;
    for (k = 0; k < nCategories; ++k) {
        i = categories[k] ? category_index(categories[k]) : -1;
        if (i < 0) {
            LOG_ERROR(c, "fmi2SetDebugLogging: unknown log category '%s'",
                      categories[k] ? categories[k] : "(null)");
            return fmi2Error;
        }
        on[i] = 1;
    }
    c->logging_on = loggingOn ? 1 : 0;
    memcpy(c->category_on, on, sizeof on);
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Instance* c = (Instance*)comp;
    /* The integration tolerance is the parameter newton_tolerance plus max_step; the
     * importer's relative tolerance has no meaning for a fixed-step method and is ignored. */
    (void)toleranceDefined;
    (void)tolerance;
    if (!allowed(c, "fmi2SetupExperiment", M_INST)) return fmi2Error;
    if (!isfinite(startTime)) {
        LOG_ERROR(c, "fmi2SetupExperiment: startTime = %g is not finite", startTime);
        return fmi2Error;
    }
    if (stopTimeDefined && !(isfinite(stopTime) && stopTime >= startTime)) {
        LOG_ERROR(c, "fmi2SetupExperiment: stopTime = %.17g is not finite or < startTime = %.17g",
                  stopTime, startTime);
        return fmi2Error;
    }
    c->s.start_time = startTime;
    c->s.time = startTime;
    c->s.stop_time_defined = stopTimeDefined ? 1 : 0;
    c->s.stop_time = stopTimeDefined ? stopTime : 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    Instance* c = (Instance*)comp;
    if (!allowed(c, "fmi2EnterInitializationMode", M_INST)) return fmi2Error;
    c->s.time = c->s.start_time;
    c->s.mode = MODE_INITIALIZATION;
    c->s.outputs_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    Instance* c = (Instance*)comp;
    if (!allowed(c, "fmi2ExitInitializationMode", M_INIT)) return fmi2Error;
    if (!eval_init(c, c->s.x)) {
        LOG_ERROR(c, "fmi2ExitInitializationMode: init gave a non-finite state at t = %.17g",
                  c->s.time);
        return fmi2Error;
    }
    memcpy(c->s.last_up, c->s.r + VR_U, sizeof(double) * (NU + NP));
    if (!eval_output(c) || !all_finite(c->s.r + VR_Y, NY)) {
        LOG_ERROR(c, "fmi2ExitInitializationMode: outputs are not finite at t = %.17g", c->s.time);
        return fmi2Error;
    }
    c->s.last_successful_time = c->s.time;
    c->s.mode = MODE_STEP_COMPLETE;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    Instance* c = (Instance*)comp;
    if (!allowed(c, "fmi2Terminate", M_STEP | M_FAIL)) return fmi2Error;
    c->s.mode = MODE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp) {
    Instance* c = (Instance*)comp;
    if (!allowed(c, "fmi2Reset", M_ANY)) return fmi2Error;
    set_start_values(c);
    return fmi2OK;
}

/* ---------------------------------------------------------------- get / set */

static int check_vrs(Instance* c, const char* function, const fmi2ValueReference vr[], size_t nvr,
                     const void* value, fmi2ValueReference lo, fmi2ValueReference hi) {
    size_t k;
    if (nvr > 0 && (vr == NULL || value == NULL)) {
        LOG_ERROR(c, "%s: vr or value is NULL", function);
        return 0;
    }
    for (k = 0; k < nvr; ++k) {
        if (vr[k] < lo || vr[k] >= hi) {
            LOG_ERROR(c, "%s: unknown value reference %u", function, (unsigned)vr[k]);
            return 0;
        }
    }
    return 1;
}

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    Instance* c = (Instance*)comp;
    size_t k;
    int wants_output = 0;
    if (!allowed(c, "fmi2GetReal", M_INIT | M_STEP | M_FAIL | M_TERM)) return fmi2Error;
    if (!check_vrs(c, "fmi2GetReal", vr, nvr, value, 0, N_REAL)) return fmi2Error;
    for (k = 0; k < nvr; ++k)
        if (REAL_KIND[vr[k]] == KIND_OUTPUT) wants_output = 1;
    if (wants_output && !c->s.outputs_valid) {
        /* In initialization mode the state is the one init gives for the current values;
         * later, the outputs follow the current state and any input set since doStep. */
        if (c->s.mode == MODE_INITIALIZATION && !eval_init(c, c->s.x)) {
            LOG_ERROR(c, "fmi2GetReal: init gave a non-finite state at t = %.17g", c->s.time);
            return fmi2Error;
        }
        if (!eval_output(c)) {
            LOG_ERROR(c, "fmi2GetReal: evaluation of the outputs failed at t = %.17g", c->s.time);
            return fmi2Error;
        }
    }
    for (k = 0; k < nvr; ++k) value[k] = c->s.r[vr[k]];
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    Instance* c = (Instance*)comp;
    size_t k;
    int kind;
    if (!allowed(c, "fmi2SetReal", M_INST | M_INIT | M_STEP)) return fmi2Error;
    if (!check_vrs(c, "fmi2SetReal", vr, nvr, value, 0, N_REAL)) return fmi2Error;
    /* Validate everything first: a rejected call changes nothing. */
    for (k = 0; k < nvr; ++k) {
        kind = REAL_KIND[vr[k]];
        if (kind == KIND_OUTPUT) {
            LOG_ERROR(c, "fmi2SetReal: %s (vr %u) is an output and cannot be set",
                      REAL_NAME[vr[k]], (unsigned)vr[k]);
            return fmi2Error;
        }
        if (kind == KIND_FIXED && c->s.mode == MODE_STEP_COMPLETE) {
            LOG_ERROR(c, "fmi2SetReal: %s (vr %u) is a fixed parameter and cannot be set after "
                      "initialization", REAL_NAME[vr[k]], (unsigned)vr[k]);
            return fmi2Error;
        }
        if (!isfinite(value[k]) || value[k] < REAL_MIN[vr[k]] || value[k] > REAL_MAX[vr[k]]) {
            LOG_ERROR(c, "fmi2SetReal: %s = %.17g is not finite or outside [%.17g, %.17g]",
                      REAL_NAME[vr[k]], value[k], REAL_MIN[vr[k]], REAL_MAX[vr[k]]);
            return fmi2Error;
        }
    }
    for (k = 0; k < nvr; ++k) c->s.r[vr[k]] = value[k];
    if (nvr > 0) c->s.outputs_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    Instance* c = (Instance*)comp;
    size_t k;
    if (!allowed(c, "fmi2GetInteger", M_INIT | M_STEP | M_FAIL | M_TERM)) return fmi2Error;
    if (!check_vrs(c, "fmi2GetInteger", vr, nvr, value, VR_MAX_HALVINGS, VR_MAX_HALVINGS + 1))
        return fmi2Error;
    for (k = 0; k < nvr; ++k) value[k] = (fmi2Integer)c->s.max_halvings;
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    Instance* c = (Instance*)comp;
    size_t k;
    if (!allowed(c, "fmi2SetInteger", M_INST | M_INIT | M_STEP)) return fmi2Error;
    if (!check_vrs(c, "fmi2SetInteger", vr, nvr, value, VR_MAX_HALVINGS, VR_MAX_HALVINGS + 1))
        return fmi2Error;
    for (k = 0; k < nvr; ++k) {
        if (value[k] < MAX_HALVINGS_MIN || value[k] > MAX_HALVINGS_MAX) {
            LOG_ERROR(c, "fmi2SetInteger: max_substep_halvings = %d is outside [%d, %d]",
                      (int)value[k], MAX_HALVINGS_MIN, MAX_HALVINGS_MAX);
            return fmi2Error;
        }
    }
    for (k = 0; k < nvr; ++k) c->s.max_halvings = value[k];
    return fmi2OK;
}

/* No Boolean or String variables: any value reference is unknown. */
fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    Instance* c = (Instance*)comp;
    if (!allowed(c, "fmi2GetBoolean", M_INIT | M_STEP | M_FAIL | M_TERM)) return fmi2Error;
    return check_vrs(c, "fmi2GetBoolean", vr, nvr, value, 0, 0) ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    Instance* c = (Instance*)comp;
    if (!allowed(c, "fmi2SetBoolean", M_INST | M_INIT | M_STEP)) return fmi2Error;
    return check_vrs(c, "fmi2SetBoolean", vr, nvr, value, 0, 0) ? fmi2OK : fmi2Error;
}

fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    Instance* c = (Instance*)comp;
    if (!allowed(c, "fmi2GetString", M_INIT | M_STEP | M_FAIL | M_TERM)) return fmi2Error;
    return check_vrs(c, "fmi2GetString", vr, nvr, value, 0, 0) ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    Instance* c = (Instance*)comp;
    if (!allowed(c, "fmi2SetString", M_INST | M_INIT | M_STEP)) return fmi2Error;
    return check_vrs(c, "fmi2SetString", vr, nvr, value, 0, 0) ? fmi2OK : fmi2Error;
}

/* ---------------------------------------------------------------- FMU state */

static int valid_snapshot(Instance* c, const char* function, const Snapshot* s) {
    if (s == NULL) {
        LOG_ERROR(c, "%s: FMU state is NULL", function);
        return 0;
    }
    if (s->magic != STATE_MAGIC || s->size != (long long)sizeof(Snapshot) ||
        strncmp(s->guid, MODEL_GUID, GUID_BYTES) != 0 || s->mode < MODE_INSTANTIATED ||
        s->mode > MODE_TERMINATED) {
        LOG_ERROR(c, "%s: not an FMU state of this model (" MODEL_GUID ")", function);
        return 0;
    }
    return 1;
}

fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate* FMUstate) {
    Instance* c = (Instance*)comp;
    Snapshot* s;
    if (!allowed(c, "fmi2GetFMUstate", M_ANY)) return fmi2Error;
    if (FMUstate == NULL) {
        LOG_ERROR(c, "fmi2GetFMUstate: FMUstate is NULL");
        return fmi2Error;
    }
    s = (Snapshot*)*FMUstate;
    if (s == NULL) {
        s = (Snapshot*)alloc_zero(&c->cb, 1, sizeof(Snapshot));
        if (s == NULL) {
            LOG_ERROR(c, "fmi2GetFMUstate: out of memory");
            return fmi2Error;
        }
    } else if (!valid_snapshot(c, "fmi2GetFMUstate", s)) {
        return fmi2Error;
    }
    memcpy(s, &c->s, sizeof(Snapshot));
    *FMUstate = (fmi2FMUstate)s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate FMUstate) {
    Instance* c = (Instance*)comp;
    if (!allowed(c, "fmi2SetFMUstate", M_ANY)) return fmi2Error;
    if (!valid_snapshot(c, "fmi2SetFMUstate", (const Snapshot*)FMUstate)) return fmi2Error;
    memcpy(&c->s, FMUstate, sizeof(Snapshot));
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate* FMUstate) {
    Instance* c = (Instance*)comp;
    if (!allowed(c, "fmi2FreeFMUstate", M_ANY)) return fmi2Error;
    if (FMUstate == NULL || *FMUstate == NULL) return fmi2OK;
    c->cb.freeMemory(*FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate FMUstate, size_t* size) {
    Instance* c = (Instance*)comp;
    if (!allowed(c, "fmi2SerializedFMUstateSize", M_ANY)) return fmi2Error;
    if (!valid_snapshot(c, "fmi2SerializedFMUstateSize", (const Snapshot*)FMUstate))
        return fmi2Error;
    if (size == NULL) {
        LOG_ERROR(c, "fmi2SerializedFMUstateSize: size is NULL");
        return fmi2Error;
    }
    *size = sizeof(Snapshot);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size) {
    Instance* c = (Instance*)comp;
    if (!allowed(c, "fmi2SerializeFMUstate", M_ANY)) return fmi2Error;
    if (!valid_snapshot(c, "fmi2SerializeFMUstate", (const Snapshot*)FMUstate)) return fmi2Error;
    if (serializedState == NULL || size < sizeof(Snapshot)) {
        LOG_ERROR(c, "fmi2SerializeFMUstate: buffer is NULL or smaller than %u bytes",
                  (unsigned)sizeof(Snapshot));
        return fmi2Error;
    }
    memcpy(serializedState, FMUstate, sizeof(Snapshot));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate* FMUstate) {
    Instance* c = (Instance*)comp;
    Snapshot tmp;
    Snapshot* s;
    if (!allowed(c, "fmi2DeSerializeFMUstate", M_ANY)) return fmi2Error;
    if (serializedState == NULL || FMUstate == NULL || size != sizeof(Snapshot)) {
        LOG_ERROR(c, "fmi2DeSerializeFMUstate: expected %u bytes, got %u",
                  (unsigned)sizeof(Snapshot), (unsigned)size);
        return fmi2Error;
    }
    memcpy(&tmp, serializedState, sizeof(Snapshot));
    if (!valid_snapshot(c, "fmi2DeSerializeFMUstate", &tmp)) return fmi2Error;
    s = (Snapshot*)*FMUstate;
    if (s == NULL) {
        s = (Snapshot*)alloc_zero(&c->cb, 1, sizeof(Snapshot));
        if (s == NULL) {
            LOG_ERROR(c, "fmi2DeSerializeFMUstate: out of memory");
            return fmi2Error;
        }
    }
    memcpy(s, &tmp, sizeof(Snapshot));
    *FMUstate = (fmi2FMUstate)s;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    Instance* c = (Instance*)comp;
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown;
    (void)dvUnknown;
    if (c) LOG_ERROR(c, "fmi2GetDirectionalDerivative: not provided (providesDirectionalDerivative=false)");
    return fmi2Error;
}

/* ---------------------------------------------------------------- co-simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    Instance* c = (Instance*)comp;
    (void)vr; (void)nvr; (void)order; (void)value;
    if (c) LOG_ERROR(c, "fmi2SetRealInputDerivatives: not supported (canInterpolateInputs=false)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[], fmi2Real value[]) {
    Instance* c = (Instance*)comp;
    (void)vr; (void)nvr; (void)order; (void)value;
    if (c) LOG_ERROR(c, "fmi2GetRealOutputDerivatives: not supported (maxOutputDerivativeOrder=0)");
    return fmi2Error;
}

/* Advance the state over [t, t + h]; on failure, by two halves, at most `halvings` more times. */
static int advance(Instance* c, double t, double h, long long depth) {
    if (eval_step(c, t, h)) {
        memcpy(c->s.x, c->x_trial, sizeof(double) * NX);
        memcpy(c->s.r + VR_Y, c->y_trial, sizeof(double) * NY);
        c->s.time = t + h;
        return 1;
    }
    if (depth >= c->s.max_halvings) {
        log_msg(c, fmi2Discard, "logStatusDiscard",
                "fmi2DoStep: substep at t = %.17g with h = %.6g failed after %d halvings "
                "(res_norm = %.6g, newton_tolerance = %.6g, res_floor = %.6g, or a "
                "non-finite state); stopping at t = %.17g", t, h, (int)depth, c->res_norm,
                c->s.r[VR_NEWTON_TOLERANCE], c->res_floor, t);
        return 0;
    }
    log_msg(c, fmi2OK, "logSubsteps",
            "fmi2DoStep: substep at t = %.17g with h = %.6g failed (res_norm = %.6g); retrying "
            "with h/2", t, h, c->res_norm);
    return advance(c, t, 0.5 * h, depth + 1) && advance(c, t + 0.5 * h, 0.5 * h, depth + 1);
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Instance* c = (Instance*)comp;
    double t = currentCommunicationPoint, H = communicationStepSize, tol, t_end, hs, n_real;
    long long n, k;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (c != NULL && c->s.mode == MODE_STEP_FAILED) {
        LOG_ERROR(c, "fmi2DoStep: the previous step failed at t = %.17g; call fmi2Reset or "
                  "fmi2SetFMUstate", c->s.last_successful_time);
        return fmi2Error;
    }
    if (!allowed(c, "fmi2DoStep", M_STEP)) return fmi2Error;
    if (!isfinite(t) || !isfinite(H) || H <= 0.0) {
        LOG_ERROR(c, "fmi2DoStep: currentCommunicationPoint = %.17g, communicationStepSize = %.17g: "
                  "need finite values and a step > 0", t, H);
        return fmi2Error;
    }
    tol = TIME_RTOL * fmax(1.0, fabs(c->s.time));
    if (fabs(t - c->s.time) > tol) {
        LOG_ERROR(c, "fmi2DoStep: invalid currentCommunicationPoint = %.17g, expected %.17g",
                  t, c->s.time);
        return fmi2Error;
    }
    t_end = t + H;
    if (c->s.stop_time_defined && t_end > c->s.stop_time + tol) {
        LOG_ERROR(c, "fmi2DoStep: step to t = %.17g goes past stopTime = %.17g", t_end,
                  c->s.stop_time);
        return fmi2Error;
    }
    n_real = ceil(H / c->s.r[VR_MAX_STEP] - 1e-9);
    if (n_real > MAX_SUBSTEPS) {
        LOG_ERROR(c, "fmi2DoStep: communicationStepSize / max_step = %g substeps is too many",
                  n_real);
        return fmi2Error;
    }
    n = n_real < 1.0 ? 1 : (long long)n_real;
    c->s.time = t; /* follow the importer's clock (within tol) */
    if (memcmp(c->s.last_up, c->s.r + VR_U, sizeof(double) * (NU + NP)) != 0) {
        if (!eval_reinit(c)) {
            c->s.mode = MODE_STEP_FAILED;
            c->s.terminated = 1;
            c->s.last_successful_time = t;
            log_msg(c, fmi2Discard, "logStatusDiscard",
                    "fmi2DoStep: reinit after an input change gave a non-finite state at t = %.17g", t);
            return fmi2Discard;
        }
    }
    hs = H / (double)n;
    for (k = 0; k < n; ++k) {
        if (!advance(c, t + (double)k * hs, hs, 0)) {
            c->s.mode = MODE_STEP_FAILED;
            c->s.terminated = 1;
            c->s.last_successful_time = c->s.time;
            c->s.outputs_valid = 1;
            return fmi2Discard;
        }
    }
    c->s.time = t_end;
    c->s.last_successful_time = t_end;
    c->s.outputs_valid = 1;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component comp) {
    Instance* c = (Instance*)comp;
    if (c) LOG_ERROR(c, "fmi2CancelStep: doStep is synchronous, nothing to cancel");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status* value) {
    Instance* c = (Instance*)comp;
    (void)s;
    (void)value;
    if (!allowed(c, "fmi2GetStatus", M_ANY)) return fmi2Error;
    /* Only meaningful for asynchronous doStep, which this FMU does not do. */
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real* value) {
    Instance* c = (Instance*)comp;
    if (!allowed(c, "fmi2GetRealStatus", M_ANY)) return fmi2Error;
    if (value == NULL) {
        LOG_ERROR(c, "fmi2GetRealStatus: value is NULL");
        return fmi2Error;
    }
    if (s != fmi2LastSuccessfulTime) return fmi2Discard;
    *value = c->s.last_successful_time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Integer* value) {
    Instance* c = (Instance*)comp;
    (void)s;
    (void)value;
    if (!allowed(c, "fmi2GetIntegerStatus", M_ANY)) return fmi2Error;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean* value) {
    Instance* c = (Instance*)comp;
    if (!allowed(c, "fmi2GetBooleanStatus", M_ANY)) return fmi2Error;
    if (value == NULL) {
        LOG_ERROR(c, "fmi2GetBooleanStatus: value is NULL");
        return fmi2Error;
    }
    if (s != fmi2Terminated) return fmi2Discard;
    *value = c->s.terminated ? fmi2True : fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s, fmi2String* value) {
    Instance* c = (Instance*)comp;
    (void)s;
    (void)value;
    if (!allowed(c, "fmi2GetStringStatus", M_ANY)) return fmi2Error;
    return fmi2Discard;
}
