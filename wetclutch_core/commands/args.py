"""Argument types, shared flags and checks of the ``wetclutch`` commands (display units here).

Every command module imports what it needs from here; :mod:`wetclutch_core.cli` only dispatches.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import tempfile
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from wetclutch_core.jsonsafe import json_safe  # noqa: F401  (the commands' import)


class CliError(Exception):
    """A user error: printed as ``wetclutch: error: ...`` with exit status 2."""


@dataclass(frozen=True)
class InvalidValue:
    """What an argument type returns for a bad value instead of raising, so that one
    validation pass (:func:`argument_problems`) names every bad flag, not only the first."""

    text: str
    problem: str


def _float_type(check, requirement: str):
    """An argparse type: a finite float for which ``check(value)`` holds, else an
    :class:`InvalidValue` saying "must be REQUIREMENT"."""

    def parse(text: str) -> float | InvalidValue:
        try:
            value = float(text)
        except ValueError:
            return InvalidValue(text, "is not a number")
        if not math.isfinite(value) or not check(value):
            return InvalidValue(text, f"must be {requirement}")
        return value

    return parse


def count_type(minimum: int, maximum: int | None = None):
    """An argparse type: a count written in digits (``400``, not ``4e2`` or ``400.0``),
    ``minimum`` .. ``maximum`` (none: any size)."""

    def parse(text: str) -> int | InvalidValue:
        if not re.fullmatch(r"\s*\+?\d+\s*", text):
            return InvalidValue(text, f"must be a whole number >= {minimum} written in digits "
                                      "(no decimal point or exponent)")
        value = int(text)
        if value < minimum:
            return InvalidValue(text, f"must be >= {minimum}")
        if maximum is not None and value > maximum:
            return InvalidValue(text, f"must be at most {maximum}")
        return value

    return parse


#: the largest --max-steps: the compiled solver counts steps in 64-bit integers, and 1e12
#: steps are weeks of computing
MAX_STEPS_LIMIT = 10**12

#: the shortest --t-end [s]: below a microsecond the paper's schedule has no resolvable
#: step (and 5e-324 s divides by zero in its ramps)
MIN_T_END_S = 1e-6


#: the seeds numpy's and scipy's generators accept
SEED_RANGE = (0, 2**32 - 1)


def seed_type(text: str) -> int | InvalidValue:
    """An argparse type: a random seed, an integer 0..2**32-1 written in digits."""
    low, high = SEED_RANGE
    if not re.fullmatch(r"\s*\+?\d+\s*", text) or not low <= int(text) <= high:
        return InvalidValue(text, f"must be a whole number {low}..{high} written in digits")
    return int(text)


#: argparse type: a finite number > 0
positive_float = _float_type(lambda v: v > 0, "a finite number > 0")
#: argparse type: a finite number >= 0
nonnegative_float = _float_type(lambda v: v >= 0, "a finite number >= 0")
#: argparse type: a simulated time [s], finite and at least MIN_T_END_S
t_end_type = _float_type(lambda v: v >= MIN_T_END_S, f"a finite number >= {MIN_T_END_S:g} s")


def input_type(var):
    """An argparse type for an interface input given in its display unit: a finite number
    whose SI value is inside the input's envelope (the message gives the range and why)."""

    def parse(text: str) -> float | InvalidValue:
        # an InvalidValue instead of an exception: the command's validation pass names it
        # together with every other problem (argument_problems)
        try:
            value = float(text)
        except ValueError:
            return InvalidValue(text, "is not a number")
        problems = var.problems(var.to_si(value)) if math.isfinite(value) else ["not finite"]
        if problems:
            e = var.envelope
            return InvalidValue(text, f"must be within {display_range(var)} "
                                      f"(lower: {e.lower.source}; upper: {e.upper.source})")
        return value

    return parse


def display_range(var) -> str:
    """An input's envelope in its display unit, an excluded bound marked: ``0 (excluded)..
    246.85 degC``."""
    e = var.envelope
    low = _inward(var.to_display(e.lower.value), up=True)
    high = _inward(var.to_display(e.upper.value), up=False)
    low_text = f"{low:.6g}" + ("" if e.lower.inclusive else " (excluded)")
    high_text = f"{high:.6g}" + ("" if e.upper.inclusive else " (excluded)")
    return f"{low_text}..{high_text} {var.display_unit}"


def _inward(value: float, up: bool) -> float:
    """``value`` to 6 significant digits, rounded into the range it bounds (``up`` for a
    lower bound), so that the printed bound is itself accepted (28647.889 rpm prints as
    28647.8, not as the refused 28647.9)."""
    if value == 0 or not math.isfinite(value):
        return value
    scale = 10.0 ** (math.floor(math.log10(abs(value))) - 5)
    rounded = (math.ceil if up else math.floor)(round(value / scale, 6)) * scale
    return float(f"{rounded:.6g}")


def argument_problems(args: argparse.Namespace) -> list[str]:
    """Every flag whose value an argument type refused (see :class:`InvalidValue`), and the
    arguments argparse did not recognise (``cli.main`` stores them on ``args``)."""
    problems = list(getattr(args, "unrecognized_arguments_problems", []))
    problems += list(dict.fromkeys(getattr(args, "repeated_flag_problems", [])))
    for dest, value in vars(args).items():
        values = value if isinstance(value, list) else [value]
        for v in values:
            if isinstance(v, InvalidValue):
                problems.append(f"--{dest.replace('_', '-')} {v.text!r}: {v.problem}")
    return problems


def raise_problems(problems: list[str], command: str) -> None:
    """Raise one CliError naming every problem (nothing raised when there is none)."""
    if not problems:
        return
    from wetclutch_core.parameters import capped

    unique = list(dict.fromkeys(problems))
    lines = "\n".join(f"  - {p}" for p in capped(unique, MAX_LISTED_PROBLEMS))
    raise CliError(f"{command}: {len(unique)} problem(s):\n{lines}")


#: problems listed in one message; the rest are counted ("and N more")
MAX_LISTED_PROBLEMS = 30


PARAMS_HELP = ("parameter set: a shipped name (see `wetclutch params --list`) or a TOML file "
               "(default: {default})")


def add_params_argument(parser: argparse.ArgumentParser, help: str = PARAMS_HELP) -> None:
    """--params NAME_OR_FILE (``{default}`` in ``help``: the default set's name)."""
    from wetclutch_core.parameters import default_parameter_set_name

    parser.add_argument("--params", metavar="NAME_OR_FILE", default=None,
                        help=help.format(default=default_parameter_set_name()))


def add_set_argument(parser: argparse.ArgumentParser, spec: bool = False) -> None:
    """--set NAME=VALUE (repeatable, each name once); ``spec``: NAME=SPEC of a sweep axis."""
    if spec:
        parser.add_argument("--set", metavar="NAME=SPEC", action="append", default=[],
                            help="a parameter of the set by name (SI units, see `wetclutch "
                                 "params` for its bounds), same syntax, repeatable (each name "
                                 "once): --set k_s=2e5,8e5")
    else:
        parser.add_argument("--set", metavar="NAME=VALUE", action="append", default=[],
                            help="override one parameter (SI units, within its bounds: see "
                                 "`wetclutch params`), repeatable (each name once), e.g. "
                                 "--set k_s=2e5")


def add_parameter_arguments(parser: argparse.ArgumentParser) -> None:
    """--params and --set, shared by every command that builds a model."""
    add_params_argument(parser)
    add_set_argument(parser)


def add_seed_argument(parser: argparse.ArgumentParser, what: str) -> None:
    """--seed N (default 0) of ``what`` (e.g. "the Latin hypercube")."""
    parser.add_argument("--seed", type=seed_type, default=0,
                        help=f"seed of {what} (default 0; same seed, same result)")


def add_workers_argument(parser: argparse.ArgumentParser) -> None:
    """--workers N: local worker processes (0 = this process)."""
    parser.add_argument("--workers", type=count_type(0), default=None,
                        help="local worker processes (default and at most: the CPUs this "
                             "process may use; 0 = run in this process)")


#: a dask.distributed scheduler address: [protocol://]host:port (host a name, IPv4 or [IPv6])
SCHEDULER_ADDRESS = re.compile(r"^([a-z]+://)?[\w.\-]+:\d{1,5}$"
                               r"|^([a-z]+://)?\[[0-9a-fA-F:]+\]:\d{1,5}$")


def scheduler_problems(args: argparse.Namespace) -> list[str]:
    """Problems of ``--scheduler`` / ``--workers`` of a command that runs sweep points (sweep,
    optimize): both given, an address that is not ``[protocol://]HOST:PORT``, or no
    dask.distributed to reach it.  Empty when ``--scheduler`` is not given."""
    problems = []
    if args.scheduler is not None and args.workers is not None:
        problems.append("--workers and --scheduler exclude each other (a cluster has its own "
                        "workers)")
    if args.scheduler is not None:
        if not SCHEDULER_ADDRESS.match(args.scheduler):
            problems.append(f"--scheduler {args.scheduler!r}: not a scheduler address; expected "
                            "[tcp://]HOST:PORT, e.g. tcp://10.0.0.5:8786")
        import importlib.util

        if importlib.util.find_spec("distributed") is None:
            problems.append("--scheduler needs dask.distributed, which is not installed: pip "
                            "install 'wetclutch[cluster]'")
    return problems


def add_out_argument(parser: argparse.ArgumentParser, metavar: str, help: str,
                     flag: str = "--out", required: bool = False) -> None:
    """A result file or folder flag (``--out`` unless ``flag`` says otherwise)."""
    parser.add_argument(flag, metavar=metavar, default=None, required=required, help=help)


def add_force_argument(parser: argparse.ArgumentParser, what: str = "--out",
                       note: str | None = None) -> None:
    """--force: overwrite an existing ``what`` (``note``: what else allows it)."""
    parser.add_argument("--force", action="store_true",
                        help=f"overwrite an existing {what} (without it an existing file is "
                             f"refused{'; ' + note if note else ''})")


def add_resume_argument(parser: argparse.ArgumentParser, help: str) -> None:
    """--resume: complete an interrupted result file."""
    parser.add_argument("--resume", action="store_true", help=help)


def add_solver_arguments(parser: argparse.ArgumentParser, per_point: bool = False) -> None:
    """--rtol and --max-steps (``per_point``: the budget of each point of a sweep)."""
    parser.add_argument("--rtol", type=positive_float, default=None,
                        help="relative tolerance of the solver (default 1e-4, at most 1e-2)")
    if per_point:
        text = ("step budget of one point; a --t-end that needs more is refused before the "
                "sweep, a point that needs more is recorded as failed (default 5000000)")
    else:
        text = ("step budget of the run (default 5000000); a --t-end that needs more is "
                "refused before the run")
    parser.add_argument("--max-steps", type=count_type(1, MAX_STEPS_LIMIT), default=None,
                        help=text)


def add_t_end_argument(parser: argparse.ArgumentParser, default: float | None,
                       help: str) -> None:
    """--t-end SECONDS."""
    parser.add_argument("--t-end", type=t_end_type, default=default, help=help)


def add_progress_argument(parser: argparse.ArgumentParser, help: str = "no progress bar") -> None:
    """--no-progress."""
    parser.add_argument("--no-progress", action="store_true", help=help)


def add_json_argument(parser: argparse.ArgumentParser, help: str) -> None:
    """--json."""
    parser.add_argument("--json", action="store_true", help=help)


def parameters_and_problems(args: argparse.Namespace):
    """Parameters from --params and --set, and every problem of both (nothing raised)."""
    from wetclutch_core.parameters import ParameterError, load_parameters, parse_assignment

    problems: list[str] = []
    changes = {}
    for text in args.set:
        try:
            name, value = parse_assignment(text)
            if name in changes:
                problems.append(f"--set {name}: given more than once ({name}="
                                f"{changes[name]!r} and {name}={value!r}); give it once")
            changes[name] = value
        except ParameterError as exc:
            problems += [f"--set {p}" for p in exc.problems]
    try:
        params = load_parameters(args.params)
    except ParameterError as exc:
        return None, problems + parameter_file_problems(exc)
    if problems:
        return None, problems
    try:
        return (params.replace(**changes) if changes else params), []
    except ParameterError as exc:
        return None, [f"--set: {p}" for p in exc.problems]


def parameter_file_problems(exc, flag: str = "--params") -> list[str]:
    """The problems of a ParameterError from loading --params, each naming the file that has
    it (the --params file itself, or a base it inherits)."""
    where = f"{exc.origin}: " if exc.origin != "parameters" else ""
    return [f"{flag}: {where}{p}" for p in exc.problems]


def load_parameters_from_args(args: argparse.Namespace):
    """Parameters from --params and --set (raises CliError with every problem)."""
    params, problems = parameters_and_problems(args)
    raise_problems(problems, "parameters")
    return params


def add_operating_point_arguments(parser: argparse.ArgumentParser,
                                  envelope: bool = False) -> None:
    """One flag per operating-point input of ``interface.INPUTS`` (display units), and
    --t-end; ``envelope``: each help also states the accepted range."""
    from wetclutch_core.interface import operating_point_inputs
    from wetclutch_core.scenarios import PAPER_T_END

    for var in operating_point_inputs():
        accepted = f"; accepted {display_range(var)}" if envelope else ""
        parser.add_argument("--" + var.display_name.replace("_", "-"), type=input_type(var),
                            default=None, dest=var.display_name,
                            help=f"{var.display_help} (default: the set's "
                                 f"{var.nominal_field}{accepted})")
    parser.add_argument("--t-end", type=t_end_type, default=PAPER_T_END,
                        help=f"simulated time [s] (default: {PAPER_T_END:g})")


def _first_existing(path: Path) -> Path:
    for candidate in [path, *path.parents]:
        if candidate.exists():
            return candidate
    return Path(".")


def _cannot_write_in(folder: Path) -> str | None:
    """Why no file can be created in ``folder`` (a probe file is made and removed), or None."""
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        return exc.strerror or type(exc).__name__
    return None


def output_file_problems(path: str | None, flag: str,
                         suffixes: Iterable[str] | None = None,
                         writer: str = "a sweep") -> list[str]:
    """Why ``path`` cannot become the result file of ``flag`` (empty list: it can), checked
    before any work: an empty name, an existing folder, a missing or unwritable folder, an
    existing file that is not a regular file (a FIFO), a file that a running sweep holds
    (``writer`` names it), or (with ``suffixes``) an extension not in the list.  Missing
    folders are not created: a typo in a path should not silently make a tree of folders."""
    if path is None:
        return []
    if not path.strip():
        return [f"{flag} {path!r}: empty file name"]
    target = Path(path)
    problems = []
    if suffixes is not None and not target.is_dir():
        allowed = sorted(suffixes)
        if target.suffix.lower().lstrip(".") not in allowed:
            problems.append(f"{flag} {path!r}: unsupported format "
                            f"{target.suffix or '(no extension)'!r}; use one of "
                            + ", ".join("." + s for s in allowed))
    if target.is_dir():
        return problems + [f"{flag} {path!r} is a folder; give a file name"]
    folder = target.parent
    existing = _first_existing(folder)
    if existing != folder and existing.resolve() != folder.resolve():
        if existing.is_dir():
            problems.append(f"{flag} {path!r}: folder {str(folder)!r} does not exist (create "
                            "it first)")
        else:
            problems.append(f"{flag} {path!r}: {str(existing)!r} is a file, not a folder")
        return problems
    if not folder.is_dir():
        return problems + [f"{flag} {path!r}: {str(folder)!r} is a file, not a folder"]
    why = _cannot_write_in(folder)
    if why:
        problems.append(f"{flag} {path!r}: cannot create a file in {str(folder) or '.'!r} "
                        f"({why})")
    elif target.exists() and not target.is_file():
        # a FIFO, socket or device: replacing it with a result file is never what was meant
        problems.append(f"{flag} {path!r} is {_file_kind(target)}, not a regular file; give "
                        "the name of a regular file")
    elif target.exists() and not os.access(target, os.W_OK):
        problems.append(f"{flag} {path!r}: the existing file is not writable")
    problems += locked_output_problems(path, flag, writer)
    return problems


def _file_kind(path: Path) -> str:
    import stat

    mode = path.stat().st_mode
    return ("a FIFO" if stat.S_ISFIFO(mode) else "a socket" if stat.S_ISSOCK(mode)
            else "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) else "a special file")


def locked_output_problems(path: str, flag: str, writer: str = "a sweep") -> list[str]:
    """``path`` being written by a running sweep (which holds ``path.lock``): any command
    writing it would see its file replaced by the sweep's next checkpoint."""
    from wetclutch_core.studies.sweep.store import ResultLock, lock_path

    holder = ResultLock.holder(path)
    if holder is None:
        return []
    return [f"{flag} {path!r} is being written by {writer} (process {holder} holds the lock "
            f"{str(lock_path(path))!r}); wait for it to finish, or choose another file"]


def existing_file_problems(paths: Iterable[tuple[str, str | None]], force: bool,
                           hint: str = "--force") -> list[str]:
    """(flag, path) pairs naming an existing file that only ``force`` may replace."""
    if force:
        return []
    return [f"{flag} {path!r} exists; add {hint} to overwrite it, or choose another file"
            for flag, path in paths if path and path.strip() and Path(path).exists()
            and not Path(path).is_dir()]


def output_folder_problems(path: str | None, flag: str) -> list[str]:
    """Why ``path`` cannot be (or be created as) an output folder; empty list if it can."""
    if path is None:
        return []
    if not path.strip():
        return [f"{flag} {path!r}: empty folder name"]
    target = Path(path)
    existing = _first_existing(target)
    if not existing.is_dir():
        what = "is a file" if existing == target else f"is inside {str(existing)!r}, a file"
        return [f"{flag} {path!r} {what}, not a folder"]
    why = _cannot_write_in(existing)
    if why:
        return [f"{flag} {path!r}: cannot write in {str(existing)!r} ({why})"]
    return []


def same_path_problems(**paths: str | None) -> list[str]:
    """Two flags naming the same output file (``same_path_problems(out=a, plot=b)``)."""
    problems = []
    seen: dict[Path, str] = {}
    for flag, path in paths.items():
        if not path or not path.strip():
            continue
        key = Path(path).resolve()
        name = "--" + flag.replace("_", "-")
        if key in seen:
            problems.append(f"{seen[key]} and {name} name the same file {path!r}")
        else:
            seen[key] = name
    return problems


def check_output_file(path: str, flag: str, suffixes: Iterable[str] | None = None) -> None:
    """Raise CliError with every problem of :func:`output_file_problems`."""
    problems = output_file_problems(path, flag, suffixes)
    if problems:
        raise CliError("; ".join(problems))


#: bytes recorded per solver step beyond the state and outputs' own 8 bytes per value: the
#: recording buffers grow by doubling (up to 2x), then are copied once (solver.simulate)
RECORD_COPIES = 3


def available_memory_bytes() -> float:
    """What this process may still allocate: the smallest of the machine's MemAvailable
    (/proc/meminfo; 8 GiB if unknown), the process's own limits less what it already uses
    (``ulimit -v``: RLIMIT_AS against its VmSize; RLIMIT_DATA against VmData) and its
    cgroup's ``memory.max`` less ``memory.current`` (a container's limit)."""
    available = _proc_kib("/proc/meminfo", "MemAvailable") or 8 * 2**30
    try:
        import resource

        for limit, used_field in ((resource.RLIMIT_AS, "VmSize"),
                                  (resource.RLIMIT_DATA, "VmData")):
            soft = resource.getrlimit(limit)[0]
            if soft != resource.RLIM_INFINITY and soft > 0:
                used = _proc_kib("/proc/self/status", used_field) or 0.0
                available = min(available, max(0.0, soft - used))
    except (ImportError, OSError, ValueError):
        pass
    cgroup_max = _read_number("/sys/fs/cgroup/memory.max")
    if cgroup_max is not None:
        used = _read_number("/sys/fs/cgroup/memory.current") or 0.0
        available = min(available, max(0.0, cgroup_max - used))
    return float(available)


def _proc_kib(path: str, field: str) -> float | None:
    """``field`` of a /proc file in kB lines (``MemAvailable:  123 kB``), in bytes."""
    try:
        with open(path, encoding="ascii") as fh:
            for line in fh:
                if line.startswith(field + ":"):
                    return float(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def _read_number(path: str) -> float | None:
    """A file holding one number (cgroup v2 files; ``max`` means no limit: None)."""
    try:
        text = Path(path).read_text(encoding="ascii").strip()
        return float(text) if text and text != "max" else None
    except (OSError, ValueError):
        return None


def run_budget_problems(params, t_end: float, options, processes: int = 1,
                        flag: str = "--t-end", output_interval: float | None = None
                        ) -> list[str]:
    """Refuse, before it starts, a run that cannot fit its step or memory budget.

    The solver never steps further than ``h_max`` (solver.SolverOptions) and records every
    step, so a run of ``t_end`` takes at least ``t_end / h_max`` steps and keeps each step's
    time, state, inputs and outputs (about ``RECORD_COPIES`` copies, 8 bytes per value).
    The budget: ``options.max_steps`` steps, and half of the available memory over all
    ``processes`` running at once.  With ``output_interval`` [s] only ``t_end /
    output_interval`` samples are recorded.
    """
    from wetclutch_core.model import StateLayout, output_names
    from wetclutch_core.solver import N_INPUTS

    if params is None or not isinstance(t_end, float) or not math.isfinite(t_end):
        return []
    steps = t_end / options.h_max
    # with an output interval only its samples (and the schedule's few breakpoints) are kept
    recorded = steps if output_interval is None else t_end / output_interval + 8
    width = 1 + StateLayout(params.n_pairs).size + N_INPUTS
    per_step = 8.0 * (RECORD_COPIES * width + len(output_names(params.n_pairs)))
    need = recorded * per_step * processes
    budget = 0.5 * available_memory_bytes()
    problems = []
    if steps > options.max_steps:
        problems.append(f"{flag} {t_end:g}: needs at least {steps:.3g} solver steps (one per "
                        f"h_max = {options.h_max:g} s at most), more than the step budget "
                        f"{options.max_steps:g} (--max-steps)")
    if need > budget:
        problems.append(f"{flag} {t_end:g}: "
                        + ("recording every step" if output_interval is None else
                           "recording every --output-interval") + " needs at least "
                        f"{need / 1e9:.3g} GB" + (f" ({processes} processes)" if processes > 1
                                                  else "")
                        + f", more than half of the available memory ({budget / 1e9:.3g} GB); "
                        "use a shorter --t-end" + (" or a larger --output-interval" if
                                                   output_interval is not None else ""))
    return problems


def figure_formats() -> list[str]:
    """File extensions matplotlib can write (png, pdf, svg, ...)."""
    from matplotlib.backend_bases import FigureCanvasBase

    return list(FigureCanvasBase.get_supported_filetypes())


def scenario_from_args(args: argparse.Namespace, params):
    """The paper's scenario at the flags' operating point (each converted to SI once, here;
    an absent flag takes the set's nominal SI value).  Envelope warnings go to stderr."""
    import sys

    from wetclutch_core.interface import operating_point_inputs
    from wetclutch_core.scenarios import paper_scenario_si

    si, display = {}, {}
    for var in operating_point_inputs():
        given = getattr(args, var.display_name, None)
        si[var.name] = var.nominal(params) if given is None else var.to_si(given)
        display[var.display_name] = var.to_display(si[var.name]) if given is None else given
    scenario = paper_scenario_si(si["omega_in"], si["p_control"], si["T_oil"], args.t_end,
                                 display=display)
    for text in scenario.envelope_warnings():
        print(f"wetclutch: warning: {text}", file=sys.stderr)
    return scenario


def params_label(args: argparse.Namespace) -> str:
    from wetclutch_core.parameters import default_parameter_set_name

    label = args.params or default_parameter_set_name()
    return label + ("".join(f" {s}" for s in args.set) if args.set else "")


