"""The fleet state, the paper's unicycle kinematics, the greedy plan and its rollout."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from atnp_sumo.air.fleet import FleetState
from atnp_sumo.air.kinematics import (
    advance,
    bearing,
    distance,
    greedy_rollout,
    greedy_turn_rate,
    min_turn_radius,
    within_landing_radius,
    wrap_angle,
)

# The paper's "Experiment Parameters".
V, DT, OMEGA_MAX, D_LAND = 90.0, 10.0, 0.04, 1700.0
PAPER = {"speed": V, "dt": DT, "omega_max": OMEGA_MAX}

finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)
angles = st.floats(-50.0, 50.0, allow_nan=False, allow_infinity=False)


def arr(*values):
    return np.array(values, dtype=np.float64)


# ----------------------------------------------------------------------------------------------
# FleetState


def test_grounded_fleet_stands_at_its_vertiports():
    fleet = FleetState.grounded([2, 0, 2], [0.0, 10.0, 20.0], [5.0, 15.0, 25.0])
    np.testing.assert_array_equal(fleet.x, [20.0, 0.0, 20.0])
    np.testing.assert_array_equal(fleet.y, [25.0, 5.0, 25.0])
    np.testing.assert_array_equal(fleet.grounded_at, [2, 0, 2])
    for name in ("passenger", "target", "assigned"):
        np.testing.assert_array_equal(getattr(fleet, name), [-1, -1, -1])
    assert fleet.n == len(fleet) == 3
    assert not fleet.flying.any()
    assert fleet.x.dtype == np.float64 and fleet.level.dtype == np.int64


def test_flying_mask_follows_grounded_at():
    fleet = FleetState.grounded([0, 1, 1], [0.0, 1.0], [0.0, 1.0])
    fleet.grounded_at[1] = -1
    np.testing.assert_array_equal(fleet.flying, [False, True, False])


def test_copy_and_subset_are_independent():
    fleet = FleetState.grounded([0, 1, 0, 1], [0.0, 100.0], [0.0, 200.0])
    fleet.target[:] = [1, 0, 1, 0]
    twin = fleet.copy()
    twin.x[0] = 999.0
    twin.target[0] = 7
    assert fleet.x[0] == 0.0 and fleet.target[0] == 1
    part = fleet.subset([3, 1])
    np.testing.assert_array_equal(part.x, [100.0, 100.0])
    np.testing.assert_array_equal(part.target, [0, 0])
    part.y[:] = -1.0
    assert np.all(fleet.y >= 0.0)
    masked = fleet.subset(np.array([True, False, True, False]))
    np.testing.assert_array_equal(masked.target, [1, 1])
    masked.check()
    assert fleet.subset([]).n == 0


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"x": np.zeros(2)}, "shape"),
        ({"y": np.array([0.0, np.nan, 0.0])}, "finite"),
        ({"heading": np.array([0.0, 4.0, 0.0])}, "wrapped"),
        ({"heading": np.array([0.0, -np.pi, 0.0])}, "wrapped"),
        ({"level": np.array([0.0, 1.0, 2.0])}, "integers"),
        ({"level": np.array([0, -1, 0])}, "level"),
        ({"grounded_at": np.array([0, -2, 0])}, "grounded_at"),
        ({"passenger": np.zeros((3, 1), dtype=int)}, "1-D"),
    ],
)
def test_fleet_rejects_bad_arrays(change, message):
    fields = {
        "x": np.zeros(3),
        "y": np.zeros(3),
        "heading": np.array([0.0, np.pi, -1.0]),
        "level": np.zeros(3, dtype=int),
        "grounded_at": np.array([-1, 0, 1]),
        "passenger": np.full(3, -1),
        "target": np.full(3, -1),
        "assigned": np.full(3, -1),
    }
    FleetState(**fields)  # the unchanged fields are valid
    with pytest.raises(ValueError, match=message):
        FleetState(**(fields | change))


def test_grounded_rejects_unknown_vertiports():
    with pytest.raises(ValueError, match="0..1"):
        FleetState.grounded([0, 2], [0.0, 1.0], [0.0, 1.0])
    with pytest.raises(ValueError, match="integers"):
        FleetState.grounded([0.0, 1.0], [0.0, 1.0], [0.0, 1.0])
    with pytest.raises(ValueError, match="differ"):
        FleetState.grounded([0], [0.0, 1.0], [0.0])


def test_subset_rejects_out_of_range_indices():
    fleet = FleetState.grounded([0, 0], [0.0], [0.0])
    with pytest.raises(ValueError, match="0..1"):
        fleet.subset([2])
    with pytest.raises(ValueError, match="mask"):
        fleet.subset(np.array([True]))


# ----------------------------------------------------------------------------------------------
# Angles and distances


def test_wrap_angle_known_values():
    assert wrap_angle(np.pi) == np.pi
    assert wrap_angle(-np.pi) == np.pi
    assert wrap_angle(3 * np.pi) == pytest.approx(np.pi)
    assert wrap_angle(2 * np.pi) == pytest.approx(0.0, abs=1e-15)
    assert wrap_angle(0.4) == 0.4
    assert wrap_angle(0.4 + 2 * np.pi) == pytest.approx(0.4)
    assert wrap_angle(-1e-300) == -1e-300  # inside the range: untouched
    # Just above +pi lands next to the seam on either side, but never on -pi itself.
    for a in (np.nextafter(np.pi, 4.0), np.nextafter(-np.pi, -4.0), -np.pi - 1e-17):
        w = wrap_angle(a)
        assert -np.pi < w <= np.pi and abs(abs(w) - np.pi) < 1e-15
    np.testing.assert_array_equal(wrap_angle(arr(0.0, 7.0, -7.0)).shape, (3,))


@given(st.floats(-np.pi, np.pi, exclude_min=True))
def test_wrap_angle_is_the_identity_inside_the_range(a):
    assert wrap_angle(a) == a


@given(angles)
def test_wrap_angle_range_and_congruence(a):
    w = float(wrap_angle(a))
    assert -np.pi < w <= np.pi
    turns = (a - w) / (2 * np.pi)
    assert turns == pytest.approx(round(turns), abs=1e-9)


def test_bearing_cardinal_directions_and_seam():
    b = bearing(np.zeros(5), np.zeros(5), arr(1, 0, -1, 0, 0), arr(0, 1, 0, -1, 0))
    np.testing.assert_allclose(b, [0.0, np.pi / 2, np.pi, -np.pi / 2, 0.0])
    # dy = -0.0 makes arctan2 return -pi; the bearing is +pi, inside (-pi, pi].
    assert bearing(0.0, 0.0, -1.0, -0.0) == np.pi


def test_landing_radius_is_strict():
    tx = arr(1700.0, np.nextafter(1700.0, 0.0), 0.0, 1200.0)
    ty = arr(0.0, 0.0, -1700.0, 1200.0)  # hypot(1200, 1200) = 1697.06
    within = within_landing_radius(np.zeros(4), np.zeros(4), tx, ty, D_LAND)
    np.testing.assert_array_equal(within, [False, True, False, True])
    with pytest.raises(ValueError, match="d_land"):
        within_landing_radius(0.0, 0.0, 1.0, 1.0, 0.0)


# ----------------------------------------------------------------------------------------------
# One step: theta' = theta + omega dt; x' = x + v cos(theta') dt; y' = y + v sin(theta') dt


def test_advance_hand_computed():
    x, y, h = advance(arr(0.0), arr(0.0), arr(0.0), arr(0.04), **PAPER)
    assert h[0] == pytest.approx(0.4, abs=1e-15)
    # The step uses the NEW heading: 900 cos 0.4 = 828.96, not 900.
    assert x[0] == pytest.approx(900.0 * math.cos(0.4), rel=1e-14)
    assert y[0] == pytest.approx(900.0 * math.sin(0.4), rel=1e-14)
    assert x[0] == pytest.approx(828.9555, abs=1e-3)
    x, y, h = advance(arr(100.0), arr(-50.0), arr(np.pi / 2), arr(0.0), **PAPER)
    assert (x[0], y[0], h[0]) == pytest.approx((100.0, 850.0, np.pi / 2), abs=1e-9)


def test_advance_clips_turn_rate():
    omegas = arr(0.04, 1.0, np.inf, -0.04, -5.0, -np.inf, 0.01)
    n = omegas.size
    x, y, h = advance(np.zeros(n), np.zeros(n), np.zeros(n), omegas, **PAPER)
    np.testing.assert_allclose(h, [0.4, 0.4, 0.4, -0.4, -0.4, -0.4, 0.1], atol=1e-15)
    np.testing.assert_allclose(x[:6], 900.0 * math.cos(0.4))
    np.testing.assert_allclose(y[:6], 900.0 * math.sin(0.4) * arr(1, 1, 1, -1, -1, -1))


def test_advance_rejects_nan_and_bad_parameters():
    with pytest.raises(ValueError, match="NaN"):
        advance(arr(0.0, 0.0), arr(0.0, 0.0), arr(0.0, 0.0), arr(0.0, np.nan), **PAPER)
    with pytest.raises(ValueError, match="dt"):
        advance(arr(0.0), arr(0.0), arr(0.0), arr(0.0), speed=V, dt=0.0, omega_max=OMEGA_MAX)
    with pytest.raises(ValueError, match="omega_max"):
        advance(arr(0.0), arr(0.0), arr(0.0), arr(0.0), speed=V, dt=DT, omega_max=-1.0)
    with pytest.raises(ValueError, match="speed"):
        advance(arr(0.0), arr(0.0), arr(0.0), arr(0.0), speed=np.nan, dt=DT, omega_max=1.0)
    with pytest.raises(ValueError, match="shape"):
        advance(arr(0.0, 1.0), arr(0.0), arr(0.0), arr(0.0), **PAPER)
    with pytest.raises(ValueError, match="finite"):
        advance(arr(np.inf), arr(0.0), arr(0.0), arr(0.0), **PAPER)


def test_advance_wraps_heading_and_keeps_inputs():
    x0, y0, h0 = arr(0.0, 5.0), arr(0.0, 5.0), arr(3.0, -3.0)
    x, y, h = advance(x0, y0, h0, arr(0.04, -0.04), **PAPER)
    np.testing.assert_allclose(h, [3.4 - 2 * np.pi, 2 * np.pi - 3.4])
    np.testing.assert_allclose(x, [900 * math.cos(3.4), 5 + 900 * math.cos(-3.4)])
    np.testing.assert_array_equal(h0, [3.0, -3.0])
    np.testing.assert_array_equal(x0, [0.0, 5.0])


def test_advance_mask_freezes_agents():
    x0, y0, h0 = arr(1.0, 2.0), arr(3.0, 4.0), arr(0.5, 0.5)
    x, y, h = advance(x0, y0, h0, 0.04, mask=[True, False], **PAPER)
    assert (x[1], y[1], h[1]) == (2.0, 4.0, 0.5)
    assert h[0] == pytest.approx(0.9)
    with pytest.raises(ValueError, match="mask"):
        advance(arr(1.0, 2.0), arr(3.0, 4.0), arr(0.5, 0.5), 0.0, mask=[1, 0], **PAPER)


@settings(max_examples=60)
@given(st.lists(st.tuples(finite, finite, angles, st.floats(-1.0, 1.0)), min_size=1, max_size=20))
def test_advance_matches_the_papers_equations_agent_by_agent(agents):
    x, y, h, w = (arr(*column) for column in zip(*agents, strict=True))
    x1, y1, h1 = advance(x, y, wrap_angle(h), w, **PAPER)
    for a, (xa, ya, ha, wa) in enumerate(agents):
        omega = max(-OMEGA_MAX, min(OMEGA_MAX, wa))
        theta = float(wrap_angle(ha)) + omega * DT
        assert x1[a] == pytest.approx(xa + V * math.cos(theta) * DT, abs=1e-6)
        assert y1[a] == pytest.approx(ya + V * math.sin(theta) * DT, abs=1e-6)
        assert math.cos(h1[a]) == pytest.approx(math.cos(theta), abs=1e-12)
        assert math.sin(h1[a]) == pytest.approx(math.sin(theta), abs=1e-12)
        assert -np.pi < h1[a] <= np.pi


# ----------------------------------------------------------------------------------------------
# The greedy plan


def test_greedy_turn_rate_signs_and_saturation():
    # Agents at the origin heading +x; targets ahead, slightly left, far left, right, astern.
    tx = arr(1000.0, 1000.0, 0.0, 1000.0, -1000.0, 1000.0)
    ty = arr(0.0, 1000.0 * math.tan(0.1), 1000.0, -1000.0 * math.tan(0.2), 0.0, -1e-9)
    n = tx.size
    omega = greedy_turn_rate(np.zeros(n), np.zeros(n), np.zeros(n), tx, ty, omega_max=0.04, dt=DT)
    np.testing.assert_allclose(omega, [0.0, 0.01, 0.04, -0.02, 0.04, -1e-13], atol=1e-15)


def test_greedy_turns_the_short_way_across_the_seam():
    # Heading 3.0 rad, target at bearing -3.0 rad: the short way is +0.283 rad through pi.
    omega = greedy_turn_rate(arr(0.0), arr(0.0), arr(3.0), arr(math.cos(-3.0)), arr(math.sin(-3.0)),
                             omega_max=1.0, dt=DT)
    assert omega[0] == pytest.approx((2 * np.pi - 6.0) / DT)


@settings(max_examples=100)
@given(finite, finite, st.floats(-np.pi, np.pi, exclude_min=True), finite, finite,
       st.floats(0.0, 0.5))
def test_greedy_turn_rate_minimises_the_heading_error(x, y, h, tx, ty, omega_max):
    omega = float(greedy_turn_rate(arr(x), arr(y), arr(h), arr(tx), arr(ty),
                                   omega_max=omega_max, dt=DT)[0])
    assert abs(omega) <= omega_max
    target = math.atan2(ty - y, tx - x)

    def error(w):
        return abs(float(wrap_angle(target - (h + w * DT))))

    candidates = np.linspace(-omega_max, omega_max, 201)
    assert error(omega) <= min(error(w) for w in candidates) + 1e-9


# ----------------------------------------------------------------------------------------------
# Rollouts


def test_rollout_matches_stepwise_greedy_and_stops_at_landing():
    rng = np.random.default_rng(7)
    n = 40
    x, y = rng.uniform(0, 30_000, n), rng.uniform(0, 30_000, n)
    h = rng.uniform(-np.pi, np.pi, n)
    tx, ty = rng.uniform(0, 30_000, n), rng.uniform(0, 30_000, n)
    tx[0], ty[0] = x[0] + 100.0, y[0]  # already within d_land: never moves
    steps = 30
    pos, landed = greedy_rollout(x, y, h, tx, ty, steps=steps, d_land=D_LAND, **PAPER)
    assert pos.shape == (steps, n, 2) and landed.shape == (steps, n)
    assert landed[:, 0].all() and np.all(pos[:, 0] == [x[0], y[0]])
    # Brute force: agent by agent, step by step, with the public one-step functions.
    for a in range(n):
        px, py, ph = x[a : a + 1], y[a : a + 1], h[a : a + 1]
        down = bool(within_landing_radius(px, py, tx[a], ty[a], D_LAND)[0])
        for k in range(steps):
            if not down:
                w = greedy_turn_rate(px, py, ph, tx[a : a + 1], ty[a : a + 1],
                                     omega_max=OMEGA_MAX, dt=DT)
                px, py, ph = advance(px, py, ph, w, **PAPER)
                down = bool(within_landing_radius(px, py, tx[a], ty[a], D_LAND)[0])
            assert landed[k, a] == down
            np.testing.assert_allclose(pos[k, a], [px[0], py[0]], rtol=0, atol=1e-9)
    # Landed is monotone and a landed agent stays at its landing point, within d_land.
    assert np.all(landed[1:] >= landed[:-1])
    for k in range(1, steps):
        frozen = landed[k - 1]
        np.testing.assert_array_equal(pos[k, frozen], pos[k - 1, frozen])
    final = distance(pos[-1, :, 0], pos[-1, :, 1], tx, ty)
    assert np.all(final[landed[-1]] < D_LAND)
    assert landed[-1].sum() > n // 2  # 30 steps = 27 km: most agents arrive


def test_rollout_edge_cases():
    pos, landed = greedy_rollout(arr(0.0), arr(0.0), arr(0.0), arr(5e3), arr(0.0), steps=0,
                                 d_land=D_LAND, **PAPER)
    assert pos.shape == (0, 1, 2) and landed.shape == (0, 1)
    pos, landed = greedy_rollout(np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0),
                                 steps=3, d_land=D_LAND, **PAPER)
    assert pos.shape == (3, 0, 2)
    for steps in (-1, 2.0, True):
        with pytest.raises(ValueError, match="steps"):
            greedy_rollout(arr(0.0), arr(0.0), arr(0.0), arr(1.0), arr(1.0), steps=steps,
                           d_land=D_LAND, **PAPER)
    with pytest.raises(ValueError, match="tx"):
        greedy_rollout(arr(0.0), arr(0.0), arr(0.0), arr(1.0, 2.0), arr(1.0), steps=1,
                       d_land=D_LAND, **PAPER)


def test_greedy_flight_of_20_km():
    # Heading straight at B: distance 20,000 - 900 k drops below 1,700 m after k = 21 steps.
    ideal = math.ceil((20_000 - D_LAND) / (V * DT))
    assert ideal == 21
    starts = arr(0.0, np.pi / 2, -np.pi / 2, np.pi, 2.0)  # at B, left, right, away, other
    n = starts.size
    pos, landed = greedy_rollout(np.zeros(n), np.zeros(n), starts, np.full(n, 20_000.0),
                                 np.zeros(n), steps=60, d_land=D_LAND, **PAPER)
    first = np.argmax(landed, axis=0) + 1  # steps flown until landing
    assert landed[-1].all()
    assert first[0] == ideal
    assert np.all(first >= ideal)
    # Turning pi at 0.4 rad a step takes 8 steps; a detour costs a few more than that.
    assert np.all(first <= ideal + 12)
    assert first[1] == first[2]  # mirror images


def test_min_turn_radius_is_the_circle_of_a_saturated_turn():
    radius = min_turn_radius(**PAPER)
    assert radius == pytest.approx(900.0 / (2 * math.sin(0.2)))
    assert radius == pytest.approx(2265.07, abs=0.01)
    assert 90.0 / 0.04 < radius < 90.0 / 0.04 * 1.01
    x, y, h = arr(0.0), arr(0.0), arr(0.0)
    points = [(0.0, 0.0)]
    for _ in range(40):
        x, y, h = advance(x, y, h, arr(OMEGA_MAX), **PAPER)
        points.append((x[0], y[0]))
    p = np.array(points)
    # Centre: radius away at pi/2 + 0.2 from the initial heading (see the module docstring).
    centre = radius * np.array([math.cos(np.pi / 2 + 0.2), math.sin(np.pi / 2 + 0.2)])
    np.testing.assert_allclose(np.hypot(*(p - centre).T), radius, rtol=1e-12)
    assert min_turn_radius(speed=V, dt=DT, omega_max=0.0) == math.inf


def _abeam_rollout(d, steps):
    """An agent at the origin heading +x whose target is d metres to its left."""
    return greedy_rollout(arr(0.0), arr(0.0), arr(0.0), arr(0.0), arr(d), steps=steps,
                          d_land=D_LAND, **PAPER)


def test_greedy_orbits_a_target_2_km_abeam_forever():
    # The paper's parameters; a target just beside the agent, as after a re-assignment in flight.
    radius = min_turn_radius(**PAPER)
    centre = radius * np.array([math.cos(np.pi / 2 + 0.2), math.sin(np.pi / 2 + 0.2)])
    r = math.hypot(0.0 - centre[0], 2000.0 - centre[1])
    assert r == pytest.approx(500.9, abs=0.1) and radius - r > D_LAND
    pos, landed = _abeam_rollout(2000.0, 1000)  # 10,000 s, about 64 laps
    assert not landed.any()
    d = np.hypot(pos[:, 0, 0], pos[:, 0, 1] - 2000.0)
    assert np.all(d >= radius - r - 1e-6) and np.all(d <= radius + r + 1e-6)
    assert d.min() < radius - r + 5.0 and d.max() > radius + r - 5.0  # the bounds are reached
    # It never gets inside the landing radius, and the orbit does not drift.
    assert d.min() > D_LAND + 60.0
    np.testing.assert_allclose(np.hypot(*(pos[:, 0] - centre).T), radius, rtol=1e-9)


def test_greedy_reaches_a_target_2_8_km_abeam_on_its_first_turn():
    pos, landed = _abeam_rollout(2800.0, 20)
    assert landed[-1, 0]
    assert np.argmax(landed[:, 0]) + 1 <= 16  # less than one lap (2 pi / 0.4 = 15.7 steps)


def test_orbit_rule_predicts_the_rollout():
    # The module docstring's rule: never lands iff the target is within R - d_land of the centre
    # of the turning circle on its side.
    rng = np.random.default_rng(3)
    n = 4000
    d = rng.uniform(D_LAND, 6000.0, n)
    e = rng.uniform(-np.pi, np.pi, n)
    tx, ty = d * np.cos(e), d * np.sin(e)
    _, landed = greedy_rollout(np.zeros(n), np.zeros(n), np.zeros(n), tx, ty, steps=100,
                               d_land=D_LAND, **PAPER)
    radius = min_turn_radius(**PAPER)
    side = np.sign(e) * (np.pi / 2 + 0.2)
    r = np.hypot(tx - radius * np.cos(side), ty - radius * np.sin(side))
    trapped = radius - r >= D_LAND
    assert 50 < trapped.sum() < n // 4
    assert not landed[-1, trapped].any()
    clear = radius - r < D_LAND - 20.0  # margin: the vertices sample the circle discretely
    assert landed[-1, clear].all()


# ----------------------------------------------------------------------------------------------
# The compiled rollout against numpy's


def numpy_trig_is_the_c_librarys() -> bool:
    """numpy's float64 cos, sin, arctan2 and hypot give the C library's bits here (numba calls
    the C library; some AVX-512 builds of numpy have their own cos and sin)."""
    rng = np.random.default_rng(0)
    a, b = rng.uniform(-1e4, 1e4, 20_000), rng.uniform(-1e4, 1e4, 20_000)
    t = rng.uniform(-8.0, 8.0, 20_000)
    return (np.array_equal(np.cos(t), [math.cos(v) for v in t])
            and np.array_equal(np.sin(t), [math.sin(v) for v in t])
            and np.array_equal(np.arctan2(a, b),
                               [math.atan2(u, v) for u, v in zip(a, b, strict=True)]))


@pytest.mark.skipif(not numpy_trig_is_the_c_librarys(),
                    reason="numpy's trigonometry is not the C library's on this machine: the "
                           "compiled rollout follows the C library")
@pytest.mark.parametrize("seed", range(12))
def test_the_compiled_rollout_gives_numpys_bits(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 300))
    x, y = rng.uniform(-2e4, 2e4, n), rng.uniform(-2e4, 2e4, n)
    if seed % 3 == 0:  # on the heading's seam and its zeros
        h = rng.choice([np.pi, -np.pi + 1e-12, np.nextafter(np.pi, 0), 0.0, -0.0], n)
    else:
        h = rng.uniform(-np.pi, np.pi, n)
    tx, ty = rng.uniform(-2e4, 2e4, n), rng.uniform(-2e4, 2e4, n)
    near = rng.random(n) < 0.3  # some land within a few steps, some at the start
    tx[near] = x[near] + rng.uniform(-3 * D_LAND, 3 * D_LAND, near.sum())
    ty[near] = y[near]
    wind = None if seed % 2 else (rng.uniform(-15, 15, n), float(rng.uniform(-15, 15)))
    kw = {"steps": int(rng.integers(0, 30)), "speed": V, "dt": DT,
          "omega_max": float(rng.choice([OMEGA_MAX, 0.35, 3.5])), "d_land": D_LAND,
          "wind": wind}
    compiled = greedy_rollout(x, y, h, tx, ty, **kw)
    reference = greedy_rollout(x, y, h, tx, ty, engine="reference", **kw)
    assert compiled[0].tobytes() == reference[0].tobytes()
    np.testing.assert_array_equal(compiled[1], reference[1])
    assert compiled[1].any() and not compiled[1].all() or kw["steps"] == 0


def test_the_compiled_floored_mod_and_wrap_are_numpys():
    from atnp_sumo.air.kinematics_kernel import floored_mod, wrap

    values = [0.0, -0.0, 1e-300, -1e-300, 3.0, -3.0, 7.5, -7.5, 2 * np.pi, -2 * np.pi,
              np.pi, -np.pi, 1e16, -1e16, 4 * np.pi + 1e-9]
    for a in values:
        for b in (2 * np.pi, 1.5, -1.5):
            assert np.float64(floored_mod(a, b)).tobytes() == np.mod(a, b).tobytes(), (a, b)
        assert np.float64(wrap(a)).tobytes() == np.float64(wrap_angle(a)).tobytes(), a


def test_an_unknown_rollout_engine_is_refused():
    with pytest.raises(ValueError, match="engine must be one of"):
        greedy_rollout(arr(0.0), arr(0.0), arr(0.0), arr(1.0), arr(1.0), steps=1,
                       d_land=D_LAND, engine="fast", **PAPER)


def test_the_rollouts_landing_test_is_hypots():
    # within(u, v, limit) decides "hypot(u, v) < limit" by the square where the square is far
    # from the bound: against the C library's hypot (numba's, and numpy's; Python's own
    # math.hypot rounds differently) at the bound, one ulp either side, and beyond the floats'
    # range (overflow, subnormals, NaN, infinities, zero and negative limits)
    from atnp_sumo.air.kinematics_kernel import within

    rng = np.random.default_rng(7)
    cases = list(zip(rng.normal(0, 300, 4000).tolist(), rng.normal(0, 300, 4000).tolist(),
                     rng.uniform(0, 600, 4000).tolist(), strict=True))
    for u, v in zip(rng.normal(0, 1e3, 300).tolist(), rng.normal(0, 1e3, 300).tolist(),
                    strict=True):
        h = float(np.hypot(u, v))
        cases += [(u, v, r) for r in (h, math.nextafter(h, 0), math.nextafter(h, math.inf))]
    edges = [0.0, -0.0, 1e-170, 3e-160, 1e-155, 1e150, 1e155, 1e200, math.inf, -math.inf,
             math.nan, 5e-324, 1e-300]
    cases += [(u, v, r) for u in edges for v in edges for r in edges + [-1.0, 100.0]]
    got = [within(u, v, r) for u, v, r in cases]
    want = [bool(np.hypot(u, v) < r) for u, v, r in cases]
    assert got == want
    assert sum(got[4000:4900]) == 300  # of each triple, the bound one ulp up only
