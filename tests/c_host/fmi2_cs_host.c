/*
 * A plain FMI 2.0 Co-Simulation master in C (no Python in the process until the FMU brings
 * it), compiled and run by tests/test_fmu_binary.py for both project FMUs, and by
 * bench/bench_fmu.py for the lean host loop.
 *
 * usage: fmi2_cs_host [options] BINARY RESOURCE_URI GUID
 *   -h STEP          communication step size [s] (default 1e-3)
 *   -n N             number of doSteps (default 100)
 *   -o VR            Real output to report (repeatable, at most 16)
 *   -s VR=VALUE      fmi2SetReal in initialization mode (repeatable, at most 16)
 *   -i FILE:COL:VR   input table (CSV, header line, time in column 0): column COL,
 *                    interpolated linearly at the start of each step, set into VR (once)
 *   -e VR=VALUE      after the run: a setReal that must be refused (fmi2Error, logged)
 *   -d VR            after the run: set VR to NaN; the next doStep must be discarded, with
 *                    fmi2LastSuccessfulTime the time before it and fmi2Terminated true
 *                    (after the refused doStep at a wrong communication point, which is
 *                    always checked: its error state and the fmi2SetFMUstate that ends it)
 *   -r               replay: save (fmi2GetFMUstate + serialize) at step n/2, run to n,
 *                    deserialize and restore, run again; outputs must be bit-identical
 *   -l               debug logging on (default off: only warnings and errors are logged)
 *   -b               time the step loop (setReal of inputs + doStep + getReal of outputs),
 *                    from the second step on (the first loads the model's compiled code)
 *   -c VR=VALUE      per-call timing (with -b): an input set at every step, with VALUE
 *                    changed by a relative 1e-9 per step so that every set is a new value
 *                    (repeatable, at most 16); prints BENCH_CALLS with the mean time of
 *                    setReal(these inputs), doStep and getReal(the -g references)
 *   -g VR            a value reference read by the timed getReal (repeatable, at most 1024)
 *
 * Prints RESULT/CHECK/BENCH lines on stdout, the FMU's messages on stderr.  Exit status 0 when
 * every FMI call answered as expected, 1 otherwise.
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2Functions.h"

#define MAX_VARS 16
#define MAX_ROWS 4096
#define MAX_GET 1024

static int n_logged_problems = 0; /* messages with a status other than fmi2OK */
static int last_logged_status = -1;

static void host_logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                        fmi2String category, fmi2String message, ...)
{
    (void)env;
    va_list args;
    va_start(args, message);
    fprintf(stderr, "[%s|%d|%s] ", instance ? instance : "?", (int)status,
            category ? category : "");
    vfprintf(stderr, message, args);
    fputc('\n', stderr);
    va_end(args);
    if (status != fmi2OK) ++n_logged_problems;
    last_logged_status = (int)status;
}

typedef struct {
    fmi2InstantiateTYPE* instantiate;
    fmi2FreeInstanceTYPE* free_instance;
    fmi2SetupExperimentTYPE* setup;
    fmi2EnterInitializationModeTYPE* enter_init;
    fmi2ExitInitializationModeTYPE* exit_init;
    fmi2DoStepTYPE* do_step;
    fmi2GetRealTYPE* get_real;
    fmi2SetRealTYPE* set_real;
    fmi2TerminateTYPE* terminate;
    fmi2GetFMUstateTYPE* get_state;
    fmi2SetFMUstateTYPE* set_state;
    fmi2FreeFMUstateTYPE* free_state;
    fmi2SerializedFMUstateSizeTYPE* state_size;
    fmi2SerializeFMUstateTYPE* serialize;
    fmi2DeSerializeFMUstateTYPE* deserialize;
    fmi2GetRealStatusTYPE* get_real_status;
    fmi2GetBooleanStatusTYPE* get_boolean_status;
} Api;

typedef struct {
    double step;
    long n_steps;
    int n_out, n_start, debug, replay, bench;
    fmi2ValueReference out[MAX_VARS], start_vr[MAX_VARS];
    double start_value[MAX_VARS];
    const char* input_file;
    int input_column;
    fmi2ValueReference input_vr;
    int has_refused, has_discard;
    fmi2ValueReference refused_vr, discard_vr;
    double refused_value;
    int n_rows;
    double rows_t[MAX_ROWS], rows_v[MAX_ROWS];
    int n_call_in, n_get;
    fmi2ValueReference call_in[MAX_VARS], get_vr[MAX_GET];
    double call_value[MAX_VARS];
} Options;

static void* symbol(void* lib, const char* name)
{
    void* f = dlsym(lib, name);
    if (!f) {
        fprintf(stderr, "missing symbol %s\n", name);
        exit(1);
    }
    return f;
}

static void load_api(void* lib, Api* api)
{
    api->instantiate = symbol(lib, "fmi2Instantiate");
    api->free_instance = symbol(lib, "fmi2FreeInstance");
    api->setup = symbol(lib, "fmi2SetupExperiment");
    api->enter_init = symbol(lib, "fmi2EnterInitializationMode");
    api->exit_init = symbol(lib, "fmi2ExitInitializationMode");
    api->do_step = symbol(lib, "fmi2DoStep");
    api->get_real = symbol(lib, "fmi2GetReal");
    api->set_real = symbol(lib, "fmi2SetReal");
    api->terminate = symbol(lib, "fmi2Terminate");
    api->get_state = symbol(lib, "fmi2GetFMUstate");
    api->set_state = symbol(lib, "fmi2SetFMUstate");
    api->free_state = symbol(lib, "fmi2FreeFMUstate");
    api->state_size = symbol(lib, "fmi2SerializedFMUstateSize");
    api->serialize = symbol(lib, "fmi2SerializeFMUstate");
    api->deserialize = symbol(lib, "fmi2DeSerializeFMUstate");
    api->get_real_status = symbol(lib, "fmi2GetRealStatus");
    api->get_boolean_status = symbol(lib, "fmi2GetBooleanStatus");
}

static int parse_assignment(const char* text, fmi2ValueReference* vr, double* value)
{
    const char* eq = strchr(text, '=');
    if (!eq) return 0;
    *vr = (fmi2ValueReference)strtoul(text, NULL, 10);
    *value = strtod(eq + 1, NULL);
    return 1;
}

static int read_table(Options* o, const char* spec)
{
    static char file[1024];
    int column = 0;
    unsigned vr = 0;
    const char* c1 = strchr(spec, ':');
    if (o->input_file) {
        fprintf(stderr, "-i given twice: this host drives one input from one table\n");
        return 0;
    }
    if (!c1 || sscanf(c1 + 1, "%d:%u", &column, &vr) != 2) return 0;
    snprintf(file, sizeof(file), "%.*s", (int)(c1 - spec), spec);
    FILE* f = fopen(file, "r");
    if (!f) return 0;
    char line[1024];
    if (!fgets(line, sizeof(line), f)) { fclose(f); return 0; } /* header */
    while (o->n_rows < MAX_ROWS && fgets(line, sizeof(line), f)) {
        char* p = line;
        double t = strtod(p, &p), v = NAN;
        for (int k = 1; k <= column && *p; ++k) v = strtod(p + 1, &p);
        o->rows_t[o->n_rows] = t;
        o->rows_v[o->n_rows++] = v;
    }
    fclose(f);
    o->input_file = file;
    o->input_column = column;
    o->input_vr = vr;
    return o->n_rows > 0;
}

static double table_value(const Options* o, double t)
{
    if (t <= o->rows_t[0]) return o->rows_v[0];
    for (int i = 1; i < o->n_rows; ++i)
        if (t <= o->rows_t[i]) {
            double w = (t - o->rows_t[i - 1]) / (o->rows_t[i] - o->rows_t[i - 1]);
            return o->rows_v[i - 1] + w * (o->rows_v[i] - o->rows_v[i - 1]);
        }
    return o->rows_v[o->n_rows - 1];
}

static int parse_options(int argc, char** argv, Options* o, int* first)
{
    memset(o, 0, sizeof(*o));
    o->step = 1e-3;
    o->n_steps = 100;
    int i = 1;
    for (; i < argc && argv[i][0] == '-' && argv[i][1]; ++i) {
        const char flag = argv[i][1];
        const char* arg = (i + 1 < argc) ? argv[i + 1] : NULL;
        int takes = strchr("hnoseidcg", flag) != NULL;
        if (takes && !arg) return 0;
        if (flag == 'h') o->step = strtod(arg, NULL);
        else if (flag == 'n') o->n_steps = strtol(arg, NULL, 10);
        else if (flag == 'o' && o->n_out < MAX_VARS)
            o->out[o->n_out++] = (fmi2ValueReference)strtoul(arg, NULL, 10);
        else if (flag == 's' && o->n_start < MAX_VARS) {
            if (!parse_assignment(arg, &o->start_vr[o->n_start], &o->start_value[o->n_start]))
                return 0;
            ++o->n_start;
        } else if (flag == 'i') {
            if (!read_table(o, arg)) return 0;
        } else if (flag == 'e') {
            if (!parse_assignment(arg, &o->refused_vr, &o->refused_value)) return 0;
            o->has_refused = 1;
        } else if (flag == 'd') {
            o->discard_vr = (fmi2ValueReference)strtoul(arg, NULL, 10);
            o->has_discard = 1;
        } else if (flag == 'c' && o->n_call_in < MAX_VARS) {
            if (!parse_assignment(arg, &o->call_in[o->n_call_in], &o->call_value[o->n_call_in]))
                return 0;
            ++o->n_call_in;
        } else if (flag == 'g' && o->n_get < MAX_GET) {
            o->get_vr[o->n_get++] = (fmi2ValueReference)strtoul(arg, NULL, 10);
        } else if (flag == 'r') o->replay = 1;
        else if (flag == 'l') o->debug = 1;
        else if (flag == 'b') o->bench = 1;
        else return 0;
        i += takes;
    }
    *first = i;
    return argc - i == 3;
}

#define CHECK(call)                                                                         \
    do {                                                                                    \
        fmi2Status s_ = (call);                                                             \
        if (s_ > fmi2Warning) {                                                             \
            fprintf(stderr, "%s failed with status %d\n", #call, (int)s_);                  \
            return 1;                                                                       \
        }                                                                                   \
    } while (0)

/* Steps k0..k1-1 from time k0*h; the outputs after the last one into values[]. */
static int run_steps(const Api* api, fmi2Component c, const Options* o, long k0, long k1,
                     double values[])
{
    for (long k = k0; k < k1; ++k) {
        const double t = (double)k * o->step;
        if (o->n_rows) {
            const double u = table_value(o, t);
            CHECK(api->set_real(c, &o->input_vr, 1, &u));
        }
        CHECK(api->do_step(c, t, o->step, fmi2True));
        if (o->n_out) CHECK(api->get_real(c, o->out, (size_t)o->n_out, values));
    }
    return 0;
}

static double seconds(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* Steps k0..k1-1, each: setReal(-c inputs), doStep, getReal(-g references), timed apart. */
static int timed_calls(const Api* api, fmi2Component c, const Options* o, long k0, long k1)
{
    static double got[MAX_GET];
    double in[MAX_VARS], t_set = 0.0, t_step = 0.0, t_get = 0.0;
    for (long k = k0; k < k1; ++k) {
        const double t = (double)k * o->step;
        for (int i = 0; i < o->n_call_in; ++i)
            in[i] = o->call_value[i] * (1.0 + 1e-9 * (double)k);
        double a = seconds();
        CHECK(api->set_real(c, o->call_in, (size_t)o->n_call_in, in));
        double b = seconds();
        CHECK(api->do_step(c, t, o->step, fmi2True));
        double d = seconds();
        CHECK(api->get_real(c, o->get_vr, (size_t)o->n_get, got));
        double e = seconds();
        t_set += b - a;
        t_step += d - b;
        t_get += e - d;
    }
    const double n = (double)(k1 - k0);
    printf("BENCH_CALLS steps=%ld n_set=%d n_get=%d set_us=%.3f do_step_us=%.3f get_us=%.3f\n",
           k1 - k0, o->n_call_in, o->n_get, 1e6 * t_set / n, 1e6 * t_step / n, 1e6 * t_get / n);
    return 0;
}

/* Save at n/2, run to n, restore a deserialized copy, run again: identical outputs? */
static int replay_check(const Api* api, fmi2Component c, const Options* o, double first[])
{
    fmi2FMUstate saved = NULL, restored = NULL;
    const long half = o->n_steps / 2;
    double again[MAX_VARS];
    if (run_steps(api, c, o, 0, half, first)) return 1;
    CHECK(api->get_state(c, &saved));
    size_t size = 0;
    CHECK(api->state_size(c, saved, &size));
    fmi2Byte* bytes = malloc(size);
    CHECK(api->serialize(c, saved, bytes, size));
    CHECK(api->free_state(c, &saved));
    if (run_steps(api, c, o, half, o->n_steps, first)) return 1;
    CHECK(api->deserialize(c, bytes, size, &restored));
    free(bytes);
    CHECK(api->set_state(c, restored));
    CHECK(api->free_state(c, &restored));
    if (run_steps(api, c, o, half, o->n_steps, again)) return 1;
    printf("CHECK replay_identical=%d state_bytes=%zu\n",
           memcmp(first, again, sizeof(double) * (size_t)o->n_out) == 0, size);
    return 0;
}

/* The refusals a master must see with debug logging off: status and a logged message.
 * A doStep that answers fmi2Error puts the FMU into FMI 2.0's error state (every later doStep
 * refused until fmi2SetFMUstate or fmi2Reset): the state saved before the wrong point is
 * restored before the checks that need a doStep to be taken or discarded. */
static int refusal_checks(const Api* api, fmi2Component c, const Options* o, double t)
{
    fmi2FMUstate saved = NULL;
    CHECK(api->get_state(c, &saved));
    int before = n_logged_problems;
    fmi2Status wrong_point = api->do_step(c, t + 1.0, o->step, fmi2True);
    double last = NAN;
    CHECK(api->get_real_status(c, fmi2LastSuccessfulTime, &last));
    printf("CHECK wrong_point_status=%d wrong_point_logged=%d last_time_after_wrong_point=%.17g\n",
           (int)wrong_point, n_logged_problems > before, last);
    /* the error state: a doStep at the right point is refused too, until the restore */
    before = n_logged_problems;
    fmi2Status in_error = api->do_step(c, t, o->step, fmi2True);
    const int in_error_logged = n_logged_problems > before;
    fmi2Status restore = api->set_state(c, saved);
    CHECK(api->free_state(c, &saved));
    printf("CHECK error_state_status=%d error_state_logged=%d restore_status=%d\n",
           (int)in_error, in_error_logged, (int)restore);
    if (o->has_refused) {
        before = n_logged_problems;
        fmi2Status s = api->set_real(c, &o->refused_vr, 1, &o->refused_value);
        printf("CHECK refused_status=%d refused_logged=%d refused_log_status=%d\n", (int)s,
               n_logged_problems > before, last_logged_status);
    }
    if (o->has_discard) {
        const double nan_value = NAN;
        fmi2Status set = api->set_real(c, &o->discard_vr, 1, &nan_value);
        before = n_logged_problems;
        fmi2Status s = api->do_step(c, t, o->step, fmi2True);
        fmi2Boolean terminated = fmi2False;
        CHECK(api->get_real_status(c, fmi2LastSuccessfulTime, &last));
        CHECK(api->get_boolean_status(c, fmi2Terminated, &terminated));
        printf("CHECK nan_set_status=%d discard_status=%d discard_logged=%d "
               "last_time_after_discard=%.17g terminated=%d\n", (int)set, (int)s,
               n_logged_problems > before, last, (int)terminated);
    }
    return 0;
}

int main(int argc, char** argv)
{
    Options o;
    int first = 0;
    if (!parse_options(argc, argv, &o, &first)) {
        fprintf(stderr, "usage: %s [-h STEP] [-n N] [-o VR]... [-s VR=VALUE]... "
                "[-i FILE:COL:VR] [-e VR=VALUE] [-d VR] [-r] [-l] [-b] BINARY RESOURCE_URI "
                "GUID\n", argv[0]);
        return 2;
    }
    void* lib = dlopen(argv[first], RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "dlopen failed: %s\n", dlerror());
        return 1;
    }
    Api api;
    load_api(lib, &api);
    fmi2CallbackFunctions callbacks = {host_logger, calloc, free, NULL, NULL};
    fmi2Component c = api.instantiate("c_host", fmi2CoSimulation, argv[first + 2],
                                      argv[first + 1], &callbacks, fmi2False,
                                      o.debug ? fmi2True : fmi2False);
    if (!c) {
        fprintf(stderr, "fmi2Instantiate returned NULL\n");
        return 1;
    }
    CHECK(api.setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    CHECK(api.enter_init(c));
    for (int i = 0; i < o.n_start; ++i) CHECK(api.set_real(c, &o.start_vr[i], 1, &o.start_value[i]));
    CHECK(api.exit_init(c));
    double values[MAX_VARS] = {0};
    /* the first step loads the model's compiled code: timed apart (BENCH first_step_s) */
    const double t_first = seconds();
    if (!o.replay && run_steps(&api, c, &o, 0, 1, values)) return 1;
    const double t0 = seconds();
    if (o.n_call_in || o.n_get) {
        if (timed_calls(&api, c, &o, 1, o.n_steps)) return 1;
    } else if (o.replay ? replay_check(&api, c, &o, values)
                        : run_steps(&api, c, &o, 1, o.n_steps, values)) {
        return 1;
    }
    const double elapsed = seconds() - t0;
    const double t = (double)o.n_steps * o.step;
    printf("RESULT time=%.17g", t);
    for (int i = 0; i < o.n_out; ++i) printf(" vr%u=%.17g", o.out[i], values[i]);
    printf("\n");
    if (o.bench)
        printf("BENCH steps=%ld seconds=%.6f us_per_step=%.3f first_step_s=%.6f\n",
               o.n_steps - 1, elapsed, 1e6 * elapsed / (double)(o.n_steps - 1), t0 - t_first);
    if (!o.bench && refusal_checks(&api, c, &o, t)) return 1;
    CHECK(api.terminate(c));
    api.free_instance(c);
    printf("CHECK logged_problems=%d\n", n_logged_problems);
    fflush(stdout);
    return 0; /* exit() with the FMU library still loaded, as most masters do */
}
