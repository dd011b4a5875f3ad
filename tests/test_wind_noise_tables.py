"""experiments/wind_noise_tables.py on a tiny sweep folder: the table, and the loud cells per
group, named by the nearest place, or a line saying there are none."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

PROJECT = Path(__file__).resolve().parents[1]


def load_script():
    spec = importlib.util.spec_from_file_location("experiments_wind_noise_tables",
                                                  PROJECT / "experiments" / "wind_noise_tables.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def fake_run(folder: Path, name: str, agents: int, seed: int, lden: list[float]) -> None:
    run = folder / name
    run.mkdir()
    summary = {"status": "complete", "config": {"air.agents": agents, "seed": seed,
                                                "region": "nyc"},
               "air": {"wait_mean_s": 50.0 + seed, "los_per_agent_hour": 1.0},
               "noise": {"people_lden_above_55_db": 10.0 * seed, "max_lden_db": max(lden)}}
    (run / "summary.json").write_text(json.dumps(summary))
    rows = ["cell_x,cell_y,lon,lat,people,lden_db"]
    rows += [f"{1000.0 * i},0.0,-73.9,40.7,{100 * (i + 1)},{v}" for i, v in enumerate(lden)]
    (run / "noise-exposure.csv").write_text("\n".join(rows) + "\n")


def test_loud_cells_are_named_and_a_quiet_group_says_so(tmp_path):
    script = load_script()
    folder = tmp_path / "sweep"
    folder.mkdir()
    (folder / "sweep.toml").write_text('seeds = [1, 2]\n[[block]]\n"air.agents" = [40, 80]\n')
    for seed in (1, 2):
        fake_run(folder, f"loud{seed}", 80, seed, [60.0, 50.0, 57.0])
        fake_run(folder, f"quiet{seed}", 40, seed, [40.0, 45.0, 50.0])
    places = tmp_path / "places.csv"
    places.write_text("name,x,y\nFar Rockaway,50000,0\nAstoria,1900,0\nHarlem,100,0\n")
    out = tmp_path / "tables.md"
    assert script.main([str(folder), "--places", str(places), "--output", str(out)]) == 0
    text = out.read_text()
    assert "| air.agents | seeds | wait_mean_s |" in text
    assert "| 40 | 2 | 51.5 (51-52) |" in text
    assert "air.agents = 40: no cell at 55 dB Lden or more (energy mean over 2 seeds)" in text
    loud = text.split("air.agents = 80: the cells with the most people at 55 dB Lden")[1]
    lines = [line for line in loud.splitlines() if line.startswith("- ")]
    # the two cells above 55 dB, most people first: cell 2 (300 people) then cell 0 (100)
    assert lines == ["- Astoria (0.1 km): 300 people, Lden 57.0 dB, lon -73.9000 lat 40.7000",
                     "- Harlem (0.1 km): 100 people, Lden 60.0 dB, lon -73.9000 lat 40.7000"]
    assert "{" not in text  # no Python dict in the captions
