"""The fidelity tables of docs/results.md, computed from the sweeps' results.csv files.

    python experiments/fidelity_tables.py [--sweeps results/paper-nyc results/paper-bayarea]
        [--ablation results/ablation-fidelity] [--output FILE]

Prints markdown (and writes the same text, atomically, to ``--output`` when given; the release
writes one file per folder: ``--sweeps DIR --ablation --output DIR/conflicts.md``):

* **Sampled against continuous time**: per cell of each paper sweep, the NMAC and LOS
  encounters seen at the step ends only (this project's rule before) and in continuous time
  (closest approach inside each step), mean over seeds, and their ratio.
* **Ablation**: per variant of ``experiments/ablation-fidelity.toml`` and fleet, mean ± std over
  seeds of the metrics that the changes move, under our rules and the paper's.
"""

from __future__ import annotations

import argparse
import csv
import statistics
import sys
from collections import defaultdict
from pathlib import Path

PROJECT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(PROJECT))

from atnp_sumo.files import atomic_write_text  # noqa: E402


def read_ok(path: Path) -> list[dict]:
    with open(path / "results.csv", newline="", encoding="utf-8") as handle:
        return [row for row in csv.DictReader(handle) if row["status"] == "ok"]


def mean(rows: list[dict], key: str) -> float | None:
    values = [float(r[key]) for r in rows if r.get(key) not in (None, "")]
    return statistics.fmean(values) if values else None


def mean_std(rows: list[dict], key: str, decimals: int) -> str:
    values = [float(r[key]) for r in rows if r.get(key) not in (None, "")]
    if not values:
        return "—"
    return f"{statistics.fmean(values):.{decimals}f} ± {statistics.pstdev(values):.{decimals}f}"


def sampled_table(sweep: Path) -> list[str]:
    cells = defaultdict(list)
    for row in read_ok(sweep):
        key = (row["control.trajectory"], row["control.assignment"], int(row["air.agents"]),
               int(row["map.vertiports"]))
        cells[key].append(row)
    lines = [f"**{sweep.name}** (mean encounters per run over {max(map(len, cells.values()))} "
             "seeds)", "",
             "| trajectory | assignment | agents / vertiports | NMAC sampled | NMAC continuous "
             "| × | LOS sampled | LOS continuous | × |",
             "|:--|:--|--:|--:|--:|--:|--:|--:|--:|"]
    for (trajectory, assignment, agents, vertiports), rows in sorted(
            cells.items(), key=lambda item: (item[0][0] != "mcts", item[0][2], item[0][1])):
        parts = []
        for kind in ("nmac", "los"):
            before, after = mean(rows, f"air.{kind}_events_sampled"), mean(rows,
                                                                            f"air.{kind}_events")
            ratio = f"{after / before:.1f}" if before else "—"
            parts += [f"{before:.1f}", f"{after:.1f}", ratio]
        lines.append(f"| {trajectory} | {assignment} | {agents} / {vertiports} | "
                     + " | ".join(parts) + " |")
    return lines + [""]


VARIANT_KEYS = ("control.assignment", "control.idle", "control.candidates",
                "control.cheapest_after_demand", "control.mcts_distance_reward",
                "control.level_hold_threshold", "control.mcts_conflict_check")
ABLATION_METRICS = (("air.nmac_per_agent_hour", 3), ("air.los_per_agent_hour", 3),
                    ("air.nmac_per_agent_paper", 3), ("air.los_per_agent_paper", 3),
                    ("air.passengers_per_agent_hour", 1), ("air.wait_mean_s", 0),
                    ("air.wait_max_s", 0), ("air.trip_ratio_mean", 3),
                    ("air.trip_ratio_paper", 3))


def describe(row: dict) -> str:
    if row["control.assignment"] != "proposed":
        words = [f"{row['control.assignment']} assignment"]
    else:
        words = [f"idle {row['control.idle']}", f"candidates {row['control.candidates']}"]
        if str(row.get("control.cheapest_after_demand")).lower() == "true":
            words.append("cheapest after demand")
    if row.get("control.mcts_distance_reward") == "inverse":
        words.append("inverse reward")
    if row.get("control.level_hold_threshold") in ("inf", "Infinity"):
        words.append("no holding")
    if row.get("control.mcts_conflict_check") == "continuous":
        words.append("MCTS checks continuous")
    return ", ".join(words)


def ablation_table(sweep: Path) -> list[str]:
    cells = defaultdict(list)
    order = []
    for row in read_ok(sweep):
        variant = tuple(row.get(k, "") for k in VARIANT_KEYS)
        key = (int(row["air.agents"]), variant)
        if key not in cells:
            order.append(key)
        cells[key].append(row)
    head = ["agents", "variant", "n", *[m.removeprefix("air.") for m, _ in ABLATION_METRICS]]
    lines = ["| " + " | ".join(head) + " |", "|" + ":--|" * 3 + "--:|" * len(ABLATION_METRICS)]
    for key in sorted(order, key=lambda k: (k[0], order.index(k))):
        rows = cells[key]
        lines.append(f"| {key[0]} | {describe(rows[0])} | {len(rows)} | "
                     + " | ".join(mean_std(rows, m, d) for m, d in ABLATION_METRICS) + " |")
    return lines + [""]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sweeps", nargs="*", type=Path,
                        default=[PROJECT / "results" / "paper-nyc",
                                 PROJECT / "results" / "paper-bayarea"])
    parser.add_argument("--ablation", nargs="*", type=Path,
                        default=[PROJECT / "results" / "ablation-fidelity",
                                 PROJECT / "results" / "ablation-extra"])
    parser.add_argument("--output", type=Path, help="write the markdown here too")
    options = parser.parse_args(argv)
    out = []
    for sweep in options.sweeps:
        if (sweep / "results.csv").is_file():
            out += sampled_table(sweep)
    for ablation in options.ablation:
        if (ablation / "results.csv").is_file():
            out += ablation_table(ablation)
    text = "\n".join(out)
    print(text)
    if options.output:
        atomic_write_text(options.output, text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
