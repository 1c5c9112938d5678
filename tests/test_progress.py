"""Progress of long runs: whole lines, not carriage-return redraws, when stderr is not a tty."""

from __future__ import annotations

import io

from wetclutch_core.commands.progress import LineProgress, progress_bar


def test_a_log_gets_about_ten_whole_lines_and_the_last_state():
    out = io.StringIO()
    bar = progress_bar(1000, "fit x", "member", file=out)
    assert isinstance(bar, LineProgress)
    for _ in range(125):
        bar.update(8)
        bar.set_postfix(best="1.5")
    bar.close()
    text = out.getvalue()
    assert "\r" not in text
    lines = text.splitlines()
    assert 10 <= len(lines) <= 11
    assert lines[0].startswith("fit x: 104/1000 member (10 %)")
    assert lines[-1].startswith("fit x: 1000/1000 member (100 %)")
    assert lines[-1].endswith("best=1.5")


def test_an_interrupted_run_reports_where_it_stopped_once():
    out = io.StringIO()
    with LineProgress(200, "sweep", "pt", out) as bar:
        bar.update(7)
    bar.close()
    assert out.getvalue().splitlines() == [out.getvalue().splitlines()[0]]
    assert out.getvalue().startswith("sweep: 7/200 pt (4 %)")


def test_a_terminal_gets_tqdm():
    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    bar = progress_bar(10, "calibrate", "eval", file=Tty())
    assert type(bar).__name__ == "tqdm"
    bar.close()
