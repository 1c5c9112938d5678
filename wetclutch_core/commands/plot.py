"""``wetclutch plot RESULT``: draw a time series written by ``wetclutch simulate --out``.

Without ``--columns``: the paper's Figure 3 panels (speeds and pressure, torques, axial
displacements, gaps), as ``simulate --plot`` draws them.  With ``--columns a,b``: one panel
per column against time, in the display units of Figure 3 (mm, rpm, MPa, degC) labelled
with the unit.  fmpy's CSV of the project's FMU (quoted names, Booleans ``True`` / ``False``)
is read too.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from wetclutch_core.commands.args import (
    CliError,
    add_force_argument,
    argument_problems,
    figure_formats,
    output_file_problems,
    raise_problems,
)

#: cli.main leaves the checking of every flag to :func:`run` (one message for all problems)
VALIDATES_ALL_ARGUMENTS = True

#: "gap[1] [m]" -> ("gap[1]", "m"); a header without a unit is kept whole
_HEADER = re.compile(r"^(?P<name>.*?) \[(?P<unit>[^\[\]]*)\]$")


class SeriesFile:
    """A time series file read back: ``times``, ``series[name]`` and ``units[name]`` by the
    FMU variable names of the file (``gap[1]``), and what :func:`plot_figure3` reads."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.series, self.units = _read(self.path)
        if "time" not in self.series:
            raise CliError(f"{str(self.path)!r} has no time column: not a `wetclutch "
                           "simulate --out` file")
        self.times = self.series["time"]
        gaps = [n for n in self.series if re.fullmatch(r"gap\[\d+\]", n)]
        self.params = SimpleNamespace(n_pairs=max(len(gaps) - 1, 0))
        self.scenario = SimpleNamespace(label=self.path.name)
        from wetclutch_core.interface import output_variable_names

        # the result's own column names (gap_1) -> the file's (gap[1]), for plot_figure3
        self._names = output_variable_names(self.params.n_pairs)

    def __getitem__(self, column: str) -> np.ndarray:
        name = self._names.get(column, column)
        if name not in self.series:
            raise KeyError(column)
        return self.series[name]

    def gaps(self) -> np.ndarray:
        return np.column_stack([self.series[f"gap[{i}]"]
                                for i in range(self.params.n_pairs + 1)])


def _read(path: Path) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """Numeric columns and units of a series file: ``simulate --out``'s (``NAME [UNIT]``
    headers, Parquet field metadata) or fmpy's CSV (quoted names, Booleans ``True`` /
    ``False`` read as 1 / 0, units from the FMU's variable list).  Columns that are not
    numbers (Parquet lists, structs, text) are left out."""
    if path.suffix.lower() == ".parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pq.read_table(path)
        numeric = [f for f in table.schema if pa.types.is_integer(f.type)
                   or pa.types.is_floating(f.type) or pa.types.is_boolean(f.type)]
        units = {f.name: (f.metadata or {}).get(b"unit", b"").decode() for f in numeric}
        series = {f.name: np.asarray(table.column(f.name).to_numpy(zero_copy_only=False),
                                     dtype=float) for f in numeric}
        return series, _with_known_units(series, units)
    import csv

    with open(path, encoding="utf-8", newline="") as fh:
        header = next(csv.reader(fh), None) or []
    names, units = [], {}
    for text in header:
        match = _HEADER.match(text.strip())
        name = match["name"] if match else text.strip()
        names.append(name)
        units[name] = match["unit"] if match else ""
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except ValueError:  # Booleans (fmpy writes True / False) or quoted cells
        data = _read_cells(path)
    if data.size and data.shape[1] != len(names):
        raise ValueError(f"{data.shape[1]} values per row, {len(names)} in the header")
    data = data.reshape(-1, len(names))
    series = {n: data[:, i] for i, n in enumerate(names)}
    return series, _with_known_units(series, units)


_BOOLEANS = {"true": 1.0, "false": 0.0}


def _read_cells(path: Path) -> np.ndarray:
    """The rows of a CSV cell by cell: numbers, and True / False as 1 / 0."""
    import csv

    rows = []
    with open(path, encoding="utf-8", newline="") as fh:
        reader = csv.reader(fh)
        next(reader, None)
        for line in reader:
            if not line:
                continue
            try:
                rows.append([_BOOLEANS[c.strip().lower()] if c.strip().lower() in _BOOLEANS
                             else float(c) for c in line])
            except ValueError:
                raise ValueError(f"line {reader.line_num}: a cell that is neither a number "
                                 "nor True/False") from None
    if len({len(r) for r in rows}) > 1:
        raise ValueError("the rows have different numbers of values")
    return np.array(rows, dtype=float)


def _with_known_units(series: dict, units: dict[str, str]) -> dict[str, str]:
    """A column without a unit in the file (fmpy's CSV) takes the FMU variable's unit."""
    from wetclutch_core.interface import output_units, output_variable_names

    gaps = [n for n in series if re.fullmatch(r"gap\[\d+\]", n)]
    n_pairs = max(len(gaps) - 1, 1)
    known = {output_variable_names(n_pairs).get(c, c): u
             for c, u in output_units(n_pairs).items()}
    known["time"] = "s"
    return {n: units.get(n) or known.get(n, "") for n in series}


#: panels of --columns at most (a figure of more is unreadable, and 4000 took minutes)
MAX_COLUMNS = 24


def display_series(values: np.ndarray, unit: str) -> tuple[np.ndarray, str]:
    """Values in the display unit Figure 3 uses for their SI unit (m -> mm, rad/s -> rpm,
    Pa -> MPa, K -> degC); other units unchanged."""
    from wetclutch_core.units import display_units_of

    shown = display_units_of(unit)
    if not shown:
        return values, unit
    return shown[0].from_si(values), shown[0].name


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``wetclutch plot``."""
    parser.add_argument("result", metavar="RESULT",
                        help="a time series of `wetclutch simulate --out` (.csv or .parquet)")
    parser.add_argument("--columns", metavar="A,B", default=None,
                        help="draw these columns against time, one panel each (names as in "
                             "the file: torque, gap[1], ...); default: the Figure 3 panels")
    parser.add_argument("--out", metavar="figure.png", default=None,
                        help="the image (.png, .pdf, .svg ...; default: RESULT with .png)")
    add_force_argument(parser, "--out")


def run(args: argparse.Namespace) -> int:
    """Draw an existing result file: the paper's Figure 3 panels, or chosen columns."""
    problems = argument_problems(args)
    columns = ([c.strip() for c in args.columns.split(",") if c.strip()]
               if args.columns is not None else None)
    if columns is not None and len(columns) > MAX_COLUMNS:
        problems.append(f"--columns: {len(columns)} names, more than the {MAX_COLUMNS} panels "
                        "one figure can show; draw them in several figures")
    source = Path(args.result)
    if not source.is_file():
        problems.append(f"RESULT {args.result!r}: no such file")
    out = args.out or str(source.with_suffix(".png"))
    problems += output_file_problems(out, "--out", figure_formats())
    if Path(out).is_file() and not args.force:
        problems.append(f"--out {out!r} exists; add --force to overwrite it")
    raise_problems(problems, "wetclutch plot")
    try:
        series = SeriesFile(source)
    except (OSError, ValueError, TypeError, KeyError, ImportError) as exc:
        raise CliError(f"cannot read {args.result!r}: {exc}") from None
    if columns is not None:
        from wetclutch_core.parameters import capped

        unknown = [c for c in columns if c not in series.series]
        if unknown or not columns:
            raise CliError(f"--columns: {', '.join(capped(unknown, 10)) or '(none given)'} "
                           f"not among the numeric columns of {args.result!r}; it has: "
                           f"{', '.join(capped(list(series.series), 40))}")
        plot_columns(series, columns, out)
    else:
        from wetclutch_core.studies.plotting import plot_figure3

        try:
            plot_figure3(series, out)
        except KeyError as exc:
            raise CliError(f"{args.result!r} lacks the column {exc} of the Figure 3 panels; "
                           "choose --columns") from None
    print(f"wetclutch plot: {args.result} -> {out}")
    return 0


def plot_columns(series: SeriesFile, columns: list[str], path: str) -> None:
    """One panel per column against time, sharing the time axis."""
    from wetclutch_core.studies.plotting import pyplot, save_figure_atomic

    plt = pyplot()
    fig, axes = plt.subplots(len(columns), 1, figsize=(9, 2.6 * len(columns)), sharex=True,
                             squeeze=False)
    for ax, name in zip(axes[:, 0], columns, strict=True):
        values, unit = display_series(series.series[name], series.units.get(name, ""))
        ax.plot(series.times, values, lw=1.2)
        ax.set_ylabel(f"{name} [{unit}]" if unit else name)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(f"wetclutch: {series.path.name}")
    fig.tight_layout()
    save_figure_atomic(fig, path)
    plt.close(fig)
