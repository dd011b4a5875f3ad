"""The k-best flows' child solves and children's bounds, engine by engine, on a real run's problems.

    PYTHONPATH=. python bench/bench_kbest_children.py [--region nyc] [--agents 200]
        [--vertiports 16] [--window 0] [--reps 1] [--before /tmp/before]

Runs the region's scenario (air model alone, ``proposed/density/greedy``, threshold holds, seed
1) to the end (or the first ``--window`` simulated seconds) and records every transportation
problem ``distinct_candidates`` hands to ``k_best_flows``. Then solves each problem with each
way, one after the other problem by problem (so the machine's load falls on all alike):
``engine="compiled"`` (the child solve and the children's bounds compiled whole, issue #25
item 5), ``engine="reference"`` (numpy) and, with ``--before``, the compiled engine of another
checkout (e.g. ``git worktree add /tmp/before main``). Prints the CPU time of all the calls,
and of ``_Solver.solve`` and ``_Solver.children`` per call (timed by wrapping them: the same
small overhead for every way), and whether every way returned exactly the first way's costs
(``==``) and flows. Times are the process's CPU time (``time.process_time``).
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from atnp_sumo import load_scenario, run
from atnp_sumo.control import transport


def record_problems(options: argparse.Namespace) -> list[tuple]:
    problems = []
    original = transport.k_best_flows

    def recording(cost, supply, capacity, k, **kwargs):
        problems.append((np.array(cost), np.array(supply), np.array(capacity), k))
        return original(cost, supply, capacity, k, **kwargs)

    overrides = {"mode": "air", "air.agents": options.agents,
                 "map.vertiports": options.vertiports, "seed": 1, "output.fcd": False,
                 "output.conflict_log": False, "control.hold": "threshold",
                 "control.assignment": "proposed", "control.flight_level": "density",
                 "control.trajectory": "greedy"}
    if options.window > 0:
        overrides["demand.time_cap_s"] = options.window
    transport.k_best_flows = recording
    try:
        with tempfile.TemporaryDirectory() as tmp:
            run(load_scenario(f"scenarios/{options.region}"), overrides=overrides,
                output_dir=f"{tmp}/run", quiet=True, sumo=False)
    finally:
        transport.k_best_flows = original
    return problems


def other_checkout(path: Path):
    """Another checkout's ``control/transport.py``, as a module of its own name. Its imports
    (``transport_kernel`` among them) resolve to *this* checkout's package, so only
    ``transport.py``'s own code is the other checkout's: compare checkouts whose kernels of
    the same name are the same (``column_moves``, ``bellman_ford``)."""
    spec = importlib.util.spec_from_file_location(
        "before_transport", path / "atnp_sumo" / "control" / "transport.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


class Timed:
    """Wraps a module's ``_Solver.solve`` and ``_Solver.children`` to count and time them."""

    def __init__(self, module):
        self.seconds = {"solve": 0.0, "children": 0.0}
        self.calls = {"solve": 0, "children": 0}
        for name in self.seconds:
            setattr(module._Solver, name, self._timed(name, getattr(module._Solver, name)))

    def _timed(self, name, method):
        def wrapper(*args):
            t0 = time.process_time()
            out = method(*args)
            self.seconds[name] += time.process_time() - t0
            self.calls[name] += 1
            return out
        return wrapper


def main(options: argparse.Namespace) -> None:
    problems = record_problems(options)
    ways = {"compiled (this checkout)": (transport, "compiled"),
            "reference numpy (this checkout)": (transport, "reference")}
    if options.before is not None:
        ways[f"compiled ({options.before})"] = (other_checkout(options.before), "compiled")
    for module, engine in ways.values():  # compile or load the kernels before timing
        module.k_best_flows(*problems[0], engine=engine)
    by_module, timers = {}, {}
    for way, (module, _) in ways.items():  # one wrapper per module (this one has two engines)
        if id(module) not in by_module:
            by_module[id(module)] = Timed(module)
        timers[way] = by_module[id(module)]
    seconds = dict.fromkeys(ways, 0.0)
    split = {way: {"solve": [0.0, 0], "children": [0.0, 0]} for way in ways}
    differ = dict.fromkeys(ways, 0)
    for _ in range(options.reps):
        for problem in problems:
            first = None
            for way, (module, engine) in ways.items():
                timer = timers[way]
                before = {n: (timer.seconds[n], timer.calls[n]) for n in timer.seconds}
                t0 = time.process_time()
                got = module.k_best_flows(*problem, engine=engine)
                seconds[way] += time.process_time() - t0
                for n, (s, c) in before.items():
                    split[way][n][0] += timer.seconds[n] - s
                    split[way][n][1] += timer.calls[n] - c
                if first is None:
                    first = got
                same = ([c for c, _ in got] == [c for c, _ in first]
                        and all((a == b).all() for (_, a), (_, b) in zip(got, first, strict=True)))
                differ[way] += not same
    base = seconds[next(iter(ways))]
    print(f"{options.region} {options.agents} / {options.vertiports}, "
          f"{len(problems)} k_best_flows calls x {options.reps}, CPU time")
    print("| way | all calls | vs compiled | solve per call (calls) | children per call (calls) "
          "| results differ |")
    print("| --- | --- | --- | --- | --- | --- |")
    for way in ways:
        cells = [f"{1e6 * s / max(c, 1):.0f} us ({c:,})" for s, c in split[way].values()]
        print(f"| {way} | {seconds[way]:.2f} s | {seconds[way] / base:.1f}x | {cells[0]} | "
              f"{cells[1]} | {differ[way]} |", flush=True)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--region", default="nyc", choices=["bayarea", "nyc"])
    parser.add_argument("--agents", type=int, default=200)
    parser.add_argument("--vertiports", type=int, default=16)
    parser.add_argument("--window", type=float, default=0.0,
                        help="simulated seconds recorded (0: the whole run)")
    parser.add_argument("--reps", type=int, default=1)
    parser.add_argument("--before", type=Path, default=None,
                        help="another checkout, whose compiled engine is timed too")
    main(parser.parse_args())
