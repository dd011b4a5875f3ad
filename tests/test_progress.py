"""The progress line's time-left estimate."""

from __future__ import annotations

import math

from atnp_sumo.runs.pipeline import eta_text


def test_early_on_only_the_time_cap_bounds_the_wait():
    # 10 s of wall time for 600 s simulated (60x), cap 2 h: at most 6,600 / 60 = 110 s left
    assert eta_text(10.0, 600.0, 7200.0, 0.01) == " | ETA <= 0:01:50"
    assert eta_text(10.0, 600.0, math.inf, 0.01) == ""  # no cap, no deliveries: nothing to say


def test_the_demand_estimates_once_a_twentieth_is_delivered():
    # a quarter delivered in 30 s: 90 s to go, sooner than the cap allows
    assert eta_text(30.0, 1800.0, 7200.0, 0.25) == " | ETA 0:01:30"
    # the cap comes first: 300 s simulated at 10x, cap 600 s: 30 s whatever the demand says
    assert eta_text(30.0, 300.0, 600.0, 0.05) == " | ETA 0:00:30"


def test_nothing_before_the_first_step_or_after_the_last_delivery():
    assert eta_text(0.0, 0.0, 7200.0, 0.0) == ""
    assert eta_text(5.0, 100.0, 7200.0, 1.0) == ""
