"""``wetclutch plot RESULT``: draw a time series written by ``wetclutch simulate --out``.

Without ``--columns``: the paper's Figure 3 panels (speeds and pressure, torques, axial
displacements, gaps), as ``simulate --plot`` draws them.  With ``--columns a,b``: one panel
per column against time, labelled with the unit from the file.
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
    if path.suffix.lower() == ".parquet":
        import pyarrow.parquet as pq

        table = pq.read_table(path)
        units = {f.name: (f.metadata or {}).get(b"unit", b"").decode() for f in table.schema}
        return {n: table.column(n).to_numpy() for n in table.column_names}, units
    with open(path, encoding="utf-8") as fh:
        header = fh.readline().rstrip("\n").split(",")
    names, units = [], {}
    for text in header:
        match = _HEADER.match(text)
        name = match["name"] if match else text
        names.append(name)
        units[name] = match["unit"] if match else ""
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    if data.shape[1] != len(names):
        raise ValueError(f"{data.shape[1]} values per row, {len(names)} in the header")
    return {n: data[:, i] for i, n in enumerate(names)}, units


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
    except (OSError, ValueError, KeyError) as exc:
        raise CliError(f"cannot read {args.result!r}: {exc}") from None
    if args.columns:
        columns = [c.strip() for c in args.columns.split(",") if c.strip()]
        unknown = [c for c in columns if c not in series.series]
        if unknown or not columns:
            raise CliError(f"--columns: {', '.join(unknown) or '(none given)'} not in "
                           f"{args.result!r}; it has: {', '.join(series.series)}")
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
        ax.plot(series.times, series.series[name], lw=1.2)
        unit = series.units.get(name, "")
        ax.set_ylabel(f"{name} [{unit}]" if unit else name)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(f"wetclutch: {series.path.name}")
    fig.tight_layout()
    save_figure_atomic(fig, path)
    plt.close(fig)
