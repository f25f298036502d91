/* ancfkit FMU core: the instance logic shared by the FMI 2.0 and FMI 3.0 wrappers.
 *
 * Generic over the step-function contract of docs/CONTRACTS.md: everything model-specific
 * comes from model_config.h (written from the variable table of fmu/model_description.py)
 * and the CasADi functions
 *   init  : [u, p, t]       -> [x0]
 *   step  : [x, u, p, t, h] -> [x_next, y, res_norm, res_floor]
 *   output: [x, u, p, t]    -> [y]
 *   reinit: [x, u, p, t]    -> [x]          (optional, HAS_REINIT)
 *   output_fwd: [x, u, p, t, dx, du] -> [dy] (forward-mode derivative of output)
 * The API files (fmi2_api.c, fmi3_api.c) only translate types, states and callbacks; a
 * future time-step engine replaces the MODEL_STEP call of fmu_core.c (eval_step) and keeps
 * everything else.
 *
 * Statuses are the numbers FMI 2 and FMI 3 share (OK 0, Warning 1, Discard 2, Error 3,
 * Fatal 4). Value references are unsigned int (fmi2ValueReference; fmi3ValueReference is
 * uint32_t, the same type on every FMI platform).
 */
#ifndef ANCF_FMU_CORE_H
#define ANCF_FMU_CORE_H

#include <stddef.h>

#include "model_config.h"

#define CORE_OK 0
#define CORE_WARNING 1
#define CORE_DISCARD 2
#define CORE_ERROR 3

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

typedef struct CoreHost CoreHost;

/* What the importer gave the API file: memory functions and a logger, with an adapter
 * that calls the importer's logger with the FMI version's signature. */
struct CoreHost {
    void* (*alloc)(size_t n, size_t size);
    void (*free)(void* p);
    void (*log)(const CoreHost* host, const char* instance, int status, const char* category,
                const char* message);
    void* env;            /* the importer's environment pointer */
    void (*logger)(void); /* the importer's logger, cast back by the adapter */
};

typedef struct Instance Instance;

/* The core's functions are internal to the shared library (also in an importer's build
 * from sources/, which hides nothing by default): only the fmi2* / fmi3* API is exported. */
#if defined(__GNUC__) && !defined(_WIN32) && !defined(__CYGWIN__)
#define CORE_API __attribute__((visibility("hidden")))
#else
#define CORE_API
#endif

CORE_API Instance* core_new(const CoreHost* host, const char* name, int logging_on);
CORE_API void core_free(Instance* c);
CORE_API void core_log(Instance* c, int status, const char* category, const char* fmt, ...);
#define CORE_LOG_ERROR(c, ...) core_log((c), CORE_ERROR, "logStatusError", __VA_ARGS__)

/* 1 if the instance is in one of the modes of mask, else logs and returns 0. */
CORE_API int core_allowed(Instance* c, const char* function, int mask);
CORE_API long long core_mode(const Instance* c);

CORE_API int core_set_debug_logging(Instance* c, const char* function, int on, size_t n,
                           const char* const categories[]);
CORE_API int core_setup_experiment(Instance* c, const char* function, double start_time,
                          int stop_time_defined, double stop_time);
CORE_API int core_enter_initialization(Instance* c, const char* function);
CORE_API int core_exit_initialization(Instance* c, const char* function);
CORE_API int core_terminate(Instance* c, const char* function);
CORE_API int core_reset(Instance* c, const char* function);

CORE_API int core_get_float(Instance* c, const char* function, const unsigned int vr[], size_t n,
                   double value[]);
CORE_API int core_set_float(Instance* c, const char* function, const unsigned int vr[], size_t n,
                   const double value[]);
CORE_API int core_get_int(Instance* c, const char* function, const unsigned int vr[], size_t n,
                 long long value[]);
CORE_API int core_set_int(Instance* c, const char* function, const unsigned int vr[], size_t n,
                 const long long value[]);
/* Types without variables (Boolean, String, ...): any value reference is unknown. */
CORE_API int core_no_variables(Instance* c, const char* function, const unsigned int vr[], size_t n,
                      const void* value);

CORE_API int core_do_step(Instance* c, const char* function, double t, double H);
CORE_API double core_last_successful_time(const Instance* c);
CORE_API int core_terminated(const Instance* c);

/* d(unknowns) = J d(knowns): unknowns are outputs, knowns inputs and states state[i]
 * (CasADi forward mode of the output function at the current state). */
CORE_API int core_directional_derivative(Instance* c, const char* function, const unsigned int unknowns[],
                                size_t n_unknowns, const unsigned int knowns[], size_t n_knowns,
                                const double seed[], double sensitivity[]);

CORE_API int core_get_state(Instance* c, const char* function, void** state);
CORE_API int core_set_state(Instance* c, const char* function, const void* state);
CORE_API int core_free_state(Instance* c, const char* function, void** state);
CORE_API int core_serialized_size(Instance* c, const char* function, const void* state, size_t* size);
CORE_API int core_serialize(Instance* c, const char* function, const void* state, unsigned char buf[],
                   size_t size);
CORE_API int core_deserialize(Instance* c, const char* function, const unsigned char buf[], size_t size,
                     void** state);

#endif /* ANCF_FMU_CORE_H */
