"""Every size bounded before anything is allocated, on every route by which an input scales
memory or time: demand from duration x rate, hourly profile multipliers (and their product
with the rate), the span of a thin demand, background cars, a sweep's grid (``--list`` and
``--seeds`` included), a GIF's frames. Each refused at once with one line and no folder."""

from __future__ import annotations

import pytest
from hostile import PROJECT, SMALL, assert_one_line_error, run_in_process

from atnp_sumo.config import load_scenario
from atnp_sumo.errors import InputError
from atnp_sumo.runs.resources import check_memory, demand_size, estimate_bytes

NYC = PROJECT / "scenarios" / "nyc"


def nyc(**overrides):
    return load_scenario(NYC).with_overrides(overrides)


def refused(argv, *fragments, tmp_path):
    out = tmp_path / "out"
    code, _, err = run_in_process("run", [NYC, "--output-dir", out, *SMALL, *argv])
    assert_one_line_error(code, err, *fragments)
    assert not out.exists()


def test_duration_times_rate_beyond_the_passenger_limit_is_refused_before_drawing(tmp_path):
    refused(["--set", "demand.duration_h=8000", "--set", "demand.arrival_rate_scale=1000"],
                 "demand.duration_h", "passengers", tmp_path=tmp_path)


def test_the_expected_demand_of_a_duration_matches_what_is_drawn():
    """The estimate is the mean of what the drawing makes (Poisson: within 5 sigma)."""
    import numpy as np

    from atnp_sumo.maps.vertiport_map import build_map
    from atnp_sumo.runs.airrun import draw_demand

    scenario = nyc(**{"demand.duration_h": 2.5, "demand.profile": "diurnal",
                      "demand.start_hour": 7, "air.agents": 5, "map.vertiports": 4})
    expected, span = demand_size(scenario)
    table = build_map(scenario, np.random.default_rng(1))
    drawn = len(draw_demand(scenario, table, np.random.default_rng(2)))
    assert span == 2.5 * 3600
    assert abs(drawn - expected) < 5 * expected ** 0.5 + 1, (drawn, expected)


@pytest.mark.parametrize("multiplier, needle", [
    ("1e300", "multiplier"), ("2e6", "multiplier"),
])
def test_huge_profile_multipliers_are_refused(make_scenario, tmp_path, multiplier, needle):
    folder = make_scenario(demand={"profile": "profile.csv", "duration_h": 1.0})
    (folder / "profile.csv").write_text("hour,multiplier\n" + "".join(
        f"{h},{multiplier if h == 3 else 1}\n" for h in range(24)))
    out = tmp_path / "out"
    code, _, err = run_in_process("run", [folder, "--output-dir", out, *SMALL])
    assert_one_line_error(code, err, "demand.profile", needle)
    assert not out.exists()


def test_the_product_of_multipliers_and_rate_is_checked_for_overflow(monkeypatch):
    import numpy as np

    from atnp_sumo.runs import airrun, resources

    monkeypatch.setattr(resources, "MAX_MULTIPLIER", float("inf"))
    monkeypatch.setattr(airrun, "demand_profile", lambda s: np.full(24, 1e307))
    with pytest.raises(InputError, match="overflow"):
        demand_size(nyc(**{"demand.duration_h": 1.0}))


def test_tiny_multipliers_cannot_make_the_schedule_span_years(make_scenario, tmp_path):
    """A count of passengers at a vanishing rate: the drawing would allocate an hour's knot
    for every hour it spans; refused first."""
    folder = make_scenario(demand={"profile": "profile.csv"})
    (folder / "profile.csv").write_text("hour,multiplier\n" + "".join(
        f"{h},1e-9\n" for h in range(24)))
    out = tmp_path / "out"
    code, _, err = run_in_process("run", [folder, "--output-dir", out, *SMALL])
    assert_one_line_error(code, err, "demand.profile", "span")
    assert not out.exists()


def test_background_cars_are_in_the_memory_estimate():
    scenario = nyc(**{"ground.background_vehicles_per_hour": 100_000.0,
                      "demand.time_cap_s": 1e7})
    terms = estimate_bytes(scenario)
    assert terms["background traffic"] == pytest.approx(20e3 * 100_000 * 1e7 / 3600)
    with pytest.raises(InputError, match="background traffic"):
        check_memory(scenario, available=16e9)
    assert "background traffic" not in estimate_bytes(nyc())


def test_a_duration_demand_is_in_the_memory_estimate():
    small = estimate_bytes(nyc(**{"demand.duration_h": 1.0}))["passengers"]
    large = estimate_bytes(nyc(**{"demand.duration_h": 100.0}))["passengers"]
    assert large == pytest.approx(100 * small, rel=1e-9)


@pytest.mark.parametrize("listing", [False, True])
def test_a_sweep_grid_beyond_the_limit_is_refused_before_it_is_made(tmp_path, listing):
    sweep = tmp_path / "s.toml"
    keys = ["air.agents", "air.flight_levels", "map.vertiports", "demand.passengers",
            "control.k_best", "air.dt_s", "seed", "demand.arrival_rate_scale"]
    values = {"air.dt_s": [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0],
              "demand.arrival_rate_scale": [0.1 * k for k in range(1, 11)]}
    lines = [f'scenario = "{NYC}"', "[[block]]"]
    for key in keys:
        lines.append(f'"{key}" = {values.get(key, list(range(2, 12)))}')
    sweep.write_text("\n".join(lines) + "\n")
    # enumerated, 10^8 combinations would take hours: the line comes from their count alone
    code, _, err = run_in_process("sweep", [sweep, *(["--list"] if listing else []),
                                            "--output-dir", tmp_path / "out"])
    assert_one_line_error(code, err, "100,000,000 runs", "100,000")
    assert not (tmp_path / "out").exists()


def test_a_huge_seeds_count_is_refused_before_the_list_is_made(tmp_path):
    sweep = tmp_path / "s.toml"
    sweep.write_text(f'scenario = "{NYC}"\n[[block]]\n"air.agents" = [3]\n')
    code, _, err = run_in_process("sweep", [sweep, "--list", "--seeds", 10**12])
    assert_one_line_error(code, err, "--seeds", "100,000")


def test_gif_frames_beyond_memory_are_refused_before_drawing(tmp_path, monkeypatch):
    from atnp_sumo.runs import resources

    run = tmp_path / "run"
    code, _, err = run_in_process("run", [NYC, "--output-dir", run, "--agents", "3",
                                          "--vertiports", "4", "--passengers", "9", "--quiet",
                                          "--mode", "air", "--set", "sumo.enabled=false"])
    assert code == 0, err
    monkeypatch.setattr(resources, "available_bytes", lambda: 50e6)
    code, _, err = run_in_process("plot", [run, "--animate", "--format", "gif",
                                           "--output-dir", tmp_path / "plots"])
    errors = [line for line in err.splitlines() if line.startswith("error:")]
    assert code == 2 and len(errors) == 1 and "GIF frames" in errors[0], err
    assert not (tmp_path / "plots").exists()
