"""Command line: ``wetclutch simulate | params | ...`` (display units at this edge only).

Each subcommand is a module of :mod:`wetclutch_core.commands` (calibrate and discriminate:
still their study's module) exposing ``add_arguments(parser)`` and ``run(args) -> int``;
the work is a plain function of the studies with typed arguments.  This file only lists
them.
"""

from __future__ import annotations

import argparse
import importlib
import os
import re
import sys

from wetclutch_core.commands.args import CliError

#: name -> (module holding ``add_arguments`` and ``run``, one-line help).  A command's module
#: is imported when the parser is built; heavy imports (fmpy, dask, SALib) live in ``run``.
COMMANDS: dict[str, tuple[str, str]] = {
    "simulate": ("wetclutch_core.commands.simulate",
                 "run the paper's scenario at one operating point"),
    "params": ("wetclutch_core.commands.params",
               "list the parameters of a set with units and sources"),
    "plot": ("wetclutch_core.commands.plot",
             "draw a result file of `simulate --out` (Figure 3 panels or chosen columns)"),
    "calibrate": ("wetclutch_core.commands.calibrate", "fit the assumed parameters to Table 2"),
    "discriminate": ("wetclutch_core.commands.discriminate",
                     "fit and compare the MODEL.md 11 sub-model variants (Table 2 only)"),
    "reproduce": ("wetclutch_core.commands.reproduce", "reproduce the paper's sweeps and figures"),
    "sweep": ("wetclutch_core.commands.sweep",
              "operating-condition / parameter sweeps (local or Dask)"),
    "sensitivity": ("wetclutch_core.commands.sensitivity",
                    "Sobol sensitivity indices of the metrics"),
    "cosim": ("wetclutch_core.commands.cosim",
              "co-simulate the SSP (clutch FMU + compliant driveline FMU)"),
    "build-fmu": ("wetclutch_core.commands.build_fmu",
                  "build the FMUs and the .ssp (self-contained: any Linux x86_64 host)"),
    "optimize": ("wetclutch_core.commands.optimize",
                 "design the control-pressure profile (fastest engagement within bounds)"),
}


#: importable name -> the extra of pyproject.toml that installs it
OPTIONAL_MODULES = {"distributed": "cluster", "dask": "cluster", "SALib": "sensitivity",
                    "pyarrow": "parquet", "fmpy": "fmu", "lxml": "fmu"}


# ---------------------------------------------------------------------------------------
def _description(func) -> str:
    """A command's description: its ``run`` docstring without reST markup."""
    import inspect

    return (inspect.getdoc(func) or "").replace("``", "")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="wetclutch",
        description="Wet multi-disc clutch of a helicopter transmission (Li et al., Appl. Sci. "
                    "2024, 14, 7751): simulate the paper's engagement/disengagement scenario, "
                    "reproduce its study, sweep operating conditions. SI units inside; flags "
                    "take rpm, MPa and degC.",
        epilog="Run `wetclutch COMMAND --help` for the options of a command.")
    from wetclutch_core import __version__

    parser.add_argument("--version", action="version", version=f"wetclutch {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module_name, help_text) in COMMANDS.items():
        module = importlib.import_module(module_name)
        add, handler = module.add_arguments, module.run
        p = sub.add_parser(name, help=help_text, description=_description(handler))
        p.register("action", None, StoreOnce)  # every value flag without an explicit action
        p.register("action", "store", StoreOnce)
        add(p)
        p.set_defaults(handler=handler)
    return parser


class StoreOnce(argparse._StoreAction):
    """argparse's ``store``, which also notes a flag given twice (``--rpm 888 --rpm 999``:
    argparse keeps the last silently); the command's validation names it
    (commands.args.argument_problems)."""

    def __call__(self, parser, namespace, values, option_string=None):
        seen = namespace.__dict__.setdefault("_given_flags", set())
        if self.dest in seen:
            namespace.__dict__.setdefault("repeated_flag_problems", []).append(
                f"{option_string} given more than once (the last would win silently); give it "
                "once")
        seen.add(self.dest)
        super().__call__(parser, namespace, values, option_string)


#: a token that argparse would take for an option although it is a value: -inf, -nan, -1e9,
#: -.5 ... (argparse only recognises plain negative numbers such as -3 or -0.5)
_NEGATIVE_VALUE = re.compile(r"^-(inf|infinity|nan|\d|\.\d)", re.IGNORECASE)


def join_negative_values(parser: argparse.ArgumentParser, argv: list[str]) -> list[str]:
    """``--rpm -inf`` -> ``--rpm=-inf`` for every option that takes a value, so that a
    negative or non-finite value is refused by the value's own check with a clear message
    instead of argparse's "expected one argument"."""
    takes_value = set()
    for action in _all_actions(parser):
        if action.option_strings and action.nargs != 0:
            takes_value.update(action.option_strings)
    out: list[str] = []
    i = 0
    while i < len(argv):
        token = argv[i]
        if (token in takes_value and i + 1 < len(argv)
                and _NEGATIVE_VALUE.match(argv[i + 1])):
            out.append(f"{token}={argv[i + 1]}")
            i += 2
            continue
        out.append(token)
        i += 1
    return out


def _all_actions(parser: argparse.ArgumentParser):
    for action in parser._actions:
        yield action
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                yield from _all_actions(sub)


def main(argv: list[str] | None = None) -> int:
    """Parse, validate and run one command; user errors exit 2 with every problem named,
    Ctrl-C exits 130 without a traceback, a closed stdout (``| head``) ends quietly."""
    try:
        return _main(argv)
    except KeyboardInterrupt as exc:
        if not getattr(exc, "reported", False):  # a command may already have said what it kept
            print("wetclutch: interrupted", file=sys.stderr)
        # SIGTERM / SIGHUP turned into an orderly stop (sweep): the shell's 128 + signal
        return 128 + getattr(exc, "signum", 2)
    except MemoryError:  # past every pre-check (another process took the memory meanwhile)
        print("wetclutch: error: out of memory; the run needs more than this process may "
              "allocate (see `ulimit -v` and the free memory): use a shorter --t-end, a larger "
              "--output-interval or a smaller design", file=sys.stderr)
        return 1
    except BrokenPipeError:
        # the reader of stdout went away (`wetclutch params | head -1`): not an error;
        # stdout is pointed at /dev/null so that the interpreter's final flush stays quiet
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0


def _main(argv: list[str] | None) -> int:
    from wetclutch_core.commands.args import argument_problems, raise_problems

    parser = build_parser()
    argv = join_negative_values(parser, list(sys.argv[1:] if argv is None else argv))
    args, unknown = parser.parse_known_args(argv)
    if not getattr(args, "handler", None):
        if unknown:
            parser.error(f"unrecognized arguments: {' '.join(unknown)}")
        parser.print_help()
        return 2
    if unknown:
        args.unrecognized_arguments_problems = [
            f"unrecognized argument(s): {' '.join(unknown)} (see `wetclutch {args.command} "
            "--help`)"]
    try:
        module = sys.modules[args.handler.__module__]
        if not getattr(module, "VALIDATES_ALL_ARGUMENTS", False):
            # a command without its own validation pass: refuse the bad flags here
            raise_problems(argument_problems(args), f"wetclutch {args.command}")
        return int(args.handler(args) or 0)
    except CliError as exc:
        print(f"wetclutch: error: {exc}", file=sys.stderr)
        return 2
    except ModuleNotFoundError as exc:
        extra = OPTIONAL_MODULES.get((exc.name or "").split(".")[0])
        if extra is None:
            raise
        print(f"wetclutch: error: `wetclutch {args.command}` needs {exc.name}, which is not "
              f"installed: pip install 'wetclutch[{extra}]'", file=sys.stderr)
        return 2
    except OSError as exc:  # a result file or folder that cannot be written or read
        if isinstance(exc, BrokenPipeError):
            raise
        print(f"wetclutch: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

