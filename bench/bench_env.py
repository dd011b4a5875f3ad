"""The RL environment's speed (issue #28): random play, and the baseline through the env against
the run's own stepping.

    python bench/bench_env.py [--repeat 3] [--quick]
    python bench/bench_env.py --against /tmp/before [--repeat 3]

``--against`` another checkout of the project (``git worktree add /tmp/before COMMIT``, or
``git archive COMMIT | tar -x -C /tmp/before``): random play and the greedy baseline with that
checkout's ``atnp_sumo`` and with this one, each in a child process of its own, in turn, so that
both see the same load; prints both and this checkout's ratio to the other.

* **Random play**, 40 agents, no SUMO (scenarios/nyc with 40 agents and 400 passengers):
  agent-steps per second (agents x env steps / wall time of ``reset`` + the ``step`` calls, the
  actions drawn from one numpy generator), with greedy controllers for the phases the agents
  do not choose, and (60 steps) with the scenario's own (proposed assignment, density levels:
  under random flight the proposed assignment's matchings grow large).
  The target: at least 10,000 agent-steps/s.
* **Baseline through the env**: ``BaselinePolicy(env)`` played to the end against the run's
  own loop (:func:`atnp_sumo.runs.pipeline.fly_alone`'s ``air_run.advance()``, no files) on the
  same scenario and seed, the two stepped in turn; air steps per CPU second of each, and the
  env's share of the run's speed (also with ``skip_observations=True``). The target: within
  20 %. Also printed: what the env adds to a step, in CPU microseconds (the inverse rates'
  difference), which does not move with the simulator's own speed as the ratio does.

The best of ``--repeat`` runs is reported. The machine is shared, so the rates are given per
CPU second of this process too (``time.process_time``: what the code costs, whatever the load),
and the baseline comparison uses CPU seconds only. Figures, not asserts.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from atnp_sumo.config import load_scenario
from atnp_sumo.env import BaselinePolicy, parallel_env
from atnp_sumo.runs.pipeline import prepare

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


def baseline_vs_run(overrides: dict, control: str, skip: bool = False
                    ) -> tuple[float, float, int]:
    """(env air steps per CPU second, run air steps per CPU second, steps) for the scenario's
    own controllers; ``skip``: the policy's ``skip_observations``. The env and the run's own
    loop (:func:`fly_alone`'s ``air_run.advance()``) take their steps in turn, each timed on
    its own, so that the load of the machine weighs on both alike."""
    scenario = load_scenario(NYC).with_overrides(overrides)
    air_run = prepare(scenario, sumo=False).air_run
    e = parallel_env(NYC, overrides, control=control)
    policy = BaselinePolicy(e, skip_observations=True) if skip else BaselinePolicy(e)
    clock = time.process_time
    start = clock()
    obs, _ = e.reset()
    env_s, run_s = clock() - start, 0.0
    steps = run_steps = 0
    while e.agents or not air_run.done:
        if not air_run.done:
            start = clock()
            air_run.advance()
            run_s += clock() - start
            run_steps += 1
        if e.agents:
            start = clock()
            obs, *_ = e.step(policy(obs))
            env_s += clock() - start
            steps += 1
    assert steps == run_steps, (steps, run_steps)
    return steps / env_s, run_steps / run_s, steps


def child_figures(steps: int) -> dict:
    """The figures ``--against`` compares, for the ``atnp_sumo`` this process imports."""
    random_play({**FORTY, **GREEDY}, "trajectory", 5)  # warm up
    baseline_vs_run({"air.agents": 4, "demand.passengers": 8}, "trajectory")
    wall, cpu = random_play({**FORTY, **GREEDY}, "trajectory", steps)
    env_rate, run_rate, _ = baseline_vs_run({**FORTY, **GREEDY}, "trajectory")
    return {"random_wall": wall, "random_cpu": cpu, "baseline_env_run": env_rate / run_rate,
            "baseline_extra_us": 1e6 / env_rate - 1e6 / run_rate}


def against(other: Path, repeat: int, steps: int) -> None:
    here = Path(__file__).resolve().parents[1]
    figures: dict[str, list[dict]] = {"before": [], "after": []}
    for _ in range(repeat):
        for label, root in (("before", other), ("after", here)):
            env = {**os.environ, "PYTHONPATH": str(root)}
            out = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--child",
                                  "--steps", str(steps)], cwd=root, env=env, check=True,
                                 capture_output=True, text=True).stdout
            figures[label].append(json.loads(out.strip().splitlines()[-1]))
    print(f"this checkout ({here}) against {other}, {repeat} runs each, in turn "
          "(median of the runs):")
    for key, name in (("random_wall", "random play, agent-steps per wall second"),
                      ("random_cpu", "random play, agent-steps per CPU second"),
                      ("baseline_env_run", "greedy baseline through the env / the run"),
                      ("baseline_extra_us", "the env's CPU us a step beyond the run's")):
        before = float(np.median([f[key] for f in figures["before"]]))
        after = float(np.median([f[key] for f in figures["after"]]))
        print(f"  {name:<45} before {before:>9,.2f}  after {after:>9,.2f}  "
              f"after/before {after / before:.2f}")


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--against", type=Path, help="another checkout to compare with")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--quick", action="store_true",
                        help="greedy controllers only (random play with control=trajectory and "
                             "the greedy baseline): a minute instead of several")
    args = parser.parse_args(argv)
    if args.child:
        print(json.dumps(child_figures(args.steps)))
        return
    if args.against is not None:
        print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
        against(args.against.resolve(), args.repeat, args.steps)
        print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
        return
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    # warm up: the map cache, numba's compiled kernels (loaded from disk at their first call)
    for control in ("trajectory", "assignment", "all"):
        random_play({**FORTY}, control, 5)
    for skip in (False, True):
        baseline_vs_run({"air.agents": 4, "demand.passengers": 8}, "trajectory", skip)
    print("random play, 40 agents, no SUMO (agent-steps per wall second / per CPU second of "
          f"this process, best of {args.repeat}, {args.steps} steps):")
    for control in ("trajectory",) if args.quick else ("trajectory", "assignment", "all"):
        rates = [random_play({**FORTY, **GREEDY}, control, args.steps)
                 for _ in range(args.repeat)]
        wall, cpu = max(r[0] for r in rates), max(r[1] for r in rates)
        print(f"  {'greedy controllers':<40} control={control:<10} {wall:>8,.0f} / {cpu:>8,.0f}")
    if not args.quick:
        # random flight makes the proposed assignment's matchings large: a short episode
        rates = [random_play(FORTY, "trajectory", 60) for _ in range(args.repeat)]
        wall, cpu = max(r[0] for r in rates), max(r[1] for r in rates)
        label = "the scenario's own (proposed, density)"
        print(f"  {label:<40} control=trajectory {wall:>8,.0f} / {cpu:>8,.0f} (60 steps)")
    print("baseline through the env vs the run's own loop, stepped in turn (air steps per CPU "
          f"second, best of {args.repeat}; the ratio: the median of the {args.repeat} runs' "
          "ratios; skip: BaselinePolicy(env, skip_observations=True)):")
    cases = [("greedy controllers", {**FORTY, **GREEDY}, "trajectory", False),
             ("greedy controllers, skip", {**FORTY, **GREEDY}, "trajectory", True)]
    if not args.quick:
        cases += [("nyc as it is (proposed, density, mcts)", FORTY, "trajectory", False),
                  ("nyc as it is", FORTY, "assignment", False),
                  ("nyc as it is", FORTY, "all", False)]
    for label, over, control, skip in cases:
        best, ratios = [0.0, 0.0], []
        for _ in range(args.repeat):
            env_rate, run_rate, steps = baseline_vs_run(over, control, skip)
            best = [max(best[0], env_rate), max(best[1], run_rate)]
            ratios.append(env_rate / run_rate)
        extra = 1e6 / best[0] - 1e6 / best[1]  # what the env adds to a step, CPU us
        print(f"  {label:<40} control={control:<10} env {best[0]:>7,.0f}  run "
              f"{best[1]:>7,.0f}  env/run {np.median(ratios):.2f}  env - run {extra:,.0f} us "
              f"a step ({steps} steps)")
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
