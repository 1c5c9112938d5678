"""Issue 30's remaining items: the optimize/sweep scheduler checks shared (args.py), the
pressure-profile FMU's table, the .ssv that `optimize` writes, the docs' rendered numbers."""

from __future__ import annotations

import argparse

import pytest

from wetclutch_core.cli import main


# ---------------------------------------------------------------------------------------------
# one scheduler check for sweep and optimize (commands/args.py)
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("flags, message", [
    (["--scheduler", "no address", "--workers", "2"],
     "--workers and --scheduler exclude each other (a cluster has its own workers)"),
    (["--scheduler", "no address"], "--scheduler 'no address': not a scheduler address"),
])
def test_sweep_and_optimize_refuse_a_bad_scheduler_with_one_message(tmp_path, capsys, flags,
                                                                   message):
    from wetclutch_core.commands.args import scheduler_problems

    assert message in " ".join(scheduler_problems(argparse.Namespace(
        scheduler=flags[1], workers=2 if "--workers" in flags else None)))
    assert main(["sweep", "--rpm", "888,2488", "--out", str(tmp_path / "s.csv"), *flags]) == 2
    sweep_err = capsys.readouterr().err
    assert main(["optimize", "--rpm", "2488", "--out", str(tmp_path / "o"), *flags]) == 2
    optimize_err = capsys.readouterr().err
    assert message in sweep_err and message in optimize_err
    assert not (tmp_path / "o").exists() and not (tmp_path / "s.csv").exists()


def test_a_good_scheduler_address_is_not_refused_for_its_form():
    from wetclutch_core.commands.args import SCHEDULER_ADDRESS

    for good in ("tcp://10.0.0.5:8786", "localhost:8786", "tcp://[::1]:8786"):
        assert SCHEDULER_ADDRESS.match(good), good
    for bad in ("10.0.0.5", "tcp://host:port", "host:123456"):
        assert not SCHEDULER_ADDRESS.match(bad), bad
