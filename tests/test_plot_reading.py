"""``experiments/plot.py``'s ``reading()``: a bad file is one InputError naming the file and
the field; a bug of ours is not dressed up as the file's fault."""

from __future__ import annotations

import pytest

from atnp_sumo.errors import FieldError, InputError, number_field, text_field
from atnp_sumo.experiments.plot import read_flight_record, reading


def test_a_missing_or_unparsable_field_names_the_file_and_the_field(tmp_path):
    path = tmp_path / "x.csv"
    with pytest.raises(InputError, match=r"x.csv: missing the 'id' field"), reading(path):
        text_field({"x": "1"}, "id")
    with pytest.raises(InputError, match=r"x.csv: x = 'abc' is not a number"), reading(path):
        number_field({"x": "abc"}, "x")


def test_blank_and_missing_fields_take_their_stated_values_only():
    assert number_field({"x": ""}, "x", blank=-1.0) == -1.0
    assert number_field({}, "x", missing=7.0) == 7.0
    with pytest.raises(FieldError):
        number_field({"x": ""}, "x")  # blank without a stated value: not a number
    assert isinstance(FieldError("x"), ValueError)  # callers catching ValueError still do


@pytest.mark.parametrize("bug", [KeyError("k"), TypeError("t"), ValueError("v")])
def test_a_bug_inside_is_not_turned_into_a_bad_file(tmp_path, bug):
    with pytest.raises(type(bug)), reading(tmp_path / "x.csv"):
        raise bug


def test_an_fcd_attribute_that_is_not_a_number_is_one_input_error(tmp_path):
    fcd = tmp_path / "air-fcd.xml"
    fcd.write_text('<fcd-export><timestep time="0.00"><vehicle id="air0" x="abc" y="1" '
                   'z="300" angle="0"/></timestep></fcd-export>')
    with pytest.raises(InputError, match=r"air-fcd.xml: x = 'abc' is not a number"):
        read_flight_record(fcd, lowest_level_m=300.0, level_spacing_m=150.0, levels=3)
    fcd.write_text('<fcd-export><timestep time="0.00"><vehicle id="air0" y="1" z="300" '
                   'angle="0"/></timestep></fcd-export>')
    with pytest.raises(InputError, match=r"missing the 'x' field or attribute"):
        read_flight_record(fcd, lowest_level_m=300.0, level_spacing_m=150.0, levels=3)
