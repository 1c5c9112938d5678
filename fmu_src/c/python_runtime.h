/*
 * The embedded CPython of the project's FMU binary: the part of the C API it uses, resolved
 * at run time with dlsym, and how the interpreter is found, started and shared.
 *
 * Contract (docs/FMU.md, "The FMU binary" and "Self-contained FMU"):
 * - A self-contained FMU (resources/python_environment.txt says runtime=bundled) always runs
 *   its own libpython (resources/python), loaded with dlmopen in a link-map namespace of its
 *   own, never a host's Python; one such runtime per process, shared by every FMU binary and
 *   every reloaded copy of one (published in $WETCLUTCH_FMU_RUNTIME); the points below are
 *   about the environment-bound FMU.
 * - No link-time dependency on a libpython: if the process already has Python's symbols in
 *   its global scope (a Python host, or another FMU that started it), they are used; else the
 *   libpython recorded at build time in resources/python_environment.txt (or
 *   $WETCLUTCH_PYTHON_LIBRARY) is opened with RTLD_NOW | RTLD_GLOBAL, so that extension
 *   modules (numpy, numba, llvmlite) find its symbols.
 * - An interpreter that is already initialised is never initialised again and never
 *   finalised: every call takes the GIL with PyGILState_Ensure/Release.
 * - An interpreter this binary starts gets an isolated configuration
 *   (PyConfig_InitIsolatedConfig + Py_InitializeFromConfig, whose status is checked: a
 *   failure is a message, never an exit of the host; PYTHONHOME, PYTHONPATH and the user's
 *   site folder are ignored), program name = the recorded executable (hence its venv and
 *   site-packages), and the recorded sys.path entries added only when the library's
 *   major.minor version is the recorded one.  It is never finalised: the process exit tears
 *   it down with the process, which cannot race the static destructors of libstdc++ or LLVM
 *   (libllvmlite.so).
 * - A start that failed is not retried in the same process (a half-initialised CPython
 *   cannot be initialised again): later instantiations get the same message.
 * Only types, no Python.h: objects are opaque pointers, the GIL state an int.
 */
#ifndef WETCLUTCH_PYTHON_RUNTIME_H
#define WETCLUTCH_PYTHON_RUNTIME_H

#include <stddef.h>
#include <sys/types.h>
#include <wchar.h>

typedef struct PyObjectOpaque PyObject;
typedef ssize_t Py_ssize_t;
/* PyPreConfig of CPython 3.8 .. 3.13 on POSIX (Include/cpython/initconfig.h: ten ints, no
   MS_WINDOWS member); only utf8_mode is set, and only for those versions. */
typedef struct {
    int config_init, parse_argv, isolated, use_environment, configure_locale, coerce_c_locale,
        coerce_c_locale_warn, utf8_mode, dev_mode, allocator;
    int reserve[54]; /* room, should a later version append members */
} PyPreConfigValue;
/* PyStatus of the C API (same layout in CPython 3.8 .. 3.13): _type 0 ok, 1 error, 2 exit. */
typedef struct {
    int type;
    const char* func;
    const char* err_msg;
    int exitcode;
} PyStatusValue;

/* The C API functions used, in the order of the symbol table in python_runtime.c. */
typedef struct {
    int (*Py_IsInitialized)(void);
    void* (*PyEval_SaveThread)(void);
    int (*PyGILState_Ensure)(void);
    void (*PyGILState_Release)(int);
    const char* (*Py_GetVersion)(void);
    wchar_t* (*Py_DecodeLocale)(const char*, size_t*);
    PyObject* (*PyImport_ImportModule)(const char*);
    PyObject* (*PyObject_GetAttrString)(PyObject*, const char*);
    int (*PyObject_HasAttrString)(PyObject*, const char*);
    PyObject* (*PyObject_CallObject)(PyObject*, PyObject*);
    PyObject* (*PyObject_Call)(PyObject*, PyObject*, PyObject*);
    PyObject* (*Py_BuildValue)(const char*, ...);
    int (*PyObject_IsTrue)(PyObject*);
    int (*PyObject_IsSubclass)(PyObject*, PyObject*);
    int (*PyObject_IsInstance)(PyObject*, PyObject*);
    PyObject* (*PyObject_Str)(PyObject*);
    void (*Py_IncRef)(PyObject*);
    void (*Py_DecRef)(PyObject*);
    PyObject* (*PyList_New)(Py_ssize_t);
    int (*PyList_SetItem)(PyObject*, Py_ssize_t, PyObject*);
    PyObject* (*PyList_GetItem)(PyObject*, Py_ssize_t);
    Py_ssize_t (*PyList_Size)(PyObject*);
    int (*PyList_Insert)(PyObject*, Py_ssize_t, PyObject*);
    int (*PyList_SetSlice)(PyObject*, Py_ssize_t, Py_ssize_t, PyObject*);
    PyObject* (*PySequence_GetItem)(PyObject*, Py_ssize_t);
    Py_ssize_t (*PySequence_Size)(PyObject*);
    int (*PySequence_Contains)(PyObject*, PyObject*);
    PyObject* (*PyDict_Values)(PyObject*);
    PyObject* (*PyModule_GetDict)(PyObject*);
    PyObject* (*PyLong_FromLong)(long);
    long (*PyLong_AsLong)(PyObject*);
    PyObject* (*PyFloat_FromDouble)(double);
    double (*PyFloat_AsDouble)(PyObject*);
    PyObject* (*PyBool_FromLong)(long);
    PyObject* (*PyUnicode_FromString)(const char*);
    const char* (*PyUnicode_AsUTF8AndSize)(PyObject*, Py_ssize_t*);
    PyObject* (*PyBytes_FromStringAndSize)(const char*, Py_ssize_t);
    int (*PyBytes_AsStringAndSize)(PyObject*, char**, Py_ssize_t*);
    PyObject* (*PyErr_Occurred)(void);
    void (*PyErr_Fetch)(PyObject**, PyObject**, PyObject**);
    void (*PyErr_NormalizeException)(PyObject**, PyObject**, PyObject**);
    void (*PyErr_Clear)(void);
    /* the initialisation configuration (PEP 587, CPython >= 3.8); PyConfig is an opaque
       buffer filled by PyConfig_InitIsolatedConfig, PyStatus returned by value */
    void (*PyPreConfig_InitIsolatedConfig)(void*);
    PyStatusValue (*Py_PreInitialize)(const void*);
    void (*PyConfig_InitIsolatedConfig)(void*);
    PyStatusValue (*PyConfig_SetBytesArgv)(void*, Py_ssize_t, char* const*);
    PyStatusValue (*Py_InitializeFromConfig)(const void*);
    void (*PyConfig_Clear)(void*);
    /* optional: legacy pre-initialisation home (CPython <= 3.12 at least); honoured by
       Py_InitializeFromConfig when PyConfig.home is unset */
    void (*Py_SetPythonHome)(const wchar_t*);
} PyApi;

/* Where the interpreter came from (reported in the log at instantiation). */
typedef enum {
    PY_ORIGIN_NONE = 0,
    PY_ORIGIN_HOST,     /* already initialised in this process: the host's (or another FMU's) */
    PY_ORIGIN_STARTED   /* started by this binary from the recorded environment */
} PyOrigin;

/*
 * Make the interpreter usable; idempotent and thread-safe.  resources_dir is the FMU's
 * resources folder (holds python_environment.txt).  Returns the API table, or NULL with a
 * message naming what was tried in error[0..error_size).  *origin and info (a line for the
 * log: version, library, program name) describe the interpreter.
 */
const PyApi* python_runtime_acquire(const char* resources_dir, char* error, size_t error_size,
                                    PyOrigin* origin, const char** info);

/*
 * What the FMU's Python environment is and how to fix it, for a message after a failed import
 * of the slave module (e.g. a deleted build venv): the recorded executable, whether it still
 * exists, and the variable that selects another (WETCLUTCH_PYTHON_EXECUTABLE).  "" when the
 * interpreter is the host's own.
 */
const char* python_runtime_hint(void);

/*
 * Where the bundled runtime's notices go from the calling thread (a message that the numba
 * kernels are about to compile, said before they do): sink(context, text), or stderr when
 * none is set.  fmi2Instantiate sets its instance's logger for the time of the call.
 */
typedef void (*RuntimeNoticeSink)(void* context, const char* text);
/* Before the import of an FMU's slave module (GIL held; bundled runtime only): its resources
   first on sys.path, modules of an FMU folder that no longer exists dropped
   (wetclutch_runtime_boot.prepare). */
void python_runtime_prepare_import(const char* resources_dir, const char* module_name);
/* 1 when the FMU runs its own bundled runtime (a self-contained FMU). */
int python_runtime_is_bundled(void);
void python_runtime_set_notice(RuntimeNoticeSink sink, void* context);

/*
 * The pending Python exception as text (type, message and traceback), cleared; the caller
 * holds the GIL and frees the result with free().  Never NULL.
 */
char* python_exception_text(const PyApi* py);

/* The UTF-8 text of str(obj) copied into buf (truncated); the caller holds the GIL. */
void python_str(const PyApi* py, PyObject* obj, char* buf, size_t size);

#endif
