"""`python -m atnp_sumo.scenario build|plot` as a user runs it: files, SUMO loading, bad input."""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

import pytest

from atnp_sumo.sumo.binaries import run_tool

PROJECT = Path(__file__).resolve().parents[2]


def test_build_writes_a_map_sumo_loads(tmp_path, cli, xsd_errors):
    out = tmp_path / "map"
    done = cli("scenario", "build", "scenarios/nyc", "--seed", 3, "--vertiports", 6,
               "--output-dir", out)
    assert done.returncode == 0, done.stderr
    assert sorted(p.name for p in out.iterdir()) == ["nyc.sumocfg", "vertiports.add.xml",
                                                      "vertiports.csv"]
    assert xsd_errors(out / "vertiports.add.xml", "additional_file.xsd") == []
    assert xsd_errors(out / "nyc.sumocfg", "sumoConfiguration.xsd") == []
    rows = list(csv.DictReader((out / "vertiports.csv").open()))
    assert list(rows[0]) == ["id", "lon", "lat", "x", "y", "arrival_rate_per_h", "road_edge",
                             "road_pos"]
    assert len(rows) == 6 and all(r["road_edge"] for r in rows)
    # plain sumo loads the scenario with the additional file and runs
    run_tool(["sumo", "-c", out / "nyc.sumocfg", "--end", "20", "--no-step-log"], what="test")


def test_committed_scenarios_load_in_plain_sumo():
    for name in ("nyc", "bayarea"):
        cfg = PROJECT / "scenarios" / name / f"{name}.sumocfg"
        run_tool(["sumo", "-c", cfg, "--end", "10", "--no-step-log"], what="test")


def test_plot_writes_a_png(tmp_path, cli):
    out = tmp_path / "nyc.png"
    done = cli("scenario", "plot", "scenarios/nyc", "--output", out)
    assert done.returncode == 0, done.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 50_000


def test_same_seed_same_map_other_seed_other_map(tmp_path, cli):
    texts = []
    for seed, name in ((5, "a"), (5, "b"), (6, "c")):
        done = cli("scenario", "build", "scenarios/nyc", "--seed", seed, "--output-dir",
                   tmp_path / name)
        assert done.returncode == 0, done.stderr
        texts.append((tmp_path / name / "vertiports.csv").read_text())
    assert texts[0] == texts[1] != texts[2]


# Bad input: one line on stderr, exit code 2, no traceback, nothing written.


def scenario_copy(tmp_path, text: str, networks: Path | None = None) -> Path:
    folder = tmp_path / "scen"
    folder.mkdir()
    text = f'networks_dir = "{networks or PROJECT / "networks"}"\n' + text
    (folder / "scenario.toml").write_text(text)
    return folder


def networks_copy(tmp_path, drop: str) -> Path:
    root = tmp_path / "networks"
    shutil.copytree(PROJECT / "networks" / "nyc", root / "nyc",
                    ignore=shutil.ignore_patterns(drop))
    return root


def grid_with_three_people_cells(tmp_path) -> Path:
    # An ESRI ASCII grid in lon/lat over Manhattan with only three populated cells.
    rows = [["0"] * 10 for _ in range(10)]
    rows[2][3], rows[5][5], rows[7][8] = "1000", "2000", "3000"
    text = ("ncols 10\nnrows 10\nxllcorner -74.02\nyllcorner 40.70\ncellsize 0.01\n"
            "NODATA_value -9999\n" + "\n".join(" ".join(r) for r in rows) + "\n")
    path = tmp_path / "tiny.asc"
    path.write_text(text)
    return path


CASES = {
    "unknown key": ('region = "nyc"\n[air]\nagnets = 4\n', None, r"air\.agnets = 4"),
    "wrong type": ('region = "nyc"\n[map]\nvertiports = "twelve"\n', None,
                   r"map\.vertiports = 'twelve': must be an int"),
    "m below 2": ('region = "nyc"\n[map]\nvertiports = 1\n', None, r"map\.vertiports = 1"),
    "unknown region": ('region = "atlantis"\n', None, r"region = 'atlantis': no such region"),
    "missing raster": ('region = "nyc"\n[map]\npopulation = "gpw.tif"\n', None,
                       r"map\.population = 'gpw\.tif': population raster not found"),
    "missing network": ('region = "nyc"\n', "roads.net.xml.gz", r"roads\.net\.xml\.gz: network"),
    "missing population": ('region = "nyc"\n', "population.npz",
                           r"population\.npz: population file not found"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_bad_input_is_one_clear_line(tmp_path, cli, case):
    text, drop, pattern = CASES[case]
    networks = networks_copy(tmp_path, drop) if drop else None
    folder = scenario_copy(tmp_path, text, networks)
    out = tmp_path / "out"
    done = cli("scenario", "build", folder, "--output-dir", out)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), done.stderr
    assert "Traceback" not in done.stderr
    import re

    assert re.search(pattern, lines[0]), lines[0]
    assert not out.exists() or not any(out.iterdir())


def test_more_vertiports_than_populated_cells(tmp_path, cli):
    from atnp_sumo.maps.rasters import load_population_raster
    from atnp_sumo.maps.regions import load_region

    raster = grid_with_three_people_cells(tmp_path)
    populated = int((load_population_raster(raster, load_region("nyc")).people > 0).sum())
    m = populated + 1
    folder = scenario_copy(tmp_path, f'region = "nyc"\n[map]\nvertiports = {m}\n'
                           f'population = "{raster}"\n')
    done = cli("scenario", "build", folder, "--output-dir", tmp_path / "out")
    assert done.returncode == 2
    assert (f"map.vertiports = {m}: more vertiports than populated cells ({populated})"
            in done.stderr)


def test_a_raster_population_drives_the_map(tmp_path, cli):
    raster = grid_with_three_people_cells(tmp_path)
    folder = scenario_copy(tmp_path, f'region = "nyc"\n[map]\nvertiports = 3\n'
                           f'min_separation_m = 500.0\npopulation = "{raster}"\n')
    done = cli("scenario", "build", folder, "--output-dir", tmp_path / "out")
    assert done.returncode == 0, done.stderr
    rows = list(csv.DictReader((tmp_path / "out" / "vertiports.csv").open()))
    # people in three places only: three vertiports, the busiest where most people live
    rates = sorted(float(r["arrival_rate_per_h"]) for r in rows)
    assert len(rows) == 3 and rates[0] < rates[-1]
