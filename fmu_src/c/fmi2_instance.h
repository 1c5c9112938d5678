/*
 * One FMU instance of the project's FMI 2.0 Co-Simulation binary: the C side of a pythonfmu
 * slave object (the fmu_src slave modules).  Shared by fmi2_cosim.c (lifecycle, modes, doStep,
 * logging), fmi2_values.c (get/set of Real, Integer, Boolean, String) and fmi2_state.c (FMU
 * state, status inquiries, the functions this FMU does not provide).
 *
 * Status contract (docs/FMU.md): the status of a call is the worst of
 *   - the call itself: a Python exception -> fmi2Error (the traceback is logged), a do_step
 *     answering False -> fmi2Discard;
 *   - every message the slave logged during the call (LogMsg.status): a slave that logs an
 *     error (a refused value, a call in the wrong mode) makes the call return fmi2Error.
 * Messages with a status other than fmi2OK always reach the master's logger; fmi2OK messages
 * only with debug logging on and their category enabled (fmi2SetDebugLogging).
 */
#ifndef WETCLUTCH_FMI2_INSTANCE_H
#define WETCLUTCH_FMI2_INSTANCE_H

#include "fmi2Functions.h"

#include <stdint.h>
#include "python_runtime.h"

#define INSTANCE_MAGIC 0x57434c55u /* "WCLU": guards against foreign pointers */
#define STATE_MAGIC 0x57435354u    /* "WCST" */

/* The slave's value buffer (ProjectSlave.value_buffers in wetclutch_fmu_common.py; docs/FMU.md,
   "Value access"): one slot per value reference, owned by the slave object (alive while the
   instance holds it).  fmi2Get{Real,Integer,Boolean} of readable variables are served from
   `values` without entering Python while the outputs are current (control[0]); fmi2SetReal of
   fast inputs (finite, within [lo, hi], a mode that allows it: control[1]) writes into it and
   flags control[2] for the slave, which takes the inputs over when next entered. */
#define BUFFER_LAYOUT_VERSION 3
#define ACCESS_READ 1
#define ACCESS_FAST_SET 2
#define ACCESS_OUTPUT 4
/* CONTROL_GET_OK: the mode allows fmi2Get* (FMI 2.0 sec. 4.2.4: not in instantiated); a get
   while it is 0 goes to the slave, which refuses it with fmi2Error */
enum { CONTROL_VALID = 0, CONTROL_SET_OK = 1, CONTROL_PENDING = 2, CONTROL_REFRESHES = 3,
       CONTROL_NATIVE = 4, CONTROL_NATIVE_STEPS = 5, CONTROL_NATIVE_BUSY = 6,
       CONTROL_GET_OK = 7 };

typedef struct {
    size_t n;                       /* 0: no buffer (a slave without one): every call is Python */
    double* values;
    const signed char* kind;        /* 0 Real, 1 Integer, 2 Boolean */
    const signed char* access;      /* ACCESS_* bits */
    const double* lo;
    const double* hi;
    long long* control;
} ValueBuffer;

/* The slave's compiled step (ProjectSlave.native_step; docs/FMU.md, "Compiled steps"): a
   doStep(t, h) -- or, with h = 0, a refresh of the outputs after a set -- taken without Python
   while the slave has armed it (control[CONTROL_NATIVE]).  It answers NATIVE_TAKEN when it
   took the step (outputs written and valid), anything else with the model untouched (or, when
   it ended inside an exception, with control[CONTROL_NATIVE_BUSY] left set for the slave to
   restore): the call then goes to the slave's Python method as before. */
typedef int32_t (*NativeStepFn)(double t, double h, const int64_t* context, double* values,
                                long long* control);
enum { NATIVE_ADDRESS = 1, NATIVE_BUILTIN = 2 };
enum { NATIVE_TAKEN = 1, NATIVE_NOT_TAKEN = 2 };
typedef struct {
    NativeStepFn fn;                /* NULL: no compiled step, every call goes to Python */
    const int64_t* context;
} NativeStep;

/* The profiling build (-DWETCLUTCH_PROFILE: `python bench/bench_cosim.py --profile` compiles
   it into a copy of the package; never shipped): the wall time and count of every doStep
   (taken by the compiled step or by Python), fmi2GetReal and fmi2SetReal (served from the
   value buffer or by Python) of an instance,
   appended as one JSON line to the file $WETCLUTCH_PROFILE_FILE names at fmi2FreeInstance.
   With $WETCLUTCH_PROFILE_NULL_STEP set at fmi2Instantiate, a doStep the compiled step would
   be asked to take returns fmi2OK at once, without work (the outputs stay as they are): what
   the master costs by itself for the same system.  In the shipped build the macros are
   empty and nothing here runs. */
enum { PROFILE_STEP_COMPILED, PROFILE_STEP_PYTHON, PROFILE_GET_REAL, PROFILE_GET_REAL_PYTHON,
       PROFILE_SET_REAL, PROFILE_SET_REAL_PYTHON, PROFILE_N };
typedef struct {
    double seconds[PROFILE_N];
    long calls[PROFILE_N];
    long values[PROFILE_N];
    int null_step;
} Profile;

typedef struct Instance Instance;

/* The compiled step built into the binary with number `id` (fmi2_native.c), or NULL. */
NativeStepFn native_builtin(long id);

/* Read the slave's compiled step (none if it has no native_step() or answers ()).  GIL held. */
void native_attach(Instance* inst);

/* 1 when the slave has armed its compiled step (it holds the model's truth). */
int native_armed(const Instance* inst);

/* Try the compiled step: 1 = taken (outputs in the buffer), 0 = go to Python. No GIL needed. */
int native_try(Instance* inst, double t, double h);

struct Instance {
    unsigned magic;
    const PyApi* py;
    char* instance_name;
    char* resources;                /* the resources folder, a path */
    fmi2CallbackFunctions callbacks;
    int visible;
    int logging_on;
    int n_categories;               /* 0: every category enabled */
    char** categories;
    PyObject* slave_class;
    PyObject* slave;
    PyObject* log_queue;            /* slave.log_queue, drained after every call */
    PyObject* do_step;              /* bound methods used on every step */
    PyObject* get_real;
    PyObject* set_real;
    PyObject* last_time_method;     /* slave.get_last_successful_time, if it has one */
    PyObject* strings;              /* keeps the texts of the last fmi2GetString alive */
    /* the value-reference list of the last fmi2GetReal [0] / fmi2SetReal [1], reused while a
       master asks for the same variables (it does at every step) */
    fmi2ValueReference* vr_cache[2];
    size_t vr_cache_n[2];
    PyObject* vr_cache_list[2];
    double start_time;
    double tracked_time;            /* end of the last successful step (fallback) */
    fmi2Status last_step_status;
    ValueBuffer buffer;
    PyObject* refresh;              /* slave.refresh_values: stale outputs -> buffer */
    NativeStep native;
    Profile profile;                /* used by the profiling build only */
};

#ifdef WETCLUTCH_PROFILE
double profile_now(void);
void profile_start(Instance* inst); /* reads $WETCLUTCH_PROFILE_NULL_STEP */
void profile_add(Instance* inst, int which, double since, size_t n_values);
void profile_report(const Instance* inst);
#define PROFILE_CLOCK(name) double name = profile_now()
#define PROFILE_ADD(inst, which, since, n) profile_add((inst), (which), (since), (n))
#else
#define PROFILE_CLOCK(name) (void)0
#define PROFILE_ADD(inst, which, since, n) (void)0
#endif

typedef struct {
    unsigned magic;
    PyObject* state;                /* what slave._get_fmu_state() returned */
    PyObject* serialized;           /* bytes, cached by fmi2SerializedFMUstateSize */
} FmuState;

/* Read the slave's value buffer (none if it has no value_buffers()); forget it.  GIL held. */
void value_buffer_attach(Instance* inst);
void value_buffer_detach(Instance* inst);

/* The instance behind c, or NULL (nothing can be logged without one). */
Instance* instance_of(fmi2Component c);

/* Send one message to the master's logger, subject to the filter above ('%' and '#' escaped). */
void instance_log(Instance* inst, fmi2Status status, const char* category, const char* format,
                  ...) __attribute__((format(printf, 4, 5)));

/* Forward what the slave logged; the worst of `status` and the statuses logged.  GIL held. */
fmi2Status instance_drain_log(Instance* inst, fmi2Status status);

/* Log the pending Python exception as the failure of `function`; fmi2Error.  GIL held. */
fmi2Status instance_python_failed(Instance* inst, const char* function);

/* obj.name(*args) (args: a tuple, reference stolen; NULL = no arguments); new reference or
   NULL with the exception pending.  GIL held. */
PyObject* instance_call(Instance* inst, PyObject* obj, const char* name, PyObject* args);

/* Check that every pointer an FMI function received is usable; logs and returns 0 if not. */
int instance_arguments_ok(Instance* inst, const char* function, size_t nvr, const void* vr,
                          const void* value);

#endif
