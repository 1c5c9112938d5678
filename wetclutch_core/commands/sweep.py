"""``wetclutch sweep``: flags, checks and output of the sweep command (the work:
:func:`wetclutch_core.studies.sweep.run.run_sweep`).

The axis and execution flags are shared with ``wetclutch sensitivity``
(:mod:`wetclutch_core.commands.sensitivity`).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from wetclutch_core.commands.args import (
    add_force_argument,
    add_json_argument,
    add_out_argument,
    add_params_argument,
    add_progress_argument,
    add_resume_argument,
    add_seed_argument,
    add_set_argument,
    add_solver_arguments,
    add_t_end_argument,
    add_workers_argument,
    count_type,
)
from wetclutch_core.studies.sweep.design import OPERATING_CONDITIONS, grid, latin_hypercube
from wetclutch_core.studies.sweep.run import (
    SweepInterrupted,
    SweepResult,
    complete_points,
    run_sweep,
)


# ---------------------------------------------------------------------------------------
# CLI: arguments shared with `wetclutch sensitivity`
# ---------------------------------------------------------------------------------------
def add_axis_arguments(parser: argparse.ArgumentParser, hypercube_only: bool = False) -> None:
    """--rpm, --pressure-mpa, --oil-temp-c and --set NAME=SPEC (value syntax in the help)."""
    syntax = ("start:stop (a factor), or one value (held fixed)" if hypercube_only else
              "a,b,c or start:stop:count (a grid), start:stop with --samples (a Latin "
              "hypercube), or one value")
    if hypercube_only:  # wetclutch sensitivity: an operating condition not given is a factor
        default = {"rpm": "888:2488", "pressure_mpa": "1.3:1.7", "oil_temp_c": "25:85"}
        tail = {n: f"default: a factor over the paper's range {r}" for n, r in default.items()}
    else:
        tail = {n: "default: the set's nominal" for n in ("rpm", "pressure_mpa", "oil_temp_c")}
    parser.add_argument("--rpm", metavar="SPEC", default=None,
                        help=f"input speed [rpm]: {syntax} ({tail['rpm']})")
    parser.add_argument("--pressure-mpa", metavar="SPEC", default=None,
                        help=f"maximum control pressure [MPa] (same syntax; "
                             f"{tail['pressure_mpa']})")
    parser.add_argument("--oil-temp-c", metavar="SPEC", default=None,
                        help=f"oil temperature [degC] (same syntax; {tail['oil_temp_c']})")
    add_set_argument(parser, spec=True)
    add_params_argument(parser)


def add_execution_arguments(parser: argparse.ArgumentParser) -> None:
    """--t-end, --rtol, --max-steps, --workers, --scheduler, --max-points, --no-progress."""
    add_t_end_argument(parser, 4.0, "simulated time of every point [s] (default 4: the "
                                    "paper's)")
    add_solver_arguments(parser, per_point=True)
    add_workers_argument(parser)
    parser.add_argument("--scheduler", metavar="ADDRESS", default=None,
                        help="run on a dask.distributed cluster, e.g. tcp://host:8786 "
                             "(workers: `dask worker ADDRESS --nthreads 1`; needs the "
                             "[cluster] extra)")
    parser.add_argument("--max-points", type=count_type(1), default=DEFAULT_MAX_POINTS,
                        help="largest design accepted (default %(default)s), checked before "
                             "any point is generated; raise it deliberately for a bigger one")
    add_progress_argument(parser, "no progress bar (it is also off with --json or when "
                                  "stderr is not a terminal)")


#: designs larger than this are refused unless --max-points says otherwise (a 4 s point takes
#: ~10 ms of a core and its row ~1 kB: 1e5 points are ~10 min on 2 cores and ~100 MB)
DEFAULT_MAX_POINTS = 100_000


_FLAG_OF = {"rpm": "--rpm", "pressure_mpa": "--pressure-mpa", "oil_temp_c": "--oil-temp-c"}


def collect_axis_specs(args: argparse.Namespace) -> tuple[dict, list[str]]:
    """{axis name: AxisSpec} from the flags, and every problem found (nothing raised)."""
    from wetclutch_core.studies.sweep.design import parse_axis_spec

    specs: dict = {}
    problems: list[str] = []
    for name, flag in _FLAG_OF.items():
        text = getattr(args, name)
        if text is None:
            continue
        spec, bad = parse_axis_spec(name, text, _max_points(args), _count_only(args))
        problems += [f"{flag}: {p}" for p in bad]
        if spec is not None:
            specs[name] = spec
    for text in args.set:
        if "=" not in text:
            problems.append(f"--set {text!r}: expected NAME=SPEC, e.g. k_s=2e5,8e5")
            continue
        name, spec_text = (s.strip() for s in text.split("=", 1))
        if name in OPERATING_CONDITIONS:
            problems.append(f"--set {name}=...: {name} is an operating condition, use "
                            f"{_FLAG_OF[name]}")
            continue
        if name in specs:
            problems.append(f"--set {name}: given twice")
            continue
        spec, bad = parse_axis_spec(name, spec_text, _max_points(args), _count_only(args))
        problems += [f"--set {p}" for p in bad]
        if spec is not None:
            specs[name] = spec
    return specs, problems


def _count_only(args: argparse.Namespace) -> bool:
    """A dry run counts long ranges instead of generating them (design.CountedValues)."""
    return getattr(args, "dry_run", False) is True


def _max_points(args: argparse.Namespace) -> int:
    value = getattr(args, "max_points", DEFAULT_MAX_POINTS)
    return value if isinstance(value, int) else DEFAULT_MAX_POINTS


def base_parameters(args: argparse.Namespace, fixed: Mapping[str, Any]) -> tuple[Any, list[str]]:
    """The set of --params with the fixed parameter values applied (and its problems)."""
    from wetclutch_core.commands.args import parameter_file_problems
    from wetclutch_core.parameters import ParameterError, load_parameters

    try:
        params = load_parameters(args.params)
    except ParameterError as exc:
        return None, parameter_file_problems(exc)
    try:
        return (params.replace(**fixed) if fixed else params), []
    except ParameterError as exc:
        return None, [f"fixed --set values: {p}" for p in exc.problems]


def solver_options_from_args(args: argparse.Namespace):
    from wetclutch_core.solver import SolverOptions

    changes = {}
    if isinstance(args.rtol, float):
        changes["rtol"] = args.rtol
    if isinstance(args.max_steps, int):
        changes["max_steps"] = args.max_steps
    return SolverOptions(**changes)


def check_execution_args(args: argparse.Namespace, params=None, n_points: int = 1) -> list[str]:
    """Problems of --workers, --scheduler, --rtol and of the run budget of one point."""
    from wetclutch_core.commands.args import InvalidValue, run_budget_problems, scheduler_problems

    problems = scheduler_problems(args)
    if isinstance(args.rtol, InvalidValue) or isinstance(args.max_steps, InvalidValue):
        return problems
    options = solver_options_from_args(args)
    try:
        options.validate()
    except ValueError as exc:
        problems.append(f"--rtol {args.rtol:g}: {exc}" if args.rtol is not None else str(exc))
        return problems
    if params is not None and isinstance(args.t_end, float):
        from wetclutch_core.studies.sweep.engine import worker_count

        processes = 1 if args.scheduler else max(1, worker_count(
            args.workers if isinstance(args.workers, int) else None, n_points)[0])
        problems += run_budget_problems(params, args.t_end, options, processes)
    return problems


def show_progress(args: argparse.Namespace) -> bool:
    return not (args.no_progress or getattr(args, "json", False) or not sys.stderr.isatty())


def execute(points, args, params, out, resume=False, retry_failed=False) -> SweepResult:
    """run_sweep for a CLI command: user errors become CliError, Ctrl-C says how to resume."""
    from wetclutch_core.commands.args import CliError
    from wetclutch_core.parameters import ParameterError, default_parameter_set_name
    from wetclutch_core.studies.sweep.engine import worker_count
    from wetclutch_core.studies.sweep.store import ResultFileError

    if args.scheduler is None and args.workers:
        note = worker_count(args.workers, len(points))[1]
        if note:
            print(f"wetclutch: {note}", file=sys.stderr)
    try:
        return run_sweep(points, workers=args.workers, scheduler=args.scheduler, out=out,
                         resume=resume, progress=show_progress(args), params=params,
                         t_end=args.t_end, options=solver_options_from_args(args),
                         retry_failed=retry_failed,
                         params_name=args.params or default_parameter_set_name())
    except (ResultFileError, ParameterError) as exc:
        raise CliError(str(exc)) from None
    except SweepInterrupted as exc:
        how = f"stopped by {exc.signal_name}" if exc.signal_name else "interrupted"
        if out is not None:
            print(f"wetclutch: {how}; {exc.kept} of {exc.total} point(s) are saved in "
                  f"{out}; run the same command with --resume to compute the other "
                  f"{exc.total - exc.kept}", file=sys.stderr)
        else:
            print(f"wetclutch: {how} after {exc.kept} of {exc.total} point(s); nothing "
                  "was saved (no --out)", file=sys.stderr)
        exc.reported = True  # said what was kept: cli.main adds no second "interrupted"
        raise
    except (OSError, ValueError, TimeoutError) as exc:  # no scheduler there, unwritable --out
        if args.scheduler is not None:
            raise CliError(f"cannot use the Dask scheduler at {args.scheduler!r}: "
                           f"{type(exc).__name__}: {exc}") from None
        if not isinstance(exc, OSError):
            raise
        where = f"cannot write {out}: " if out is not None else ""
        raise CliError(f"{where}{type(exc).__name__}: {exc}") from None


# ---------------------------------------------------------------------------------------
# wetclutch sweep
# ---------------------------------------------------------------------------------------
#: cli.main leaves the checking of every flag to :func:`run` (one message for all problems)
VALIDATES_ALL_ARGUMENTS = True


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``wetclutch sweep``."""
    add_axis_arguments(parser)
    parser.add_argument("--samples", type=count_type(1), default=None,
                        help="Latin hypercube of N points over the start:stop ranges "
                             "(instead of a grid)")
    add_seed_argument(parser, "the Latin hypercube")
    add_execution_arguments(parser)
    add_out_argument(parser, "FILE", "result file, .csv or .parquet, one row per point, "
                                     "written as points finish")
    add_resume_argument(parser, "keep the points already in --out and compute only the "
                                "missing (refused if --out holds points of another design)")
    add_force_argument(parser, "--out or figure", "--resume completes an existing --out "
                                                  "and redraws its figures")
    parser.add_argument("--retry-failed", action="store_true",
                        help="with --resume: also recompute the points that failed")
    parser.add_argument("--map", metavar="X,Y", action="append", default=[],
                        help="draw metric maps over two axes, e.g. rpm,pressure_mpa "
                             "(repeatable)")
    parser.add_argument("--figure7", action="store_true",
                        help="draw the paper's Figure 7 style summary (times and U_gd vs "
                             "each operating condition)")
    parser.add_argument("--figures", metavar="DIR", default=None,
                        help="folder of the figures (default: the folder of --out)")
    parser.add_argument("--dry-run", action="store_true",
                        help="check the arguments, print the number of points, run nothing")
    add_json_argument(parser, "print a JSON summary")


#: memory a point of a design costs while a sweep runs: its dict, the completed point, its
#: task and its result row held at once (1.6 kB measured with tracemalloc over 20000 points
#: of a 3-axis hypercube; 2.5x margin for the rows' sorted copies and the allocator)
BYTES_PER_POINT = 4096


def design_memory_problems(size: float, dry_run: bool = False) -> list[str]:
    """A design whose points and rows would not fit half of the memory this process may
    use (args.available_memory_bytes); a dry run generates nothing and is not refused."""
    from wetclutch_core.commands.args import available_memory_bytes

    need = size * BYTES_PER_POINT
    budget = 0.5 * available_memory_bytes()
    if dry_run or need <= budget:
        return []
    return [f"the design has {size:g} points: its points and result rows need about "
            f"{need / 1e9:.3g} GB, more than half of the memory this process may use "
            f"({budget / 1e9:.3g} GB); split it into several sweeps (--resume adds to one "
            "file only the same design's points)"]


def design_size(args: argparse.Namespace, swept: Mapping[str, Any]) -> float:
    """Number of points of the design, computed without generating it."""
    if isinstance(args.samples, int):
        return float(args.samples)
    return float(math.prod(len(s.values) for s in swept.values()))


def build_design(args: argparse.Namespace) -> tuple[list[dict], Any, list[str]]:
    """Points, base parameters and every problem of the sweep's arguments."""
    from wetclutch_core.commands.args import InvalidValue

    specs, problems = collect_axis_specs(args)
    fixed = {n: s.values[0] for n, s in specs.items()
             if n not in OPERATING_CONDITIONS and s.span is None and len(s.values) == 1}
    swept = {n: s for n, s in specs.items() if n not in fixed}
    points: list[dict] = []
    if args.samples is None:
        for name, spec in swept.items():
            if spec.span is not None:
                problems.append(f"{name}={spec.span[0]:g}:{spec.span[1]:g}: a range without "
                                "a count needs --samples (Latin hypercube); for a grid give "
                                "start:stop:count")
    elif isinstance(args.samples, int):
        for name, spec in swept.items():
            if spec.span is None and len(spec.values) > 1:
                problems.append(f"{name}: a Latin hypercube takes a range start:stop or one "
                                f"value, not a list of {len(spec.values)}")
        if not any(s.span for s in swept.values()):
            problems.append("--samples needs at least one range start:stop, e.g. "
                            "--rpm 888:2488")
    params, bad = base_parameters(args, fixed)
    problems += bad
    size = design_size(args, swept)
    if size > _max_points(args):
        problems.append(f"the design has {size:g} points, more than --max-points "
                        f"{_max_points(args)}; raise --max-points deliberately for a bigger "
                        "sweep")
    problems += design_memory_problems(size, dry_run=getattr(args, "dry_run", False))
    problems += check_execution_args(args, params, int(min(size, 1e9)))
    if problems or isinstance(args.samples, InvalidValue) or isinstance(args.seed, InvalidValue):
        return [], params, problems
    if getattr(args, "dry_run", False):
        # counted, not generated (a 1e9-point hypercube would take gigabytes): one point
        # stands for the design, for its axes
        sample = {n: (s.span[0] if s.span is not None else s.values[0])
                  for n, s in swept.items()}
        args.design_size = int(size)
        return [sample], params, problems
    if args.samples is None:
        points = grid(**{n: list(s.values) for n, s in swept.items()}) if swept else [{}]
    else:
        points = latin_hypercube(
            args.samples, args.seed,
            fixed={n: s.values[0] for n, s in swept.items() if s.span is None},
            **{n: s.span for n, s in swept.items() if s.span is not None})
    return points, params, problems


def _figure_problems(args: argparse.Namespace, axes: Sequence[str]) -> list[str]:
    problems = []
    for text in args.map:
        names = [s.strip() for s in text.split(",")]
        if len(names) != 2 or names[0] == names[1]:
            problems.append(f"--map {text!r}: give two different axes X,Y")
            continue
        problems += [f"--map {text!r}: {n!r} is not an axis of this sweep (axes: "
                     f"{', '.join(axes)})" for n in names if n not in axes]
    if (args.map or args.figure7) and args.figures is None and args.out is None:
        problems.append("figures need --figures DIR or --out FILE (they go next to it)")
        return problems
    if not problems and (args.map or args.figure7):
        from wetclutch_core.commands.args import existing_file_problems, output_file_problems

        for flag, path in figure_paths(args):
            if path.parent.is_dir():  # a --figures folder to be created holds nothing yet
                problems += output_file_problems(str(path), flag)
        # --resume completes the same sweep: its figures are redrawn from the completed file
        problems += existing_file_problems(
            ((flag, str(path)) for flag, path in figure_paths(args)),
            args.force or args.resume, "--force (or --resume)")
    return problems


def figure_paths(args: argparse.Namespace) -> list[tuple[str, Path]]:
    """(flag, path) of every figure asked for: ``<stem>_map_X_Y.png`` per --map and
    ``<stem>_figure7.png``, in --figures or the folder of --out."""
    folder = Path(args.figures) if args.figures else Path(args.out).parent
    stem = Path(args.out).stem if args.out else "sweep"
    paths = []
    for text in args.map:
        x, y = (s.strip() for s in text.split(","))
        paths.append((f"--map {text}", folder / f"{stem}_map_{x}_{y}.png"))
    if args.figure7:
        paths.append(("--figure7", folder / f"{stem}_figure7.png"))
    return paths


def output_problems(args: argparse.Namespace, flag: str, path: str | None,
                    resume: bool) -> list[str]:
    """Problems of a sweep's result file: path, format, and an existing file that neither
    --resume nor --force allows to touch."""
    from wetclutch_core.commands.args import output_file_problems
    from wetclutch_core.studies.sweep.store import (
        ResultFileError,
        ResultLock,
        journal_path,
        lock_path,
        output_format,
        own_file_problems,
    )

    if path is None:
        return []
    problems = output_file_problems(path, flag, writer="another sweep")
    if problems:
        return problems
    try:
        output_format(path)
    except ResultFileError as exc:
        return [str(exc).replace("--out", flag)]
    planted = own_file_problems(path)  # a symbolic link or a FIFO as the lock or journal
    if planted:
        return [f"{flag} {path!r}: {p}" for p in planted]
    holder = ResultLock.holder(path)
    if holder is not None:
        return [f"{flag} {path!r} is being written by another sweep (process {holder} holds "
                f"the lock {str(lock_path(path))!r}); wait for it to finish, or choose another "
                "file"]
    journal = journal_path(path)
    if not resume and not getattr(args, "force", False):
        if Path(path).exists():
            problems.append(f"{flag} {path!r} exists; add --resume to complete it, --force to "
                            "overwrite it, or choose another file")
        elif journal.exists():
            problems.append(f"{flag} {path!r} does not exist, but the journal "
                            f"{str(journal)!r} of an interrupted sweep on it does; add "
                            "--resume to complete that sweep from its journal, --force to "
                            "discard it and start over, or choose another file")
    if resume and getattr(args, "force", False):
        problems.append("--resume and --force exclude each other")
    return problems


def validate(args: argparse.Namespace) -> tuple[list[dict], Any, list[str]]:
    """The design, its parameters and axes after checking every argument (CliError naming
    every problem); nothing has run yet."""
    from wetclutch_core.commands.args import (
        argument_problems,
        output_folder_problems,
        raise_problems,
    )

    problems = argument_problems(args)
    points, params, bad = build_design(args)
    problems += bad
    problems += output_problems(args, "--out", args.out, args.resume)
    if args.resume and args.out is None:
        problems.append("--resume needs --out (the file to resume)")
    if args.retry_failed and not args.resume:
        problems.append("--retry-failed only makes sense with --resume")
    if args.figures is not None and (args.map or args.figure7):
        problems += output_folder_problems(args.figures, "--figures")
    axes: list[str] = []
    if not problems:
        axes = complete_points(points[:1], params)[1]
        problems += _figure_problems(args, axes)
    raise_problems(problems, "wetclutch sweep")
    return points, params, axes


def run(args: argparse.Namespace) -> int:
    """``wetclutch sweep``: the paper's scenario over a grid or a Latin hypercube of operating
    conditions and parameters, metrics per point to CSV / Parquet, locally or on Dask.

    Exit status: 0, 1 when every computed point failed, 2 for a user error."""
    from wetclutch_core.commands.args import json_safe

    points, params, axes = validate(args)
    if args.dry_run:
        size = args.design_size
        if args.json:
            print(json.dumps({"dry_run": True, "points": size, "axes": list(axes)}))
        else:
            print(f"wetclutch sweep: {size} point(s) over {', '.join(axes)}; "
                  "nothing run (--dry-run)")
        return 0
    result = execute(points, args, params, args.out, resume=args.resume,
                     retry_failed=args.retry_failed)
    failed: list[str] = [result.write_error] if result.write_error else []
    figures = draw_figures(args, result, failed)
    summary = sweep_summary(result, figures)
    from wetclutch_core.commands.simulate import parameter_set_name

    summary["parameter_set"] = parameter_set_name(args)
    if failed:
        summary["write_errors"] = failed
    if args.json:
        print(json.dumps(json_safe(summary), allow_nan=False))
    else:
        print_summary(summary)
    for text in failed:
        print(f"wetclutch: error: {text}", file=sys.stderr)
    if summary["computed"] and not summary["ok"]:
        print(f"wetclutch sweep: every point failed ({summary['failed']})", file=sys.stderr)
        return 1
    return 1 if failed else 0


def draw_figures(args: argparse.Namespace, result: SweepResult,
                 failed: list[str]) -> list[str]:
    """The figures asked for; one that cannot be written is added to ``failed`` (naming
    the file) and the others are still drawn."""
    from wetclutch_core.studies.sweep.plots import plot_figure7, plot_metric_maps

    if not (args.map or args.figure7):
        return []
    paths = dict(figure_paths(args))
    written = []
    for text in args.map:
        x, y = (s.strip() for s in text.split(","))
        path = paths[f"--map {text}"]
        try:
            plot_metric_maps(result.rows, x, y, path)
            written.append(str(path))
        except ValueError as exc:
            print(f"wetclutch sweep: no map {x},{y}: {exc}", file=sys.stderr)
        except OSError as exc:
            failed.append(f"cannot write the figure {str(path)!r}: {exc.strerror or exc}")
    if args.figure7:
        path = paths["--figure7"]
        try:
            plot_figure7(result.rows, path)
            written.append(str(path))
        except ValueError as exc:
            print(f"wetclutch sweep: no Figure 7 summary: {exc}", file=sys.stderr)
        except OSError as exc:
            failed.append(f"cannot write the figure {str(path)!r}: {exc.strerror or exc}")
    return written


def sweep_summary(result: SweepResult, figures: Sequence[str] = ()) -> dict:
    """Counts, timing and the range of each metric over the successful points."""
    from wetclutch_core.studies.sweep.metric_names import NUMERIC_METRICS

    ok = [r for r in result.rows if r["status"] == "ok"]
    ranges = {}
    for m in NUMERIC_METRICS:
        values = [r[m] for r in ok if r.get(m) is not None and math.isfinite(r[m])]
        ranges[m] = {"min": min(values) if values else None,
                     "max": max(values) if values else None, "finite": len(values)}
    return {
        "points": len(result.points), "computed": result.n_computed,
        "skipped_existing": result.n_skipped, "rows": len(result.rows),
        "ok": len(ok), "failed": result.n_failed,
        "failures": [{"point": r["point"], **{a: r[a] for a in result.axes},
                      "status": r["status"], "error": r["error"]}
                     for r in result.failures()[:20]],
        "axes": result.axes, "backend": result.backend, "workers": result.workers,
        "startup_time_s": result.startup_time_s, "compute_time_s": result.compute_time_s,
        "throughput_points_per_s": result.throughput_points_per_s,
        "config_id": result.config_id, "out": str(result.out) if result.out else None,
        "out_written": result.out is not None and result.write_error is None,
        "figures": list(figures), "metrics": ranges,
    }


def print_summary(summary: dict) -> None:
    from wetclutch_core.studies.sweep.metric_names import metric_display

    print(f"wetclutch sweep: {summary['points']} point(s) over {', '.join(summary['axes'])}; "
          f"{summary['computed']} computed, {summary['skipped_existing']} already in the file")
    if summary["computed"]:
        print(f"  {summary['backend']}, {summary['workers']} worker(s): start-up "
              f"{summary['startup_time_s']:.2f} s, compute {summary['compute_time_s']:.2f} s, "
              f"{summary['throughput_points_per_s']:.2f} points/s")
    print(f"  {summary['ok']} ok, {summary['failed']} failed")
    for f in summary["failures"][:5]:
        where = ", ".join(f"{a}={f[a]}" for a in summary["axes"])
        print(f"    point {f['point']} ({where}): {f['status']}: {f['error'][:160]}")
    for m, r in summary["metrics"].items():
        if r["finite"]:
            label, scale, unit = metric_display(m)
            print(f"  {label:44s} {r['min'] * scale:.4g} .. {r['max'] * scale:.4g} {unit}")
    if summary["out"]:
        print(f"  results -> {summary['out']}"
              + (" (NOT written)" if summary.get("out_written") is False else ""))
    for path in summary["figures"]:
        print(f"  figure  -> {path}")
