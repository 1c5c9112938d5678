/*
 * Finding, loading and starting CPython for the FMU binary; see python_runtime.h for the
 * contract and docs/FMU.md for the environment variables.
 */
#define _GNU_SOURCE
#include "python_runtime.h"

#include <dlfcn.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

/* Written by build_fmu.py into the FMU's resources: key=value lines, `path` repeated. */
#define ENVIRONMENT_FILE "python_environment.txt"
#define MAX_RECORDED_PATHS 64
#define TEXT_SIZE 4096

/* Environment variables that override the recorded environment (docs/FMU.md). */
#define ENV_LIBRARY "WETCLUTCH_PYTHON_LIBRARY"
#define ENV_EXECUTABLE "WETCLUTCH_PYTHON_EXECUTABLE"
#define ENV_HOME "WETCLUTCH_PYTHON_HOME"
#define ENV_PATH "WETCLUTCH_PYTHON_PATH"

typedef struct {
    char library[TEXT_SIZE];
    char executable[TEXT_SIZE];
    char home[TEXT_SIZE];
    char version[64];
    int n_paths;
    char* paths[MAX_RECORDED_PATHS];
} RecordedEnvironment;

static pthread_mutex_t runtime_lock = PTHREAD_MUTEX_INITIALIZER;
static PyApi api;
static int api_ready = 0;
static PyOrigin runtime_origin = PY_ORIGIN_NONE;
static char runtime_info[2 * TEXT_SIZE];
/* Py_SetProgramName/Py_SetPythonHome keep the pointers: the strings live as long as the
   process (this binary is never unloaded while Python runs code it started). */
static wchar_t* program_name_w = NULL;
static wchar_t* home_w = NULL;

static const char* const SYMBOLS[] = {
    "Py_IsInitialized", "Py_InitializeEx", "PyEval_SaveThread", "PyGILState_Ensure",
    "PyGILState_Release", "Py_GetVersion", "Py_DecodeLocale", "PyImport_ImportModule",
    "PyObject_GetAttrString", "PyObject_HasAttrString", "PyObject_CallObject", "PyObject_Call",
    "Py_BuildValue", "PyObject_IsTrue", "PyObject_IsSubclass", "PyObject_IsInstance",
    "PyObject_Str", "Py_IncRef", "Py_DecRef", "PyList_New", "PyList_SetItem", "PyList_GetItem",
    "PyList_Size", "PyList_Insert", "PyList_SetSlice", "PySequence_GetItem", "PySequence_Size",
    "PySequence_Contains", "PyDict_Values", "PyModule_GetDict", "PyLong_FromLong",
    "PyLong_AsLong", "PyFloat_FromDouble", "PyFloat_AsDouble", "PyBool_FromLong",
    "PyUnicode_FromString", "PyUnicode_AsUTF8AndSize", "PyBytes_FromStringAndSize",
    "PyBytes_AsStringAndSize", "PyErr_Occurred", "PyErr_Fetch", "PyErr_NormalizeException",
    "PyErr_Clear",
};
/* Optional: resolved when present, NULL otherwise (the last two members of PyApi). */
static const char* const OPTIONAL_SYMBOLS[] = {"Py_SetProgramName", "Py_SetPythonHome"};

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

static void read_environment(const char* resources_dir, RecordedEnvironment* env)
{
    memset(env, 0, sizeof(*env));
    char file[TEXT_SIZE];
    snprintf(file, sizeof(file), "%s/%s", resources_dir, ENVIRONMENT_FILE);
    FILE* f = fopen(file, "r");
    if (!f) return;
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
        else if (strcmp(key, "path") == 0 && env->n_paths < MAX_RECORDED_PATHS)
            env->paths[env->n_paths++] = strdup(value);
    }
    fclose(f);
}

static void free_environment(RecordedEnvironment* env)
{
    for (int i = 0; i < env->n_paths; ++i) free(env->paths[i]);
    env->n_paths = 0;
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
            Py_ssize_t position = 0;
            for (char* save = NULL, *p = strtok_r(copy, ":", &save); p;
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

/* Start the interpreter like the recorded executable would; caller holds runtime_lock.
   On return the GIL is released (the main thread state is saved and kept forever). */
static int start_interpreter(const RecordedEnvironment* env, const char* source, char* error,
                             size_t size)
{
    const char* executable = choose(ENV_EXECUTABLE, env->executable);
    const char* home = getenv(ENV_HOME);
    if (executable[0] && access(executable, X_OK) != 0) {
        /* the build's interpreter is gone (deleted venv): fall back to the recorded home */
        executable = "";
        if (!home || !*home) home = env->home;
    }
    if (api.Py_SetProgramName && executable[0]) {
        program_name_w = api.Py_DecodeLocale(executable, NULL);
        if (program_name_w) api.Py_SetProgramName(program_name_w);
    }
    if (home && *home) {
        if (api.Py_SetPythonHome) {
            home_w = api.Py_DecodeLocale(home, NULL);
            if (home_w) api.Py_SetPythonHome(home_w);
        } else if (!getenv("PYTHONHOME")) {
            setenv("PYTHONHOME", home, 0); /* no legacy configuration API in this Python */
        }
    } else if (!api.Py_SetProgramName && env->home[0] && !getenv("PYTHONHOME")) {
        setenv("PYTHONHOME", env->home, 0);
    }
    api.Py_InitializeEx(0); /* 0: leave the host's signal handlers alone */
    if (!api.Py_IsInitialized()) {
        snprintf(error, size, "Py_InitializeEx failed (program name '%s', home '%s')",
                 executable, home ? home : "");
        return 0;
    }
    extend_sys_path(env);
    snprintf(runtime_info, sizeof(runtime_info),
             "started Python %.40s from %.1000s (program name %.1000s%s%.1000s)", api.Py_GetVersion(),
             source, executable[0] ? executable : "(none)",
             home && *home ? ", home " : "", home && *home ? home : "");
    api.PyEval_SaveThread();
    return 1;
}

/* Open the recorded (or overriding) libpython in global scope; its handle or NULL. */
static void* open_library(const RecordedEnvironment* env, char* error, size_t size)
{
    const char* library = choose(ENV_LIBRARY, env->library);
    if (!library[0]) {
        snprintf(error, size, "no libpython: %s names none and %s is not set (the FMU needs "
                 "a Python built with --enable-shared)", ENVIRONMENT_FILE, ENV_LIBRARY);
        return NULL;
    }
    /* RTLD_GLOBAL: extension modules (numpy, llvmlite) resolve Py* from the global scope */
    void* handle = dlopen(library, RTLD_NOW | RTLD_GLOBAL);
    if (!handle)
        snprintf(error, size, "cannot load libpython %s: %s (set %s to a libpython %s)",
                 library, dlerror(), ENV_LIBRARY, env->version);
    return handle;
}

static int acquire_locked(const char* resources_dir, char* error, size_t size)
{
    if (api_ready) return 1;
    RecordedEnvironment env;
    read_environment(resources_dir, &env);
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
