"""Benchmark: the ``mcts`` trajectory planner on NYC-like and Bay-Area-like networks.

Each case builds vertiports with Algorithm GenerateVertiports on the region's committed
population grid (``networks/<region>/population.npz``) and the paper's nominal arrival rates,
starts the agents at the vertiports in proportion to their rates (as a run does), and steps
:class:`~atnp_sumo.air.sim.AirTaxiSim` with greedy assignment, a single flight level and the
planner. It prints, per case, the milliseconds per decision step spent in ``plan()`` (mean, 95th
percentile, max), the whole step (assignment + plan + dynamics + conflicts) and the real-time
factor that gives, the agents searched per step, and the LOS / NMAC encounters against the same
run flown greedily, and the passengers delivered by each. ``--profile`` prints the top of a
cProfile of the planner's calls.

Cases: ``nyc`` (40 agents, 12 vertiports, 40 km square) and ``bay`` (300 agents, 20 vertiports,
120 km). The project's targets: nyc >= 500x real time (< 20 ms per 10 s step for everything),
bay >= 100x (< 100 ms). Run from the repository root:
``python -m bench.bench_mcts [--cases nyc bay] [--steps 360] [--profile] [--reference]``
(``--reference`` also runs the pure-Python reference search on the same worlds and prints the
speed ratio and whether the results are the same).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import time
from pathlib import Path

import numpy as np

from atnp_sumo.air.demand import poisson_demand
from atnp_sumo.air.fleet import FleetState
from atnp_sumo.air.sim import AirTaxiSim
from atnp_sumo.air.world import DELIVERED, AirParams, AirWorld, Passengers
from atnp_sumo.control.assignment import GreedyAssignment
from atnp_sumo.control.flightlevels import SingleLevel
from atnp_sumo.control.mcts import MctsTrajectory
from atnp_sumo.control.trajectory import GreedyTrajectory
from atnp_sumo.maps.population import PopulationGrid
from atnp_sumo.maps.vertiports import arrival_rates, generate_vertiports, nominal_network_rate_per_h
from atnp_sumo.runs.airrun import initial_vertiports

NETWORKS = Path(__file__).resolve().parents[1] / "networks"
CASES = {  # name: (region folder, agents, vertiports, target ms per step for everything)
    "nyc": ("nyc", 40, 12, 20.0),
    "bay": ("bayarea", 300, 20, 100.0),
}


def get_options(args=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="+", choices=sorted(CASES), default=["nyc", "bay"])
    parser.add_argument("--steps", type=int, default=360, help="decision steps (dt each) per run")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--profile", action="store_true", help="cProfile the planner's calls")
    parser.add_argument("--reference", action="store_true",
                        help="also run the pure-Python reference search and compare")
    return parser.parse_args(args)


def build_world(region: str, n: int, m: int, seed: int) -> AirWorld:
    rng = np.random.default_rng(seed)
    grid = PopulationGrid.load(NETWORKS / region / "population.npz")
    side_m = grid.shape[0] * grid.cell_m
    params = AirParams()
    vmap = generate_vertiports(grid, m, rng, min_separation_m=params.landing_radius_m)
    rates = arrival_rates(grid, vmap.x, vmap.y,
                          nominal_network_rate_per_h(side_m, params.speed_m_s, n))
    demand = poisson_demand(rates, 10 * n, rng)
    vx, vy = np.asarray(vmap.x, float), np.asarray(vmap.y, float)
    fleet = FleetState.grounded(initial_vertiports(rates, n), vx, vy)
    return AirWorld(params, vx, vy, rates, fleet, Passengers.from_demand(demand))


class Timed:
    """Wraps a trajectory policy and records the wall time of each ``plan()`` call."""

    def __init__(self, policy, profiler=None):
        self.policy = policy
        self.name = policy.name
        self.seconds: list[float] = []
        self.searched: list[int] = []
        self.profiler = profiler

    def plan(self, world):
        if self.profiler is not None:
            self.profiler.enable()
        start = time.perf_counter()
        actions = self.policy.plan(world)
        self.seconds.append(time.perf_counter() - start)
        if self.profiler is not None:
            self.profiler.disable()
        self.searched.append(int(getattr(self.policy, "last_searched", ()).__len__()))
        return actions


def run(world: AirWorld, policy, steps: int, profiler=None):
    timed = Timed(policy, profiler)
    sim = AirTaxiSim(world, GreedyAssignment(), SingleLevel(), timed)
    step_s = []
    for _ in range(steps):
        start = time.perf_counter()
        sim.step()
        step_s.append(time.perf_counter() - start)
        if sim.finished:
            break
    counts = dict(sim.tracker.counts)
    counts["delivered"] = int(np.sum(world.passengers.state == DELIVERED))
    return timed, np.array(step_s), counts


def main(options) -> None:
    print(f"{'case':5} {'n':>4} {'m':>3} {'steps':>5} {'plan ms':>8} {'p95':>7} {'max':>7} "
          f"{'step ms':>8} {'x real':>7} {'searched/step':>14} {'max':>4} "
          f"{'LOS mcts/greedy':>16} {'NMAC mcts/greedy':>17} {'delivered':>11}")
    for case in options.cases:
        region, n, m, target_ms = CASES[case]
        profiler = cProfile.Profile() if options.profile else None
        policy = MctsTrajectory(np.random.default_rng(options.seed))
        timed, step_s, counts = run(build_world(region, n, m, options.seed), policy,
                                    options.steps, profiler)
        _, _, greedy = run(build_world(region, n, m, options.seed), GreedyTrajectory(),
                           options.steps)
        plan_ms = np.array(timed.seconds) * 1e3
        searched = np.array(timed.searched)
        dt = AirParams().dt_s
        print(f"{case:5} {n:4d} {m:3d} {len(step_s):5d} {plan_ms.mean():8.2f} "
              f"{np.percentile(plan_ms, 95):7.2f} {plan_ms.max():7.2f} "
              f"{step_s.mean() * 1e3:8.2f} {dt / step_s.mean():7.0f} "
              f"{searched.mean():14.2f} {searched.max():4d} "
              f"{counts['los']:7d}/{greedy['los']:<8d} {counts['nmac']:8d}/{greedy['nmac']:<8d} "
              f"{counts['delivered']:5d}/{greedy['delivered']:<5d}")
        print(f"      target < {target_ms:g} ms per step: "
              f"{'met' if step_s.mean() * 1e3 < target_ms else 'MISSED'}; stats {policy.stats}")
        if options.reference:
            # The pure-Python oracle on the same world, in the same process: the plans must be
            # the same, so the speed ratio is the whole difference.
            reference = MctsTrajectory(np.random.default_rng(options.seed), engine="reference")
            slow, _, same = run(build_world(region, n, m, options.seed), reference,
                                options.steps)
            ratio = np.sum(slow.seconds) / np.sum(timed.seconds)
            print(f"      reference engine: {np.mean(slow.seconds) * 1e3:.2f} ms per plan, "
                  f"{ratio:.0f}x the compiled one; same results: "
                  f"{same == counts and reference.stats == policy.stats}")
        if profiler is not None:
            out = io.StringIO()
            pstats.Stats(profiler, stream=out).sort_stats("tottime").print_stats(14)
            print(out.getvalue())


if __name__ == "__main__":
    main(get_options())
