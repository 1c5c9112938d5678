"""Parameter sets: loading, and bad files failing with one error listing every problem."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wetclutch_core import ParameterError, available_parameter_sets, load_parameters
from wetclutch_core.parameters import field_names, parse_assignment, to_toml


def _write(tmp_path, params, edit):
    text = to_toml(params, {"name": "test"})
    path = tmp_path / "set.toml"
    path.write_text(edit(text))
    return path


def test_shipped_sets_load_and_table1_has_the_papers_values():
    assert "paper_table1" in available_parameter_sets()
    p = load_parameters("paper_table1")
    assert (p.R_o, p.R_i, p.n_pairs, p.k_r, p.T_r, p.I_f) == (0.094, 0.06, 8, 1.52e6, 460.0, 0.3)
    assert p.sigma == 8.41e-6 and p.c_s == 0.08 and p.A_red == 0.78


def test_round_trip_through_toml(tmp_path, table1_params):
    path = _write(tmp_path, table1_params, lambda s: s)
    assert load_parameters(path) == table1_params


def test_every_field_documents_unit_and_source():
    from wetclutch_core.parameters import fields_info

    for f in fields_info():
        assert f.metadata["description"] and f.metadata["source"]
        assert "unit" in f.metadata


def test_bad_file_lists_every_problem(tmp_path, table1_params):
    def edit(text):
        lines = []
        for line in text.splitlines():
            key = line.split("=")[0].strip()
            if key == "m_s":
                line = "m_s = -0.45"
            elif key == "sigma":
                line = "sigma = nan"
            elif key == "I_f":
                continue  # missing
            lines.append(line)
        return "\n".join(lines) + "\nbogus_key = 1.0\n"

    path = _write(tmp_path, table1_params, edit)
    with pytest.raises(ParameterError) as info:
        load_parameters(path)
    text = str(info.value)
    assert len(info.value.problems) == 4
    for needle in ("m_s", "sigma", "missing parameter 'I_f'", "unknown parameter 'bogus_key'"):
        assert needle in text


@pytest.mark.parametrize("change, needle", [
    ({"R_i": 0.1}, "R_i"), ({"n_pairs": 0}, "n_pairs"), ({"friction_law": "magic"}, "one of"),
    ({"A_red": 1.5}, "A_red"), ({"T_0": 100.0}, "T_0"),
])
def test_non_physical_values_are_rejected(table1_params, change, needle):
    with pytest.raises(ParameterError, match=needle):
        table1_params.replace(**change)


def test_unknown_set_and_bad_toml_are_clear(tmp_path):
    with pytest.raises(ParameterError, match="unknown parameter set"):
        load_parameters("no_such_set")
    bad = tmp_path / "bad.toml"
    bad.write_text("[parameters\n")
    with pytest.raises(ParameterError, match="not valid TOML"):
        load_parameters(bad)


def test_parse_assignment():
    assert parse_assignment("k_s=2e4") == ("k_s", 2e4)
    assert parse_assignment("n_pairs=4") == ("n_pairs", 4)
    for bad in ("k_s", "nope=1", "k_s=abc", "k_s=-1", f"m_p={math.inf}"):
        with pytest.raises(ParameterError):
            parse_assignment(bad)
    assert len(field_names()) == len(set(field_names()))


def test_every_field_is_packed_or_says_why_the_kernels_do_not_read_it(params):
    from wetclutch_core.model import DIRECT_SLOTS, PACKED_SLOTS, Slot, pack_parameters
    from wetclutch_core.parameters import fields_info

    packed = pack_parameters(params)
    for f in fields_info():
        reason = f.metadata.get("not_packed", "")
        assert (f.name in DIRECT_SLOTS) != bool(reason), f.name
        if not reason:
            assert packed[Slot[f.name]] == getattr(params, f.name), f.name
    assert len(set(PACKED_SLOTS)) == len(PACKED_SLOTS)
    assert list(Slot) == sorted(Slot) and np.all(np.isfinite(packed))


def test_an_unknown_base_names_the_file_that_inherits_it(tmp_path):
    from wetclutch_core.parameters import ParameterError, load_parameters

    child = tmp_path / "child.toml"
    child.write_text('base = "nosuch"\n[parameters]\nk_s = 3e5\n')
    with pytest.raises(ParameterError) as info:
        load_parameters(child)
    assert "child.toml" in info.value.problems[0] and "base = 'nosuch'" in info.value.problems[0]
