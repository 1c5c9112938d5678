/*
 * Compiled steps (fmi2_instance.h, NativeStep; docs/FMU.md, "Compiled steps"): the doStep a
 * slave lets the binary take without entering Python.  A slave names its step in
 * native_step(): the address of a C function (the clutch: wetclutch_core.fmu_step, a numba
 * cfunc) or the number of one of the steps below, built into the binary.
 *
 * Built in:
 *   1  the pressure profile (fmu_src/pressure_profile_slave.py, MODEL.md 8): with profile_n = 0
 *      the trapezoid p(t) = 0 before t_onset, linear to p_max at t_full, held to t_release,
 *      linear to 0 at t_off; with profile_n = n > 0 the piecewise-linear table of the knots
 *      (profile_t_k, profile_p_k), k = 1..n (p_1 before t_1, the last knot with t_k <= t
 *      linear to the next, p_n after t_n); evaluated in the order of pressure_at() (the same
 *      doubles).  Context: int64 [address of double {t, time rtol}, value references of
 *      p_max, t_onset, t_full, t_release, t_off, p_control, profile_n, then N (the table's
 *      size), the value references of profile_t_1..N, of profile_p_1..N].
 */
#include "fmi2_instance.h"

#include <math.h>
#include <stdint.h>
#include <string.h>

/* ---------------------------------------------------------------------------------------- */
/* builtin 1: the pressure profile                                                          */
/* ---------------------------------------------------------------------------------------- */
static double table_pressure(double t, const double* v, const int64_t* times,
                             const int64_t* pressures, long n)
{
    long k = n - 1;
    while (k >= 0 && v[times[k]] > t) --k;
    if (k < 0) return v[pressures[0]];
    if (k == n - 1) return v[pressures[n - 1]];
    double p_k = v[pressures[k]], t_k = v[times[k]];
    return p_k + (v[pressures[k + 1]] - p_k) * (t - t_k) / (v[times[k + 1]] - t_k);
}

static double profile_pressure(double t, const double* v, const int64_t* vr)
{
    long n = (long)v[vr[6]], size = (long)vr[7];
    if (n > 0 && n <= size) return table_pressure(t, v, vr + 8, vr + 8 + size, n);
    double p_max = v[vr[0]], t_onset = v[vr[1]], t_full = v[vr[2]], t_release = v[vr[3]],
           t_off = v[vr[4]];
    if (t <= t_onset || t >= t_off) return 0.0;
    if (t < t_full) return p_max * (t - t_onset) / (t_full - t_onset);
    if (t <= t_release) return p_max;
    return p_max * (t_off - t) / (t_off - t_release);
}

static int32_t pressure_profile_step(double t, double h, const int64_t* context, double* values,
                                     long long* control)
{
    double* state = (double*)(uintptr_t)context[0]; /* {t, time rtol} */
    const int64_t* vr = context + 1;
    if (h != 0.0) {
        double now = state[0];
        if (!(h > 0.0 && isfinite(h))) return NATIVE_NOT_TAKEN;
        double scale = fabs(now) > 1.0 ? fabs(now) : 1.0;
        if (!(fabs(t - now) <= state[1] * scale)) return NATIVE_NOT_TAKEN;
        state[0] = t + h;
        control[CONTROL_NATIVE_STEPS] += 1;
    } else {
        control[CONTROL_REFRESHES] += 1;
    }
    values[vr[5]] = profile_pressure(state[0], values, vr);
    control[CONTROL_VALID] = 1;
    return NATIVE_TAKEN;
}

NativeStepFn native_builtin(long id)
{
    switch (id) {
    case 1:
        return pressure_profile_step;
    default:
        return NULL;
    }
}

/* ---------------------------------------------------------------------------------------- */
/* attaching and calling                                                                    */
/* ---------------------------------------------------------------------------------------- */
static long item_value(const PyApi* py, PyObject* seq, Py_ssize_t i)
{
    PyObject* item = py->PySequence_GetItem(seq, i);
    long value = item ? py->PyLong_AsLong(item) : 0;
    if (item) py->Py_DecRef(item);
    return value;
}

void native_attach(Instance* inst)
{
    const PyApi* py = inst->py;
    memset(&inst->native, 0, sizeof(inst->native));
    if (inst->buffer.n == 0 || py->PyObject_HasAttrString(inst->slave, "native_step") != 1)
        return;
    PyObject* info = instance_call(inst, inst->slave, "native_step", NULL);
    if (!info || py->PySequence_Size(info) != 3) {
        if (py->PyErr_Occurred()) py->PyErr_Clear();
        if (info) py->Py_DecRef(info);
        instance_log(inst, fmi2OK, "logEvents", "compiled step: none (steps through Python)");
        return;
    }
    long kind = item_value(py, info, 0);
    long function = item_value(py, info, 1);
    long context = item_value(py, info, 2);
    py->Py_DecRef(info);
    if (py->PyErr_Occurred()) {
        py->PyErr_Clear();
        return;
    }
    NativeStepFn fn = NULL;
    if (kind == NATIVE_ADDRESS)
        fn = (NativeStepFn)(uintptr_t)function;
    else if (kind == NATIVE_BUILTIN)
        fn = native_builtin(function);
    if (!fn || !context) {
        instance_log(inst, fmi2OK, "logEvents", "compiled step: unknown (steps through Python)");
        return;
    }
    inst->native.fn = fn;
    inst->native.context = (const int64_t*)(uintptr_t)context; /* kept alive by the slave */
    instance_log(inst, fmi2OK, "logEvents", "compiled step: %s",
                 kind == NATIVE_ADDRESS ? "the slave's compiled function" : "built in");
}

int native_armed(const Instance* inst)
{
    const ValueBuffer* b = &inst->buffer;
    return inst->native.fn && b->n != 0 && b->control[CONTROL_NATIVE];
}

int native_try(Instance* inst, double t, double h)
{
    const ValueBuffer* b = &inst->buffer;
    if (!native_armed(inst)) return 0;
    return inst->native.fn(t, h, inst->native.context, b->values, b->control) == NATIVE_TAKEN;
}
