"""Scaling of one co-simulated step with the fleet, per controller combination and per phase.

    python bench/bench_scale.py [--agents 100 300 1000 3000 10000] [--window 1000]
        [--combos full baseline ...] [--region bayarea] [--threads N] [--no-sumo]
        [--before CHECKOUT] [--hold RULE]

Each case is one run in its own process: the region's scenario with ``--agents N`` and the
vertiport count of :func:`vertiports_for` (20 up to 1,000 agents, 50 at 3,000, 100 at 10,000),
``--mode air`` co-simulated with SUMO (POIs mirrored), the FCD and the per-event conflict log off
(counts kept), for the first ``--window`` simulated seconds. It prints a markdown table: ms per
10 s step in all and by phase (assignment, flight levels, trajectory, dynamics, conflicts, SUMO
with the POI mirror, output writers), the loop's real-time factor and the process's peak
resident memory. Figures, not asserts: these machines are shared and noisy.

``--no-sumo``: the air model alone (``sumo=False``; the issue #25 targets). ``--before
CHECKOUT``: each case is also run with another checkout of the project (``git worktree add
/tmp/before COMMIT``), right before this one's, so that the ratio is measured in one run; its
rows are marked "before". ``--hold RULE``: ``control.hold`` for every case (the "before"
checkout must know the rule).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tomllib
from pathlib import Path

PROJECT = Path(__file__).resolve().parents[1]

COMBOS = {  # name: (assignment, flight level, trajectory)
    "baseline": ("greedy", "single", "greedy"),
    "first-dispatch": ("first-dispatch", "single", "greedy"),
    "proposed": ("proposed", "single", "greedy"),
    "density": ("proposed", "density", "greedy"),
    "mcts": ("proposed", "single", "mcts"),
    "full": ("proposed", "density", "mcts"),
}
PHASES = ("assignment", "levels", "trajectory", "dynamics", "conflicts")

# The child: one run through the API, then its own figures on stdout (SUMO runs in-process
# through libsumo, so the process's peak memory includes it).
CHILD = """
import json, resource, sys, tempfile
from atnp_sumo import load_scenario, run
region, agents, vertiports, window, combo, with_sumo, hold, extra = sys.argv[1:9]
assignment, level, trajectory = combo.split("/")
hold = {"control.hold": hold} if hold else {}
with tempfile.TemporaryDirectory() as tmp:
    result = run(load_scenario(f"scenarios/{region}"), overrides={**hold, **json.loads(extra),
        "mode": "air", "air.agents": int(agents), "map.vertiports": int(vertiports),
        "demand.time_cap_s": float(window), "output.fcd": False, "output.conflict_log": False,
        "control.assignment": assignment, "control.flight_level": level,
        "control.trajectory": trajectory}, output_dir=f"{tmp}/run", quiet=True,
        sumo=with_sumo == "1")
    summary = result.summary
print(json.dumps({"timing": summary["timing_s"], "sim_time_s": summary["sim_time_s"],
                  "los": summary["air"]["los_events"],
                  "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def vertiports_for(agents: int) -> int:
    """The vertiport count that grows with the fleet: 20 up to 1,000 agents (the paper's Bay
    Area map at its largest), 50 at 3,000, 100 at 10,000, 500 at 100,000."""
    if agents <= 1000:
        return 20
    if agents <= 3000:
        return 50
    if agents <= 10_000:
        return 100
    return 500


def run_case(region: str, agents: int, combo: str, window: float, threads: int | None,
             sumo: bool = True, project: Path = PROJECT, hold: str | None = None,
             extra: dict | None = None) -> dict:
    import os

    env = {**os.environ, "PYTHONPATH": str(project)}
    if threads:
        env["NUMBA_NUM_THREADS"] = str(threads)
    done = subprocess.run([sys.executable, "-c", CHILD, region, str(agents),
                           str(vertiports_for(agents)), str(window), "/".join(COMBOS[combo]),
                           "1" if sumo else "0", hold or "", json.dumps(extra or {})],
                          cwd=project, capture_output=True, text=True, env=env)
    if done.returncode != 0:
        raise SystemExit(f"{combo} at {agents} agents failed:\n{done.stderr[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def parse_setting(item: str):
    """``KEY=VALUE`` of ``--set``: the value as TOML reads it (a number, ``inf``, true / false,
    a list, a quoted string), else the text itself."""
    key, sep, value = item.partition("=")
    if not sep or not key:
        raise ValueError(f"--set {item}: expected KEY=VALUE")
    try:
        return key, tomllib.loads(f"value = {value}")["value"]
    except tomllib.TOMLDecodeError:
        return key, value


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agents", type=int, nargs="+", default=[100, 300, 1000, 3000, 10000])
    parser.add_argument("--combos", nargs="+", choices=sorted(COMBOS),
                        default=["baseline", "first-dispatch", "proposed", "density", "mcts",
                                 "full"])
    parser.add_argument("--window", type=float, default=1000.0,
                        help="simulated seconds per case (the first ones of the run)")
    parser.add_argument("--region", default="bayarea", choices=["bayarea", "nyc"])
    parser.add_argument("--threads", type=int, default=None,
                        help="numba threads in each run (default: numba's, one per core)")
    parser.add_argument("--no-sumo", action="store_true",
                        help="the air model alone (no SUMO co-simulation)")
    parser.add_argument("--before", type=Path, default=None,
                        help="another checkout, each case run with it too (the ratio in one run)")
    parser.add_argument("--hold", default=None,
                        choices=["threshold", "authors", "metered", "off"],
                        help="control.hold for every case (default: the scenario's)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="another scenario key for every case, e.g. map.min_separation_m="
                             "1200 (500 vertiports do not fit the Bay Area at 1,700 m)")
    args = parser.parse_args(argv)
    extra = {}
    for item in args.set:
        try:
            key, value = parse_setting(item)
        except ValueError as error:
            parser.error(str(error))
        extra[key] = value
    how = "the air model alone" if args.no_sumo else "--mode air with SUMO"
    print(f"{args.region}, first {args.window:.0f} s, {how}, logs off")
    print("| agents / vertiports | controllers | ms / step | " + " | ".join(PHASES)
          + " | SUMO + mirror | output | × real time | peak memory |")
    print("|" + " --- |" * (len(PHASES) + 7))
    for agents in args.agents:
        for combo in args.combos:
            versions = [("", PROJECT)] + ([(" before", args.before)] if args.before else [])
            for mark, project in reversed(versions):
                figures = run_case(args.region, agents, combo, args.window, args.threads,
                                   not args.no_sumo, project, args.hold, extra)
                print_row(agents, combo + mark, COMBOS[combo], figures)


def print_row(agents: int, name: str, combo: tuple, figures: dict) -> None:
    timing = figures["timing"]
    steps = max(timing["air_steps"], 1)
    phases = timing["phases_s"]
    cells = [f"{1000 * phases[p] / steps:.2f}" for p in PHASES]
    print(f"| {agents:,} / {vertiports_for(agents)} | {name} "
          f"({'/'.join(combo)}) | {1000 * timing['wall_s'] / steps:.1f} | "
          + " | ".join(cells)
          + f" | {1000 * timing['sumo_s'] / steps:.2f} | "
          f"{1000 * phases['output'] / steps:.2f} | "
          f"{timing['end_time_s'] / timing['wall_s']:,.0f} | "
          f"{figures['peak_mb']:,.0f} MB |", flush=True)


if __name__ == "__main__":
    main()
