"""Measure the paper's three findings in our simulator and write docs/results.md.

    python experiments/paper_findings.py [--seeds 5] [--workers 2] [--out experiments-out]

Runs (each one `python -m atnp_sumo.run`, co-simulated with SUMO, seeds 1..N):

A. trajectories: NYC 40 agents / 12 vertiports and Bay Area 80 / 16 (the paper's largest MCTS
   columns), assignments greedy / first-dispatch / proposed, each with greedy and MCTS
   trajectories, one flight level (proposed uses density selection, which may hold agents);
B. flight levels: NYC 100 / 16, 2, 3 and 4 levels, random vs density selection, proposed
   assignment, greedy trajectories;
and tabulates mean +- std over seeds beside the paper's values. Results are cached per run
(a finished run's summary.json is reused), so an interrupted sweep resumes.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

PROJECT = Path(__file__).resolve().parents[1]

# The paper's values (mean, std): Tables "Bay Area", "New York City", "flight levels".
PAPER_A = {
    ("nyc", "greedy"): {"nmac": (0.005, 0.010), "los": (0.370, 0.175), "wait": (188, 43),
                        "wait_max": (875, 251), "pph": (9.6, 0.4), "ratio": (1.369, 0.543)},
    ("nyc", "first-dispatch"): {"nmac": (0.012, 0.017), "los": (0.220, 0.094),
                                "wait": (285, 70), "wait_max": (1167, 248), "pph": (9.5, 0.4),
                                "ratio": (1.355, 0.637)},
    ("nyc", "proposed"): {"nmac": (0.012, 0.023), "los": (0.182, 0.053), "wait": (165, 51),
                          "wait_max": (643, 300), "pph": (8.7, 2.3), "ratio": (1.391, 0.542)},
    ("bayarea", "greedy"): {"nmac": (0.025, 0.014), "los": (1.425, 0.275), "wait": (667, 41),
                            "wait_max": (4400, 6234), "pph": (3.0, 0.4), "ratio": (1.122, 0.208)},
    ("bayarea", "first-dispatch"): {"nmac": (0.004, 0.009), "los": (0.152, 0.040),
                                    "wait": (804, 1174), "wait_max": (3962, 5525),
                                    "pph": (3.0, 0.7), "ratio": (1.087, 0.126)},
    ("bayarea", "proposed"): {"nmac": (0.003, 0.007), "los": (0.134, 0.032), "wait": (379, 306),
                              "wait_max": (2188, 1924), "pph": (2.7, 0.5),
                              "ratio": (1.182, 0.373)},
}
PAPER_B = {
    (2, "random"): {"nmac": (0.391, 0.076), "los": (9.609, 0.600)},
    (2, "density"): {"nmac": (0.209, 0.040), "los": (8.362, 0.454)},
    (3, "random"): {"nmac": (0.259, 0.070), "los": (6.417, 0.555)},
    (3, "density"): {"nmac": (0.132, 0.024), "los": (5.053, 0.255)},
    (4, "random"): {"nmac": (0.190, 0.058), "los": (4.824, 0.357)},
    (4, "density"): {"nmac": (0.095, 0.045), "los": (3.467, 0.206)},
}
MAPS_A = {"nyc": (40, 12), "bayarea": (80, 16)}
METRICS = {"nmac": "nmac_per_agent_hour", "los": "los_per_agent_hour", "wait": "wait_mean_s",
           "wait_max": "wait_max_s", "pph": "passengers_per_agent_hour",
           "ratio": "trip_ratio_mean"}


def runs(seeds: int) -> list[dict]:
    out = []
    for region, (agents, vertiports) in MAPS_A.items():
        for assignment in ("greedy", "first-dispatch", "proposed"):
            level = "density" if assignment == "proposed" else "single"
            for trajectory in ("greedy", "mcts"):
                for seed in range(1, seeds + 1):
                    out.append(dict(study="A", region=region, agents=agents,
                                    vertiports=vertiports, assignment=assignment,
                                    flight_level=level, trajectory=trajectory, levels=1,
                                    seed=seed))
    for levels in (2, 3, 4):
        for level in ("random", "density"):
            for seed in range(1, seeds + 1):
                out.append(dict(study="B", region="nyc", agents=100, vertiports=16,
                                assignment="proposed", flight_level=level, trajectory="greedy",
                                levels=levels, seed=seed))
    return out


def run_id(r: dict) -> str:
    return (f"{r['study']}-{r['region']}-{r['agents']}x{r['vertiports']}-{r['assignment']}-"
            f"{r['flight_level']}{r['levels']}-{r['trajectory']}-s{r['seed']}")


def execute(r: dict, out_root: Path) -> dict:
    out = out_root / run_id(r)
    summary = out / "summary.json"
    if summary.is_file():
        s = json.loads(summary.read_text())
        if not s.get("interrupted"):
            return s
    cmd = [sys.executable, "-m", "atnp_sumo.run", f"scenarios/{r['region']}", "--output-dir",
           str(out), "--quiet", "--seed", str(r["seed"]), "--agents", str(r["agents"]),
           "--vertiports", str(r["vertiports"]), "--assignment", r["assignment"],
           "--flight-level", r["flight_level"], "--trajectory", r["trajectory"],
           "--levels", str(r["levels"])]
    done = subprocess.run(cmd, cwd=PROJECT, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"{run_id(r)}: {done.stderr.strip()}")
    return json.loads(summary.read_text())


def stat(values) -> str:
    a = np.array([v for v in values if v is not None], float)
    if len(a) == 0:
        return "-"
    digits = 3 if abs(a.mean()) < 10 else 0
    return f"{a.mean():.{digits}f} ± {a.std(ddof=1) if len(a) > 1 else 0.0:.{digits}f}"


def paper(value) -> str:
    mean, std = value
    digits = 3 if abs(mean) < 10 else 0
    return f"{mean:.{digits}f} ± {std:.{digits}f}"


def write_report(results: list[tuple[dict, dict]], seeds: int, wall_s: float, path: Path) -> None:
    lines = ["# The paper's findings, measured", "",
             f"Generated by `python experiments/paper_findings.py --seeds {seeds}` "
             f"({len(results)} co-simulated runs, {wall_s / 60:.1f} min wall time on the 2-core "
             "machine). Mean ± standard deviation over seeds 1.."
             f"{seeds}; each seed changes the vertiport map and the demand. Paper values in "
             "*italics* (its own population source and simulator; 10 seeds).", ""]

    def rows(study, **match):
        return [s for r, s in results if r["study"] == study and
                all(r[k] == v for k, v in match.items())]

    lines += ["## A. MCTS versus greedy trajectories (one flight level)", ""]
    for region, (agents, vertiports) in MAPS_A.items():
        lines += [f"### {region}: {agents} agents, {vertiports} vertiports", "",
                  "| metric | assignment | greedy trajectory | MCTS trajectory | paper (MCTS) |",
                  "| --- | --- | --- | --- | --- |"]
        for key, label in (("nmac", "NMAC / agent-h"), ("los", "LOS / agent-h"),
                           ("pph", "passengers / agent-h"), ("wait", "mean wait [s]"),
                           ("wait_max", "max wait [s]"), ("ratio", "trip ratio")):
            for assignment in ("greedy", "first-dispatch", "proposed"):
                cells = []
                for trajectory in ("greedy", "mcts"):
                    sums = rows("A", region=region, assignment=assignment, trajectory=trajectory)
                    cells.append(stat([s["air"][METRICS[key]] for s in sums]))
                lines.append(f"| {label} | {assignment} | {cells[0]} | {cells[1]} | "
                             f"*{paper(PAPER_A[(region, assignment)][key])}* |")
        lines.append("")
    lines += ["## B. Flight-level selection, NYC 100 agents / 16 vertiports",
              "", "Proposed assignment, greedy trajectories.", "",
              "| levels | selection | NMAC / agent-h | LOS / agent-h | mean wait [s] | trip ratio |"
              " paper NMAC | paper LOS |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for levels in (2, 3, 4):
        for level in ("random", "density"):
            sums = rows("B", levels=levels, flight_level=level)
            p = PAPER_B[(levels, level)]
            lines.append(
                f"| {levels} | {level} | {stat([s['air']['nmac_per_agent_hour'] for s in sums])}"
                f" | {stat([s['air']['los_per_agent_hour'] for s in sums])}"
                f" | {stat([s['air']['wait_mean_s'] for s in sums])}"
                f" | {stat([s['air']['trip_ratio_mean'] for s in sums])}"
                f" | *{paper(p['nmac'])}* | *{paper(p['los'])}* |")
    lines.append("")
    path.write_text("\n".join(lines) + "\n")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default="experiments-out")
    parser.add_argument("--report", default="docs/results-raw.md")
    args = parser.parse_args()
    out_root = PROJECT / args.out
    out_root.mkdir(exist_ok=True)
    todo = runs(args.seeds)
    start = time.perf_counter()
    with ThreadPoolExecutor(args.workers) as pool:
        summaries = list(pool.map(lambda r: execute(r, out_root), todo))
    wall = time.perf_counter() - start
    results = list(zip(todo, summaries, strict=True))
    write_report(results, args.seeds, wall, PROJECT / args.report)
    print(f"{len(results)} runs in {wall / 60:.1f} min; wrote {args.report}")


if __name__ == "__main__":
    main()
