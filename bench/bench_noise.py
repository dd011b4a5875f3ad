"""What noise accumulation costs a 1,000-aircraft run (issue #30's target: at most 20 % slower).

    python bench/bench_noise.py [--agents 1000] [--window 1000] [--region nyc bayarea]
        [--repeat 2]

Each case is a run in its own process through the API, the air model alone (``sumo=False``),
the paper's full controller (proposed / density / MCTS) with ``--agents`` aircraft and 20
vertiports, FCD and the conflict log off, for the first ``--window`` simulated seconds: once with
``noise.enabled = false`` and once with it on. It prints the loop's wall time of both, the time
spent inside the noise recorder itself (timed around its observer in the child) and the slowdown
``noise / (loop without noise)``. Figures, not asserts: these machines are shared and noisy, so
the recorder's own time is the steadier measure of the two.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

PROJECT = Path(__file__).resolve().parents[1]

CHILD = """
import json, sys, tempfile, time
from atnp_sumo import load_scenario, run
from atnp_sumo.runs import noise as noise_module
region, agents, window, enabled = sys.argv[1:5]
spent = [0.0, 0]
record = noise_module.NoiseRecorder.record
def timed(self, report):
    start = time.perf_counter()
    record(self, report)
    spent[0] += time.perf_counter() - start
    spent[1] += 1
noise_module.NoiseRecorder.record = timed
with tempfile.TemporaryDirectory() as tmp:
    result = run(load_scenario(f"scenarios/{region}"), overrides={
        "mode": "air", "air.agents": int(agents), "map.vertiports": 20,
        "demand.time_cap_s": float(window), "output.fcd": False, "output.conflict_log": False,
        "noise.enabled": enabled == "on"}, sumo=False, output_dir=f"{tmp}/run", quiet=True)
    summary = result.summary
timing = summary["timing_s"]
print(json.dumps({"loop_s": timing["wall_s"], "steps": timing["air_steps"],
                  "noise_s": spent[0], "noise_calls": spent[1],
                  "people_55": (summary.get("noise") or {}).get("people_lden_above_55_db")}))
"""


def run_case(region: str, agents: int, window: float, enabled: bool) -> dict:
    done = subprocess.run([sys.executable, "-c", CHILD, region, str(agents), str(window),
                           "on" if enabled else "off"], cwd=PROJECT, capture_output=True,
                          text=True)
    if done.returncode != 0:
        raise SystemExit(f"{region} at {agents} agents failed:\n{done.stderr[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agents", type=int, default=1000)
    parser.add_argument("--window", type=float, default=1000.0)
    parser.add_argument("--region", nargs="+", default=["nyc", "bayarea"])
    parser.add_argument("--repeat", type=int, default=2)
    args = parser.parse_args(argv)
    print("| region | agents | steps | loop, noise off [s] | loop, noise on [s] | "
          "in the noise recorder [s] | ms per step | slowdown (recorder / loop off) |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for region in args.region:
        off = min((run_case(region, args.agents, args.window, False)
                   for _ in range(args.repeat)), key=lambda r: r["loop_s"])
        on = min((run_case(region, args.agents, args.window, True)
                  for _ in range(args.repeat)), key=lambda r: r["loop_s"])
        per_step = 1e3 * on["noise_s"] / max(on["noise_calls"], 1)
        print(f"| {region} | {args.agents:,} | {on['steps']} | {off['loop_s']:.1f} | "
              f"{on['loop_s']:.1f} | {on['noise_s']:.2f} | {per_step:.1f} | "
              f"{100 * on['noise_s'] / off['loop_s']:.1f} % |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
