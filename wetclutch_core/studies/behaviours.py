"""The five qualitative behaviours of MODEL.md 8 as checks on one run (no asserts).

Same criteria as tests/test_behaviour.py, returned as ``{name: (passed, reason)}`` so that the
model-discrimination study (``wetclutch discriminate``) can reject a variant that breaks one.
"""

from __future__ import annotations

import numpy as np

from wetclutch_core.metrics import compute_metrics, response_order
from wetclutch_core.solver import SolverOptions

#: a coasting shaft's largest rise per step that still counts as monotone [rad/s]: a tenth of
#: the solver's tolerance on w2
COAST_NOISE = 0.1 * SolverOptions().atol_omega

BEHAVIOURS = ("four_phases", "engagement", "disengagement", "first_plate_and_sequence",
              "gap_deviation_profile")


def _at(result, t: float) -> int:
    return int(np.searchsorted(result.times, t))


def _four_phases(r, m) -> str:
    w1 = r.scenario.omega_in
    slip = np.abs(r["slip"])
    if not r.scenario.onset_time < m.engagement_time_s < r.scenario.release_time:
        return "does not engage before the release"
    held = (r.times > m.engagement_time_s + 0.01) & (r.times < r.scenario.release_time)
    if not np.all(slip[held] <= 0.01 * w1):
        return "slips again while engaged"
    if not r.scenario.release_time < m.disengagement_time_s < r.times[-1]:
        return "U_gd does not settle after the release"
    if not (r["omega_out"][-1] < 0.01 * w1 and r.gaps()[-1, 1:].min() > 2 * r.params.sigma
            and abs(r["torque_friction"][-1]) < 1.0):
        return "not disengaged at the end (shaft turning, a gap closed or friction torque)"
    return ""


def _engagement(r, m) -> str:
    if not np.isfinite(m.engagement_time_s):  # NaN: never locked
        return "does not engage"
    k0, ke = _at(r, r.scenario.onset_time), _at(r, m.engagement_time_s)
    mean_gap = r.gaps()[:, 1:].mean(axis=1)
    if not mean_gap[ke] < 0.1 * mean_gap[k0]:
        return "the film does not thin"
    tv = r["torque_viscous"][k0:ke + 1]
    k_peak = int(np.argmax(tv))
    if not 0 < k_peak < tv.size - 1:
        return "viscous torque does not rise then fall"
    if not abs(r["torque_viscous"][_at(r, m.engagement_time_s + 0.1)]) < 0.05 * tv[k_peak]:
        return "viscous torque does not decay to zero"
    tc = r["torque_friction"]
    if not tc[ke] > 10 * max(abs(tc[k0]), 1.0):
        return "friction torque does not rise"
    k_rel = _at(r, r.scenario.release_time) - 1
    if not np.all(r["omega_out"][ke:k_rel] > 0.98 * r.scenario.omega_in):
        return "the output does not stay at the input speed"
    return ""


def _disengagement(r, m) -> str:
    k_rel = _at(r, r.scenario.release_time)
    tc = r["torque_friction"]
    if not abs(tc[-1]) < 1e-3 * abs(tc[k_rel]):
        return "friction torque does not decay to zero"
    mean_gap = r.gaps()[:, 1:].mean(axis=1)
    if not mean_gap[-1] > 10 * mean_gap[k_rel]:
        return "the films do not reopen"
    tv = r["torque_viscous"][k_rel:]
    k_peak = int(np.argmax(tv))
    stopped = np.nonzero(r["omega_out"][k_rel:] < 0.01 * r.scenario.omega_in)[0]
    if not (tv[k_peak] > 3 * abs(tv[0]) and stopped.size and 0 < k_peak < stopped[0]):
        return "viscous torque does not rise then decay while the shaft turns"
    w2 = r["omega_out"][k_rel:]
    # monotonically within the solver's noise on w2 (a tenth of its tolerance atol_omega):
    # the held lock's residual slip wanders by ~1e-5 rad/s before the lock breaks
    if not (np.all(np.diff(w2[:stopped[0]]) < COAST_NOISE)
            and w2[-1] < 10 * r.params.shaft_speed_eps and w2.min() > -1e-3):
        return "the shaft does not coast down monotonically to rest"
    return ""


def _first_plate_and_sequence(r, m) -> str:
    gaps = r.gaps()
    after = r.times > r.scenario.release_time
    if not gaps[after, 0].max() < 0.2 * r.params.h_o:
        return "the first steel plate leaves the piston"
    if not gaps[-1, 1:].mean() > 0.5 * r.params.h_o:
        return "the pack does not open"
    order = response_order(r)
    if not order.engagement_sequence().startswith("left to right"):
        return "plates do not respond left to right on engagement"
    if order.describe(order.disengagement_times) == "not monotone":
        return "gaps do not open in a monotone sequence"
    return ""


def _gap_deviation_profile(r, m) -> str:
    u = r["U_gd"]
    held = u[_at(r, m.engagement_time_s + 0.05):_at(r, r.scenario.release_time) - 1]
    if held.size == 0 or not held.mean() > 3 * u[0]:
        return "U_gd does not rise"
    if not np.ptp(held) < 0.02 * held.mean():
        return "U_gd does not hold while engaged"
    tail = r.times > r.times[-1] - 0.3
    if not (u[-1] < held.mean() and np.ptp(u[tail]) < 0.01 * u[-1] and m.settled):
        return "U_gd does not fall to a constant (plates still moving at the end)"
    return ""


def behaviour_checks(result) -> dict[str, tuple[bool, str]]:
    """Each behaviour of MODEL.md 8 on ``result`` (the paper scenario): (passed, why not)."""
    m = compute_metrics(result)
    out = {}
    for name, check in zip(BEHAVIOURS, (_four_phases, _engagement, _disengagement,
                                        _first_plate_and_sequence, _gap_deviation_profile),
                           strict=True):
        try:
            why = check(result, m)
        except (IndexError, ValueError) as exc:  # e.g. never engaged: empty windows
            why = f"cannot be evaluated ({exc})"
        out[name] = (not why, why)
    return out
