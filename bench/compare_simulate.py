"""Bit-identical check of ``wetclutch simulate --out`` across a refactoring.

Runs the paper scenario at three operating points (888 / 1688 / 2488 rpm) on two parameter sets
(paper_calibrated, paper_reproduction) and writes every solver step to CSV.  ``--record DIR``
writes the reference CSVs (run it on the commit before the change); ``--compare DIR`` runs the
same six cases on the working tree and compares every column of every step as text (the CSV
holds repr-exact floats), printing the first difference of each case.  Exit status 1 when any
case differs.

Run: ``python bench/compare_simulate.py --record /tmp/base`` (old commit), then
``python bench/compare_simulate.py --compare /tmp/base`` (new tree).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

SETS = ("paper_calibrated", "paper_reproduction")
RPMS = (888, 1688, 2488)


def cases() -> list[tuple[str, int]]:
    return [(s, r) for s in SETS for r in RPMS]


def run_case(parameter_set: str, rpm: int, out: Path) -> None:
    """One ``wetclutch simulate`` run writing its time series to ``out``."""
    subprocess.run([sys.executable, "-m", "wetclutch_core.cli", "simulate", "--params",
                    parameter_set, "--rpm", str(rpm), "--out", str(out)],
                   check=True, stdout=subprocess.DEVNULL)


def first_difference(a: Path, b: Path) -> str:
    """'' when the files hold the same lines, else where and how they first differ."""
    la = a.read_text().splitlines()
    lb = b.read_text().splitlines()
    if la[0] != lb[0]:
        return f"columns differ: {la[0][:120]} vs {lb[0][:120]}"
    if len(la) != len(lb):
        return f"{len(la) - 1} vs {len(lb) - 1} steps"
    names = la[0].split(",")
    for i, (x, y) in enumerate(zip(la, lb, strict=True)):
        if x != y:
            for name, u, v in zip(names, x.split(","), y.split(","), strict=True):
                if u != v:
                    return f"step {i - 1}, column {name}: {u} vs {v}"
    return ""


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--record", metavar="DIR", help="write the reference CSVs here")
    group.add_argument("--compare", metavar="DIR", help="compare against the CSVs here")
    args = parser.parse_args()
    if args.record:
        folder = Path(args.record)
        folder.mkdir(parents=True, exist_ok=True)
        for s, r in cases():
            run_case(s, r, folder / f"{s}_{r}.csv")
            print(f"recorded {s} at {r} rpm")
        return 0
    reference = Path(args.compare)
    failed = 0
    with tempfile.TemporaryDirectory() as tmp:
        for s, r in cases():
            new = Path(tmp) / f"{s}_{r}.csv"
            run_case(s, r, new)
            diff = first_difference(reference / f"{s}_{r}.csv", new)
            steps = len(new.read_text().splitlines()) - 1
            print(f"{s} {r} rpm: " + (f"DIFFERS: {diff}" if diff else
                                      f"identical ({steps} steps, every column)"))
            failed += bool(diff)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
