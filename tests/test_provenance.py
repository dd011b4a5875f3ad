"""Provenance: what every summary says about the code that made it, the rule for a dirty tree,
and how a report names the code behind its tables."""

from __future__ import annotations

import shutil
import subprocess

import pytest

from atnp_sumo import __version__
from atnp_sumo.experiments.report import Run, code_lines
from atnp_sumo.experiments.reproduce import choose_rows, compare, is_timing
from atnp_sumo.provenance import code_digest, git_state, provenance

needs_git = pytest.mark.skipif(shutil.which("git") is None, reason="git is not installed")


def test_the_block_has_every_key():
    block = provenance()
    assert set(block) >= {"version", "commit", "dirty", "code_digest", "python", "packages",
                          "platform"}
    assert block["version"] == __version__
    assert set(block["packages"]) >= {"numpy", "scipy", "numba", "sumo"}
    import numpy

    assert block["packages"]["numpy"] == numpy.__version__
    assert block["packages"]["sumo"]  # libsumo's version: the tests run with SUMO installed
    assert block["commit"] is None or len(block["commit"]) == 40
    assert block["dirty"] in (None, True, False)


def git(repo, *args):
    subprocess.run(["git", "-C", str(repo), *args], check=True, capture_output=True,
                   env={"GIT_AUTHOR_NAME": "t", "GIT_AUTHOR_EMAIL": "t@example.org",
                        "GIT_COMMITTER_NAME": "t", "GIT_COMMITTER_EMAIL": "t@example.org",
                        "HOME": str(repo), "PATH": "/usr/bin:/bin"})


@needs_git
def test_dirty_means_code_or_inputs_changed_not_results(tmp_path):
    repo = tmp_path / "checkout"
    for name in ("atnp_sumo/__init__.py", "scenarios/nyc/scenario.toml", "results/x/results.csv",
                 "docs/a.md", "pyproject.toml"):
        (repo / name).parent.mkdir(parents=True, exist_ok=True)
        (repo / name).write_text("v1\n")
    git(repo, "init", "-q")
    git(repo, "add", ".")
    git(repo, "commit", "-q", "-m", "one")
    head = subprocess.run(["git", "-C", str(repo), "rev-parse", "HEAD"], capture_output=True,
                          text=True, check=True).stdout.strip()
    package = repo / "atnp_sumo"
    assert git_state(package) == (head, False)
    # a sweep rewriting its table in the checkout, or an edited doc: still clean
    (repo / "results/x/results.csv").write_text("v2\n")
    (repo / "docs/a.md").write_text("v2\n")
    (repo / "results/x/run").mkdir()
    assert git_state(package) == (head, False)
    # code, an input, or a new untracked module: dirty
    for name in ("atnp_sumo/__init__.py", "scenarios/nyc/scenario.toml", "pyproject.toml"):
        original = (repo / name).read_text()
        (repo / name).write_text("v2\n")
        assert git_state(package) == (head, True), name
        (repo / name).write_text(original)
    (repo / "atnp_sumo/new.py").write_text("x = 1\n")
    assert git_state(package) == (head, True)
    # the digest tells one dirty tree from another, and a clean one from both
    first = code_digest(package)
    assert first == code_digest(package)
    (repo / "atnp_sumo/new.py").write_text("x = 2\n")
    second = code_digest(package)
    assert second != first
    (repo / "atnp_sumo/new.py").unlink()
    assert code_digest(package) not in (first, second)
    (repo / "results/x/results.csv").write_text("v3\n")  # results never change it
    assert code_digest(package) == code_digest(package)


@needs_git
def test_outside_a_checkout_there_is_no_commit(tmp_path):
    package = tmp_path / "site-packages" / "atnp_sumo"
    package.mkdir(parents=True)
    (package / "__init__.py").write_text("")
    assert git_state(package) == (None, None)
    # a checkout that holds the folder but does not track the package (a venv inside a repo)
    git(tmp_path, "init", "-q")
    assert git_state(package) == (None, None)


def run(commit, dirty=False, run_id="r"):
    return Run(run_id=run_id, status="ok", error="", settings={}, metrics={}, line=2,
               commit=commit, dirty=dirty)


def test_a_report_names_the_code_behind_a_table():
    clean = code_lines([run("a" * 40), run("a" * 40)])
    assert clean == [f"Made by commit `{'a' * 12}` (a clean tree), all 2 runs."]
    mixed = "\n".join(code_lines([run("a" * 40), run("b" * 40), run("b" * 40)]))
    assert "Warning: this table mixes runs made by 2 commits" in mixed
    assert f"`{'b' * 12}` (2 runs), `{'a' * 12}` (1 runs)" in mixed
    dirty = "\n".join(code_lines([run("a" * 40), run("a" * 40, dirty=True)]))
    assert "Warning: 1 of its 2 runs were made from a dirty tree" in dirty
    unknown = "\n".join(code_lines([run(None), run("a" * 40)]))
    assert "Warning: 1 of its 2 runs name no commit" in unknown


def test_rows_are_drawn_by_the_seed():
    rows = [run("a", run_id=f"r{i}") for i in range(10)]
    rows[3] = Run("r3", "failed", "boom", {}, {}, 5)
    first = [r.run_id for r in choose_rows(rows, 3, seed=7)]
    assert first == [r.run_id for r in choose_rows(rows, 3, seed=7)]
    assert len(set(first)) == 3 and "r3" not in first
    assert first == sorted(first, key=lambda name: int(name[1:]))  # in the table's order
    draws = {tuple(r.run_id for r in choose_rows(rows, 3, seed=s)) for s in range(20)}
    assert len(draws) > 1
    assert [r.run_id for r in choose_rows(rows, None, 0)] == [r.run_id for r in rows
                                                              if r.status == "ok"]


def test_compare_skips_wall_clock_figures_only():
    assert is_timing("wall_time_s") and is_timing("real_time_factor")
    assert is_timing("door_to_door.taxi_sizing_wall_s") and not is_timing("air.wait_mean_s")
    recorded = {"air.wait_mean_s": "60.1", "real_time_factor": "300.0", "air.los_events": "3"}
    fresh = {"air.wait_mean_s": "60.1", "real_time_factor": "280.0", "air.los_events": "4",
             "air.nmac_events": "1"}
    assert compare(recorded, fresh) == ["air.los_events: 3 -> 4", "air.nmac_events: (none) -> 1"]


def test_the_trip_ratio_spread_is_pooled_over_trips_as_the_authors_compute_it():
    import math

    import numpy as np

    from atnp_sumo.experiments import report

    rng = np.random.default_rng(2)
    trips = [rng.uniform(1.0, 3.0, k) for k in (5, 40, 1, 12)]  # per seed, the trips' ratios
    trips.append(np.empty(0))  # a seed that delivered nobody across 2 d_land
    columns = ("air.trip_ratio_paper", report.TRIP_SPREAD, report.TRIP_COUNT)
    runs = [Run(f"s{i}", "ok", "", {}, {
        columns[0]: repr(float(t.mean())) if len(t) else "",
        columns[1]: repr(float(t.std())) if len(t) else "",
        columns[2]: str(len(t))}, i + 2) for i, t in enumerate(trips)]
    results = report.Results(source=__import__("pathlib").Path("results.csv"), swept_keys=(),
                             metric_columns=columns, runs=tuple(runs))
    stats = report.pooled_trip_stats(runs, results)
    every = np.concatenate(trips)
    assert math.isclose(stats.mean, float(every.mean()), rel_tol=1e-12)
    assert math.isclose(stats.std, float(np.std(every)), rel_tol=1e-9)
    assert stats.n == 4
    # the spread over seeds of the per-seed means is another (smaller) number
    assert stats.std > 2 * float(np.std([t.mean() for t in trips if len(t)]))
    # a table from before the columns existed: no pooling
    old = report.Results(source=results.source, swept_keys=(), metric_columns=columns[:1],
                         runs=tuple(runs))
    assert report.pooled_trip_stats(runs, old) is None


def _has_history(*commits: str) -> bool:
    from atnp_sumo.experiments.reproduce import made_before

    return all(made_before(c, c) is not None for c in commits)


RELEASE_COMMIT = "eb6cbc5633ac1e02ea8045a5ac09d4a2c38d015f"  # made most committed folders


@needs_git
def test_a_row_made_before_a_default_changed_is_rerun_with_the_default_of_its_commit():
    from atnp_sumo.experiments.reproduce import DEFAULT_HISTORY, made_before, settings_of_its_time

    grouped = DEFAULT_HISTORY["control.candidates"][1][1]
    metered, threshold_again = (c for _, c in DEFAULT_HISTORY["control.hold"][1:])
    if not _has_history(RELEASE_COMMIT, grouped, metered, threshold_again):
        pytest.skip("this checkout has no git history back to the release")
    assert made_before(RELEASE_COMMIT, grouped) is True
    assert made_before(grouped, grouped) is False  # the change itself has the new default
    # the release ran the old candidate search; it pinned its hold rule, so that is not pinned
    settings, notes = settings_of_its_time({"seed": 1, "control.hold": "threshold"},
                                           RELEASE_COMMIT)
    assert settings == {"seed": 1, "control.hold": "threshold",
                        "control.candidates": "distinct"}
    assert notes == ["control.candidates = 'distinct', the default of its commit"]
    # a row of the release that relied on the hold default ran the meter (3c4f84e .. 8a28c8b)
    settings, notes = settings_of_its_time({}, RELEASE_COMMIT)
    assert settings == {"control.candidates": "distinct", "control.hold": "metered"}
    # before the meter was the default, and since: threshold, today's default, nothing pinned
    assert settings_of_its_time({}, f"{metered}~1")[0] == {"control.candidates": "distinct"}
    assert settings_of_its_time({}, threshold_again) == ({}, [])
    # a threshold key chose the threshold rule by itself: the hold default is not pinned
    assert settings_of_its_time({"control.hold_threshold": 3.0}, RELEASE_COMMIT)[0] == {
        "control.hold_threshold": 3.0, "control.candidates": "distinct"}
    # a key set by the sweep or given by the scenario file: left alone
    assert settings_of_its_time({"control.candidates": "all", "control.hold": "off"},
                                RELEASE_COMMIT) == ({"control.candidates": "all",
                                                     "control.hold": "off"}, [])
    assert settings_of_its_time({}, RELEASE_COMMIT, frozenset(
        {"control.candidates", "control.hold"})) == ({}, [])
    # made by no known commit, or none recorded: nothing pinned
    assert settings_of_its_time({}, None) == ({}, [])
    assert settings_of_its_time({}, "0" * 40) == ({}, [])
