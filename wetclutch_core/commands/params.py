"""``wetclutch params``: the parameters of a set with units and the source of each value."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from wetclutch_core.commands.args import (
    add_parameter_arguments,
    argument_problems,
    output_file_problems,
    parameters_and_problems,
    raise_problems,
)

#: cli.main leaves the checking of every flag to :func:`run` (one message for all problems)
VALIDATES_ALL_ARGUMENTS = True


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_parameter_arguments(parser)
    parser.add_argument("--list", action="store_true", help="list the shipped parameter sets")
    parser.add_argument("--json", action="store_true", help="print the values as JSON")
    parser.add_argument("--export", metavar="FILE.toml", default=None,
                        help="write the full set (with --set applied) as a TOML file that "
                             "any command reads with --params FILE")
    parser.add_argument("--force", action="store_true", help="overwrite an existing --export")


def run(args: argparse.Namespace) -> int:
    """List the parameters of a set (default: the default set) under a header naming the
    set: name, value in SI units, unit, description and where the value comes from (paper
    Table 1, a MODEL.md section, [assumed], the calibration that fitted it, the inheriting
    file or --set that changed it; changed values are marked *).  --list names the shipped
    sets, --json prints the values, --export writes them as a complete TOML set."""
    from wetclutch_core.parameters import (
        available_parameter_sets,
        default_parameter_set_name,
        fields_info,
        parameter_sources,
    )

    problems = argument_problems(args)
    if args.export is not None:
        problems += output_file_problems(args.export, "--export", ["toml"])
        if args.export.strip() and Path(args.export).is_file() and not args.force:
            problems.append(f"--export {args.export!r} exists; add --force to overwrite it")
    if args.list:
        raise_problems(problems, "wetclutch params")
        for name in available_parameter_sets():
            print(name)
        return 0
    params, bad = parameters_and_problems(args)
    raise_problems(problems + bad, "wetclutch params")
    label = args.params or default_parameter_set_name()
    sources = parameter_sources(args.params)
    overridden = {text.split("=", 1)[0].strip() for text in args.set}
    for name in overridden:
        sources[name] = f"--set {name}={getattr(params, name)!r}"
    if args.export is not None:
        export(params, label, args.set, sources, args.export)
        print(f"wetclutch params: {label} -> {args.export}")
        return 0
    if args.json:
        print(json.dumps(params.to_dict()))
        return 0
    documented = {f.name: f.metadata["source"] for f in fields_info()}
    changed = [n for n in sources if sources[n] != documented[n]]
    print(f"# parameter set {label}" + (" with " + " ".join(args.set) if args.set else "")
          + f": {len(sources)} values, {len(changed)} not at their documented default "
          "(marked *)")
    for line in parameter_table(params, fields_info(), changed, sources):
        print(line)
    return 0


def parameter_table(params, fields, changed, sources: dict[str, str]) -> list[str]:
    """One aligned line per field: mark, name, value, unit, description [source]; every
    column as wide as its longest entry, so long names and values never shift the others."""
    cells = [("*" if f.name in changed else " ", f.name, str(getattr(params, f.name)),
              f.metadata["unit"], f"{f.metadata['description']}  [{sources[f.name]}]")
             for f in fields]
    name_w = max((len(c[1]) for c in cells), default=0)
    value_w = max((len(c[2]) for c in cells), default=0)
    unit_w = max((len(c[3]) for c in cells), default=0)
    return [f"{mark} {name:{name_w}s} {value:>{value_w}s} {unit:{unit_w}s} {text}"
            for mark, name, value, unit, text in cells]


def export(params, label: str, overrides: list[str], sources: dict[str, str],
           path: str) -> None:
    """Write ``params`` as a complete TOML set (atomically), naming where it came from."""
    import datetime

    from wetclutch_core.io import write_text_atomic
    from wetclutch_core.parameters import fields_info, to_toml

    documented = {f.name: f.metadata["source"] for f in fields_info()}
    origin = label + ("".join(f" --set {s}" for s in overrides) if overrides else "")
    header = (f"Parameter set exported by `wetclutch params --export` on "
              f"{datetime.date.today().isoformat()} from {origin}.\n"
              "Every field is listed; for a file that changes only a few values, write\n"
              'base = "paper_table1" at the top and list those values under [parameters].')
    meta = {"name": Path(path).stem, "source": f"export of {origin}",
            # every value not at its documented source, so that reading the file back
            # (parameter_sources) still says where it came from and marks it *
            "value_sources": [f"{n}: {sources[n]}" for n in sorted(sources)
                              if sources[n] != documented[n]]}
    write_text_atomic(path, to_toml(params, meta, header))

