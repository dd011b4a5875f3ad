"""The scale table of docs/results.md, from a finished sweep of experiments/scale.toml.

    python experiments/scale_tables.py results/scale [--output results/scale/summary.md]

One row per map, fleet and controller: the mean over the seeds of the encounter rates under our
rules (continuous time, per agent-hour) with the paper's (cooldown events per agent) in
brackets, passengers per agent-hour, the mean and longest wait, the mean hold per delivered
passenger, the trip ratio, and how many passengers were delivered when a run stopped at its
time cap. ``python -m atnp_sumo.report results/scale`` writes the full tables with standard
deviations (``report.md``); this is the condensed one the results page quotes.
"""

from __future__ import annotations

import argparse
import csv
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

PROJECT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(PROJECT))

from atnp_sumo.files import atomic_write_text  # noqa: E402

CONTROLLERS = {  # (assignment, flight level, trajectory) -> the row's label
    ("proposed", "density", "mcts"): "full",
    ("greedy", "single", "mcts"): "greedy / MCTS",
    ("greedy", "single", "greedy"): "all greedy",
}
REGIONS = {"nyc": "NYC", "bayarea": "Bay Area"}


def number(value: float) -> str:
    """Three significant figures, thousands separated: rates span six orders of magnitude."""
    if value == 0:
        return "0"
    if abs(value) >= 100:
        return f"{value:,.0f}"
    digits = max(0, 2 - int(np.floor(np.log10(abs(value)))))
    return f"{value:.{digits}f}"


def read_groups(directory: Path) -> dict[tuple, list[dict]]:
    with open(directory / "results.csv", newline="", encoding="utf-8") as f:
        rows = [r for r in csv.DictReader(f) if r["status"] == "ok"]
    if not rows:
        sys.exit(f"error: {directory / 'results.csv'}: no finished runs")
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for r in rows:
        controller = (r["control.assignment"], r["control.flight_level"],
                      r["control.trajectory"])
        groups[(r["region"], int(float(r["air.agents"])), int(float(r["map.vertiports"])),
                controller, float(r["demand.time_cap_s"]))].append(r)
    return groups


def mean(runs: list[dict], key: str) -> float:
    return float(np.mean([float(r[key]) for r in runs]))


def row_label(key: tuple, runs: list[dict]) -> str:
    _, _, _, controller, cap = key
    label = CONTROLLERS.get(controller, " / ".join(controller))
    notes = [f"{len(runs)} seed{'s' if len(runs) != 1 else ''}"]
    capped = [r for r in runs if r["air.end_reason"] != "all delivered"]
    if capped:
        delivered = ", ".join(f"{int(float(r['air.passengers_delivered'])):,}" for r in capped)
        total = int(float(capped[0]["air.passengers_total"]))
        notes.append(f"stopped at the {cap / 3600:g} h cap: {delivered} of {total:,} delivered")
    return f"{label} ({'; '.join(notes)})"


def table(groups: dict[tuple, list[dict]]) -> str:
    lines = ["| map, agents / vertiports | controller | LOS / agent-h (paper's) "
             "| NMAC / agent-h (paper's) | passengers / agent-h | mean / max wait "
             "| mean hold | trip ratio |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    order = {c: i for i, c in enumerate(CONTROLLERS)}
    keys = sorted(groups, key=lambda k: (list(REGIONS).index(k[0]) if k[0] in REGIONS else 9,
                                         k[1], order.get(k[3], 9), k[4]))
    previous = None
    for key in keys:
        runs = groups[key]
        region, agents, ports = key[:3]
        where = f"{REGIONS.get(region, region)} {agents:,} / {ports}"
        hold = (f"{number(mean(runs, 'air.hold_mean_s'))} s"
                if all(r.get("air.hold_mean_s", "") != "" for r in runs) else "")
        cells = [where if where != previous else "", row_label(key, runs),
                 f"{number(mean(runs, 'air.los_per_agent_hour'))} "
                 f"({number(mean(runs, 'air.los_per_agent_paper'))})",
                 f"{number(mean(runs, 'air.nmac_per_agent_hour'))} "
                 f"({number(mean(runs, 'air.nmac_per_agent_paper'))})",
                 number(mean(runs, "air.passengers_per_agent_hour")),
                 f"{mean(runs, 'air.wait_mean_s'):,.0f} / {mean(runs, 'air.wait_max_s'):,.0f} s",
                 hold, f"{mean(runs, 'air.trip_ratio_mean'):.2f}"]
        lines.append("| " + " | ".join(cells) + " |")
        previous = where
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("directory", type=Path, help="the scale sweep's results folder")
    parser.add_argument("--output", type=Path,
                        help="where to write the table (default DIRECTORY/summary.md)")
    args = parser.parse_args(argv)
    if not (args.directory / "results.csv").is_file():
        sys.exit(f"error: {args.directory / 'results.csv'}: missing (run the sweep first)")
    text = table(read_groups(args.directory))
    print(text, end="")
    atomic_write_text(args.output or args.directory / "summary.md", text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
