"""The result file of a sweep: CSV or Parquet, written so that an interruption loses nothing.

Two files while a sweep runs:

- the *journal* ``<out>.partial.jsonl``: one JSON line per finished point, appended and
  flushed as each point arrives (a kill -9 loses at most the line being written, which is
  ignored on reading);
- the *result file* ``<out>`` (``.csv`` or ``.parquet``), rewritten atomically (temporary
  file in the same folder, then rename) every ``checkpoint_s`` seconds and at the end, rows
  sorted by point index.  Once the final write succeeds the journal is removed.

``resume=True`` reads both back (the result file, then any journal left by an interrupted
run) and reports which points are done, matched by their axis values
(:func:`~wetclutch_core.sweep_design.point_key`, 12 significant digits).  Rows computed with
other fixed settings (parameter set, fixed ``--set`` values, ``t_end``, solver options; all
in ``config_id``) or over other axes are refused rather than mixed in.

Floats round-trip exactly: CSV holds ``repr(float)``, Parquet float64, the journal JSON.
Columns and their types (:func:`column_types`): ``point`` int, the axes (float / int / str
after their metadata), ``status`` str, ``error`` str, the metrics float, ``settled`` bool
(empty when failed), times float, step counts int (empty when failed), ``t_end_s`` float,
``config_id`` str, ``parameter_set`` str (the set's name; ``config_id`` fingerprints its
values), ``worker`` str.  Parquet fields carry their unit as metadata (``unit``).
"""

from __future__ import annotations

import csv
import errno
import io
import json
import math
import os
import re
import stat
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from wetclutch_core.io import write_atomic
from wetclutch_core.studies.sweep.design import axis_kind, point_key
from wetclutch_core.studies.sweep.engine import METRIC_COLUMNS, STATUS_OK
from wetclutch_core.studies.sweep.metric_names import NUMERIC_METRICS, metric_unit

FORMATS = {".csv": "csv", ".parquet": "parquet", ".pq": "parquet"}

_LEADING = ("point",)
_TRAILING: dict[str, str] = {
    "status": "str", "error": "str",
    **{name: ("bool" if name == "settled" else "float") for name in METRIC_COLUMNS},
    "wall_time_s": "float", "solver_time_s": "float",
    "accepted_steps": "int", "rejected_steps": "int",
    "t_end_s": "float", "config_id": "str", "parameter_set": "str", "worker": "str",
}


class ResultFileError(ValueError):
    """An output file that cannot be written or resumed (message says what and why)."""


def output_format(path: str | os.PathLike) -> str:
    """``"csv"`` or ``"parquet"`` from the file extension (ResultFileError otherwise)."""
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        raise ResultFileError(f"--out {str(path)!r}: unknown format {suffix or '(none)'!r}; "
                              "use .csv or .parquet")
    if FORMATS[suffix] == "parquet":
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise ResultFileError("Parquet output needs pyarrow (pip install "
                                  "'wetclutch[parquet]'); or use a .csv file") from None
    return FORMATS[suffix]


def column_types(axes: Sequence[str]) -> dict[str, str]:
    """Column name -> ``"int" | "float" | "str" | "bool"``, in file order."""
    return {"point": "int", **{a: axis_kind(a) for a in axes}, **_TRAILING}


#: units of the columns that are not parameters (the display units of the operating conditions)
_UNITS = {"rpm": "rpm", "pressure_mpa": "MPa", "oil_temp_c": "degC",
          **{name: metric_unit(name) for name in NUMERIC_METRICS}, "wall_time_s": "s",
          "solver_time_s": "s", "t_end_s": "s"}


def column_units(axes: Sequence[str]) -> dict[str, str]:
    """Column -> unit for the columns that have one (a parameter axis: the field's SI unit)."""
    from wetclutch_core.parameters import fields_info

    units = {f.name: f.metadata["unit"] for f in fields_info()}
    return {c: _UNITS.get(c) or units.get(c, "") for c in column_types(axes)
            if _UNITS.get(c) or units.get(c)}


def csv_header(axes: Sequence[str]) -> list[str]:
    """The CSV header: every column's name; a parameter axis, whose name says no unit, with
    its SI unit appended as ``k_s [N/m]`` (the other names carry theirs: ``_s``, ``_mpa``)."""
    units = column_units(axes)
    return [f"{c} [{units[c]}]" if c in axes and c not in _UNITS and units.get(c) else c
            for c in column_types(axes)]


def strip_unit(header: str) -> str:
    """``"k_s [N/m]"`` -> ``"k_s"`` (a header written by :func:`csv_header`)."""
    return re.sub(r" \[[^\[\]]*\]$", "", header)


def journal_path(path: str | os.PathLike) -> Path:
    path = Path(path)
    return path.with_name(path.name + ".partial.jsonl")


def lock_path(path: str | os.PathLike) -> Path:
    path = Path(path)
    return path.with_name(path.name + ".lock")


def open_own_file(path: str | os.PathLike, flags: int, what: str) -> int:
    """``os.open`` of one of a sweep's own files (its lock or journal) that refuses what a
    sweep must never write through: a symbolic link (dangling or not: ``O_NOFOLLOW``) and
    anything that is not a regular file (a FIFO would block: opened with ``O_NONBLOCK``,
    then checked with ``fstat``).  ``O_TRUNC`` is never passed: truncate after the check.
    ResultFileError names the file, what it is and the fix; other OSErrors pass through."""
    path = Path(path)
    try:
        fd = os.open(path, flags | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC, 0o666)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise ResultFileError(f"the {what} {str(path)!r} is a symbolic link; a sweep "
                                  "writes only its own files, never through a link: remove "
                                  "it, or choose another --out") from None
        if exc.errno == errno.ENXIO:  # a FIFO opened for writing with no reader
            raise ResultFileError(_not_regular(path, what, "a FIFO")) from None
        raise
    mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(mode):
        os.close(fd)
        kind = ("a FIFO" if stat.S_ISFIFO(mode) else "a folder" if stat.S_ISDIR(mode)
                else "a socket" if stat.S_ISSOCK(mode) else "a device")
        raise ResultFileError(_not_regular(path, what, kind))
    os.set_blocking(fd, True)
    return fd


def _not_regular(path: Path, what: str, kind: str) -> str:
    return (f"the {what} {str(path)!r} is {kind}, not a regular file; a sweep writes only "
            "its own regular files: remove it, or choose another --out")


def own_file_problems(path: str | os.PathLike) -> list[str]:
    """Why the lock or the journal of result file ``path`` cannot be a sweep's own file (a
    symbolic link, a FIFO, a folder ...), checked before any work; empty list if they can."""
    problems = []
    for what, own in (("lock", lock_path(path)), ("journal", journal_path(path))):
        try:
            info = os.lstat(own)
        except OSError:
            continue  # absent: the sweep creates it
        if stat.S_ISLNK(info.st_mode):
            problems.append(f"the {what} {str(own)!r} is a symbolic link; a sweep writes only "
                            "its own files, never through a link: remove it, or choose "
                            "another --out")
        elif not stat.S_ISREG(info.st_mode):
            kind = ("a FIFO" if stat.S_ISFIFO(info.st_mode) else "a folder"
                    if stat.S_ISDIR(info.st_mode) else "a socket or device")
            problems.append(_not_regular(own, what, kind))
    return problems


class ResultLock:
    """An exclusive lock on a result file: ``<out>.lock``, held with ``flock`` while a sweep
    writes ``<out>`` and its journal, so that a second sweep on the same file is refused
    instead of truncating the first one's journal.  The kernel releases it when the process
    dies (kill -9 leaves a stale file, not a stale lock); :meth:`release` removes the file.
    """

    def __init__(self, path: Path) -> None:
        import fcntl

        self.path = lock_path(path)
        while True:
            fd = open_own_file(self.path, os.O_RDWR | os.O_CREAT, "lock")
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                holder = os.read(fd, 64).decode("ascii", "replace").strip() or "?"
                os.close(fd)
                raise ResultFileError(
                    f"--out {str(path)!r} is being written by another sweep (process "
                    f"{holder} holds the lock {str(self.path)!r}); wait for it to finish, or "
                    "choose another --out") from None
            # the holder may have removed the file between our open and flock: lock the
            # file that is there now, not an unlinked one
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(self.path))
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode("ascii"))
        self._fd: int | None = fd

    @staticmethod
    def holder(path: str | os.PathLike) -> str | None:
        """The process id written in ``path``'s lock while another process holds it, else
        None (probed with a non-blocking flock, released at once)."""
        import fcntl

        try:
            fd = open_own_file(lock_path(path), os.O_RDONLY, "lock")
        except (OSError, ResultFileError):  # absent, or not a lock (own_file_problems)
            return None
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError:
            return os.read(fd, 64).decode("ascii", "replace").strip() or "?"
        finally:
            os.close(fd)
        return None

    def release(self) -> None:
        """Remove the lock file and release the lock (idempotent)."""
        if self._fd is None:
            return
        self.path.unlink(missing_ok=True)  # while locked: no other process holds it
        os.close(self._fd)
        self._fd = None


# ---------------------------------------------------------------------------------------
# CSV and Parquet
# ---------------------------------------------------------------------------------------
def _csv_cell(value: Any, kind: str) -> str:
    if value is None:
        return ""
    if kind == "float":
        return repr(float(value))
    if kind == "bool":
        return "true" if value else "false"
    return str(value)


def _from_csv_cell(text: str, kind: str) -> Any:
    if kind == "str":
        return text
    if text == "":
        return math.nan if kind == "float" else None
    if kind == "float":
        return float(text)
    if kind == "int":
        value = float(text)
        if not (math.isfinite(value) and value == int(value)):
            raise ValueError(f"{text!r} is not a whole number")
        return int(value)
    if text.lower() not in ("true", "false", "1", "0"):
        raise ValueError(f"{text!r} is not a boolean")
    return text.lower() in ("true", "1")


def write_rows(path: str | os.PathLike, rows: Sequence[dict], axes: Sequence[str]) -> None:
    """Write ``rows`` to a CSV or Parquet file atomically (format from the extension)."""
    path = Path(path)
    types = column_types(axes)
    if output_format(path) == "csv":
        buffer = io.StringIO()
        out = csv.writer(buffer, lineterminator="\n")
        out.writerow(csv_header(axes))
        for row in rows:
            out.writerow([_csv_cell(row.get(c), k) for c, k in types.items()])
        data = buffer.getvalue().encode("utf-8")

        def write(tmp: str) -> None:
            Path(tmp).write_bytes(data)
    else:
        import pyarrow as pa
        import pyarrow.parquet as pq

        arrow = {"int": pa.int64(), "float": pa.float64(), "str": pa.string(),
                 "bool": pa.bool_()}
        units = column_units(axes)
        schema = pa.schema([pa.field(c, arrow[k], metadata={"unit": units[c]} if c in units
                                     else None) for c, k in types.items()])
        table = pa.table({c: pa.array([row.get(c) for row in rows], type=arrow[k])
                          for c, k in types.items()}, schema=schema)

        def write(tmp: str) -> None:
            pq.write_table(table, tmp)
    write_atomic(path, write)


def read_rows(path: str | os.PathLike) -> tuple[list[dict], list[str]]:
    """Rows and axes of a result file written by :func:`write_rows`."""
    path = Path(path)
    known = set(_LEADING) | set(_TRAILING)
    try:
        if output_format(path) == "csv":
            with open(path, newline="", encoding="utf-8") as fh:
                reader = csv.reader(fh)
                header = next(reader, None)
                if header is None:
                    return [], []
                header = [strip_unit(c) for c in header]
                _require_sweep_columns(path, header)
                axes = [c for c in header if c not in known]
                types = column_types(axes)
                rows = []
                for line in reader:
                    if not line:
                        continue
                    if len(line) != len(header):
                        raise ValueError(f"line {reader.line_num} has {len(line)} fields, "
                                         f"the header {len(header)}")
                    try:
                        rows.append({c: _from_csv_cell(v, types.get(c, "str"))
                                     for c, v in zip(header, line, strict=True)})
                    except ValueError as exc:
                        raise ValueError(f"line {reader.line_num}: {exc}") from None
        else:
            import pyarrow.parquet as pq

            table = pq.read_table(path)
            _require_sweep_columns(path, table.column_names)
            axes = [c for c in table.column_names if c not in known]
            rows = table.to_pylist()
        for number, row in enumerate(rows, 1):
            point = row.get("point")
            if isinstance(point, bool) or not isinstance(point, int) or point < 0:
                raise ValueError(f"row {number}: point {point!r} is not a whole number >= 0")
    except ResultFileError:
        raise
    except (OSError, ValueError, KeyError) as exc:
        raise ResultFileError(f"cannot read {str(path)!r}: {exc}") from None
    return rows, axes


#: columns every sweep result file has (a file without them was not written by a sweep)
REQUIRED_COLUMNS = ("point", "status", "config_id")


def _require_sweep_columns(path: Path, header: Sequence[str]) -> None:
    missing = [c for c in REQUIRED_COLUMNS if c not in header]
    if missing:
        raise ResultFileError(f"{str(path)!r} is not a sweep result file (no column "
                              f"{', '.join(missing)}); it was left untouched: choose another "
                              "--out, or --force to overwrite it")


def read_journal(path: str | os.PathLike) -> list[dict]:
    """Rows of a journal; a torn line (an interrupted write: not JSON) is skipped.

    A line that is JSON but no sweep row (``42``, ``null``, ``NaN``, an object without an
    integer ``point``) means the file was not written by a sweep, or was edited: it is
    refused with a ResultFileError naming the line, before any point is computed."""
    rows = []
    try:
        fd = open_own_file(path, os.O_RDONLY, "journal")
    except FileNotFoundError:
        return rows
    with open(fd, encoding="utf-8", errors="replace") as fh:
        for number, line in enumerate(fh, 1):
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue
            why = _not_a_row(row)
            if why:
                raise ResultFileError(
                    f"the journal {str(path)!r}, line {number}: {why}, not a sweep row; it was "
                    "not written by a sweep (or was edited): delete it, or give --force to "
                    "start over")
            rows.append(row)
    return rows


def _not_a_row(row: Any) -> str:
    """Why ``row`` (a decoded journal line) is not a sweep row; empty if it is one."""
    if not isinstance(row, dict):
        return f"{json.dumps(row)[:40]} is {type(row).__name__ if row is not None else 'null'}"
    point = row.get("point")
    if "point" not in row:
        return "an object without 'point'"
    if isinstance(point, bool) or not isinstance(point, int) or point < 0:
        return f"'point' is {json.dumps(point)[:40]}, not a whole number >= 0"
    if not isinstance(row.get("status"), str):
        return "an object without a text 'status'"
    return ""


# ---------------------------------------------------------------------------------------
class JournalWriteError(OSError):
    """The journal could not take a finished row (a full disk ...): the sweep stops, as on
    Ctrl-C, and says how to resume.  ``journaled``: the rows the journal holds."""

    def __init__(self, path: Path, cause: OSError, journaled: int) -> None:
        super().__init__(cause.errno, cause.strerror or str(cause))
        self.path, self.cause, self.journaled = path, cause, journaled


def stale_temporary_files(path: str | os.PathLike) -> list[Path]:
    """Temporary files an atomic write of ``path`` left behind when killed (kill -9 during a
    checkpoint): ``.<name>.XXXXXXXX`` in its folder (:func:`wetclutch_core.io.write_atomic`)."""
    path = Path(path)
    pattern = re.compile(rf"^\.{re.escape(path.name)}\.[a-z0-9_]{{8}}$")
    try:
        return [p for p in path.parent.iterdir() if pattern.match(p.name) and p.is_file()
                and not p.is_symlink()]
    except OSError:
        return []


class ResultStore:
    """Rows of one sweep: the ones kept from a previous run (resume) and the new ones."""

    def __init__(self, path: str | os.PathLike | None, axes: Sequence[str], config_id: str,
                 resume: bool = False, retry_failed: bool = False,
                 checkpoint_s: float = 10.0, design_keys: set | None = None) -> None:
        self.path = Path(path) if path is not None else None
        self.axes = list(axes)
        self.config_id = config_id
        self.checkpoint_s = checkpoint_s
        self._rows: dict[tuple, dict] = {}
        self._journal = None
        self._lock = None
        self._last_write = time.monotonic()
        if self.path is None:
            if resume:
                raise ResultFileError("--resume needs --out (the file to resume)")
            return
        output_format(self.path)
        self._lock: ResultLock | None = ResultLock(self.path)
        self.journaled = 0  # rows the journal holds (written and flushed)
        try:
            # a checkpoint of a killed run may have left its temporary file: with the lock
            # held no other sweep is writing this file, so any such file is stale
            for stale in stale_temporary_files(self.path):
                stale.unlink(missing_ok=True)
            if resume:
                self._load_previous(retry_failed, design_keys)
            self._start_journal()
        except BaseException:
            self._lock.release()
            raise

    # -- resume ------------------------------------------------------------------------
    def _load_previous(self, retry_failed: bool, design_keys: set | None) -> None:
        rows: list[dict] = []
        if self.path.exists() and self.path.stat().st_size > 0:
            rows, file_axes = read_rows(self.path)
            if rows and set(file_axes) != set(self.axes):
                raise ResultFileError(
                    f"--resume: {str(self.path)!r} holds a sweep over "
                    f"{', '.join(file_axes)}, this one is over {', '.join(self.axes)}; "
                    "use another --out or the same axes")
        journal = read_journal(journal_path(self.path))
        for row in journal:
            if set(self.axes) - set(row):
                raise ResultFileError(
                    f"--resume: the journal {str(journal_path(self.path))!r} is from a sweep "
                    f"over other axes; delete it or use another --out")
        rows += journal
        foreign = [r for r in rows if r.get("config_id") != self.config_id]
        if foreign:
            raise ResultFileError(
                f"--resume: {len(foreign)} row(s) of {str(self.path)!r} were computed with "
                "other fixed settings (parameter set, fixed --set values, --t-end or solver "
                "options); use another --out, or the settings of that run")
        if design_keys is not None:
            strangers = [r for r in rows if point_key(r, self.axes) not in design_keys]
            if strangers:
                example = ", ".join(f"{a}={strangers[0][a]}" for a in self.axes)
                raise ResultFileError(
                    f"--resume: {len(strangers)} of the {len(rows)} row(s) in "
                    f"{str(self.path)!r} are not points of this design (e.g. {example}): "
                    "it was written by a sweep with other values, ranges, --samples or "
                    "--seed; give that sweep's arguments, or another --out")
        for row in rows:
            if retry_failed and row.get("status") != STATUS_OK:
                continue
            self._rows[point_key(row, self.axes)] = row

    def _start_journal(self) -> None:
        jpath = journal_path(self.path)
        jpath.parent.mkdir(parents=True, exist_ok=True)
        # rows worth keeping are in self._rows; the journal restarts from them (its own
        # regular file: never truncated through a symbolic link, never a FIFO)
        fd = open_own_file(jpath, os.O_WRONLY | os.O_CREAT, "journal")
        os.ftruncate(fd, 0)
        self._journal = open(fd, "w", encoding="utf-8")
        for row in self._rows.values():
            self._journal.write(json.dumps(row) + "\n")
        self._journal.flush()
        self.journaled = len(self._rows)

    # -- rows ---------------------------------------------------------------------------
    @property
    def done_keys(self) -> set[tuple]:
        return set(self._rows)

    def add(self, row: dict) -> None:
        """Record one finished point: journal line now, result file at the next checkpoint."""
        self._rows[point_key(row, self.axes)] = row
        if self._journal is not None:
            try:
                self._journal.write(json.dumps(row) + "\n")
                self._journal.flush()
            except OSError as exc:  # a full disk: stop here, keep what the journal holds
                import contextlib

                with contextlib.suppress(OSError):
                    self._journal.close()
                self._journal = None
                raise JournalWriteError(journal_path(self.path), exc, self.journaled) from exc
            self.journaled += 1
            if time.monotonic() - self._last_write > self.checkpoint_s:
                self.write()

    def renumber(self, index_of: dict[tuple, int]) -> None:
        """Give every kept row the ``point`` index of its key in this design (a resumed
        design may list the same points in another order: no two rows share a ``point``)."""
        for key, row in self._rows.items():
            if key in index_of:
                row["point"] = index_of[key]

    def rows(self) -> list[dict]:
        """Every row, sorted by point index (then by axis values)."""
        return sorted(self._rows.values(),
                      key=lambda r: (r["point"], point_key(r, self.axes)))

    def write(self) -> None:
        """Rewrite the result file atomically from every row so far."""
        if self.path is not None:
            write_rows(self.path, self.rows(), self.axes)
            self._last_write = time.monotonic()

    def abandon(self) -> None:
        """Stop without writing the result file (the sweep never started): journal closed
        (kept for --resume), lock released."""
        if self._journal is not None:
            self._journal.close()
            self._journal = None
        if self._lock is not None:
            self._lock.release()

    def close(self) -> None:
        """Final write of the result file, then remove the journal (kept if the write fails)."""
        if self.path is None:
            return
        try:
            self.write()
            if self._journal is not None:
                self._journal.close()
                self._journal = None
            journal_path(self.path).unlink(missing_ok=True)
        finally:
            if self._lock is not None:
                self._lock.release()
