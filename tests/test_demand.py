import numpy as np
import pytest
from scipy import stats

from atnp_sumo.air.demand import poisson_demand


def test_schedule_is_sorted_and_destinations_differ():
    d = poisson_demand(np.array([10.0, 20.0, 30.0]), 500, np.random.default_rng(1))
    assert len(d) == 500
    assert np.all(np.diff(d.time_s) >= 0) and d.time_s[0] > 0
    assert np.all(d.origin != d.destination)
    assert set(np.unique(d.destination)) == {0, 1, 2}


def test_same_seed_same_demand_and_other_seeds_differ():
    rates = np.array([5.0, 1.0, 7.0, 3.0])
    a = poisson_demand(rates, 100, np.random.default_rng(7))
    b = poisson_demand(rates, 100, np.random.default_rng(7))
    c = poisson_demand(rates, 100, np.random.default_rng(8))
    assert np.array_equal(a.time_s, b.time_s) and np.array_equal(a.origin, b.origin)
    assert np.array_equal(a.destination, b.destination)
    assert not np.array_equal(a.time_s, c.time_s)


def test_each_vertiport_is_a_poisson_process_of_its_rate():
    rates = np.array([30.0, 60.0, 10.0])  # per hour
    d = poisson_demand(rates, 40_000, np.random.default_rng(2))
    horizon_h = d.time_s[-1] / 3600.0
    for k, rate in enumerate(rates):
        times = d.time_s[d.origin == k]
        # counts match the rate, and gaps are exponential with mean 3600 / rate
        assert len(times) / horizon_h == pytest.approx(rate, rel=0.03)
        gaps = np.diff(times)
        assert gaps.mean() == pytest.approx(3600.0 / rate, rel=0.03)
        assert stats.kstest(gaps, "expon", args=(0, 3600.0 / rate)).pvalue > 0.001


def test_destinations_are_uniform_over_the_other_vertiports():
    d = poisson_demand(np.ones(4), 40_000, np.random.default_rng(3))
    for k in range(4):
        dest = d.destination[d.origin == k]
        counts = np.bincount(dest, minlength=4)
        assert counts[k] == 0
        others = np.delete(counts, k)
        assert stats.chisquare(others).pvalue > 0.001


@pytest.mark.parametrize("rates", [[1.0], [0.0, 0.0], [1.0, np.nan], [1.0, -1.0]])
def test_bad_rates(rates):
    with pytest.raises(ValueError):
        poisson_demand(np.array(rates), 10, np.random.default_rng(0))


def test_hourly_tables_are_checked_before_their_rows(tmp_path):
    # the demand profile's and the wind's CSV share one reader: missing, unreadable, wrong header
    import pytest

    from atnp_sumo.air.demand import read_hourly_table
    from atnp_sumo.config import load_scenario
    from atnp_sumo.errors import InputError

    (tmp_path / "scenario.toml").write_text('region = "nyc"\n')
    scenario = load_scenario(tmp_path).with_overrides({"demand.profile": "p.csv"})
    with pytest.raises(InputError, match="profile file not found") as caught:
        read_hourly_table(scenario, "demand.profile", ["hour", "multiplier"], "profile file")
    assert "demand.profile = 'p.csv'" in str(caught.value)
    (tmp_path / "p.csv").write_bytes(b"\xff\xfe not text")
    with pytest.raises(InputError, match="cannot read"):
        read_hourly_table(scenario, "demand.profile", ["hour", "multiplier"], "profile file")
    (tmp_path / "p.csv").write_text("hour,mult\n0,1\n")
    with pytest.raises(InputError, match="the first line must be 'hour,multiplier'"):
        read_hourly_table(scenario, "demand.profile", ["hour", "multiplier"], "profile file")
    (tmp_path / "p.csv").write_text(" hour , multiplier \n0,1\n")
    path, rows = read_hourly_table(scenario, "demand.profile", ["hour", "multiplier"], "x")
    assert path == tmp_path / "p.csv" and rows[1] == ["0", "1"]
