"""Conflict detection (LOS / NMAC) and encounter bookkeeping, against O(n^2) brute force."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from atnp_sumo.air.conflicts import (
    DEFAULT_THRESHOLDS,
    LOS_M,
    NMAC_M,
    EncounterTracker,
    close_pairs,
)

# ----------------------------------------------------------------------------------------------
# Brute force: every pair, one at a time, with the module's documented distance formula.


def brute_close_pairs(x, y, level, airborne, radius):
    out = []
    for i in range(len(x)):
        for j in range(i + 1, len(x)):
            if not (airborne[i] and airborne[j]) or level[i] != level[j]:
                continue
            d = np.hypot(x[j] - x[i], y[j] - y[i])
            if d < radius:
                out.append((i, j, float(d)))
    return out


def as_list(i, j, dist):
    return list(zip(i.tolist(), j.tolist(), dist.tolist(), strict=True))


def brute_encounters(samples, thresholds):
    """Per pair and threshold, walk the history: an encounter starts at sample s when the pair is
    in conflict at s and was not at s - 1 (or s is the first sample)."""
    n = len(samples[0][1])
    events = {name: [] for name in thresholds}
    for name, radius in thresholds.items():
        for i in range(n):
            for j in range(i + 1, n):
                was = False
                for t, x, y, level, airborne in samples:
                    d = np.hypot(x[j] - x[i], y[j] - y[i])
                    now = bool(airborne[i] and airborne[j] and level[i] == level[j] and d < radius)
                    if now and not was:
                        mid = ((x[i] + x[j]) / 2, (y[i] + y[j]) / 2)
                        events[name].append((t, i, j, float(d), int(level[i]), *mid))
                    was = now
        events[name].sort()
    return events


# ----------------------------------------------------------------------------------------------
# Fleets with many ties: coordinates on a lattice of the thresholds, so that pairs sit exactly
# at 926 m or 150 m, plus coincident agents and arbitrary floats.

LATTICE = sorted({a * NMAC_M + b * LOS_M for a in range(-2, 4) for b in range(-1, 3)})
coordinate = st.one_of(
    st.sampled_from(LATTICE),
    st.floats(-1500.0, 2500.0, allow_nan=False),
    st.sampled_from([0.0, LOS_M, np.nextafter(LOS_M, 0.0), np.nextafter(LOS_M, 1e4)]),
)


@st.composite
def fleets(draw, max_agents=40, levels=3):
    n = draw(st.integers(0, max_agents))
    x = np.array(draw(st.lists(coordinate, min_size=n, max_size=n)), dtype=np.float64)
    y = np.array(draw(st.lists(coordinate, min_size=n, max_size=n)), dtype=np.float64)
    if n and draw(st.booleans()):  # some agents on top of others
        src = draw(st.lists(st.integers(0, n - 1), min_size=n, max_size=n))
        copy = np.array(draw(st.lists(st.booleans(), min_size=n, max_size=n)))
        x[copy], y[copy] = x[src][copy], y[src][copy]
    level = np.array(draw(st.lists(st.integers(0, levels - 1), min_size=n, max_size=n)), np.int64)
    airborne = np.array(draw(st.lists(st.booleans(), min_size=n, max_size=n)), dtype=bool)
    return x, y, level, airborne


# ----------------------------------------------------------------------------------------------
# close_pairs


@settings(max_examples=300, deadline=None)
@given(fleets(), st.sampled_from([LOS_M, NMAC_M, 1000.0, 1e-3]))
def test_close_pairs_equals_brute_force(fleet, radius):
    x, y, level, airborne = fleet
    i, j, dist = close_pairs(x, y, level, airborne, radius)
    assert i.dtype == j.dtype == np.int64 and dist.dtype == np.float64
    assert as_list(i, j, dist) == brute_close_pairs(x, y, level, airborne, radius)


def test_close_pairs_many_agents_equals_brute_force():
    # Dense levels of 200+ agents, at a large coordinate offset (the tree's own arithmetic).
    rng = np.random.default_rng(11)
    n = 700
    x = 1e5 + rng.uniform(0, 8000, n)
    y = 2e5 + rng.uniform(0, 8000, n)
    x[100:120] = x[0:20] + LOS_M  # exactly 926 m east of another agent (up to rounding)
    y[100:120] = y[0:20]
    x[120:140], y[120:140] = x[20:40], y[20:40]  # coincident
    level = rng.integers(0, 3, n)
    level[100:140] = level[0:40]
    airborne = rng.random(n) < 0.9
    for radius in (LOS_M, NMAC_M):
        got = as_list(*close_pairs(x, y, level, airborne, radius))
        want = brute_close_pairs(x, y, level, airborne, radius)
        assert got == want
    assert len(got) > 20


def test_exactly_at_the_threshold_is_not_a_conflict():
    # 1000 + 925.9999999999999 would round to 1926: the just-inside pair starts at 0.
    x = np.array([1000.0, 1926.0, 0.0, np.nextafter(LOS_M, 0.0)])
    y = np.array([0.0, 0.0, 5000.0, 5000.0])
    i, j, dist = close_pairs(x, y, np.zeros(4, int), np.ones(4, bool), LOS_M)
    assert as_list(i, j, dist) == [(2, 3, np.nextafter(LOS_M, 0.0))]
    x = np.array([0.0, 0.0, 0.0])
    y = np.array([0.0, NMAC_M, -NMAC_M + 1e-9])
    i, j, _ = close_pairs(x, y, np.zeros(3, int), np.ones(3, bool), NMAC_M)
    assert as_list(i, j, _) == [(0, 2, NMAC_M - 1e-9)]
    i, j, _ = close_pairs(x, y, np.zeros(3, int), np.ones(3, bool), LOS_M)
    assert list(zip(i, j, strict=True)) == [(0, 1), (0, 2), (1, 2)]


def test_grounded_and_cross_level_agents_never_conflict():
    # Six agents on one spot: 0-2 airborne on levels 0, 1, 2; 3-5 grounded on level 0.
    x = np.zeros(6)
    y = np.zeros(6)
    level = np.array([0, 1, 2, 0, 0, 0])
    airborne = np.array([True, True, True, False, False, False])
    i, _, _ = close_pairs(x, y, level, airborne, LOS_M)
    assert i.size == 0
    airborne[3] = True  # now agent 3 is airborne with agent 0 on level 0
    assert as_list(*close_pairs(x, y, level, airborne, LOS_M)) == [(0, 3, 0.0)]


@settings(max_examples=100, deadline=None)
@given(fleets(max_agents=25))
def test_conflicts_need_both_airborne_and_one_level(fleet):
    x, y, level, airborne = fleet
    i, j, dist = close_pairs(x, y, level, airborne, LOS_M)
    assert np.all(airborne[i] & airborne[j])
    assert np.all(level[i] == level[j])
    assert np.all(i < j) and np.all(dist < LOS_M)
    keys = i * max(len(x), 1) + j
    assert np.all(np.diff(keys) > 0)  # sorted by (i, j), no duplicates


def test_positions_of_grounded_agents_are_ignored():
    x = np.array([0.0, np.nan, 10.0])
    y = np.array([0.0, np.nan, 0.0])
    airborne = np.array([True, False, True])
    assert as_list(*close_pairs(x, y, np.zeros(3, int), airborne, NMAC_M)) == [(0, 2, 10.0)]


def test_close_pairs_rejects_bad_input():
    z, lv, up = np.zeros(3), np.zeros(3, int), np.ones(3, bool)
    with pytest.raises(ValueError, match="radius"):
        close_pairs(z, z, lv, up, 0.0)
    with pytest.raises(ValueError, match="radius"):
        close_pairs(z, z, lv, up, np.nan)
    with pytest.raises(ValueError, match="one length"):
        close_pairs(z, np.zeros(2), lv, up, LOS_M)
    with pytest.raises(ValueError, match="boolean"):
        close_pairs(z, z, lv, np.ones(3, int), LOS_M)
    with pytest.raises(ValueError, match="integers"):
        close_pairs(z, z, np.zeros(3), up, LOS_M)
    with pytest.raises(ValueError, match="finite"):
        close_pairs(np.array([0.0, np.nan, 0.0]), z, lv, up, LOS_M)


# ----------------------------------------------------------------------------------------------
# EncounterTracker


@st.composite
def histories(draw):
    """A few samples of one fleet: agents jump on the lattice, land, take off, change level."""
    n = draw(st.integers(1, 12))
    steps = draw(st.integers(1, 8))
    samples = []
    t = draw(st.floats(-100.0, 100.0))
    for _ in range(steps):
        x, y, level, airborne = _sample(draw, n)
        samples.append((t, x, y, level, airborne))
        t += draw(st.sampled_from([1.0, 10.0, 0.5]))
    return samples


def _sample(draw, n):
    pick = st.lists(st.sampled_from(LATTICE[:8] + [np.nextafter(LOS_M, 0.0)]),
                    min_size=n, max_size=n)
    x = np.array(draw(pick))
    y = np.array(draw(pick))
    level = np.array(draw(st.lists(st.integers(0, 1), min_size=n, max_size=n)), np.int64)
    airborne = np.array(draw(st.lists(st.booleans(), min_size=n, max_size=n)), dtype=bool)
    return x, y, level, airborne


@settings(max_examples=200, deadline=None)
@given(histories())
def test_tracker_events_equal_brute_force(samples):
    tracker = EncounterTracker(continuous=False)
    swept = EncounterTracker()  # continuous time: its samples-only count is this rule's
    got = {name: [] for name in DEFAULT_THRESHOLDS}
    for t, x, y, level, airborne in samples:
        events = tracker.update(t, x, y, level, airborne)
        swept.update(t, x, y, level, airborne)
        assert set(events) == set(DEFAULT_THRESHOLDS)
        for name, ev in events.items():
            got[name] += list(zip(ev.t.tolist(), ev.i.tolist(), ev.j.tolist(),
                                  ev.distance.tolist(), ev.level.tolist(), ev.x.tolist(),
                                  ev.y.tolist(), strict=True))
    want = brute_encounters(samples, DEFAULT_THRESHOLDS)
    for name in DEFAULT_THRESHOLDS:
        assert got[name] == want[name]  # in (t, i, j) order
        assert tracker.counts[name] == len(want[name])
        assert tracker.sampled_counts[name] == swept.sampled_counts[name] == len(want[name])
        assert swept.counts[name] >= len(want[name])  # sampling can only miss encounters
    # The active pairs are those in conflict at the last sample.
    t, x, y, level, airborne = samples[-1]
    for name, radius in DEFAULT_THRESHOLDS.items():
        i, j = tracker.active_pairs(name)
        last = [(a, b) for a, b, _ in brute_close_pairs(x, y, level, airborne, radius)]
        assert list(zip(i.tolist(), j.tolist(), strict=True)) == last


def _pair_track(tracker, t, gap, *, airborne=(True, True), level=(0, 0)):
    """Sample agents 0 and 1 at ``gap`` metres apart (plus a far-away agent 2)."""
    x = np.array([0.0, gap, 50_000.0])
    return tracker.update(t, x, np.zeros(3), np.array([*level, 0]),
                          np.array([*airborne, True]))


def test_an_encounter_counts_once_until_separation_is_regained():
    tracker = EncounterTracker(continuous=False)
    gaps = [2000.0, 900.0, 100.0, 100.0, 500.0, 926.0, 925.0, 149.0, 150.0, 149.9]
    new = []
    for t, gap in enumerate(gaps):
        ev = _pair_track(tracker, 10.0 * t, gap)
        new.append((len(ev["los"]), len(ev["nmac"])))
    assert new == [(0, 0), (1, 0), (0, 1), (0, 0), (0, 0), (0, 0), (1, 0), (0, 1), (0, 0), (0, 1)]
    assert tracker.counts == {"los": 2, "nmac": 3}
    ev = _pair_track(tracker, 1000.0, 100.0)  # still within both: nothing new
    assert tracker.counts == {"los": 2, "nmac": 3} and len(ev["los"]) == 0


def test_landing_or_level_change_ends_an_encounter():
    tracker = EncounterTracker(continuous=False)
    _pair_track(tracker, 0.0, 100.0)
    _pair_track(tracker, 10.0, 100.0, airborne=(True, False))  # agent 1 lands
    ev = _pair_track(tracker, 20.0, 100.0)  # takes off again right there: a new encounter
    assert len(ev["los"]) == len(ev["nmac"]) == 1
    _pair_track(tracker, 30.0, 100.0, level=(0, 1))
    ev = _pair_track(tracker, 40.0, 100.0, level=(1, 1))
    assert len(ev["los"]) == 1
    assert tracker.counts == {"los": 3, "nmac": 3}


def test_event_fields():
    tracker = EncounterTracker({"close": 600.0})
    x = np.array([0.0, 10_000.0, 10_300.0, 400.0])
    y = np.array([0.0, 2_000.0, 2_400.0, 0.0])
    level = np.array([1, 3, 3, 2])
    ev = tracker.update(42.0, x, y, level, np.ones(4, bool))["close"]
    assert len(ev) == 1
    assert (ev.t[0], ev.i[0], ev.j[0], ev.level[0]) == (42.0, 1, 2, 3)
    assert ev.distance[0] == 500.0  # hypot(300, 400); agents 0 and 3 are on different levels
    assert (ev.x[0], ev.y[0]) == (10_150.0, 2_200.0)


def test_tracker_rejects_bad_use():
    with pytest.raises(ValueError, match="at least one"):
        EncounterTracker({})
    with pytest.raises(ValueError, match="> 0"):
        EncounterTracker({"los": -1.0})
    tracker = EncounterTracker()
    _pair_track(tracker, 10.0, 100.0)
    with pytest.raises(ValueError, match="increase"):
        _pair_track(tracker, 10.0, 100.0)
    with pytest.raises(ValueError, match="agents"):
        tracker.update(20.0, np.zeros(2), np.zeros(2), np.zeros(2, int), np.ones(2, bool))
    with pytest.raises(ValueError, match="finite"):
        _pair_track(tracker, np.inf, 100.0)
    tracker.reset()  # a new run: any size, any time; counts are kept
    tracker.update(0.0, np.zeros(2), np.zeros(2), np.zeros(2, int), np.ones(2, bool))
    assert tracker.counts == {"los": 2, "nmac": 2}
