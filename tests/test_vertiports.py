"""Vertiport generation (Algorithm GenerateVertiports), arrival rates and the nominal rate."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy import stats

from atnp_sumo.maps.population import PopulationGrid
from atnp_sumo.maps.vertiports import (
    RATE_FLOOR_FRACTION,
    VertiportMap,
    arrival_rates,
    generate_vertiports,
    nominal_network_rate_per_h,
    sample_density,
)

FAST = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def random_grid(seed: int, rows: int = 12, cols: int = 12, cell_m: float = 1000.0,
                fill: float = 0.5, x0: float = 0.0, y0: float = 0.0) -> PopulationGrid:
    """Sparse, lumpy population: about ``fill`` of the cells populated, heavy-tailed counts."""
    rng = np.random.default_rng(seed)
    people = rng.lognormal(6.0, 1.5, (rows, cols)) * (rng.random((rows, cols)) < fill)
    people[rows // 2, cols // 2] += 1.0  # never empty
    return PopulationGrid(np.round(people), cell_m, x0, y0)


def populated_at(grid: PopulationGrid, x, y) -> np.ndarray:
    row, col = grid.cell_of(x, y)
    assert np.all(row >= 0), "a vertiport lies outside the grid"
    return grid.people[row, col] > 0


def pairwise_min_distance(x, y) -> float:
    d = np.hypot(x[:, None] - x[None, :], y[:, None] - y[None, :])
    d[np.diag_indices_from(d)] = np.inf
    return float(d.min())


# --- generation: shape, determinism, placement ----------------------------------------------


def test_returns_m_parallel_arrays():
    grid = random_grid(1, 30, 30)
    vps = generate_vertiports(grid, 7, np.random.default_rng(0))
    assert isinstance(vps, VertiportMap)
    assert len(vps) == 7
    for a in (vps.x, vps.y, vps.served_radius_m, vps.served_population):
        assert a.shape == (7,) and a.dtype == np.float64
        with pytest.raises(ValueError):
            a[0] = 1.0  # read-only
    with pytest.raises(dataclasses.FrozenInstanceError):
        vps.x = np.zeros(7)


def test_same_seed_same_map_and_different_seeds_differ():
    grid = random_grid(2, 40, 40)
    a = generate_vertiports(grid, 10, np.random.default_rng(123))
    b = generate_vertiports(grid, 10, np.random.default_rng(123))
    c = generate_vertiports(grid, 10, np.random.default_rng(124))
    for name in ("x", "y", "served_radius_m", "served_population"):
        assert np.array_equal(getattr(a, name), getattr(b, name))
    assert not np.array_equal(a.x, c.x)


def test_does_not_modify_the_grid():
    grid = random_grid(3)
    before = grid.people.copy()
    generate_vertiports(grid, 5, np.random.default_rng(0))
    assert np.array_equal(grid.people, before)


@FAST
@given(seed=st.integers(0, 10_000), m=st.integers(2, 8), fill=st.floats(0.1, 1.0),
       sep=st.sampled_from([0.0, 500.0, 1700.0]))
def test_vertiports_lie_in_populated_cells_and_are_separated(seed, m, fill, sep):
    grid = random_grid(seed, 15, 15, fill=fill, x0=-3000.0, y0=250.0)
    if np.count_nonzero(grid.people) < m:
        m = 2
    vps = generate_vertiports(grid, m, np.random.default_rng(seed), min_separation_m=sep)
    assert len(vps) == m
    assert np.all(populated_at(grid, vps.x, vps.y))
    assert pairwise_min_distance(vps.x, vps.y) >= sep
    assert vps.served_population.sum() <= grid.total * (1 + 1e-12)
    assert np.all(vps.served_population >= 0) and np.all(vps.served_radius_m >= 0)


def test_separation_binds_where_population_is_concentrated():
    # Nearly everyone in one 3 km x 3 km block of 500 m cells: unconstrained draws would crowd it.
    people = np.full((40, 40), 1.0)
    people[20:26, 20:26] = 1e5
    grid = PopulationGrid(people, 500.0)
    closest = []
    for seed in range(20):
        vps = generate_vertiports(grid, 6, np.random.default_rng(seed), min_separation_m=1700.0)
        closest.append(pairwise_min_distance(vps.x, vps.y))
        assert np.all(populated_at(grid, vps.x, vps.y))
    assert min(closest) >= 1700.0
    # Without the constraint some pair does come closer, so the check above is not vacuous.
    loose = []
    for seed in range(20):
        vps = generate_vertiports(grid, 6, np.random.default_rng(seed), min_separation_m=0.0)
        loose.append(pairwise_min_distance(vps.x, vps.y))
    assert min(loose) < 1700.0


# --- generation: the circles, against a brute-force replay ----------------------------------


def brute_force_circle(grid: PopulationGrid, remaining: np.ndarray, x: float, y: float,
                       target: float, cap: float):
    """Smallest radius r (cells count by centre, closed circle) holding min(target, people within
    cap) of ``remaining``, by trying every cell-centre distance in turn: (r, cells inside)."""
    rows, cols = grid.shape
    dist = {}
    for i in range(rows):
        for j in range(cols):
            if remaining[i, j] > 0:
                cx = grid.x0 + (j + 0.5) * grid.cell_m
                cy = grid.y0 + (i + 0.5) * grid.cell_m
                d = math.hypot(cx - x, cy - y)
                if d <= cap:
                    dist[(i, j)] = d
    goal = min(target, sum(remaining[c] for c in dist))
    if goal == 0:
        return 0.0, []
    for r in sorted(set(dist.values())):
        cells = [c for c, d in dist.items() if d <= r]
        if sum(remaining[c] for c in cells) >= goal * (1 - 1e-9):
            return r, cells
    raise AssertionError("unreachable")


@FAST
@given(seed=st.integers(0, 10_000), m=st.integers(2, 6),
       cap=st.one_of(st.none(), st.floats(1000.0, 8000.0)))
def test_each_circle_is_the_smallest_holding_its_share(seed, m, cap):
    grid = random_grid(seed, 10, 10)
    vps = generate_vertiports(grid, m, np.random.default_rng(seed), min_separation_m=0.0,
                              max_radius_m=cap)
    cap_m = 10 * grid.cell_m / 4 if cap is None else cap
    target = grid.total / m
    remaining = grid.people.copy()
    for k in range(m):
        r, cells = brute_force_circle(grid, remaining, vps.x[k], vps.y[k], target, cap_m)
        assert vps.served_radius_m[k] == pytest.approx(r, abs=1e-6)
        assert vps.served_radius_m[k] <= cap_m + 1e-9
        held = sum(remaining[c] for c in cells)
        assert vps.served_population[k] == pytest.approx(held, rel=1e-12)
        for c in cells:
            remaining[c] = 0.0


def test_uncapped_circle_holds_the_share_or_everything_left():
    grid = random_grid(5, 30, 30, fill=0.9)
    m = 6
    for seed in range(10):
        vps = generate_vertiports(grid, m, np.random.default_rng(seed), max_radius_m=1e6,
                                  min_separation_m=0.0)
        target = grid.total / m
        left = grid.total - np.concatenate([[0.0], np.cumsum(vps.served_population)[:-1]])
        for k in range(m):
            if left[k] >= target:
                assert vps.served_population[k] >= target * (1 - 1e-12)
            else:
                assert vps.served_population[k] == pytest.approx(left[k], rel=1e-9, abs=1e-9)
        assert vps.served_population.sum() <= grid.total * (1 + 1e-12)


def test_cap_limits_the_circle_in_a_sparse_grid():
    grid = PopulationGrid(np.ones((40, 40)), 1000.0)  # 1600 people, 1 per km^2
    vps = generate_vertiports(grid, 2, np.random.default_rng(0), max_radius_m=3000.0)
    # 800 people would need a radius of about 16 km; the 3 km cap holds about 28 cells.
    assert np.all(vps.served_radius_m <= 3000.0)
    assert np.all((vps.served_population > 0) & (vps.served_population < 40))


def test_exhausted_population_falls_back_to_the_original_distribution():
    # Three cells in a row with 3, 1 and 1 people, m = 3 (share 5/3): whichever cell is drawn
    # first, whole-cell circles use everyone up in two vertiports, so the third is a fallback.
    people = np.zeros((4, 4))
    people[0, 0:3] = [3.0, 1.0, 1.0]
    grid = PopulationGrid(people, 1000.0)
    for seed in range(30):
        vps = generate_vertiports(grid, 3, np.random.default_rng(seed), min_separation_m=0.0,
                                  max_radius_m=3000.0)
        assert len(vps) == 3
        assert np.all(populated_at(grid, vps.x, vps.y))
        assert vps.served_population[:2].sum() == 5.0
        assert vps.served_population[2] == 0.0 and vps.served_radius_m[2] == 0.0


def test_each_draw_follows_the_remaining_population():
    # Four far-apart cells of 100 people, m = 4: each circle takes exactly its own cell, so the
    # remaining population sends every later draw to a cell not yet used (with no separation
    # rule to do it instead).
    people = np.zeros((20, 20))
    cells = [(2, 2), (2, 17), (17, 2), (17, 17)]
    for c in cells:
        people[c] = 100.0
    grid = PopulationGrid(people, 1000.0)
    for seed in range(25):
        vps = generate_vertiports(grid, 4, np.random.default_rng(seed), min_separation_m=0.0)
        row, col = grid.cell_of(vps.x, vps.y)
        assert sorted(zip(row.tolist(), col.tolist(), strict=True)) == cells
        assert np.all(vps.served_population == 100.0)


def test_vertiports_are_uniform_inside_their_cells():
    grid = PopulationGrid(np.ones((30, 30)), 1000.0, x0=-15_000.0, y0=2_000.0)
    fx, fy = [], []
    for seed in range(30):
        vps = generate_vertiports(grid, 10, np.random.default_rng(seed))
        fx.append(((vps.x - grid.x0) / grid.cell_m) % 1.0)
        fy.append(((vps.y - grid.y0) / grid.cell_m) % 1.0)
    fx, fy = np.concatenate(fx), np.concatenate(fy)
    for f in (fx, fy):
        assert stats.kstest(f, "uniform").pvalue > 1e-3
    assert abs(np.corrcoef(fx, fy)[0, 1]) < 0.25  # x and y drawn independently


# --- generation: dense areas get more vertiports ---------------------------------------------


def test_dense_core_gets_about_half_the_vertiports():
    # 60 km square of 500 m cells; a 5 km core holds half of the million people.
    n, core = 120, 10
    a = n // 2 - core // 2
    in_core = np.zeros((n, n), dtype=bool)
    in_core[a:a + core, a:a + core] = True
    people = np.where(in_core, 500_000 / in_core.sum(), 500_000 / (~in_core).sum())
    grid = PopulationGrid(people, 500.0)
    share = []
    for seed in range(40):
        vps = generate_vertiports(grid, 40, np.random.default_rng(seed), min_separation_m=300.0)
        row, col = grid.cell_of(vps.x, vps.y)
        share.append(in_core[row, col].mean())
    # Somewhat under a half: peripheral circles that reach the core take some of its people.
    assert 0.40 <= np.mean(share) <= 0.55
    assert np.mean(share) > 50 * in_core.mean()  # the core is 0.7% of the area


# --- generation: bad inputs ------------------------------------------------------------------


@pytest.mark.parametrize("m", [1, 0, -3, 2.5, True, "4"])
def test_bad_m_raises(m):
    with pytest.raises(ValueError, match="number of vertiports"):
        generate_vertiports(random_grid(0), m, np.random.default_rng(0))


def test_more_vertiports_than_populated_cells_raises():
    people = np.zeros((10, 10))
    people[2, 3] = people[7, 7] = people[0, 9] = 100.0
    grid = PopulationGrid(people, 1000.0)
    assert len(generate_vertiports(grid, 3, np.random.default_rng(0))) == 3
    with pytest.raises(ValueError, match="populated cells"):
        generate_vertiports(grid, 4, np.random.default_rng(0))


def test_empty_grid_raises():
    with pytest.raises(ValueError, match="empty"):
        generate_vertiports(PopulationGrid(np.zeros((5, 5)), 1000.0), 2, np.random.default_rng(0))


def test_impossible_separation_raises():
    # All people in a 1 km square: no two points in it are 1.7 km apart.
    people = np.zeros((20, 20))
    people[5:7, 5:7] = 10.0
    grid = PopulationGrid(people, 500.0)
    with pytest.raises(ValueError, match="could not place vertiport 2 of 2"):
        generate_vertiports(grid, 2, np.random.default_rng(0), min_separation_m=1700.0)


@pytest.mark.parametrize("kwargs, match", [
    ({"min_separation_m": -1.0}, "min_separation_m"),
    ({"min_separation_m": float("nan")}, "min_separation_m"),
    ({"max_radius_m": 0.0}, "max_radius_m"),
    ({"max_radius_m": 999.0}, "max_radius_m"),
    ({"max_radius_m": float("inf")}, "max_radius_m"),
])
def test_bad_keywords_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        generate_vertiports(random_grid(0), 3, np.random.default_rng(0), **kwargs)


@pytest.mark.parametrize("rng", [None, 42, np.random.RandomState(0)])
def test_rng_must_be_a_generator(rng):
    with pytest.raises(ValueError, match="Generator"):
        generate_vertiports(random_grid(0), 3, rng)


# --- arrival rates ---------------------------------------------------------------------------


@FAST
@given(seed=st.integers(0, 10_000), m=st.integers(2, 8), rate=st.floats(0.1, 1e5),
       smoothing=st.sampled_from([0.0, 800.0, 2000.0, 5000.0]))
def test_rates_sum_to_the_network_rate_and_are_positive(seed, m, rate, smoothing):
    grid = random_grid(seed, 15, 15, fill=0.3)
    vps = generate_vertiports(grid, m, np.random.default_rng(seed), min_separation_m=0.0)
    lam = arrival_rates(grid, vps.x, vps.y, rate, smoothing_m=smoothing)
    assert lam.shape == (m,)
    assert np.all(lam > 0)
    assert lam.sum() == pytest.approx(rate, rel=1e-12)


def test_unsmoothed_rates_at_cell_centres_are_proportional_to_cell_density():
    people = 100.0 + np.arange(25.0).reshape(5, 5) ** 2  # all above the 1% floor
    grid = PopulationGrid(people, 1000.0)
    cx, cy = grid.cell_centres()
    cells = [(0, 0), (2, 3), (4, 4), (1, 4)]
    x = np.array([cx[c] for c in cells])
    y = np.array([cy[c] for c in cells])
    lam = arrival_rates(grid, x, y, 100.0, smoothing_m=0.0)
    p = np.array([people[c] for c in cells])
    np.testing.assert_allclose(lam, 100.0 * p / p.sum(), rtol=1e-12)


def test_density_is_bilinear_between_cell_centres():
    people = np.array([[0.0, 4.0], [8.0, 12.0]])
    grid = PopulationGrid(people, 1000.0)  # 1 km^2 cells: people = density
    # Midway between the four centres, and a quarter of the way from (0,0) towards (0,1).
    d = sample_density(grid, [1000.0, 750.0], [1000.0, 500.0], smoothing_m=0.0)
    np.testing.assert_allclose(d, [6.0, 1.0])
    # Near an edge (within half a cell) the edge centre's value is used.
    assert sample_density(grid, 100.0, 100.0, smoothing_m=0.0) == pytest.approx(0.0)


def test_smoothing_sigma_is_in_metres():
    people = np.zeros((41, 41))
    people[20, 20] = 1000.0
    grid = PopulationGrid(people, 500.0)
    sigma = 2000.0
    cx, cy = grid.cell_centres()
    ks = np.arange(0, 6)
    d = sample_density(grid, cx[20, 20 + ks], cy[20, 20 + ks], smoothing_m=sigma)
    offsets = ks * 500.0
    np.testing.assert_allclose(d / d[0], np.exp(-(offsets**2) / (2 * sigma**2)), rtol=1e-9)


def test_smoothed_density_matches_a_brute_force_gaussian_with_nothing_outside():
    rng = np.random.default_rng(7)
    people = rng.random((9, 11)) * 1000.0
    cell_m, sigma_m = 500.0, 650.0
    grid = PopulationGrid(people, cell_m)
    # Discrete Gaussian of sigma 1.3 cells, cut at 4 sigma and normalised (scipy's definition).
    s = sigma_m / cell_m
    ks = np.arange(-int(4 * s + 0.5), int(4 * s + 0.5) + 1)
    w = np.exp(-(ks**2) / (2 * s**2))
    w /= w.sum()
    expected = np.zeros_like(people)
    rows, cols = people.shape
    for i in range(rows):
        for j in range(cols):
            for a, wa in zip(ks, w, strict=True):
                for b, wb in zip(ks, w, strict=True):
                    if 0 <= i + a < rows and 0 <= j + b < cols:  # outside the grid: nobody
                        expected[i, j] += wa * wb * people[i + a, j + b]
    expected /= (cell_m / 1000.0) ** 2
    cx, cy = grid.cell_centres()
    got = sample_density(grid, cx, cy, smoothing_m=sigma_m)
    np.testing.assert_allclose(got, expected, rtol=1e-10)


def test_denser_vertiports_get_larger_rates():
    # Density rising from west to east; vertiports spaced along a row.
    people = np.tile(np.linspace(10.0, 5000.0, 60), (60, 1))
    grid = PopulationGrid(people, 1000.0)
    x = np.array([5_500.0, 20_500.0, 35_500.0, 50_500.0])
    y = np.full(4, 30_500.0)
    lam = arrival_rates(grid, x, y, 50.0)
    assert np.all(np.diff(lam) > 0)


def test_zero_density_gets_the_floor_and_all_zero_is_uniform():
    people = np.zeros((20, 20))
    people[0, 0] = 1e4
    grid = PopulationGrid(people, 1000.0)
    lam = arrival_rates(grid, [500.0, 19_500.0], [500.0, 19_500.0], 10.0, smoothing_m=0.0)
    assert lam[1] > 0
    assert lam[1] / lam[0] == pytest.approx(RATE_FLOOR_FRACTION)
    empty = PopulationGrid(np.zeros((5, 5)), 1000.0)
    np.testing.assert_allclose(arrival_rates(empty, [100.0, 2000.0, 4900.0], [1.0, 2.0, 3.0],
                                             9.0), [3.0, 3.0, 3.0])


@pytest.mark.parametrize("x, y, rate, match", [
    ([500.0], [500.0], 0.0, "network_rate_per_h"),
    ([500.0], [500.0], float("nan"), "network_rate_per_h"),
    ([500.0, 600.0], [500.0], 1.0, "equally shaped"),
    ([-1.0], [500.0], 1.0, "inside"),
    ([500.0], [5000.0], 1.0, "inside"),
    ([], [], 1.0, "non-empty"),
    ([float("nan")], [500.0], 1.0, "finite"),
])
def test_bad_rate_inputs_raise(x, y, rate, match):
    grid = PopulationGrid(np.ones((5, 5)), 1000.0)
    with pytest.raises(ValueError, match=match):
        arrival_rates(grid, x, y, rate)


# --- nominal network rate --------------------------------------------------------------------


def test_nominal_rate_matches_the_hand_computation():
    # NYC: 2/3 of 40 km at 90 m/s is 296.3 s, so 12.15 trips per hour per agent.
    assert nominal_network_rate_per_h(40_000.0, 90.0, 1) == pytest.approx(12.15, rel=1e-12)
    assert nominal_network_rate_per_h(40_000.0, 90.0, 10, scale=2.0) == pytest.approx(243.0)
    # Bay Area, 120 km: three times the trip, a third of the rate.
    assert nominal_network_rate_per_h(120_000.0, 90.0, 30) == pytest.approx(121.5)


@pytest.mark.parametrize("args", [
    (0.0, 90.0, 1, 1.0), (40_000.0, 0.0, 1, 1.0), (40_000.0, 90.0, 0, 1.0),
    (40_000.0, 90.0, 1.5, 1.0), (40_000.0, 90.0, 1, 0.0), (40_000.0, 90.0, 1, float("inf")),
])
def test_nominal_rate_bad_inputs_raise(args):
    with pytest.raises(ValueError):
        nominal_network_rate_per_h(*args)
