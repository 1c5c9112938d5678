/*
 * Finding, loading and starting CPython for the FMU binary; see python_runtime.h for the
 * contract and docs/FMU.md for the environment variables.
 */
#define _GNU_SOURCE
#include "python_runtime.h"

#include <dlfcn.h>
#include <gnu/libc-version.h>
#include <link.h>
#include <stdint.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

/* Written by build_fmu.py into the FMU's resources: key=value lines, `path` repeated. */
#define ENVIRONMENT_FILE "python_environment.txt"
#define MAX_RECORDED_PATHS 64
#define TEXT_SIZE 4096
/* Thread-specific data keys the bundled runtime's C library skips (start_bundled); of the 1024
   (PTHREAD_KEYS_MAX) a process's threads have, a host uses a few dozen. */
#define RESERVED_KEYS 512

/* Environment variables that override the recorded environment (docs/FMU.md). */
#define ENV_LIBRARY "WETCLUTCH_PYTHON_LIBRARY"
#define ENV_EXECUTABLE "WETCLUTCH_PYTHON_EXECUTABLE"
#define ENV_HOME "WETCLUTCH_PYTHON_HOME"
#define ENV_PATH "WETCLUTCH_PYTHON_PATH"

typedef struct {
    char file[TEXT_SIZE];           /* where the record was looked for */
    int found;                      /* 0: no such file (not readable) */
    char library[TEXT_SIZE];
    char executable[TEXT_SIZE];
    char home[TEXT_SIZE];
    char version[64];
    int n_paths;
    char* paths[MAX_RECORDED_PATHS];
    /* a self-contained FMU: runtime=bundled, library/home/preload relative to resources/ */
    int bundled;
    char boot[256];
    int n_preload;
    char* preload[MAX_RECORDED_PATHS];
} RecordedEnvironment;

static pthread_mutex_t runtime_lock = PTHREAD_MUTEX_INITIALIZER;
static PyApi api;
static int api_ready = 0;
static PyOrigin runtime_origin = PY_ORIGIN_NONE;
static char runtime_info[2 * TEXT_SIZE];
/* Py_SetPythonHome keeps the pointer: the string lives as long as the process (this binary is
   never unloaded while Python runs code it started). */
static wchar_t* home_w = NULL;
/* A failed start is final for the process; later acquisitions repeat its message. */
static int start_failed = 0;
static char start_error[TEXT_SIZE];
/* python_runtime_hint(): the environment this binary started, for import failures. */
static char runtime_hint[2 * TEXT_SIZE];
/* PyConfig is opaque here (no Python.h): a buffer larger than any CPython's (3.11: ~500 B). */
static _Alignas(16) unsigned char config_buffer[16384];

static const char* const SYMBOLS[] = {
    "Py_IsInitialized", "PyEval_SaveThread", "PyGILState_Ensure",
    "PyGILState_Release", "Py_GetVersion", "Py_DecodeLocale", "PyImport_ImportModule",
    "PyObject_GetAttrString", "PyObject_HasAttrString", "PyObject_CallObject", "PyObject_Call",
    "Py_BuildValue", "PyObject_IsTrue", "PyObject_IsSubclass", "PyObject_IsInstance",
    "PyObject_Str", "Py_IncRef", "Py_DecRef", "PyList_New", "PyList_SetItem", "PyList_GetItem",
    "PyList_Size", "PyList_Insert", "PyList_SetSlice", "PySequence_GetItem", "PySequence_Size",
    "PySequence_Contains", "PyDict_Values", "PyModule_GetDict", "PyLong_FromLong",
    "PyLong_AsLong", "PyFloat_FromDouble", "PyFloat_AsDouble", "PyBool_FromLong",
    "PyUnicode_FromString", "PyUnicode_AsUTF8AndSize", "PyBytes_FromStringAndSize",
    "PyBytes_AsStringAndSize", "PyErr_Occurred", "PyErr_Fetch", "PyErr_NormalizeException",
    "PyErr_Clear", "PyPreConfig_InitIsolatedConfig", "Py_PreInitialize",
    "PyConfig_InitIsolatedConfig", "PyConfig_SetBytesArgv",
    "Py_InitializeFromConfig", "PyConfig_Clear",
};
/* Optional: resolved when present, NULL otherwise (the last member of PyApi). */
static const char* const OPTIONAL_SYMBOLS[] = {"Py_SetPythonHome"};

#define N_REQUIRED (sizeof(SYMBOLS) / sizeof(SYMBOLS[0]))
#define N_OPTIONAL (sizeof(OPTIONAL_SYMBOLS) / sizeof(OPTIONAL_SYMBOLS[0]))

/* Fill `api` from `handle` (RTLD_DEFAULT or a libpython); the name of a missing symbol. */
static const char* resolve_api(void* handle)
{
    void** slots = (void**)&api;
    _Static_assert(sizeof(PyApi) == (N_REQUIRED + N_OPTIONAL) * sizeof(void*),
                   "PyApi and the symbol tables must list the same functions");
    for (size_t i = 0; i < N_REQUIRED; ++i) {
        slots[i] = dlsym(handle, SYMBOLS[i]);
        if (!slots[i]) return SYMBOLS[i];
    }
    for (size_t i = 0; i < N_OPTIONAL; ++i) slots[N_REQUIRED + i] = dlsym(handle, OPTIONAL_SYMBOLS[i]);
    return NULL;
}

static void copy_text(char* dst, size_t size, const char* src)
{
    snprintf(dst, size, "%s", src ? src : "");
}

/* The glibc version this binary was compiled against (the build machine's). */
static const char* gnu_get_libc_version_built(void)
{
#define WETCLUTCH_STR2(x) #x
#define WETCLUTCH_STR(x) WETCLUTCH_STR2(x)
    return WETCLUTCH_STR(__GLIBC__) "." WETCLUTCH_STR(__GLIBC_MINOR__);
}

static void read_environment(const char* resources_dir, RecordedEnvironment* env)
{
    memset(env, 0, sizeof(*env));
    snprintf(env->file, sizeof(env->file), "%.4000s/%s", resources_dir, ENVIRONMENT_FILE);
    FILE* f = fopen(env->file, "r");
    if (!f) return;
    env->found = 1;
    char line[TEXT_SIZE];
    while (fgets(line, sizeof(line), f)) {
        line[strcspn(line, "\r\n")] = '\0';
        char* eq = strchr(line, '=');
        if (line[0] == '#' || !eq) continue;
        *eq = '\0';
        const char* key = line;
        const char* value = eq + 1;
        if (strcmp(key, "library") == 0) copy_text(env->library, sizeof(env->library), value);
        else if (strcmp(key, "executable") == 0) copy_text(env->executable, TEXT_SIZE, value);
        else if (strcmp(key, "home") == 0) copy_text(env->home, sizeof(env->home), value);
        else if (strcmp(key, "version") == 0) copy_text(env->version, sizeof(env->version), value);
        else if (strcmp(key, "runtime") == 0) env->bundled = strcmp(value, "bundled") == 0;
        else if (strcmp(key, "boot") == 0) copy_text(env->boot, sizeof(env->boot), value);
        else if (strcmp(key, "preload") == 0 && env->n_preload < MAX_RECORDED_PATHS) {
            char* copy = strdup(value);
            if (copy) env->preload[env->n_preload++] = copy;
            else fprintf(stderr, "wetclutch FMU: out of memory for the preload %s\n", value);
        }
        else if (strcmp(key, "path") == 0 && env->n_paths < MAX_RECORDED_PATHS) {
            char* copy = strdup(value);
            if (copy) env->paths[env->n_paths++] = copy;
            else fprintf(stderr, "wetclutch FMU: out of memory for the recorded path %s\n", value);
        }
    }
    fclose(f);
}

static void free_environment(RecordedEnvironment* env)
{
    for (int i = 0; i < env->n_paths; ++i) free(env->paths[i]);
    env->n_paths = 0;
    for (int i = 0; i < env->n_preload; ++i) free(env->preload[i]);
    env->n_preload = 0;
}

/* An environment override if set and not empty, else the recorded value. */
static const char* choose(const char* variable, const char* recorded)
{
    const char* value = getenv(variable);
    return (value && *value) ? value : recorded;
}

/* obj.name(*args) with args a tuple (reference stolen); new reference or NULL. GIL held. */
static PyObject* call_attr(PyObject* obj, const char* name, PyObject* args)
{
    PyObject* result = NULL;
    PyObject* fn = obj ? api.PyObject_GetAttrString(obj, name) : NULL;
    if (fn && args) result = api.PyObject_CallObject(fn, args);
    if (fn) api.Py_DecRef(fn);
    if (args) api.Py_DecRef(args);
    return result;
}

/* site.addsitedir(p) for every recorded entry that exists and is not on sys.path (it also
   reads the .pth files there: editable installs); $WETCLUTCH_PYTHON_PATH entries are put in
   front of sys.path.  GIL held; failures are not fatal (the import of the slave reports). */
static void extend_sys_path(const RecordedEnvironment* env)
{
    PyObject* site = api.PyImport_ImportModule("site");
    PyObject* sys = api.PyImport_ImportModule("sys");
    PyObject* path = sys ? api.PyObject_GetAttrString(sys, "path") : NULL;
    if (site && path) {
        for (int i = 0; i < env->n_paths; ++i) {
            if (access(env->paths[i], F_OK) != 0) continue;
            PyObject* entry = api.PyUnicode_FromString(env->paths[i]);
            if (entry && api.PySequence_Contains(path, entry) == 0) {
                PyObject* r = call_attr(site, "addsitedir", api.Py_BuildValue("(O)", entry));
                if (r) api.Py_DecRef(r);
            }
            if (entry) api.Py_DecRef(entry);
        }
        const char* extra = getenv(ENV_PATH);
        if (extra && *extra) {
            char* copy = strdup(extra);
            if (!copy) fprintf(stderr, "wetclutch FMU: out of memory for %s\n", ENV_PATH);
            Py_ssize_t position = 0;
            for (char* save = NULL, *p = copy ? strtok_r(copy, ":", &save) : NULL; p;
                 p = strtok_r(NULL, ":", &save)) {
                PyObject* entry = api.PyUnicode_FromString(p);
                if (entry) {
                    api.PyList_Insert(path, position++, entry);
                    api.Py_DecRef(entry);
                }
            }
            free(copy);
        }
    }
    if (api.PyErr_Occurred()) api.PyErr_Clear();
    if (path) api.Py_DecRef(path);
    if (sys) api.Py_DecRef(sys);
    if (site) api.Py_DecRef(site);
}

/* "3.11" of a version text ("3.11.7 (main, ...)"); "" if there is none. */
static void major_minor(const char* version, char* out, size_t size)
{
    int major = 0, minor = 0;
    if (version && sscanf(version, "%d.%d", &major, &minor) == 2)
        snprintf(out, size, "%d.%d", major, minor);
    else
        copy_text(out, size, "");
}

/* The interpreter's PyStatus as a sentence (an error or an exit request). */
static void status_text(PyStatusValue status, char* out, size_t size)
{
    if (status.type == 2)
        snprintf(out, size, "CPython asked to exit with status %d", status.exitcode);
    else
        snprintf(out, size, "%s%s%s", status.func ? status.func : "",
                 status.func ? ": " : "", status.err_msg ? status.err_msg : "unknown error");
}

/* The start both ways share (the recorded environment's, start_interpreter, and the FMU's
   own, start_bundled): CPython pre-initialized and initialized with its isolated
   configurations (the host's PYTHONHOME/PYTHONPATH/user site cannot redirect it, the host's
   locale and signal handlers stay), the program name argv0 and, if home is set, that home;
   UTF-8 mode (PEP 540) if utf8_mode, else CPython's isolated default.  CPython's status
   (type 0: started); *utf8_mode_used: the mode the pre-configuration held.  Caller holds
   runtime_lock. */
static PyStatusValue initialize_isolated(const char* home, char* argv0, int utf8_mode,
                                         int* utf8_mode_used)
{
    if (home && *home && api.Py_SetPythonHome) {
        home_w = api.Py_DecodeLocale(home, NULL);
        if (home_w) api.Py_SetPythonHome(home_w);
    }
    PyPreConfigValue pre;
    memset(&pre, 0, sizeof(pre));
    api.PyPreConfig_InitIsolatedConfig(&pre);
    if (utf8_mode) pre.utf8_mode = 1;
    *utf8_mode_used = pre.utf8_mode;
    PyStatusValue status = api.Py_PreInitialize(&pre);
    void* config = config_buffer;
    api.PyConfig_InitIsolatedConfig(config);
    char* argv[] = {argv0, NULL};
    if (status.type == 0) status = api.PyConfig_SetBytesArgv(config, 1, argv);
    if (status.type == 0) status = api.Py_InitializeFromConfig(config);
    api.PyConfig_Clear(config);
    return status;
}

/* Start the interpreter like the recorded executable would; caller holds runtime_lock.
   Isolated configuration: the host's PYTHONHOME/PYTHONPATH/user site cannot redirect it, and
   a failure comes back as a status (a message), never as an exit of the host.  On return the
   GIL is released (the main thread state is saved and kept forever). */
static int start_interpreter(const RecordedEnvironment* env, const char* source, char* error,
                             size_t size)
{
    char recorded_mm[16], library_mm[16];
    major_minor(env->version, recorded_mm, sizeof(recorded_mm));
    major_minor(api.Py_GetVersion(), library_mm, sizeof(library_mm));
    const char* chosen_executable = getenv(ENV_EXECUTABLE);
    int executable_overridden = chosen_executable && *chosen_executable;
    int same_version = !recorded_mm[0] || strcmp(recorded_mm, library_mm) == 0;
    if (!same_version && !executable_overridden) {
        snprintf(error, size, "libpython %s is Python %s, but the FMU's environment is Python %s "
                 "(recorded executable %s): its site-packages cannot be imported by %s. Unset %s, "
                 "or set %s to a Python %s interpreter that has numpy, scipy, numba and "
                 "pythonfmu installed (docs/FMU.md)", source, library_mm, recorded_mm,
                 env->executable[0] ? env->executable : "(none)", library_mm, ENV_LIBRARY,
                 ENV_EXECUTABLE, library_mm);
        return 0;
    }
    const char* executable = choose(ENV_EXECUTABLE, env->executable);
    const char* home = getenv(ENV_HOME);
    const char* home_source = ENV_HOME;
    int executable_gone = executable[0] && access(executable, X_OK) != 0;
    if (executable_gone && executable_overridden) {
        snprintf(error, size, "%s=%s is not an executable file; set it to a Python %s "
                 "interpreter with the FMU's packages (or unset it to use the recorded %s)",
                 ENV_EXECUTABLE, executable, library_mm,
                 env->executable[0] ? env->executable : "environment");
        return 0;
    }
    if (executable_gone) {
        /* the build's interpreter is gone (deleted venv): start from the recorded home; the
           import of the slave then says what is missing (python_runtime_hint) */
        snprintf(runtime_hint, sizeof(runtime_hint), "the FMU was built with %.1000s (Python %s), "
                 "which no longer exists; Python was started from its home %.1000s without that "
                 "environment's packages. Set %s to a Python %s interpreter that has numpy, "
                 "scipy, numba and pythonfmu installed, or rebuild the FMU (docs/FMU.md)",
                 executable, env->version, env->home[0] ? env->home : "(none recorded)",
                 ENV_EXECUTABLE, library_mm);
        executable = "";
        if (!home || !*home) {
            home = env->home;
            home_source = "the recorded home";
        }
    } else {
        snprintf(runtime_hint, sizeof(runtime_hint), "the FMU runs the Python environment of "
                 "%s%s (Python %s); set %s to a Python %s interpreter that has numpy, scipy, "
                 "numba and pythonfmu installed (docs/FMU.md)",
                 executable[0] ? executable : "(none)",
                 executable_overridden ? " (from " ENV_EXECUTABLE ")" : "", library_mm,
                 ENV_EXECUTABLE, library_mm);
    }
    char argv0[TEXT_SIZE];
    if (executable[0]) copy_text(argv0, sizeof(argv0), executable);
    else if (home && *home) /* no executable: CPython finds its prefix from this path */
        snprintf(argv0, sizeof(argv0), "%.4000s/bin/python%s", home, library_mm);
    else copy_text(argv0, sizeof(argv0), "python3");
    /* The isolated pre-configuration leaves the host's locale alone (no setlocale, no C
       locale coercion); in a host running with the C locale the file system encoding would
       then be ASCII and a non-ASCII resources path would not import: UTF-8 mode (PEP 540),
       set only where PyPreConfigValue is CPython's layout (3.8 .. 3.13) */
    int minor = 0, utf8_mode = 0;
    int layout_known = sscanf(library_mm, "3.%d", &minor) == 1 && minor >= 8 && minor <= 13;
    PyStatusValue status = initialize_isolated(home, argv0, layout_known, &utf8_mode);
    if (status.type != 0 || !api.Py_IsInitialized()) {
        char why[1024];
        status_text(status, why, sizeof(why));
        snprintf(error, size, "Python %s from %s did not start: %s (program name %s, home %s%s%s%s"
                 "). Unset %s, or set %s to a Python %s interpreter with the FMU's packages "
                 "(recorded: %s; docs/FMU.md)", library_mm, source, why, argv0,
                 home && *home ? home : "from the program name",
                 home && *home ? " from " : "", home && *home ? home_source : "",
                 getenv("PYTHONHOME") ? "; PYTHONHOME is ignored" : "", ENV_HOME,
                 ENV_EXECUTABLE, library_mm, env->executable[0] ? env->executable : "(none)");
        return 0;
    }
    if (same_version) extend_sys_path(env);
    const char* pythonhome = getenv("PYTHONHOME");
    snprintf(runtime_info, sizeof(runtime_info),
             "started Python %.40s from %.1000s (isolated%s; program name %.1000s%s%.1000s%s%s%s)",
             api.Py_GetVersion(), source, utf8_mode ? ", UTF-8 mode" : "", argv0,
             home && *home ? ", home " : "",
             home && *home ? home : "",
             same_version ? "" : "; the recorded sys.path of another Python version skipped",
             pythonhome ? "; PYTHONHOME ignored: " : "", pythonhome ? pythonhome : "");
    api.PyEval_SaveThread();
    return 1;
}

/* Open the recorded (or overriding) libpython in global scope; its handle or NULL. */
static void* open_library(const RecordedEnvironment* env, char* error, size_t size)
{
    const char* library = choose(ENV_LIBRARY, env->library);
    if (!library[0]) {
        snprintf(error, size, "no libpython: %s %s and %s is not set (set it to the shared "
                 "libpython of a Python with numpy, scipy, numba and pythonfmu, built with "
                 "--enable-shared, and %s to its interpreter; or rebuild the FMU)", env->file,
                 env->found ? "names none" : "cannot be read", ENV_LIBRARY, ENV_EXECUTABLE);
        return NULL;
    }
    /* RTLD_GLOBAL: extension modules (numpy, llvmlite) resolve Py* from the global scope */
    void* handle = dlopen(library, RTLD_NOW | RTLD_GLOBAL);
    if (!handle) {
        const char* from = getenv(ENV_LIBRARY) && *getenv(ENV_LIBRARY)
                               ? "from " ENV_LIBRARY : "recorded in resources/" ENVIRONMENT_FILE;
        snprintf(error, size, "cannot load libpython %s (%s): %s. Set %s to the shared "
                 "libpython of a Python %s with numpy, scipy, numba and pythonfmu (and %s to "
                 "its interpreter), or rebuild the FMU (docs/FMU.md)", library, from, dlerror(),
                 ENV_LIBRARY, env->version[0] ? env->version : "3", ENV_EXECUTABLE);
    }
    return handle;
}

/* One bundled runtime per process, whichever FMU binary (or reloaded copy of one: fmpy
   unloads the binary after each simulation, and a Python host may extract an FMU many times)
   started it: its API table and namespace live in memory that outlives the binary, found
   through this environment variable of the process ("<pid>:<address>": a child process
   inherits the variable, not the runtime, and ignores it). */
#define ENV_SHARED "WETCLUTCH_FMU_RUNTIME"
#define SHARED_MAGIC "wetclutch-rt-1"
typedef struct {
    char magic[16];
    char version_mm[16];
    PyApi api;
    Lmid_t namespace_id;
    char started_by[TEXT_SIZE]; /* the resources folder of the FMU that started it */
} SharedRuntime;
static SharedRuntime* shared_runtime = NULL;
static int runtime_bundled = 0;

static SharedRuntime* find_shared_runtime(void)
{
    const char* value = getenv(ENV_SHARED);
    long pid = 0;
    void* address = NULL;
    if (!value || sscanf(value, "%ld:%p", &pid, &address) != 2 || pid != (long)getpid()
        || !address)
        return NULL;
    SharedRuntime* found = (SharedRuntime*)address;
    return strcmp(found->magic, SHARED_MAGIC) == 0 ? found : NULL;
}

/* The notice sink of the calling thread (python_runtime_set_notice): where the bundled
   runtime's boot module reports, synchronously, that kernels are about to compile. */
static __thread RuntimeNoticeSink notice_sink = NULL;
static __thread void* notice_context = NULL;

/* Called from Python (the boot module, through ctypes) with the GIL held. */
static void runtime_notice(const char* text)
{
    if (notice_sink) notice_sink(notice_context, text ? text : "");
    else fprintf(stderr, "wetclutch FMU: %s\n", text ? text : "");
}

void python_runtime_set_notice(RuntimeNoticeSink sink, void* context)
{
    notice_sink = sink;
    notice_context = context;
    if (!runtime_bundled || !api_ready) return;
    /* the boot module calls this binary's runtime_notice only while a sink is set: another
       copy of the binary may have been unloaded since it last called */
    PyObject* boot = api.PyImport_ImportModule("wetclutch_runtime_boot");
    unsigned long long address = sink ? (unsigned long long)(uintptr_t)&runtime_notice : 0ULL;
    PyObject* result = boot ? call_attr(boot, "set_notice", api.Py_BuildValue("(K)", address))
                            : NULL;
    if (!result && api.PyErr_Occurred()) api.PyErr_Clear();
    if (result) api.Py_DecRef(result);
    if (boot) api.Py_DecRef(boot);
}

/* resources_dir/relative into out; 0 if it does not fit. */
static int resource_path(const char* resources_dir, const char* relative, char* out, size_t size)
{
    return snprintf(out, size, "%s/%s", resources_dir, relative) < (int)size;
}

/* A self-contained FMU: its own libpython (resources/python) loaded with dlmopen in a link-map
   namespace of its own, so that it never meets a host's libpython (a Python host of another
   version, or one without numba), its libraries (libffi, libstdc++, ...) opened into the same
   namespace first, then started isolated with its home in the resources and the boot module
   run (wetclutch_runtime_boot.boot).  Caller holds runtime_lock; on success the GIL is
   released. */
static int start_bundled(const char* resources_dir, const RecordedEnvironment* env, char* error,
                         size_t size)
{
    char library[TEXT_SIZE], home[TEXT_SIZE], path[TEXT_SIZE];
    if (!resource_path(resources_dir, env->library, library, sizeof(library))
        || !resource_path(resources_dir, env->home, home, sizeof(home))) {
        snprintf(error, size, "the resources path %.1000s is too long for the FMU's runtime",
                 resources_dir);
        return 0;
    }
    void* handle = dlmopen(LM_ID_NEWLM, library, RTLD_NOW | RTLD_LOCAL);
    if (!handle) {
        snprintf(error, size, "cannot load the FMU's own Python runtime %s: %s. The FMU needs "
                 "Linux x86_64 with the GNU C library (glibc %s or later, the build machine's) "
                 "and a complete resources folder (docs/FMU.md, \"Self-contained FMU\")",
                 library, dlerror(), gnu_get_libc_version_built());
        return 0;
    }
    Lmid_t namespace_id = LM_ID_BASE;
    if (dlinfo(handle, RTLD_DI_LMID, &namespace_id) != 0) {
        snprintf(error, size, "the link-map namespace of %s is unknown: %s", library, dlerror());
        return 0;
    }
    /* Thread-specific data keys: each C library of the process numbers its keys from 0, but
       the slots they index are in the thread's one descriptor, shared by both: the host's keys
       (a Python host's own thread state, measured with Python 3.12: PyGILState_Ensure crashed)
       and this runtime's would be the same slots.  The runtime's C library takes its first
       RESERVED_KEYS keys for nothing, so that its own come after any the host uses. */
    void* libc = dlmopen(namespace_id, "libc.so.6", RTLD_NOW | RTLD_LOCAL);
    int (*key_create)(pthread_key_t*, void (*)(void*)) =
        libc ? (int (*)(pthread_key_t*, void (*)(void*)))dlsym(libc, "pthread_key_create") : NULL;
    if (!key_create) {
        snprintf(error, size, "the C library of the FMU's runtime namespace has no "
                 "pthread_key_create: %s", dlerror());
        return 0;
    }
    for (int i = 0; i < RESERVED_KEYS; ++i) {
        pthread_key_t unused;
        if (key_create(&unused, NULL) != 0) break;
    }
    for (int i = 0; i < env->n_preload; ++i) {
        if (!resource_path(resources_dir, env->preload[i], path, sizeof(path))
            || !dlmopen(namespace_id, path, RTLD_NOW | RTLD_LOCAL)) {
            snprintf(error, size, "cannot load the FMU's library %s into its runtime: %s "
                     "(docs/FMU.md, \"Self-contained FMU\")", path, dlerror());
            return 0;
        }
    }
    const char* missing = resolve_api(handle);
    if (missing) {
        snprintf(error, size, "%s lacks the Python C API function %s", library, missing);
        return 0;
    }
    char version_mm[16];
    major_minor(api.Py_GetVersion(), version_mm, sizeof(version_mm));
    char argv0[TEXT_SIZE];
    snprintf(argv0, sizeof(argv0), "%.4000s/bin/python%s", home, version_mm);
    /* UTF-8 mode: file names are UTF-8 also in a host running with the C locale */
    int utf8_mode = 0;
    PyStatusValue status = initialize_isolated(home, argv0, 1, &utf8_mode);
    if (status.type != 0 || !api.Py_IsInitialized()) {
        char why[1024];
        status_text(status, why, sizeof(why));
        snprintf(error, size, "the FMU's own Python %s (home %s) did not start: %s; its "
                 "resources folder is incomplete: rebuild the FMU (docs/FMU.md)", version_mm,
                 home, why);
        return 0;
    }
    /* resources/ on sys.path, then the boot module: ctypes and LLVM bound to this libpython,
       numba's settings pinned, bytecode never written (wetclutch_runtime_boot.py) */
    PyObject* sys = api.PyImport_ImportModule("sys");
    PyObject* sys_path = sys ? api.PyObject_GetAttrString(sys, "path") : NULL;
    PyObject* entry = api.PyUnicode_FromString(resources_dir);
    if (sys_path && entry) api.PyList_Insert(sys_path, 0, entry);
    if (entry) api.Py_DecRef(entry);
    if (sys_path) api.Py_DecRef(sys_path);
    if (sys) api.Py_DecRef(sys);
    PyObject* boot = api.PyImport_ImportModule(env->boot[0] ? env->boot : "wetclutch_runtime_boot");
    PyObject* result = boot ? call_attr(boot, "boot", api.Py_BuildValue(
                                  "(ssK)", resources_dir, library,
                                  (unsigned long long)(uintptr_t)&runtime_notice))
                            : NULL;
    if (!result) {
        char* text = python_exception_text(&api);
        snprintf(error, size, "the FMU's own Python runtime did not boot: %.3000s", text);
        free(text);
        if (boot) api.Py_DecRef(boot);
        return 0;
    }
    char boot_info[TEXT_SIZE];
    python_str(&api, result, boot_info, sizeof(boot_info));
    api.Py_DecRef(result);
    api.Py_DecRef(boot);
    snprintf(runtime_info, sizeof(runtime_info), "started the FMU's own Python %.40s from "
             "resources/%.1000s in a link-map namespace of its own (isolated, UTF-8 mode; %.3000s)",
             api.Py_GetVersion(), env->library, boot_info);
    snprintf(runtime_hint, sizeof(runtime_hint), "the FMU runs its own Python runtime "
             "(resources/%s): rebuild the FMU if a module is missing (docs/FMU.md)",
             env->home);
    SharedRuntime* published = calloc(1, sizeof(SharedRuntime)); /* never freed: see above */
    if (published) {
        copy_text(published->magic, sizeof(published->magic), SHARED_MAGIC);
        copy_text(published->version_mm, sizeof(published->version_mm), version_mm);
        published->api = api;
        published->namespace_id = namespace_id;
        copy_text(published->started_by, sizeof(published->started_by), resources_dir);
        char value[64];
        snprintf(value, sizeof(value), "%ld:%p", (long)getpid(), (void*)published);
        setenv(ENV_SHARED, value, 1);
        shared_runtime = published;
    }
    api.PyEval_SaveThread();
    return 1;
}

/* The runtime another FMU (or an unloaded copy of this binary) started in this process: used
   if it is the same Python version; this FMU's own libraries are opened into its namespace and
   its own runtime folders appended to sys.path (wetclutch_runtime_boot.adopt), so that a
   module only this FMU ships is found. */
static int adopt_bundled(SharedRuntime* found, const char* resources_dir,
                         const RecordedEnvironment* env, char* error, size_t size)
{
    char version_mm[16];
    major_minor(env->version, version_mm, sizeof(version_mm));
    if (strcmp(version_mm, found->version_mm) != 0) {
        snprintf(error, size, "this process already runs the Python %s runtime of another "
                 "FMU (%.1000s); this FMU's is Python %s, and one process holds one: run the "
                 "FMUs in separate processes, or build them with the same Python",
                 found->version_mm, found->started_by, version_mm);
        return 0;
    }
    char path[TEXT_SIZE];
    for (int i = 0; i < env->n_preload; ++i)
        if (resource_path(resources_dir, env->preload[i], path, sizeof(path)))
            dlmopen(found->namespace_id, path, RTLD_NOW | RTLD_LOCAL); /* a failure: its module
                                                                           reports on import */
    api = found->api;
    shared_runtime = found;
    int gil = api.PyGILState_Ensure();
    PyObject* boot = api.PyImport_ImportModule("wetclutch_runtime_boot");
    PyObject* result = boot ? call_attr(boot, "adopt", api.Py_BuildValue("(s)", resources_dir))
                            : NULL;
    if (!result) {
        char* text = python_exception_text(&api);
        snprintf(error, size, "the FMU runtime already in this process (started by %.1000s) "
                 "cannot take this FMU: %.2000s", found->started_by, text);
        free(text);
    } else {
        api.Py_DecRef(result);
    }
    if (boot) api.Py_DecRef(boot);
    api.PyGILState_Release(gil);
    if (!result) return 0;
    snprintf(runtime_info, sizeof(runtime_info), "using the FMU Python runtime %.40s already "
             "started in this process (link-map namespace of its own, by %.1000s)",
             api.Py_GetVersion(), found->started_by);
    snprintf(runtime_hint, sizeof(runtime_hint), "the FMU runs the FMU Python runtime started "
             "by %.1000s: rebuild the FMU if a module is missing (docs/FMU.md)",
             found->started_by);
    return 1;
}

static int acquire_locked(const char* resources_dir, char* error, size_t size)
{
    if (api_ready) return 1;
    if (start_failed) {
        snprintf(error, size, "%s (an earlier start in this process failed; CPython cannot be "
                 "started twice)", start_error);
        return 0;
    }
    RecordedEnvironment env;
    read_environment(resources_dir, &env);
    if (env.bundled) { /* self-contained: never the host's Python, whatever it is */
        runtime_bundled = 1;
        SharedRuntime* found = find_shared_runtime();
        int started = found ? adopt_bundled(found, resources_dir, &env, error, size)
                            : start_bundled(resources_dir, &env, error, size);
        runtime_origin = started ? PY_ORIGIN_STARTED : PY_ORIGIN_NONE;
        if (!started) {
            start_failed = 1;
            copy_text(start_error, sizeof(start_error), error);
        }
        free_environment(&env);
        api_ready = started;
        return started;
    }
    /* Python's symbols already in the global scope (a Python host, a host linked with
       libpython, or another FMU that loaded it) are used: one libpython per process. */
    void* handle = dlopen(NULL, RTLD_NOW);
    const char* source = "the process";
    if (!handle || !dlsym(handle, "Py_IsInitialized")) {
        handle = open_library(&env, error, size);
        source = choose(ENV_LIBRARY, env.library);
    }
    const char* missing = handle ? resolve_api(handle) : "Py_IsInitialized";
    int ok = handle != NULL && missing == NULL;
    if (handle && missing)
        snprintf(error, size, "%s lacks the Python C API function %s", source, missing);
    if (ok && api.Py_IsInitialized()) {
        runtime_origin = PY_ORIGIN_HOST;
        snprintf(runtime_info, sizeof(runtime_info),
                 "using the Python already running in this process (%.40s; symbols from %s)",
                 api.Py_GetVersion(), source);
    } else if (ok) {
        ok = start_interpreter(&env, source, error, size);
        runtime_origin = ok ? PY_ORIGIN_STARTED : PY_ORIGIN_NONE;
        if (!ok) {
            start_failed = 1; /* the attempt may have half-initialised CPython */
            copy_text(start_error, sizeof(start_error), error);
        }
    }
    free_environment(&env);
    api_ready = ok;
    return ok;
}

const PyApi* python_runtime_acquire(const char* resources_dir, char* error, size_t error_size,
                                    PyOrigin* origin, const char** info)
{
    pthread_mutex_lock(&runtime_lock);
    int ok = acquire_locked(resources_dir, error, error_size);
    pthread_mutex_unlock(&runtime_lock);
    if (origin) *origin = runtime_origin;
    if (info) *info = runtime_info;
    return ok ? &api : NULL;
}

void python_runtime_prepare_import(const char* resources_dir, const char* module_name)
{
    if (!runtime_bundled || !api_ready) return;
    PyObject* boot = api.PyImport_ImportModule("wetclutch_runtime_boot");
    PyObject* result = boot ? call_attr(boot, "prepare", api.Py_BuildValue(
                                  "(ss)", resources_dir, module_name))
                            : NULL;
    if (!result && api.PyErr_Occurred()) api.PyErr_Clear(); /* the import then reports */
    if (result) api.Py_DecRef(result);
    if (boot) api.Py_DecRef(boot);
}

int python_runtime_is_bundled(void)
{
    return runtime_bundled;
}

const char* python_runtime_hint(void)
{
    return runtime_origin == PY_ORIGIN_STARTED ? runtime_hint : "";
}

void python_str(const PyApi* py, PyObject* obj, char* buf, size_t size)
{
    buf[0] = '\0';
    PyObject* text = obj ? py->PyObject_Str(obj) : NULL;
    const char* utf8 = text ? py->PyUnicode_AsUTF8AndSize(text, NULL) : NULL;
    snprintf(buf, size, "%s", utf8 ? utf8 : "?");
    if (text) py->Py_DecRef(text);
    if (py->PyErr_Occurred()) py->PyErr_Clear();
}

char* python_exception_text(const PyApi* py)
{
    PyObject *type = NULL, *value = NULL, *tb = NULL;
    py->PyErr_Fetch(&type, &value, &tb);
    py->PyErr_NormalizeException(&type, &value, &tb);
    char* text = NULL;
    PyObject* traceback = py->PyImport_ImportModule("traceback");
    PyObject* none = py->Py_BuildValue("");
    PyObject* lines = NULL;
    if (traceback && type) {
        PyObject* args = py->Py_BuildValue("(OOO)", type, value ? value : none, tb ? tb : none);
        PyObject* fn = py->PyObject_GetAttrString(traceback, "format_exception");
        lines = (fn && args) ? py->PyObject_CallObject(fn, args) : NULL;
        if (fn) py->Py_DecRef(fn);
        if (args) py->Py_DecRef(args);
    }
    if (lines) {
        PyObject* empty = py->PyUnicode_FromString("");
        PyObject* joined = NULL;
        if (empty) {
            PyObject* join = py->PyObject_GetAttrString(empty, "join");
            PyObject* args = py->Py_BuildValue("(O)", lines);
            joined = (join && args) ? py->PyObject_CallObject(join, args) : NULL;
            if (join) py->Py_DecRef(join);
            if (args) py->Py_DecRef(args);
            py->Py_DecRef(empty);
        }
        const char* utf8 = joined ? py->PyUnicode_AsUTF8AndSize(joined, NULL) : NULL;
        if (utf8) text = strdup(utf8);
        if (joined) py->Py_DecRef(joined);
        py->Py_DecRef(lines);
    }
    if (!text) { /* traceback itself failed: the exception's str at least */
        char buf[TEXT_SIZE];
        python_str(py, value ? value : type, buf, sizeof(buf));
        text = strdup(type ? buf : "unknown error (no Python exception set)");
    }
    if (py->PyErr_Occurred()) py->PyErr_Clear();
    if (none) py->Py_DecRef(none);
    if (traceback) py->Py_DecRef(traceback);
    if (type) py->Py_DecRef(type);
    if (value) py->Py_DecRef(value);
    if (tb) py->Py_DecRef(tb);
    return text ? text : strdup("(out of memory)");
}
