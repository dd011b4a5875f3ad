"""bench/bench_scale.py's ``--set KEY=VALUE``: values read as TOML reads them."""

from __future__ import annotations

import math

import pytest

from bench.bench_scale import parse_setting


def test_values_are_read_as_toml_reads_them():
    assert parse_setting("map.min_separation_m=1200") == ("map.min_separation_m", 1200)
    assert parse_setting("control.hold_max_s=60.5") == ("control.hold_max_s", 60.5)
    key, value = parse_setting("control.hold_risk=inf")
    assert key == "control.hold_risk" and math.isinf(value) and value > 0
    assert parse_setting("output.fcd=false") == ("output.fcd", False)
    assert parse_setting("demand.profile=[1, 2]") == ("demand.profile", [1, 2])
    assert parse_setting('control.hold="metered"') == ("control.hold", "metered")
    assert parse_setting("control.hold=metered") == ("control.hold", "metered")  # bare text
    assert parse_setting("a.b=x=y") == ("a.b", "x=y")


@pytest.mark.parametrize("item", ["no-equals", "=5"])
def test_a_setting_without_key_and_value_is_refused(item):
    with pytest.raises(ValueError, match="expected KEY=VALUE"):
        parse_setting(item)
