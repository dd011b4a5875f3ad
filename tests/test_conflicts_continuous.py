"""Encounters in continuous time and the authors' cooldown rule, against literal references.

* The continuous tracker against a brute force that sub-samples every step finely (positions
  interpolated on the straight segment the model flies) and walks every pair through the
  sub-samples.
* Hand-made crossings that pass between two samples.
* :class:`CooldownCounter` against the authors' rule written out with a dense n x n matrix.
"""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest

from atnp_sumo.air.conflicts import (
    DEFAULT_THRESHOLDS,
    LOS_M,
    NMAC_M,
    CooldownCounter,
    EncounterTracker,
    close_pairs,
)
from atnp_sumo.air.kinematics import advance

DT, SPEED = 10.0, 90.0
STEP_M = DT * SPEED


def random_traffic(rng, n=30, steps=40, levels=2, side=8000.0):
    """Samples (t, x, y, level, airborne) of agents flying the unicycle model with random turns,
    landing and taking off at random (a takeoff is a fresh position on a random level)."""
    x, y = rng.uniform(0, side, n), rng.uniform(0, side, n)
    heading = rng.uniform(-np.pi, np.pi, n)
    level = rng.integers(0, levels, n)
    airborne = rng.random(n) < 0.8
    samples = [(0.0, x.copy(), y.copy(), level.copy(), airborne.copy())]
    for k in range(1, steps + 1):
        omega = rng.choice([-0.04, 0.0, 0.04], n)
        x, y, heading = advance(x, y, heading, omega, speed=SPEED, dt=DT, omega_max=0.04,
                                mask=airborne)
        # Keep the traffic inside the box: turn around at the walls.
        out = (x < 0) | (x > side) | (y < 0) | (y > side)
        heading = np.where(out, np.angle(np.exp(1j * (heading + np.pi))), heading)
        land = airborne & (rng.random(n) < 0.03)
        takeoff = ~airborne & (rng.random(n) < 0.2)
        airborne = (airborne & ~land) | takeoff
        x = np.where(takeoff, rng.uniform(0, side, n), x)
        y = np.where(takeoff, rng.uniform(0, side, n), y)
        level = np.where(takeoff, rng.integers(0, levels, n), level)
        samples.append((k * DT, x.copy(), y.copy(), level.copy(), airborne.copy()))
    return samples


def subsampled_entries(samples, radius, m):
    """Brute force: per step, the pairs that enter ``radius`` at one of ``m`` sub-samples.

    Inside a step an agent airborne on its level at both ends is on the straight segment between
    the two samples; one that took off is there only at the step's end (the last sub-sample), one
    that lands is gone after the step's start. Returns {(step, i, j)}.
    """
    entries = set()
    n = len(samples[0][1])
    inside = np.zeros((n, n), dtype=bool)
    t0, x0, y0, lev0, air0 = samples[0]
    for i in range(n):
        for j in range(i + 1, n):
            inside[i, j] = (air0[i] and air0[j] and lev0[i] == lev0[j]
                            and np.hypot(x0[j] - x0[i], y0[j] - y0[i]) < radius)
            if inside[i, j]:
                entries.add((0, i, j))  # the first sample starts its encounters
    for k in range(1, len(samples)):
        _, xa, ya, la, aa = samples[k - 1]
        _, xb, yb, lb, ab = samples[k]
        across = aa & ab & (la == lb)
        for sub in range(1, m + 1):
            s = sub / m
            present = ab if sub == m else across
            px = np.where(across, xa + s * (xb - xa), xb)
            py = np.where(across, ya + s * (yb - ya), yb)
            d = np.hypot(px[None, :] - px[:, None], py[None, :] - py[:, None])
            now = (present[:, None] & present[None, :] & (lb[:, None] == lb[None, :])
                   & (d < radius))
            now = np.triu(now, 1)
            for i, j in zip(*np.nonzero(now & ~inside), strict=True):
                entries.add((k, int(i), int(j)))
            inside = now
    return entries


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_continuous_encounters_equal_a_fine_subsampling(seed):
    rng = np.random.default_rng(seed)
    samples = random_traffic(rng)
    tracker = EncounterTracker()
    ours = {name: {} for name in DEFAULT_THRESHOLDS}
    for k, (t, x, y, level, airborne) in enumerate(samples):
        events = tracker.update(t, x, y, level, airborne)
        for name, ev in events.items():
            for i, j, d, te in zip(ev.i.tolist(), ev.j.tolist(), ev.distance.tolist(),
                                   ev.t.tolist(), strict=True):
                ours[name][(k, i, j)] = d
                assert (k - 1) * DT - 1e-9 <= te <= k * DT + 1e-9 or k == 0
    m = 100
    for name, radius in DEFAULT_THRESHOLDS.items():
        ref = subsampled_entries(samples, radius, m)
        assert ref <= set(ours[name])  # every entry the fine sampling sees, at its step
        # What only the exact minimum finds is a graze shorter than a sub-step: its minimum is
        # within the separation change of one sub-step (at most 2 step lengths / m) of the radius.
        for key in set(ours[name]) - ref:
            assert ours[name][key] > radius - 2 * STEP_M / m
        assert tracker.counts[name] == len(ours[name])
        assert tracker.counts[name] >= tracker.sampled_counts[name]
    # This traffic is dense enough that sampling misses some (the point of the exercise).
    assert tracker.counts["nmac"] + tracker.counts["los"] > (
        tracker.sampled_counts["nmac"] + tracker.sampled_counts["los"])


def fly_pair(tracker, a0, a1, b0, b1, *, t0=0.0):
    """Two agents on one level sampled at the ends of one step (plus nothing else)."""
    level, airborne = np.zeros(2, np.int64), np.ones(2, bool)
    tracker.update(t0, np.array([a0[0], b0[0]]), np.array([a0[1], b0[1]]), level, airborne)
    return tracker.update(t0 + DT, np.array([a1[0], b1[0]]), np.array([a1[1], b1[1]]), level,
                          airborne)


def test_head_on_pass_between_samples_is_an_nmac():
    # 1,000 m apart before, 800 m apart after (passed each other): at the samples only a LOS.
    tracker = EncounterTracker()
    ev = fly_pair(tracker, (0.0, 0.0), (900.0, 0.0), (1000.0, 60.0), (100.0, 60.0))
    assert tracker.sampled_counts == {"los": 1, "nmac": 0}
    assert tracker.counts == {"los": 1, "nmac": 1}
    nmac = ev["nmac"]
    # Closest approach: relative motion closes 1,000 m at 1,800 m per step -> s = 5/9.
    assert nmac.t[0] == pytest.approx(DT * 1000 / 1800)
    assert nmac.distance[0] == pytest.approx(60.0)
    assert (nmac.x[0], nmac.y[0]) == (pytest.approx(500.0), pytest.approx(30.0))
    # The LOS started between the samples too: it is dated inside the step.
    assert 0.0 < ev["los"].t[0] < DT


def test_offset_head_on_that_both_samples_miss_is_a_los():
    # 500 m abeam: 1,030 m apart before and after the pass, 500 m at mid-step.
    tracker = EncounterTracker()
    ev = fly_pair(tracker, (0.0, 0.0), (900.0, 0.0), (900.0, 500.0), (0.0, 500.0))
    assert tracker.sampled_counts == {"los": 0, "nmac": 0}
    assert tracker.counts == {"los": 1, "nmac": 0}
    assert ev["los"].t[0] == pytest.approx(DT / 2)
    assert ev["los"].distance[0] == pytest.approx(500.0)


def test_an_encounter_that_goes_on_is_not_counted_again():
    tracker = EncounterTracker()
    level, airborne = np.zeros(2, np.int64), np.ones(2, bool)
    # Side by side 500 m apart, flying together: one LOS for the whole time.
    for k in range(10):
        x = np.array([k * STEP_M, k * STEP_M])
        tracker.update(k * DT, x, np.array([0.0, 500.0]), level, airborne)
    assert tracker.counts == {"los": 1, "nmac": 0}


def test_a_takeoff_is_checked_at_the_step_end_only():
    tracker = EncounterTracker()
    level = np.zeros(2, np.int64)
    # Agent 1 stands at the pad that agent 0 overflies during the step, then takes off away.
    tracker.update(0.0, np.array([-450.0, 0.0]), np.zeros(2), level, np.array([True, False]))
    tracker.update(DT, np.array([450.0, 0.0]), np.array([0.0, 5000.0]), level,
                   np.array([True, True]))
    assert tracker.counts == {"los": 0, "nmac": 0}
    # A takeoff ending 850 m abeam of the other's mid-step point, 962 m from its end point:
    # seen at the end only, it is no LOS (held fixed at its end for the whole step, it would be).
    tracker = EncounterTracker()
    tracker.update(0.0, np.array([-450.0, 0.0]), np.array([0.0, 0.0]), level,
                   np.array([True, False]))
    tracker.update(DT, np.array([450.0, 0.0]), np.array([0.0, 850.0]), level,
                   np.array([True, True]))
    assert tracker.counts == {"los": 0, "nmac": 0}


def test_refining_dt_does_not_change_the_count():
    # The same straight-line traffic sampled every 10 s and every 1 s: the same encounters.
    rng = np.random.default_rng(5)
    n = 25
    x0, y0 = rng.uniform(0, 6000, n), rng.uniform(0, 6000, n)
    h = rng.uniform(-np.pi, np.pi, n)
    counts = []
    for sub in (1, 10):
        tracker = EncounterTracker()
        for k in range(20 * sub + 1):
            t = k * DT / sub
            tracker.update(t, x0 + SPEED * t * np.cos(h), y0 + SPEED * t * np.sin(h),
                           np.zeros(n, np.int64), np.ones(n, bool))
        counts.append(dict(tracker.counts))
    assert counts[0] == counts[1]
    assert counts[0]["los"] > 0


# ----------------------------------------------------------------------------------------------
# The authors' cooldown rule, literally


def dense_cooldown(samples, thresholds, cooldown_s=60.0, reset_s=20.0, reset_columns=True):
    """The authors' rule in their own order, on an n x n matrix: at every sample the cooldowns
    fall by the time elapsed (never below 0), every grounded agent's row and column are set to
    ``reset_s``, an event counts for each ordered pair on one level whose cooldown is 0 and whose
    distance is below the threshold, and a LOS sets the pair's cooldown to ``cooldown_s``.
    ``reset_columns=False`` is the row-only variant this project once counted."""
    n = len(samples[0][1])
    grounded = ~samples[0][4]
    cd = np.zeros((n, n))
    cd[grounded, :] = reset_s  # the fleet starts on the ground
    if reset_columns:
        cd[:, grounded] = reset_s
    counts = {name: 0 for name in thresholds}
    t_prev = samples[0][0]
    for t, x, y, level, airborne in samples[1:]:
        cd = np.maximum(cd - (t - t_prev), 0.0)
        t_prev = t
        cd[~airborne, :] = reset_s
        if reset_columns:
            cd[:, ~airborne] = reset_s
        los_hits = []
        for a in range(n):
            for b in range(n):
                if a == b or level[a] != level[b] or cd[a, b] != 0.0:
                    continue
                d = np.hypot(x[b] - x[a], y[b] - y[a])
                for name, r in thresholds.items():
                    if d < r:
                        counts[name] += 1
                if d < thresholds["los"]:
                    los_hits.append((a, b))
        for a, b in los_hits:
            cd[a, b] = cooldown_s
    return {name: c / 2.0 for name, c in counts.items()}


@pytest.mark.parametrize("seed", [1, 4, 7, 11, 23])
def test_cooldown_counter_equals_the_literal_rule(seed):
    # Random fleets with frequent landings and takeoffs, so the column reset matters.
    rng = np.random.default_rng(seed)
    n = 18
    samples = random_traffic(rng, n=n, steps=40, side=5000.0)
    samples[0] = (0.0, *samples[0][1:3], samples[0][3], np.zeros(n, bool))  # all on the ground
    counter = CooldownCounter()
    counter.start(0.0, n)
    for t, x, y, level, airborne in samples[1:]:
        i, j, d = close_pairs(x, y, level, airborne, LOS_M)
        counter.update(t, i, j, d, airborne)
    want = dense_cooldown(samples, DEFAULT_THRESHOLDS)
    assert counter.counts == want
    assert want["los"] > 0
    assert all(float(v).is_integer() for v in want.values())  # symmetric: both orders agree
    # The traffic is busy enough that the row-only variant counts more: the test can tell them.
    assert dense_cooldown(samples, DEFAULT_THRESHOLDS, reset_columns=False)["los"] > want["los"]


def test_cooldown_counter_equals_the_literal_rule_with_uneven_steps():
    # The run's clock need not tick evenly (door-to-door runs step at SUMO's pace).
    rng = np.random.default_rng(3)
    n = 14
    samples = random_traffic(rng, n=n, steps=30, side=4000.0)
    times = np.cumsum(rng.choice([5.0, 10.0, 15.0, 25.0], len(samples)))
    samples = [(float(t), *rest) for t, (_, *rest) in zip(times, samples, strict=True)]
    samples[0] = (samples[0][0], *samples[0][1:4], np.zeros(n, bool))
    counter = CooldownCounter()
    counter.start(samples[0][0], n)
    for t, x, y, level, airborne in samples[1:]:
        i, j, d = close_pairs(x, y, level, airborne, LOS_M)
        counter.update(t, i, j, d, airborne)
    want = dense_cooldown(samples, DEFAULT_THRESHOLDS)
    assert counter.counts == want
    assert want["los"] > 0


def test_cooldown_needs_the_start():
    with pytest.raises(ValueError, match="start"):
        CooldownCounter().update(10.0, np.array([0]), np.array([1]), np.array([100.0]),
                                 np.ones(2, bool))


def test_cooldown_by_hand():
    # A pair that stays 100 m apart for 15 checks: events at the 2nd check (the first is skipped:
    # both just took off), then every 60 s: checks 2, 8, 14 -> 3 LOS and 3 NMAC per order.
    counter = CooldownCounter({"los": LOS_M, "nmac": NMAC_M})
    counter.start(0.0, 2)
    for k in range(1, 16):
        counter.update(k * DT, np.array([0]), np.array([1]), np.array([100.0]),
                       np.ones(2, bool))
    assert counter.counts == {"los": 3.0, "nmac": 3.0}
    # Agent 1 lands and takes off again: its row (1, 0) and its column (0, 1) are reset, so the
    # next check skips the pair in both orders (a row-only reset would count half an event).
    counter = CooldownCounter()
    counter.start(0.0, 2)
    counter.update(10.0, np.empty(0, np.int64), np.empty(0, np.int64), np.empty(0),
                   np.array([True, False]))
    counter.update(20.0, np.array([0]), np.array([1]), np.array([500.0]), np.ones(2, bool))
    assert counter.counts["los"] == 0.0
    counter.update(30.0, np.array([0]), np.array([1]), np.array([500.0]), np.ones(2, bool))
    assert counter.counts["los"] == 1.0


def test_a_long_jump_does_not_hide_or_flood_pairs():
    # 300 agents flying; one jumps 50 km between two samples through the middle of the others.
    rng = np.random.default_rng(9)
    n = 300
    x0, y0 = rng.uniform(0, 30_000, n), rng.uniform(0, 30_000, n)
    h = rng.uniform(-np.pi, np.pi, n)
    x1, y1 = x0 + STEP_M * np.cos(h), y0 + STEP_M * np.sin(h)
    x0[0], y0[0], x1[0], y1[0] = -10_000.0, 15_000.0, 40_000.0, 15_000.0
    level, airborne = np.zeros(n, np.int64), np.ones(n, bool)
    from atnp_sumo.air.conflicts import swept_pairs

    got = swept_pairs(x0, y0, x1, y1, level, airborne, airborne, LOS_M)
    want = []
    for i in range(n):
        for j in range(i + 1, n):
            s = np.linspace(0.0, 1.0, 2001)
            d = np.hypot((x0[j] - x0[i]) + s * ((x1[j] - x0[j]) - (x1[i] - x0[i])),
                         (y0[j] - y0[i]) + s * ((y1[j] - y0[j]) - (y1[i] - y0[i])))
            if d.min() < LOS_M - 1.0:
                want.append((i, j))
    pairs = set(zip(got.i.tolist(), got.j.tolist(), strict=True))
    assert set(want) <= pairs
    assert any(i == 0 for i, _ in pairs)  # the jumper's pairs are found


# ----------------------------------------------------------------------------------------------
# The compiled sweep against the tree-based reference: every number bit-identical


def _assert_same_pairs(got, want):
    for name in ("i", "j", "d_min", "d_end", "s", "x", "y", "across"):
        a, b = getattr(got, name), getattr(want, name)
        assert a.dtype == b.dtype, name
        np.testing.assert_array_equal(a, b, err_msg=name)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_the_compiled_sweep_is_the_reference_bit_for_bit(seed):
    from atnp_sumo.air.conflicts import swept_pairs, swept_pairs_reference

    rng = np.random.default_rng(seed)
    n = [40, 150, 400, 1200][seed]
    side = [4000.0, 9000.0, 12000.0, 20000.0][seed]
    x0, y0 = rng.uniform(0, side, n), rng.uniform(-side, 0, n)  # negative cells too
    h = rng.uniform(-np.pi, np.pi, n)
    step = rng.uniform(890.0, 900.0, n)
    x1, y1 = x0 + step * np.cos(h), y0 + step * np.sin(h)
    jumpers = rng.choice(n, size=max(1, n // 80), replace=False)  # a few long segments
    x1[jumpers] += rng.uniform(-30_000, 30_000, jumpers.size)
    level = rng.integers(0, 3, n)
    airborne = rng.random(n) < 0.9
    across = rng.random(n) < 0.85  # some took off this step: seen at the end only
    x0[~airborne] = np.nan  # positions of grounded agents are ignored
    x1[~airborne] = np.nan
    for radius in (LOS_M, NMAC_M, 3000.0):
        want = swept_pairs_reference(x0, y0, x1, y1, level, airborne, across, radius)
        got = swept_pairs(x0, y0, x1, y1, level, airborne, across, radius)
        assert len(want.i) > 0
        _assert_same_pairs(got, want)


def test_the_compiled_sweep_in_a_formation():
    # 100 aircraft leaving one vertiport together: every pair is a candidate
    from atnp_sumo.air.conflicts import swept_pairs, swept_pairs_reference

    rng = np.random.default_rng(8)
    n = 300
    x0, y0 = rng.normal(0, 300, n), rng.normal(0, 300, n)
    heading = 0.3 + rng.normal(0, 0.02, n)
    x1, y1 = x0 + 900 * np.cos(heading), y0 + 900 * np.sin(heading)
    level, airborne = np.zeros(n, np.int64), np.ones(n, bool)
    want = swept_pairs_reference(x0, y0, x1, y1, level, airborne, airborne, LOS_M)
    got = swept_pairs(x0, y0, x1, y1, level, airborne, airborne, LOS_M)
    assert len(want.i) > n * (n - 1) / 4
    _assert_same_pairs(got, want)


def test_the_compiled_sweep_falls_back_beyond_its_grid():
    from atnp_sumo.air.conflicts import swept_pairs, swept_pairs_reference

    x = np.array([0.0, 500.0, 5e12])
    y = np.array([0.0, 0.0, 0.0])
    level, airborne = np.zeros(3, np.int64), np.ones(3, bool)
    want = swept_pairs_reference(x, y, x, y, level, airborne, airborne, LOS_M)
    _assert_same_pairs(swept_pairs(x, y, x, y, level, airborne, airborne, LOS_M), want)
    assert want.i.tolist() == [0] and want.j.tolist() == [1]


def test_numbas_hypot_is_numpys():
    # the compiled sweep's distances are numba's np.hypot: the same C library call as numpy's
    from numba import njit

    @njit
    def hypots(a, b):
        out = np.empty(a.size)
        for k in range(a.size):
            out[k] = np.hypot(a[k], b[k])
        return out

    rng = np.random.default_rng(0)
    a, b = rng.normal(0, 1000, 200_000), rng.normal(0, 1000, 200_000)
    np.testing.assert_array_equal(hypots(a, b), np.hypot(a, b))


def uneven_traffic(rng, n, steps, levels, side, jumps=True):
    """:func:`random_traffic` on an uneven clock (5 to 25 s steps), the fleet on the ground at
    the start, and (``jumps``) a few agents jumping kilometres between two samples (long
    segments, which the compiled engine checks against their whole level)."""
    samples = random_traffic(rng, n=n, steps=steps, levels=levels, side=side)
    times = np.cumsum(rng.choice([5.0, 10.0, 15.0, 25.0], len(samples)))
    out = []
    for k, (t, (_, x, y, level, airborne)) in enumerate(zip(times, samples, strict=True)):
        x, y = x.copy(), y.copy()
        if jumps and k % 7 == 3:
            jumper = rng.choice(n, size=max(1, n // 60), replace=False)
            x[jumper] += rng.uniform(-3 * side, 3 * side, jumper.size)
        out.append((float(t), x, y, level, np.zeros(n, bool) if k == 0 else airborne))
    return out


def track_with(engine, samples, continuous=True, threads=None):
    n = len(samples[0][1])
    tracker = EncounterTracker(continuous=continuous, engine=engine, threads=threads)
    counter = CooldownCounter()
    counter.start(samples[0][0], n)
    events, active = [], []
    for t, x, y, level, airborne in samples:
        found = tracker.update(t, x, y, level, airborne, cooldown=counter)
        events.append({name: tuple(getattr(e, f).tolist() for f in
                                   ("t", "i", "j", "distance", "level", "x", "y"))
                       for name, e in found.items()})
        active.append({name: tuple(a.tolist() for a in tracker.active_pairs(name))
                       for name in tracker.thresholds})
    return tracker, counter, events, active


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4, 5])
@pytest.mark.parametrize("continuous", [True, False])
def test_the_fused_tracker_is_the_reference_event_for_event(seed, continuous):
    # Random fleets that land and take off, on an uneven clock, over one to six levels, with
    # jumps: every event (time, pair, distance, level, place), every set of active pairs and
    # every count (sampled and cooldown too) is the numpy reference's, bit for bit.
    rng = np.random.default_rng(seed)
    n = [12, 40, 90, 150, 260, 400][seed]
    levels = [1, 2, 3, 4, 6, 2][seed]
    side = [2500.0, 4000.0, 6000.0, 7000.0, 9000.0, 9000.0][seed]
    samples = uneven_traffic(rng, n, 35, levels, side)
    fused, fused_cool, fused_events, fused_active = track_with("compiled", samples, continuous)
    ref, ref_cool, ref_events, ref_active = track_with("reference", samples, continuous)
    assert fused_events == ref_events
    assert fused_active == ref_active
    assert fused.counts == ref.counts and fused.sampled_counts == ref.sampled_counts
    assert fused_cool.counts == ref_cool.counts
    assert ref.counts["los"] > 0 and ref_cool.counts["los"] > 0
    _assert_same_pairs(fused.last_pairs, ref.last_pairs)
    # the cooldown count is the authors' rule written out
    assert fused_cool.counts == dense_cooldown(samples, DEFAULT_THRESHOLDS)


@pytest.mark.parametrize("seed", [0, 3, 4, 5])
@pytest.mark.parametrize("continuous", [True, False])
def test_the_tracker_on_threads_is_the_serial_pass_bit_for_bit(seed, continuous, monkeypatch):
    # Rows spread over 2 and 3 threads in 1 to 8 blocks each (uneven blocks, blocks of no
    # airborne agent, more blocks than rows): the same events, active pairs, counts, cooldown
    # state and the same bytes of the carried keys as one serial pass.
    from atnp_sumo.air import conflicts, conflicts_kernel

    calls = []
    threaded = conflicts_kernel.track_step_threaded

    def spy(threads, *args, **kwargs):
        calls.append(threads)
        return threaded(threads, *args, **kwargs)

    monkeypatch.setattr(conflicts, "PARALLEL_MIN_AIRBORNE", 0)
    monkeypatch.setattr(conflicts, "PARALLEL_MIN_CANDIDATES", 0)
    monkeypatch.setattr(conflicts, "track_step_threaded", spy)
    rng = np.random.default_rng(seed)
    n = [12, 40, 90, 150, 260, 400][seed]
    levels = [1, 2, 3, 4, 6, 2][seed]
    side = [2500.0, 4000.0, 6000.0, 7000.0, 9000.0, 9000.0][seed]
    samples = uneven_traffic(rng, n, 35, levels, side)
    serial = track_with("compiled", samples, continuous, threads=1)
    assert not calls
    for threads, blocks in ((2, 1), (2, 8), (3, 3), (3, 300)):
        monkeypatch.setattr(conflicts_kernel, "ROW_BLOCKS_PER_THREAD", blocks)
        spread = track_with("compiled", samples, continuous, threads=threads)
        assert calls and set(calls) == {threads}
        calls.clear()
        assert spread[2:] == serial[2:]
        assert spread[0].counts == serial[0].counts
        assert spread[0].sampled_counts == serial[0].sampled_counts
        assert spread[1].counts == serial[1].counts
        assert spread[0]._keys.tobytes() == serial[0]._keys.tobytes()
        assert spread[0]._ptr.tolist() == serial[0]._ptr.tolist()
        for got, want in zip(spread[1]._grouped_los(), serial[1]._grouped_los(), strict=True):
            assert got.tobytes() == want.tobytes()
    assert serial[0].counts["los"] > 0 and serial[1].counts["los"] > 0


def test_the_tracker_takes_threads_from_its_threshold_only(monkeypatch):
    from atnp_sumo.air import conflicts

    calls = []
    monkeypatch.setattr(conflicts, "track_step_threaded",
                        lambda threads, *args, shared: calls.append(threads) or
                        conflicts_kernel_step(*args))
    # six aircraft in one cell: 15 candidate pairs, 10 with one of them on the ground
    monkeypatch.setattr(conflicts, "PARALLEL_MIN_AIRBORNE", 6)
    monkeypatch.setattr(conflicts, "PARALLEL_MIN_CANDIDATES", 15)
    x, level = np.arange(6) * 100.0, np.zeros(6, np.int64)
    tracker = EncounterTracker(threads=2)
    tracker.update(0.0, x, x, level, np.arange(6) < 5)  # 5 airborne, 10 candidates: serial
    assert not calls
    tracker.update(10.0, x, x, level, np.ones(6, bool))  # both thresholds met exactly
    assert calls == [2]
    monkeypatch.setattr(conflicts, "PARALLEL_MIN_CANDIDATES", 16)
    tracker.update(20.0, x, x, level, np.ones(6, bool))  # one candidate short: serial
    monkeypatch.setattr(conflicts, "PARALLEL_MIN_CANDIDATES", 15)
    monkeypatch.setattr(conflicts, "PARALLEL_MIN_AIRBORNE", 7)
    tracker.update(30.0, x, x, level, np.ones(6, bool))  # one aircraft short: serial
    assert calls == [2]
    assert EncounterTracker().threads is None  # numba's count in the main thread, by default
    for bad in (0, -1, 1.5, True, "2"):
        with pytest.raises(ValueError, match="threads"):
            EncounterTracker(threads=bad)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_the_candidate_count_is_the_pairs_in_neighbouring_cells(seed):
    # candidate_pairs against every pair of agents on one level in cells at most one apart
    from atnp_sumo.air.conflicts import _segments, _sweep_grid
    from atnp_sumo.air.conflicts_kernel import candidate_pairs, track_grid

    rng = np.random.default_rng(seed)
    n = [2, 60, 300, 800][seed]
    x0, y0 = rng.uniform(0, 20_000, n), rng.uniform(0, 20_000, n)
    heading = rng.uniform(-np.pi, np.pi, n)
    x1, y1 = x0 + 500 * np.cos(heading), y0 + 500 * np.sin(heading)
    level = rng.integers(0, 3, n)
    airborne = rng.random(n) < 0.8
    across = airborne & (rng.random(n) < 0.7)
    sx, sy, x1, y1, level, airborne, across = _segments(x0, y0, x1, y1, level, airborne, across)
    half, usual, grid = _sweep_grid(sx, sy, x1, y1, level, airborne, LOS_M)
    shared = track_grid(sx, sy, x1, y1, level, airborne, half, usual, LOS_M, grid)
    cell = (LOS_M + 2.0 * usual) * (1.0 + 1e-9) + 1e-6
    cx, cy = np.floor((sx + x1) / 2 / cell), np.floor((sy + y1) / 2 / cell)
    want = sum(1 for a in range(n) for b in range(a + 1, n)
               if airborne[a] and airborne[b] and level[a] == level[b]
               and abs(cx[a] - cx[b]) <= 1 and abs(cy[a] - cy[b]) <= 1)
    assert candidate_pairs(*shared) == want
    assert seed == 0 or want > 0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_threaded_step_returns_the_serial_steps_arrays_byte_for_byte(seed, monkeypatch):
    # Every output of track_step_threaded, the raw events in their order included, against
    # track_step on the same arguments, at every step: with and without the cooldown rule,
    # both conflict rules, three thresholds, steps beyond the grid's keys, 2 to 4 threads and
    # up to more blocks than rows.
    from atnp_sumo.air import conflicts, conflicts_kernel

    serial = conflicts_kernel.track_step
    compared = []

    def both(*args, shared):
        want = serial(*args, shared=shared)
        # the kernel on its own grid and the threads on theirs, against the tracker's call
        outputs = [serial(*args)]
        for threads, blocks in ((2, 1), (3, 5), (4, 300)):
            monkeypatch.setattr(conflicts_kernel, "ROW_BLOCKS_PER_THREAD", blocks)
            outputs.append(conflicts_kernel.track_step_threaded(threads, *args))
        for got in outputs:
            for index, (g, w) in enumerate(zip(got, want, strict=True)):
                assert g.dtype == w.dtype and g.shape == w.shape, index
                assert g.tobytes() == w.tobytes(), index
        compared.append((args[10], want[1].shape[1]))
        return want

    monkeypatch.setattr(conflicts, "track_step", both)
    rng = np.random.default_rng(40 + seed)
    n = [7, 120, 300][seed]
    samples = uneven_traffic(rng, n, 16, [1, 2, 3][seed], [1500.0, 4000.0, 6000.0][seed])
    if seed == 2:  # a few steps beyond the grid's keys
        samples = [(t, x + (5e12 if k % 5 == 2 else 0.0), y, level, airborne)
                   for k, (t, x, y, level, airborne) in enumerate(samples)]
    thresholds = {"los": LOS_M, "mid": 400.0, "nmac": NMAC_M}
    for continuous in (True, False):
        for cooled in (True, False):
            tracker = EncounterTracker(thresholds, continuous=continuous, threads=1)
            counter = CooldownCounter() if cooled else None
            if cooled:
                counter.start(samples[0][0], n)
            for t, x, y, level, airborne in samples:
                tracker.update(t, x, y, level, airborne, cooldown=counter)
    assert len(compared) == 4 * len(samples)
    assert sum(events for _, events in compared) > 0
    assert (not all(grid for grid, _ in compared)) == (seed == 2)


def test_a_forked_child_tracks_on_threads_too(monkeypatch):
    # The pools' threads do not survive a fork: the child makes its own, not waits for ever.
    import os
    import signal

    from atnp_sumo.air import conflicts

    monkeypatch.setattr(conflicts, "PARALLEL_MIN_AIRBORNE", 0)
    monkeypatch.setattr(conflicts, "PARALLEL_MIN_CANDIDATES", 0)
    x, level, airborne = np.arange(6) * 100.0, np.zeros(6, np.int64), np.ones(6, bool)

    def track():
        tracker = EncounterTracker(threads=2)
        for t in (0.0, 10.0, 20.0):
            tracker.update(t, x + t, x, level, airborne)
        return tracker.counts

    parent = track()  # the pool exists now
    pid = os.fork()
    if pid == 0:  # the child
        signal.alarm(60)
        os._exit(0 if track() == parent else 1)
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            break
        time.sleep(0.05)
    else:
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        raise AssertionError("the forked child waited on its parent's pool")
    assert os.waitstatus_to_exitcode(status) == 0


def test_a_small_step_leaves_numbas_thread_pool_unstarted():
    # The sizes are tested before numba is asked its thread count (which starts its pool).
    code = """
import numpy as np
from numba.np.ufunc import parallel
from atnp_sumo.air.conflicts import EncounterTracker
x, level, airborne = np.arange(5) * 100.0, np.zeros(5, np.int64), np.ones(5, bool)
tracker = EncounterTracker()
for t in (0.0, 10.0):
    tracker.update(t, x, x, level, airborne)
print(parallel._is_initialized)
"""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    assert done.stdout.strip() == "False"


def conflicts_kernel_step(*args):
    from atnp_sumo.air.conflicts_kernel import track_step

    return track_step(*args)


def test_the_fused_tracker_in_a_formation():
    # 200 aircraft leaving two vertiports together: nearly every candidate is a pair
    rng = np.random.default_rng(3)
    n = 200
    x, y = rng.normal(0, 300, n), rng.normal(0, 300, n)
    x[n // 2:] += 1500.0
    heading = rng.choice([0.3, 2.0], n) + rng.normal(0, 0.02, n)
    samples = []
    for k in range(12):
        samples.append((10.0 * k, x.copy(), y.copy(), np.zeros(n, np.int64),
                        np.ones(n, bool) if k else np.zeros(n, bool)))
        x, y = x + 900 * np.cos(heading), y + 900 * np.sin(heading)
    fused = track_with("compiled", samples)
    ref = track_with("reference", samples)
    assert fused[2:] == ref[2:]
    assert fused[0].counts == ref[0].counts and fused[1].counts == ref[1].counts
    assert len(ref[0].last_pairs.i) > 1000
    # and on threads (the formation's first rows hold most of its pairs)
    from atnp_sumo.air import conflicts

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(conflicts, "PARALLEL_MIN_AIRBORNE", 0)
        patch.setattr(conflicts, "PARALLEL_MIN_CANDIDATES", 0)
        spread = track_with("compiled", samples, threads=2)
    assert spread[2:] == ref[2:]
    assert spread[0].counts == ref[0].counts and spread[1].counts == ref[1].counts


def test_the_fused_tracker_falls_back_beyond_its_grid():
    x = np.array([0.0, 500.0, 5e12, 5e12 + 100.0])
    y = np.zeros(4)
    level, airborne = np.zeros(4, np.int64), np.ones(4, bool)
    samples = [(0.0, x, y, level, airborne), (10.0, x + 1.0, y, level, airborne)]
    fused, ref = track_with("compiled", samples), track_with("reference", samples)
    assert fused[2:] == ref[2:]
    assert fused[0].counts == {"los": 2, "nmac": 1}  # 500 m and 100 m apart


def test_the_fused_tracker_with_the_standalone_cooldown():
    # The counter checked by the tracker on some steps and on its own on others: one state.
    rng = np.random.default_rng(6)
    samples = uneven_traffic(rng, 60, 30, 2, 3000.0, jumps=False)
    n = 60
    tracker, counter = EncounterTracker(), CooldownCounter()
    counter.start(samples[0][0], n)
    for k, (t, x, y, level, airborne) in enumerate(samples):
        if k % 3:
            tracker.update(t, x, y, level, airborne, cooldown=counter)
        else:
            tracker.update(t, x, y, level, airborne)
            i, j, d = close_pairs(x, y, level, airborne, LOS_M)
            counter.update(t, i, j, d, airborne)
    assert counter.counts == dense_cooldown(samples, DEFAULT_THRESHOLDS)
    assert counter.counts["los"] > 0


def test_the_tracker_rejects_a_bad_engine_or_cooldown():
    with pytest.raises(ValueError, match="engine"):
        EncounterTracker(engine="fast")
    tracker = EncounterTracker({"los": 500.0})
    counter = CooldownCounter()
    x, level, airborne = np.zeros(2), np.zeros(2, np.int64), np.ones(2, bool)
    with pytest.raises(ValueError, match="start"):
        tracker.update(0.0, x, x, level, airborne, cooldown=counter)
    counter.start(0.0, 2)
    with pytest.raises(ValueError, match="exceed"):
        tracker.update(0.0, x, x, level, airborne, cooldown=counter)
    counter = CooldownCounter({"los": 400.0})
    counter.start(0.0, 3)
    with pytest.raises(ValueError, match="3 agents"):
        tracker.update(0.0, x, x, level, airborne, cooldown=counter)


@pytest.mark.parametrize("events", [0, 1, 5, 63, 64, 65, 3000])
def test_the_kernels_events_come_out_by_threshold_then_pair(events):
    # _events_in_order (an insertion sort below 64 events, two counting passes from 64) against
    # numpy's lexsort of the same rows: a block's rows, in row order, shuffled within each row
    from atnp_sumo.air.conflicts_kernel import _events_in_order

    rng = np.random.default_rng(events)
    n, nt, first_row, end_row = 500, 3, 120, 260
    keys = rng.choice((end_row - first_row) * n * nt, size=events, replace=False)
    k, rest = keys // ((end_row - first_row) * n), keys % ((end_row - first_row) * n)
    i, j = first_row + rest // n, rest % n
    rows = np.argsort(i + rng.random(events) * 0.5, kind="stable")  # by row, any order within
    ev_int = np.column_stack((k, i, j))[rows].astype(np.int64)
    pair, count = _events_in_order(np.vstack((ev_int, np.full((7, 3), -9))), events, nt, n,
                                   first_row, end_row)
    want = np.lexsort((ev_int[:, 2], ev_int[:, 1], ev_int[:, 0]))
    assert pair.tolist() == ev_int[want][:, 1:].T.tolist()
    assert count.tolist() == np.bincount(ev_int[:, 0], minlength=nt).tolist()


def test_the_events_keep_the_step_they_were_found_in():
    # they are put in time order when first read: by then the fleet's arrays have moved on
    x, y = np.array([0.0, 100.0, 5000.0, 5060.0]), np.zeros(4)
    level, airborne = np.array([0, 0, 2, 2]), np.ones(4, bool)
    tracker = EncounterTracker()
    events = tracker.update(0.0, x, y, level, airborne)
    assert len(events["los"]) == 2 and len(events["nmac"]) == 2  # counted, nothing read yet
    level[:], x[:], y[:] = 7, 1e6, 1e6
    later = tracker.update(10.0, x, y, level, airborne)  # and the tracker has moved on
    assert len(later["los"]) == 6
    los = events["los"]
    assert los.i.tolist() == [0, 2] and los.j.tolist() == [1, 3]
    assert los.level.tolist() == [0, 2] and los.x.tolist() == [50.0, 5030.0]
    assert los.distance.tolist() == [100.0, 60.0] and los.t.tolist() == [0.0, 0.0]
    assert los.y.tolist() == [0.0, 0.0] and los.i is los.i  # ordered once
