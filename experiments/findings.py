"""The paper's findings, checked one by one against our sweeps: docs/results.md's findings table.

    python experiments/findings.py            # rewrites the table in docs/results.md
    python experiments/findings.py --print    # prints it instead

Every claim of the paper's Results and Conclusion sections is tested in every cell of our sweeps
where the paper makes it (the same fleet size, map and trajectory planner), under the paper's
counting rules and under ours where the two differ. A claim "holds" when it holds in every such
cell, "fails" when in none, and "partly" otherwise, with the cells where it does not. A
difference of means smaller than twice its standard error (over the seeds) is marked "within
noise": the claim's direction is not established there either way.

The table goes between ``<!-- findings -->`` and ``<!-- end findings -->`` in docs/results.md,
with the commits that made the rows it reads (``results.csv``'s ``commit`` column).
"""

from __future__ import annotations

import argparse
import math
import re
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

PROJECT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(PROJECT))

from atnp_sumo.experiments import report  # noqa: E402

DOC = PROJECT / "docs" / "results.md"
MARKER = re.compile(r"(<!-- findings -->\n)(.*?)(<!-- end findings -->)", re.S)

#: the paper's fleet sizes per map and trajectory planner (its tables' columns)
PAPER_SIZES = {("nyc", "mcts"): (10, 20, 40), ("nyc", "greedy"): (100, 200),
               ("bayarea", "mcts"): (10, 40, 80), ("bayarea", "greedy"): (100, 200, 300)}
SWEEPS = {"nyc": "paper-nyc", "bayarea": "paper-bayarea"}
SAFETY = {"paper": ("air.nmac_per_agent_paper", "air.los_per_agent_paper"),
          "ours": ("air.nmac_per_agent_hour", "air.los_per_agent_hour")}


@dataclass
class Sample:
    values: list[float]

    @property
    def mean(self) -> float:
        return sum(self.values) / len(self.values)

    @property
    def se(self) -> float:
        n = len(self.values)
        if n < 2:
            return math.inf
        m = self.mean
        return math.sqrt(sum((v - m) ** 2 for v in self.values) / (n - 1) / n)


class Table:
    """One sweep's ok runs, looked up by settings."""

    def __init__(self, name: str):
        self.name = name
        self.results = report.read_results(PROJECT / "results" / name / "results.csv")
        self.runs = [run for run in self.results.runs if run.status == "ok"]

    def sample(self, metric: str, **settings) -> Sample | None:
        values = []
        for run in self.runs:
            if all(run.settings.get(key.replace("__", ".")) == value
                   for key, value in settings.items()):
                text = run.metrics.get(metric, "")
                if text != "":
                    values.append(float(text))
        return Sample(values) if values else None


@dataclass
class Check:
    """One cell's comparison: ``lower`` should be below ``higher``."""

    cell: str
    lower: Sample
    higher: Sample

    @property
    def holds(self) -> bool:
        return self.lower.mean < self.higher.mean

    @property
    def noise(self) -> bool:
        return abs(self.higher.mean - self.lower.mean) < 2 * math.hypot(self.lower.se,
                                                                        self.higher.se)

    def text(self, decimals: int) -> str:
        tie = self.lower.mean == self.higher.mean
        mark = " (a tie)" if tie else " (within noise)" if self.noise else ""
        a, b = f"{self.lower.mean:.{decimals}f}", f"{self.higher.mean:.{decimals}f}"
        return f"{self.cell}: {a} vs {b}{mark}"


def verdict(checks: list[Check], decimals: int) -> tuple[str, str]:
    if not checks:
        return "not tested", "no cell of our sweeps has both sides"
    held = [c for c in checks if c.holds]
    word = "holds" if len(held) == len(checks) else "fails" if not held else "partly"
    shown = checks if word != "partly" else [c for c in checks if not c.holds]
    lead = "" if word != "partly" else f"holds in {len(held)} of {len(checks)} cells; not in "
    return word, lead + "; ".join(c.text(decimals) for c in shown)


def compare(tables: dict[str, Table], metric: str, lower: dict, higher: dict,
            cells: Callable[[str], list[dict]], label: Callable[[str, dict], str]) -> list[Check]:
    checks = []
    for region, table in tables.items():
        for cell in cells(region):
            a = table.sample(metric, **cell, **lower)
            b = table.sample(metric, **cell, **higher)
            if a is not None and b is not None:
                checks.append(Check(label(region, cell), a, b))
    return checks


def paper_cells(trajectory: str) -> Callable[[str], list[dict]]:
    def cells(region):
        return [{"control__trajectory": trajectory, "air__agents": n}
                for n in PAPER_SIZES[(region, trajectory)]]
    return cells


def size_label(region: str, cell: dict) -> str:
    return f"{'NYC' if region == 'nyc' else 'Bay Area'} {cell['air__agents']}"


PROPOSED = {"control__assignment": "proposed"}
GREEDY = {"control__assignment": "greedy"}
FIRST = {"control__assignment": "first-dispatch"}


def findings(tables: dict[str, Table], levels: Table | None) -> list[tuple[str, str, str, str]]:
    """(claim, rule, verdict, evidence) rows."""
    rows = []

    def add(claim, rule, checks, decimals):
        word, evidence = verdict(checks, decimals)
        rows.append((claim, rule, f"**{word}**", evidence))

    # MCTS against greedy trajectories: only our extra MCTS cells share a size with greedy ones
    def both_planners(region):
        sizes = sorted(set(PAPER_SIZES[(region, "greedy")]))
        return [{"air__agents": n, **assignment} for n in sizes
                for assignment in (GREEDY, FIRST, PROPOSED)]

    def planner_label(region, cell):
        return f"{size_label(region, cell)} {cell['control__assignment']}"

    for rule, (nmac, los) in SAFETY.items():
        for name, metric in (("NMAC", nmac), ("LOS", los)):
            add(f"MCTS trajectories reduce {name} against greedy trajectories "
                f"(\"drastically\")", rule,
                compare(tables, metric, {"control__trajectory": "mcts"},
                        {"control__trajectory": "greedy"}, both_planners, planner_label), 3)
    for base_name, base in (("greedy", GREEDY), ("first-dispatch", FIRST)):
        for trajectory in ("mcts", "greedy"):
            for what, metric in (("mean", "air.wait_mean_s"), ("maximum", "air.wait_max_s")):
                add(f"the proposed assignment lowers the {what} wait against {base_name} "
                    f"({trajectory} trajectories, the paper's sizes)", "both",
                    compare(tables, metric, PROPOSED, base, paper_cells(trajectory),
                            size_label), 0)
            for rule, (nmac, los) in SAFETY.items():
                for name, metric in (("NMAC", nmac), ("LOS", los)):
                    add(f"the proposed assignment lowers {name} against {base_name} "
                        f"({trajectory} trajectories, the paper's sizes)", rule,
                        compare(tables, metric, PROPOSED, base, paper_cells(trajectory),
                                size_label), 3)
    for base_name, base in (("greedy", GREEDY), ("first-dispatch", FIRST)):
        add(f"holding slightly lowers throughput: passengers per agent-hour of the proposed "
            f"method below {base_name}'s (greedy trajectories)", "both",
            compare(tables, "air.passengers_per_agent_hour", PROPOSED, base,
                    paper_cells("greedy"), size_label), 2)
        for rule, metric in (("paper", "air.trip_ratio_paper"), ("ours", "air.trip_ratio_mean")):
            add(f"holding gives slightly higher trip ratios than {base_name}'s immediate "
                f"takeoffs (greedy trajectories)", rule,
                compare(tables, metric, base, PROPOSED, paper_cells("greedy"), size_label), 3)
    if levels is not None:
        wrapped = {"nyc": levels}

        def level_cells(region):
            return [{"air__flight_levels": f} for f in (2, 3, 4)]

        def level_label(region, cell):
            return f"{cell['air__flight_levels']} levels"

        for rule, (nmac, los) in SAFETY.items():
            for name, metric in (("NMAC", nmac), ("LOS", los)):
                add(f"density flight-level selection gives lower {name} than random at every "
                    f"number of levels (NYC 100 / 16)", rule,
                    compare(wrapped, metric, {"control__flight_level": "density"},
                            {"control__flight_level": "random"}, level_cells, level_label), 3)

                checks = []
                for policy in ("density", "random"):
                    for f in (2, 3):
                        a = levels.sample(metric, air__flight_levels=f + 1,
                                          control__flight_level=policy)
                        b = levels.sample(metric, air__flight_levels=f,
                                          control__flight_level=policy)
                        if a is not None and b is not None:
                            checks.append(Check(f"{policy} {f + 1} vs {f} levels", a, b))
                word, evidence = verdict(checks, 3)
                rows.append((f"more flight levels give lower {name} (NYC 100 / 16)", rule,
                             f"**{word}**", evidence))
    return rows


def provenance_line(tables: list[Table]) -> str:
    runs = [run for table in tables for run in table.runs]
    return " ".join(report.code_lines(runs))


def render(tables: dict[str, Table], levels: Table | None) -> str:
    rows = findings(tables, levels)
    lines = ["| claim of the paper | rule | verdict | evidence: ours, mean over seeds, claimed "
             "lower vs claimed higher |", "| --- | --- | --- | --- |"]
    for claim, rule, word, evidence in rows:
        lines.append(f"| {claim} | {rule} | {word} | {evidence} |")
    every = list(tables.values()) + ([levels] if levels else [])
    lines += ["", f"Read from `results/{'`, `results/'.join(t.name for t in every)}`. "
              + provenance_line(every)]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--print", action="store_true", help="print the table, write nothing")
    args = parser.parse_args(argv)
    tables = {region: Table(name) for region, name in SWEEPS.items()}
    levels = Table("paper-flight-levels")
    text = render(tables, levels)
    if args.print:
        print(text, end="")
        return 0
    doc = DOC.read_text(encoding="utf-8")
    new, count = MARKER.subn(lambda m: m.group(1) + text + m.group(3), doc)
    if count != 1:
        sys.exit(f"error: {DOC}: needs one <!-- findings --> ... <!-- end findings --> block")
    DOC.write_text(new, encoding="utf-8")
    print(f"{DOC}: {len(text.splitlines())} lines of findings")
    return 0


if __name__ == "__main__":
    sys.exit(main())
