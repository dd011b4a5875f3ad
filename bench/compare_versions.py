"""The same runs with two versions of the project, metric by metric, over 10 seeds.

    git worktree add /tmp/before COMMIT
    python bench/compare_versions.py /tmp/before [--cases nyc:40:12 bayarea:80:16] [--seeds 10]
        [--time-cap SECONDS]

Each case (region:agents:vertiports) runs the scenario of that region with the paper's proposed
controller, air only, without SUMO, to the end (or for the first ``--time-cap`` simulated
seconds), once per seed, with this checkout and with the other one (each in its own process,
importing its own ``atnp_sumo``). Prints, per case, how many
seeds gave byte-identical ``passengers.csv`` files and a markdown table of the metrics' means
and standard deviations with Welch's t-test p-value: for a change of algorithm that should
leave the results statistically the same.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
from scipy.stats import ttest_ind

PROJECT = Path(__file__).resolve().parents[1]
METRICS = ("los_per_agent_hour", "nmac_per_agent_hour", "los_per_agent_paper",
           "nmac_per_agent_paper", "wait_mean_s", "trip_ratio_mean", "trip_ratio_paper",
           "passengers_per_agent_hour", "sim_time_s")

CHILD = """
import hashlib, json, sys
from pathlib import Path
from atnp_sumo import load_scenario, run
region = sys.argv[1]
agents, vertiports, seeds = (int(v) for v in sys.argv[2:5])
cap = {"demand.time_cap_s": float(sys.argv[5])} if len(sys.argv) > 5 else {}
for seed in range(1, seeds + 1):
    result = run(load_scenario(Path("scenarios") / region), overrides={
        "mode": "air", "seed": seed, "air.agents": agents, "map.vertiports": vertiports,
        "output.fcd": False, **cap}, sumo=False, quiet=True)
    air = result.summary["air"]
    digest = hashlib.sha1((result.output_dir / "passengers.csv").read_bytes()).hexdigest()
    print(json.dumps({"digest": digest, "wall_s": result.summary["wall_time_s"], **air}),
          flush=True)
"""


def runs(project: Path, case: str, seeds: int, time_cap_s: float | None = None) -> list[dict]:
    region, agents, vertiports = case.split(":")
    env = {**os.environ, "PYTHONPATH": str(project)}
    cap = [] if time_cap_s is None else [str(time_cap_s)]
    done = subprocess.run([sys.executable, "-c", CHILD, region, agents, vertiports, str(seeds),
                           *cap], cwd=project, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"{project}: {case} failed:\n{done.stderr[-2000:]}")
    return [json.loads(line) for line in done.stdout.splitlines() if line.startswith("{")]


def time_cap(text: str) -> float:
    """``--time-cap``: finite seconds >= 0 (0: the scenario's own cap, the whole run)."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"must be a finite number of seconds >= 0, got {text!r}")
    return value


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before", type=Path, help="a checkout of the other version")
    parser.add_argument("--cases", nargs="+", default=["nyc:40:12", "bayarea:80:16"])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--time-cap", type=time_cap, default=None,
                        help="demand.time_cap_s: stop every run after this many simulated "
                             "seconds (a large fleet's first part; default or 0: to the end)")
    args = parser.parse_args(argv)
    span = f"first {args.time_cap:g} s" if args.time_cap else "whole run"
    for case in args.cases:
        before = runs(args.before, case, args.seeds, args.time_cap)
        after = runs(PROJECT, case, args.seeds, args.time_cap)
        same = sum(a["digest"] == b["digest"] for a, b in zip(before, after, strict=True))
        print(f"\n{case}, {args.seeds} seeds: {same} byte-identical; {span} before "
              f"{np.mean([r['wall_s'] for r in before]):.1f} s, after "
              f"{np.mean([r['wall_s'] for r in after]):.1f} s\n")
        print("| metric | before (mean ± sd) | after (mean ± sd) | Welch p |")
        print("| --- | --- | --- | --- |")
        for key in METRICS:
            a = np.array([r[key] for r in before], float)
            b = np.array([r[key] for r in after], float)
            spread = a.std() + b.std()
            p = ttest_ind(a, b, equal_var=False).pvalue if spread > 0 else 1.0
            print(f"| {key} | {a.mean():.4g} ± {a.std(ddof=1):.2g} | "
                  f"{b.mean():.4g} ± {b.std(ddof=1):.2g} | {p:.2f} |")


if __name__ == "__main__":
    main()
