"""atnp_sumo.env: PettingZoo's own API and seed tests, the baselines through the env against
run(), observations against brute force, actions, rewards and episode ends."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pettingzoo")
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test  # noqa: E402

from atnp_sumo import run  # noqa: E402
from atnp_sumo.env import BaselinePolicy, env, parallel_env  # noqa: E402
from atnp_sumo.env import observe as ob  # noqa: E402
from atnp_sumo.errors import InputError  # noqa: E402

NYC = "scenarios/nyc"
SMALL = {"air.agents": 8, "demand.passengers": 40, "control.flight_level": "single",
         "control.trajectory": "greedy", "control.assignment": "greedy"}
#: the summary keys that measure the wall clock, and the files (the env writes none)
WALL = {"wall_time_s", "real_time_factor", "timing_s", "files"}


@pytest.fixture(autouse=True)
def _in_project(project_dir, monkeypatch):
    monkeypatch.chdir(project_dir)


@pytest.mark.parametrize("control", ["trajectory", "assignment", "all"])
def test_pettingzoo_parallel_api(control):
    parallel_api_test(parallel_env(NYC, SMALL, control=control, max_steps=60), num_cycles=60)


def test_pettingzoo_parallel_seed():
    parallel_seed_test(lambda: parallel_env(NYC, SMALL, max_steps=40), num_cycles=40)


@pytest.mark.filterwarnings("ignore:We recommend agents to be named")  # air0: the contract
def test_the_aec_form_is_pettingzoo_conversion():
    api_test(env(NYC, SMALL, max_steps=30), num_cycles=30)
    aec = env(NYC, SMALL, max_steps=5)
    aec.reset(seed=1)
    assert aec.agents == [f"air{a}" for a in range(8)]
    for agent in aec.agent_iter(max_iter=16):
        _, _, term, trunc, _ = aec.last()
        aec.step(None if term or trunc else aec.action_space(agent).sample())


def play(environment, policy, seed=None):
    obs, _ = environment.reset(seed=seed)
    total = 0.0
    while environment.agents:
        obs, rewards, *_ = environment.step(policy(obs))
        total += sum(rewards.values())
    return total


def same_summary(a: dict, b: dict) -> None:
    assert set(a) == set(b)
    for key in set(a) - WALL:
        assert a[key] == b[key], key


@pytest.mark.parametrize("control,overrides", [
    ("trajectory", {}),
    ("trajectory", {"control.trajectory": "mcts", "control.assignment": "proposed"}),
    ("assignment", {"control.trajectory": "mcts", "control.assignment": "first-dispatch"}),
    ("all", {"control.trajectory": "mcts", "control.assignment": "proposed",
             "control.flight_level": "density", "air.flight_levels": 2}),
    ("trajectory", {"noise.enabled": True}),  # the summary's noise block too
])
def test_the_baseline_through_the_env_is_the_run(control, overrides):
    over = {**SMALL, **overrides}
    with run(NYC, overrides=over, sumo=False) as done:
        expected = done.summary
    e = parallel_env(NYC, over, control=control)
    play(e, BaselinePolicy(e))
    got = e.unwrapped.summary()
    same_summary(got, expected)
    air = got["air"]
    assert air["passengers_delivered"] == 40 and air["end_reason"] == "all delivered"
    assert air["wait_mean_s"] > 0
    if not overrides:  # greedy flight has encounters to compare (the planners avoid most)
        assert air["los_events"] > 0 and air["nmac_events"] > 0
    if "noise.enabled" in overrides:
        assert got["noise"]["overflights_per_person_mean"] > 0


def test_a_named_trajectory_baseline_is_the_run_with_that_controller():
    expected = run(NYC, overrides={**SMALL, "control.trajectory": "mcts"}, sumo=False).summary
    e = parallel_env(NYC, SMALL)
    play(e, BaselinePolicy(e, "mcts"))
    assert e.summary()["air"] == expected["air"]  # the config names greedy: the env's own
    greedy = run(NYC, overrides=SMALL, sumo=False).summary
    assert greedy["air"]["los_events"] != expected["air"]["los_events"]  # mcts did something


def test_the_same_seed_gives_the_same_episode():
    def episode(seed):
        e = parallel_env(NYC, SMALL, max_steps=120)
        for agent in e.possible_agents:
            e.action_space(agent).seed(7)
        obs, _ = e.reset(seed=seed)
        trace = []
        while e.agents:
            obs, rewards, *_ = e.step({a: e.action_space(a).sample() for a in e.agents})
            trace.append((sorted(rewards.items()), obs["air3"]["own"].tobytes()))
        return trace, e.summary()["air"]

    first, again, other = episode(5), episode(5), episode(6)
    assert first == again
    assert first[1] != other[1]


def test_reset_without_a_seed_starts_a_new_episode_from_the_last_seeds_sequence():
    e = parallel_env(NYC, SMALL, max_steps=3)
    e.reset(seed=11)
    first = e.unwrapped.world.passengers.time_s.copy()
    e.reset()
    second = e.unwrapped.world.passengers.time_s.copy()
    e.reset(seed=11)
    assert np.array_equal(e.unwrapped.world.passengers.time_s, first)
    assert not np.array_equal(first, second)


def test_never_seeded_resets_still_play_new_episodes():
    # the first unseeded episode is the scenario's own (run()'s); the next ones differ
    e = parallel_env(NYC, SMALL, max_steps=3)
    e.reset()
    first = e.unwrapped.world.passengers.time_s.copy()
    assert e.unwrapped.air_run.scenario["seed"] == e.unwrapped.scenario["seed"]
    e.reset()
    assert not np.array_equal(first, e.unwrapped.world.passengers.time_s)


def test_every_agent_has_its_own_space_objects():
    e = parallel_env(NYC, SMALL, max_steps=3)
    a, b = e.possible_agents[:2]
    assert e.action_space(a) is e.action_space(a)  # cached
    assert e.action_space(a) is not e.action_space(b)
    assert e.observation_space(a) is not e.observation_space(b)
    e.action_space(a).seed(1)
    e.action_space(b).seed(2)
    draws_a = [e.action_space(a).sample() for _ in range(20)]
    e.action_space(a).seed(1)
    assert [e.action_space(a).sample() for _ in range(20)] == draws_a  # b did not reseed a
    obs, _ = e.reset(seed=3)
    for _ in range(3):
        for agent, value in obs.items():
            assert e.observation_space(agent).contains(value), agent
        obs, *_ = e.step({agent: e.action_space(agent).sample() for agent in e.agents})


def test_neighbours_are_the_k_nearest_on_the_level_by_brute_force():
    e = parallel_env(NYC, {**SMALL, "air.agents": 30, "air.flight_levels": 2,
                           "control.flight_level": "random"}, neighbours=3)
    obs, _ = e.reset(seed=2)
    for _ in range(40):
        obs, *_ = e.step({a: 0 for a in e.agents})
    w = e.unwrapped.world
    f = w.fleet
    assert f.flying.sum() > 5 and len(set(f.level[f.flying])) == 2
    for a in range(f.n):
        others = [b for b in range(f.n) if b != a and f.flying[b]
                  and (not f.flying[a] or f.level[b] == f.level[a])]
        others.sort(key=lambda b: (np.hypot(f.x[b] - f.x[a], f.y[b] - f.y[a]), b))
        near = obs[f"air{a}"]["neighbours"]
        for k in range(3):
            if k >= len(others):
                assert not near[k].any()
                continue
            b = others[k]
            dx, dy = f.x[b] - f.x[a], f.y[b] - f.y[a]
            h = f.heading[a]
            want = [1.0, (np.cos(h) * dx + np.sin(h) * dy) / ob.SCALE_M,
                    (-np.sin(h) * dx + np.cos(h) * dy) / ob.SCALE_M,
                    np.hypot(dx, dy) / ob.SCALE_M, np.cos(f.heading[b] - h),
                    np.sin(f.heading[b] - h)]
            np.testing.assert_allclose(near[k], want, rtol=1e-5, atol=1e-6)
    # the vertiport queues are the waiting passengers and the aircraft heading there
    waiting = np.bincount(w.passengers.origin[w.passengers.waiting()], minlength=w.m)
    np.testing.assert_allclose(obs["air0"]["vertiports"][:, 3], waiting / ob.QUEUE_SCALE)


def test_discrete_actions_turn_straight_and_land():
    e = parallel_env(NYC, SMALL)
    e.reset(seed=3)
    while e.unwrapped.world.fleet.flying.sum() < 2:
        e.step({a: ob.GREEDY for a in e.agents})
    u = e.unwrapped
    f, p = u.world.fleet, u.world.params
    flying = np.flatnonzero(f.flying)
    assert len(flying) >= 2
    a, b = (f"air{k}" for k in flying[:2])
    heading = f.heading.copy()
    _, _, _, _, infos = e.step({**{x: ob.PLAN for x in e.agents}, a: ob.LEFT, b: ob.RIGHT})
    turn = p.omega_max_rad_s * p.dt_s
    np.testing.assert_allclose(np.angle(np.exp(1j * (f.heading[flying[:2]] - heading[flying[:2]]))),
                               [turn, -turn])
    mask = infos[a]["action_mask"]
    assert mask[ob.PLAN] and mask[ob.LEFT] and not any(mask[list(ob.TAKEOFF)])


def test_an_action_that_does_not_apply_is_the_plan():
    e = parallel_env(NYC, SMALL, max_steps=200)
    e.reset(seed=4)
    plan = parallel_env(NYC, SMALL, max_steps=200)
    plan.reset(seed=4)
    # in the air: LAND (it applies only within d_land, where greedy lands too) and a take-off
    # heading; on the ground: a turn. All of them are the plan here.
    codes = {True: (ob.LAND, ob.TAKEOFF[1]), False: (ob.LEFT, ob.STRAIGHT)}
    k = 0
    while e.agents:
        flying = e.unwrapped.world.fleet.flying
        e.step({x: codes[bool(flying[int(x[3:])])][k % 2] for x in e.agents})
        plan.step({x: ob.PLAN for x in plan.agents})
        k += 1
    assert e.summary()["air"] == plan.summary()["air"]


def test_rewards_are_the_terms_times_their_weights():
    weights = {"delivery": 2.0, "los": -3.0, "nmac": -7.0, "progress": 0.5}
    e = parallel_env(NYC, SMALL, reward_weights=weights)
    obs, _ = e.reset(seed=1)
    sums = dict.fromkeys(weights, 0.0)
    while e.agents:
        obs, rewards, _, _, infos = e.step({a: ob.PLAN for a in e.agents})
        for agent, reward in rewards.items():
            terms = infos[agent]["reward_terms"]
            assert reward == pytest.approx(sum(weights[k] * terms[k] for k in weights))
            for k in weights:
                sums[k] += terms[k]
    air = e.summary()["air"]
    assert sums["delivery"] == air["passengers_delivered"] == 40
    assert sums["los"] == 2 * air["los_events"]  # each encounter penalises both aircraft
    assert sums["nmac"] == 2 * air["nmac_events"]
    assert sums["progress"] > 0


def test_episodes_terminate_when_all_are_delivered_and_truncate_at_the_cap():
    e = parallel_env(NYC, SMALL)
    e.reset(seed=1)
    while e.agents:
        _, _, term, trunc, _ = e.step({a: 0 for a in e.agents})
    assert all(term.values()) and not any(trunc.values())
    with pytest.raises(RuntimeError, match="reset"):
        e.step({})
    capped = parallel_env(NYC, {**SMALL, "demand.time_cap_s": 600.0})
    capped.reset(seed=1)
    steps = 0
    while capped.agents:
        _, _, term, trunc, _ = capped.step({a: 0 for a in capped.agents})
        steps += 1
    assert steps == 60 and all(trunc.values()) and not any(term.values())
    assert capped.summary()["air"]["end_reason"] == "time cap"
    short = parallel_env(NYC, SMALL, max_steps=7)
    short.reset()
    for _ in range(7):
        _, _, term, trunc, _ = short.step({a: 0 for a in short.agents})
    assert all(trunc.values()) and short.agents == []


def test_render_returns_an_rgb_frame_of_the_animation():
    e = parallel_env(NYC, SMALL, render_mode="rgb_array")
    e.reset(seed=1)
    for _ in range(20):
        e.step({a: 0 for a in e.agents})
    frame = e.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 50  # a map, not a blank canvas
    assert parallel_env(NYC, SMALL).render() is None
    e.close()
    e.close()  # safe twice


@pytest.mark.parametrize("kwargs,key", [
    ({"control": "ground"}, "control"),
    ({"render_mode": "human"}, "render_mode"),
    ({"max_steps": 0}, "max_steps"),
    ({"reward_weights": {"speed": 1.0}}, "reward_weights"),
])
def test_bad_arguments_are_one_line_errors(kwargs, key):
    with pytest.raises(InputError, match=key):
        parallel_env(NYC, SMALL, **kwargs)


def test_baseline_names_are_checked():
    e = parallel_env(NYC, SMALL, control="all")
    with pytest.raises(ValueError, match="unknown controller"):
        BaselinePolicy(e, "nope")
    with pytest.raises(ValueError, match="control='trajectory'"):
        BaselinePolicy(e, "mcts")


def test_the_quick_start_of_docs_rl_runs_as_written(project_dir):
    text = (project_dir / "docs" / "rl.md").read_text()
    block = text.split("```python\n", 1)[1].split("```", 1)[0]
    scope = {}
    exec(compile(block, "docs/rl.md", "exec"), scope)
    expected = run(NYC, overrides=scope["small"], sumo=False).summary["air"]
    assert scope["env"].unwrapped.summary()["air"] == expected


def test_an_action_outside_the_space_is_refused():
    e = parallel_env(NYC, SMALL, control="assignment")
    e.reset(seed=1)
    m = e.unwrapped.world.m
    with pytest.raises(ValueError, match="air2"):
        e.step({"air2": m + 1})


def test_with_vertiport_operations_the_baseline_is_still_the_run():
    # pads, stands, holding and batteries (scenarios/nyc-operations): the sim's timed phases
    ops = "scenarios/nyc-operations"
    expected = run(ops, overrides=SMALL, sumo=False).summary
    e = parallel_env(ops, SMALL)
    play(e, BaselinePolicy(e))
    same_summary(e.summary(), expected)
    assert expected["air"]["holdings"] > 0


def test_a_pools_envs_play_different_episodes_unless_seeded_alike():
    from atnp_sumo.env.vector import EnvPool

    pool = EnvPool(NYC, SMALL, n=2, max_steps=2)
    try:
        obs, _ = pool.reset()  # never seeded: the scenario's seed + k
        assert not np.array_equal(obs[0]["air0"]["vertiports"], obs[1]["air0"]["vertiports"])
        one = parallel_env(NYC, SMALL, max_steps=2)
        alone, _ = one.reset()
        assert np.array_equal(obs[0]["air0"]["vertiports"], alone["air0"]["vertiports"])
    finally:
        pool.close()
