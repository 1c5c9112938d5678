/*
 * FMU state (get/set/free/serialize/deserialize over the slave's _get_fmu_state,
 * _set_fmu_state and its class's _fmu_state_to_bytes/_fmu_state_from_bytes, pythonfmu's
 * names), the status inquiries of FMI 2.0 sec. 4.2.3, and the functions of Model Exchange and
 * of input/output derivatives, which this Co-Simulation-only FMU refuses with fmi2Error.
 */
#include "fmi2_instance.h"

#include <stdlib.h>
#include <string.h>

static FmuState* state_of(fmi2FMUstate s)
{
    FmuState* state = (FmuState*)s;
    return (state && state->magic == STATE_MAGIC) ? state : NULL;
}

static void release_state_objects(const PyApi* py, FmuState* state)
{
    if (state->state) py->Py_DecRef(state->state);
    if (state->serialized) py->Py_DecRef(state->serialized);
    state->state = state->serialized = NULL;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate* FMUstate)
{
    Instance* inst = instance_of(c);
    if (!inst) return fmi2Error;
    if (!FMUstate) {
        instance_log(inst, fmi2Error, "logStatusError", "fmi2GetFMUstate: FMUstate is NULL");
        return fmi2Error;
    }
    const PyApi* py = inst->py;
    int gil = py->PyGILState_Ensure();
    PyObject* saved = instance_call(inst, inst->slave, "_get_fmu_state", NULL);
    fmi2Status status = saved ? fmi2OK : instance_python_failed(inst, "fmi2GetFMUstate");
    FmuState* state = state_of(*FMUstate); /* FMI: an existing state is overwritten */
    if (saved && !state) {
        state = calloc(1, sizeof(FmuState));
        if (state) state->magic = STATE_MAGIC;
    }
    if (saved && state) {
        release_state_objects(py, state);
        state->state = saved;
        *FMUstate = state;
    } else if (saved) {
        py->Py_DecRef(saved);
        instance_log(inst, fmi2Error, "logStatusError", "fmi2GetFMUstate: out of memory for "
                     "the state");
        status = fmi2Error;
    }
    status = instance_drain_log(inst, status);
    py->PyGILState_Release(gil);
    return status;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    Instance* inst = instance_of(c);
    if (!inst) return fmi2Error;
    FmuState* state = state_of(FMUstate);
    if (!state) {
        instance_log(inst, fmi2Error, "logStatusError",
                     "fmi2SetFMUstate: not a state of this FMU (NULL or freed)");
        return fmi2Error;
    }
    const PyApi* py = inst->py;
    int gil = py->PyGILState_Ensure();
    PyObject* result = instance_call(inst, inst->slave, "_set_fmu_state",
                                     py->Py_BuildValue("(O)", state->state));
    fmi2Status status = result ? fmi2OK : instance_python_failed(inst, "fmi2SetFMUstate");
    if (result) py->Py_DecRef(result);
    status = instance_drain_log(inst, status);
    py->PyGILState_Release(gil);
    return status;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate* FMUstate)
{
    Instance* inst = instance_of(c);
    if (!inst) return fmi2Error;
    if (!FMUstate || !*FMUstate) return fmi2OK;
    FmuState* state = state_of(*FMUstate);
    if (!state) {
        instance_log(inst, fmi2Error, "logStatusError", "fmi2FreeFMUstate: not a state of this FMU");
        return fmi2Error;
    }
    int gil = inst->py->PyGILState_Ensure();
    release_state_objects(inst->py, state);
    inst->py->PyGILState_Release(gil);
    state->magic = 0;
    free(state);
    *FMUstate = NULL;
    return fmi2OK;
}

/* The bytes of `state` (computed once and cached); borrowed reference or NULL. GIL held. */
static PyObject* serialized_bytes(Instance* inst, FmuState* state, const char* function)
{
    if (!state->serialized) {
        state->serialized = instance_call(inst, inst->slave_class, "_fmu_state_to_bytes",
                                          inst->py->Py_BuildValue("(O)", state->state));
        if (!state->serialized) instance_python_failed(inst, function);
    }
    return state->serialized;
}

/* fmi2SerializedFMUstateSize (want_size: the size into *size_out) and fmi2SerializeFMUstate
   (the bytes into out[0..size)): one path, `function` names the call in its messages. */
static fmi2Status serialize_state(fmi2Component c, fmi2FMUstate FMUstate, int want_size,
                                  fmi2Byte out[], size_t size, size_t* size_out,
                                  const char* function)
{
    Instance* inst = instance_of(c);
    if (!inst) return fmi2Error;
    FmuState* state = state_of(FMUstate);
    const char* missing = !state                   ? "not a state of this FMU"
                          : want_size && !size_out ? "size is NULL"
                          : !want_size && size > 0 && !out ? "serializedState is NULL"
                                                           : NULL;
    if (missing) {
        instance_log(inst, fmi2Error, "logStatusError", "%s: %s", function, missing);
        return fmi2Error;
    }
    const PyApi* py = inst->py;
    int gil = py->PyGILState_Ensure();
    PyObject* bytes = serialized_bytes(inst, state, function);
    char* data = NULL;
    Py_ssize_t n = 0;
    fmi2Status status = fmi2Error;
    if (bytes && py->PyBytes_AsStringAndSize(bytes, &data, &n) == 0) {
        if (want_size) {
            *size_out = (size_t)n;
            status = fmi2OK;
        } else if ((size_t)n > size) {
            instance_log(inst, fmi2Error, "logStatusError", "%s: buffer of %zu bytes, the "
                         "state needs %zd (fmi2SerializedFMUstateSize)", function, size, n);
        } else {
            memcpy(out, data, (size_t)n);
            status = fmi2OK;
        }
    } else if (bytes) {
        status = instance_python_failed(inst, function);
    }
    status = instance_drain_log(inst, status);
    py->PyGILState_Release(gil);
    return status;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t* size)
{
    return serialize_state(c, FMUstate, 1, NULL, 0, size, "fmi2SerializedFMUstateSize");
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size)
{
    return serialize_state(c, FMUstate, 0, serializedState, size, NULL,
                           "fmi2SerializeFMUstate");
}

/* 0 (and the reason logged) when the slave's _fmu_state_from_bytes answered an invalid state:
   its dict has format "invalid" and a reason (wetclutch_fmu_common.ProjectSlave).  Refused
   here, so a master learns at deserialization, not at fmi2SetFMUstate, that the bytes are not
   a state of this FMU.  GIL held. */
static int state_is_valid(Instance* inst, PyObject* restored)
{
    const PyApi* py = inst->py;
    if (!py->PyObject_HasAttrString(restored, "get")) return 1; /* not a dict: the slave's own */
    PyObject* format = instance_call(inst, restored, "get", py->Py_BuildValue("(s)", "format"));
    char text[64] = "";
    if (format) python_str(py, format, text, sizeof(text));
    if (format) py->Py_DecRef(format);
    if (py->PyErr_Occurred()) py->PyErr_Clear();
    if (strcmp(text, "invalid") != 0) return 1;
    PyObject* reason = instance_call(inst, restored, "get", py->Py_BuildValue("(s)", "reason"));
    char why[1024] = "";
    if (reason) python_str(py, reason, why, sizeof(why));
    if (reason) py->Py_DecRef(reason);
    if (py->PyErr_Occurred()) py->PyErr_Clear();
    instance_log(inst, fmi2Error, "logStatusError", "fmi2DeSerializeFMUstate: the bytes are not "
                 "a serialized state of this FMU %s", why);
    return 0;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate* FMUstate)
{
    Instance* inst = instance_of(c);
    if (!inst) return fmi2Error;
    if (!FMUstate || (size > 0 && !serializedState)) {
        instance_log(inst, fmi2Error, "logStatusError", "fmi2DeSerializeFMUstate: %s is NULL",
                     !FMUstate ? "FMUstate" : "serializedState");
        return fmi2Error;
    }
    const PyApi* py = inst->py;
    int gil = py->PyGILState_Ensure();
    PyObject* bytes = py->PyBytes_FromStringAndSize(size ? serializedState : "", (Py_ssize_t)size);
    PyObject* restored = bytes ? instance_call(inst, inst->slave_class, "_fmu_state_from_bytes",
                                               py->Py_BuildValue("(O)", bytes))
                               : NULL;
    fmi2Status status = restored ? fmi2OK : instance_python_failed(inst, "fmi2DeSerializeFMUstate");
    if (restored && !state_is_valid(inst, restored)) { /* logged */
        py->Py_DecRef(restored);
        restored = NULL;
        status = fmi2Error;
    }
    FmuState* state = restored ? calloc(1, sizeof(FmuState)) : NULL;
    if (restored && !state)
        instance_log(inst, fmi2Error, "logStatusError", "fmi2DeSerializeFMUstate: out of "
                     "memory for the state");
    if (state) {
        state->magic = STATE_MAGIC;
        state->state = restored;
        state->serialized = bytes;
        bytes = NULL;
        *FMUstate = state;
    } else if (restored) {
        py->Py_DecRef(restored);
        status = fmi2Error;
    }
    if (bytes) py->Py_DecRef(bytes);
    status = instance_drain_log(inst, status);
    py->PyGILState_Release(gil);
    return status;
}

/* ---------------------------------------------------------------------------------------- */
/* status inquiries (FMI 2.0 sec. 4.2.3): doStep is synchronous, nothing is ever pending     */
/* ---------------------------------------------------------------------------------------- */
static fmi2Status not_available(Instance* inst, const char* function, fmi2StatusKind s)
{
    static const char* const KINDS[] = {"fmi2DoStepStatus", "fmi2PendingStatus",
                                        "fmi2LastSuccessfulTime", "fmi2Terminated"};
    const char* kind = ((unsigned)s < 4) ? KINDS[s] : "an unknown status kind";
    instance_log(inst, fmi2Discard, "logStatusDiscard", "%s: %s is not available from this "
                 "function (fmi2DoStep never returns fmi2Pending)", function, kind);
    return fmi2Discard;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status* value)
{
    Instance* inst = instance_of(c);
    if (!inst || !value) return fmi2Error;
    if (s == fmi2DoStepStatus) {
        *value = inst->last_step_status;
        return fmi2OK;
    }
    return not_available(inst, "fmi2GetStatus", s);
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real* value)
{
    Instance* inst = instance_of(c);
    if (!inst || !value) return fmi2Error;
    if (s != fmi2LastSuccessfulTime) return not_available(inst, "fmi2GetRealStatus", s);
    if (!inst->last_time_method) {
        *value = inst->tracked_time;
        return fmi2OK;
    }
    /* the slave knows: after a discard its time is the last successful one, also after a
       restored FMU state */
    const PyApi* py = inst->py;
    int gil = py->PyGILState_Ensure();
    PyObject* t = py->PyObject_CallObject(inst->last_time_method, NULL);
    fmi2Status status = fmi2OK;
    double time = t ? py->PyFloat_AsDouble(t) : 0.0;
    if (!t || py->PyErr_Occurred()) {
        status = instance_python_failed(inst, "fmi2GetRealStatus(fmi2LastSuccessfulTime)");
        time = inst->tracked_time;
    }
    if (t) py->Py_DecRef(t);
    *value = time;
    status = instance_drain_log(inst, status);
    py->PyGILState_Release(gil);
    return status;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer* value)
{
    Instance* inst = instance_of(c);
    if (!inst || !value) return fmi2Error;
    return not_available(inst, "fmi2GetIntegerStatus", s);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean* value)
{
    Instance* inst = instance_of(c);
    if (!inst || !value) return fmi2Error;
    if (s != fmi2Terminated) return not_available(inst, "fmi2GetBooleanStatus", s);
    /* after a discarded step the slave cannot go on by itself past fmi2LastSuccessfulTime
       (FMI 2.0 sec. 4.2.3); a master may still restore a state or change the inputs */
    *value = inst->last_step_status == fmi2Discard ? fmi2True : fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String* value)
{
    Instance* inst = instance_of(c);
    if (!inst || !value) return fmi2Error;
    return not_available(inst, "fmi2GetStringStatus", s);
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    Instance* inst = instance_of(c);
    if (!inst) return fmi2Error;
    instance_log(inst, fmi2Error, "logStatusError", "fmi2CancelStep: no fmi2DoStep is pending "
                 "(this FMU steps synchronously and never returns fmi2Pending)");
    return fmi2Error;
}

/* ---------------------------------------------------------------------------------------- */
/* not provided by this FMU (modelDescription.xml says so): fmi2Error with the reason        */
/* ---------------------------------------------------------------------------------------- */
static fmi2Status refuse(fmi2Component c, const char* function, const char* reason)
{
    Instance* inst = instance_of(c);
    if (inst) instance_log(inst, fmi2Error, "logStatusError", "%s: %s", function, reason);
    return fmi2Error;
}

#define ME_ONLY "Model Exchange only; this FMU is Co-Simulation only"

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown[],
                                        size_t nUnknown, const fmi2ValueReference vKnown[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    (void)vUnknown, (void)nUnknown, (void)vKnown, (void)nKnown, (void)dvKnown, (void)dvUnknown;
    return refuse(c, "fmi2GetDirectionalDerivative",
                  "not provided (providesDirectionalDerivative = false)");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[])
{
    (void)vr, (void)nvr, (void)order, (void)value;
    return refuse(c, "fmi2SetRealInputDerivatives",
                  "not provided (canInterpolateInputs = false: inputs are held over a step)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[])
{
    (void)vr, (void)nvr, (void)order, (void)value;
    return refuse(c, "fmi2GetRealOutputDerivatives",
                  "not provided (maxOutputDerivativeOrder = 0)");
}

/* A Model Exchange function: refused, its arguments unused (`unused`: (void) casts). */
#define ME_FUNCTION(name, params, unused)                                                      \
    fmi2Status name params                                                                     \
    {                                                                                          \
        unused;                                                                                \
        return refuse(c, #name, ME_ONLY);                                                      \
    }

ME_FUNCTION(fmi2EnterEventMode, (fmi2Component c), (void)0)
ME_FUNCTION(fmi2NewDiscreteStates, (fmi2Component c, fmi2EventInfo* eventInfo), (void)eventInfo)
ME_FUNCTION(fmi2EnterContinuousTimeMode, (fmi2Component c), (void)0)
ME_FUNCTION(fmi2CompletedIntegratorStep,
            (fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
             fmi2Boolean* enterEventMode, fmi2Boolean* terminateSimulation),
            ((void)noSetFMUStatePriorToCurrentPoint, (void)enterEventMode,
             (void)terminateSimulation))
ME_FUNCTION(fmi2SetTime, (fmi2Component c, fmi2Real time), (void)time)
ME_FUNCTION(fmi2SetContinuousStates, (fmi2Component c, const fmi2Real x[], size_t nx),
            ((void)x, (void)nx))
ME_FUNCTION(fmi2GetDerivatives, (fmi2Component c, fmi2Real derivatives[], size_t nx),
            ((void)derivatives, (void)nx))
ME_FUNCTION(fmi2GetEventIndicators, (fmi2Component c, fmi2Real eventIndicators[], size_t ni),
            ((void)eventIndicators, (void)ni))
ME_FUNCTION(fmi2GetContinuousStates, (fmi2Component c, fmi2Real x[], size_t nx),
            ((void)x, (void)nx))
ME_FUNCTION(fmi2GetNominalsOfContinuousStates,
            (fmi2Component c, fmi2Real x_nominal[], size_t nx), ((void)x_nominal, (void)nx))
