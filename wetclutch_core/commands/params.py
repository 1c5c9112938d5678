"""``wetclutch params``: the parameters of a set with units and sources."""

from __future__ import annotations

import argparse
import json

from wetclutch_core.commands.args import add_parameter_arguments, load_parameters_from_args


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_parameter_arguments(parser)
    parser.add_argument("--list", action="store_true", help="list the shipped parameter sets")
    parser.add_argument("--json", action="store_true", help="print the values as JSON")


def run(args: argparse.Namespace) -> int:
    """List the parameters of a set (default: the default set): name, value in SI units, unit,
    description and source (paper Table 1, a MODEL.md section, or [assumed]); --list names the
    shipped sets, --json prints the values."""
    from wetclutch_core.parameters import available_parameter_sets, fields_info

    if args.list:
        for name in available_parameter_sets():
            print(name)
        return 0
    params = load_parameters_from_args(args)
    if args.json:
        print(json.dumps(params.to_dict()))
        return 0
    for f in fields_info():
        md = f.metadata
        print(f"{f.name:24s} {getattr(params, f.name)!s:>24} {md['unit']:8s} "
              f"{md['description']}  [{md['source']}]")
    return 0
