"""The proposed assignment's k-best flows on the states of a real run, every way, in one run.

    PYTHONPATH=. python bench/bench_assignment_run.py [--agents 1000] [--vertiports 20]
        [--window 1500] [--region bayarea]

Runs the region's scenario (air model alone, the full controller ``proposed/density/mcts``)
for the first ``--window`` simulated seconds. At every step with someone waiting, the
transportation problem that ``distinct_candidates`` solves is also solved, and timed, with
each root (``"auto"``, the default: the flow in a backlog or above 1,000 agent units;
``"flow"``: OR-Tools' min-cost flow; ``"expansion"``: the Hungarian algorithm on
agents x passenger slots, the way before issue #25) and each engine of the residual graph
(compiled, numpy), and the k costs compared. The run itself is the default's. Prints the
milliseconds per call by ways and by regime (backlog: more waiting passengers than agents),
measured on the same states in the same process, as CPU time (``time.process_time``).
"""

from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np

from atnp_sumo import load_scenario, run
from atnp_sumo.control import transport

WAYS = {"auto + compiled (the default)": ("auto", "compiled"),
        "flow + compiled": ("flow", "compiled"), "flow + numpy": ("flow", "reference"),
        "expansion + compiled": ("expansion", "compiled"),
        "expansion + numpy (before #25)": ("expansion", "reference")}


def main(options: argparse.Namespace) -> None:
    original = transport.k_best_flows
    times = {way: {"backlog": [], "spare": []} for way in WAYS}
    differ = {way: 0 for way in WAYS}

    def timed_k_best(cost, supply, capacity, k, **kwargs):
        regime = "backlog" if int(np.sum(capacity)) > int(np.sum(supply)) else "spare"
        results = {}
        for way, (root, engine) in WAYS.items():
            t0 = time.process_time()
            results[way] = original(cost, supply, capacity, k, root=root, engine=engine)
            times[way][regime].append(1e3 * (time.process_time() - t0))
        want = [c for c, _ in results["expansion + numpy (before #25)"]]
        for way, got in results.items():
            costs = [c for c, _ in got]
            differ[way] += len(costs) != len(want) or not np.allclose(costs, want, rtol=1e-12)
        return original(cost, supply, capacity, k, **kwargs)

    transport.k_best_flows = timed_k_best
    try:
        with tempfile.TemporaryDirectory() as tmp:
            run(load_scenario(f"scenarios/{options.region}"), overrides={
                "mode": "air", "air.agents": options.agents,
                "map.vertiports": options.vertiports, "demand.time_cap_s": options.window,
                "output.fcd": False, "output.conflict_log": False,
                "control.assignment": "proposed", "control.flight_level": "density",
                "control.trajectory": "mcts"}, output_dir=f"{tmp}/run", quiet=True, sumo=False)
    finally:
        transport.k_best_flows = original
    print(f"{options.region} {options.agents} / {options.vertiports}, first "
          f"{options.window:.0f} s, k-best flows per call [ms]: mean (max), calls")
    print("| way | backlog | agents to spare | k costs differ from before #25 |")
    print("| --- | --- | --- | --- |")
    for way in WAYS:
        cells = []
        for regime in ("backlog", "spare"):
            v = times[way][regime]
            cells.append(f"{np.mean(v):.1f} ({np.max(v):.0f}), {len(v)}" if v else "none")
        print(f"| {way} | {cells[0]} | {cells[1]} | {differ[way]} |", flush=True)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agents", type=int, default=1000)
    parser.add_argument("--vertiports", type=int, default=20)
    parser.add_argument("--window", type=float, default=1500.0)
    parser.add_argument("--region", default="bayarea", choices=["bayarea", "nyc"])
    main(parser.parse_args())
