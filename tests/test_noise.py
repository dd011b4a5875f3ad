"""Noise exposure: single flyovers and take-offs against the analytic formulas and adaptive
quadrature, the Lden weights, overflight counting, the cut-off, and a run's noise outputs (people
conserved, the public columns and summary keys, nothing else changed)."""

import csv
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import quad

from atnp_sumo.air.noise import EVENING_WEIGHT, NoiseExposure, NoiseParams, lden_weight
from atnp_sumo.api import load_scenario, run
from atnp_sumo.runs.noise import NOISE_COLUMNS, NOISE_FILE

PROJECT = Path(__file__).resolve().parents[1]
CELL = 100.0
DT = 10.0


def receiver_grid(exact=False):
    # One receiver of interest at the centre of cell (50, 50): (5,050 m, 5,050 m). ``exact``:
    # every cell gets the exact segment integral (no point sources far from a segment).
    grid = dict(rows=101, cols=101, cell_m=CELL)
    return {**grid, "exact_lengths": 1e9} if exact else grid


def fly_line(exposure, *, y, altitude, speed, x_from, x_to, t0=0.0, agent=0):
    """One aircraft flown along y = const from x_from to x_to in steps of DT."""
    xs = np.arange(x_from, x_to + 1e-9, speed * DT)
    for k in range(len(xs) - 1):
        exposure.add_segments(t0 + k * DT, t0 + (k + 1) * DT, np.array([agent]),
                              np.array([xs[k]]), np.array([y]), np.array([xs[k + 1]]),
                              np.array([y]), np.array([altitude]))
    return t0 + (len(xs) - 1) * DT


def analytic_exposure(l_ref, r_ref, speed, b, s0, s1):
    """Sound exposure of a straight pass without absorption: r_ref^2 / (V b) (atan s1/b -
    atan s0/b) times the source intensity."""
    return 10 ** (l_ref / 10) * r_ref**2 / (speed * b) * (math.atan(s1 / b) - math.atan(s0 / b))


@pytest.mark.parametrize("offset", [0.0, 400.0, 1500.0])
@pytest.mark.parametrize("altitude", [150.0, 450.0])
def test_a_flyover_without_absorption_is_the_analytic_formula(offset, altitude):
    p = NoiseParams(absorption_db_per_km=0.0, cutoff_m=1e6, start_hour=8)
    exposure = NoiseExposure(p, **receiver_grid(exact=True))
    approximate = NoiseExposure(p, **receiver_grid())
    cx = cy = 50.5 * CELL
    fly_line(approximate, y=cy + offset, altitude=altitude, speed=90.0, x_from=cx - 40_500.0,
             x_to=cx + 40_500.0)
    fly_line(exposure, y=cy + offset, altitude=altitude, speed=90.0, x_from=cx - 40_500.0,
             x_to=cx + 40_500.0)
    b = math.hypot(altitude, offset)
    expected = analytic_exposure(p.cruise_db, p.cruise_reference_m, 90.0, b, -40_500.0,
                                 40_500.0)
    assert exposure.energy[50, 50] == pytest.approx(expected, rel=1e-12)
    # the far segments as point sources (the default): within 0.2 dB of the exact pass
    assert abs(10 * math.log10(approximate.energy[50, 50] / expected)) < 0.2
    # the whole line: the classic pi / (V b), a little more than the 81 km flown
    assert expected == pytest.approx(10 ** (p.cruise_db / 10) * p.cruise_reference_m**2
                                     * math.pi / (90.0 * b), rel=0.03)
    lden = exposure.lden_db()[50, 50]
    assert lden == pytest.approx(10 * math.log10(expected / 86_400.0), abs=1e-9)
    assert exposure.lmax[50, 50] == pytest.approx(p.cruise_db - 20 * math.log10(b / 500.0),
                                                  abs=1e-9)


@pytest.mark.parametrize("offset", [0.0, 800.0])
def test_a_flyover_with_absorption_is_the_quadrature(offset):
    p = NoiseParams(absorption_db_per_km=5.0, cutoff_m=1e6, start_hour=8)
    alpha = p.alpha_db_per_m
    exposure = NoiseExposure(p, **receiver_grid(exact=True))
    approximate = NoiseExposure(p, **receiver_grid())
    cx = cy = 50.5 * CELL
    altitude, speed = 300.0, 90.0
    for e in (exposure, approximate):
        fly_line(e, y=cy + offset, altitude=altitude, speed=speed, x_from=cx - 9_000.0,
                 x_to=cx + 9_000.0)

    def intensity(t):
        r = math.sqrt(altitude**2 + offset**2 + (speed * t) ** 2)
        return 10 ** ((p.cruise_db - 20 * math.log10(r / 500.0) - alpha * (r - 500.0)) / 10)

    expected, _ = quad(intensity, -100.0, 100.0, epsabs=0, epsrel=1e-12, limit=200,
                       points=[0.0])
    # 3-point Gauss-Legendre on the absorption: 0.001 dB
    assert exposure.energy[50, 50] == pytest.approx(expected, rel=3e-4)
    assert abs(10 * math.log10(approximate.energy[50, 50] / expected)) < 0.2
    r = math.hypot(altitude, offset)
    assert exposure.lmax[50, 50] == pytest.approx(float(p.level_at(r)), abs=1e-9)


def test_a_take_off_is_a_point_source_for_its_duration():
    p = NoiseParams(cutoff_m=1e6, start_hour=8)
    exposure = NoiseExposure(p, **receiver_grid())
    exposure.add_terminal(0.0, np.array([50.5 * CELL + 300.0]), np.array([50.5 * CELL]))
    r = math.hypot(300.0, p.terminal_height_m)
    level = float(p.level_at(r, terminal=True))
    assert exposure.lmax[50, 50] == pytest.approx(level, abs=1e-9)
    assert exposure.energy[50, 50] == pytest.approx(10 ** (level / 10) * p.terminal_s,
                                                    rel=1e-12)
    # louder than a cruising aircraft at the same distance (hover, take-off, landing)
    assert level > float(p.level_at(r))


def test_lden_weights_day_evening_night():
    assert lden_weight([0.0, 11 * 3600.0, 12 * 3600.0], start_hour=7).tolist() == [
        1.0, 1.0, EVENING_WEIGHT]
    assert lden_weight([0.0, 3599.0, 3600.0, 9 * 3600.0], start_hour=22).tolist() == [
        EVENING_WEIGHT, EVENING_WEIGHT, 10.0, 1.0]
    energies = []
    for start in (8, 20, 2):  # the same flyover by day, in the evening and at night
        p = NoiseParams(start_hour=start)
        exposure = NoiseExposure(p, **receiver_grid())
        fly_line(exposure, y=50.5 * CELL, altitude=300.0, speed=90.0, x_from=0.0,
                 x_to=10_000.0)
        energies.append(exposure.lden_db()[50, 50])
    assert energies[1] - energies[0] == pytest.approx(5.0, abs=1e-9)
    assert energies[2] - energies[0] == pytest.approx(10.0, abs=1e-9)


def test_a_run_longer_than_a_day_averages_over_its_days():
    p = NoiseParams(start_hour=8)
    one = NoiseExposure(p, **receiver_grid())
    fly_line(one, y=50.5 * CELL, altitude=300.0, speed=90.0, x_from=0.0, x_to=10_000.0)
    two = NoiseExposure(p, **receiver_grid())
    fly_line(two, y=50.5 * CELL, altitude=300.0, speed=90.0, x_from=0.0, x_to=10_000.0)
    late = NoiseExposure(p, **receiver_grid())  # a day whose last landing is past midnight
    late.add_segments(86_400.0, 87_000.0, np.empty(0, np.int64), *([np.empty(0)] * 5))
    assert late.days() == 1
    two.add_segments(172_000.0, 172_800.0, np.empty(0, np.int64), *([np.empty(0)] * 5))
    assert two.days() == 2
    longer = NoiseExposure(p, **receiver_grid())  # a day and a half: two days, not one
    longer.add_segments(129_000.0, 129_600.0, np.empty(0, np.int64), *([np.empty(0)] * 5))
    assert longer.days() == 2
    assert one.lden_db()[50, 50] - two.lden_db()[50, 50] == pytest.approx(10 * math.log10(2))


def test_a_pass_is_one_overflight_however_many_steps_it_takes():
    p = NoiseParams(overflight_db=50.0, start_hour=8)
    exposure = NoiseExposure(p, **receiver_grid())
    # at 150 m the pass is above 50 dB for several steps at the cells under it
    end = fly_line(exposure, y=50.5 * CELL, altitude=150.0, speed=90.0, x_from=0.0,
                   x_to=10_000.0)
    assert exposure.overflights[50, 50] == 1
    assert exposure.overflights[50, 10:90].tolist() == [1] * 80
    # the same aircraft again, after a step away from the line: a second pass
    exposure.add_segments(end, end + DT, np.empty(0, np.int64), *([np.empty(0)] * 5))
    fly_line(exposure, y=50.5 * CELL, altitude=150.0, speed=90.0, x_from=0.0, x_to=10_000.0,
             t0=end + DT)
    assert exposure.overflights[50, 50] == 2
    # two aircraft side by side at once are two passes
    both = NoiseExposure(p, **receiver_grid())
    for agent in (0, 1):
        both.add_segments(0.0, DT, np.array([agent]), np.array([4500.0]), np.array([5050.0]),
                          np.array([5400.0]), np.array([5050.0]), np.array([150.0]))
    assert both.overflights[50, 50] == 2
    # far above the threshold's reach: none
    high = NoiseExposure(p, **receiver_grid())
    fly_line(high, y=50.5 * CELL, altitude=2000.0, speed=90.0, x_from=0.0, x_to=10_000.0)
    assert high.overflights.sum() == 0 and high.energy[50, 50] > 0


def test_the_cut_off_leaves_out_only_faint_sound():
    levels = []
    for cutoff in (3000.0, 50_000.0):
        p = NoiseParams(cutoff_m=cutoff, start_hour=8)
        exposure = NoiseExposure(p, **receiver_grid())
        fly_line(exposure, y=50.5 * CELL, altitude=300.0, speed=90.0, x_from=0.0,
                 x_to=10_000.0)
        exposure.add_terminal(0.0, np.array([2000.0]), np.array([2000.0]))
        levels.append(exposure.lden_db())
    near, far = levels
    assert np.isfinite(far).all()
    # where the sound matters (within 25 dB of the loudest cell) the cut-off changes < 0.1 dB;
    # what it drops entirely is 40 dB fainter than the loudest
    matters = far > far.max() - 25.0
    assert matters.sum() > 500
    assert np.abs(near[matters] - far[matters]).max() < 0.1
    assert far[~np.isfinite(near)].max() < far.max() - 40.0


# ----------------------------------------------------------------------------------------------
# A run's noise outputs


SMALL = {"air.agents": 6, "map.vertiports": 5, "demand.passengers": 24, "output.fcd": False}


@pytest.fixture(scope="module")
def noisy(tmp_path_factory):
    scenario = load_scenario(PROJECT / "scenarios" / "nyc")
    out = tmp_path_factory.mktemp("noise")
    quiet = run(scenario, overrides=SMALL, sumo=False, output_dir=out / "quiet")
    loud = run(scenario, overrides={**SMALL, "noise.enabled": True}, sumo=False,
               output_dir=out / "loud")
    return quiet, loud


def test_people_are_conserved_and_the_columns_are_the_contract(noisy):
    _, loud = noisy
    with open(loud.output_dir / NOISE_FILE, newline="") as handle:
        rows = list(csv.reader(handle))
    assert tuple(rows[0]) == NOISE_COLUMNS == ("cell_x", "cell_y", "lon", "lat", "people",
                                               "lden_db", "lmax_db", "overflights")
    cells = {(r[0], r[1]) for r in rows[1:]}
    assert len(cells) == len(rows) - 1  # each cell once
    from atnp_sumo.maps.population import PopulationGrid

    grid = PopulationGrid.load(PROJECT / "networks" / "nyc" / "population.npz")
    assert len(cells) == int((grid.people > 0).sum())
    assert sum(float(r[4]) for r in rows[1:]) == pytest.approx(grid.total, rel=1e-6)
    block = loud.summary["noise"]
    assert {"people_lden_above_55_db", "people_lmax_above_65_db",
            "population_weighted_lden_db", "overflights_per_person_mean"} <= set(block)
    assert block["people"] == pytest.approx(grid.total, abs=0.1)
    heard = [float(r[5]) for r in rows[1:] if r[5]]
    assert heard and block["max_lden_db"] == pytest.approx(max(heard), abs=0.01)


def test_noise_is_off_by_default_and_changes_nothing_else(noisy):
    quiet, loud = noisy
    assert "noise" not in quiet.summary
    assert not (quiet.output_dir / NOISE_FILE).exists()
    for name in ("air-tripinfo.xml", "conflicts.csv", "passengers.csv", "vertiports.csv"):
        assert (quiet.output_dir / name).read_bytes() == (loud.output_dir / name).read_bytes()


def test_the_plot_command_draws_the_noise_map(noisy, tmp_path):
    import subprocess
    import sys

    _, loud = noisy
    done = subprocess.run([sys.executable, "-m", "atnp_sumo.plot", str(loud.output_dir),
                           "--output-dir", str(tmp_path), "--no-replay"], cwd=PROJECT,
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "noise-map.png").stat().st_size > 10_000
    assert "noise-map.png" in done.stdout


def test_a_damaged_noise_file_is_one_line_naming_it(tmp_path):
    from atnp_sumo.errors import InputError
    from atnp_sumo.output.noise import read_noise_exposure

    bad = tmp_path / NOISE_FILE
    bad.write_text("cell_x,cell_y,lon,lat,people,lden_db,lmax_db,overflights\n1,2,3,4,x,,,0\n")
    with pytest.raises(InputError, match="line 2"):
        read_noise_exposure(bad)
    bad.write_text("cell_x,cell_y\n")
    with pytest.raises(InputError, match="first line"):
        read_noise_exposure(bad)
