"""The sweep report (atnp_sumo.report) and the paper's values it prints
(atnp_sumo.experiments.paper).

The fixture tests/data/report-fixture/ is a hand-made sweep directory: NYC, assignments greedy
and proposed, fleet columns mcts 40/12 and greedy 100/16, seeds 1-3, the run proposed / greedy
100 / seed 3 failed. Its metric values were chosen so that means and standard deviations can be
worked out by hand (see the expected cells below); it has our metrics and the paper-rule ones
(``air.*_per_agent_paper`` = ``air.*_events_cooldown`` / agents, ``air.trip_ratio_paper``).
Every test copies it into tmp_path first.
"""

from __future__ import annotations

import csv
import os
import re
import shutil
import statistics
import subprocess
import sys
from pathlib import Path

import pytest

from atnp_sumo.experiments import paper, report
from atnp_sumo.files import is_manifest

PROJECT = Path(__file__).resolve().parents[1]
FIXTURE = PROJECT / "tests" / "data" / "report-fixture"
PAPER_TEX = PROJECT.parent / "shared" / "reference" / "air-taxi-networks-paper.tex"
FAILED_RUN = "proposed_density_greedy_agents100_vertiports16_seed3"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
PAPER_RULES = "Under the paper's rules"
OUR_RULES = "Under our rules"
# The columns a results.csv written before the paper-rule metrics lacks.
NEW_COLUMNS = ("air.los_events_cooldown", "air.los_events_sampled", "air.los_per_agent_paper",
               "air.nmac_events_cooldown", "air.nmac_events_sampled", "air.nmac_per_agent_paper",
               "air.trip_ratio_paper", "air.trip_ratio_paper_excluded")


def written_names(folder) -> list[str]:
    """The files in ``folder``, sorted, but the program's record of them (its manifest)."""
    return sorted(p.name for p in folder.iterdir() if not is_manifest(p.name))



@pytest.fixture
def sweep_dir(tmp_path) -> Path:
    target = tmp_path / "sweep"
    shutil.copytree(FIXTURE, target)
    return target


def run_cli(*args: str | Path) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(PROJECT), env.get("PYTHONPATH")]))
    env["MPLBACKEND"] = "Agg"
    return subprocess.run([sys.executable, "-m", "atnp_sumo.report", *map(str, args)],
                          cwd=PROJECT, env=env, capture_output=True, text=True, timeout=120)


def make(sweep_dir: Path, *extra: str) -> str:
    assert report.main([str(sweep_dir), *extra]) == 0
    return (sweep_dir / "report.md").read_text(encoding="utf-8")


def metric_row(text: str, metric_label: str, assignment: str) -> str:
    """The table row of ``assignment`` inside the block of ``metric_label``."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(f"| **{metric_label}** |"))
    for line in lines[start:]:
        if line.split("|")[2].strip() == assignment:
            return line
    raise AssertionError(f"no {assignment} row under {metric_label}")


def cells_of(row: str) -> list[str]:
    return [cell.strip() for cell in row.strip().strip("|").split("|")]


def section(text: str, heading: str) -> str:
    """The text under ``## heading`` up to the next heading."""
    assert f"\n## {heading}\n" in text, f"no section {heading!r}"
    return text.split(f"\n## {heading}\n", 1)[1].split("\n## ", 1)[0]


def table_cells(text: str) -> list[str]:
    """Every value cell (the third column on) of the metric rows of the tables in ``text``."""
    rows = [line for line in text.splitlines() if line.startswith("| ")
            and not line.startswith(("| **Trajectory**", "| **Agents**", "| **Vertiports**",
                                     "| *Metric*"))]
    return [cell for row in rows for cell in cells_of(row)[2:]]


# ---------------------------------------------------------------------------------------------
# The report of the fixture


def test_our_rule_cells_are_mean_and_population_std_without_the_paper(sweep_dir):
    ours = section(make(sweep_dir), OUR_RULES)
    # LOS, proposed, mcts 40/12: seeds 0.15, 0.18, 0.21 -> 0.180 ± sqrt(0.0006) = 0.024;
    # greedy 100/16: seeds 19 and 21 (seed 3 failed) -> 20.000 ± 1.000 (the sample std would
    # be 1.414). The paper's row counts by its own rule: no paper value beside these.
    assert cells_of(metric_row(ours, "LOSs / (hr agent)", "proposed")) == [
        "", "proposed", "0.180 ± 0.024", "20.000 ± 1.000 [n=2]"]
    assert statistics.pstdev([0.15, 0.18, 0.21]) == pytest.approx(0.0245, abs=5e-5)
    # NMAC, greedy: 0, 0.01, 0.02 -> 0.010 ± 0.008; 10, 12, 14 -> 12.000 ± 1.633.
    assert cells_of(metric_row(ours, "NMACs / (hr agent)", "greedy")) == [
        "**NMACs / (hr agent)**", "greedy", "0.010 ± 0.008", "12.000 ± 1.633"]
    # Decimals as in the paper: 1 for passengers per hour, 0 for seconds, 3 for the trip ratio.
    assert cells_of(metric_row(ours, "Passengers / (hr agent)", "greedy"))[2:] == [
        "9.5 ± 0.4", "10.3 ± 0.2"]
    assert cells_of(metric_row(ours, "Avg wait time (s)", "greedy"))[2:] == [
        "190 ± 8", "105 ± 4"]
    assert cells_of(metric_row(ours, "Max wait time (s)", "proposed"))[2:] == [
        "650 ± 41", "410 ± 10 [n=2]"]
    # Time on board over the shortest flight: 1.35, 1.4, 1.45 and 1.4, 1.6.
    assert cells_of(metric_row(ours, "Trip ratio", "proposed"))[2:] == [
        "1.400 ± 0.041", "1.500 ± 0.100 [n=2]"]
    assert "(paper" not in ours
    assert ours.splitlines()[1] == (
        "Counted our way (see above); the paper's values are not beside these cells, since its "
        "rows count by the authors' rules, not ours.")


def test_paper_rule_cells_are_beside_the_papers_values(sweep_dir):
    text = make(sweep_dir)
    rules = section(text, PAPER_RULES)
    # NMAC by the paper's rule (cooldown events / agents), greedy: 0, 1, 2 events / 40 agents
    # -> 0.025 ± 0.020; 1200, 1300, 1400 / 100 -> 13.000 ± 0.816. Beside the paper's NMAC row.
    assert cells_of(metric_row(rules, "NMACs / (hr agent)", "greedy")) == [
        "**NMACs / (hr agent)**", "greedy", "0.025 ± 0.020 (paper 0.005 ± 0.010)",
        "13.000 ± 0.816 (paper 12.730 ± 1.971)"]
    # proposed: 0, 1, 0 / 40 -> 0.008 ± 0.012; 45, 55 / 100 (seed 3 failed) -> 0.500 ± 0.050.
    assert cells_of(metric_row(rules, "NMACs / (hr agent)", "proposed"))[2:] == [
        "0.008 ± 0.012 (paper 0.012 ± 0.023)", "0.500 ± 0.050 [n=2] (paper 0.506 ± 0.089)"]
    # LOS: 4, 8, 12 / 40 -> 0.200 ± 0.082; 4800, 5000, 5200 / 100 -> 50.000 ± 1.633.
    assert cells_of(metric_row(rules, "LOSs / (hr agent)", "greedy"))[2:] == [
        "0.200 ± 0.082 (paper 0.370 ± 0.175)", "50.000 ± 1.633 (paper 49.570 ± 5.927)"]
    assert cells_of(metric_row(rules, "LOSs / (hr agent)", "proposed"))[2:] == [
        "0.175 ± 0.020 (paper 0.182 ± 0.053)", "20.000 ± 0.500 [n=2] (paper 20.000 ± 0.908)"]
    # Passengers and waits count alike under both rules: the same cells, with the paper's.
    assert cells_of(metric_row(rules, "Passengers / (hr agent)", "greedy"))[2:] == [
        "9.5 ± 0.4 (paper 9.6 ± 0.4)", "10.3 ± 0.2 (paper 10.3 ± 0.5)"]
    assert cells_of(metric_row(rules, "Avg wait time (s)", "greedy"))[2:] == [
        "190 ± 8 (paper 188 ± 43)", "105 ± 4 (paper 106 ± 22)"]
    assert cells_of(metric_row(rules, "Max wait time (s)", "proposed"))[2:] == [
        "650 ± 41 (paper 643 ± 300)", "410 ± 10 [n=2] (paper 404 ± 74)"]
    # The distance trip ratio: 1.1, 1.2, 1.3 and 1.15, 1.2, 1.25; 1.35, 1.4, 1.45 and 1.45, 1.55.
    assert cells_of(metric_row(rules, "Trip ratio", "greedy"))[2:] == [
        "1.200 ± 0.082 (paper 1.369 ± 0.543)", "1.200 ± 0.041 (paper 1.205 ± 0.271)"]
    assert cells_of(metric_row(rules, "Trip ratio", "proposed"))[2:] == [
        "1.400 ± 0.041 (paper 1.391 ± 0.542)", "1.500 ± 0.050 [n=2] (paper 1.495 ± 1.273)"]
    # Every cell of this table has the paper's value (the paper ran all four settings).
    assert len(table_cells(rules)) == 6 * 2 * 2
    assert all("(paper " in cell for cell in table_cells(rules))
    assert rules.splitlines()[1].startswith(
        "Counted as the authors' public code counts, so comparable with the paper: \"(paper m ± "
        "s)\" is the published value for the same setting in the paper's table \"Simulation "
        "results for the New York City map\" (fig:results_nyc)")
    assert "population standard deviation, ddof = 0" in text
    assert text.index(f"## {PAPER_RULES}") < text.index(f"## {OUR_RULES}")


def test_the_header_names_the_rule_of_each_row(sweep_dir):
    text = make(sweep_dir)
    head = text.split("\n## ", 1)[0]
    assert [line for line in head.splitlines() if line.startswith("- ")] == [
        "- **NMACs / (hr agent)**, paper's rule: NMAC events counted at step ends over ordered "
        "pairs with the authors' 60 s pair cooldown, halved, divided by the number of agents "
        "(per agent per run, not per hour)",
        "- **LOSs / (hr agent)**, paper's rule: LOS events counted the same way: at step ends "
        "over ordered pairs with the 60 s pair cooldown, halved, divided by the number of "
        "agents (not by hours)",
        "- **Passengers / (hr agent)**, both rules: passengers delivered per agent per simulated "
        "hour",
        "- **Avg wait time (s)**, both rules: mean wait from a passenger's arrival at its "
        "vertiport to its pickup (one still waiting at the end counts with its wait so far)",
        "- **Max wait time (s)**, both rules: the longest of those waits",
        "- **Trip ratio**, paper's rule: cruise speed × time with the passenger on board "
        "(holding included, as the authors count it) over (straight distance between the "
        "vertiports − 2 × landing radius)",
        "- **NMACs / (hr agent)**, our rule: NMAC encounters in continuous time (closest "
        "approach inside each step; a pair counts once until it separates again), per agent "
        "per simulated hour",
        "- **LOSs / (hr agent)**, our rule: LOS encounters in continuous time, counted the same "
        "way, per agent per simulated hour",
        "- **Trip ratio**, our rule: time on board over the shortest possible flight time in "
        "this model",
    ]
    assert ("so the runs are tabulated twice: under the paper's rules beside its published "
            "values, then under our rules on their own. How each row counts:") in head


def test_old_results_without_paper_rule_columns_give_our_table_and_a_note(sweep_dir):
    for column in NEW_COLUMNS:
        _drop_column(sweep_dir / "results.csv", column)
    text = make(sweep_dir)
    assert f"## {PAPER_RULES}" not in text
    ours = section(text, OUR_RULES)
    assert cells_of(metric_row(ours, "LOSs / (hr agent)", "proposed"))[2:] == [
        "0.180 ± 0.024", "20.000 ± 1.000 [n=2]"]
    assert len(table_cells(ours)) == 6 * 2 * 2
    assert "(paper" not in text
    notes = [line for line in ours.splitlines() if line.startswith("- ")]
    assert notes == [
        '- No table "Under the paper\'s rules": results.csv has none of '
        "`air.nmac_per_agent_paper`, `air.los_per_agent_paper`, `air.trip_ratio_paper` (runs "
        "from before they were counted), so no cell has the paper's value beside it."]
    # The header names only the rows shown: our rules and the shared ones.
    head = text.split("\n## ", 1)[0]
    assert [line.split(":", 1)[0] for line in head.splitlines() if line.startswith("- ")] == [
        "- **NMACs / (hr agent)**, our rule", "- **LOSs / (hr agent)**, our rule",
        "- **Passengers / (hr agent)**, both rules", "- **Avg wait time (s)**, both rules",
        "- **Max wait time (s)**, both rules", "- **Trip ratio**, our rule"]
    assert written_names(sweep_dir / "plots") == sorted(
        f"{metric}.png" for metric in paper.PAPER_METRICS)


def test_a_missing_paper_rule_row_is_left_out_and_noted(sweep_dir):
    # A run without the cooldown counts still has the distance trip ratio.
    for column in NEW_COLUMNS:
        if column != "air.trip_ratio_paper":
            _drop_column(sweep_dir / "results.csv", column)
    text = make(sweep_dir)
    rules = section(text, PAPER_RULES)
    blocks = [line.split("|")[1].strip() for line in rules.splitlines()
              if line.startswith("| **") and line.split("|")[2].strip()]
    assert blocks == ["**Passengers / (hr agent)**", "**Avg wait time (s)**",
                      "**Max wait time (s)**", "**Trip ratio**"]
    assert cells_of(metric_row(rules, "Trip ratio", "greedy"))[2:] == [
        "1.200 ± 0.082 (paper 1.369 ± 0.543)", "1.200 ± 0.041 (paper 1.205 ± 0.271)"]
    notes = [line for line in section(text, OUR_RULES).splitlines() if line.startswith("- ")]
    assert notes == ["- `air.nmac_per_agent_paper` is not in results.csv (no run reported it)",
                     "- `air.los_per_agent_paper` is not in results.csv (no run reported it)"]


def test_layout_follows_the_paper(sweep_dir):
    text = make(sweep_dir)
    assert text.splitlines()[0] == "# Fixture: New York City"
    # Both tables in the paper's layout, its row labels in its order.
    for heading in (PAPER_RULES, OUR_RULES):
        lines = section(text, heading).splitlines()
        header = lines.index("| **Trajectory** |  | mcts | greedy |")
        assert lines[header + 1:header + 5] == [
            "|:--|:--|--:|--:|",
            "| **Agents** |  | 40 | 100 |",
            "| **Vertiports** |  | 12 | 16 |",
            "| *Metric* | *Assignment* |  |  |",
        ]
        blocks = [line.split("|")[1].strip() for line in lines if line.startswith("| **")
                  and "Trajectory" not in line and "Agents" not in line
                  and "Vertiports" not in line]
        assert blocks == [f"**{label}**" for label in paper.PAPER_METRICS.values()]
    assert [rule.label for rule in paper.PAPER_RULE_METRICS.values()] == list(
        paper.PAPER_METRICS.values())
    assert "12 runs in `results.csv`: 11 ok, 1 failed." in text


def test_failed_runs_and_short_cells_are_listed(sweep_dir):
    text = make(sweep_dir)
    unfinished = text.split("## Runs that did not finish", 1)[1]
    assert (f"| `{FAILED_RUN}` | failed | RuntimeError: libsumo stopped at step 812 |"
            in unfinished)
    short = text.split("## Cells with fewer seeds", 1)[1].split("##", 1)[0]
    assert short.strip().splitlines() == [
        "- assignment proposed; trajectory greedy, agents 100, vertiports 16: 2 of 3 seeds ok "
        "(seeds 1, 2)"]


def test_an_empty_metric_value_is_left_out_and_noted(sweep_dir):
    path = sweep_dir / "results.csv"
    rows = list(csv.reader(path.open(newline="")))
    column = rows[0].index("air.wait_mean_s")
    rows[1][column] = ""  # greedy / mcts 40 / seed 1: 180 s
    with path.open("w", newline="") as out:
        csv.writer(out, lineterminator="\n").writerows(rows)
    text = make(sweep_dir)
    # 190 and 200 -> 195 ± 5 from two seeds, in both tables (the wait counts alike).
    assert cells_of(metric_row(section(text, PAPER_RULES), "Avg wait time (s)", "greedy"))[2] == (
        "195 ± 5 [n=2] (paper 188 ± 43)")
    assert cells_of(metric_row(section(text, OUR_RULES), "Avg wait time (s)", "greedy"))[2] == (
        "195 ± 5 [n=2]")
    # Listed once although both tables show it.
    short = section(text, "Cells with fewer seeds")
    assert short.strip().splitlines() == [
        "- assignment greedy; trajectory mcts, agents 40, vertiports 12: Avg wait time (s) "
        "from 2 of its 3 seeds (the others left the value empty)",
        "- assignment proposed; trajectory greedy, agents 100, vertiports 16: 2 of 3 seeds ok "
        "(seeds 1, 2)"]


def test_empty_values_of_metrics_that_differ_by_rule_name_the_rule(sweep_dir):
    path = sweep_dir / "results.csv"
    rows = list(csv.reader(path.open(newline="")))
    for name in ("air.trip_ratio_paper", "air.trip_ratio_mean"):
        rows[1][rows[0].index(name)] = ""  # greedy / mcts 40 / seed 1
    with path.open("w", newline="") as out:
        csv.writer(out, lineterminator="\n").writerows(rows)
    text = make(sweep_dir)
    # The distance ratio of seeds 2 and 3: 1.2, 1.3; the time ratio: 1.4, 1.5.
    assert cells_of(metric_row(section(text, PAPER_RULES), "Trip ratio", "greedy"))[2] == (
        "1.250 ± 0.050 [n=2] (paper 1.369 ± 0.543)")
    assert cells_of(metric_row(section(text, OUR_RULES), "Trip ratio", "greedy"))[2] == (
        "1.450 ± 0.050 [n=2]")
    assert ("- assignment greedy; trajectory mcts, agents 40, vertiports 12: Trip ratio, "
            "paper's rule from 2; Trip ratio, our rule from 2 of its 3 seeds (the others left "
            "the value empty)") in text


def test_pending_runs_are_counted_not_listed(sweep_dir):
    path = sweep_dir / "results.csv"
    rows = list(csv.reader(path.open(newline="")))
    rows[1][1] = "pending"  # greedy / mcts 40 / seed 1, as a sweep still going writes it
    with path.open("w", newline="") as out:
        csv.writer(out, lineterminator="\n").writerows(rows)
    text = make(sweep_dir)
    assert "12 runs in `results.csv`: 10 ok, 1 failed, 1 pending." in text
    assert "1 run is pending (not run yet) and left out." in text
    assert rows[1][0] not in text.split("## Runs that did not finish", 1)[1]
    # seeds 2 and 3: 0.01 and 0.02 -> 0.015 ± 0.005; by the paper's rule 8 and 12 LOS events
    # over 40 agents -> 0.250 ± 0.050
    assert cells_of(metric_row(section(text, OUR_RULES), "NMACs / (hr agent)", "greedy"))[2] == (
        "0.015 ± 0.005 [n=2]")
    assert cells_of(metric_row(section(text, PAPER_RULES), "LOSs / (hr agent)", "greedy"))[2] == (
        "0.250 ± 0.050 [n=2] (paper 0.370 ± 0.175)")


def test_plots_are_written_and_linked(sweep_dir):
    text = make(sweep_dir)
    links = re.findall(r"!\[([^]]*)\]\(([^)]+)\)", text)
    # The paper-rule metrics first, then ours that count differently; the shared ones once.
    assert links == [
        ("NMACs / (hr agent), paper's rule", "plots/air.nmac_per_agent_paper.png"),
        ("LOSs / (hr agent), paper's rule", "plots/air.los_per_agent_paper.png"),
        ("Passengers / (hr agent)", "plots/air.passengers_per_agent_hour.png"),
        ("Avg wait time (s)", "plots/air.wait_mean_s.png"),
        ("Max wait time (s)", "plots/air.wait_max_s.png"),
        ("Trip ratio, paper's rule", "plots/air.trip_ratio_paper.png"),
        ("NMACs / (hr agent), our rule", "plots/air.nmac_per_agent_hour.png"),
        ("LOSs / (hr agent), our rule", "plots/air.los_per_agent_hour.png"),
        ("Trip ratio, our rule", "plots/air.trip_ratio_mean.png"),
    ]
    for _, link in links:
        png = sweep_dir / link
        assert png.parent == sweep_dir / "plots"
        data = png.read_bytes()
        assert data.startswith(PNG_SIGNATURE) and len(data) > 10_000
    assert written_names(sweep_dir / "plots") == sorted(
        f"{metric}.png" for metric in {*paper.PAPER_RULE_METRICS, *paper.PAPER_METRICS})
    leftovers = [p.name for p in sweep_dir.rglob(".*.tmp")]
    assert leftovers == []


def _fixture_groups(sweep_dir: Path):
    settings = report.load_report_settings(sweep_dir / "sweep.toml")
    results = report.read_results(sweep_dir / "results.csv")
    tables, _ = report.report_tables(settings, results.metric_columns)
    return settings, tables, report.group_runs(results, report.table_metrics(tables))


def test_paper_points_are_on_the_paper_rule_plots_only(sweep_dir):
    settings, tables, groups = _fixture_groups(sweep_dir)
    papers = report.plot_papers(tables)
    assert papers == {**{m: "nyc" for m in paper.PAPER_RULE_METRICS},
                      paper.NMAC: None, paper.LOS: None, paper.TRIP_RATIO: None}
    # The greedy panel of the paper-rule NMAC plot: ours 13.0 ± 0.816 and 0.5 ± 0.05 beside
    # the paper's NMAC row (12.73 ± 1.971, 0.506 ± 0.089).
    lines = report.plot_lines(groups, settings, paper.NMAC_PAPER, "greedy",
                              papers[paper.NMAC_PAPER])
    assert [line.label for line in lines] == ["greedy", "proposed"]
    assert [(s.mean, s.n) for line in lines for s in line.ours] == [
        pytest.approx((13.0, 3)), pytest.approx((0.5, 2))]
    assert [line.published for line in lines] == [[(12.73, 1.971)], [(0.506, 0.089)]]
    # Our NMAC plot has no paper points any more.
    ours = report.plot_lines(groups, settings, paper.NMAC, "greedy", papers[paper.NMAC])
    assert [(line.label, line.published) for line in ours] == [
        ("greedy", [None]), ("proposed", [None])]
    assert [s.mean for line in ours for s in line.ours] == pytest.approx([12.0, 0.5])


def test_explicit_metrics_with_the_paper_keep_one_table(sweep_dir):
    toml = sweep_dir / "sweep.toml"
    toml.write_text(toml.read_text().replace(
        'paper = "nyc"\n',
        'paper = "nyc"\nmetrics = ["air.nmac_per_agent_hour", "air.nmac_per_agent_paper"]\n'))
    text = make(sweep_dir)
    assert f"## {PAPER_RULES}" not in text and f"## {OUR_RULES}" not in text
    # As before: the paper's values beside every metric the paper has, a paper-rule one by
    # the row it reproduces. Both are labelled with the paper's row label.
    rows = [line for line in text.splitlines() if line.startswith("| **NMACs / (hr agent)** |")]
    assert [cells_of(row)[2:] for row in rows] == [
        ["0.010 ± 0.008 (paper 0.005 ± 0.010)", "12.000 ± 1.633 (paper 12.730 ± 1.971)"],
        ["0.025 ± 0.020 (paper 0.005 ± 0.010)", "13.000 ± 0.816 (paper 12.730 ± 1.971)"]]
    assert ("\"(paper m ± s)\" is the published value for the same setting in the paper's "
            "table \"Simulation results for the New York City map\" (fig:results_nyc)") in text
    assert written_names(sweep_dir / "plots") == [
        "air.nmac_per_agent_hour.png", "air.nmac_per_agent_paper.png"]
    settings, tables, _ = _fixture_groups(sweep_dir)
    assert report.plot_papers(tables) == {paper.NMAC: "nyc", paper.NMAC_PAPER: "nyc"}


def test_paper_rule_rates_have_the_papers_decimals():
    assert [report.metric_decimals(m) for m in paper.PAPER_RULE_METRICS] == [3, 3, 1, 0, 0, 3]
    assert report.metric_title(paper.LOS_PAPER) == "LOSs / (hr agent), paper's rule"
    assert report.metric_title(paper.LOS) == "LOSs / (hr agent), our rule"
    assert report.metric_title(paper.WAIT_MAX) == "Max wait time (s)"


def test_output_option_writes_elsewhere_with_working_links(sweep_dir, tmp_path):
    out_dir = tmp_path / "elsewhere"
    out_dir.mkdir()
    output = out_dir / "nyc.md"
    assert report.main([str(sweep_dir), "--output", str(output)]) == 0
    text = output.read_text(encoding="utf-8")
    assert not (sweep_dir / "report.md").exists()
    links = re.findall(r"!\[[^]]*\]\(([^)]+)\)", text)
    assert links and all((out_dir / link).resolve().is_file() for link in links)


def test_metrics_and_paper_are_optional(sweep_dir):
    toml = sweep_dir / "sweep.toml"
    text = toml.read_text().replace('paper = "nyc"\n', 'metrics = ["air.los_events"]\n')
    toml.write_text(text)
    report_text = make(sweep_dir)
    # Counts get 3 decimals; LOS events of greedy / mcts 40: 24, 32, 40 -> 32 ± 6.532.
    assert cells_of(metric_row(report_text, "air.los_events", "greedy"))[2] == "32.000 ± 6.532"
    assert "(paper" not in report_text
    assert written_names(sweep_dir / "plots") == ["air.los_events.png"]


# ---------------------------------------------------------------------------------------------
# The command line and bad input


def test_cli_prints_the_report_path(sweep_dir):
    done = run_cli(sweep_dir)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().startswith(f"report: {sweep_dir / 'report.md'}")
    assert (sweep_dir / "report.md").is_file()


def _drop_column(path: Path, name: str) -> None:
    rows = list(csv.reader(path.open(newline="")))
    keep = [i for i, column in enumerate(rows[0]) if column != name]
    with path.open("w", newline="") as out:
        csv.writer(out, lineterminator="\n").writerows([[r[i] for i in keep] for r in rows])


def _edit_toml(old: str, new: str):
    def edit(directory: Path) -> None:
        path = directory / "sweep.toml"
        text = path.read_text()
        assert old in text
        path.write_text(text.replace(old, new))
    return edit


BAD_INPUTS = {
    "missing directory": (lambda d: shutil.rmtree(d), "sweep", "no such directory"),
    "missing results.csv": (lambda d: (d / "results.csv").unlink(), "results.csv", "missing"),
    "missing sweep.toml": (lambda d: (d / "sweep.toml").unlink(), "sweep.toml", "missing"),
    "no status column": (lambda d: _drop_column(d / "results.csv", "status"), "results.csv",
                         "missing column(s) status"),
    "unknown report key": (_edit_toml("rows =", "colour = \"red\"\nrows ="), "sweep.toml",
                           "unknown [report] key 'colour'"),
    "row key not swept": (_edit_toml('rows = ["control.assignment"]', 'rows = ["air.speed"]'),
                          "sweep.toml", "report.rows = 'air.speed': is not a swept key"),
    "unknown paper table": (_edit_toml('paper = "nyc"', 'paper = "tokyo"'), "sweep.toml",
                            "unknown paper table"),
    "cell not unique": (_edit_toml('rows = ["control.assignment"]', 'rows = ["mode"]'),
                        "sweep.toml", "runs of one table cell differ in control.assignment"),
    "not a number": (lambda d: (d / "results.csv").write_text(
        (d / "results.csv").read_text().replace(",0.3,", ",zero,", 1)), "results.csv",
        "air.los_per_agent_hour = 'zero' is not a number"),
    "no [report]": (_edit_toml("[report]", "[reports]"), "sweep.toml", "no [report] section"),
}


@pytest.mark.parametrize("case", BAD_INPUTS, ids=list(BAD_INPUTS))
def test_bad_input_is_one_line_and_exit_2(sweep_dir, capsys, case):
    spoil, file_name, message = BAD_INPUTS[case]
    spoil(sweep_dir)
    assert report.main([str(sweep_dir)]) == 2
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("error: ") and file_name in lines[0] and message in lines[0]
    assert captured.out == ""
    assert not (sweep_dir / "report.md").exists()
    assert not (sweep_dir / "plots").exists()


def test_cli_bad_input_has_no_traceback(sweep_dir):
    (sweep_dir / "results.csv").unlink()
    done = run_cli(sweep_dir)
    assert done.returncode == 2
    assert done.stderr.strip() == f"error: {sweep_dir / 'results.csv'}: missing (DIR must be a " \
                                  f"sweep results directory)"
    assert "Traceback" not in done.stderr


# ---------------------------------------------------------------------------------------------
# The paper's values


def test_paper_lookup_by_row_and_column_values():
    cell = {"control.assignment": "proposed", "control.trajectory": "mcts", "air.agents": 40,
            "map.vertiports": 12}
    assert paper.paper_value("nyc", "air.los_per_agent_hour", cell) == (0.182, 0.053)
    assert paper.paper_value("bayarea", "air.wait_mean_s",
                             {**cell, "air.agents": 80, "map.vertiports": 16}) == (379, 306)
    # Settings the paper did not run, another region, several flight levels: no cell.
    assert paper.paper_value("nyc", "air.los_per_agent_hour", {**cell, "air.agents": 80}) is None
    assert paper.paper_value("nyc", "air.los_per_agent_hour", {**cell, "region": "bayarea"}) \
        is None
    assert paper.paper_value("nyc", "air.los_per_agent_hour",
                             {**cell, "air.flight_levels": 2}) is None
    assert paper.paper_value("nyc", "air.wait_p95_s", cell) is None
    # A paper-rule metric looks up the row it reproduces.
    assert paper.paper_value("nyc", "air.los_per_agent_paper", cell) == (0.182, 0.053)
    assert paper.paper_value("nyc", "air.trip_ratio_paper", cell) == (1.391, 0.542)
    assert paper.paper_value("nyc", "air.los_events_cooldown", cell) is None
    levels = {"control.flight_level": "density", "air.flight_levels": 3, "air.agents": 100}
    assert paper.paper_value("flight-levels", "air.nmac_per_agent_hour", levels) == (0.132, 0.024)
    assert paper.paper_value("flight-levels", "air.nmac_per_agent_hour",
                             {**levels, "air.agents": 40}) is None
    with pytest.raises(KeyError):
        paper.paper_value("tokyo", "air.los_per_agent_hour", cell)


MULTICOLUMN = re.compile(r"\\multicolumn\{(\d+)\}\{[^}]*\}\{([^}]*)\}")
MULTIROW = re.compile(r"\\multirow\{\d+\}\{\*\}\{([^}]*)\}")
RULES = re.compile(r"\\(?:cmidrule|midrule|toprule|bottomrule)(?:\{[^}]*\})?")


def tex_rows(tex: str, label: str) -> list[list[str]]:
    """The cells of each row of the tabular in the table labelled ``label``, a multicolumn
    spread over the columns it spans (its text in the first), ``$\\pm$`` written ``±``."""
    end = tex.index(f"\\label{{{label}}}")
    start = tex.rindex("\\begin{tabular}", 0, end)
    body = tex[tex.index("\n", start):tex.index("\\end{tabular}", start)]
    rows = []
    for line in body.split("\\\\"):
        line = RULES.sub("", line).strip()
        if not line:
            continue
        cells = []
        for cell in line.split("&"):
            cell = cell.strip()
            spread = MULTICOLUMN.fullmatch(cell)
            if spread:
                cells += [spread.group(2).strip()] + [""] * (int(spread.group(1)) - 1)
            else:
                cells.append(MULTIROW.sub(r"\1", cell).replace("$\\pm$", "±").strip())
        rows.append(cells)
    return rows


def tex_metric(label: str) -> str:
    """Our metric for a row label of the paper (the Bay Area table omits "(s)")."""
    by_label = {name.removesuffix(" (s)"): metric for metric, name in paper.PAPER_METRICS.items()}
    return by_label[label.removesuffix(" (s)")]


def tex_stat(cell: str) -> tuple[float, float]:
    mean, std = cell.split("±")
    return float(mean), float(std)


def parse_results_table(tex: str, label: str) -> dict:
    rows = tex_rows(tex, label)
    trajectory = next(r for r in rows if r[0].startswith("Trajectory"))
    agents = next(r for r in rows if r[0] == "Num agents")
    vertiports = next(r for r in rows if r[0] == "Num vertiports")
    cells, metric = {}, None
    for row in rows:
        if not any("±" in cell for cell in row):
            continue
        metric = tex_metric(row[0]) if row[0] else metric
        for j, cell in enumerate(row):
            if "±" in cell:
                kind = next(trajectory[i] for i in range(j, -1, -1) if trajectory[i])
                key = (row[1].lower(), kind.lower(), int(agents[j]), int(vertiports[j]))
                cells[(metric, key)] = tex_stat(cell)
    return cells


def parse_flight_level_table(tex: str) -> dict:
    selection = {"Random": "random", "Proposed": "density"}
    cells, metric, levels = {}, None, None
    for row in tex_rows(tex, "fig:flight_levels"):
        if len(row) < 4 or "±" not in row[3]:
            continue
        metric = tex_metric(row[0]) if row[0] else metric
        levels = int(row[1]) if row[1] else levels
        cells[(metric, (selection[row[2]], levels))] = tex_stat(row[3])
    return cells


@pytest.fixture(scope="module")
def paper_tex() -> str:
    if not PAPER_TEX.is_file():
        pytest.skip(f"{PAPER_TEX} is absent (a fresh clone has no shared reference)")
    return PAPER_TEX.read_text(encoding="utf-8")


@pytest.mark.parametrize(("name", "label", "size"), [
    ("bayarea", "fig:results_sf", 6 * 3 * 6),
    ("nyc", "fig:results_nyc", 6 * 3 * 5),
])
def test_results_tables_match_the_tex(paper_tex, name, label, size):
    published = parse_results_table(paper_tex, label)
    assert len(published) == size
    assert paper.TABLES[name].label == label
    assert dict(paper.TABLES[name].cells) == published


def test_flight_level_table_matches_the_tex(paper_tex):
    published = parse_flight_level_table(paper_tex)
    assert len(published) == 12
    assert dict(paper.TABLES["flight-levels"].cells) == published


def test_spot_checks_against_the_tex(paper_tex):
    # A few cells by hand, so that a parser bug cannot hide a transcription error.
    nyc = paper.TABLES["nyc"].cells
    assert nyc[(paper.LOS, ("first-dispatch", "greedy", 100, 16))] == (23.59, 1.03)
    assert nyc[(paper.WAIT_MAX, ("proposed", "greedy", 200, 16))] == (936, 84)
    bay = paper.TABLES["bayarea"].cells
    assert bay[(paper.NMAC, ("proposed", "greedy", 300, 20))] == (1.628, 0.28)
    assert bay[(paper.WAIT_MEAN, ("proposed", "mcts", 10, 5))] == (4848, 292)
    assert "23.59 $\\pm$ 1.03 " in paper_tex and "4848 $\\pm$ 292 " in paper_tex
