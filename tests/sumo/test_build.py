"""``python -m atnp_sumo.build``: the derived files of a region, rebuilt from their inputs into
a copy of networks/, come out as the committed ones."""

from __future__ import annotations

import gzip
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

PROJECT = Path(__file__).resolve().parents[2]
NYC = PROJECT / "networks" / "nyc"
#: what the region's inputs are (the rest of the folder is built from them)
INPUTS = ("region.toml", "roads.toml", "crossings.toml", "waterways.toml")


def build(networks: Path, *args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "atnp_sumo.build", *map(str, args),
                           "--networks-dir", str(networks)], capture_output=True, text=True,
                          timeout=900, cwd=PROJECT)


@pytest.fixture
def inputs_only(tmp_path) -> Path:
    """networks/ with NYC's inputs and nothing built."""
    (tmp_path / "nyc").mkdir()
    for name in INPUTS:
        shutil.copy2(NYC / name, tmp_path / "nyc" / name)
    return tmp_path


def test_land_and_population_come_out_as_committed(inputs_only):
    done = build(inputs_only, "nyc", "--only", "land", "population")
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert [line.split(":")[1].split()[0] for line in lines] == ["land", "population"]
    assert "M people" in lines[1]
    for name in ("land.npz", "population.npz", "places.csv"):
        assert (inputs_only / "nyc" / name).read_bytes() == (NYC / name).read_bytes(), name
    assert not list((PROJECT / "networks").glob("*/.*.tmp*"))  # the project's own untouched


def net_body(path: Path) -> str:
    """A network without netconvert's header comment (it names the time and the version)."""
    with gzip.open(path) as f:
        text = f.read().decode()
    return text[text.index("<net "):]


@pytest.mark.slow
def test_the_roads_are_rebuilt_as_committed_and_then_up_to_date(inputs_only):
    folder = inputs_only / "nyc"
    shutil.copy2(NYC / "land.npz", folder / "land.npz")  # the roads keep to the land
    done = build(inputs_only, "nyc", "--only", "roads")
    assert done.returncode == 0, done.stderr
    assert "nodes" in done.stdout and "crossings used" in done.stdout
    assert net_body(folder / "roads.net.xml.gz") == net_body(NYC / "roads.net.xml.gz")
    assert (folder / "roads.inputs.sha256").read_text() == (
        NYC / "roads.inputs.sha256").read_text()
    built = (folder / "roads.net.xml.gz").stat().st_mtime_ns
    again = build(inputs_only, "nyc", "--only", "roads")
    assert again.returncode == 0 and "up to date" in again.stdout
    assert (folder / "roads.net.xml.gz").stat().st_mtime_ns == built


def test_an_unknown_region_is_one_line_and_exit_2(inputs_only):
    done = build(inputs_only, "atlantis")
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [done.stderr.strip()]
    assert "atlantis" in done.stderr and "known: nyc" in done.stderr
    assert "Traceback" not in done.stderr
