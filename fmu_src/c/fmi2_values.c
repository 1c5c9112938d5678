/*
 * fmi2Get/fmi2Set of Real, Integer, Boolean and String.
 *
 * Fast path (no Python): the slave's value buffer (fmi2_instance.h, ValueBuffer).  A get whose
 * every value reference is readable, of the requested type and, for outputs, current, in a mode
 * that allows gets (not instantiated), is a copy from memory; a setReal whose every value reference is a fast input, every value finite and
 * within the variable's [min, max] and the mode allowing sets is a write into memory (the
 * outputs become stale when a value changed; the slave takes the inputs over when it is next
 * entered, normally the doStep).  A get that finds stale outputs asks the slave once to
 * refresh the buffer (slave.refresh_values) and is then served from memory: an output that
 * depends directly on an input is recomputed at most once per set.
 *
 * Slow path: everything else goes to the slave's get_real/set_real, get_integer/... (pythonfmu's
 * method names: a list of value references in, a list of values out), which log what they
 * refuse.  Statuses follow fmi2_instance.h: a refused value the slave logs is fmi2Error.
 */
#include "fmi2_instance.h"

#include <limits.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef enum { KIND_REAL, KIND_INTEGER, KIND_BOOLEAN, KIND_STRING } Kind;

static const char* const GET_METHOD[] = {"get_real", "get_integer", "get_boolean", "get_string"};
static const char* const SET_METHOD[] = {"set_real", "set_integer", "set_boolean", "set_string"};
static const char* const GET_FUNCTION[] = {"fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean",
                                           "fmi2GetString"};
static const char* const SET_FUNCTION[] = {"fmi2SetReal", "fmi2SetInteger", "fmi2SetBoolean",
                                           "fmi2SetString"};

/* ---------------------------------------------------------------------------------------- */
/* the value buffer                                                                         */
/* ---------------------------------------------------------------------------------------- */
static void* address_item(const PyApi* py, PyObject* seq, Py_ssize_t i)
{
    PyObject* item = py->PySequence_GetItem(seq, i);
    long value = item ? py->PyLong_AsLong(item) : 0;
    if (item) py->Py_DecRef(item);
    return (void*)(uintptr_t)value;
}

void value_buffer_attach(Instance* inst)
{
    const PyApi* py = inst->py;
    memset(&inst->buffer, 0, sizeof(inst->buffer));
    if (py->PyObject_HasAttrString(inst->slave, "value_buffers") != 1) return;
    PyObject* info = instance_call(inst, inst->slave, "value_buffers", NULL);
    PyObject* refresh = py->PyObject_GetAttrString(inst->slave, "refresh_values");
    if (!info || !refresh || py->PySequence_Size(info) != 8
        || (long)(uintptr_t)address_item(py, info, 0) != BUFFER_LAYOUT_VERSION) {
        /* no usable buffer: every call goes through Python (correct, slower) */
        if (py->PyErr_Occurred()) py->PyErr_Clear();
        if (info) py->Py_DecRef(info);
        if (refresh) py->Py_DecRef(refresh);
        instance_log(inst, fmi2OK, "logEvents", "value buffer: none (values through Python)");
        return;
    }
    ValueBuffer b;
    b.n = (size_t)(uintptr_t)address_item(py, info, 1);
    b.values = address_item(py, info, 2);
    b.kind = address_item(py, info, 3);
    b.access = address_item(py, info, 4);
    b.lo = address_item(py, info, 5);
    b.hi = address_item(py, info, 6);
    b.control = address_item(py, info, 7);
    py->Py_DecRef(info);
    if (py->PyErr_Occurred() || !b.values || !b.kind || !b.access || !b.lo || !b.hi
        || !b.control) {
        py->PyErr_Clear();
        py->Py_DecRef(refresh);
        return;
    }
    inst->buffer = b;
    inst->refresh = refresh; /* the slave object keeps the arrays alive */
    native_attach(inst);
}

void value_buffer_detach(Instance* inst)
{
    if (inst->refresh) inst->py->Py_DecRef(inst->refresh);
    inst->refresh = NULL;
    memset(&inst->buffer, 0, sizeof(inst->buffer));
    memset(&inst->native, 0, sizeof(inst->native));
}

/* 1 when every vr can be served from memory now, 0 if not; *stale: some output was not current. */
static int buffer_can_get(const ValueBuffer* b, int kind, const fmi2ValueReference vr[],
                          size_t nvr, int* stale)
{
    *stale = 0;
    if (b->n == 0 || !b->control[CONTROL_GET_OK]) return 0; /* the slave refuses it */
    int valid = b->control[CONTROL_VALID] != 0;
    for (size_t i = 0; i < nvr; ++i) {
        fmi2ValueReference r = vr[i];
        if (r >= b->n || b->kind[r] != kind || !(b->access[r] & ACCESS_READ)) return 0;
        if ((b->access[r] & ACCESS_OUTPUT) && !valid) *stale = 1;
    }
    return !*stale;
}

static void buffer_get(const ValueBuffer* b, int kind, const fmi2ValueReference vr[], size_t nvr,
                       void* out)
{
    const double* v = b->values;
    switch (kind) {
    case 0:
        for (size_t i = 0; i < nvr; ++i) ((fmi2Real*)out)[i] = v[vr[i]];
        break;
    case 1:
        for (size_t i = 0; i < nvr; ++i) ((fmi2Integer*)out)[i] = (fmi2Integer)v[vr[i]];
        break;
    default:
        for (size_t i = 0; i < nvr; ++i)
            ((fmi2Boolean*)out)[i] = v[vr[i]] != 0.0 ? fmi2True : fmi2False;
    }
}

/* The fast get: 1 = served (status in *status), 0 = go to the slave's get method. */
static int buffer_try_get(Instance* inst, int kind, const fmi2ValueReference vr[], size_t nvr,
                          void* out, fmi2Status* status)
{
    const ValueBuffer* b = &inst->buffer;
    int stale = 0;
    if (buffer_can_get(b, kind, vr, nvr, &stale)) {
        buffer_get(b, kind, vr, nvr, out);
        *status = fmi2OK;
        return 1;
    }
    if (!stale || !inst->refresh) return 0;
    /* outputs stale after a set: the compiled refresh, else one refresh in Python */
    if (native_try(inst, 0.0, 0.0) && buffer_can_get(b, kind, vr, nvr, &stale)) {
        buffer_get(b, kind, vr, nvr, out);
        *status = fmi2OK;
        return 1;
    }
    const PyApi* py = inst->py;
    int gil = py->PyGILState_Ensure();
    PyObject* result = py->PyObject_CallObject(inst->refresh, NULL);
    fmi2Status s = result ? fmi2OK : instance_python_failed(inst, "value refresh");
    if (result) py->Py_DecRef(result);
    s = instance_drain_log(inst, s);
    py->PyGILState_Release(gil);
    if (s > fmi2Warning || !buffer_can_get(b, kind, vr, nvr, &stale)) return 0;
    buffer_get(b, kind, vr, nvr, out);
    *status = s;
    return 1;
}

/* The fast setReal: 1 = written into the buffer, 0 = go to the slave's set_real. */
static int buffer_try_set_real(Instance* inst, const fmi2ValueReference vr[], size_t nvr,
                               const fmi2Real value[])
{
    ValueBuffer* b = &inst->buffer;
    if (b->n == 0 || !b->control[CONTROL_SET_OK]) return 0;
    for (size_t i = 0; i < nvr; ++i) {
        fmi2ValueReference r = vr[i];
        double x = value[i];
        /* a non-finite or out-of-range value goes to the slave, which logs it */
        if (r >= b->n || !(b->access[r] & ACCESS_FAST_SET) || !isfinite(x) || x < b->lo[r]
            || x > b->hi[r])
            return 0;
    }
    int changed = 0;
    for (size_t i = 0; i < nvr; ++i) {
        if (memcmp(&b->values[vr[i]], &value[i], sizeof(double)) != 0) {
            b->values[vr[i]] = value[i];
            changed = 1;
        }
    }
    if (changed) {
        b->control[CONTROL_PENDING] = 1;
        b->control[CONTROL_VALID] = 0;
    }
    return 1;
}

/* ---------------------------------------------------------------------------------------- */
/* the slave's methods                                                                      */
/* ---------------------------------------------------------------------------------------- */
static PyObject* reference_list(const PyApi* py, const fmi2ValueReference vr[], size_t nvr)
{
    PyObject* list = py->PyList_New((Py_ssize_t)nvr);
    for (size_t i = 0; list && i < nvr; ++i) {
        PyObject* item = py->PyLong_FromLong((long)vr[i]);
        if (!item) { /* out of memory: no list with a NULL item (exception pending) */
            py->Py_DecRef(list);
            return NULL;
        }
        py->PyList_SetItem(list, (Py_ssize_t)i, item);
    }
    return list;
}

/* The Python list of vr[0..nvr): for Real (slot 0 get, 1 set) the last one is reused when the
   references are the same; a new reference either way.  GIL held. */
static PyObject* references(Instance* inst, Kind kind, int slot, const fmi2ValueReference vr[],
                            size_t nvr)
{
    const PyApi* py = inst->py;
    if (kind != KIND_REAL) return reference_list(py, vr, nvr);
    if (inst->vr_cache_list[slot] && inst->vr_cache_n[slot] == nvr
        && memcmp(inst->vr_cache[slot], vr, nvr * sizeof(fmi2ValueReference)) == 0) {
        py->Py_IncRef(inst->vr_cache_list[slot]);
        return inst->vr_cache_list[slot];
    }
    PyObject* list = reference_list(py, vr, nvr);
    fmi2ValueReference* copy = list ? malloc(nvr * sizeof(fmi2ValueReference)) : NULL;
    if (copy) {
        memcpy(copy, vr, nvr * sizeof(fmi2ValueReference));
        if (inst->vr_cache_list[slot]) py->Py_DecRef(inst->vr_cache_list[slot]);
        free(inst->vr_cache[slot]);
        inst->vr_cache[slot] = copy;
        inst->vr_cache_n[slot] = nvr;
        inst->vr_cache_list[slot] = list;
        py->Py_IncRef(list);
    }
    return list;
}

/* One value of `result` into out[i]; 0 when it has the wrong type (exception pending), -1 when
   it does not fit (logged). */
static int store_value(Instance* inst, Kind kind, PyObject* item, void* out, size_t i)
{
    const PyApi* py = inst->py;
    switch (kind) {
    case KIND_REAL:
        ((fmi2Real*)out)[i] = py->PyFloat_AsDouble(item);
        break;
    case KIND_INTEGER: {
        long value = py->PyLong_AsLong(item);
        if (value < INT_MIN || value > INT_MAX) { /* no exception to report: say it here */
            instance_log(inst, fmi2Error, "logStatusError", "fmi2GetInteger: the slave's value "
                         "%ld does not fit an fmi2Integer (%d..%d)", value, INT_MIN, INT_MAX);
            return -1;
        }
        ((fmi2Integer*)out)[i] = (fmi2Integer)value;
        break;
    }
    case KIND_BOOLEAN: {
        int truth = py->PyObject_IsTrue(item);
        ((fmi2Boolean*)out)[i] = truth == 1 ? fmi2True : fmi2False;
        break;
    }
    case KIND_STRING: {
        const char* text = py->PyUnicode_AsUTF8AndSize(item, NULL);
        ((fmi2String*)out)[i] = text ? text : "";
        break;
    }
    }
    return py->PyErr_Occurred() == NULL;
}

/* The slave's get (set = 0) or set method of `kind` called with `args` (a tuple, reference
   stolen; NULL: a failure, exception pending): new reference or NULL.  Real goes through the
   bound methods kept at instantiation.  GIL held. */
static PyObject* call_accessor(Instance* inst, Kind kind, int set, PyObject* args)
{
    const PyApi* py = inst->py;
    if (kind != KIND_REAL)
        return instance_call(inst, inst->slave, set ? SET_METHOD[kind] : GET_METHOD[kind], args);
    PyObject* result = args ? py->PyObject_CallObject(set ? inst->set_real : inst->get_real,
                                                      args)
                            : NULL;
    if (args) py->Py_DecRef(args);
    return result;
}

static fmi2Status get_values(fmi2Component c, Kind kind, const fmi2ValueReference vr[],
                             size_t nvr, void* out)
{
    Instance* inst = instance_of(c);
    if (!inst) return fmi2Error;
    if (!instance_arguments_ok(inst, GET_FUNCTION[kind], nvr, vr, out)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    PROFILE_CLOCK(profile_t0);
    fmi2Status fast;
    if (kind != KIND_STRING && buffer_try_get(inst, (int)kind, vr, nvr, out, &fast)) {
        if (kind == KIND_REAL) PROFILE_ADD(inst, PROFILE_GET_REAL, profile_t0, nvr);
        return fast;
    }
    const PyApi* py = inst->py;
    int gil = py->PyGILState_Ensure();
    PyObject* vrs = references(inst, kind, 0, vr, nvr);
    PyObject* args = vrs ? py->Py_BuildValue("(O)", vrs) : NULL;
    if (vrs) py->Py_DecRef(vrs);
    PyObject* result = call_accessor(inst, kind, 0, args);
    fmi2Status status = fmi2OK;
    /* Strings: the texts stay valid until the next fmi2GetString (FMI 2.0 sec. 2.1.7) */
    PyObject* keep = kind == KIND_STRING ? py->PyList_New((Py_ssize_t)nvr) : NULL;
    if (!result) {
        status = instance_python_failed(inst, GET_FUNCTION[kind]);
    } else if (py->PySequence_Size(result) != (Py_ssize_t)nvr) {
        py->PyErr_Clear();
        instance_log(inst, fmi2Error, "logStatusError", "%s: the slave's %s returned %zd "
                     "values for %zu value references", GET_FUNCTION[kind], GET_METHOD[kind],
                     py->PySequence_Size(result), nvr);
        py->PyErr_Clear();
        status = fmi2Error;
    } else {
        for (size_t i = 0; i < nvr && status == fmi2OK; ++i) {
            PyObject* item = py->PySequence_GetItem(result, (Py_ssize_t)i);
            int stored = item ? store_value(inst, kind, item, out, i) : 0;
            if (stored < 0) status = fmi2Error; /* logged by store_value */
            else if (!stored) status = instance_python_failed(inst, GET_FUNCTION[kind]);
            if (item && keep) py->PyList_SetItem(keep, (Py_ssize_t)i, item); /* steals */
            else if (item) py->Py_DecRef(item);
        }
    }
    if (result) py->Py_DecRef(result);
    if (keep) {
        if (inst->strings) py->Py_DecRef(inst->strings);
        inst->strings = keep;
    }
    status = instance_drain_log(inst, status);
    py->PyGILState_Release(gil);
    if (kind == KIND_REAL) PROFILE_ADD(inst, PROFILE_GET_REAL_PYTHON, profile_t0, nvr);
    return status;
}

static PyObject* value_object(const PyApi* py, Kind kind, const void* values, size_t i)
{
    switch (kind) {
    case KIND_REAL: return py->PyFloat_FromDouble(((const fmi2Real*)values)[i]);
    case KIND_INTEGER: return py->PyLong_FromLong(((const fmi2Integer*)values)[i]);
    case KIND_BOOLEAN: return py->PyBool_FromLong(((const fmi2Boolean*)values)[i] != fmi2False);
    case KIND_STRING: {
        fmi2String text = ((const fmi2String*)values)[i];
        return text ? py->PyUnicode_FromString(text) : py->Py_BuildValue("");
    }
    }
    return NULL;
}

static fmi2Status set_values(fmi2Component c, Kind kind, const fmi2ValueReference vr[],
                             size_t nvr, const void* values)
{
    Instance* inst = instance_of(c);
    if (!inst) return fmi2Error;
    if (!instance_arguments_ok(inst, SET_FUNCTION[kind], nvr, vr, values)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    PROFILE_CLOCK(profile_t0);
    if (kind == KIND_REAL && buffer_try_set_real(inst, vr, nvr, values)) {
        PROFILE_ADD(inst, PROFILE_SET_REAL, profile_t0, nvr);
        return fmi2OK;
    }
    const PyApi* py = inst->py;
    int gil = py->PyGILState_Ensure();
    PyObject* vrs = references(inst, kind, 1, vr, nvr);
    PyObject* list = py->PyList_New((Py_ssize_t)nvr);
    for (size_t i = 0; list && i < nvr; ++i) {
        PyObject* item = value_object(py, kind, values, i);
        if (!item) { /* out of memory (exception pending): no list with a NULL item */
            py->Py_DecRef(list);
            list = NULL;
            break;
        }
        py->PyList_SetItem(list, (Py_ssize_t)i, item);
    }
    PyObject* args = (vrs && list) ? py->Py_BuildValue("(OO)", vrs, list) : NULL;
    if (vrs) py->Py_DecRef(vrs);
    if (list) py->Py_DecRef(list);
    PyObject* result = call_accessor(inst, kind, 1, args);
    fmi2Status status = result ? fmi2OK : instance_python_failed(inst, SET_FUNCTION[kind]);
    if (result) py->Py_DecRef(result);
    status = instance_drain_log(inst, status);
    py->PyGILState_Release(gil);
    if (kind == KIND_REAL) PROFILE_ADD(inst, PROFILE_SET_REAL_PYTHON, profile_t0, nvr);
    return status;
}

/* fmi2Get<Type> and fmi2Set<Type> of one type: get_values / set_values of its kind. */
#define GET_AND_SET(Type, ctype, kind)                                                         \
    fmi2Status fmi2Get##Type(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,     \
                             ctype value[])                                                   \
    {                                                                                          \
        return get_values(c, kind, vr, nvr, value);                                            \
    }                                                                                          \
    fmi2Status fmi2Set##Type(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,     \
                             const ctype value[])                                             \
    {                                                                                          \
        return set_values(c, kind, vr, nvr, value);                                            \
    }

GET_AND_SET(Real, fmi2Real, KIND_REAL)
GET_AND_SET(Integer, fmi2Integer, KIND_INTEGER)
GET_AND_SET(Boolean, fmi2Boolean, KIND_BOOLEAN)
GET_AND_SET(String, fmi2String, KIND_STRING)
