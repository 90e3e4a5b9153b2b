/* The FMI-version-independent part of a native co-simulation FMU, written once for every model and
 * both FMI versions (fmi2_functions.c, fmi3_functions.c are thin wrappers over it), in the manner of
 * Reference-FMUs' cosimulation.c: the instance, its state machine, argument checks, logging, the
 * values by value reference, the communication step, FMU states and their bytes.  No physics here.
 *
 * A model is one array of MODEL_SIZE doubles holding its parameters, inputs, outputs and state; the
 * generated config.h (fmu_build/native_models.py, from the model's interface table) names the model's
 * functions (MODEL_SETUP, MODEL_RESET, ...) and where each variable lives in the array.  A model may
 * also keep data of its own beside the array (`model`: read-only data from the FMU's resources and
 * what it derives from the array; never part of an FMU state): it says so with the optional hooks
 * MODEL_OPEN (at instantiation, given the resources folder and the instantiation token: then the
 * model checks the token, MODEL_OWN_TOKEN) and MODEL_CLOSE.  Optional too: MODEL_LAZY (outputs
 * computed only when a get asks for one of them, the variables marked lazy) and MODEL_SET_CHECK (a
 * parameter value refused when it is set). */
#ifndef FMU_CORE_H
#define FMU_CORE_H

#include <stddef.h>

/* statuses: the numeric values of fmi2Status and fmi3Status */
typedef enum { ST_OK = 0, ST_WARNING = 1, ST_DISCARD = 2, ST_ERROR = 3, ST_FATAL = 4 } Status;

/* the modes of an instance (FMI 2.0 co-simulation states; FMI 3.0 without event mode alike) */
typedef enum {
    MODE_INSTANTIATED = 1,
    MODE_INIT = 2,        /* Initialization Mode */
    MODE_STEP = 4,        /* stepComplete / Step Mode */
    MODE_STEP_FAILED = 8, /* after a step returned Discard: only state calls, get, terminate, reset, free */
    MODE_TERMINATED = 16,
    MODE_ERROR = 32,      /* after an Error status of a call that changes the instance */
} Mode;

/* one variable of the interface table; its value reference is its index in VARIABLES */
typedef struct {
    const char *name;
    char type;       /* 'R' Real / Float64, 'B' Boolean, 'I' Integer / Int32 */
    char causality;  /* 'p' parameter, 'c' calculated parameter, 'i' input, 'o' output */
    int offset;      /* in the model's array */
    int published;   /* index in the published values (outputs, calculated parameters), else -1 */
    int parameter;   /* index among the parameters, else -1 */
    double start;    /* start value (parameters, inputs) */
    int lazy;        /* an output computed only when a get asks for one of its group: the group's bit
                        (MODEL_LAZY computes the groups asked for); 0: not lazy */
} Variable;

#include "config.h" /* generated: MODEL_*, VARIABLES, N_VARIABLES, N_PUBLISHED, N_PARAMETERS, BUILD_ID */

#define LAZY_ALL (~0) /* every lazy group stale */

typedef struct Instance Instance;
typedef void (*LogFn)(Instance *inst, Status status, const char *category, const char *message);

struct Instance {
    char name[256];
    int fmi_version;          /* 2 or 3 */
    void *env;                /* the host's component / instance environment */
    LogFn log;                /* the wrapper's logger (NULL: no logging possible) */
    void (*host_log)(void);   /* the host's logger (fmi2CallbackLogger, fmi3LogMessageCallback), a copy */
    void *(*alloc)(size_t, size_t);
    void (*dealloc)(void *);
    int logging_on;
    Mode mode;
    double t0;                /* start time [s] */
    int built;                /* the model was set up for built_params */
    int dirty;                /* an input was written since the outputs were computed */
    int failed;               /* a step failed: steps refused until a state is set */
    int lazy_stale;           /* the lazy groups (bits) whose outputs are not those of the current state */
    double applied_at;        /* the model time the inputs were last applied at (MODEL_INPUTS_SET); NaN: never */
    void *model;              /* the model's own data (MODEL_OPEN), or NULL */
    char reason[1024];        /* why (for the refusals) */
    double built_params[N_PARAMETERS];
    double published[N_PUBLISHED]; /* last finite outputs, calculated parameters */
    double values[MODEL_SIZE];     /* the model's array */
};

/* the names of the modes for messages */
const char *core_mode_name(Mode m);

/* a message to the host: category from the status (logStatusError, ...); printf-like */
void core_log(Instance *inst, Status status, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;

/* a new instance (NULL with a message through log if the arguments are wrong) */
Instance *core_new(const char *name, const char *token, int fmi_version, void *env, LogFn log, void (*host_log)(void),
                   void *(*alloc)(size_t, size_t), void (*dealloc)(void *), int logging_on, const char *resources);
/* free a live instance (anything else: nothing) */
void core_free(Instance *inst);

/* 1 if p is an instance of this FMU that was made and not yet freed, else 0: every entry point asks
 * before it touches an instance, so that a freed, foreign or NULL pointer gets an error status, not
 * a crash (a process-wide table of the live instances' addresses, lock-free) */
int core_live(const void *p);
/* fmu_support.c: the table of live instances (CORE_LIVE_SLOTS at once): add (0 if full), remove (1 if this
 * call took it out: freed twice or not ours, 0), and the shortest %g text of a double that reads back as it */
#define STEP_TOL 1e-9 /* relative tolerance on h = n dt and on the communication time (fmi_slave.py _STEP_TOL) */
#define CORE_LIVE_SLOTS 4096
int core_live_add(void *p);
int core_live_remove(const void *p);
const char *core_num(char *buf, size_t n, double x);
/* fmu_core.c, for fmu_step.c: a failed model call (its message; kept: the instance stays usable), the outputs
 * all finite, the outputs published after a model call (0, else failed) */
void core_fail(Instance *inst, const char *fn, const char *what, const char *why, int kept);
int core_outputs_finite(const Instance *inst);
int core_publish(Instance *inst, const char *fn, const char *when);

/* the local path of the folder a resource location names: an FMI 2.0 URI (file:///C:/x/, file:/x,
 * file://localhost/x, %-escapes) or a plain path (FMI 3.0), written to out (n bytes; "" for NULL) */
void core_uri_to_path(const char *uri, char *out, size_t n);

/* ST_ERROR (with the message "<fn>: not allowed in <mode>") unless inst is not NULL and its mode is in mask */
Status core_allowed(Instance *inst, const char *fn, int mask);

Status core_setup_experiment(Instance *inst, const char *fn, double t0);
Status core_enter_init(Instance *inst, const char *fn);
Status core_exit_init(Instance *inst, const char *fn);
Status core_terminate(Instance *inst, const char *fn);
Status core_reset(Instance *inst, const char *fn);

/* values by value reference: type 'R', 'B', 'I' (or any other letter: a type without variables, every
 * value reference refused); doubles in and out (Booleans 0 / 1) */
Status core_get(Instance *inst, const char *fn, char type, const unsigned vr[], size_t n, double out[]);
Status core_set(Instance *inst, const char *fn, char type, const unsigned vr[], size_t n, const double in[]);

Status core_do_step(Instance *inst, const char *fn, double t, double h);

/* FMU states (fmu_states.c): a copy of the instance (allocated with its allocator) and its bytes */
Status core_get_state(Instance *inst, void **state);
Status core_set_state(Instance *inst, const void *state);
Status core_free_state(Instance *inst, void **state);
size_t core_state_size(void);
Status core_serialize(Instance *inst, const void *state, unsigned char *bytes, size_t size);
Status core_deserialize(Instance *inst, const unsigned char *bytes, size_t size, void **state);

/* a function this FMU does not support */
Status core_unsupported(Instance *inst, const char *fn);

#endif
