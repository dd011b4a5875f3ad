"""The RL environment's speed (issue #28): random play, and the baseline through the env against
the run's own stepping.

    python bench/bench_env.py [--repeat 3]

* **Random play**, 40 agents, no SUMO (scenarios/nyc with 40 agents and 400 passengers):
  agent-steps per second (agents x env steps / wall time of ``reset`` + the ``step`` calls, the
  actions drawn from one numpy generator), with greedy controllers for the phases the agents
  do not choose, and (60 steps) with the scenario's own (proposed assignment, density levels:
  under random flight the proposed assignment's matchings grow large).
  The target: at least 10,000 agent-steps/s.
* **Baseline through the env**: ``BaselinePolicy(env)`` played to the end against
  :func:`atnp_sumo.runs.pipeline.fly_alone` (the run's own loop, no files) on the same scenario
  and seed; air steps per second of each, and the env's slowdown. The target: within 20 %.

The best of ``--repeat`` runs is reported. The machine is shared, so the rates are given per
CPU second of this process too (``time.process_time``: what the code costs, whatever the load),
and the baseline comparison uses CPU seconds only. Figures, not asserts.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from atnp_sumo.config import load_scenario
from atnp_sumo.env import BaselinePolicy, parallel_env
from atnp_sumo.runs.pipeline import fly_alone, prepare

NYC = "scenarios/nyc"
FORTY = {"air.agents": 40, "demand.passengers": 400}
GREEDY = {"control.assignment": "greedy", "control.flight_level": "single",
          "control.trajectory": "greedy"}


def random_play(overrides: dict, control: str, steps: int, seed: int = 1
                ) -> tuple[float, float]:
    """Agent-steps per wall second and per CPU second of uniformly random actions."""
    e = parallel_env(NYC, overrides, control=control, max_steps=steps)
    rng = np.random.default_rng(seed)
    space = e.action_space(e.possible_agents[0])
    high = space.nvec if hasattr(space, "nvec") else space.n
    start, cpu = time.perf_counter(), time.process_time()
    e.reset(seed=seed)
    done = 0
    while e.agents:
        codes = rng.integers(0, high, size=(len(e.agents), *np.shape(high)))
        e.step(dict(zip(e.agents, codes.tolist(), strict=True)))
        done += 1
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    count = len(e.possible_agents) * done
    return count / wall, count / cpu


def baseline_vs_run(overrides: dict, control: str) -> tuple[float, float, int]:
    """(env air steps per CPU second, run air steps per CPU second, steps) for the scenario's
    own controllers."""
    scenario = load_scenario(NYC).with_overrides(overrides)
    prepared = prepare(scenario, sumo=False)
    start = time.process_time()
    timing = fly_alone(prepared.air_run)
    run_rate = timing["air_steps"] / (time.process_time() - start)
    e = parallel_env(NYC, overrides, control=control)
    start = time.process_time()
    obs, _ = e.reset()
    policy = BaselinePolicy(e)
    steps = 0
    while e.agents:
        obs, *_ = e.step(policy(obs))
        steps += 1
    env_rate = steps / (time.process_time() - start)
    assert steps == timing["air_steps"], (steps, timing["air_steps"])
    return env_rate, run_rate, steps


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--steps", type=int, default=500)
    args = parser.parse_args(argv)
    # warm up: the map cache, numba's compiled kernels
    random_play({**FORTY}, "trajectory", 5)
    baseline_vs_run({"air.agents": 4, "demand.passengers": 8}, "trajectory")
    print("random play, 40 agents, no SUMO (agent-steps per wall second / per CPU second of "
          f"this process, best of {args.repeat}, {args.steps} steps):")
    for control in ("trajectory", "assignment", "all"):
        rates = [random_play({**FORTY, **GREEDY}, control, args.steps)
                 for _ in range(args.repeat)]
        wall, cpu = max(r[0] for r in rates), max(r[1] for r in rates)
        print(f"  {'greedy controllers':<40} control={control:<10} {wall:>8,.0f} / {cpu:>8,.0f}")
    # random flight makes the proposed assignment's matchings large: a short episode
    rates = [random_play(FORTY, "trajectory", 60) for _ in range(args.repeat)]
    wall, cpu = max(r[0] for r in rates), max(r[1] for r in rates)
    label = "the scenario's own (proposed, density)"
    print(f"  {label:<40} control=trajectory {wall:>8,.0f} / {cpu:>8,.0f} (60 steps)")
    print("baseline through the env vs the run's own loop (air steps per CPU second, best of "
          f"{args.repeat}):")
    for label, over, control in (
            ("greedy controllers", {**FORTY, **GREEDY}, "trajectory"),
            ("nyc as it is (proposed, density, mcts)", FORTY, "trajectory"),
            ("nyc as it is", FORTY, "assignment"),
            ("nyc as it is", FORTY, "all")):
        best = [0.0, 0.0]
        for _ in range(args.repeat):
            env_rate, run_rate, steps = baseline_vs_run(over, control)
            best = [max(best[0], env_rate), max(best[1], run_rate)]
        print(f"  {label:<40} control={control:<10} env {best[0]:>7,.0f}  run "
              f"{best[1]:>7,.0f}  env/run {best[0] / best[1]:.2f} ({steps} steps)")


if __name__ == "__main__":
    main()
