"""The clutch FMU against its committed reference result (fmu_src/wetclutch_ref.csv), as the
Modelica Reference-FMUs compare every build with ``<Model>_ref.csv`` through a tolerance band."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import build_fmu  # noqa: E402

fmpy_util = pytest.importorskip("fmpy.util")


@pytest.fixture(scope="module")
def clutch_fmu(cosim_dist) -> Path:
    """The session's fresh build of every artefact (tests/conftest.py): its clutch FMU."""
    return cosim_dist["wetclutch.fmu"]


def test_reference_covers_the_paper_scenario_and_every_listed_output():
    reference = fmpy_util.read_csv(str(build_fmu.REFERENCE_RESULT))
    assert set(build_fmu.REFERENCE_OUTPUTS) <= set(reference.dtype.names)
    assert reference["time"][0] == 0.0 and reference["time"][-1] == pytest.approx(4.0)
    # the reference engages and releases: slip falls below 1 % of the input speed, then the
    # shaft coasts down, and the separated pack ends with open gaps
    slip = reference["slip"]
    assert slip.min() < 0.01 * slip[0] and slip[-1] > 0.5 * slip[0]
    assert all(reference[f"gap[{g}]"][-1] > 0 for g in range(1, 9))


def test_fresh_build_stays_inside_the_reference_band(clutch_fmu):
    assert build_fmu.reference_problems(clutch_fmu) == []


@pytest.mark.parametrize("change", ["torque_scaled", "engagement_delayed"])
def test_band_rejects_a_changed_result(clutch_fmu, tmp_path, change):
    reference = fmpy_util.read_csv(str(build_fmu.REFERENCE_RESULT))
    if change == "torque_scaled":
        reference["torque"] *= 1.05
    else:  # the whole slip history 50 ms later
        reference["slip"] = np.interp(reference["time"] - 0.05, reference["time"],
                                      reference["slip"])
    altered = tmp_path / "altered_ref.csv"
    fmpy_util.write_csv(str(altered), reference)
    problems = build_fmu.reference_problems(clutch_fmu, altered)
    name = "torque" if change == "torque_scaled" else "slip"
    assert any(p.startswith(f"{name} leaves the reference band") for p in problems), problems


def test_missing_reference_is_a_problem_not_a_crash(clutch_fmu, tmp_path):
    problems = build_fmu.reference_problems(clutch_fmu, tmp_path / "none.csv")
    assert problems and "--update-reference" in problems[0]


def test_update_docs_with_update_reference_does_both(monkeypatch, tmp_path):
    """``--update-docs`` alone returns before any build; with ``--update-reference`` it must
    not swallow the reference update (the flags combine, as a user types them together)."""
    calls = []
    monkeypatch.setattr(build_fmu, "update_docs", lambda: calls.append("docs") or "FMU.md")
    monkeypatch.setattr(build_fmu, "build_clutch_fmu",
                        lambda out: calls.append("clutch") or tmp_path / "wetclutch.fmu")
    monkeypatch.setattr(build_fmu, "write_reference",
                        lambda fmu: calls.append("reference") or tmp_path / "ref.csv")
    monkeypatch.setattr(build_fmu, "build_all", lambda out: calls.append("all") or ([], []))
    assert build_fmu.main(["--update-docs", "--out", str(tmp_path / "d")]) == 0
    assert calls == ["docs"]
    calls.clear()
    assert build_fmu.main(["--update-docs", "--update-reference",
                           "--out", str(tmp_path / "d")]) == 0
    assert calls == ["docs", "clutch", "reference", "all"]
