"""What Tables 2 and 3 ask of the slipping torque: a rigid-shaft reading of engagement times.

The output shaft (inertia I_f, resistance T_r, MODEL.md 7) accelerates from rest to the input
speed w1 while the clutch slips. With a mean net torque D = T - T_r over the slip (T the
clutch's slipping torque), the engagement time is

    t_e = t_0 + I_f w1 / D                                                            (1)

where t_0 (fill, pressure rise, the shaft's start) does not depend on w1. Table 2 varies w1 at
one pressure, so a straight line through its three points gives t_0 and D at 1.6 MPa; Table 3
varies the pressure at one speed, so with the same t_0 each of its points gives D(p) from (1).
The slipping torque T(p) = T_r + D(p) then shows how strongly the clutch's torque may depend
on the pressure for both tables to hold: a power law T ~ p^beta fitted to it, and with a clamp
force proportional to the pressure, a friction coefficient f ~ p^(beta - 1).

The same reading applied to a model's own engagement times compares like with like: it uses
no trace, only the times a run prints (docs/VALIDATION.md, section 4). The reading is exact
for a constant net torque and a pressure-independent t_0; a model's t_0 falls slightly with
the pressure (a faster fill), which the reading folds into D.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from wetclutch_core.units import rpm_to_rad_s


@dataclass(frozen=True)
class TorqueReading:
    """Eq. (1) of the module read from one set of engagement times (SI units)."""

    dead_time: float                 # t_0 [s], from the speed sweep's line
    pressures: tuple[float, ...]     # control pressure [Pa] of each D, ascending
    net_torque: tuple[float, ...]    # D(p) = T - T_r [N m]
    slipping_torque: tuple[float, ...]  # T(p) = T_r + D [N m]
    exponent: float                  # beta of T ~ p^beta (least squares in log-log)

    @property
    def torque_ratio(self) -> float:
        """T at the highest pressure over T at the lowest."""
        return self.slipping_torque[-1] / self.slipping_torque[0]

    @property
    def friction_exponent(self) -> float:
        """The friction coefficient's pressure exponent for a clamp force ~ p: beta - 1."""
        return self.exponent - 1.0


def read_engagement_times(speeds_rpm: Sequence[float], times_speed: Sequence[float],
                          speed_pressure: float, pressures: Sequence[float],
                          times_pressure: Sequence[float], pressure_speed_rpm: float,
                          inertia: float, load_torque: float) -> TorqueReading:
    """Eq. (1) of the module: t_0 and D at ``speed_pressure`` from the line t_e(w1) through the
    speed sweep (least squares, at least two speeds), then D(p) = I_f w1 / (t_e(p) - t_0) at
    each point of the pressure sweep (run at ``pressure_speed_rpm``). Pressures in Pa.

    Raises ValueError when the speed sweep does not give a positive slope (no finite D), or a
    pressure point's engagement time is not after t_0: the reading does not apply."""
    w = rpm_to_rad_s(np.asarray(speeds_rpm, float))
    te = np.asarray(times_speed, float)
    if w.size < 2 or not (np.all(np.isfinite(te)) and np.all(np.isfinite(w))):
        raise ValueError("the speed sweep needs two or more finite engagement times")
    slope, t0 = np.polyfit(w, te, 1)
    if not slope > 0:
        raise ValueError(f"the speed sweep's engagement time does not rise with the speed "
                         f"(slope {slope:.3g} s s/rad): no net torque to read")
    points = {float(speed_pressure): float(inertia / slope)}
    w_p = float(rpm_to_rad_s(pressure_speed_rpm))
    for p, t in zip(pressures, times_pressure, strict=True):
        if not (math.isfinite(t) and t > t0):
            raise ValueError(f"engagement time {t!r} s at {p:g} Pa is not after t_0 = {t0:.4g} s")
        points[float(p)] = float(inertia * w_p / (t - t0))
    ps = tuple(sorted(points))
    d = tuple(points[p] for p in ps)
    torque = tuple(load_torque + x for x in d)
    beta = float(np.polyfit(np.log(ps), np.log(torque), 1)[0])
    return TorqueReading(float(t0), ps, d, torque, beta)


def _reading_of(rows, attribute, inertia: float, load_torque: float) -> TorqueReading:
    """The reading of ``attribute(row)`` (an engagement time) over a report's rows (objects
    with ``sweep`` and ``point``, as in studies.validation_report)."""
    speed = sorted((r for r in rows if r.sweep == "rotation_speed"),
                   key=lambda r: r.point.rotation_speed_rpm)
    press = sorted((r for r in rows if r.sweep == "oil_pressure"),
                   key=lambda r: r.point.oil_pressure_MPa)
    if not speed or not press:
        raise ValueError("the reading needs the rotation-speed and the oil-pressure sweep")
    return read_engagement_times(
        [r.point.rotation_speed_rpm for r in speed], [attribute(r) for r in speed],
        1e6 * speed[0].point.oil_pressure_MPa,
        [1e6 * r.point.oil_pressure_MPa for r in press], [attribute(r) for r in press],
        press[0].point.rotation_speed_rpm, inertia, load_torque)


def torque_balance_lines(rows, params) -> list[str]:
    """The paragraph and table of docs/VALIDATION.md section 4: the reading of the paper's
    engagement times and of the model's own, side by side (empty where a sweep is missing or
    the reading does not apply to the model's times, which is then said)."""
    try:
        paper = _reading_of(rows, lambda r: r.point.engagement_time_s, params.I_f, params.T_r)
    except ValueError:
        return []
    try:
        model = _reading_of(rows, lambda r: r.engagement_time_s, params.I_f, params.T_r)
    except ValueError as exc:
        model, why = None, str(exc)
    lines = [
        "**What Tables 2 and 3 ask of the slipping torque** (`wetclutch_core/studies/"
        "torque_balance.py`). Read with the shaft's balance t_e = t_0 + I_f w1 / D (I_f = "
        f"{params.I_f:g} kg m^2, T_r = {params.T_r:g} N m; t_0 and D at 1.6 MPa from the line "
        "through Table 2's three speeds, then D(p) from each Table 3 time with the same t_0), "
        "the paper's engagement times ask for a net torque D and a slipping torque T = T_r + D "
        "of:",
        "",
        "| pressure [MPa] | paper: D [N m] | paper: T [N m] | model: D [N m] | model: T [N m] |",
        "|---|---|---|---|---|",
    ]
    for k, p in enumerate(paper.pressures):
        m = (f"{model.net_torque[k]:.0f} | {model.slipping_torque[k]:.0f}"
             if model and len(model.pressures) == len(paper.pressures) else "- | -")
        lines.append(f"| {p / 1e6:g} | {paper.net_torque[k]:.0f} | "
                     f"{paper.slipping_torque[k]:.0f} | {m} |")
    lines += ["", (
        f"t_0 = {paper.dead_time:.3f} s (paper)"
        + (f", {model.dead_time:.3f} s (model)" if model else "")
        + f". The paper's slipping torque changes by {100 * (paper.torque_ratio - 1):+.1f} % "
        f"from {paper.pressures[0] / 1e6:g} to {paper.pressures[-1] / 1e6:g} MPa: T ~ "
        f"p^{paper.exponent:.2f}, a friction coefficient ~ p^{paper.friction_exponent:.2f} at a "
        "clamp force proportional to the pressure, while the net torque stays a fraction of "
        f"T_r ({paper.net_torque[0] / params.T_r:.2f} .. "
        f"{paper.net_torque[-1] / params.T_r:.2f}). "
        + (f"The model's own times read T ~ p^{model.exponent:.2f} "
           f"({100 * (model.torque_ratio - 1):+.1f} %). " if model
           else f"The model's times cannot be read this way ({why}). ")
        + "Paper Eq. 16's coefficient, (28.3 p_e)^-0.4, gives T ~ p^0.6. The long, "
        "speed-proportional engagements of Table 2 need a small net torque, and Table 3's "
        "short engagement at 1.3 MPa needs that net torque to stay almost as large at lower "
        "pressure: a torque nearly independent of the pressure. This is a finding about the "
        "published numbers, read without the model.")]
    return lines + [""]


def implied_friction_line(rows, params, clamp_force: float, records: list) -> str:
    """The diagnostic line of docs/VALIDATION.md section 8: the friction coefficient at which
    this pack (n pairs, mean radius r_m, the run's engaged ``clamp_force``) slides at the
    paper's slipping torque at 1.6 MPa (the reading of section 4), f = T / (n F r_m), beside
    the sliding coefficients the fits of section 9 (``records``) found."""
    try:
        paper = _reading_of(rows, lambda r: r.point.engagement_time_s, params.I_f, params.T_r)
    except ValueError:
        return "- the paper's slipping torque: not read (a sweep is missing)"
    torque = dict(zip(paper.pressures, paper.slipping_torque, strict=True)).get(1.6e6)
    if torque is None or not clamp_force > 0:
        return "- the paper's slipping torque at 1.6 MPa: not read"
    f = torque / (params.n_pairs * clamp_force * params.mean_radius)
    fitted = sorted(fr["value"] for rec in records for fr in rec.get("free", [])
                    if fr["name"] == "friction_dynamic")
    fits = (f"; the {len(fitted)} fits of section 9 that free it slide at f_d = "
            f"{fitted[0]:.3f} .. {fitted[-1]:.3f}" if fitted else "")
    return (f"- the friction coefficient the paper's times ask of this pack: its slipping "
            f"torque at 1.6 MPa, {torque:.0f} N m (section 4), over n F r_m = "
            f"{params.n_pairs:g} x {clamp_force / 1e3:.2f} kN x {1e3 * params.mean_radius:.2f} "
            f"mm is f = {f:.3f}, below the 0.08 .. 0.15 at which paper-based linings slide "
            f"(MODEL.md 10){fits}. With the clamp force of A_p = {params.A_p:.4g} m^2 (MODEL.md "
            "2 [assumed]), Table 2's engagement times fix the sliding coefficient, not the "
            f"lining: a lining's 0.08 .. 0.15 would need a clamp force of "
            f"{clamp_force * f / 0.15 / 1e3:.1f} .. {clamp_force * f / 0.08 / 1e3:.1f} kN.")
