"""Operating-condition and parameter sweeps: ``wetclutch sweep`` and its Python API.

Every point is the paper's scenario (MODEL.md 8, ``scenarios.paper_scenario``) at that
point's operating conditions, with the parameter set (``--params``, default set) and the
point's parameter values; its metrics (MODEL.md 7-8, ``metrics.compute_metrics``) make one
row of the result file.

Python API::

    from wetclutch_core.studies.sweep.run import grid, latin_hypercube, run_sweep
    points = grid(rpm=[888, 1688, 2488], pressure_mpa=[1.3, 1.5, 1.7], k_s=[1e4, 2e4])
    result = run_sweep(points, workers=2, out="sweep.parquet")       # local processes
    result = run_sweep(points, scheduler="tcp://10.0.0.5:8786")       # a Dask cluster
    result.rows          # list of dicts, one per point (see studies/sweep/store.py for the columns)

Execution, failure handling and warm-up: ``sweep.engine`` (and ``sweep.dask_backend``); the
result file, its journal and ``--resume``: ``sweep.store``; figures: ``sweep.plots``.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import hashlib
import json
import math
import re
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from wetclutch_core.studies.sweep.design import (
    OPERATING_CONDITIONS,
    check_points,
    clean_float,
    grid,
    latin_hypercube,
    point_key,
)

__all__ = ["SweepResult", "grid", "latin_hypercube", "run_sweep", "add_arguments", "run"]


@dataclass
class SweepResult:
    """Rows of a sweep (kept ones from ``resume`` included) and how the run went.

    ``compute_time_s`` runs from the first point submitted to the last row received, after
    every worker has warmed up (``startup_time_s``); the throughput is over it.
    """

    rows: list[dict]
    axes: list[str]
    points: list[dict]
    n_computed: int
    n_skipped: int
    startup_time_s: float
    compute_time_s: float
    backend: str
    workers: int
    config_id: str
    out: Path | None = None
    by_key: dict = field(default_factory=dict, repr=False)

    @property
    def n_failed(self) -> int:
        return sum(r["status"] != "ok" for r in self.rows)

    @property
    def throughput_points_per_s(self) -> float:
        if self.n_computed == 0 or self.compute_time_s <= 0:
            return math.nan
        return self.n_computed / self.compute_time_s

    def failures(self) -> list[dict]:
        return [r for r in self.rows if r["status"] != "ok"]

    def design_rows(self) -> list[dict | None]:
        """The row of each point of the design, in design order (None if not computed)."""
        return [self.by_key.get(point_key(p, self.axes)) for p in self.points]


def config_id(params, t_end: float, options) -> str:
    """Fingerprint of everything fixed in a sweep: parameters, t_end, solver options,
    metric definitions and the model's compiled sources.  Rows with another fingerprint are
    never mixed in by ``--resume``."""
    from wetclutch_core._jit import kernel_sources_hash
    from wetclutch_core.metrics import MetricDefinitions

    fixed = {"parameters": params.to_dict(), "t_end_s": float(t_end),
             "kernels": kernel_sources_hash(),  # rows of another model version never mix
             "solver": dataclasses.asdict(options),
             "metrics": dataclasses.asdict(MetricDefinitions())}
    text = json.dumps(fixed, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def complete_points(points: Sequence[Mapping[str, Any]], params) -> tuple[list[dict], list[str]]:
    """Points with every operating condition (the set's nominal where not given), and axes.

    Axes order: rpm, pressure_mpa, oil_temp_c, then the parameters in the design's order.
    """
    from wetclutch_core.interface import nominal_display_values

    axes = check_points(points)
    shown = nominal_display_values(params)
    nominal = {name: shown[name] for name in OPERATING_CONDITIONS}
    order = list(OPERATING_CONDITIONS) + [a for a in axes if a not in OPERATING_CONDITIONS]
    full = []
    for p in points:
        merged = {name: clean_float(value) for name, value in nominal.items()}
        merged.update({k: (float(v) if k in OPERATING_CONDITIONS else v) for k, v in p.items()})
        full.append({name: merged[name] for name in order})
    return full, order


def run_sweep(points: Sequence[Mapping[str, Any]], workers: int | None = None,
              scheduler: Any = None, out: str | Path | None = None, resume: bool = False,
              progress: bool = True, *, params=None, t_end: float = 4.0, options=None,
              retry_failed: bool = False, checkpoint_s: float = 10.0) -> SweepResult:
    """Compute every point of ``points`` (dicts axis -> value) and return the rows.

    ``workers``: local processes (default the cores, 0 = in this process);
    ``scheduler``: a dask.distributed address or Client (then ``workers`` is ignored);
    ``out``: ``.csv`` / ``.parquet`` file written as points finish (see ``sweep.store``);
    ``resume``: keep the rows already in ``out`` and compute only the missing points
    (``retry_failed`` also recomputes the failed ones); ``params``: the parameter set
    (default: ``load_parameters()``); ``t_end`` [s] and ``options`` (SolverOptions) apply
    to every point.  A point that fails is a row with its ``status`` and ``error``.
    Ctrl-C saves every finished row and re-raises KeyboardInterrupt.
    """
    from wetclutch_core.parameters import load_parameters
    from wetclutch_core.solver import SolverOptions
    from wetclutch_core.studies.sweep.engine import PointTask, make_backend
    from wetclutch_core.studies.sweep.store import ResultStore

    base = params if params is not None else load_parameters()
    options = options or SolverOptions()
    options.validate()
    if not (math.isfinite(t_end) and t_end > 0):
        raise ValueError(f"t_end = {t_end!r} s: must be finite and > 0")
    full, axes = complete_points(points, base)
    cid = config_id(base, t_end, options)
    store = ResultStore(out, axes, cid, resume=resume, retry_failed=retry_failed,
                        checkpoint_s=checkpoint_s,
                        design_keys={point_key(p, axes) for p in full})
    done = store.done_keys
    todo, queued = [], set()
    for index, point in enumerate(full):
        key = point_key(point, axes)
        if key in done or key in queued:
            continue
        queued.add(key)
        todo.append(PointTask(index, point, base, float(t_end), options))
    n_skipped = len(full) - len(todo)
    backend = make_backend(workers, scheduler, points=len(todo)) if todo else None
    startup = compute = 0.0
    bar = None
    interrupted = False
    try:
        if backend is not None:
            t0 = time.perf_counter()
            backend.start()
            t1 = time.perf_counter()
            startup = t1 - t0
            bar = _progress_bar(len(todo), progress, backend)
            n_failed = 0
            for row in backend.run(todo):
                row.update(t_end_s=float(t_end), config_id=cid)
                store.add(row)
                n_failed += row["status"] != "ok"
                if bar is not None:
                    bar.update(1)
                    if n_failed:
                        bar.set_postfix(failed=n_failed, refresh=False)
            compute = time.perf_counter() - t1
    except KeyboardInterrupt:
        interrupted = True
    finally:  # also on Ctrl-C or an error: every finished row reaches the result file
        with _sigint_ignored():  # a second Ctrl-C must not cut the final write short
            if bar is not None:
                bar.close()
            if backend is not None:
                backend.close(abort=sys.exc_info()[0] is not None or interrupted)
            store.close()
    rows = store.rows()
    if interrupted:
        raise SweepInterrupted(len(rows), len(full), out)
    return SweepResult(rows=rows, axes=axes, points=full, n_computed=len(todo),
                       n_skipped=n_skipped, startup_time_s=startup, compute_time_s=compute,
                       backend=backend.name if backend else "none",
                       workers=backend.workers if backend else 0, config_id=cid,
                       out=Path(out) if out is not None else None,
                       by_key={point_key(r, axes): r for r in rows})


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C during a sweep, after every finished row was saved: ``kept`` of ``total``."""

    def __init__(self, kept: int, total: int, out) -> None:
        super().__init__(f"{kept} of {total} point(s) kept")
        self.kept, self.total, self.out = kept, total, out


@contextlib.contextmanager
def _sigint_ignored():
    """SIGINT ignored inside the block (main thread only; elsewhere a no-op)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _progress_bar(total: int, enabled: bool, backend):
    if not enabled:
        return None
    from wetclutch_core.commands.progress import progress_bar

    return progress_bar(total, f"sweep ({backend.name}, {backend.workers} worker"
                        f"{'s' if backend.workers != 1 else ''})", "pt", file=sys.stderr,
                        dynamic_ncols=True)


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
    parser.add_argument("--set", metavar="NAME=SPEC", action="append", default=[],
                        help="a parameter of the set by name (SI units, see `wetclutch params` "
                             "for its bounds), same syntax, repeatable: --set k_s=2e5,8e5")
    parser.add_argument("--params", metavar="NAME_OR_FILE", default=None,
                        help="parameter set: a shipped name or a TOML file (default: the "
                             "calibrated set if present, else paper_table1)")


def add_execution_arguments(parser: argparse.ArgumentParser) -> None:
    """--t-end, --rtol, --max-steps, --workers, --scheduler, --max-points, --no-progress."""
    from wetclutch_core.commands.args import count_type, positive_float

    parser.add_argument("--t-end", type=positive_float, default=4.0,
                        help="simulated time of every point [s] (default 4: the paper's)")
    parser.add_argument("--rtol", type=positive_float, default=None,
                        help="relative tolerance of the solver (default 1e-4, at most 1e-2)")
    parser.add_argument("--max-steps", type=count_type(1), default=None,
                        help="step budget of one point; a --t-end that needs more is refused "
                             "before the sweep, a point that needs more is recorded as failed "
                             "(default 5000000)")
    parser.add_argument("--workers", type=count_type(0), default=None,
                        help="local worker processes (default and at most: the CPUs this "
                             "process may use; 0 = run in this process)")
    parser.add_argument("--scheduler", metavar="ADDRESS", default=None,
                        help="run on a dask.distributed cluster, e.g. tcp://host:8786 "
                             "(workers: `dask worker ADDRESS --nthreads 1`; needs the "
                             "[cluster] extra)")
    parser.add_argument("--max-points", type=count_type(1), default=DEFAULT_MAX_POINTS,
                        help="largest design accepted (default %(default)s), checked before "
                             "any point is generated; raise it deliberately for a bigger one")
    parser.add_argument("--no-progress", action="store_true",
                        help="no progress bar (it is also off with --json or when stderr is "
                             "not a terminal)")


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
        spec, bad = parse_axis_spec(name, text, _max_points(args))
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
        spec, bad = parse_axis_spec(name, spec_text, _max_points(args))
        problems += [f"--set {p}" for p in bad]
        if spec is not None:
            specs[name] = spec
    return specs, problems


def _max_points(args: argparse.Namespace) -> int:
    value = getattr(args, "max_points", DEFAULT_MAX_POINTS)
    return value if isinstance(value, int) else DEFAULT_MAX_POINTS


def base_parameters(args: argparse.Namespace, fixed: Mapping[str, Any]) -> tuple[Any, list[str]]:
    """The set of --params with the fixed parameter values applied (and its problems)."""
    from wetclutch_core.parameters import ParameterError, load_parameters

    try:
        params = load_parameters(args.params)
    except ParameterError as exc:
        return None, [f"--params: {p}" for p in exc.problems]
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


#: a dask.distributed address: [protocol://]host:port
_ADDRESS = re.compile(r"^([a-z]+://)?[\w.\-]+:\d{1,5}$|^([a-z]+://)?\[[0-9a-fA-F:]+\]:\d{1,5}$")


def check_execution_args(args: argparse.Namespace, params=None, n_points: int = 1) -> list[str]:
    """Problems of --workers, --scheduler, --rtol and of the run budget of one point."""
    from wetclutch_core.commands.args import InvalidValue, run_budget_problems

    problems = []
    if args.scheduler is not None and args.workers is not None:
        problems.append("--workers and --scheduler exclude each other (a cluster has its own "
                        "workers)")
    if args.scheduler is not None:
        if not _ADDRESS.match(args.scheduler):
            problems.append(f"--scheduler {args.scheduler!r}: not a scheduler address; expected "
                            "[tcp://]HOST:PORT, e.g. tcp://10.0.0.5:8786")
        import importlib.util

        if importlib.util.find_spec("distributed") is None:
            problems.append("--scheduler needs dask.distributed, which is not installed: pip "
                            "install 'wetclutch[cluster]'")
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
    from wetclutch_core.parameters import ParameterError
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
                         retry_failed=retry_failed)
    except (ResultFileError, ParameterError) as exc:
        raise CliError(str(exc)) from None
    except SweepInterrupted as exc:
        if out is not None:
            print(f"wetclutch: interrupted; {exc.kept} of {exc.total} point(s) are saved in "
                  f"{out}; run the same command with --resume to compute the other "
                  f"{exc.total - exc.kept}", file=sys.stderr)
        else:
            print(f"wetclutch: interrupted after {exc.kept} of {exc.total} point(s); nothing "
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
    from wetclutch_core.commands.args import count_type, seed_type

    parser.add_argument("--samples", type=count_type(1), default=None,
                        help="Latin hypercube of N points over the start:stop ranges "
                             "(instead of a grid)")
    parser.add_argument("--seed", type=seed_type, default=0,
                        help="seed of the Latin hypercube (default 0; same seed, same points)")
    add_execution_arguments(parser)
    parser.add_argument("--out", metavar="FILE", default=None,
                        help="result file, .csv or .parquet, one row per point, written as "
                             "points finish")
    parser.add_argument("--resume", action="store_true",
                        help="keep the points already in --out and compute only the missing "
                             "(refused if --out holds points of another design)")
    parser.add_argument("--force", action="store_true",
                        help="overwrite an existing --out (without it, or --resume, an "
                             "existing file is refused)")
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
    parser.add_argument("--json", action="store_true", help="print a JSON summary")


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
    problems += check_execution_args(args, params, int(min(size, 1e9)))
    if problems or isinstance(args.samples, InvalidValue) or isinstance(args.seed, InvalidValue):
        return [], params, problems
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


def output_problems(args: argparse.Namespace, flag: str, path: str | None,
                    resume: bool) -> list[str]:
    """Problems of a sweep's result file: path, format, and an existing file that neither
    --resume nor --force allows to touch."""
    from wetclutch_core.commands.args import output_file_problems
    from wetclutch_core.studies.sweep.store import ResultFileError, journal_path, output_format

    if path is None:
        return []
    problems = output_file_problems(path, flag)
    if problems:
        return problems
    try:
        output_format(path)
    except ResultFileError as exc:
        return [str(exc).replace("--out", flag)]
    exists = Path(path).exists() or journal_path(path).exists()
    if exists and not resume and not getattr(args, "force", False):
        problems.append(f"{flag} {path!r} exists; add --resume to complete it, --force to "
                        "overwrite it, or choose another file")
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
        if args.json:
            print(json.dumps({"dry_run": True, "points": len(points), "axes": list(axes)}))
        else:
            print(f"wetclutch sweep: {len(points)} point(s) over {', '.join(axes)}; "
                  "nothing run (--dry-run)")
        return 0
    result = execute(points, args, params, args.out, resume=args.resume,
                     retry_failed=args.retry_failed)
    figures = draw_figures(args, result)
    summary = sweep_summary(result, figures)
    if args.json:
        print(json.dumps(json_safe(summary)))
    else:
        print_summary(summary)
    if summary["computed"] and not summary["ok"]:
        print(f"wetclutch sweep: every point failed ({summary['failed']})", file=sys.stderr)
        return 1
    return 0


def draw_figures(args: argparse.Namespace, result: SweepResult) -> list[str]:
    from wetclutch_core.studies.sweep.plots import plot_figure7, plot_metric_maps

    if not (args.map or args.figure7):
        return []
    folder = Path(args.figures) if args.figures else Path(args.out).parent
    stem = Path(args.out).stem if args.out else "sweep"
    written = []
    for text in args.map:
        x, y = (s.strip() for s in text.split(","))
        path = folder / f"{stem}_map_{x}_{y}.png"
        try:
            plot_metric_maps(result.rows, x, y, path)
            written.append(str(path))
        except ValueError as exc:
            print(f"wetclutch sweep: no map {x},{y}: {exc}", file=sys.stderr)
    if args.figure7:
        path = folder / f"{stem}_figure7.png"
        try:
            plot_figure7(result.rows, path)
            written.append(str(path))
        except ValueError as exc:
            print(f"wetclutch sweep: no Figure 7 summary: {exc}", file=sys.stderr)
    return written


def sweep_summary(result: SweepResult, figures: Sequence[str] = ()) -> dict:
    """Counts, timing and the range of each metric over the successful points."""
    from wetclutch_core.studies.sweep.engine import METRIC_COLUMNS

    ok = [r for r in result.rows if r["status"] == "ok"]
    ranges = {}
    for m in METRIC_COLUMNS:
        if m == "settled":
            continue
        values = [r[m] for r in ok if r[m] is not None and math.isfinite(r[m])]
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
        "figures": list(figures), "metrics": ranges,
    }


def print_summary(summary: dict) -> None:
    from wetclutch_core.studies.sweep.plots import METRIC_LABELS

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
            label, scale, unit = METRIC_LABELS[m]
            print(f"  {label:44s} {r['min'] * scale:.4g} .. {r['max'] * scale:.4g} {unit}")
    if summary["out"]:
        print(f"  results -> {summary['out']}")
    for path in summary["figures"]:
        print(f"  figure  -> {path}")
