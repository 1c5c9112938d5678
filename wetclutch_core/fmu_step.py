"""The clutch FMU's fmi2DoStep as one compiled function the FMU binary calls without Python.

The FMU layer (fmu_src/wetclutch_fmu_slave.py) keeps the model in a :class:`~wetclutch_core.
solver.Stepper`; per communication step it takes the inputs the host set, advances the stepper
and writes every output into the value buffer the C binary serves (docs/FMU.md, "Value
access").  Done in Python, that costs 3-5 times the integration itself.  :func:`clutch_step`
is the same step as a numba ``cfunc`` (a C function pointer): the FMU binary calls it directly,
without the interpreter and without the GIL, whenever the step is an ordinary one:

- every input used by the shaft mode is finite, inside its hard limits and inside the band
  without warnings (``interface.check_spec``; the same test as ``check_operating_point``'s
  fast path), so there is nothing to log;
- the step size is > 0 and the communication point is the FMU's time (``TIME_MATCH_RTOL``);
- the integrator reaches the step's end.

Anything else (an input to warn about or refuse, a wrong communication point, a solver
failure) returns :data:`FALLBACK` with the model untouched (an exception inside a kernel: see
:meth:`CompiledStep.pull`), and the binary takes the step
through the slave's Python ``do_step``, which logs what it has to say.  The arithmetic is the
Python path's own (the same compiled kernels: ``fmu_metrics.advance_tracked``, which runs
``integrate`` and folds every accepted step into the metric trackers, ``output_row_damping``,
``piston_pressure``), so both paths give bit-identical results (tests/test_fmu_native.py).

Ownership: while :class:`CompiledStep` is *armed* (control slot ``CONTROL_NATIVE``), its
arrays hold the model's truth; :meth:`CompiledStep.pull` hands it back to the stepper before
any Python code of the slave runs, :meth:`CompiledStep.arm` takes it over after a Python step.

``h == 0`` asks for a refresh instead of a step: apply the pending inputs at the current time
and write the outputs (what the slave's ``refresh_values`` does for a get after a set).
"""

from __future__ import annotations

import math

import numpy as np
from numba import carray, cfunc

from wetclutch_core.fmu_metrics import (
    METRIC_SLOTS,
    N_TRACK,
    advance_tracked,
    metric_columns,
    new_tracker,
)
from wetclutch_core.interface import INPUT_NAMES, check_spec
from wetclutch_core.model import (
    N_INPUTS,
    SHAFT_IMPOSED_SPEED,
    SHAFT_LOAD_TORQUE,
    U_OMEGA_OUT_EXT,
    U_P0,
    U_P_LAG0,
    U_SHAFT_MODE,
    U_T_LAG,
    U_T_LOAD,
    output_names,
    output_row_damping,
    piston_pressure,
)
from wetclutch_core.native_abi import (
    CONTROL_NATIVE_BUSY,
    CONTROL_PENDING,
    CONTROL_VALID,
    FALLBACK,
    N_CONTROL,
    SIGNATURE,
    commit_step,
    steppable,
)
from wetclutch_core.native_abi import as_f64_pointer as _f64
from wetclutch_core.native_abi import as_i64_pointer as _i64
from wetclutch_core.packing import store_inputs
from wetclutch_core.solver import N_COUNTERS, STATUS_DONE

# the context: int64 slots, array addresses first
(X_Y, X_U, X_P, X_ATOL, X_COUNTERS, X_SCALARS, X_APPLIED, X_SNAP_Y, X_SNAP_COUNTERS,
 X_IN_VR, X_BOUNDS, X_OUT_VR, X_OUT_IDX, X_HUB_VR, X_INTS, X_TRACK, X_SNAP_TRACK, X_COLUMNS,
 X_METRIC_VR, N_CONTEXT) = range(20)
# float64 scalars
(S_T, S_H, S_RTOL, S_H_MIN, S_H_MAX, S_SLIP_FRACTION, S_INERTIA, S_TIME_RTOL,
 S_MAX_COUPLED_STEP, N_SCALARS) = range(10)
# int64 scalars
(I_N, I_NP, I_NOUT, I_NIDX, I_NBUF, I_MAX_STEPS, I_OMEGA_OUT, I_VR_POWER, I_VR_ENGAGED,
 I_FPOW, I_VPOW, I_OMEGA_IN, I_SLIP, I_NMETRIC, N_INTS) = range(15)
N_HUB = 5  # hub_damping, hub_inertia, hub_time, load_torque_held, hub_kinetic_energy
#: per input: lower, lower inclusive, upper, upper inclusive, warn below, warn above, mode mask
N_BOUND = 7
N_IN = len(INPUT_NAMES)
# clutch_step reads the inputs in INPUT_NAMES' order and stores them in that order
if tuple(INPUT_NAMES) != ("p_control", "omega_in", "T_oil", "omega_out_ext", "T_load"):
    raise ImportError("fmu_step expects interface.INPUT_NAMES = (p_control, omega_in, T_oil, "
                      "omega_out_ext, T_load)")


@cfunc(SIGNATURE, cache=True, nopython=True)
def clutch_step(t, h, ctx_ptr, values_ptr, control_ptr):  # pragma: no cover - compiled
    """One fmi2DoStep(t, h) of the clutch FMU (h = 0: a refresh); TAKEN or FALLBACK."""
    ctx = carray(ctx_ptr, (N_CONTEXT,))
    ints = carray(_i64(ctx[X_INTS]), (N_INTS,))
    N = ints[I_N]
    y = carray(_f64(ctx[X_Y]), (N,))
    U = carray(_f64(ctx[X_U]), (N_INPUTS,))
    P = carray(_f64(ctx[X_P]), (ints[I_NP],))
    atol = carray(_f64(ctx[X_ATOL]), (N,))
    counters = carray(_i64(ctx[X_COUNTERS]), (N_COUNTERS,))
    sc = carray(_f64(ctx[X_SCALARS]), (N_SCALARS,))
    applied = carray(_f64(ctx[X_APPLIED]), (N_IN,))
    snap_y = carray(_f64(ctx[X_SNAP_Y]), (N,))
    snap_counters = carray(_i64(ctx[X_SNAP_COUNTERS]), (N_COUNTERS,))
    in_vr = carray(_i64(ctx[X_IN_VR]), (N_IN,))
    bounds = carray(_f64(ctx[X_BOUNDS]), (N_IN * N_BOUND,))
    n_idx = ints[I_NIDX]
    out_vr = carray(_i64(ctx[X_OUT_VR]), (n_idx,))
    out_idx = carray(_i64(ctx[X_OUT_IDX]), (n_idx,))
    control = carray(control_ptr, (N_CONTROL,))
    track = carray(_f64(ctx[X_TRACK]), (N_TRACK,))
    snap_track = carray(_f64(ctx[X_SNAP_TRACK]), (N_TRACK,))
    columns = carray(_i64(ctx[X_COLUMNS]), (5,))
    n_metric = ints[I_NMETRIC]
    metric_vr = carray(_i64(ctx[X_METRIC_VR]), (len(METRIC_SLOTS),))
    t_now = sc[S_T]
    refresh = h == 0.0
    if not refresh:
        if not steppable(t, h, t_now, sc[S_TIME_RTOL]):
            return FALLBACK
        # a step beyond the coupled system's limit: refused in Python (fmi2Error)
        if (int(U[U_SHAFT_MODE]) == SHAFT_LOAD_TORQUE
                and h > sc[S_MAX_COUPLED_STEP] * (1.0 + 1e-9)):
            return FALLBACK
    # the inputs: the pending ones checked like check_operating_point's fast path
    U2 = U.copy()
    given = applied.copy()
    if control[CONTROL_PENDING] != 0:
        values = carray(values_ptr, (ints[I_NBUF],))
        mode = int(U[U_SHAFT_MODE])
        for i in range(N_IN):
            value = values[in_vr[i]]
            given[i] = value
            b = bounds[i * N_BOUND:(i + 1) * N_BOUND]
            if (int(b[6]) >> mode) & 1 == 0:
                continue
            lo_ok = b[0] <= value if b[1] != 0.0 else b[0] < value
            hi_ok = value <= b[2] if b[3] != 0.0 else value < b[2]
            if not (lo_ok and hi_ok and b[4] <= value <= b[5]):
                return FALLBACK
        # held as Stepper.set_inputs holds them: the actuator lag continues from the piston
        # pressure now (kept under the same control pressure), no pressure ramp
        p_lag, t_lag = U[U_P_LAG0], U[U_T_LAG]
        if given[0] != U[U_P0]:
            p_lag, t_lag = piston_pressure(t_now, U, P)[0], t_now
        store_inputs(U2, given[0], given[1], given[2], given[3], given[4], mode, 0.0, 0.0,
                     p_lag, t_lag)
    # from here on the model and the buffer change: BUSY says so until the commit, so that an
    # exception inside a kernel (numba then returns 0 from the cfunc: "not taken") leaves a
    # state the slave restores from the snapshot (CompiledStep.pull)
    snap_y[:] = y
    snap_counters[:] = counters
    snap_track[:] = track
    control[CONTROL_VALID] = 0
    control[CONTROL_NATIVE_BUSY] = 1
    t_end = t_now
    h_next = sc[S_H]
    if not refresh:
        if int(U2[U_SHAFT_MODE]) == SHAFT_IMPOSED_SPEED:
            y[ints[I_OMEGA_OUT]] = U2[U_OMEGA_OUT_EXT]
        # the metric outputs are folded in at every accepted step (fmu_metrics)
        status, t_end, h_next = advance_tracked(
            t, t + h, y, sc[S_H], U2, P, sc[S_RTOL], atol, sc[S_H_MIN], sc[S_H_MAX],
            ints[I_MAX_STEPS], counters, track, sc[S_SLIP_FRACTION], columns)
        if status != STATUS_DONE:
            y[:] = snap_y
            counters[:] = snap_counters
            track[:] = snap_track
            control[CONTROL_NATIVE_BUSY] = 0
            return FALLBACK
    # the outputs (the slave's _push_outputs)
    values = carray(values_ptr, (ints[I_NBUF],))
    out = np.empty(ints[I_NOUT])
    # True as a runtime value (a literal would compile output_row_damping a second time)
    damping = output_row_damping(t_end, y, U2, P, out, ints[I_NOUT] > 0)
    for k in range(n_idx):
        values[out_vr[k]] = out[out_idx[k]]
    values[ints[I_VR_POWER]] = out[ints[I_FPOW]] + out[ints[I_VPOW]]
    w1 = out[ints[I_OMEGA_IN]]
    values[ints[I_VR_ENGAGED]] = 1.0 if (
        w1 > 0.0 and abs(out[ints[I_SLIP]]) <= sc[S_SLIP_FRACTION] * w1) else 0.0
    held = U2[U_T_LOAD] if int(U2[U_SHAFT_MODE]) == SHAFT_LOAD_TORQUE else 0.0
    hub_vr = carray(_i64(ctx[X_HUB_VR]), (N_HUB,))
    values[hub_vr[0]] = damping
    values[hub_vr[1]] = sc[S_INERTIA]
    values[hub_vr[2]] = t_end
    values[hub_vr[3]] = held
    w2 = y[ints[I_OMEGA_OUT]]
    values[hub_vr[4]] = 0.5 * sc[S_INERTIA] * w2 * w2
    for k in range(n_metric):
        values[metric_vr[k]] = track[METRIC_SLOTS[k]]
    # commit
    U[:] = U2
    applied[:] = given
    sc[S_T] = t_end
    sc[S_H] = h_next
    control[CONTROL_NATIVE_BUSY] = 0
    return commit_step(control, refresh)


class CompiledStep:
    """The arrays :func:`clutch_step` works on, and their hand-over with a Stepper.

    ``input_vrs``: the value references of the FMU inputs named ``INPUT_NAMES``;
    ``out_vrs``/``out_idx``: buffer slots and their positions in the core's output vector;
    ``vr_power_loss``, ``vr_engaged``: those outputs' slots; ``hub_vrs``: the slots of the
    hub outputs (damping, inertia, time, load torque held, kinetic energy);
    ``max_coupled_step``: the largest step taken in the load-torque shaft mode (a larger one
    goes to Python, which refuses it); ``metric_vrs``: the slots of the metric outputs
    (``fmu_metrics.METRIC_OUTPUTS``, in that order; none: not written).
    """

    def __init__(self, n_state: int, n_parameters: int, input_vrs, out_vrs, out_idx,
                 vr_power_loss: int, vr_engaged: int, hub_vrs, n_pairs: int,
                 buffer_size: int, time_rtol: float,
                 max_coupled_step: float = math.inf, metric_vrs=None) -> None:
        names = output_names(n_pairs)
        self.y = np.zeros(n_state)
        self.U = np.zeros(N_INPUTS)
        self.P = np.zeros(n_parameters)
        self.atol = np.zeros(n_state)
        self.counters = np.zeros(N_COUNTERS, dtype=np.int64)
        self.scalars = np.zeros(N_SCALARS)
        self.applied = np.zeros(N_IN)
        self.snap_y = np.zeros(n_state)
        self.snap_counters = np.zeros(N_COUNTERS, dtype=np.int64)
        self.in_vr = np.array(input_vrs, dtype=np.int64)
        self.bounds = np.zeros(N_IN * N_BOUND)
        for i, name in enumerate(INPUT_NAMES):
            lo, lo_incl, hi, hi_incl, warn_lo, warn_hi, modes = check_spec(name)
            self.bounds[i * N_BOUND:(i + 1) * N_BOUND] = (
                lo, float(lo_incl), hi, float(hi_incl), warn_lo, warn_hi,
                float(sum(1 << m for m in modes)))
        self.out_vr = np.array(out_vrs, dtype=np.int64)
        self.out_idx = np.array(out_idx, dtype=np.int64)
        self.ints = np.zeros(N_INTS, dtype=np.int64)
        self.hub_vr = np.array(hub_vrs, dtype=np.int64)
        #: the metric trackers (fmu_metrics; the model's state while armed) and a snapshot
        self.track = np.zeros(N_TRACK)
        self.snap_track = np.zeros(N_TRACK)
        self.columns = metric_columns(names)
        given = [] if metric_vrs is None else [int(v) for v in metric_vrs]
        if given and len(given) != len(METRIC_SLOTS):
            raise ValueError(f"{len(METRIC_SLOTS)} metric value references needed, or none")
        self.metric_vr = np.array(given + [0] * (len(METRIC_SLOTS) - len(given)),
                                  dtype=np.int64)
        if self.hub_vr.shape != (N_HUB,) or self.in_vr.shape != (N_IN,):
            raise ValueError(f"{N_IN} input and {N_HUB} hub value references needed")
        self.ints[[I_N, I_NP, I_VR_POWER, I_VR_ENGAGED]] = (
            n_state, n_parameters, vr_power_loss, vr_engaged)
        self.ints[I_NOUT] = len(names)
        self.ints[I_FPOW] = names.index("friction_power")
        self.ints[I_VPOW] = names.index("viscous_power")
        self.ints[I_OMEGA_IN] = names.index("omega_in")
        self.ints[I_SLIP] = names.index("slip")
        self.ints[I_NMETRIC] = len(given)
        if max(list(input_vrs) + list(hub_vrs) + given
               + [vr_power_loss, vr_engaged]) >= buffer_size:
            raise ValueError("value references outside the value buffer")
        self.ints[I_NBUF] = buffer_size
        self.ints[I_NIDX] = len(self.out_vr)
        if len(self.out_idx) != len(self.out_vr) or (
                len(self.out_vr) and (self.out_vr.max() >= buffer_size
                                      or self.out_idx.max() >= len(names))):
            raise ValueError("output slots outside the value buffer or the output vector")
        self.scalars[S_TIME_RTOL] = time_rtol
        self.scalars[S_MAX_COUPLED_STEP] = max_coupled_step  # load-torque mode (the .ssp's)
        arrays = (self.y, self.U, self.P, self.atol, self.counters, self.scalars, self.applied,
                  self.snap_y, self.snap_counters, self.in_vr, self.bounds, self.out_vr,
                  self.out_idx, self.hub_vr, self.ints, self.track, self.snap_track,
                  self.columns, self.metric_vr)
        self.context = np.array([a.ctypes.data for a in arrays], dtype=np.int64)
        self._arrays = arrays  # alive as long as the context

    @property
    def address(self) -> int:
        """The C function pointer of :func:`clutch_step`."""
        return clutch_step.address

    @property
    def context_address(self) -> int:
        return int(self.context.ctypes.data)

    def arm(self, stepper, applied: dict[str, float], slip_fraction: float,
            track: np.ndarray | None = None) -> None:
        """Take over ``stepper``'s state and held inputs (``applied``: the FMU input values,
        by core input name, that made them) and the metric trackers ``track`` (default: those
        of an FMU that has taken no step)."""
        if stepper.state.y.shape != self.y.shape or stepper._P.shape != self.P.shape:
            raise ValueError("stepper does not fit the compiled step's arrays")
        self.y[:] = stepper.state.y
        self.U[:] = stepper.inputs
        self.P[:] = stepper._P
        self.atol[:] = stepper._setup.atol
        self.counters[:] = stepper.state.counters
        o = stepper.options
        sc = self.scalars
        sc[S_T], sc[S_H] = stepper.state.t, stepper.state.h
        sc[S_RTOL], sc[S_H_MIN], sc[S_H_MAX] = o.rtol, o.h_min, o.h_max
        sc[S_SLIP_FRACTION] = slip_fraction
        sc[S_INERTIA] = float(stepper.params.I_f)
        self.ints[I_MAX_STEPS] = o.max_steps
        self.ints[I_OMEGA_OUT] = stepper.layout.omega_out
        self.applied[:] = [float(applied[name]) for name in INPUT_NAMES]
        self.track[:] = new_tracker() if track is None else track

    def pull(self, stepper, control) -> dict[str, float]:
        """Give ``stepper`` the state and inputs the compiled steps reached; returns the FMU
        input values they applied, by core input name.  After a call that ended inside a
        kernel (``control[CONTROL_NATIVE_BUSY]`` still set: it raised) the state is the
        snapshot of that call's start (the Python step then raises the same error and logs
        it)."""
        if control[CONTROL_NATIVE_BUSY]:
            self.y[:] = self.snap_y
            self.counters[:] = self.snap_counters
            self.track[:] = self.snap_track
            control[CONTROL_NATIVE_BUSY] = 0
        st = stepper.state
        st.y[:] = self.y
        st.counters[:] = self.counters
        st.t, st.h = float(self.scalars[S_T]), float(self.scalars[S_H])
        applied = dict(zip(INPUT_NAMES, self.applied.tolist(), strict=True))
        stepper.adopt_inputs(self.U.copy(), applied)
        return applied
