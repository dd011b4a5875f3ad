"""atnp_sumo.env with sumo=True: SUMO co-simulates the ground side as in a run, and envs in
subprocesses (EnvPool) each have their own libsumo."""

from __future__ import annotations

import pytest

pytest.importorskip("pettingzoo")
from atnp_sumo import run  # noqa: E402
from atnp_sumo.env import BaselinePolicy, parallel_env  # noqa: E402
from atnp_sumo.env.vector import EnvPool  # noqa: E402

NYC = "scenarios/nyc"
SMALL = {"air.agents": 5, "demand.passengers": 15, "control.flight_level": "single",
         "control.trajectory": "greedy", "control.assignment": "greedy"}
WALL = {"wall_time_s", "real_time_factor", "timing_s", "files"}


@pytest.fixture(autouse=True)
def _in_project(project_dir, monkeypatch):
    monkeypatch.chdir(project_dir)


def test_sumo_true_is_the_co_simulated_run_ground_block_included():
    expected = run(NYC, overrides=SMALL, sumo=True).summary
    e = parallel_env(NYC, SMALL, sumo=True)
    obs, _ = e.reset()
    policy = BaselinePolicy(e)
    while e.agents:
        obs, *_ = e.step(policy(obs))
    got = e.summary()
    folder = e.unwrapped._ground.folder
    assert (folder / "ground-tripinfo.xml").is_file()
    e.close()
    assert not folder.exists()  # the env's own folder goes with it
    assert got["ground"]["passengers_delivered"] > 0
    for key in set(expected) - WALL:
        assert got[key] == expected[key], key


def test_a_pool_steps_envs_in_subprocesses_each_with_its_own_sumo():
    with EnvPool(NYC, SMALL, n=2, sumo=True) as pool:
        observations, infos = pool.reset(seed=3)
        assert len(observations) == 2 and set(observations[0]) == set(pool.possible_agents)
        steps = 0
        while pool.running():
            pool.step([{a: 0 for a in pool.possible_agents}] * 2)
            steps += 1
        summaries = pool.summaries()
    alone = parallel_env(NYC, SMALL)  # the air side does not depend on SUMO
    for k, summary in enumerate(summaries):
        obs, _ = alone.reset(seed=3 + k)
        while alone.agents:
            alone.step({a: 0 for a in alone.agents})
        assert summary["air"] == alone.summary()["air"]
        assert summary["ground"]["passengers_total"] == 15
    assert summaries[0]["air"] != summaries[1]["air"]
