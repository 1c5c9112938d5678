"""Progress of long runs: a live bar on a terminal, a few whole lines in a log.

tqdm redraws its bar with carriage returns, which in a CI log or a redirected stderr becomes one
endless line of partial updates.  :func:`progress_bar` gives tqdm when stderr is a terminal and
otherwise a :class:`LineProgress` with the same small interface (``update``, ``set_postfix``,
``close``, context manager) that writes one line per tenth of the work.
"""

from __future__ import annotations

import sys
import time
from typing import Any, TextIO


class LineProgress:
    """tqdm's ``update``/``set_postfix``/``close`` as at most ``steps`` + 1 whole lines.

    Each line: ``desc: done/total unit (percent), elapsed, postfix``; the last on ``close``.
    """

    def __init__(self, total: int, desc: str = "", unit: str = "it", file: TextIO | None = None,
                 steps: int = 10) -> None:
        self.total = max(int(total), 0)
        self.desc = desc
        self.unit = unit
        self.file = file if file is not None else sys.stderr
        self.n = 0
        self._step = max(self.total // max(steps, 1), 1)
        self._next = self._step
        self._postfix = ""
        self._t0 = time.perf_counter()
        self._closed = False
        self._printed = -1  # n at the last line written

    def _line(self) -> None:
        share = f" ({100.0 * self.n / self.total:.0f} %)" if self.total else ""
        extra = f", {self._postfix}" if self._postfix else ""
        print(f"{self.desc}: {self.n}/{self.total} {self.unit}{share}, "
              f"{time.perf_counter() - self._t0:.0f} s{extra}", file=self.file, flush=True)
        self._printed = self.n

    def update(self, n: int = 1) -> None:
        self.n += n
        if self.n >= self._next:
            self._line()
            while self._next <= self.n:
                self._next += self._step

    def set_postfix(self, refresh: bool = True, **values: Any) -> None:  # noqa: ARG002 - tqdm API
        self._postfix = ", ".join(f"{k}={v}" for k, v in values.items())

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            if self._printed != self.n:
                self._line()

    def __enter__(self) -> LineProgress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def progress_bar(total: int, desc: str, unit: str, file: TextIO | None = None, **tqdm_options):
    """tqdm on a terminal, else a :class:`LineProgress` (same update/set_postfix/close)."""
    stream = file if file is not None else sys.stderr
    isatty = getattr(stream, "isatty", None)
    if isatty is not None and isatty():
        from tqdm import tqdm

        return tqdm(total=total, desc=desc, unit=unit, file=stream, **tqdm_options)
    return LineProgress(total, desc, unit, stream)
