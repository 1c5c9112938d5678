"""The validation report (docs/VALIDATION.md), generated from a ``wetclutch reproduce`` run.

Paper vs model for Tables 2 and 3 with errors, every trend of MODEL.md section 10 marked
reproduced or not, the oil-temperature predictions, the calibrated values against their assumed
defaults, which U_gd variant the paper's numbers fit, the reproduction targets (points, trends,
behaviours of MODEL.md 8, disengagement order, speed of the run) and the model-discrimination
study of MODEL.md 11 (``discrimination_report``, from the data of ``wetclutch discriminate``).
Every number in the text is computed from the run or from the study's data.
"""

from __future__ import annotations

import datetime as _dt
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from wetclutch_core.metrics import PER_KIND, response_order
from wetclutch_core.studies.paper_targets import (
    ABSTRACT_U_GD_CHANGE,
    CALIBRATION_TOLERANCE,
    DISENGAGEMENT_SPREAD_TOLERANCE,
    SWEEP_VARIABLE,
    U_GD_RESOLUTION,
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


def paper_spread(rows, sweep: str, metric: str) -> float:
    """(max - min) / mean of the paper's published ``metric`` over the sweep's points."""
    vals = np.array([getattr(r.point, metric) for r in _sweep_rows(rows, sweep)
                     if getattr(r.point, metric) is not None], float)
    return float((vals.max() - vals.min()) / vals.mean()) if vals.size >= 2 else math.nan


def paper_change(rows, sweep: str, metric: str) -> float:
    mine = _sweep_rows(rows, sweep)
    a, b = getattr(mine[0].point, metric), getattr(mine[-1].point, metric)
    return (b - a) / a if a is not None and b is not None else math.nan


def evaluate_trends(rows) -> list[Trend]:
    """The trends of MODEL.md 10 (speed and pressure sweeps) and the abstract's temperature one.

    "Up"/"down" means strictly monotonic over the sweep; "nearly unchanged" means a spread
    (max - min) / mean within +-3 % (the paper's "nearly unchanged", MODEL.md 10).
    """
    trends: list[Trend] = []
    sweeps = {r.sweep for r in rows}
    tol = DISENGAGEMENT_SPREAD_TOLERANCE

    def pct(x: float) -> str:
        return f"{100 * x:+.1f} %" if math.isfinite(x) else "n/a"

    # per sweep: (the engagement trend and its sign, the U_gd trend and its sign), MODEL.md 10
    stated = {
        "rotation_speed": ("higher speed -> longer engagement", +1,
                           "U_gd,sep slightly lower at higher speed", -1),
        "oil_pressure": ("higher pressure -> shorter engagement", -1,
                         "U_gd,sep higher at higher pressure", +1),
    }
    for s, (engagement, e_sign, u_gd, u_sign) in stated.items():
        if s not in sweeps:
            continue
        trends.append(Trend(s, engagement, pct(paper_change(rows, s, "engagement_time_s")),
                            pct(end_to_end_change(rows, s, "engagement_time_s")),
                            monotonic(rows, s, "engagement_time_s", e_sign)))
        sp = spread(rows, s, "disengagement_time_s")
        trends.append(Trend(s, "disengagement time nearly unchanged (within +-3 % of the mean)",
                            f"spread {100 * paper_spread(rows, s, 'disengagement_time_s'):.2f} %",
                            f"spread {100 * sp:.2f} %", math.isfinite(sp) and sp <= 2 * tol))
        ch = end_to_end_change(rows, s, "gap_deviation_coefficient")
        trends.append(Trend(s, u_gd, pct(paper_change(rows, s, "gap_deviation_coefficient")),
                            pct(ch), ch * u_sign > 0))
    if "oil_temperature" in sweeps:
        s = "oil_temperature"
        ch = end_to_end_change(rows, s, "gap_deviation_coefficient")
        trends.append(Trend(s, "U_gd,sep lower at higher oil temperature (abstract: "
                               f"{100 * ABSTRACT_U_GD_CHANGE[s]:.2f} % from 25 to 85 degC; not in "
                               "MODEL.md 10, an independent check)",
                            pct(ABSTRACT_U_GD_CHANGE[s]), pct(ch), ch < 0))
    return trends


#: the attribute of PointResult and the label of each U_gd variant (MODEL.md 7)
U_GD_ATTRIBUTES = {"printed": ("gap_deviation_coefficient", "printed Eq. 18, gaps 0..n"),
                   "pairs": ("gap_deviation_coefficient_pairs", "pairs 1..n")}


def acceptance_rows(rows, u_gd_variant: str = "printed") -> list[tuple[str, str, str, bool]]:
    """(criterion, target, model, met) for every point of Tables 2 and 3 (the reproduction targets);
    U_gd judged in ``u_gd_variant`` (the one the reported set was fitted to)."""
    attr, label = U_GD_ATTRIBUTES[u_gd_variant]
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
            u = getattr(r, attr) - p.gap_deviation_coefficient
            out.append((f"{where}: U_gd ({label})", f"within {tol_u:g} absolute",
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


def _metric(row, name: str) -> str:
    """A model metric to the digits it is converged to (metrics.PRINTED_RESOLUTION)."""
    from wetclutch_core.metrics import printed_digits

    return _num(getattr(row, name), printed_digits(name))


def _mark(ok: bool) -> str:
    return "met" if ok else "**not met**"


def engaged_diagnostics(params, result) -> dict[str, float]:
    """Clamp force, torque capacity and the paper's implied accelerating torque (2488 rpm)."""
    from wetclutch_core.studies.objective import holding_capacity_ratio

    t = result.times
    k = min(int(np.searchsorted(t, 1.9)), t.size - 1)
    clamp = float(result["clamp_force"][k])
    return {
        "clamp_force_N": clamp,
        "holding_ratio_1p6": holding_capacity_ratio(params, result, float(
            result["p_control"][k])),
        "holding_ratio_1p3": holding_capacity_ratio(params, result),  # LOWEST_STUDY_PRESSURE
        "peak_torque_Nm": float(np.max(result["torque"])),
        "h0_final_mm": float(result.gaps()[-1, 0] * 1e3),
    }


def reproduction_items(rows, results, u_gd_variant: str = "printed"
                  ) -> list[tuple[str, str, str, bool]]:
    """The reproduction targets beyond the point targets: U_gd trends, behaviours of
    MODEL.md 8, disengagement order (the speed target, RTF >= 100, is measured by
    bench/bench_core.py, not in this deterministic report)."""
    from wetclutch_core.studies.behaviours import behaviour_checks

    out = []
    attr = U_GD_ATTRIBUTES[u_gd_variant][0]
    u3 = [getattr(r, attr) for r in _sweep_rows(rows, "oil_pressure")]
    if len(u3) >= 2:
        rises = bool(np.all(np.isfinite(u3)) and np.all(np.diff(u3) > U_GD_RESOLUTION))
        out.append(("Table 3: U_gd rises from 1.3 to 1.7 MPa", "rising by > 0.001 a step",
                    " -> ".join(_num(u, 3) for u in u3), rises))
    ch = end_to_end_change(rows, "rotation_speed", attr)
    out.append(("Table 2: U_gd falls slightly with speed", "-10 % .. 0 %", _pct(ch),
                math.isfinite(ch) and -0.1 <= ch < 0.0))
    key = next((r.point.key for r in rows if r.point.table == 2
                and r.point.rotation_speed_rpm == 2488.0 and r.point.key in results), None)
    if key is not None:
        res = results[key]
        for name, (ok, why) in behaviour_checks(res).items():
            out.append((f"behaviour of MODEL.md 8: {name.replace('_', ' ')} (2488 rpm)",
                        "holds", "holds" if ok else why, ok))
        order = response_order(res)
        direction = order.describe(order.disengagement_times)
        out.append(("disengagement order", "right to left (the paper)", direction,
                    direction.startswith("right to left")))
    return out


def submodel_sentence(params, base) -> str:
    """Which sub-models of MODEL.md 11 the set switches on (fields away from their off value)."""
    from wetclutch_core.parameters import fields_info

    on = [f"`{f.name}` = {getattr(params, f.name):.4g}" for f in fields_info()
          if f.metadata.get("off") is not None and getattr(params, f.name) != f.metadata["off"]]
    changed = [f"`{f.name}`" for f in fields_info() if f.metadata.get("off") is None
               and getattr(params, f.name) != getattr(base, f.name)]
    text = ("Sub-models of MODEL.md 11 switched on: " + ", ".join(on) + "." if on else
            "No sub-model of MODEL.md 11 is switched on (MODEL.md 1-8 as specified).")
    return text + (" Parameters of MODEL.md 1-9 that differ from paper_table1: "
                   + ", ".join(changed) + "." if changed else "")


def _set_meta(parameter_label: str) -> dict:
    """The ``[meta]`` table of the reported set (empty for a file path or a set without one)."""
    from wetclutch_core.parameters import parameter_set_meta

    try:
        return parameter_set_meta(parameter_label.split()[0])
    except Exception:  # noqa: BLE001 - a file path or a set without meta: report without it
        return {}


def header_section(parameter_label: str, meta: dict,
                   measured: tuple[int, int] | None = None) -> list[str]:
    """Title, provenance and, for a discrimination set, whether it is the default.
    ``measured``: (met, all) of section 1 in this run, the count the verdict states (the
    [meta] counts are of the fit's own run and definition; one page, one count)."""
    if measured is not None:
        meta = {**meta, "targets_met": measured[0], "targets": measured[1]}
    from wetclutch_core.parameters import default_parameter_set_name

    default = default_parameter_set_name()
    lines = ["# Validation: the model against the paper", "",
             f"Generated by `wetclutch reproduce --report` on {_dt.date.today().isoformat()} with "
             f"the parameter set `{parameter_label}` (the default set is `{default}`). Paper: "
             "Li et al., Appl. Sci. 2024, 14, 7751 (Tables 2 and 3); scenario and metric "
             "definitions: MODEL.md 8. Do not edit by hand: rerun "
             f"`wetclutch reproduce --params {parameter_label.split()[0]} --out docs/figures "
             "--report docs/VALIDATION.md`.", ""]
    if "meets_acceptance" in meta:
        all_targets = meta.get("targets_met") == meta.get("targets")
        if meta["meets_acceptance"]:
            verdict = "meets every reproduction target, so it is the default of every command."
        elif meta.get("default") is True:
            verdict = (f"meets {meta.get('targets_met', '?')} of {meta.get('targets', '?')} "
                       "reproduction targets, not all; it is the default of every command all "
                       "the same, as the set that predicts best (section 0): what it misses is "
                       "reported, not fitted away.")
        elif all_targets and meta.get("behaviours_all_points") is False:
            verdict = (f"meets all {meta.get('targets')} reproduction targets and keeps the five "
                       "behaviours of MODEL.md 8 at 2488 rpm, 1.6 MPa, but not at every point of "
                       "Tables 2-3 (section 8, last line), so it is *not* the default; "
                       f"`{default}` stays the default.")
        else:
            verdict = (f"meets {meta.get('targets_met', '?')} of {meta.get('targets', '?')} "
                       f"reproduction targets, not all, so it is *not* the default; `{default}` "
                       "stays the default.")
        source = ("in this run (section 1) it" if measured is not None
                  else "its [meta] records that it")
        lines += [f"`{parameter_label}` is the best variant of the model discrimination "
                  f"(section 9: variant {meta.get('variant', '?')}, fitted with the U_gd variant "
                  f"{meta.get('u_gd_variant', '?')}); {source} " + verdict, ""]
    return lines


def targets_met(rows, results, u_variant: str) -> tuple[int, int]:
    """(met, all) of section 1's items: the one count of the page."""
    acc = acceptance_rows(rows, u_variant) + reproduction_items(rows, results, u_variant)
    return sum(1 for a in acc if a[3]), len(acc)


def targets_section(rows, results, u_variant: str, trends) -> list[str]:
    """Section 1: every reproduction target, met or not."""
    acc = acceptance_rows(rows, u_variant) + reproduction_items(rows, results, u_variant)
    n_met = sum(1 for a in acc if a[3])
    lines = ["## 1. Reproduction targets", "",
             f"{n_met} of {len(acc)} items met (U_gd judged as {U_GD_ATTRIBUTES[u_variant][1]}, "
             "the variant the set was fitted to; both are in sections 3-4); "
             f"{sum(t.reproduced for t in trends)} of {len(trends)} trends of MODEL.md 10 "
             "reproduced (section 6). The speed target (real-time factor >= 100 on the default "
             "set, >= 30 on every variant) is measured by `python bench/bench_core.py "
             "--variants docs/discrimination`, not here.", "",
             "| criterion | target | model | |", "|---|---|---|---|"]
    lines += [f"| {crit} | {target} | {model} | {_mark(ok)} |" for crit, target, model, ok in acc]
    return lines + [""]


def calibration_section(params, meta: dict) -> list[str]:
    """Section 2: the fitted values against the assumed defaults of paper_table1."""
    from wetclutch_core.parameters import fields_info, load_parameters

    lines = ["## 2. Calibrated parameters against their assumed defaults", ""]
    free = meta.get("free_parameters", [])
    if not free:
        return lines + ["The run used a set without calibration metadata (no free parameters "
                        "recorded).", ""]
    base = load_parameters("paper_table1")
    units = {f.name: f.metadata["unit"] for f in fields_info()}
    lines += [f"Fitted on {meta.get('date', '?')} to Table 2 only ({meta.get('source', '?')}; "
              f"U_gd variant {meta.get('u_gd_variant', '?')}"
              + ("; with its U_gd speed trend" if meta.get("u_gd_trend") else "")
              + "). Final cost 0.5 sum r^2 = "
              f"{meta.get('cost', math.nan):.4g} (residuals in units of the acceptance "
              "tolerances).", "",
              "| parameter | calibrated | assumed default (paper_table1) | bounds | unit |",
              "|---|---|---|---|---|"]
    for name, lo, hi in zip(free, meta.get("bounds_lower", []), meta.get("bounds_upper", []),
                            strict=False):
        lines.append(f"| `{name}` | {getattr(params, name):.5g} | {getattr(base, name):.5g} | "
                     f"[{lo:g}, {hi:g}] | {units.get(name, '')} |")
    return lines + ["", submodel_sentence(params, base), ""]


def trends_section(trends) -> list[str]:
    """Section 6: the trends the paper states, reproduced or not."""
    lines = ["## 6. Trends the paper states (MODEL.md 10)", "",
             "| sweep | trend | paper | model | |", "|---|---|---|---|---|"]
    lines += [f"| {t.sweep} | {t.statement} | {t.paper} | {t.model} | "
              f"{'reproduced' if t.reproduced else '**not reproduced**'} |" for t in trends]
    return lines + ["", "(\"nearly unchanged\" is judged as a spread (max - min)/mean of at "
                    "most 6 %, i.e. within +-3 % of the mean; \"longer\"/\"shorter\" as "
                    "strictly monotonic.)", ""]


def u_gd_section(rows, n_pairs: int) -> list[str]:
    """Section 7: which U_gd variant the published values fit (judged from this run)."""
    errs = u_gd_variant_errors(rows)
    lines = ["## 7. Which U_gd variant the paper's numbers fit", ""]
    lines += [f"- {name}: mean absolute error against the published U_gd,sep = {e:.3f}"
              for name, e in errs.items()]
    closer = min(errs, key=lambda k: errs[k])
    tol = CALIBRATION_TOLERANCE[2]
    reached = ("within" if errs[closer] <= tol else "outside")
    return lines + ["", f"The closer variant is {closer}: its mean error is {reached} the "
                    f"{tol:g} tolerance. The pairs-only sum is the one compatible with the "
                    "paper's statement that U_gd \"ranges from 0 to 1\": with the first steel "
                    "plate held on the piston (behaviour 4), gap 0 alone adds |h_0 - h_o|/h_o / n "
                    f"~ 1/{n_pairs} to the printed form.", ""]


def discrimination_dir(report_dir: Path) -> Path:
    """The study the report's section 9 renders: ``discrimination/`` beside the report if
    there is one, else the project's (``discrimination_study.default_study_dir``), not a
    folder relative to wherever the command was started."""
    from wetclutch_core.studies.discrimination_study import default_study_dir

    beside = Path(report_dir) / "discrimination"
    return beside if beside.is_dir() else default_study_dir()


def build_report(rows, results, params, parameter_label: str, figures: dict[str, Path],
                 report_dir: Path) -> str:
    """The markdown text of docs/VALIDATION.md for this run: one helper per section."""
    from wetclutch_core.studies.discrimination_report import (
        discrimination_section,
        history_lines,
        load_history,
    )
    from wetclutch_core.studies.discrimination_study import load_records

    meta = _set_meta(parameter_label)
    u_variant = meta.get("u_gd_variant", "printed")
    if u_variant not in U_GD_ATTRIBUTES:
        u_variant = "printed"
    trends = evaluate_trends(rows)
    from wetclutch_core.studies.prediction_report import findings_section, leave_one_out_lines

    lines = header_section(parameter_label, meta, targets_met(rows, results, u_variant))
    lines += findings_section(params, meta)
    lines += targets_section(rows, results, u_variant, trends)
    lines += calibration_section(params, meta)
    lines += sweep_tables_section(rows, params)
    lines += trends_section(trends)
    lines += u_gd_section(rows, params.n_pairs)
    study_dir = discrimination_dir(report_dir)
    records = load_records(study_dir) if study_dir.is_dir() else []
    lines += diagnostics_section(rows, results, params, records)
    lines += discrimination_section(records, "## 9. Model discrimination (MODEL.md 11)")
    lines += history_lines(load_history(study_dir))
    shipped = [r for r in records if r["variant"] == meta.get("variant")]
    if shipped:
        lines += front_validation_lines(shipped[0])
    lines += leave_one_out_lines(study_dir, meta.get("variant"))
    lines += figures_section(figures, report_dir)
    from wetclutch_core.studies.envelope import envelope_section

    folder = Path(next(iter(figures.values()))).parent if figures else None
    lines += envelope_section(params, folder, Path(report_dir))
    if (study_dir / "ablation.json").is_file():  # python -m wetclutch_core.commands.ablation
        from wetclutch_core.studies.ablation import ablation_section, load

        lines += ablation_section(load(study_dir / "ablation.json"))
    return "\n".join(lines) + "\n"


def front_validation_lines(record: dict) -> list[str]:
    """Table 3 (validation) at every member of the Table 2 Pareto front of one fitted variant:
    whether Table 2 determines what Table 3 tests.  Runs 3 scenarios a member."""
    from wetclutch_core.parameters import load_parameters
    from wetclutch_core.studies.objective import run_point
    from wetclutch_core.studies.paper_targets import TABLE3
    from wetclutch_core.studies.variants import load_variants

    front = record["fit"].get("pareto_front", [])
    variant = load_variants().get(record["variant"])
    if not front or variant is None:
        return []
    base = load_parameters(record.get("base", "paper_table1"))
    tol = VALIDATION_TOLERANCE[0]  # engagement time, relative
    lines = [f"### Table 3 across the Table 2 Pareto front of {record['variant']}", "",
             f"The {len(front)} Pareto members of the shipped set's fit (section 9; costs per "
             "Table 2 group, 0.5 sum r^2 in tolerance units, * = the group met), run at "
             "Table 3's pressures. The spread of the Table 3 errors over members that fit "
             "Table 2 about equally well measures how little Table 2 (one pressure) "
             "determines the pressure dependence that Table 3 tests.", "",
             "| engagement cost | disengagement cost | U_gd cost | "
             + " | ".join(f"T3 t_e {pt.oil_pressure_MPa:g} MPa" for pt in TABLE3) + " |",
             "|---|---|---|" + "---|" * len(TABLE3)]
    errors_13, errors_13_engaged = [], []
    for m in sorted(front, key=lambda m: m["engagement_cost"]):
        errs = []
        for pt in TABLE3:
            t_e = run_point(variant.parameters(base, m["values"]), pt, False).t_e
            errs.append(t_e / pt.engagement_time_s - 1.0)
        errors_13.append(errs[0])
        if m["engagement_met"]:
            errors_13_engaged.append(errs[0])
        cells = [f"{m[g + '_cost']:.3g}{' *' if m[g + '_met'] else ''}"
                 for g in ("engagement", "disengagement", "U_gd")]
        lines.append("| " + " | ".join(cells) + " | "
                     + " | ".join(_pct(e) + (" *" if abs(e) <= tol else "") for e in errs)
                     + " |")
    finite = [e for e in errors_13 if math.isfinite(e)]
    lines += ["", f"Over the front the 1.3 MPa engagement error runs from {_pct(min(finite))} "
              f"to {_pct(max(finite))}"
              + (f"; over the members that meet Table 2's engagement times from "
                 f"{_pct(min(errors_13_engaged))} to {_pct(max(errors_13_engaged))}"
                 if errors_13_engaged else "")
              + f" (target within {tol * 100:.0f} %).", ""]
    return lines


def diagnostics_section(rows, results, params, records: list) -> list[str]:
    """Section 8: the engaged state and the response order at 2488 rpm, 1.6 MPa (this run),
    the order explained from the model-discrimination ``records`` when it is not the paper's."""
    from wetclutch_core.studies.torque_balance import implied_friction_line
    from wetclutch_core.units import rpm_to_rad_s

    lines: list[str] = []
    add = lines.append
    key = next((r.point.key for r in rows if r.point.table == 2
                and r.point.rotation_speed_rpm == 2488.0 and r.point.key in results), None)
    reversing = [r["variant"] for r in records
                 if r["assessment"]["disengagement_order"].startswith("right")]
    add("## 8. Engaged state at 2488 rpm, 1.6 MPa (diagnostics of this run)")
    add("")
    if key is not None:
        d = engaged_diagnostics(params, results[key])
        pr = next(r for r in rows if r.point.key == key)
        w1 = rpm_to_rad_s(pr.point.rotation_speed_rpm)
        t_on = results[key].scenario.onset_time  # the pressure's onset (MODEL.md 8)
        add(f"- clamp force on the end plate when engaged: {d['clamp_force_N'] / 1e3:.2f} kN; "
            f"static torque capacity / T_r: {d['holding_ratio_1p6']:.3f} at 1.6 MPa, "
            f"{d['holding_ratio_1p3']:.3f} at 1.3 MPa")
        add(f"- peak transmitted torque: {d['peak_torque_Nm']:.0f} N m (T_r = "
            f"{params.T_r:g} N m)")
        add(f"- mean accelerating torque I_f w1 / (t_e - {t_on:g} s): model "
            f"{params.I_f * w1 / (pr.engagement_time_s - t_on):.0f} N m, paper "
            f"{params.I_f * w1 / (pr.point.engagement_time_s - t_on):.0f} N m")
        add(implied_friction_line(rows, params, d["clamp_force_N"], records))
        add(f"- gap 0 at the end of the run: {d['h0_final_mm'] * 1e3:.1f} um (the first steel "
            "plate follows the piston, behaviour 4)")
        gaps = results[key].gaps()[-1] * 1e3
        add("- separated gaps h_0..h_n at the end [mm]: "
            + ", ".join(f"{g:.3f}" for g in gaps))
        order = response_order(results[key])
        add("- response order (MODEL.md 8, behaviour 4): on engagement the elements reach half "
            "their travel at " + ", ".join(f"{t:.4f}" for t in order.engagement_times)
            + f" s (elements 0..n, interpolated between solver steps): "
            f"{order.engagement_sequence()} (the paper: left to right)"
            + ("" if order.engagement_sequence() != PER_KIND else
               ": the wave springs join the steel plates directly (MODEL.md 2), so each steel "
               "plate, pushed through the spring chain, reaches half its travel a few ms before "
               "the floating friction plate on its left"
               + ("" if not order.ties_within_kind() else
                  f"; {order.ties_within_kind()} pair(s) of plates of one kind cross in reverse "
                  f"order less than sqrt(m_s / k_s) = {order.resolution_s * 1e3:.2f} ms apart, "
                  "the chain's own time scale, and count as simultaneous"))
            + "; on disengagement the gaps 1..n open (3x their engaged value) at "
            + ", ".join(f"{t:.4f}" for t in order.disengagement_times)
            + f" s: {order.describe(order.disengagement_times)} (the paper: right to left)."
            + ("" if order.describe(order.disengagement_times).startswith("right") else
               " Here the release is driven from the piston side: the return spring pulls the "
               "piston back, the unlined gap-0 film (no permeability, MODEL.md 3) holds the "
               "first steel plate on it, so gap 1 opens first and the opening travels towards "
               "the end plate as each steel plate's wave spring pushes it back in turn. "
               + (f"Variants of section 9 that give right to left: {', '.join(reversing)}."
                  if reversing else f"None of the {len(records)} fits of section 9 (both U_gd "
                  "forms) reverses it.")))
    add("")
    add(behaviours_everywhere_line(rows, results))
    add("")
    return lines


def behaviours_everywhere_line(rows, results) -> str:
    """The five behaviours of MODEL.md 8 checked at every point of this run (section 1 checks
    them at 2488 rpm, 1.6 MPa only), with each failure and its reason."""
    from wetclutch_core.studies.behaviours import behaviour_checks

    failures = []
    checked = 0
    for r in rows:
        res = results.get(r.point.key)
        if res is None or not math.isfinite(r.engagement_time_s):
            continue
        checked += 1
        label = (f"{r.point.rotation_speed_rpm:g} rpm, {r.point.oil_pressure_MPa:g} MPa, "
                 f"{r.oil_temperature_C:.0f} degC")
        failures += [f"{label}: {name.replace('_', ' ')} ({why})"
                     for name, (ok, why) in behaviour_checks(res).items() if not ok]
    head = (f"- the five behaviours of MODEL.md 8 at every point of this run ({checked} runs "
            "of sections 3-5): ")
    return head + ("all hold." if not failures else
                   f"{len(failures)} failure(s): " + "; ".join(failures) + ".")


def figures_section(figures: dict[str, Path], report_dir: Path) -> list[str]:
    """Section 10: the figures of this run, linked relative to the report."""
    lines: list[str] = []
    add = lines.append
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
    return lines


def sweep_tables_section(rows, params) -> list[str]:
    """Sections 3-5: Table 2 and Table 3 against the model, and the predicted temperature
    sweep (MODEL.md 6, 10)."""
    from wetclutch_core.physics.viscosity import roelands_viscosity
    from wetclutch_core.units import celsius_to_kelvin

    lines: list[str] = []
    add = lines.append
    # --- tables ----------------------------------------------------------------------------
    for table, title, sweep in ((2, "Table 2 (calibration set): rotation speed, 1.6 MPa",
                                 "rotation_speed"),
                                (3, "Table 3 (validation set, not tuned to): oil pressure, "
                                    "2488 rpm", "oil_pressure")):
        mine = _sweep_rows(rows, sweep)
        if not mine:
            continue
        add(f"## {table + 1}. {title}, oil at {mine[0].oil_temperature_C:.3g} degC")
        add("")
        add("| condition | t_e paper [s] | t_e model [s] | error | t_d paper [s] | t_d model [s] "
            "| error | U_gd paper | U_gd printed | U_gd pairs | settled |")
        add("|---|---|---|---|---|---|---|---|---|---|---|")
        for r in mine:
            p = r.point
            cond = (f"{p.rotation_speed_rpm:g} rpm" if sweep == "rotation_speed"
                    else f"{p.oil_pressure_MPa:g} MPa")
            add(f"| {cond} | {_num(p.engagement_time_s)} | {_metric(r, 'engagement_time_s')} | "
                f"{_pct(r.relative_error('engagement_time_s'))} | "
                f"{_num(p.disengagement_time_s)} | {_metric(r, 'disengagement_time_s')} | "
                f"{_pct(r.relative_error('disengagement_time_s'))} | "
                f"{_num(p.gap_deviation_coefficient)} | "
                f"{_metric(r, 'gap_deviation_coefficient')} | "
                f"{_metric(r, 'gap_deviation_coefficient_pairs')} | "
                f"{'yes' if r.settled else 'no'} |")
        add("")
        if sweep == "oil_pressure":
            from wetclutch_core.studies.torque_balance import torque_balance_lines

            lines += torque_balance_lines(rows, params)

    # --- temperature sweep -------------------------------------------------------------
    mine = _sweep_rows(rows, "oil_temperature")
    if mine:
        add("## 5. Oil-temperature sweep (prediction: 2488 rpm, 1.6 MPa)")
        add("")
        add("No published table; the model predicts it from the viscosity law (MODEL.md 6: the "
            "films, and the actuator's laminar feed line, physics/actuator.py) with the "
            "parameters calibrated on Table 2, stated here before any comparison. The paper's "
            "abstract states one number of this sweep: U_gd,sep falls by 4.44 % from 25 to 85 "
            "degC.")
        add("")
        add("| oil temperature [degC] | viscosity [mPa s] | t_e [s] | t_d [s] | U_gd printed | "
            "U_gd pairs | settled |")
        add("|---|---|---|---|---|---|---|")
        for r in mine:
            T = celsius_to_kelvin(r.point.oil_temperature_C)
            eta = roelands_viscosity(T, 0.0, params.eta_0, params.T_0)
            add(f"| {r.point.oil_temperature_C:g} | {1e3 * eta:.2f} | "
                f"{_metric(r, 'engagement_time_s')} | {_metric(r, 'disengagement_time_s')} | "
                f"{_metric(r, 'gap_deviation_coefficient')} | "
                f"{_metric(r, 'gap_deviation_coefficient_pairs')} | "
                f"{'yes' if r.settled else 'no'} |")
        add("")

    return lines
