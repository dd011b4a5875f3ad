"""Speed of whole co-simulated runs: the greedy baselines (issue #3 targets), air and ground
together (issue #5) and the default scenarios as shipped.

    python bench/bench_run.py [--quick]

Prints, per case, the simulated time, the wall time of the co-simulation loop and of the whole
run (SUMO start-up and map included), the real-time factors (simulated s per wall s), and the
share of loop time spent in the air model vs SUMO (mirroring included on the SUMO side; an
air-only case no longer starts SUMO, which none of its outputs needs, so its SUMO share is 0 and
its whole run has no SUMO start-up: docs/outputs.md, "When a run starts SUMO"). Then a
scaling table of the cost of one 10 s step for 100, 1,000 and 10,000 agents (a fixed window of
simulated time). Figures, not asserts: these machines are shared and noisy.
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


def run_case(scenario: str, args: list[str], demand_lines: str = "", extra_toml: str = "",
             baseline: bool = True) -> dict:
    """One run in a child process; ``baseline``: the greedy controllers instead of the
    scenario's, and air only unless ``args`` say otherwise."""
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "scen"
        folder.mkdir()
        base = (PROJECT / "scenarios" / scenario / "scenario.toml").read_text()
        base = base.replace("[demand]\n", "[demand]\n" + demand_lines)
        (folder / "scenario.toml").write_text(
            f'networks_dir = "{PROJECT / "networks"}"\nname = "{scenario}"\n' + base + extra_toml)
        out = Path(tmp) / "out"
        start = time.perf_counter()
        flags = ["--mode", "air", "--assignment", "greedy", "--flight-level", "single",
                 "--trajectory", "greedy"] if baseline else []
        done = subprocess.run([sys.executable, "-m", "atnp_sumo.run", str(folder), "--output-dir",
                               str(out), "--quiet", *flags, *args], cwd=PROJECT,
                              capture_output=True, text=True)
        process_s = time.perf_counter() - start
        if done.returncode != 0:
            raise SystemExit(done.stderr)
        summary = json.loads((out / "summary.json").read_text())
    summary["process_s"] = process_s
    return summary


def report(label: str, s: dict) -> None:
    t = s["sim_time_s"]  # SUMO's clock at the end: both modes' time in a both run
    loop = s["timing_s"]
    end = " / ".join(s[m]["end_reason"] for m in ("air", "ground") if m in s)
    print(f"{label:<34} sim {t:>8.0f} s | loop {loop['wall_s']:6.2f} s = {t / loop['wall_s']:7.0f}x"
          f" | run {s['wall_time_s']:6.2f} s = {t / s['wall_time_s']:6.0f}x"
          f" | process {s['process_s']:6.2f} s = {t / s['process_s']:6.0f}x"
          f" | air {loop['air_s'] / loop['wall_s']:4.0%}"
          f" sumo {loop['sumo_s'] / loop['wall_s']:4.0%}"
          f" | {end}")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true", help="skip the 10,000-agent case")
    args = parser.parse_args()
    print("whole runs (greedy/single/greedy):")
    report("NYC 10 agents / 5 vertiports", run_case("nyc", ["--agents", "10", "--vertiports", "5"]))
    report("NYC 40 agents / 12 vertiports", run_case("nyc", ["--agents", "40"]))
    report("Bay Area 300 agents / 20 vertiports",
           run_case("bayarea", ["--agents", "300", "--vertiports", "20"]))
    print("\nair and ground together (--mode both, greedy baselines, ground fleet = air fleet):")
    report("NYC 40 air + 40 ground taxis", run_case("nyc", ["--agents", "40", "--mode", "both"]))
    print("\nthe default scenarios as shipped (proposed/density/mcts, --mode both, to the time cap"
          " when the ground fleet cannot keep up):")
    report("NYC defaults, 40 + 40", run_case("nyc", [], baseline=False))
    if not args.quick:
        report("Bay Area defaults, 80 + 80", run_case("bayarea", [], baseline=False))
    print("\nstep cost, Bay Area, 20 vertiports, first 2,000 s (200 steps), FCD and conflict log"
          " off (counts kept):")
    print(f"{'agents':>8} {'ms / step':>10} {'air ms':>8} {'sumo ms':>8} {'loop x real time':>17}")
    sizes = [100, 1000] if args.quick else [100, 1000, 10000]
    for n in sizes:
        s = run_case("bayarea", ["--agents", str(n), "--vertiports", "20"],
                     "time_cap_s = 2000.0\n", "\n[output]\nfcd = false\nconflict_log = false\n")
        loop = s["timing_s"]
        steps = max(loop["air_steps"], 1)
        rate = s["sim_time_s"] / loop["wall_s"]
        print(f"{n:>8} {1000 * loop['wall_s'] / steps:>10.2f} {1000 * loop['air_s'] / steps:>8.2f}"
              f" {1000 * loop['sumo_s'] / steps:>8.2f} {rate:>17.0f}")


if __name__ == "__main__":
    main()
