"""The paper's metrics (MODEL.md 7-8): engagement time, disengagement time, U_gd."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import numpy as np

from wetclutch_core.model import StateLayout


@dataclass(frozen=True)
class MetricDefinitions:
    """This project's definitions of the metrics (the paper gives none; MODEL.md 8).

    engagement: first time after pressure onset with |w1 - w2| <= slip_fraction * w1;
    settling: the earliest time t_s after the release from which every element moves slower
    than ``settle_speed`` until the end of the run ("the gaps have stopped moving");
    separation: U_gd,sep = U_gd at t_s (interpolated);
    energy: the energy dissipated up to the release (the engagement's heat);
    lock-up overshoot: the largest torque between the pressure onset and the release minus the
    engaged plateau (the torque at the release, when the clutch has held since it locked), and
    its duration, the width of the spike around that largest torque at ``overshoot_level`` of
    its height above the plateau;
    disengagement: the earliest time after the release from which U_gd stays within ``band``
    (relative) of U_gd,sep, up to t_s.

    Everything is read on [release, t_s], so a run continued past t_s (a longer ``--t-end``)
    gives the same metrics: the creep of separated plates after t_s (micrometres per second,
    the films draining under the springs' smoothed no-pull rule) no longer moves U_gd,sep or
    t_d.

    Every metric is read from the solver's accepted steps (linear interpolation between
    them), not from the recorded samples: ``simulate(..., output_interval=...)`` keeps a
    per-step trace for them (:class:`MetricTrace`), so the metrics do not depend on the
    output interval.

    A run that ends before t_s is not settled: its metrics are read at its end, as a lower
    bound, and ``settled`` is false.
    """

    slip_fraction: float = 0.01
    band: float = 0.01
    #: element speed below which the pack counts as at rest [m/s]: 10 um/s moves a gap by 2 %
    #: of h_o (0.5 mm) in a second; 10x above the velocities' tolerance under the splines'
    #: stick band (solver.STICK_BAND_RESOLUTION), so that the solver's noise is at rest
    settle_speed: float = 1.0e-5
    #: the lock-up overshoot's duration is its width at this share of its height
    overshoot_level: float = 0.5


#: the resolution the metrics are printed with (commands, reports): each is stable to half
#: of it under rtol / 100, a last-digit change of the inputs and any t_end past settling
#: (bench/bench_convergence.py, tests/test_prediction.py).  t_d is the entry of a slowly
#: settling U_gd into its 1 % band: an error of U_gd moves it by that error over the slope,
#: ~0.5 ms at the default tolerances, hence 10 ms.
PRINTED_RESOLUTION = {"engagement_time_s": 1e-3, "disengagement_time_s": 1e-2,
                      "gap_deviation_coefficient": 1e-3,
                      "gap_deviation_coefficient_pairs": 1e-3,
                      "lockup_overshoot_duration_s": 1e-3}
#: relative resolution of the torque and energy figures (1 %)
RELATIVE_RESOLUTION = {"peak_torque_Nm": 0.01, "lockup_overshoot_Nm": 0.01,
                       "energy_dissipated_J": 0.01}


def printed_digits(name: str) -> int:
    """Decimals a metric is printed with (:data:`PRINTED_RESOLUTION`)."""
    return round(-math.log10(PRINTED_RESOLUTION[name]))


@dataclass(frozen=True)
class Metrics:
    engagement_time_s: float
    disengagement_time_s: float
    gap_deviation_coefficient: float  # U_gd after separation, paper Eq. 18 as printed
    gap_deviation_coefficient_pairs: float  # U_gd over the n friction pairs only
    peak_torque_Nm: float
    energy_dissipated_J: float
    settled: bool  # every element had stopped moving before the end of the run
    settling_time_s: float = math.nan  # t_s of MetricDefinitions (nan: not settled)
    #: lock-up: largest torque above the engaged plateau and its width (MetricDefinitions)
    lockup_overshoot_Nm: float = math.nan
    lockup_overshoot_duration_s: float = math.nan

    def as_dict(self) -> dict:
        return asdict(self)


def first_crossing_below(t: np.ndarray, value: np.ndarray, level: float,
                         t_from: float) -> float:
    """First time >= t_from at which ``value`` falls to ``level`` (linear interpolation)."""
    idx = np.nonzero((t >= t_from) & (value <= level))[0]
    if idx.size == 0:
        return math.nan
    k = idx[0]
    if k == 0 or t[k - 1] < t_from:
        return float(t[k])
    v0, v1 = value[k - 1], value[k]
    frac = (v0 - level) / (v0 - v1) if v0 != v1 else 1.0
    return float(t[k - 1] + frac * (t[k] - t[k - 1]))


def settle_time(t: np.ndarray, value: np.ndarray, target: float, band: float,
                t_from: float) -> float:
    """Earliest time >= t_from after which |value - target| <= band * |target| for good."""
    tol = band * abs(target)
    if t.size == 0 or t[-1] <= t_from:
        return math.nan  # the run ends before the window opens
    outside = np.nonzero((t >= t_from) & (np.abs(value - target) > tol))[0]
    if outside.size == 0:
        return float(t_from)
    k = outside[-1]
    if k + 1 >= t.size:
        return math.nan
    # interpolate the last exit from the band between samples k and k+1
    d0 = abs(value[k] - target) - tol
    d1 = abs(value[k + 1] - target) - tol
    frac = d0 / (d0 - d1) if d0 != d1 else 1.0
    return float(t[k] + frac * (t[k + 1] - t[k]))


@dataclass(frozen=True)
class MetricTrace:
    """What the metrics read, at every accepted step of the solver (SI): time, slip, torque,
    U_gd (printed and pairs), the fastest element's speed and the dissipated energy."""

    times: np.ndarray
    slip: np.ndarray
    torque: np.ndarray
    u_gd: np.ndarray
    u_gd_pairs: np.ndarray
    speed: np.ndarray
    energy_dissipated: np.ndarray

    #: the output columns it is made of (``model.output_names``), in field order after times
    COLUMNS = ("slip", "torque", "U_gd", "U_gd_pairs", None, "energy_dissipated")

    @classmethod
    def from_rows(cls, times: np.ndarray, outputs: np.ndarray, names: list[str],
                  states: np.ndarray, n_pairs: int) -> MetricTrace:
        """The trace of recorded steps (``outputs`` by ``names``, ``states`` their states)."""
        col = {name: names.index(name) for name in cls.COLUMNS if name}
        v = states[:, StateLayout(n_pairs).v]
        return cls(np.asarray(times), outputs[:, col["slip"]], outputs[:, col["torque"]],
                   outputs[:, col["U_gd"]], outputs[:, col["U_gd_pairs"]],
                   np.max(np.abs(v), axis=1) if v.size else np.full(len(times), math.nan),
                   outputs[:, col["energy_dissipated"]])

    @classmethod
    def concatenate(cls, parts: list[MetricTrace]) -> MetricTrace:
        return cls(*(np.concatenate([getattr(p, f.name) for p in parts])
                     for f in fields(cls)))


def metric_trace(result) -> MetricTrace:
    """The per-step trace of a :class:`~wetclutch_core.solver.SimulationResult`: the one it
    kept (a run with an output interval), else its recorded steps."""
    trace = getattr(result, "trace", None)
    if trace is not None:
        return trace
    states = result.states if result.states is not None else np.empty((len(result.times), 0))
    if states.shape[1] == 0:  # a record without states (a co-simulation's outputs)
        out = result.outputs
        names = result.output_names
        speed = np.full(len(result.times), math.nan)
        return MetricTrace(np.asarray(result.times), out[:, names.index("slip")],
                           out[:, names.index("torque")], out[:, names.index("U_gd")],
                           out[:, names.index("U_gd_pairs")], speed,
                           out[:, names.index("energy_dissipated")])
    return MetricTrace.from_rows(result.times, result.outputs, result.output_names, states,
                                 result.params.n_pairs)


def compute_metrics(result, definitions: MetricDefinitions | None = None) -> Metrics:
    """Metrics of a :class:`~wetclutch_core.solver.SimulationResult` of a paper-like scenario,
    read from the solver's accepted steps (:func:`metric_trace`)."""
    d = definitions or MetricDefinitions()
    sc = result.scenario
    tr = metric_trace(result)
    t = tr.times
    slip = np.abs(tr.slip)
    w1 = float(sc.omega_in)
    t_e = first_crossing_below(t, slip, d.slip_fraction * w1, sc.onset_time) if w1 > 0 \
        else math.nan
    speed = tr.speed
    t_from = sc.release_time if math.isfinite(sc.release_time) else float(t[0])
    # a record without the plates' velocities (a co-simulation's outputs) cannot say when
    # they stopped: its metrics are read at its end, and it does not count as settled
    t_s = rest_time(t, speed, d.settle_speed, t_from) if np.all(np.isfinite(speed)) \
        else math.nan
    settled = math.isfinite(t_s)
    end = t_s if settled else float(t[-1])
    u = tr.u_gd
    u_sep = _value_at(t, u, end)
    window = t <= end
    # a clutch that never engaged cannot disengage: "not reached", not the release time
    t_d = settle_time(t[window], u[window], u_sep, d.band, sc.release_time) if (
        math.isfinite(sc.release_time) and math.isfinite(t_e)) else math.nan
    overshoot, width = lockup_overshoot(t, tr.torque, sc, t_e, d.overshoot_level)
    return Metrics(
        engagement_time_s=t_e,
        disengagement_time_s=t_d,
        gap_deviation_coefficient=u_sep,
        gap_deviation_coefficient_pairs=_value_at(t, tr.u_gd_pairs, end),
        peak_torque_Nm=float(np.max(np.abs(tr.torque))),
        energy_dissipated_J=engagement_energy(t, tr.energy_dissipated, sc),
        settled=settled,
        settling_time_s=t_s,
        lockup_overshoot_Nm=overshoot,
        lockup_overshoot_duration_s=width,
    )


def engagement_energy(t: np.ndarray, energy: np.ndarray, scenario) -> float:
    """The energy dissipated in the pack up to the release (the engagement's heat: the
    slipping phase, then nothing while locked), or up to the end of a run that ends before;
    the open clutch's drag after the release would make it grow with ``t_end``."""
    t_rel = scenario.release_time
    if math.isfinite(t_rel) and t[-1] >= t_rel:
        return _value_at(t, energy, t_rel)
    return float(energy[-1])


def lockup_overshoot(t: np.ndarray, torque: np.ndarray, scenario, t_e: float,
                     level: float = 0.5) -> tuple[float, float]:
    """(overshoot, duration) of the torque at lock-up (:class:`MetricDefinitions`): the largest
    torque between the onset and the release above the plateau T(release), and the time it
    spends above plateau + level * overshoot; nan for a clutch that did not lock before the
    release."""
    t_on, t_rel = scenario.onset_time, scenario.release_time
    if not (math.isfinite(t_e) and math.isfinite(t_rel)) or t_e >= t_rel or t[-1] < t_rel:
        return math.nan, math.nan
    plateau = _value_at(t, torque, t_rel)
    inside = (t >= t_on) & (t <= t_rel)
    overshoot = max(float(np.max(torque[inside])) - plateau, 0.0)
    if overshoot == 0.0:
        return 0.0, 0.0
    threshold = plateau + level * overshoot
    ti, Ti = t[inside], torque[inside] - threshold
    # the contiguous stretch around the peak above the threshold, interpolated at its ends
    k = int(np.argmax(Ti))
    lo = k
    while lo > 0 and Ti[lo - 1] >= 0.0:
        lo -= 1
    hi = k
    while hi < len(Ti) - 1 and Ti[hi + 1] >= 0.0:
        hi += 1
    start = ti[lo] if lo == 0 else ti[lo - 1] + (ti[lo] - ti[lo - 1]) * (
        -Ti[lo - 1] / (Ti[lo] - Ti[lo - 1]))
    end = ti[hi] if hi == len(Ti) - 1 else ti[hi] + (ti[hi + 1] - ti[hi]) * (
        Ti[hi] / (Ti[hi] - Ti[hi + 1]))
    width = end - start
    return overshoot, float(width)


def rest_time(t: np.ndarray, speed: np.ndarray, limit: float, t_from: float) -> float:
    """Earliest time >= t_from from which ``speed`` stays below ``limit`` to the end of the
    record (interpolated at the last exit); nan if it is above ``limit`` at the end.

    The last sample must be at rest, and so must the record's end: a run that stops while
    an element still moves faster than ``limit`` has not settled.
    """
    if t.size == 0 or speed[-1] >= limit or t[-1] < t_from:
        return math.nan
    above = np.nonzero((t >= t_from) & (speed >= limit))[0]
    if above.size == 0:
        return float(max(t_from, t[0]))
    k = int(above[-1])
    s0, s1 = speed[k] - limit, speed[k + 1] - limit
    frac = s0 / (s0 - s1) if s0 != s1 else 1.0
    return float(t[k] + frac * (t[k + 1] - t[k]))


def _value_at(t: np.ndarray, value: np.ndarray, at: float) -> float:
    """``value`` at time ``at`` by linear interpolation between the recorded steps."""
    return float(np.interp(at, t, value))


@dataclass(frozen=True)
class ResponseOrder:
    """When each element / gap responds (MODEL.md 8, behaviour 4).

    ``engagement_times[i]``: element i first covers half of its engaged displacement after the
    pressure onset.  ``disengagement_times[g]``: gap g (1..n, index g-1) first exceeds three times
    its engaged value after the release begins.
    """

    engagement_times: list[float]
    disengagement_times: list[float]
    #: within a plate kind, engagement crossings closer than this count as simultaneous
    #: (:func:`chain_time_scale`); 0: strict order
    resolution_s: float = 0.0

    @staticmethod
    def describe(times: list[float]) -> str:
        d = np.diff(np.asarray(times))
        if np.all(d >= 0):
            return "left to right (piston side first)"
        if np.all(d <= 0):
            return "right to left (end-plate side first)"
        return "not monotone"

    def engagement_sequence(self) -> str:
        """The engagement order: :meth:`describe` of ``engagement_times``, or, where the
        elements are not in order as a whole, ``PER_KIND`` if the piston responds first and the
        steel plates (odd elements) and the friction plates (even elements >= 2) each respond
        left to right.

        The two kinds are coupled differently (MODEL.md 2): the wave springs join consecutive
        steel plates directly, the friction plates float between them on films and splines,
        so a steel plate pushed through the spring chain can reach half its travel a few ms
        before the friction plate on its left.  Within a kind, two plates that cross less than
        ``resolution_s`` apart (the chain's own time scale) are simultaneous, not out of order.
        """
        whole = self.describe(self.engagement_times)
        if whole != "not monotone":
            return whole
        t = np.asarray(self.engagement_times)
        if np.all(t[0] <= t[1:]) and np.all(self._steps_within_kind() >= -self.resolution_s):
            return PER_KIND
        return "not monotone"

    def _steps_within_kind(self) -> np.ndarray:
        """Crossing time of each plate minus that of the plate of its kind on its left
        (steel plates: odd elements, friction plates: even elements >= 2)."""
        t = np.asarray(self.engagement_times)
        return np.concatenate([np.diff(t[1::2]), np.diff(t[2::2])])

    def ties_within_kind(self) -> int:
        """How many consecutive plates of a kind cross in reverse order, by less than
        ``resolution_s`` (counted as simultaneous by :meth:`engagement_sequence`)."""
        d = self._steps_within_kind()
        return int(np.sum((d < 0) & (d >= -self.resolution_s)))


def chain_time_scale(params) -> float:
    """sqrt(m_s / k_s) [s]: the time scale of a steel plate on its wave spring (MODEL.md 2).

    The spring chain moves the steel plates as one body on shorter times than this, so the
    order of their crossings closer together than it says nothing about a sequence
    (behaviour 4).  0 without springs.
    """
    return math.sqrt(params.m_s / params.k_s) if params.k_s > 0 else 0.0


#: :meth:`ResponseOrder.engagement_sequence` when each plate kind is in order, not the whole
PER_KIND = ("left to right within each plate kind (piston first; steel plates, friction plates "
            "each in order)")


def _upward_crossing(t: np.ndarray, value: np.ndarray, level: float, after: float) -> float:
    """First time at or after ``after`` at which ``value`` reaches ``level`` from below,
    interpolated linearly between the two accepted steps around it (nan if never).

    Interpolation matters: during the pack's compression the solver's steps are ~10 ms long,
    and elements that cross within one step would otherwise all get that step's time (or a
    neighbour the next step's), which makes their order an artefact of the step grid.
    """
    idx = np.nonzero((t >= after) & (value >= level))[0]
    if not idx.size:
        return math.nan
    k = int(idx[0])
    if k == 0 or t[k - 1] < after or value[k] == value[k - 1]:
        return float(t[k])
    return float(t[k - 1] + (level - value[k - 1]) / (value[k] - value[k - 1])
                 * (t[k] - t[k - 1]))


def response_order(result) -> ResponseOrder:
    """Order in which plates respond on engagement and gaps open on disengagement (crossing
    times interpolated between accepted steps, :func:`_upward_crossing`)."""
    sc = result.scenario
    t = result.times
    n = result.params.n_pairs
    k_on = np.searchsorted(t, sc.onset_time)
    k_held = max(np.searchsorted(t, sc.release_time) - 1, k_on)
    eng = []
    for i in range(n + 1):
        x = result.states[:, i]
        level = x[k_on] + 0.5 * (x[k_held] - x[k_on])
        eng.append(_upward_crossing(t, x, level, sc.onset_time))
    gaps = result.gaps()
    dis = [_upward_crossing(t, gaps[:, g], 3.0 * gaps[k_held, g], sc.release_time)
           for g in range(1, n + 1)]
    return ResponseOrder(eng, dis, chain_time_scale(result.params))
