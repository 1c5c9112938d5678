"""``wetclutch optimize``: design the control-pressure profile (docs/OPTIMIZE.md)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import tomllib
from pathlib import Path

from wetclutch_core.commands.args import (
    CliError,
    InvalidValue,
    add_force_argument,
    add_json_argument,
    add_parameter_arguments,
    add_progress_argument,
    add_resume_argument,
    add_seed_argument,
    add_solver_arguments,
    add_workers_argument,
    argument_problems,
    count_type,
    json_safe,
    output_folder_problems,
    parameters_and_problems,
    positive_float,
    raise_problems,
    scheduler_problems,
)

#: cli.main leaves the checking of every flag to :func:`run` (one message for all problems)
VALIDATES_ALL_ARGUMENTS = True

DEFAULT_BUDGET = 200
#: keys of a --problem file
PROBLEM_KEYS = ("objective", "pareto", "constraints", "bounds", "rpm", "oil_temp_c",
                "inertia", "aggregate", "weights", "kind", "knots", "budget", "seed",
                "pressure_mpa", "pressure_limit_mpa")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``wetclutch optimize``."""
    from wetclutch_core.studies.optimize.objectives import (
        DEFAULT_CONSTRAINTS,
        DEFAULT_OBJECTIVE,
        METRIC_UNITS,
    )

    metrics = ", ".join(METRIC_UNITS)
    g = parser.add_argument_group("operating points (a grid of every combination)")
    g.add_argument("--rpm", metavar="LIST", default=None,
                   help="input speed(s) [rpm], comma-separated (default: the set's nominal)")
    g.add_argument("--oil-temp-c", metavar="LIST", default=None,
                   help="oil temperature(s) [degC], comma-separated (default: the set's "
                        "nominal)")
    g.add_argument("--inertia", metavar="LIST", default=None,
                   help="output-shaft inertia(s) I_f [kg m^2], comma-separated (default: the "
                        "set's)")
    g.add_argument("--pressure-mpa", type=positive_float, default=None,
                   help="held pressure of the baseline, the paper's scenario [MPa] (default: "
                        "the set's p_max_nominal)")
    g.add_argument("--aggregate", choices=("worst", "mean"), default=None,
                   help="objective over the points: the worst (default) or the weighted mean")
    g.add_argument("--weights", metavar="LIST", default=None,
                   help="weights of the points for --aggregate mean, in grid order")
    g = parser.add_argument_group("objectives and constraints")
    g.add_argument("--objective", metavar="METRIC", default=None,
                   help=f"metric to minimise (default {DEFAULT_OBJECTIVE}); one of {metrics}")
    g.add_argument("--pareto", metavar="METRIC", default=None,
                   help="a second metric: trace the Pareto front of --objective against it "
                        "(epsilon-constraint runs), e.g. lockup_overshoot_Nm")
    g.add_argument("--constraint", metavar="METRIC<=BOUND", action="append", default=None,
                   help="a bound: METRIC<=NUMBER (SI), METRIC<=baseline or "
                        "METRIC<=baseline*FACTOR (also >=), met at every point; repeatable; "
                        f"default: {' '.join(DEFAULT_CONSTRAINTS)}; "
                        "--constraint none for no bound")
    g = parser.add_argument_group("the profile")
    g.add_argument("--kind", choices=("parametric", "knots"), default=None,
                   help="parametric (fill pulse, ramp, hold, release; default) or knots (N "
                        "free knots)")
    g.add_argument("--knots", type=count_type(1), default=None,
                   help="knots of --kind knots (default 4)")
    g.add_argument("--bound", metavar="NAME=LOW:HIGH", action="append", default=None,
                   help="bounds of a profile parameter [SI: Pa, s] (NAME=VALUE fixes it); "
                        "repeatable; the others keep their defaults (docs/OPTIMIZE.md)")
    g.add_argument("--pressure-limit-mpa", type=positive_float, default=None,
                   help="highest pressure a bound may reach [MPa] (default 5: the friction "
                        "fit's stated range; at most the envelope's 20)")
    g.add_argument("--problem", metavar="FILE.toml", default=None,
                   help="the design problem as a TOML file (keys: "
                        f"{', '.join(PROBLEM_KEYS)}); flags override it")
    g = parser.add_argument_group("the run")
    g.add_argument("--budget", type=count_type(0), default=None,
                   help=f"candidate profiles to evaluate (default {DEFAULT_BUDGET}; each at "
                        "every operating point)")
    add_seed_argument(parser, "the optimiser")
    parser.add_argument("--out", metavar="DIR", default=None, required=False,
                        help="output folder (created): best_profile.toml/.csv, report.json, "
                             "figures, the journal evaluations.jsonl")
    add_resume_argument(parser, "continue an interrupted run from its journal in --out")
    add_force_argument(parser, "result in --out (the run starts afresh)")
    add_workers_argument(parser)
    parser.add_argument("--scheduler", metavar="ADDRESS", default=None,
                        help="evaluate on a dask.distributed cluster (needs the [cluster] "
                             "extra)")
    parser.add_argument("--ssp-check", metavar="FMU_DIR", default=None,
                        help="run the optimum in the SSP system in libcosim with the FMUs "
                             "built in FMU_DIR (python build_fmu.py: dist) and compare it with "
                             "the monolithic run (docs/OPTIMIZE.md)")
    add_parameter_arguments(parser)
    add_solver_arguments(parser, per_point=True)
    parser.add_argument("--no-figures", action="store_true", help="write no figures")
    add_progress_argument(parser, "no progress (best so far, evaluations done)")
    add_json_argument(parser, "print the JSON report")


def _numbers(text, flag: str, problems: list[str]) -> list[float] | None:
    if text is None:
        return None
    values = text if isinstance(text, list) else [t for t in str(text).split(",")]
    out = []
    for v in values:
        try:
            x = float(v)
        except (TypeError, ValueError):
            problems.append(f"{flag} {text!r}: {v!r} is not a number")
            continue
        if not math.isfinite(x):
            problems.append(f"{flag} {text!r}: {v!r} is not finite")
            continue
        out.append(x)
    if not out and not problems:
        problems.append(f"{flag} {text!r}: no value")
    return out


def _bounds(specs, problems: list[str]) -> dict | None:
    if specs is None:
        return None
    if isinstance(specs, dict):
        out = {}
        for name, pair in specs.items():
            if isinstance(pair, int | float):
                pair = [pair, pair]
            if not (isinstance(pair, list) and len(pair) == 2):
                problems.append(f"bounds.{name} = {pair!r}: give [LOW, HIGH] or one value")
                continue
            out[name] = tuple(pair)
        return out
    out = {}
    for spec in specs:
        name, sep, rng = spec.partition("=")
        name = name.strip()
        if not sep or not name or not rng.strip():
            problems.append(f"--bound {spec!r}: write NAME=LOW:HIGH or NAME=VALUE")
            continue
        parts = rng.split(":")
        try:
            values = [float(p) for p in parts]
        except ValueError:
            problems.append(f"--bound {spec!r}: {rng!r} is not LOW:HIGH numbers")
            continue
        if len(values) not in (1, 2):
            problems.append(f"--bound {spec!r}: write NAME=LOW:HIGH or NAME=VALUE")
            continue
        if name in out:
            problems.append(f"--bound {name}: given more than once")
        out[name] = (values[0], values[-1])
    return out


def read_problem_file(path: str, problems: list[str]) -> dict:
    """The --problem TOML as a dict (problems appended, {} on failure)."""
    try:
        doc = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        problems.append(f"--problem {path!r}: no such file")
        return {}
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        problems.append(f"--problem {path!r}: cannot read it ({exc})")
        return {}
    unknown = [k for k in doc if k not in PROBLEM_KEYS]
    if unknown:
        problems.append(f"--problem {path!r}: unknown key(s) {', '.join(unknown)} (known: "
                        f"{', '.join(PROBLEM_KEYS)})")
    return doc


def validate(args: argparse.Namespace):
    """Every problem of the arguments, before any work: (problem, params, options)."""
    from wetclutch_core.interface import nominal_display_values
    from wetclutch_core.studies.optimize.objectives import DEFAULT_CONSTRAINTS, DEFAULT_OBJECTIVE
    from wetclutch_core.studies.optimize.run import make_problem
    from wetclutch_core.studies.sweep.design import envelope_problems, value_problems

    problems = argument_problems(args)
    doc = read_problem_file(args.problem, problems) if args.problem else {}

    def pick(flag_value, key, default=None):
        if flag_value is not None and not isinstance(flag_value, InvalidValue):
            return flag_value
        return doc.get(key, default)

    params, bad = parameters_and_problems(args)
    problems += bad
    from wetclutch_core.parameters import load_parameters

    reference = params if params is not None else load_parameters()
    nominal = nominal_display_values(reference)
    axes = {}
    for flag, key in (("--rpm", "rpm"), ("--oil-temp-c", "oil_temp_c"), ("--inertia", "I_f")):
        text = getattr(args, {"I_f": "inertia"}.get(key, key))
        values = _numbers(text if text is not None else doc.get(
            {"I_f": "inertia"}.get(key, key)), flag, problems)
        if values is None:
            continue
        for v in values:
            found = (envelope_problems(key, v) if key != "I_f" else value_problems(key, v))
            problems += [f"{flag}: {p}" for p in found]
        axes[key] = values
    points = [{}]
    for key, values in axes.items():
        points = [{**p, key: v} for p in points for v in values]
    weights = _numbers(pick(args.weights, "weights"), "--weights", problems)
    objective = pick(args.objective, "objective", DEFAULT_OBJECTIVE)
    second = pick(args.pareto, "pareto")
    constraints = pick(args.constraint, "constraints", list(DEFAULT_CONSTRAINTS))
    if isinstance(constraints, str):
        constraints = [constraints]
    if constraints == ["none"]:
        constraints = []
    bounds = _bounds(pick(args.bound, "bounds"), problems)
    pressure = pick(args.pressure_mpa, "pressure_mpa", nominal["pressure_mpa"])
    limit = pick(args.pressure_limit_mpa, "pressure_limit_mpa", 5.0)
    if isinstance(limit, int | float) and not 0 < limit <= 20:
        problems.append(f"--pressure-limit-mpa {limit:g}: must be > 0 and <= 20 (the envelope "
                        "of p_control)")
    problem = None
    if not problems:
        problem, bad = make_problem(
            objectives=[objective] + ([second] if second else []), constraints=constraints,
            points=points, bounds=bounds, kind=pick(args.kind, "kind", "parametric"),
            knots=pick(args.knots, "knots", 4), aggregate=pick(args.aggregate, "aggregate",
                                                                "worst"),
            weights=weights, pressure_mpa=float(pressure), pressure_limit=float(limit) * 1e6,
            budget=pick(args.budget, "budget", DEFAULT_BUDGET), seed=pick(
                args.seed if args.seed != 0 else None, "seed", 0))
        problems += bad
    if args.out is None:
        problems.append("--out DIR is required (the folder of the results and the journal)")
    else:
        problems += output_folder_problems(args.out, "--out")
        problems += _existing_problems(Path(args.out), args)
    if args.resume and args.force:
        problems.append("--resume and --force exclude each other")
    problems += scheduler_problems(args)
    if args.ssp_check is not None and (args.params is not None or args.set):
        problems.append("--ssp-check runs the shipped SSP system, which binds the default "
                        "parameter set: drop --params/--set, or the check")
    if args.ssp_check is not None:
        problems += _ssp_check_problems(Path(args.ssp_check))
    options = None
    if not isinstance(args.rtol, InvalidValue) and not isinstance(args.max_steps, InvalidValue):
        from wetclutch_core.commands.simulate import solver_options

        options, bad = solver_options(args)
        problems += bad
        if options is not None and args.max_steps is None:
            from wetclutch_core.studies.optimize.run import CANDIDATE_MAX_STEPS

            options = dataclasses.replace(options, max_steps=CANDIDATE_MAX_STEPS)
    raise_problems(problems, "wetclutch optimize")
    return problem, params, options


def _existing_problems(out: Path, args) -> list[str]:
    from wetclutch_core.studies.optimize.report import OUTPUTS
    from wetclutch_core.studies.optimize.run import JOURNAL

    if not out.is_dir():
        return ["--resume: the folder does not exist (nothing to resume)"] if args.resume \
            else []
    if args.resume:
        return [] if (out / JOURNAL).is_file() else [
            f"--resume: {str(out / JOURNAL)!r} does not exist (nothing to resume)"]
    there = [n for n in (JOURNAL, *OUTPUTS) if (out / n).exists()]
    if there and not args.force:
        return [f"--out {str(out)!r} holds a run ({', '.join(there[:3])}"
                + (" ..." if len(there) > 3 else "") + "): add --resume to continue it, "
                "--force to start afresh, or choose another folder"]
    return []


def _ssp_check_problems(folder: Path) -> list[str]:
    import importlib.util

    from wetclutch_core.studies.optimize.ssp_check import required_files

    problems = []
    missing = [n for n in required_files() if not (folder / n).is_file()]
    if missing:
        problems.append(f"--ssp-check {str(folder)!r}: missing {', '.join(missing)} (build "
                        "them: python build_fmu.py)")
    if importlib.util.find_spec("libcosimpy") is None:
        problems.append("--ssp-check needs libcosimpy, which is not installed")
    if not missing:
        from wetclutch_core.studies.optimize.ssp_check import SSP, package_problems

        problems += [f"--ssp-check {str(folder)!r}: {p}" for p in package_problems(folder / SSP)]
    return problems


def run(args: argparse.Namespace) -> int:
    """Design the control-pressure profile: minimise a metric of `simulate --json` (default:
    the engagement time) subject to bounds on others (default: no more lock-up overshoot or
    heat than the paper's scenario, no re-slip during the hold), over one or several operating
    points (worst case or weighted mean), with differential evolution (scipy); candidates run
    in parallel through the sweep engine, journaled (Ctrl-C keeps them, --resume continues).
    Writes the best profile (TOML, CSV), a JSON report and figures to --out."""
    from wetclutch_core.studies.optimize.report import write_results
    from wetclutch_core.studies.optimize.run import OptimizeInterrupted, run_optimize
    from wetclutch_core.studies.sweep.store import ResultFileError, ResultLock

    problem, params, options = validate(args)
    outside = problem.baseline_outside()
    if outside:
        print("wetclutch optimize: note: the paper's profile is not in the bounds ("
              + "; ".join(outside) + "): the start population has its nearest point of the box "
              "instead, and the optimum may be worse than the paper's or find nothing feasible; "
              "widen the bounds to include it", file=sys.stderr)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    from wetclutch_core.studies.optimize.run import JOURNAL

    try:
        lock = ResultLock(out / JOURNAL)
    except ResultFileError as exc:
        raise CliError(str(exc).replace("another sweep", "another run")) from None
    try:
        try:
            res = run_optimize(problem, params, out=out, resume=args.resume,
                               workers=args.workers, scheduler=args.scheduler,
                               progress=not (args.no_progress or args.json), options=options)
        except OptimizeInterrupted as exc:
            print(f"wetclutch optimize: interrupted; {exc.kept} evaluation(s) kept in "
                  f"{str(exc.journal)!r}: run the same command with --resume to continue",
                  file=sys.stderr)
            exc.reported = True
            raise
        except ValueError as exc:
            raise CliError(f"wetclutch optimize: {exc}") from None
        from wetclutch_core.commands.simulate import parameter_set_name

        named = {"parameter_set": parameter_set_name(args), "overrides": list(args.set)}
        report = write_results(res, params, out, options, figures=not args.no_figures,
                               named=named)
        if args.ssp_check is not None:
            from wetclutch_core.studies.optimize.ssp_check import ssp_check

            report["ssp_check"] = ssp_check(res, params, Path(args.ssp_check), out)
            from wetclutch_core.io import write_text_atomic
            from wetclutch_core.studies.optimize.report import REPORT

            write_text_atomic(out / REPORT, json.dumps(json_safe(report), indent=1) + "\n")
    finally:
        lock.release()
    if args.json:
        print(json.dumps(json_safe(report)))
    else:
        print_report(report)
    check = report.get("ssp_check")
    return 1 if check is not None and not check.get("within_1pct", False) else 0


def print_report(report: dict) -> None:
    """The report as text on stdout (studies.optimize.report.report_text)."""
    from wetclutch_core.studies.optimize.report import report_text

    print(report_text(report), end="")
