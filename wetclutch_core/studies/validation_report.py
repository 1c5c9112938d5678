"""The validation report (docs/VALIDATION.md), generated from a ``wetclutch reproduce`` run.

Paper vs model for Tables 2 and 3 with errors, every trend of MODEL.md section 10 marked
reproduced or not, the oil-temperature predictions, the calibrated values against their assumed
defaults, which U_gd variant the paper's numbers fit, the acceptance targets of issue 3 met or
not, and what limits the numbers that are not reached.
"""

from __future__ import annotations

import datetime as _dt
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from wetclutch_core.metrics import response_order
from wetclutch_core.studies.paper_targets import (
    ABSTRACT_U_GD_CHANGE,
    CALIBRATION_TOLERANCE,
    DISENGAGEMENT_SPREAD_TOLERANCE,
    SWEEP_VARIABLE,
    VALIDATION_TOLERANCE,
)


@dataclass(frozen=True)
class Trend:
    """One trend the paper states, with the model's value and whether it is reproduced."""

    sweep: str
    statement: str
    paper: str
    model: str
    reproduced: bool


def _sweep_rows(rows, sweep: str):
    attr, _ = SWEEP_VARIABLE[sweep]
    mine = [r for r in rows if r.sweep == sweep]
    return sorted(mine, key=lambda r: getattr(r.point, attr))


def end_to_end_change(rows, sweep: str, metric: str) -> float:
    """Relative change of ``metric`` from the first to the last point of a sweep."""
    mine = _sweep_rows(rows, sweep)
    if len(mine) < 2:
        return math.nan
    a, b = getattr(mine[0], metric), getattr(mine[-1], metric)
    return (b - a) / a if math.isfinite(a) and math.isfinite(b) and a != 0 else math.nan


def spread(rows, sweep: str, metric: str) -> float:
    """(max - min) / mean of ``metric`` across a sweep (NaN if any value is missing)."""
    vals = np.array([getattr(r, metric) for r in _sweep_rows(rows, sweep)], float)
    if vals.size < 2 or not np.all(np.isfinite(vals)):
        return math.nan
    return float((vals.max() - vals.min()) / vals.mean())


def monotonic(rows, sweep: str, metric: str, sign: int) -> bool:
    """True when ``metric`` strictly rises (sign=+1) or falls (-1) along the sweep."""
    vals = np.array([getattr(r, metric) for r in _sweep_rows(rows, sweep)], float)
    if vals.size < 2 or not np.all(np.isfinite(vals)):
        return False
    return bool(np.all(sign * np.diff(vals) > 0))


def paper_change(rows, sweep: str, metric: str) -> float:
    mine = _sweep_rows(rows, sweep)
    a, b = getattr(mine[0].point, metric), getattr(mine[-1].point, metric)
    return (b - a) / a if a is not None and b is not None else math.nan


def evaluate_trends(rows) -> list[Trend]:
    """The trends of MODEL.md 10 (speed and pressure sweeps) and the abstract's temperature one.

    "Up"/"down" means strictly monotonic over the sweep; "nearly unchanged" means a spread
    (max - min) / mean within +-3 % (issue 3).
    """
    trends: list[Trend] = []
    sweeps = {r.sweep for r in rows}
    tol = DISENGAGEMENT_SPREAD_TOLERANCE

    def pct(x: float) -> str:
        return f"{100 * x:+.1f} %" if math.isfinite(x) else "n/a"

    if "rotation_speed" in sweeps:
        s = "rotation_speed"
        trends.append(Trend(s, "higher speed -> longer engagement",
                            pct(paper_change(rows, s, "engagement_time_s")),
                            pct(end_to_end_change(rows, s, "engagement_time_s")),
                            monotonic(rows, s, "engagement_time_s", +1)))
        sp = spread(rows, s, "disengagement_time_s")
        trends.append(Trend(s, "disengagement time nearly unchanged (within +-3 % of the mean)",
                            "spread 0.08 %", f"spread {100 * sp:.2f} %",
                            math.isfinite(sp) and sp <= 2 * tol))
        trends.append(Trend(s, "U_gd,sep slightly lower at higher speed",
                            pct(paper_change(rows, s, "gap_deviation_coefficient")),
                            pct(end_to_end_change(rows, s, "gap_deviation_coefficient")),
                            end_to_end_change(rows, s, "gap_deviation_coefficient") < 0))
    if "oil_pressure" in sweeps:
        s = "oil_pressure"
        trends.append(Trend(s, "higher pressure -> shorter engagement",
                            pct(paper_change(rows, s, "engagement_time_s")),
                            pct(end_to_end_change(rows, s, "engagement_time_s")),
                            monotonic(rows, s, "engagement_time_s", -1)))
        sp = spread(rows, s, "disengagement_time_s")
        trends.append(Trend(s, "disengagement time nearly unchanged (within +-3 % of the mean)",
                            "spread 0.91 %", f"spread {100 * sp:.2f} %",
                            math.isfinite(sp) and sp <= 2 * tol))
        trends.append(Trend(s, "U_gd,sep higher at higher pressure",
                            pct(paper_change(rows, s, "gap_deviation_coefficient")),
                            pct(end_to_end_change(rows, s, "gap_deviation_coefficient")),
                            end_to_end_change(rows, s, "gap_deviation_coefficient") > 0))
    if "oil_temperature" in sweeps:
        s = "oil_temperature"
        ch = end_to_end_change(rows, s, "gap_deviation_coefficient")
        trends.append(Trend(s, "U_gd,sep lower at higher oil temperature (abstract: -4.44 % "
                               "from 25 to 85 degC; not in MODEL.md 10, an independent check)",
                            pct(ABSTRACT_U_GD_CHANGE[s]), pct(ch), ch < 0))
    return trends


def acceptance_rows(rows) -> list[tuple[str, str, str, bool]]:
    """(criterion, target, model, met) for every point of Tables 2 and 3 (issue 3)."""
    out = []
    tol_e, tol_d, tol_u = CALIBRATION_TOLERANCE
    vtol_e, vtol_d, _ = VALIDATION_TOLERANCE
    for r in rows:
        p = r.point
        if p.table not in (2, 3):
            continue
        te_tol, td_tol = (tol_e, tol_d) if p.table == 2 else (vtol_e, vtol_d)
        where = (f"Table {p.table}, {p.rotation_speed_rpm:g} rpm, {p.oil_pressure_MPa:g} MPa")
        e = r.relative_error("engagement_time_s")
        out.append((f"{where}: engagement time", f"within {100 * te_tol:.0f} %",
                    _pct(e), math.isfinite(e) and abs(e) <= te_tol))
        d = r.relative_error("disengagement_time_s")
        out.append((f"{where}: disengagement time", f"within {100 * td_tol:.0f} %",
                    _pct(d), math.isfinite(d) and abs(d) <= td_tol))
        if p.table == 2:
            u = r.gap_deviation_coefficient - p.gap_deviation_coefficient
            out.append((f"{where}: U_gd (printed Eq. 18)", f"within {tol_u:g} absolute",
                        f"{u:+.3f}", math.isfinite(u) and abs(u) <= tol_u))
    return out


def u_gd_variant_errors(rows) -> dict[str, float]:
    """Mean absolute error of each U_gd variant against the published U_gd (Tables 2, 3)."""
    pub = [r for r in rows if r.point.gap_deviation_coefficient is not None]
    out = {}
    for name, attr in (("printed (gaps 0..n over n)", "gap_deviation_coefficient"),
                       ("pairs (gaps 1..n over n)", "gap_deviation_coefficient_pairs")):
        errs = [abs(getattr(r, attr) - r.point.gap_deviation_coefficient) for r in pub]
        out[name] = float(np.mean(errs)) if errs else math.nan
    return out


def _pct(x: float) -> str:
    return f"{100 * x:+.1f} %" if math.isfinite(x) else "n/a"


def _num(x, digits: int = 4) -> str:
    if x is None:
        return "-"
    return f"{x:.{digits}f}" if math.isfinite(x) else "n/a"


def _mark(ok: bool) -> str:
    return "met" if ok else "**not met**"


def engaged_diagnostics(params, result) -> dict[str, float]:
    """Clamp force, torque capacity and the paper's implied accelerating torque (2488 rpm)."""
    from wetclutch_core.studies.calibration import holding_capacity_ratio

    t = result.times
    k = min(int(np.searchsorted(t, 1.9)), t.size - 1)
    clamp = float(result["clamp_force"][k])
    return {
        "clamp_force_N": clamp,
        "holding_ratio_1p6": holding_capacity_ratio(params, result, float(
            result["p_control"][k])),
        "holding_ratio_1p3": holding_capacity_ratio(params, result, 1.3e6),
        "peak_torque_Nm": float(np.max(result["torque"])),
        "h0_final_mm": float(result.gaps()[-1, 0] * 1e3),
    }


def build_report(rows, results, params, parameter_label: str, figures: dict[str, Path],
                 report_dir: Path) -> str:
    """The markdown text of docs/VALIDATION.md for this run."""
    from wetclutch_core.parameters import (
        default_parameter_set_name,
        load_parameters,
        parameter_set_meta,
    )
    from wetclutch_core.physics.viscosity import roelands_viscosity
    from wetclutch_core.units import celsius_to_kelvin

    today = _dt.date.today().isoformat()
    lines: list[str] = []
    add = lines.append
    add("# Validation: the model against the paper")
    add("")
    add(f"Generated by `wetclutch reproduce --report` on {today} with the parameter set "
        f"`{parameter_label}` (the default set is `{default_parameter_set_name()}`). "
        "Paper: Li et al., Appl. Sci. 2024, 14, 7751 (Tables 2 and 3); scenario and metric "
        "definitions: MODEL.md 8. Do not edit by hand: rerun "
        "`wetclutch reproduce --out docs/figures --report docs/VALIDATION.md`.")
    add("")

    # --- acceptance -------------------------------------------------------------------
    acc = acceptance_rows(rows)
    trends = evaluate_trends(rows)
    add("## 1. Acceptance targets of issue 3")
    add("")
    n_met = sum(1 for a in acc if a[3])
    add(f"{n_met} of {len(acc)} point targets met; "
        f"{sum(t.reproduced for t in trends)} of {len(trends)} trends reproduced.")
    add("")
    add("| criterion | target | model error | |")
    add("|---|---|---|---|")
    for crit, target, model, ok in acc:
        add(f"| {crit} | {target} | {model} | {_mark(ok)} |")
    add("")

    # --- calibrated values ---------------------------------------------------------------
    add("## 2. Calibrated parameters against their assumed defaults")
    add("")
    try:
        meta = parameter_set_meta(parameter_label.split()[0])
    except Exception:  # noqa: BLE001 - a file path or a set without meta: report without it
        meta = {}
    base = load_parameters("paper_table1")
    free = meta.get("free_parameters", [])
    if free:
        add(f"Fitted by `wetclutch calibrate` on {meta.get('date', '?')} to Table 2 only "
            f"(U_gd variant {meta.get('u_gd_variant', '?')}, weight "
            f"{meta.get('u_gd_weight', '?')}; holding margin at 1.3 MPa "
            f"{meta.get('holding_margin', '?')} x T_r). Final cost 0.5 sum r^2 = "
            f"{meta.get('cost', math.nan):.4g} (residuals in units of the acceptance "
            "tolerances).")
        add("")
        add("| parameter | calibrated | assumed default (paper_table1) | bounds | unit |")
        add("|---|---|---|---|---|")
        from wetclutch_core.parameters import fields_info

        units = {f.name: f.metadata["unit"] for f in fields_info()}
        for name, lo, hi in zip(free, meta.get("bounds_lower", []), meta.get("bounds_upper", []),
                                strict=False):
            add(f"| `{name}` | {getattr(params, name):.5g} | {getattr(base, name):.5g} | "
                f"[{lo:g}, {hi:g}] | {units.get(name, '')} |")
        add("")
        add("Every other parameter keeps its paper_table1 value; no sub-model of MODEL.md 8 was "
            "revised (the friction law is the paper-fit reading of `physics/friction.py`, "
            "scaled by `friction_scale`).")
    else:
        add("The run used a set without calibration metadata (no free parameters recorded).")
    add("")

    # --- tables ----------------------------------------------------------------------------
    for table, title, sweep in ((2, "Table 2 (calibration set): rotation speed, 1.6 MPa",
                                 "rotation_speed"),
                                (3, "Table 3 (validation set, not tuned to): oil pressure, "
                                    "2488 rpm", "oil_pressure")):
        mine = _sweep_rows(rows, sweep)
        if not mine:
            continue
        add(f"## {table + 1}. {title}")
        add("")
        add("| condition | t_e paper [s] | t_e model [s] | error | t_d paper [s] | t_d model [s] "
            "| error | U_gd paper | U_gd printed | U_gd pairs | settled |")
        add("|---|---|---|---|---|---|---|---|---|---|---|")
        for r in mine:
            p = r.point
            cond = (f"{p.rotation_speed_rpm:g} rpm" if sweep == "rotation_speed"
                    else f"{p.oil_pressure_MPa:g} MPa")
            add(f"| {cond} | {_num(p.engagement_time_s)} | {_num(r.engagement_time_s)} | "
                f"{_pct(r.relative_error('engagement_time_s'))} | "
                f"{_num(p.disengagement_time_s)} | {_num(r.disengagement_time_s)} | "
                f"{_pct(r.relative_error('disengagement_time_s'))} | "
                f"{_num(p.gap_deviation_coefficient)} | {_num(r.gap_deviation_coefficient)} | "
                f"{_num(r.gap_deviation_coefficient_pairs)} | {'yes' if r.settled else 'no'} |")
        add("")

    # --- temperature sweep -------------------------------------------------------------
    mine = _sweep_rows(rows, "oil_temperature")
    if mine:
        add("## 5. Oil-temperature sweep (prediction: 2488 rpm, 1.6 MPa)")
        add("")
        add("No published table; the model predicts it from the viscosity law (MODEL.md 6) with "
            "the parameters calibrated on Table 2. The paper's abstract states one number of "
            "this sweep: U_gd,sep falls by 4.44 % from 25 to 85 degC.")
        add("")
        add("| oil temperature [degC] | viscosity [mPa s] | t_e [s] | t_d [s] | U_gd printed | "
            "U_gd pairs | settled |")
        add("|---|---|---|---|---|---|---|")
        for r in mine:
            T = celsius_to_kelvin(r.point.oil_temperature_C)
            eta = roelands_viscosity(T, 0.0, params.eta_0, params.T_0)
            add(f"| {r.point.oil_temperature_C:g} | {1e3 * eta:.2f} | "
                f"{_num(r.engagement_time_s)} | {_num(r.disengagement_time_s)} | "
                f"{_num(r.gap_deviation_coefficient)} | "
                f"{_num(r.gap_deviation_coefficient_pairs)} | {'yes' if r.settled else 'no'} |")
        add("")

    # --- trends --------------------------------------------------------------------------
    add("## 6. Trends the paper states (MODEL.md 10)")
    add("")
    add("| sweep | trend | paper | model | |")
    add("|---|---|---|---|---|")
    for t in trends:
        add(f"| {t.sweep} | {t.statement} | {t.paper} | {t.model} | "
            f"{'reproduced' if t.reproduced else '**not reproduced**'} |")
    add("")
    add("(\"nearly unchanged\" is judged as a spread (max - min)/mean of at most 6 %, i.e. "
        "within +-3 % of the mean; \"longer\"/\"shorter\" as strictly monotonic.)")
    add("")

    # --- U_gd variant ------------------------------------------------------------------------
    add("## 7. Which U_gd variant the paper's numbers fit")
    add("")
    errs = u_gd_variant_errors(rows)
    for name, e in errs.items():
        add(f"- {name}: mean absolute error against the published U_gd,sep = {e:.3f}")
    add("")
    add("Neither variant reaches the published values; the pairs-only sum is the closer one and "
        "is also the one compatible with the paper's statement that U_gd \"ranges from 0 to "
        "1\": with the first steel plate held on the piston (behaviour 4), gap 0 alone adds "
        "|h_0 - h_o|/h_o / n ~ 1/8 = 0.12 to the printed form. Section 9 explains why the "
        "model's separated gap pattern is more uneven than the paper's in either form.")
    add("")

    # --- diagnostics and limits ----------------------------------------------------------
    key = next((r.point.key for r in rows if r.point.table == 2
                and r.point.rotation_speed_rpm == 2488.0 and r.point.key in results), None)
    add("## 8. Engaged state at 2488 rpm, 1.6 MPa (diagnostics of this run)")
    add("")
    if key is not None:
        d = engaged_diagnostics(params, results[key])
        pr = next(r for r in rows if r.point.key == key)
        w1 = 2488 * 2 * math.pi / 60
        add(f"- clamp force on the end plate when engaged: {d['clamp_force_N'] / 1e3:.2f} kN; "
            f"static torque capacity / T_r: {d['holding_ratio_1p6']:.3f} at 1.6 MPa, "
            f"{d['holding_ratio_1p3']:.3f} at 1.3 MPa")
        add(f"- peak transmitted torque: {d['peak_torque_Nm']:.0f} N m (T_r = "
            f"{params.T_r:g} N m)")
        add(f"- mean accelerating torque I_f w1 / (t_e - 0.2 s): model "
            f"{params.I_f * w1 / (pr.engagement_time_s - 0.2):.0f} N m, paper "
            f"{params.I_f * w1 / (pr.point.engagement_time_s - 0.2):.0f} N m")
        add(f"- gap 0 at the end of the run: {d['h0_final_mm'] * 1e3:.1f} um (the first steel "
            "plate follows the piston, behaviour 4)")
        gaps = results[key].gaps()[-1] * 1e3
        add("- separated gaps h_0..h_n at the end [mm]: "
            + ", ".join(f"{g:.3f}" for g in gaps))
        order = response_order(results[key])
        add("- response order (MODEL.md 8, behaviour 4): on engagement the elements reach half "
            "their travel at " + ", ".join(f"{t:.4f}" for t in order.engagement_times)
            + f" s (elements 0..n): {order.describe(order.engagement_times)}, as the paper "
            "says; on disengagement the gaps 1..n open (3x their engaged value) at "
            + ", ".join(f"{t:.4f}" for t in order.disengagement_times)
            + f" s: {order.describe(order.disengagement_times)}. The paper reports right to "
            "left on disengagement. Here the release is driven from the piston side: the "
            "return spring pulls the piston back, the unlined gap-0 film (no permeability, "
            "MODEL.md 3) holds the first steel plate on it, so gap 1 opens first and the "
            "opening travels towards the end plate as each steel plate's wave spring pushes it "
            "back in turn.")
    add("")
    add(LIMITS_TEXT)

    # --- figures ----------------------------------------------------------------------------
    add("## 10. Figures")
    add("")
    captions = {
        "rotation_speed": "Figure 4: gap responses and U_gd, rotation-speed sweep (1.6 MPa).",
        "oil_pressure": "Figure 5: gap responses and U_gd, oil-pressure sweep (2488 rpm).",
        "oil_temperature": "Figure 6: gap responses and U_gd, oil-temperature sweep "
                           "(2488 rpm, 1.6 MPa), predicted.",
        "summary": "Figure 7: engagement time, disengagement time and U_gd,sep against each "
                   "operating condition; stars: the paper.",
    }
    for name, path in figures.items():
        rel = os.path.relpath(path, report_dir).replace(os.sep, "/")
        add(f"![{captions.get(name, name)}]({rel})")
        add("")
        add(f"*{captions.get(name, name)}*")
        add("")
    return "\n".join(lines) + "\n"


#: what limits the numbers that are not reached, and what was tried (issue 3: show why)
LIMITS_TEXT = """## 9. What limits the fit, and what was tried

**Engagement time (Table 2 not reached, Table 3 follows).** In this model the clamp force is
established within ~0.15 s of the pressure onset (the films drain to the asperity-contact gap of
~10 um in ~0.1 s, see Figure 4), so after ~0.35 s the engagement is governed by the net
accelerating torque T - T_r alone, and T is Coulomb-like: friction coefficient x clamp force, plus
a film-shear torque that vanishes as the slip does. The paper's times need a small mean
accelerating torque, I_f w1 / (t_e - 0.2 s) = 41 N m at 888 rpm and 70 N m at 2488 rpm, i.e. a
slipping torque only ~10-15 % above T_r = 460 N m, while the locked clutch must still hold T_r.
Such a small margin makes the model sit on a cliff: the clamp force at 1.3 MPa is 25-35 % lower
than at 1.6 MPa (the return spring takes k_r x 4.4 mm = 6.7 kN of the piston force), so a set
whose 1.6 MPa margin is 10-15 % cannot lock at all at 1.3 MPa (the paper's own clutch does), and
small changes of the friction level flip the 1.6 MPa runs between "locks in 0.6 s" and "never
locks". What was tried:

- friction_scale alone (paper-fit law, default piston area): t_e at 2488 rpm moves from 0.49 s
  (scale 1) to 0.67 s (scale 0.68); at 0.66 the clutch no longer locks at 2488 rpm, and at 1.3 MPa
  it stops locking below scale ~0.75.
- a larger or smaller piston area with the friction level adjusted to the same holding margin:
  the cliff moves, it does not widen (the ratio of clamp forces at 1.6 and 1.3 MPa is at least
  1.23 for any area).
- a friction law with a strong pressure exponent, f ~ (p_e)^-0.4 and ^-0.8 (the fit's printed
  (28.3 p_e)^-0.4 applied to the whole coefficient), to weaken the clamp dependence: Table 2
  times of 0.9-1.05 s become reachable, but only on the same cliff (1.3 MPa never locks), and the
  speed dependence stays far weaker than the paper's +49 % (the film-shear torque, ~1.9 N m s x
  slip when the films are at contact thickness, grows with the input speed and shortens the
  high-speed engagement).
- the calibration without the holding constraint (`wetclutch calibrate --holding-margin 0`) finds
  exactly such a cliff set (friction_scale 1.42, A_p 0.0106 m^2, k_s 6.7e5 N/m: t_e = 0.77 /
  0.74 / 0.74 s at 888 / 1688 / 2488 rpm, i.e. no speed trend, and a static capacity of only
  0.65 T_r at 1.3 MPa); it was rejected because it cannot engage at 1.3 MPa and because the
  default set of every command must lock robustly (behaviour 2).

The paper's numbers are consistent instead with a net torque that *ramps* up over ~1 s after
the onset at a rate proportional to the clamp force (t_e - 0.23 s ~ sqrt(2 I_f w1 / R) with
R ~ 125 N m/s at 1.6 MPa fits all three speeds within 3 %, and R scales across Table 3 like
p A_p - k_r x_0): a slow build-up the model as specified does not contain (its film drainage
time constant c(h) / (dF_c/dh) at the contact gap is ~10 ms). A slow torque build-up (e.g. a
thermal or lining-compliance lag, or a film drainage two orders of magnitude slower) would be a
new sub-model, not a recalibration; it is left as a question for the model owner.

**U_gd after separation (not reached: ~0.9-1.0 vs 0.62).** With the piston on its stop the sum of
all gaps is conserved (= (n+1) h_o), and the first steel plate stays on the piston (gap 0 ~ 18 um,
behaviour 4), so the other gaps share 9 h_o. On release the pack opens from the piston side: each
steel plate is pushed back by its wave spring, and each floating friction plate is held by the
thin, heavily damped film on one side (squeeze damping ~ 1/h^3) while the other, wider film
opens. The result alternates ~0.1 mm / ~0.9 mm gaps (Figures 4-6), U_gd ~ 1.0 printed and ~0.9
for the pairs. The wave-spring stiffness moves this only between 1.03 and 0.95 over 5e5 - 4e6 N/m;
nothing in the specified model centres the friction plates between their neighbours (the paper's
0.62 would need each friction plate ~0.25 mm off centre instead of ~0.4 mm). This is why the U_gd
residual carries a reduced weight in the calibration: at full weight it pushes k_s to its bound
and makes the times worse without reaching U_gd.

**Disengagement time (~9 % short).** The pack separates when the wave springs have pushed
the steel plates back against the squeeze-film suction; k_s sets the pace. A softer spring
(k_s ~ 7e5 N/m) gives t_d = 2.75 s at 2488 rpm, close to the paper's 2.71 s, but then the plates
still creep at 4 s (the springs' force fades as they relax while the film suction at ~0.1 mm
gaps stays), so U_gd never becomes constant and behaviour 5 of MODEL.md 8 fails; the calibration
therefore requires every Table 2 run to have settled, which puts k_s at ~1e6 N/m and t_d at
~2.45 s. The spread across each sweep is small, as in the paper.
"""
