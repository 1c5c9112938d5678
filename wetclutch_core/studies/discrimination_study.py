"""``wetclutch discriminate``: fit, assess and compare the MODEL.md 11 variants (MODEL.md 10:
Table 2 fitted, Table 3 validation).

For each variant of ``discrimination.VARIANTS``: a global fit to Table 2 only
(:func:`discrimination.fit_variant`), then :func:`assess` (Table 2, Table 3 as validation, the
temperature sweep as prediction, the five behaviours of MODEL.md 8 at every Table 2/3 point,
the disengagement order) and :func:`identifiability` (cost profile of each fitted parameter and
its correlation with the others).  Everything is written as data: one JSON file per variant
and ``summary.csv`` in the output folder (default ``docs/discrimination``); the validation
report is generated from those files (``wetclutch reproduce``).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from wetclutch_core.parameters import ClutchParameters
from wetclutch_core.studies.discrimination import (
    VARIANTS,
    FitResult,
    FitSettings,
    Variant,
    cost_of,
    evaluate_member,
    expected_evaluations,
    fit_variant,
    friction_range,
    member_residuals,
    refine_variant,
    relative_change,
    run_point,
    u_gd_key,
)
from wetclutch_core.studies.paper_targets import (
    CALIBRATION_TOLERANCE,
    TABLE2,
    TABLE3,
    TEMPERATURE_SWEEP,
    VALIDATION_TOLERANCE,
)

DEFAULT_OUT = Path("docs") / "discrimination"
REPRODUCTION_SET_NAME = "paper_reproduction"
PROFILE_STEPS = (-0.1, -0.05, 0.05, 0.1)  # in the unit box of each free parameter


def _assess_task(task: tuple) -> dict[str, Any]:
    params, point, checks = task
    return run_point(params, point, checks)


def _errors(row: dict[str, Any], point) -> dict[str, float]:
    def rel(model, paper):
        return (model - paper) / paper if paper and math.isfinite(model) else math.nan

    return {"t_e": rel(row["t_e"], point.engagement_time_s),
            "t_d": rel(row["t_d"], point.disengagement_time_s),
            "U_gd": (row["U_gd"] - point.gap_deviation_coefficient
                     if point.gap_deviation_coefficient is not None else math.nan),
            "U_gd_pairs": (row["U_gd_pairs"] - point.gap_deviation_coefficient
                           if point.gap_deviation_coefficient is not None else math.nan)}


def _change(rows: list[dict[str, Any]], key: str) -> float:
    return relative_change(rows[0][key], rows[-1][key])


def _spread(rows: list[dict[str, Any]], key: str) -> float:
    v = np.array([r[key] for r in rows], float)
    return float(np.ptp(v) / np.mean(v)) if np.all(np.isfinite(v)) else math.nan


def trends(table2: list[dict], table3: list[dict], temperature: list[dict], u_key: str) -> dict:
    """The paper's stated trends (MODEL.md 10) in the model: relative changes and spreads."""
    return {
        "speed_engagement_change": _change(table2, "t_e"),
        "speed_disengagement_spread": _spread(table2, "t_d"),
        "speed_U_gd_change": _change(table2, u_key),
        "pressure_engagement_change": _change(table3, "t_e"),
        "pressure_disengagement_spread": _spread(table3, "t_d"),
        "pressure_U_gd_change": _change(table3, u_key),
        "temperature_U_gd_change": _change(temperature, u_key),
    }


def acceptance(table2: list[dict], table3: list[dict], trend: dict, u_key: str) -> dict:
    """The reproduction targets: each (met, value)."""
    tol_e, tol_d, tol_u = CALIBRATION_TOLERANCE
    vtol_e, vtol_d, _ = VALIDATION_TOLERANCE
    items: dict[str, tuple[bool, float]] = {}
    for row in table2:
        tag = f"T2 {row['rpm']:g} rpm"
        e = row["errors"]
        items[f"{tag} t_e"] = (abs(e["t_e"]) <= tol_e, e["t_e"])
        items[f"{tag} t_d"] = (abs(e["t_d"]) <= tol_d, e["t_d"])
        items[f"{tag} U_gd"] = (abs(e[u_key]) <= tol_u, e[u_key])
    for row in table3:
        tag = f"T3 {row['pressure_MPa']:g} MPa"
        e = row["errors"]
        items[f"{tag} t_e"] = (abs(e["t_e"]) <= vtol_e, e["t_e"])
        items[f"{tag} t_d"] = (abs(e["t_d"]) <= vtol_d, e["t_d"])
    u3 = [r[u_key] for r in table3]
    rises = bool(np.all(np.diff(u3) > 0)) if np.all(np.isfinite(u3)) else False
    items["T3 U_gd rises with pressure"] = (rises, trend["pressure_U_gd_change"])
    u2 = trend["speed_U_gd_change"]
    items["T2 U_gd falls slightly with speed"] = (math.isfinite(u2) and -0.1 <= u2 < 0.0, u2)
    return {k: {"met": bool(v[0]), "value": float(v[1])} for k, v in items.items()}


def assess(variant: Variant, base: ClutchParameters, values: dict[str, float], map_fn,
           u_gd_variant: str = "printed") -> dict[str, Any]:
    """Every published comparison, trend and behaviour of ``variant`` at ``values``."""
    params = variant.parameters(base, values)
    points = list(TABLE2) + list(TABLE3) + list(TEMPERATURE_SWEEP)
    tasks = [(params, pt, pt.table is not None) for pt in points]
    rows = list(map_fn(_assess_task, tasks))
    for row, pt in zip(rows, points, strict=True):
        row["errors"] = _errors(row, pt)
        row["paper"] = {"t_e": pt.engagement_time_s, "t_d": pt.disengagement_time_s,
                        "U_gd": pt.gap_deviation_coefficient}
    t2, t3, tt = rows[:3], rows[3:6], rows[6:]
    u_key = u_gd_key(u_gd_variant)
    trend = trends(t2, t3, tt, u_key)
    acc = acceptance(t2, t3, trend, u_key)
    nominal = t2[-1]  # 2488 rpm, 1.6 MPa: the default run of every command
    behaviours_all = all(all(r.get("behaviours", {"never engaged": False}).values())
                         for r in t2 + t3)
    return {"table2": t2, "table3": t3, "temperature": tt, "trends": trend, "acceptance": acc,
            "behaviours_nominal": nominal.get("behaviours", {}),
            "behaviour_notes_nominal": nominal.get("behaviour_notes", {}),
            "behaviours_all_points": behaviours_all,
            "disengagement_order": nominal.get("disengagement_order", "n/a"),
            "engagement_order": nominal.get("engagement_order", "n/a"),
            "holding_ratio_1p3MPa": nominal.get("holding_ratio_1p3MPa", math.nan),
            "friction_range": list(friction_range(params)),
            "targets_met": sum(v["met"] for v in acc.values()), "targets": len(acc)}


def identifiability(fit: FitResult, base: ClutchParameters, settings: FitSettings,
                    map_fn) -> dict[str, Any]:
    """Cost profile of each fitted parameter and the Gauss-Newton correlations.

    Each free parameter is moved by ``PROFILE_STEPS`` in its unit box (others held); the
    central differences at +-0.05 give the residual Jacobian J, and (J^T J)^-1 the covariance
    in the unit box (residuals are in tolerance units: sigma_u is the move that costs 0.5).
    """
    variant = fit.variant
    free = variant.free
    u0 = np.array([fp.to_unit(fit.values[fp.name]) for fp in free])
    members, where = [], []
    for i in range(len(free)):
        for step in PROFILE_STEPS:
            u = u0.copy()
            u[i] = min(max(u[i] + step, 0.0), 1.0)
            members.append({fp.name: fp.from_unit(float(x)) for fp, x in zip(free, u,
                                                                              strict=True)})
            where.append((i, float(u[i] - u0[i])))
    tasks = [(variant, base, vals, settings.points, settings.check_index) for vals in members]
    residuals = [member_residuals(rec, settings.points, settings.u_gd_variant,
                                  settings.u_gd_trend)
                 for rec in map_fn(evaluate_member, tasks)]
    r0 = np.asarray(fit.residuals)
    J = np.zeros((r0.size, len(free)))
    profiles: dict[str, list[list[float]]] = {fp.name: [[0.0, fit.cost]] for fp in free}
    steps: dict[int, dict[float, np.ndarray]] = {i: {} for i in range(len(free))}
    for (i, du), r in zip(where, residuals, strict=True):
        profiles[free[i].name].append([du, cost_of(r)])
        if du != 0.0:
            steps[i][du] = r
    for i in range(len(free)):
        pos = [d for d in steps[i] if d > 0]
        neg = [d for d in steps[i] if d < 0]
        hi, lo = (min(pos), steps[i][min(pos)]) if pos else (0.0, r0)
        lo_d, lo_r = (max(neg), steps[i][max(neg)]) if neg else (0.0, r0)
        if hi != lo_d:
            J[:, i] = (lo - lo_r) / (hi - lo_d)
    cov = np.linalg.pinv(J.T @ J)
    sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(sd, sd)
    out = {}
    for i, fp in enumerate(free):
        others = [(abs(corr[i, j]), free[j].name) for j in range(len(free))
                  if j != i and np.isfinite(corr[i, j])]
        best = max(others) if others else (math.nan, "")
        out[fp.name] = {"sigma_unit": float(sd[i]), "max_abs_correlation": float(best[0]),
                        "most_correlated_with": best[1],
                        "profile": sorted(profiles[fp.name])}
    return {"parameters": out, "correlation": np.nan_to_num(corr).round(3).tolist()}


def study_record(fit: FitResult, settings: FitSettings, assessment: dict, ident: dict,
                 base_name: str) -> dict[str, Any]:
    """One variant's study result as plain data (JSON-ready)."""
    v = fit.variant
    return {
        "variant": v.name, "mechanisms": v.mechanisms, "description": v.description,
        "base": base_name, "date": _dt.date.today().isoformat(),
        "fixed": {k: val for k, val in v.fixed},
        "free": [{"name": fp.name, "lower": fp.lower, "upper": fp.upper, "log": fp.log_scale,
                  "reason": fp.reason, "value": fit.values[fp.name]} for fp in v.free],
        "fit": {"cost": fit.cost, "residuals": fit.residuals, "evaluations": fit.evaluations,
                "wall_time_s": fit.wall_time_s, "history": fit.history,
                "maxiter": settings.maxiter, "popsize": settings.popsize,
                "seed": settings.seed, "u_gd_variant": settings.u_gd_variant,
                "u_gd_trend": settings.u_gd_trend, "check_all": settings.check_all,
                "pareto_front": fit.front, "admissible_members_meeting": fit.combinations,
                "engagement_vs_locking": fit.locking, "method": fit.method},
        "assessment": assessment, "identifiability": ident,
    }


def _json_safe(obj):
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, np.floating | np.integer | np.bool_):
        return _json_safe(obj.item())
    return obj


def write_record(record: dict[str, Any], out_dir: Path) -> Path:
    """``<out_dir>/<variant>.json`` (atomic)."""
    from wetclutch_core.io import write_text_atomic

    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"{record['variant']}.json"
    write_text_atomic(path, json.dumps(_json_safe(record), indent=1) + "\n")
    return path


def load_records(out_dir: Path) -> list[dict[str, Any]]:
    """Every variant record in ``out_dir``, in the order of ``VARIANTS``, then any others."""
    recs = {p.stem: json.loads(p.read_text(encoding="utf-8"))
            for p in sorted(Path(out_dir).glob("*.json"))}
    order = [n for n in VARIANTS if n in recs] + [n for n in recs if n not in VARIANTS]
    return [recs[n] for n in order]


def summary_rows(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One flat row per variant (``summary.csv``)."""
    rows = []
    for rec in records:
        a = rec["assessment"]
        row: dict[str, Any] = {"variant": rec["variant"], "mechanisms": rec["mechanisms"],
                               "cost": rec["fit"]["cost"],
                               "evaluations": rec["fit"]["evaluations"],
                               "wall_time_s": rec["fit"]["wall_time_s"],
                               "targets_met": a["targets_met"], "targets": a["targets"],
                               "behaviours_nominal": all(a["behaviours_nominal"].values())
                               if a["behaviours_nominal"] else False,
                               "disengagement_order": a["disengagement_order"]}
        for part in ("table2", "table3"):
            for r in a[part]:
                tag = f"{part}_{r['rpm']:g}rpm_{r['pressure_MPa']:g}MPa"
                for k in ("t_e", "t_d", "U_gd", "U_gd_pairs"):
                    row[f"{tag}_{k}"] = r[k]
        row.update(a["trends"])
        row.update({f"free_{p['name']}": p["value"] for p in rec["free"]})
        rows.append(row)
    return rows


def write_summary(records: list[dict[str, Any]], out_dir: Path) -> Path:
    import csv
    import io

    from wetclutch_core.io import write_text_atomic

    rows = summary_rows(records)
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=keys)
    w.writeheader()
    for r in rows:
        w.writerow({k: r.get(k, "") for k in keys})
    path = out_dir / "summary.csv"
    write_text_atomic(path, buf.getvalue())
    return path


def write_reproduction_set(record: dict[str, Any], base: ClutchParameters, base_name: str,
                           path: Path) -> Path:
    """The variant of ``record`` at its fitted values as the parameter set paper_reproduction
    (TOML; the study's numbers in its header and [meta])."""
    from wetclutch_core.io import write_text_atomic
    from wetclutch_core.parameters import to_toml

    variant = VARIANTS[record["variant"]]
    values = {p["name"]: p["value"] for p in record["free"]}
    params = variant.parameters(base, values)
    a = record["assessment"]
    header = [
        f'Parameter set "{REPRODUCTION_SET_NAME}": written by `wetclutch discriminate '
        f'--write-set` on {_dt.date.today().isoformat()}.',
        f"Variant {variant.name} (MODEL.md 11 {variant.mechanisms}: {variant.description}) on "
        f"{base_name}, fitted to Table 2 only (U_gd variant {record['fit']['u_gd_variant']}"
        + ("; with its U_gd speed trend" if record["fit"].get("u_gd_trend") else "")
        + "); Table 3 is validation.",
        f"Reproduction targets met: {a['targets_met']} of {a['targets']}; behaviours "
        f"of MODEL.md 8 at 2488 rpm: {sum(a['behaviours_nominal'].values())} of 5.",
        "", "Fitted values (bounds):"]
    header += [f"  {p['name']} = {p['value']:.6g}  [{p['lower']:g}, {p['upper']:g}]"
               for p in record["free"]]
    header += [f"  fixed: {k} = {v}" for k, v in variant.fixed]
    header += ["", "See docs/VALIDATION.md (model discrimination) for every number."]
    meta = {"name": REPRODUCTION_SET_NAME, "source": f"{base_name} + MODEL.md 11 variant "
            f"{variant.name}, `wetclutch discriminate`", "date": record["date"],
            "variant": variant.name, "free_parameters": [p["name"] for p in record["free"]],
            "bounds_lower": [p["lower"] for p in record["free"]],
            "bounds_upper": [p["upper"] for p in record["free"]],
            "u_gd_variant": record["fit"]["u_gd_variant"],
            "u_gd_trend": bool(record["fit"].get("u_gd_trend", False)),
            "cost": record["fit"]["cost"],
            "targets_met": a["targets_met"], "targets": a["targets"],
            "behaviours_kept": sum(bool(v) for v in a["behaviours_nominal"].values()),
            "behaviours_all_points": bool(a["behaviours_all_points"]),
            # the default of every command only if every reproduction target is met (parameters.py)
            "meets_acceptance": bool(a["targets_met"] == a["targets"]
                                     and all(a["behaviours_nominal"].values())
                                     and a["behaviours_all_points"])}
    write_text_atomic(path, to_toml(params, meta, "\n".join(header)))
    return path


# ---------------------------------------------------------------------------------------
# command line
# ---------------------------------------------------------------------------------------
def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``wetclutch discriminate``."""
    from wetclutch_core.commands.args import count_type, seed_type

    parser.add_argument("--variant", action="append", choices=tuple(VARIANTS), default=None,
                        help="variant to fit (repeatable; default: all): "
                             + "; ".join(f"{v.name} = {v.description}"
                                         for v in VARIANTS.values()))
    parser.add_argument("--base", default="paper_table1", metavar="NAME_OR_FILE",
                        help="parameter set the variants start from (default %(default)s)")
    parser.add_argument("--maxiter", type=count_type(1), default=FitSettings.maxiter,
                        help="differential-evolution generations (default %(default)s)")
    parser.add_argument("--popsize", type=count_type(1), default=FitSettings.popsize,
                        help="population per free parameter (default %(default)s)")
    parser.add_argument("--seed", type=seed_type, default=FitSettings.seed,
                        help="random seed of the global fit (default %(default)s)")
    parser.add_argument("--u-gd-variant", choices=("printed", "pairs"), default="printed",
                        help="U_gd fitted and judged (default %(default)s: Eq. 18 as printed)")
    parser.add_argument("--fit-u-gd-trend", action="store_true",
                        help="also fit Table 2's U_gd speed trend (the relative change of "
                             "U_gd,sep from 888 to 2488 rpm against the paper's -1.1 %%, over a "
                             "5 %% tolerance); recorded with the fit")
    parser.add_argument("--check-all", action="store_true",
                        help="check the five behaviours of MODEL.md 8 at every Table 2 speed "
                             "(default: at 2488 rpm) and at Table 1's 2388 rpm (the default "
                             "run), and that the pack settles there and at the 1.3 MPa "
                             "engagement check; recorded with the fit")
    parser.add_argument("--start-from", metavar="RECORD.json", default=None,
                        help="instead of the global fit, continue another fit locally: "
                             "Nelder-Mead from the fitted values in this record (a "
                             "discriminate JSON holding every free parameter of the one "
                             "--variant), e.g. after a regularisation is tightened")
    parser.add_argument("--refine-evaluations", type=count_type(2), default=400,
                        help="members the --start-from continuation may evaluate "
                             "(default %(default)s)")
    parser.add_argument("--workers", type=count_type(0), default=2,
                        help="sweep-engine worker processes (default %(default)s; 0 = here)")
    parser.add_argument("--out", default=str(DEFAULT_OUT), metavar="FOLDER",
                        help="where the study's JSON/CSV go (default %(default)s)")
    parser.add_argument("--assess-only", action="store_true",
                        help="re-assess the fitted values already in --out, fit nothing")
    parser.add_argument("--records-only", action="store_true",
                        help="neither fit nor assess: rebuild summary.csv (and --write-set) from "
                             "the records already in --out")
    parser.add_argument("--write-set", metavar="FILE.toml", nargs="?", default=None,
                        const=f"{REPRODUCTION_SET_NAME}.toml",
                        help="write the best variant keeping all five behaviours of MODEL.md 8 "
                             f"as the parameter set {REPRODUCTION_SET_NAME} (default file: "
                             "%(const)s in the working directory; the shipped copy lives in "
                             "wetclutch_core/parameter_sets/)")
    parser.add_argument("--force", action="store_true",
                        help="overwrite the records of the fitted variants in --out and an "
                             "existing --write-set file")


def output_problems(args: argparse.Namespace, out_dir: Path, names: list[str]) -> list[str]:
    """What is wrong with --out and --write-set, checked before any fit: --out must be a
    folder (created if missing, its parent must exist); records of the variants to fit are
    not overwritten without --force; --write-set is a .toml file in an existing folder."""
    problems = []
    if out_dir.exists() and not out_dir.is_dir():
        problems.append(f"--out {str(out_dir)!r} is a file; give a folder")
    elif not out_dir.exists() and not out_dir.parent.is_dir():
        problems.append(f"--out {str(out_dir)!r}: folder {str(out_dir.parent)!r} does not "
                        "exist (create it first)")
    elif out_dir.is_dir() and not args.force and not args.assess_only:
        taken = [n for n in names if (out_dir / f"{n}.json").exists()]
        if taken:
            problems.append(f"--out {str(out_dir)!r} already holds the records of "
                            f"{', '.join(taken)}; add --force to refit them, or give another "
                            "folder")
    if args.write_set:
        target = Path(args.write_set)
        if target.suffix.lower() != ".toml":
            problems.append(f"--write-set {args.write_set!r}: a parameter set is a .toml file")
        elif target.is_dir():
            problems.append(f"--write-set {args.write_set!r} is a folder; give a file name")
        elif not target.parent.resolve().is_dir():
            problems.append(f"--write-set {args.write_set!r}: folder {str(target.parent)!r} "
                            "does not exist (create it first)")
        elif target.exists() and not args.force:
            problems.append(f"--write-set {args.write_set!r} exists; add --force to "
                            "overwrite it")
    return problems


def run(args: argparse.Namespace) -> int:
    """``wetclutch discriminate``: global fit of each MODEL.md 11 variant to Table 2 only,
    then Table 3 (validation), temperature sweep (prediction), behaviours, identifiability.

    Writes one JSON per variant and summary.csv (docs/discrimination by default); the
    validation report quotes them.
    """
    from wetclutch_core.commands.args import CliError, raise_problems
    from wetclutch_core.commands.progress import progress_bar
    from wetclutch_core.parameters import ParameterError, load_parameters
    from wetclutch_core.studies.sweep.engine import make_backend, worker_count

    out_dir = Path(args.out)
    names = [] if args.records_only else (args.variant or list(VARIANTS))
    raise_problems(output_problems(args, out_dir, names), "wetclutch discriminate")
    args.workers, note = worker_count(args.workers, points=10**9)  # capped at the usable CPUs
    if note:
        print(f"wetclutch: {note}", file=sys.stderr)
    try:
        base = load_parameters(args.base)
    except ParameterError as exc:
        raise CliError(str(exc)) from None
    settings = FitSettings(u_gd_variant=args.u_gd_variant, maxiter=args.maxiter,
                           popsize=args.popsize, seed=args.seed,
                           u_gd_trend=args.fit_u_gd_trend, check_all=args.check_all)
    previous = {r["variant"]: r for r in load_records(out_dir)} if args.assess_only else {}
    if args.assess_only and not all(n in previous for n in names):
        raise CliError(f"--assess-only: no fitted record in {out_dir} for "
                       + ", ".join(n for n in names if n not in previous))
    start, start_name = start_values(args, names)
    backend = make_backend(args.workers) if names else None
    if backend is not None:
        backend.start()
    try:
        for name in names:
            variant = VARIANTS[name]
            if args.assess_only:
                fit = _fit_from_record(variant, previous[name])
                fitted = previous[name]["fit"]
                settings = replace(settings, u_gd_trend=bool(fitted.get("u_gd_trend", False)),
                                   check_all=bool(fitted.get("check_all", False)))
            elif start is not None:
                bar = progress_bar(args.refine_evaluations, f"refine {name}", "member")

                def progress(n_new: int, cost: float, bar=bar) -> None:
                    bar.update(n_new)
                    bar.set_postfix(best=f"{cost:.3g}")

                fit = refine_variant(variant, base, settings, start, args.refine_evaluations,
                                     f"{args.start_from} ({start_name})", progress)
                bar.close()
            else:
                bar = progress_bar(expected_evaluations(variant, settings), f"fit {name}",
                                   "member")
                best = [math.inf]

                def progress(n_new: int, cost: float, bar=bar, best=best) -> None:
                    best[0] = min(best[0], cost)
                    bar.update(n_new)
                    bar.set_postfix(best=f"{best[0]:.3g}")

                fit = fit_variant(variant, base, settings, backend.map, progress)
                bar.close()
            print(f"  {name}: cost {fit.cost:.4g} after {fit.evaluations} members "
                  f"({fit.wall_time_s:.0f} s); assessing ...", flush=True)
            assessment = assess(variant, base, fit.values, backend.map, settings.u_gd_variant)
            ident = identifiability(fit, base, settings, backend.map)
            path = write_record(study_record(fit, settings, assessment, ident, args.base),
                                out_dir)
            print(f"  {name}: {assessment['targets_met']} of {assessment['targets']} "
                  f"acceptance items met -> {path}", flush=True)
    finally:
        if backend is not None:
            backend.close()
    records = load_records(out_dir)
    if not records:
        raise CliError(f"no study records in {out_dir}: run `wetclutch discriminate` first")
    print(f"  summary -> {write_summary(records, out_dir)}")
    if args.write_set:
        from wetclutch_core.studies.discrimination_report import best_variant

        best = best_variant(records)
        if best is None:
            raise CliError("no variant keeps all five behaviours of MODEL.md 8: "
                           f"{REPRODUCTION_SET_NAME} not written")
        path = write_reproduction_set(best, base, args.base, Path(args.write_set))
        print(f"  best variant {best['variant']} -> {path}")
    return 0


def start_values(args: argparse.Namespace, names: list[str]) -> tuple[dict | None, str]:
    """The fitted values of ``--start-from`` (and the variant they were fitted for), checked
    against the one variant to refine; (None, "") without it."""
    from wetclutch_core.commands.args import CliError

    if args.start_from is None:
        return None, ""
    if args.assess_only or args.records_only or len(names) != 1:
        raise CliError("--start-from continues one fit: give exactly one --variant, without "
                       "--assess-only or --records-only")
    path = Path(args.start_from)
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
        start = {p["name"]: float(p["value"]) for p in record["free"]}
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise CliError(f"--start-from {args.start_from!r}: not a discriminate record "
                       f"({exc.__class__.__name__}: {exc})") from None
    missing = [fp.name for fp in VARIANTS[names[0]].free if fp.name not in start]
    if missing:
        raise CliError(f"--start-from {args.start_from!r} has no value of "
                       f"{', '.join(missing)}, a free parameter of {names[0]}")
    return start, str(record.get("variant", "?"))


def _fit_from_record(variant: Variant, record: dict[str, Any]) -> FitResult:
    f = record["fit"]
    return FitResult(variant, {p["name"]: p["value"] for p in record["free"]}, f["cost"],
                     f["residuals"], f["evaluations"], f["wall_time_s"], f["history"],
                     f.get("pareto_front", []), f.get("admissible_members_meeting", {}),
                     f.get("engagement_vs_locking", {}),
                     f.get("method", "differential evolution"))
