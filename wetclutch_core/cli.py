"""Command line: ``wetclutch simulate | params | ...`` (display units at this edge only).

Each subcommand lives in the module that owns its work and exposes two functions,
``add_arguments(parser)`` and ``run(args) -> int``; this file only lists them.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from wetclutch_core.commands.args import CliError

#: name -> (module holding ``add_arguments`` and ``run``, one-line help).  A command's module
#: is imported when the parser is built; heavy imports (fmpy, dask, SALib) live in ``run``.
COMMANDS: dict[str, tuple[str, str]] = {
    "simulate": ("wetclutch_core.commands.simulate",
                 "run the paper's scenario at one operating point"),
    "params": ("wetclutch_core.commands.params",
               "list the parameters of a set with units and sources"),
    "calibrate": ("wetclutch_core.studies.calibration", "fit the assumed parameters to Table 2"),
    "reproduce": ("wetclutch_core.studies.reproduce", "reproduce the paper's sweeps and figures"),
    "sweep": ("wetclutch_core.studies.sweep.run",
              "operating-condition / parameter sweeps (local or Dask)"),
    "sensitivity": ("wetclutch_core.studies.sensitivity",
                    "Sobol sensitivity indices of the metrics"),
    "cosim": ("wetclutch_core.cosim.study",
              "co-simulate the SSP (clutch FMU + compliant driveline FMU)"),
}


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
        add(p)
        p.set_defaults(handler=handler)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "handler", None):
        parser.print_help()
        return 2
    try:
        return int(args.handler(args) or 0)
    except CliError as exc:
        print(f"wetclutch: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a result file or folder that cannot be written or read
        print(f"wetclutch: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("wetclutch: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

