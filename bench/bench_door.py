"""Speed of a door-to-door run: scenarios/nyc-door and variants that take one cost away each.

    python bench/bench_door.py [--cases default no-background no-taxi-alternative ...]
        [--scenario scenarios/nyc-door]

Each case is one whole run (``python -m atnp_sumo.run``, FCD and conflict log off) in its own
process, run one after the other. It prints a markdown table: simulated time, wall time, the
real-time factor of the whole run and of its co-simulated loop, and the loop's split between
SUMO (with the door-to-door legs' libsumo calls) and the air model. Figures, not asserts: the
machine is shared and noisy, so compare cases measured in one sitting.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PROJECT = Path(__file__).resolve().parents[1]

CASES = {  # name: extra --set settings on top of the scenario
    "default": [],
    "no-background": ["ground.background_vehicles_per_hour=0"],
    "taxi-alternative-20": ["ground.taxis=20"],
    "taxi-access": ["door.ride=\"taxi\""],
    "walk-or-car-only": ["ground.taxis=1"],  # one taxi: the dispatch searches all but vanish
}


def run_case(scenario: str, settings: list[str]) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        command = [sys.executable, "-m", "atnp_sumo.run", scenario, "--output-dir", tmp,
                   "--quiet", "--set", "output.fcd=false", "--set", "output.conflict_log=false"]
        for setting in settings:
            command += ["--set", setting]
        start = time.perf_counter()
        done = subprocess.run(command, cwd=PROJECT, capture_output=True, text=True)
        wall = time.perf_counter() - start
        if done.returncode != 0:
            raise SystemExit(f"{scenario} {settings}: {done.stderr.strip()}")
        summary = json.loads((Path(tmp) / "summary.json").read_text())
    timing = summary["timing_s"]
    door = summary["door_to_door"]
    sim = float(door["end_time_s"])
    return {"sim_s": sim, "wall_s": wall, "rtf": sim / wall,
            "loop_rtf": sim / timing["wall_s"], "sumo_s": timing["sumo_s"],
            "air_s": timing["air_s"], "setup_s": wall - timing["wall_s"],
            "travellers": door["passengers_total"], "taxis": door["taxi_fleet"]}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    parser.add_argument("--scenario", default="scenarios/nyc-door")
    args = parser.parse_args(argv)
    print(f"{args.scenario}: door-to-door runs, one process each\n")
    print("| case | travellers | alt. taxis | simulated | wall | real time | loop | SUMO s | "
          "air s | set-up and outputs s |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for name in args.cases:
        r = run_case(args.scenario, CASES[name])
        print(f"| {name} | {r['travellers']} | {r['taxis']} | {r['sim_s']:,.0f} s | "
              f"{r['wall_s']:.1f} s | {r['rtf']:.0f}x | {r['loop_rtf']:.0f}x | "
              f"{r['sumo_s']:.1f} | {r['air_s']:.1f} | {r['setup_s']:.1f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
