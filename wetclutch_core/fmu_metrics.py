"""The clutch FMU's metric outputs, read at the solver's own accepted steps (issue 27, item 2).

A master sees the FMU only at its communication points, so an engagement time or a peak torque
it reads from the sampled outputs moves with its step (a 0.5 ms lock-up spike is missed by a
10 ms sample).  The FMU therefore tracks the metrics itself, inside ``fmi2DoStep``, at every
step its integrator accepts, with the definitions of ``metrics.py`` (MODEL.md 8):

``lockup_time`` [s]
    the time the slip last entered the engaged band |w1 - w2| <= f w1 from above (f =
    ``engaged_slip_fraction``, w1 = omega_in > 0), linearly interpolated between the two
    accepted steps around the entry (``metrics.first_crossing_below``'s interpolation of the
    distance |w1 - w2| - f w1); :data:`NOT_YET` (-1) until the first entry.  For the paper's
    scenario (one engagement) it is ``compute_metrics``' engagement time t_e.
``lockup_energy`` [J]
    the energy dissipated in the pack up to that entry (``energy_dissipated`` interpolated at
    ``lockup_time`` between the same two steps); -1 until the first entry.  While the clutch
    holds (the true stick: no slip) nothing more is dissipated, so for the paper's scenario
    it is the engagement's heat E of ``compute_metrics`` (the energy up to the release).
``peak_torque`` [N m]
    max |T_c + T_v| over the accepted steps since the start (the start state included):
    ``compute_metrics``' peak torque.
``lockup_overshoot`` [N m]
    once the release of the first lock-up is seen: the largest torque T_c + T_v over the
    accepted steps up to the release minus the torque at the release (the engaged plateau),
    at least 0: ``compute_metrics``' lock-up overshoot.  The release is the first doStep,
    while the clutch holds after its first lock-up, whose held control pressure is more than
    :data:`RELEASE_FALL` (relative) below the highest one held since the lock-up (the FMU
    knows no schedule: the start of the pressure's fall; a host that interpolates its input
    table gives a constant pressure with round-off, ~1e-16, which is not a fall); the maximum
    runs from the start, not from the pressure onset, which the FMU does not know either
    (before the onset the torque is the open pack's drag).  :data:`NOT_YET` until then.

The trackers are model state (:data:`N_TRACK` doubles, saved and restored with the FMU state)
and both FMU paths update them with the same compiled function, :func:`advance_tracked`: the
Python step through :func:`advance_stepper`, the compiled step (``fmu_step.clutch_step``)
directly, so the two paths stay bit-identical.  :func:`advance_tracked` runs the solver's
``integrate`` with a small recording buffer; a full buffer returns ``STATUS_BUFFER_FULL`` at
an accepted step, the recorded steps are folded into the trackers and the integration resumes
from there (the same steps as one call: the Jacobian is evaluated afresh after every accepted
step anyway), with the step budget of the whole call.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from wetclutch_core.model import U_OMEGA_OUT_EXT, U_P0, output_row
from wetclutch_core.solver import (
    COUNT_ACCEPTED,
    COUNT_REJECTED,
    STATUS_BUFFER_FULL,
    STATUS_DONE,
    STATUS_MESSAGES,
    SolverError,
    integrate,
)

#: the value of lockup_time and lockup_energy before the first lock-up (FMI outputs cannot be
#: NaN)
NOT_YET = -1.0
#: the tracker slots: a previous sample exists (0/1); its time, its distance into the band
#: d = |w1 - w2| - f w1, whether it was engaged (0/1), its dissipated energy, its torque; the
#: largest (signed) torque so far; the control pressure held over the current doStep and the
#: highest one held since the lock-up (-1: none yet); the four outputs
(TR_HAVE_PREV, TR_PREV_T, TR_PREV_D, TR_PREV_ENGAGED, TR_PREV_ENERGY, TR_PREV_TORQUE,
 TR_MAX_TORQUE, TR_STEP_CONTROL, TR_HOLD_CONTROL, TR_LOCKUP_TIME, TR_LOCKUP_ENERGY,
 TR_PEAK_TORQUE, TR_OVERSHOOT, N_TRACK) = range(14)
#: a fall of the control pressure by more than this share of the highest one held since the
#: lock-up is the release (lockup_overshoot); 1 ppm: far above a host's round-off, far below
#: the first step of any release ramp (the paper's 0.3 s ramp falls 0.03 % in 0.01 ms)
RELEASE_FALL = 1e-6
#: the outputs the trackers give, and their slots
METRIC_OUTPUTS = ("lockup_time", "lockup_energy", "peak_torque", "lockup_overshoot")
METRIC_SLOTS = (TR_LOCKUP_TIME, TR_LOCKUP_ENERGY, TR_PEAK_TORQUE, TR_OVERSHOOT)
#: accepted steps per chunk of :func:`advance_tracked` (one communication step of a master
#: takes 1-30 of them)
CHUNK = 64


def new_tracker() -> np.ndarray:
    """The trackers of an FMU that has taken no step: no sample, no lock-up, peak 0."""
    track = np.zeros(N_TRACK)
    for slot in (TR_STEP_CONTROL, TR_HOLD_CONTROL, TR_LOCKUP_TIME, TR_LOCKUP_ENERGY,
                 TR_OVERSHOOT):
        track[slot] = NOT_YET
    return track


def tracker_problem(values) -> str:
    """Why ``values`` (a sequence of floats) is not a tracker state ('' = it is): the size,
    every slot finite, the flags 0 or 1, the lock-up time, energy and overshoot and the
    control pressures -1 (none yet) or >= 0, the peak >= 0."""
    try:
        v = [float(x) for x in values]
    except (TypeError, ValueError):
        return "the metric trackers are not a list of numbers"
    if len(v) != N_TRACK:
        return f"the metric trackers have {len(v)} values, not {N_TRACK}"
    if not all(math.isfinite(x) for x in v):
        return "the metric trackers hold a value that is not finite"
    if v[TR_HAVE_PREV] not in (0.0, 1.0) or v[TR_PREV_ENGAGED] not in (0.0, 1.0):
        return "the metric trackers' flags must be 0 or 1"
    for slot, name in ((TR_LOCKUP_TIME, "lockup_time"), (TR_LOCKUP_ENERGY, "lockup_energy"),
                       (TR_OVERSHOOT, "lockup_overshoot"),
                       (TR_STEP_CONTROL, "the step's control pressure"),
                       (TR_HOLD_CONTROL, "the hold's control pressure")):
        if not (v[slot] == NOT_YET or v[slot] >= 0.0):
            return f"{name} = {v[slot]!r}: must be {NOT_YET:g} (not yet) or >= 0"
    if v[TR_PEAK_TORQUE] < 0.0:
        return f"peak_torque = {v[TR_PEAK_TORQUE]!r}: must be >= 0"
    return ""


@njit(cache=True)
def see_release(track, control):
    """Before a doStep that holds the control pressure ``control``: if the clutch holds after
    its first lock-up and the pressure falls by more than :data:`RELEASE_FALL` below the
    highest one held since the lock-up, the release begins at this communication point: the
    lock-up overshoot is the largest torque so far minus the torque now (the last accepted
    step's), at least 0."""
    hold = track[TR_HOLD_CONTROL]
    if (track[TR_OVERSHOOT] == NOT_YET and track[TR_LOCKUP_TIME] >= 0.0
            and track[TR_PREV_ENGAGED] != 0.0 and hold >= 0.0
            and control < hold * (1.0 - RELEASE_FALL)):
        track[TR_OVERSHOOT] = max(track[TR_MAX_TORQUE] - track[TR_PREV_TORQUE], 0.0)
    if hold >= 0.0 and control > hold:
        track[TR_HOLD_CONTROL] = control
    track[TR_STEP_CONTROL] = control


@njit(cache=True)
def fold_sample(track, t, torque, slip, omega_in, energy, slip_fraction):
    """Fold one accepted step (time, torque, slip, input speed, dissipated energy) into the
    trackers (the module docstring's definitions)."""
    d = abs(slip) - slip_fraction * omega_in
    engaged = omega_in > 0.0 and d <= 0.0
    if track[TR_HAVE_PREV] != 0.0 and engaged and track[TR_PREV_ENGAGED] == 0.0:
        t0 = track[TR_PREV_T]
        d0 = track[TR_PREV_D]
        frac = 1.0
        if d0 > d:
            frac = min(max(d0 / (d0 - d), 0.0), 1.0)
        track[TR_LOCKUP_TIME] = t0 + frac * (t - t0)
        e0 = track[TR_PREV_ENERGY]
        track[TR_LOCKUP_ENERGY] = max(e0 + frac * (energy - e0), 0.0)
        # the hold begins at the pressure of the step that locked (-1: not known, no step)
        track[TR_HOLD_CONTROL] = track[TR_STEP_CONTROL]
    a = abs(torque)
    if a > track[TR_PEAK_TORQUE]:
        track[TR_PEAK_TORQUE] = a
    if track[TR_HAVE_PREV] == 0.0 or torque > track[TR_MAX_TORQUE]:
        track[TR_MAX_TORQUE] = torque
    track[TR_PREV_TORQUE] = torque
    track[TR_HAVE_PREV] = 1.0
    track[TR_PREV_T] = t
    track[TR_PREV_D] = d
    track[TR_PREV_ENGAGED] = 1.0 if engaged else 0.0
    track[TR_PREV_ENERGY] = energy


@njit(cache=True)
def fold_state(track, t, y, U, P, out, i_torque, i_slip, i_omega_in, i_energy, slip_fraction):
    """:func:`fold_sample` of the state (t, y) under the inputs U (``out``: a scratch output
    row, filled by ``model.output_row``; ``i_*``: the indices of its columns)."""
    output_row(t, y, U, P, out)
    fold_sample(track, t, out[i_torque], out[i_slip], out[i_omega_in], out[i_energy],
                slip_fraction)


@njit(cache=True)
def advance_tracked(t, t_end, y, h, U, P, rtol, atol, h_min, h_max, max_steps, counters,
                    track, slip_fraction, columns):
    """``integrate(t, t_end, y, h, U, P, ...)`` (no recording of its own) with every accepted
    step folded into ``track``; the step budget ``max_steps`` counts the steps of the whole
    call, as one ``integrate`` call would.  ``columns``: the output-row indices of torque,
    slip, omega_in and energy_dissipated.  The start state is folded first when the trackers
    have no sample yet (the FMU's first step).  Returns ``integrate``'s (status, t, h_next);
    ``track`` then holds the steps accepted up to the returned t (the caller rolls it back with
    the state after a failure)."""
    N = y.shape[0]
    out = np.empty(int(columns[4]))
    i_torque, i_slip, i_omega_in, i_energy = columns[0], columns[1], columns[2], columns[3]
    if track[TR_HAVE_PREV] == 0.0:
        fold_state(track, t, y, U, P, out, i_torque, i_slip, i_omega_in, i_energy,
                   slip_fraction)
    see_release(track, U[U_P0])
    rec_t = np.empty(CHUNK)
    rec_y = np.empty((CHUNK, N))
    steps0 = counters[COUNT_ACCEPTED] + counters[COUNT_REJECTED]
    while True:
        budget = max_steps - (counters[COUNT_ACCEPTED] + counters[COUNT_REJECTED] - steps0)
        status, t, h, n = integrate(t, t_end, y, h, U, P, rtol, atol, h_min, h_max,
                                    max(budget, 0), counters, rec_t, rec_y, 0)
        for k in range(n):
            fold_state(track, rec_t[k], rec_y[k], U, P, out, i_torque, i_slip, i_omega_in,
                       i_energy, slip_fraction)
        if status != STATUS_BUFFER_FULL:
            return status, t, h


def metric_columns(names: list[str]) -> np.ndarray:
    """The ``columns`` argument of :func:`advance_tracked` for output names ``names``."""
    return np.array([names.index("torque"), names.index("slip"), names.index("omega_in"),
                     names.index("energy_dissipated"), len(names)], dtype=np.int64)


def advance_stepper(stepper, t_next: float, track: np.ndarray, slip_fraction: float,
                    columns: np.ndarray) -> None:
    """``stepper.advance(t_next)`` (solver.Stepper: the same steps, the same state, the same
    SolverError) with every accepted step folded into ``track``; on failure ``track`` holds
    the steps up to ``stepper.t`` (the caller restores both)."""
    st = stepper.state
    if not math.isfinite(t_next) or t_next < st.t:
        raise ValueError(f"advance: t_next = {t_next!r} must be finite and >= t = {st.t!r}")
    if stepper._held[2]:  # imposed speed: the output speed comes from outside
        st.y[stepper.layout.omega_out] = stepper.inputs[U_OMEGA_OUT_EXT]
    P, rtol, atol, h_min, h_max, max_steps = stepper._kernel_arguments
    status, t, h = advance_tracked(st.t, t_next, st.y, st.h, stepper.inputs, P, rtol, atol,
                                   h_min, h_max, max_steps, st.counters, track,
                                   float(slip_fraction), columns)
    st.t = t
    st.h = h
    if status != STATUS_DONE:
        raise SolverError(STATUS_MESSAGES[status], t)

