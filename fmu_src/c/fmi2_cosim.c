/*
 * FMI 2.0 Co-Simulation over a pythonfmu slave class, written for the wetclutch project.
 *
 * The FMU's resources hold the slave module (its name in slavemodule.txt, as pythonfmu
 * writes it), the modules it imports and python_environment.txt (python_runtime.c).  Each FMI
 * call takes the GIL, calls the slave's pythonfmu method (do_step, get_real, set_real, ...),
 * forwards what the slave logged and returns the status of fmi2_instance.h's contract.  The
 * FMI 2.0 state machine itself (sec. 4.2.4) is checked by the slave (ProjectSlave in
 * wetclutch_fmu_common.py), which logs every call it refuses with status fmi2Error.
 */
#define _GNU_SOURCE
#include "fmi2_instance.h"

#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MESSAGE_SIZE 8192
#define PATH_SIZE 4096

static const char* const CATEGORY_ERROR = "logStatusError";
static const char* const CATEGORY_EVENTS = "logEvents";

/* ---------------------------------------------------------------------------------------- */
/* logging                                                                                  */
/* ---------------------------------------------------------------------------------------- */
Instance* instance_of(fmi2Component c)
{
    Instance* inst = (Instance*)c;
    return (inst && inst->magic == INSTANCE_MAGIC) ? inst : NULL;
}

static int category_enabled(const Instance* inst, const char* category)
{
    if (inst->n_categories == 0) return 1;
    for (int i = 0; i < inst->n_categories; ++i)
        if (strcmp(inst->categories[i], category) == 0 || strcmp(inst->categories[i], "logAll") == 0)
            return 1;
    return 0;
}

/* The logger takes a printf format, and FMI 2.0 (sec. 2.1.5) reads "#<type><vr>#" in a message
   as a variable reference: a message goes through with every '%' and every '#' doubled.  Out
   of memory, the message goes to stderr. */
static void send_to_logger(const fmi2CallbackFunctions* callbacks, const char* instance_name,
                           fmi2Status status, const char* category, const char* message)
{
    if (!callbacks || !callbacks->logger) return;
    size_t n = strlen(message), doubled = 0;
    for (size_t i = 0; i < n; ++i) doubled += message[i] == '%' || message[i] == '#';
    char* escaped = malloc(n + doubled + 1);
    if (!escaped) {
        fprintf(stderr, "wetclutch FMU %s: out of memory for a log message: %s\n",
                instance_name ? instance_name : "?", message);
        return;
    }
    char* out = escaped;
    for (size_t i = 0; i < n; ++i) {
        *out++ = message[i];
        if (message[i] == '%' || message[i] == '#') *out++ = message[i];
    }
    *out = '\0';
    callbacks->logger(callbacks->componentEnvironment, instance_name ? instance_name : "?",
                      status, category ? category : "", escaped);
    free(escaped);
}

/* A failure of fmi2Instantiate, before there is an instance: to the master's logger and to
   stderr (a host may log nothing, and the instantiation returns NULL). */
static void instantiate_failed(const fmi2CallbackFunctions* callbacks, const char* name,
                               const char* message)
{
    send_to_logger(callbacks, name, fmi2Error, CATEGORY_ERROR, message);
    fprintf(stderr, "wetclutch FMU %s: %s\n", name, message);
}

static void log_text(Instance* inst, fmi2Status status, const char* category, const char* text)
{
    if (status == fmi2OK && !(inst->logging_on && category_enabled(inst, category))) return;
    send_to_logger(&inst->callbacks, inst->instance_name, status, category, text);
}

void instance_log(Instance* inst, fmi2Status status, const char* category, const char* format,
                  ...)
{
    char message[MESSAGE_SIZE];
    va_list args;
    va_start(args, format);
    vsnprintf(message, sizeof(message), format, args);
    va_end(args);
    log_text(inst, status, category, message);
}

fmi2Status instance_drain_log(Instance* inst, fmi2Status status)
{
    const PyApi* py = inst->py;
    Py_ssize_t n = inst->log_queue ? py->PyList_Size(inst->log_queue) : 0;
    for (Py_ssize_t i = 0; i < n; ++i) {
        PyObject* entry = py->PyList_GetItem(inst->log_queue, i); /* borrowed */
        PyObject* level = entry ? py->PyObject_GetAttrString(entry, "status") : NULL;
        PyObject* category = entry ? py->PyObject_GetAttrString(entry, "category") : NULL;
        PyObject* msg = entry ? py->PyObject_GetAttrString(entry, "msg") : NULL;
        long code = level ? py->PyLong_AsLong(level) : (long)fmi2Error;
        if (code < fmi2OK || code > fmi2Fatal) code = fmi2Error;
        char category_text[128], text[MESSAGE_SIZE];
        python_str(py, category, category_text, sizeof(category_text));
        python_str(py, msg, text, sizeof(text));
        if (py->PyErr_Occurred()) py->PyErr_Clear();
        log_text(inst, (fmi2Status)code, category_text, text);
        if ((fmi2Status)code > status) status = (fmi2Status)code;
        if (level) py->Py_DecRef(level);
        if (category) py->Py_DecRef(category);
        if (msg) py->Py_DecRef(msg);
    }
    if (n > 0) py->PyList_SetSlice(inst->log_queue, 0, n, NULL);
    return status;
}

fmi2Status instance_python_failed(Instance* inst, const char* function)
{
    char* text = python_exception_text(inst->py);
    instance_log(inst, fmi2Error, CATEGORY_ERROR, "%s: the Python slave raised %s", function,
                 text);
    free(text);
    return fmi2Error;
}

PyObject* instance_call(Instance* inst, PyObject* obj, const char* name, PyObject* args)
{
    const PyApi* py = inst->py;
    PyObject* method = obj ? py->PyObject_GetAttrString(obj, name) : NULL;
    PyObject* result = method ? py->PyObject_CallObject(method, args) : NULL;
    if (method) py->Py_DecRef(method);
    if (args) py->Py_DecRef(args);
    return result;
}

int instance_arguments_ok(Instance* inst, const char* function, size_t nvr, const void* vr,
                          const void* value)
{
    if (nvr == 0 || (vr && value)) return 1;
    instance_log(inst, fmi2Error, CATEGORY_ERROR, "%s: %s is NULL with nvr = %zu", function,
                 vr ? "value" : "vr", nvr);
    return 0;
}

/* ---------------------------------------------------------------------------------------- */
/* instantiation                                                                            */
/* ---------------------------------------------------------------------------------------- */
static int hex_digit(char ch)
{
    if (ch >= '0' && ch <= '9') return ch - '0';
    if (ch >= 'a' && ch <= 'f') return ch - 'a' + 10;
    if (ch >= 'A' && ch <= 'F') return ch - 'A' + 10;
    return -1;
}

/* file:///a%20b/resources, file:/a/resources or file://localhost/... -> /a b/resources:
   1, 0 if it is not such a URI, -1 if the path does not fit in `size`. */
static int resources_path(const char* uri, char* path, size_t size)
{
    const char* p = uri;
    if (strncmp(p, "file://localhost/", 17) == 0) p += 16;
    else if (strncmp(p, "file:///", 8) == 0) p += 7;
    else if (strncmp(p, "file:/", 6) == 0) p += 5;
    else if (p[0] != '/') return 0;
    size_t n = 0;
    for (; *p; ++p) {
        if (n + 1 >= size) return -1; /* longer than the buffer: never a truncated path */
        if (p[0] == '%' && hex_digit(p[1]) >= 0 && hex_digit(p[2]) >= 0) {
            path[n++] = (char)(hex_digit(p[1]) * 16 + hex_digit(p[2]));
            p += 2;
        } else {
            path[n++] = *p;
        }
    }
    path[n] = '\0';
    while (n > 1 && path[n - 1] == '/') path[--n] = '\0';
    return n > 0;
}

/* Without a resource location: <this binary>/../../resources (the FMU's own layout); 1, 0
   if this binary's path is unknown, -1 if it does not fit in `size`. */
static int resources_beside_binary(char* path, size_t size)
{
    Dl_info info;
    if (!dladdr((void*)&resources_beside_binary, &info) || !info.dli_fname) return 0;
    if (strlen(info.dli_fname) + strlen("/resources") >= size) return -1;
    snprintf(path, size, "%s", info.dli_fname);
    for (int up = 0; up < 3; ++up) {
        char* slash = strrchr(path, '/');
        if (!slash) return 0;
        *slash = '\0';
    }
    strncat(path, "/resources", size - strlen(path) - 1);
    return 1;
}

static int read_first_line(const char* dir, const char* file, char* line, size_t size)
{
    char name[PATH_SIZE];
    snprintf(name, sizeof(name), "%s/%s", dir, file);
    FILE* f = fopen(name, "r");
    if (!f) return 0;
    int ok = fgets(line, (int)size, f) != NULL;
    fclose(f);
    line[strcspn(line, "\r\n \t")] = '\0';
    return ok && line[0];
}

/* The slave class of `module`: the non-abstract subclass of pythonfmu's Fmi2Slave with the
   longest MRO (the rule pythonfmu's builder uses).  New reference or NULL (message set). */
static PyObject* find_slave_class(const PyApi* py, PyObject* module, char* error, size_t size)
{
    PyObject* base_module = py->PyImport_ImportModule("pythonfmu.fmi2slave");
    PyObject* base = base_module ? py->PyObject_GetAttrString(base_module, "Fmi2Slave") : NULL;
    PyObject* builtins = py->PyImport_ImportModule("builtins");
    PyObject* type = builtins ? py->PyObject_GetAttrString(builtins, "type") : NULL;
    PyObject* values = py->PyDict_Values(py->PyModule_GetDict(module));
    PyObject* best = NULL;
    Py_ssize_t best_depth = -1;
    int ambiguous = 0;
    Py_ssize_t n = (base && type && values) ? py->PyList_Size(values) : 0;
    for (Py_ssize_t i = 0; i < n; ++i) {
        PyObject* v = py->PyList_GetItem(values, i);
        if (py->PyObject_IsInstance(v, type) != 1 || py->PyObject_IsSubclass(v, base) != 1) {
            py->PyErr_Clear();
            continue;
        }
        PyObject* abstract = py->PyObject_GetAttrString(v, "__abstractmethods__");
        Py_ssize_t n_abstract = abstract ? py->PySequence_Size(abstract) : 0;
        if (abstract) py->Py_DecRef(abstract);
        PyObject* mro = py->PyObject_GetAttrString(v, "__mro__");
        Py_ssize_t depth = mro ? py->PySequence_Size(mro) : -1;
        if (mro) py->Py_DecRef(mro);
        py->PyErr_Clear();
        if (n_abstract > 0 || depth < 0 || v == best) continue;
        if (depth > best_depth) {
            best = v;
            best_depth = depth;
            ambiguous = 0;
        } else if (depth == best_depth) {
            ambiguous = 1;
        }
    }
    if (!base || !type || !values) snprintf(error, size, "pythonfmu's Fmi2Slave not importable");
    else if (!best) snprintf(error, size, "no subclass of pythonfmu.Fmi2Slave in the module");
    else if (ambiguous) snprintf(error, size, "several Fmi2Slave subclasses of equal depth");
    PyObject* result = (best && !ambiguous) ? best : NULL;
    if (result) py->Py_IncRef(result);
    if (values) py->Py_DecRef(values);
    if (type) py->Py_DecRef(type);
    if (builtins) py->Py_DecRef(builtins);
    if (base) py->Py_DecRef(base);
    if (base_module) py->Py_DecRef(base_module);
    return result;
}

static void drop_slave(Instance* inst)
{
    const PyApi* py = inst->py;
    value_buffer_detach(inst);
    PyObject** refs[] = {&inst->do_step, &inst->get_real, &inst->set_real,
                         &inst->last_time_method, &inst->log_queue, &inst->slave};
    for (size_t i = 0; i < sizeof(refs) / sizeof(refs[0]); ++i) {
        if (*refs[i]) py->Py_DecRef(*refs[i]);
        *refs[i] = NULL;
    }
}

/* A notice of the FMU's own runtime (python_runtime_set_notice): a warning, so that every
   master shows it whatever its debug-logging setting. */
static void instance_notice(void* context, const char* text)
{
    instance_log((Instance*)context, fmi2Warning, "logStatusWarning", "%s", text);
}

/* A new slave object (class(instance_name=..., resources=..., visible=...)) and the bound
   methods used per step; the previous one is replaced only on success.  GIL held. */
static int create_slave(Instance* inst, const char* function)
{
    const PyApi* py = inst->py;
    PyObject* args = py->Py_BuildValue("()");
    PyObject* kwargs = py->Py_BuildValue("{s:s,s:s,s:i}", "instance_name", inst->instance_name,
                                         "resources", inst->resources, "visible",
                                         inst->visible ? 1 : 0);
    PyObject* slave = (args && kwargs) ? py->PyObject_Call(inst->slave_class, args, kwargs) : NULL;
    if (args) py->Py_DecRef(args);
    if (kwargs) py->Py_DecRef(kwargs);
    PyObject* queue = slave ? py->PyObject_GetAttrString(slave, "log_queue") : NULL;
    PyObject* do_step = slave ? py->PyObject_GetAttrString(slave, "do_step") : NULL;
    PyObject* get_real = slave ? py->PyObject_GetAttrString(slave, "get_real") : NULL;
    PyObject* set_real = slave ? py->PyObject_GetAttrString(slave, "set_real") : NULL;
    if (!slave || !queue || !do_step || !get_real || !set_real) {
        instance_python_failed(inst, function);
        PyObject* partial[] = {slave, queue, do_step, get_real, set_real};
        for (size_t i = 0; i < 5; ++i)
            if (partial[i]) py->Py_DecRef(partial[i]);
        return 0;
    }
    if (inst->slave) instance_drain_log(inst, fmi2OK);
    drop_slave(inst);
    inst->slave = slave;
    inst->log_queue = queue;
    inst->do_step = do_step;
    inst->get_real = get_real;
    inst->set_real = set_real;
    inst->last_time_method = py->PyObject_HasAttrString(slave, "get_last_successful_time")
                                 ? py->PyObject_GetAttrString(slave, "get_last_successful_time")
                                 : NULL;
    inst->tracked_time = inst->start_time = 0.0;
    inst->last_step_status = fmi2OK;
    value_buffer_attach(inst);
    return 1;
}

/* Put the resources folder on sys.path (once), import the slave module, find its class. */
static int load_slave_class(Instance* inst, const char* module_name)
{
    const PyApi* py = inst->py;
    PyObject* sys = py->PyImport_ImportModule("sys");
    PyObject* path = sys ? py->PyObject_GetAttrString(sys, "path") : NULL;
    PyObject* entry = py->PyUnicode_FromString(inst->resources);
    if (path && entry && py->PySequence_Contains(path, entry) == 0)
        py->PyList_Insert(path, 0, entry);
    if (entry) py->Py_DecRef(entry);
    if (path) py->Py_DecRef(path);
    if (sys) py->Py_DecRef(sys);
    python_runtime_prepare_import(inst->resources, module_name);
    PyObject* module = py->PyImport_ImportModule(module_name);
    if (!module) {
        char* text = python_exception_text(py);
        const char* hint = python_runtime_hint();
        char message[MESSAGE_SIZE];
        snprintf(message, sizeof(message), "fmi2Instantiate: the slave module %s cannot be "
                 "imported%s%s: %s", module_name, hint[0] ? "; " : "", hint, text);
        free(text);
        instance_log(inst, fmi2Error, CATEGORY_ERROR, "%s", message);
        fprintf(stderr, "wetclutch FMU %s: %s\n", inst->instance_name, message);
        return 0;
    }
    char error[512] = "";
    inst->slave_class = find_slave_class(py, module, error, sizeof(error));
    py->Py_DecRef(module);
    if (!inst->slave_class) {
        instance_log(inst, fmi2Error, CATEGORY_ERROR, "fmi2Instantiate: module %s: %s",
                     module_name, error);
        fprintf(stderr, "wetclutch FMU %s: fmi2Instantiate: module %s: %s\n",
                inst->instance_name, module_name, error);
        return 0;
    }
    return 1;
}

static void free_instance_memory(Instance* inst)
{
    for (int i = 0; i < inst->n_categories; ++i) free(inst->categories[i]);
    free(inst->categories);
    free(inst->instance_name);
    free(inst->resources);
    inst->magic = 0;
    free(inst);
}

/* The guid attribute of <resources>/../modelDescription.xml (the FMU's own, beside its
   resources folder in the extracted FMU) into guid; 0 if the file or attribute is missing. */
static int model_guid(const char* resources, char* guid, size_t size)
{
    char name[PATH_SIZE + 32], head[16384];
    if (snprintf(name, sizeof(name), "%s/../modelDescription.xml", resources)
        >= (int)sizeof(name))
        return 0;
    FILE* f = fopen(name, "r");
    if (!f) return 0;
    size_t n = fread(head, 1, sizeof(head) - 1, f);
    fclose(f);
    head[n] = '\0';
    const char* root = strstr(head, "<fmiModelDescription");
    const char* attr = root ? strstr(root, " guid=\"") : NULL;
    const char* close = root ? strchr(root, '>') : NULL;
    if (!attr || (close && attr > close)) return 0;
    attr += 7;
    const char* quote = strchr(attr, '"');
    if (!quote || (size_t)(quote - attr) >= size) return 0;
    memcpy(guid, attr, (size_t)(quote - attr));
    guid[quote - attr] = '\0';
    return 1;
}

/* Where the FMU is and what it is: resources folder, slave module, GUID; "" or a message. */
static void locate_fmu(fmi2String fmuGUID, fmi2String fmuResourceLocation, char* resources,
                       char* module_name, size_t module_size, char* error, size_t error_size)
{
    int found = fmuResourceLocation ? resources_path(fmuResourceLocation, resources, PATH_SIZE)
                                    : resources_beside_binary(resources, PATH_SIZE);
    char guid[256];
    if (found < 0) {
        snprintf(error, error_size, "fmi2Instantiate: the resources path of '%.1000s' is longer "
                 "than %d bytes (extract the FMU to a shorter path)",
                 fmuResourceLocation ? fmuResourceLocation : "(this binary's folder)",
                 PATH_SIZE - 1);
    } else if (!found) {
        snprintf(error, error_size, "fmi2Instantiate: resource location '%s' is not a file: "
                 "URI of a local folder", fmuResourceLocation ? fmuResourceLocation : "(NULL)");
    } else if (!read_first_line(resources, "slavemodule.txt", module_name, module_size)) {
        snprintf(error, error_size, "fmi2Instantiate: %s/slavemodule.txt is missing or "
                 "empty (not an FMU of this project?)", resources);
    } else if (!fmuGUID) {
        snprintf(error, error_size, "fmi2Instantiate: fmuGUID is NULL (pass the guid of "
                 "modelDescription.xml)");
    } else if (model_guid(resources, guid, sizeof(guid)) && strcmp(guid, fmuGUID) != 0) {
        snprintf(error, error_size, "fmi2Instantiate: fmuGUID '%.300s' is not this FMU's "
                 "'%s' (%s/../modelDescription.xml): the master read another FMU's model "
                 "description", fmuGUID, guid, resources);
    }
}

/* A new instance's memory, or NULL (out of memory). */
static Instance* new_instance(const PyApi* py, const char* name, const char* resources,
                              const fmi2CallbackFunctions* functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    Instance* inst = calloc(1, sizeof(Instance));
    if (!inst) return NULL;
    inst->magic = INSTANCE_MAGIC;
    inst->py = py;
    inst->instance_name = strdup(name);
    inst->resources = strdup(resources);
    inst->callbacks = *functions;
    inst->visible = visible;
    inst->logging_on = loggingOn;
    if (!inst->instance_name || !inst->resources) {
        free_instance_memory(inst);
        return NULL;
    }
#ifdef WETCLUTCH_PROFILE
    profile_start(inst);
#endif
    return inst;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions* functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    const char* name = instanceName ? instanceName : "?";
    if (!functions) {
        fprintf(stderr, "wetclutch FMU %s: fmi2Instantiate: functions (the callbacks) is NULL\n",
                name);
        return NULL;
    }
    if (!instanceName || fmuType != fmi2CoSimulation) {
        instantiate_failed(functions, name,
                           !instanceName ? "fmi2Instantiate: instanceName is NULL"
                                         : "fmi2Instantiate: this FMU supports Co-Simulation "
                                           "only (fmuType must be fmi2CoSimulation)");
        return NULL;
    }
    char resources[PATH_SIZE], module_name[256], error[4096] = "";
    locate_fmu(fmuGUID, fmuResourceLocation, resources, module_name, sizeof(module_name),
               error, sizeof(error));
    PyOrigin origin = PY_ORIGIN_NONE;
    const char* info = "";
    char why[4096] = "";
    const PyApi* py = error[0] ? NULL
                               : python_runtime_acquire(resources, why, sizeof(why), &origin,
                                                        &info);
    if (!py) {
        if (!error[0]) snprintf(error, sizeof(error), "fmi2Instantiate: no Python: %s", why);
        instantiate_failed(functions, name, error);
        return NULL;
    }
    Instance* inst = new_instance(py, name, resources, functions, visible, loggingOn);
    if (!inst) {
        instantiate_failed(functions, name, "fmi2Instantiate: out of memory for the instance");
        return NULL;
    }
    int gil = py->PyGILState_Ensure();
    python_runtime_set_notice(instance_notice, inst); /* "compiling ...", before it does */
    int ok = load_slave_class(inst, module_name) && create_slave(inst, "fmi2Instantiate");
    python_runtime_set_notice(NULL, NULL);
    const char* pythonhome = getenv("PYTHONHOME");
    if (ok && origin == PY_ORIGIN_STARTED && pythonhome && !python_runtime_is_bundled())
        instance_log(inst, fmi2Warning, "logStatusWarning", "fmi2Instantiate: PYTHONHOME=%s is "
                     "ignored: the FMU starts the Python environment it was built with, "
                     "isolated (%s). To run another Python, set WETCLUTCH_PYTHON_EXECUTABLE (or "
                     "WETCLUTCH_PYTHON_HOME) instead (docs/FMU.md)", pythonhome, info);
    if (ok) {
        instance_log(inst, fmi2OK, CATEGORY_EVENTS, "fmi2Instantiate: %s; slave %s", info,
                     module_name);
        instance_drain_log(inst, fmi2OK);
    } else if (inst->slave_class) {
        py->Py_DecRef(inst->slave_class);
    }
    py->PyGILState_Release(gil);
    if (!ok) {
        free_instance_memory(inst);
        return NULL;
    }
    return inst;
}

void fmi2FreeInstance(fmi2Component c)
{
    Instance* inst = instance_of(c);
    if (!inst) return;
    const PyApi* py = inst->py;
    int gil = py->PyGILState_Ensure();
    instance_drain_log(inst, fmi2OK);
    drop_slave(inst);
    if (inst->strings) py->Py_DecRef(inst->strings);
    for (int k = 0; k < 2; ++k) {
        if (inst->vr_cache_list[k]) py->Py_DecRef(inst->vr_cache_list[k]);
        free(inst->vr_cache[k]);
    }
    if (inst->slave_class) py->Py_DecRef(inst->slave_class);
    py->PyGILState_Release(gil);
#ifdef WETCLUTCH_PROFILE
    profile_report(inst);
#endif
    free_instance_memory(inst); /* the interpreter stays: it is never finalised */
}

/* ---------------------------------------------------------------------------------------- */
/* common functions                                                                         */
/* ---------------------------------------------------------------------------------------- */
const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char* fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    Instance* inst = instance_of(c);
    if (!inst) return fmi2Error;
    if (nCategories > 0 && !categories) {
        instance_log(inst, fmi2Error, CATEGORY_ERROR, "fmi2SetDebugLogging: categories is NULL");
        return fmi2Error;
    }
    const PyApi* py = inst->py;
    int gil = py->PyGILState_Ensure();
    PyObject* known = py->PyObject_GetAttrString(inst->slave, "log_categories");
    fmi2Status status = fmi2OK;
    for (size_t i = 0; known && i < nCategories; ++i) {
        PyObject* key = categories[i] ? py->PyUnicode_FromString(categories[i]) : NULL;
        if (!key || py->PySequence_Contains(known, key) != 1) {
            instance_log(inst, fmi2Error, CATEGORY_ERROR, "fmi2SetDebugLogging: unknown log "
                         "category '%s' (see LogCategories in modelDescription.xml)",
                         categories[i] ? categories[i] : "(NULL)");
            status = fmi2Error;
        }
        if (key) py->Py_DecRef(key);
    }
    if (known) py->Py_DecRef(known);
    if (py->PyErr_Occurred()) py->PyErr_Clear();
    py->PyGILState_Release(gil);
    if (status != fmi2OK) return status;
    /* the new list is complete before it replaces the old one: a failed allocation keeps the
       previous setting (an empty list would mean "every category") and says so */
    char** copy = nCategories ? calloc(nCategories, sizeof(char*)) : NULL;
    int complete = nCategories == 0 || copy != NULL;
    for (size_t i = 0; copy && i < nCategories; ++i)
        if (!(copy[i] = strdup(categories[i]))) complete = 0;
    if (!complete) {
        for (size_t i = 0; copy && i < nCategories; ++i) free(copy[i]);
        free(copy);
        instance_log(inst, fmi2Error, CATEGORY_ERROR, "fmi2SetDebugLogging: out of memory for "
                     "%zu categories; the previous logging setting is kept", nCategories);
        return fmi2Error;
    }
    for (int i = 0; i < inst->n_categories; ++i) free(inst->categories[i]);
    free(inst->categories);
    inst->categories = copy;
    inst->n_categories = (int)nCategories;
    inst->logging_on = loggingOn;
    return fmi2OK;
}

/* Call a slave method that returns nothing; the status of fmi2_instance.h. */
static fmi2Status call_mode_method(fmi2Component c, const char* function, const char* method,
                                   PyObject* (*make_args)(const PyApi*, void*), void* data)
{
    Instance* inst = instance_of(c);
    if (!inst) return fmi2Error;
    const PyApi* py = inst->py;
    int gil = py->PyGILState_Ensure();
    PyObject* result = instance_call(inst, inst->slave, method, make_args ? make_args(py, data)
                                                                            : NULL);
    fmi2Status status = result ? fmi2OK : instance_python_failed(inst, function);
    if (result) py->Py_DecRef(result);
    status = instance_drain_log(inst, status);
    py->PyGILState_Release(gil);
    return status;
}

typedef struct {
    fmi2Boolean tolerance_defined, stop_defined;
    double tolerance, start, stop;
} Experiment;

static PyObject* experiment_args(const PyApi* py, void* data)
{
    const Experiment* e = data;
    PyObject* stop = e->stop_defined ? py->PyFloat_FromDouble(e->stop) : py->Py_BuildValue("");
    PyObject* tol = e->tolerance_defined ? py->PyFloat_FromDouble(e->tolerance)
                                         : py->Py_BuildValue("");
    PyObject* args = py->Py_BuildValue("(dOO)", e->start, stop, tol);
    py->Py_DecRef(stop);
    py->Py_DecRef(tol);
    return args;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    Experiment e = {toleranceDefined, stopTimeDefined, tolerance, startTime, stopTime};
    fmi2Status status = call_mode_method(c, "fmi2SetupExperiment", "setup_experiment",
                                         experiment_args, &e);
    Instance* inst = instance_of(c);
    if (inst && status <= fmi2Warning) inst->tracked_time = inst->start_time = startTime;
    return status;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    return call_mode_method(c, "fmi2EnterInitializationMode", "enter_initialization_mode",
                            NULL, NULL);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    return call_mode_method(c, "fmi2ExitInitializationMode", "exit_initialization_mode", NULL,
                            NULL);
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    return call_mode_method(c, "fmi2Terminate", "terminate", NULL, NULL);
}

fmi2Status fmi2Reset(fmi2Component c)
{
    Instance* inst = instance_of(c);
    if (!inst) return fmi2Error;
    int gil = inst->py->PyGILState_Ensure();
    fmi2Status status = create_slave(inst, "fmi2Reset") ? fmi2OK : fmi2Error;
    status = instance_drain_log(inst, status);
    inst->py->PyGILState_Release(gil);
    return status;
}

/* ---------------------------------------------------------------------------------------- */
/* doStep                                                                                   */
/* ---------------------------------------------------------------------------------------- */
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    Instance* inst = instance_of(c);
    if (!inst) return fmi2Error;
    PROFILE_CLOCK(profile_t0);
#ifdef WETCLUTCH_PROFILE
    if (inst->profile.null_step && communicationStepSize > 0.0 && native_armed(inst)) {
        inst->tracked_time = currentCommunicationPoint + communicationStepSize;
        return fmi2OK; /* the profiling build's null step: the master's own cost */
    }
#endif
    /* h = 0 is the compiled step's refresh: a doStep of size 0 (refused) goes to Python, and
       so does one that would not advance the time (t + h == t at t = 1e17: refused there) */
    if (communicationStepSize > 0.0
        && currentCommunicationPoint + communicationStepSize > currentCommunicationPoint
        && native_try(inst, currentCommunicationPoint, communicationStepSize)) {
        /* an ordinary step, taken by the compiled step: no Python, nothing to log */
        inst->tracked_time = currentCommunicationPoint + communicationStepSize;
        inst->last_step_status = fmi2OK;
        PROFILE_ADD(inst, PROFILE_STEP_COMPILED, profile_t0, 0);
        return fmi2OK;
    }
    const PyApi* py = inst->py;
    int gil = py->PyGILState_Ensure();
    PyObject* args = py->Py_BuildValue("(dd)", currentCommunicationPoint, communicationStepSize);
    PyObject* result = args ? py->PyObject_CallObject(inst->do_step, args) : NULL;
    if (args) py->Py_DecRef(args);
    fmi2Status status;
    if (!result) {
        status = instance_python_failed(inst, "fmi2DoStep");
    } else {
        int taken = py->PyObject_IsTrue(result);
        py->Py_DecRef(result);
        status = taken == 1 ? fmi2OK : fmi2Discard;
        if (taken < 0) status = instance_python_failed(inst, "fmi2DoStep (result)");
    }
    status = instance_drain_log(inst, status);
    if (status <= fmi2Warning)
        inst->tracked_time = currentCommunicationPoint + communicationStepSize;
    inst->last_step_status = status;
    py->PyGILState_Release(gil);
    PROFILE_ADD(inst, PROFILE_STEP_PYTHON, profile_t0, 0);
    return status;
}
