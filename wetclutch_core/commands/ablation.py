"""``python -m wetclutch_core.commands.ablation``: the ablation table of a parameter set
(studies/ablation.py) as JSON for docs/VALIDATION.md's section 12, and as markdown on stdout."""

from __future__ import annotations

import argparse

from wetclutch_core.parameters import load_parameters
from wetclutch_core.studies.ablation import ablation_section, ablation_table, save


def main(argv: list[str] | None = None) -> int:
    """Compute the table, write it (``--out``), print the section."""
    parser = argparse.ArgumentParser(prog="python -m wetclutch_core.commands.ablation",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--params", default=None, help="parameter set (default: the default)")
    parser.add_argument("--out", default="docs/discrimination/ablation.json",
                        help="where the table goes (JSON; `wetclutch reproduce --report` "
                             "renders it; default %(default)s)")
    args = parser.parse_args(argv)
    try:
        params = load_parameters(args.params)
    except ValueError as exc:  # ParameterError: every problem of the set, named
        parser.error(str(exc))
    rows = ablation_table(params, progress=lambda label: print(f"  {label} ...", flush=True))
    save(rows, args.out)
    print("\n".join(ablation_section(rows)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
