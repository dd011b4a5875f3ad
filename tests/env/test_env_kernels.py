"""atnp_sumo.env's compiled per-step work against its numpy references (observations, masks,
action codes, the joint action, reward terms), and the fast paths of the baseline through the
env (its own joint action carried out as decided, skipped observations) against the decoded
path and run()."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pettingzoo")

from atnp_sumo import run  # noqa: E402
from atnp_sumo.air.policy import Actions  # noqa: E402
from atnp_sumo.control.mcts import TAKEOFF_HEADINGS  # noqa: E402
from atnp_sumo.control.trajectory import greedy_actions  # noqa: E402
from atnp_sumo.env import BaselinePolicy, parallel_env  # noqa: E402
from atnp_sumo.env import observe as ob  # noqa: E402
from atnp_sumo.errors import InputError  # noqa: E402

NYC = "scenarios/nyc"
SMALL = {"air.agents": 8, "demand.passengers": 40, "control.flight_level": "single",
         "control.trajectory": "greedy", "control.assignment": "greedy"}
#: two levels, levels drawn at random: neighbours on and off the level
MIXED = {**SMALL, "air.agents": 30, "demand.passengers": 120, "air.flight_levels": 2,
         "control.flight_level": "random"}
WALL = {"wall_time_s", "real_time_factor", "timing_s", "files"}


@pytest.fixture(autouse=True)
def _in_project(project_dir, monkeypatch):
    monkeypatch.chdir(project_dir)


def random_states(overrides, steps, seed=5):
    """The env's world at each decision of a random-play episode (env, then yields)."""
    e = parallel_env(NYC, overrides, max_steps=steps)
    rng = np.random.default_rng(seed)
    e.reset(seed=seed)
    while e.agents:
        yield e.unwrapped
        codes = rng.integers(0, len(ob.TRAJECTORY_ACTIONS), size=len(e.agents))
        e.step(dict(zip(e.agents, codes.tolist(), strict=True)))


def assert_same_blocks(got: dict, want: dict) -> None:
    for key in ob.BLOCKS:
        assert got[key].dtype == want[key].dtype == np.float32, key
        assert got[key].shape == want[key].shape, key
        np.testing.assert_allclose(got[key], want[key], rtol=1e-6, atol=1e-7, err_msg=key)
    # who is a neighbour, and in which slot, exactly
    np.testing.assert_array_equal(got["neighbours"][..., 0], want["neighbours"][..., 0])


@pytest.mark.parametrize("neighbours", [0, 1, 4])
def test_the_compiled_observation_and_masks_are_the_numpy_references(neighbours):
    seen_flying = 0
    for u in random_states(MIXED, 80):
        w = u.world
        blocks, mask = ob.observe(w, neighbours, u.air_run.cap_s)
        assert_same_blocks(blocks, ob.observe_reference(w, neighbours, u.air_run.cap_s))
        np.testing.assert_array_equal(mask, ob.action_masks_reference(w))
        np.testing.assert_array_equal(ob.action_masks(w), ob.action_masks_reference(w))
        seen_flying = max(seen_flying, int(w.fleet.flying.sum()))
    assert seen_flying > 10  # the neighbours were tested with traffic


def test_a_large_fleet_takes_its_neighbours_from_trees(monkeypatch):
    # above BRUTE_FORCE_AGENTS the neighbours come from one tree per level, the rest compiled
    states = random_states(MIXED, 60)
    for _ in range(50):
        u = next(states)
    monkeypatch.setattr(ob, "BRUTE_FORCE_AGENTS", 5)
    w = u.world
    assert w.fleet.flying.sum() > 10
    blocks, _ = ob.observe(w, 3, u.air_run.cap_s)
    assert_same_blocks(blocks, ob.observe_reference(w, 3, u.air_run.cap_s))


def test_ties_in_distance_go_to_the_lower_agent_index():
    u = next(random_states({**SMALL, "air.agents": 6}, 5))
    f = u.world.fleet
    f.grounded_at[:] = -1  # everyone airborne on level 0, agents 1..4 at one distance from 0
    f.level[:] = 0
    f.x[:] = [0.0, 100.0, -100.0, 0.0, 0.0, 5000.0]
    f.y[:] = [0.0, 0.0, 0.0, 100.0, -100.0, 0.0]
    blocks, _ = ob.observe(u.world, 3, u.air_run.cap_s)
    want = ob.observe_reference(u.world, 3, u.air_run.cap_s)
    assert_same_blocks(blocks, want)
    # agent 0 sees 1, 2, 3 (of the four at 100 m): their offsets, in that order
    np.testing.assert_allclose(blocks["neighbours"][0, :, 3], 0.01)
    offsets = blocks["neighbours"][0, :, 1:3] * ob.SCALE_M
    heading = f.heading[0]
    world_offsets = np.array([[100.0, 0.0], [-100.0, 0.0], [0.0, 100.0]])
    c, s = np.cos(heading), np.sin(heading)
    body = np.column_stack([c * world_offsets[:, 0] + s * world_offsets[:, 1],
                            -s * world_offsets[:, 0] + c * world_offsets[:, 1]])
    np.testing.assert_allclose(offsets, body, atol=1e-3)


def some_joint_actions(world, rng):
    """The greedy action and variations of it on the discrete values (and off them)."""
    f, p = world.fleet, world.params
    greedy = greedy_actions(world)
    yield greedy
    for _ in range(6):
        a = Actions(greedy.omega.copy(), greedy.land.copy(), greedy.takeoff.copy(),
                    greedy.takeoff_heading.copy())
        pick = rng.random(f.n) < 0.5
        a.omega[pick] = rng.choice([0.0, p.omega_max_rad_s, -p.omega_max_rad_s, 0.01],
                                   size=pick.sum())
        a.land ^= rng.random(f.n) < 0.3
        a.takeoff ^= rng.random(f.n) < 0.3
        pick = rng.random(f.n) < 0.5
        a.takeoff_heading[pick] = rng.choice([*TAKEOFF_HEADINGS, 0.3], size=pick.sum())
        yield a


def test_the_compiled_action_codes_are_the_numpy_reference():
    rng = np.random.default_rng(7)
    codes_seen = set()
    for u in random_states(MIXED, 60):
        greedy = greedy_actions(u.world)
        for actions in some_joint_actions(u.world, rng):
            got = ob.encode_actions(u.world, actions, greedy)
            np.testing.assert_array_equal(got, ob.encode_actions_reference(u.world, actions,
                                                                           greedy))
            codes_seen.update(got.tolist())
    assert codes_seen == set(range(len(ob.TRAJECTORY_ACTIONS)))  # every rule exercised


def test_the_compiled_joint_action_is_the_numpy_reference():
    rng = np.random.default_rng(8)
    for u in random_states(MIXED, 60):
        w = u.world
        greedy, mask = greedy_actions(w), ob.action_masks_reference(w)
        plan = next(iter(some_joint_actions(w, rng)))
        calls = {"compiled": 0, "reference": 0}

        def planner(kind, plan=plan, calls=calls):
            calls[kind] += 1
            return Actions(plan.omega.copy(), plan.land.copy(), plan.takeoff.copy(),
                           plan.takeoff_heading.copy())

        for choice in (rng.integers(0, 10, w.fleet.n), np.full(w.fleet.n, ob.GREEDY),
                       np.full(w.fleet.n, ob.LEFT)):
            got = ob.joint_action(w, choice, lambda: planner("compiled"), greedy, mask)
            want = ob.joint_action_reference(w, choice, lambda: planner("reference"), greedy,
                                             mask)
            for field in ("omega", "land", "takeoff", "takeoff_heading"):
                np.testing.assert_array_equal(getattr(got, field), getattr(want, field))
        assert calls["compiled"] == calls["reference"]  # the plan asked for alike


def test_reward_terms_are_the_step_counted_by_hand():
    e = parallel_env(NYC, {**SMALL, "air.agents": 20, "demand.passengers": 100})
    rng = np.random.default_rng(3)
    e.reset(seed=3)
    u = e.unwrapped
    counted = {"los": 0, "progress": 0}
    while e.agents:
        f, w = u.world.fleet, u.world
        target, x0, y0 = f.target.copy(), f.x.copy(), f.y.copy()
        codes = rng.integers(0, 10, size=len(e.agents))
        _, rewards, _, _, infos = e.step(dict(zip(e.agents, codes.tolist(), strict=True)))
        t = np.maximum(target, 0)
        before = np.hypot(w.vertiport_x[t] - x0, w.vertiport_y[t] - y0)
        after = np.hypot(w.vertiport_x[t] - f.x, w.vertiport_y[t] - f.y)
        progress = np.where(target >= 0, (before - after) / w.params.step_m, 0.0)
        got = np.array([infos[a]["reward_terms"]["progress"] for a in u.possible_agents])
        np.testing.assert_allclose(got, progress, rtol=1e-12, atol=1e-12)
        counted["progress"] += int((progress != 0).sum())
        counted["los"] += sum(infos[a]["reward_terms"]["los"] for a in u.possible_agents)
    assert counted["progress"] > 100
    assert counted["los"] == 2 * e.unwrapped.summary()["air"]["los_events"] > 0


def baseline_summary(overrides, control="trajectory", how="offered"):
    e = parallel_env(NYC, overrides, control=control)
    policy = BaselinePolicy(e, skip_observations=how == "skip")
    obs, _ = e.reset()
    while e.agents:
        actions = policy(obs)
        if how == "decoded":  # a copy: the env decodes the codes instead
            actions = dict(actions)
        obs, _, _, _, infos = e.step(actions)
        if how == "skip":
            assert set(obs) == set(e.possible_agents)
            assert all(value is None for value in obs.values())
            assert all("action_mask" in info for info in infos.values())
        else:
            assert all(isinstance(value, dict) for value in obs.values())
    return e.unwrapped.summary()


@pytest.mark.parametrize("control,overrides", [
    ("trajectory", {}),
    ("trajectory", {"control.trajectory": "mcts", "control.assignment": "proposed"}),
    ("all", {"control.trajectory": "mcts", "control.assignment": "proposed"}),
])
def test_the_baselines_fast_paths_are_the_run(control, overrides):
    over = {**SMALL, **overrides}
    with run(NYC, overrides=over, sumo=False) as done:
        expected = done.summary
    for how in ("offered", "decoded", "skip"):
        got = baseline_summary(over, control, how)
        for key in set(expected) - WALL:
            assert got[key] == expected[key], (how, key)


def baseline_until_two_fly():
    """A baseline episode played until two agents fly: ``(env, policy, obs, a)``, ``a`` the
    first of them."""
    e = parallel_env(NYC, SMALL)
    policy = BaselinePolicy(e)
    obs, _ = e.reset(seed=3)
    fleet = e.unwrapped.world.fleet
    while fleet.flying.sum() < 2:
        obs, *_ = e.step(policy(obs))
    return e, policy, obs, int(np.flatnonzero(fleet.flying)[0])


def assert_left_turn_carried_out(e, actions, a):
    """``e.step(actions)`` turns agent ``a`` left at the full rate for one step."""
    f, p = e.unwrapped.world.fleet, e.unwrapped.world.params
    heading = f.heading[a]
    e.step(actions)
    turned = np.angle(np.exp(1j * (f.heading[a] - heading)))
    assert turned == pytest.approx(p.omega_max_rad_s * p.dt_s)


def test_a_changed_baseline_action_is_carried_out_as_changed():
    e, policy, obs, a = baseline_until_two_fly()
    actions = policy(obs)
    actions[f"air{a}"] = ob.LEFT  # the same dict, changed after the policy offered it
    assert_left_turn_carried_out(e, actions, a)


def test_observations_are_fresh_arrays_each_step():
    e = parallel_env(NYC, SMALL)
    obs, _ = e.reset(seed=2)
    for _ in range(30):
        obs, *_ = e.step({a: ob.GREEDY for a in e.agents})
    obs, *_, infos = e.step({a: ob.GREEDY for a in e.agents})
    kept = {key: value.copy() for key, value in obs["air0"].items()}
    held = obs["air0"]
    kept_masks = {a: info["action_mask"].copy() for a, info in infos.items()}
    held_masks = {a: info["action_mask"] for a, info in infos.items()}
    changed = 0
    for _ in range(20):  # twenty more decisions: some agents' masks change meanwhile
        obs, *_, infos = e.step({a: ob.GREEDY for a in e.agents})
        changed += sum(not np.array_equal(info["action_mask"], kept_masks[a])
                       for a, info in infos.items())
    # the observations and the masks moved on; the kept ones must not have
    assert changed
    assert not np.array_equal(obs["air0"]["own"], kept["own"])  # (its time, at least)
    for key, value in kept.items():
        np.testing.assert_array_equal(held[key], value)
    for agent, mask in kept_masks.items():
        np.testing.assert_array_equal(held_masks[agent], mask)


def test_door_to_door_scenarios_are_refused_in_one_line():
    with pytest.raises(InputError, match="demand.trips") as refused:
        parallel_env(NYC, {**SMALL, "demand.trips": "door-to-door"})
    assert "\n" not in str(refused.value)
    assert "SUMO" in str(refused.value)  # it says why


class _HalfTurns:
    """A trajectory controller whose turns no action code names (half the greedy turn rate):
    its actions encode as PLAN, which only its own plan says."""

    def plan(self, world):
        actions = greedy_actions(world)
        actions.omega *= 0.5
        return actions


def test_a_named_baseline_is_the_same_episode_offered_or_copied():
    # the policy plans with a controller other than the scenario's (greedy): PLAN codes must
    # mean the policy's plan whether the env gets the policy's dict or a deep copy of it
    import copy

    def episode(copied: bool) -> dict:
        e = parallel_env(NYC, SMALL, max_steps=300)
        policy = BaselinePolicy(e, "mcts")
        policy._trajectory = _HalfTurns()
        obs, _ = e.reset(seed=5)
        planned = 0
        while e.agents:
            actions = policy(obs)
            planned += sum(code == ob.PLAN for code in actions.values())
            obs, *_ = e.step(copy.deepcopy(actions) if copied else actions)
        assert planned > 100  # the plan is what is carried out
        return e.unwrapped.summary()

    offered, copied = episode(False), episode(True)
    for key in set(offered) - WALL:
        assert offered[key] == copied[key], key


def test_a_numpy_value_changed_in_place_after_the_offer_is_carried_out_as_changed():
    e, policy, obs, a = baseline_until_two_fly()
    joint = policy._trajectory_decision()[1]
    actions = {agent: np.array(code) for agent, code in policy(obs).items()}
    e.unwrapped.offer(actions, joint)  # numpy values, offered as they are
    actions[f"air{a}"][...] = ob.LEFT  # changed in place: the same dict, the same array
    assert_left_turn_carried_out(e, actions, a)


def test_an_info_mask_changed_in_place_does_not_change_how_the_env_decodes():
    def heading_after(zero_masks: bool) -> tuple[float, int]:
        e = parallel_env(NYC, SMALL)
        obs, infos = e.reset(seed=3)
        u = e.unwrapped
        while u.world.fleet.flying.sum() < 2:
            obs, *_, infos = e.step({a: ob.GREEDY for a in e.agents})
        a = int(np.flatnonzero(u.world.fleet.flying)[0])
        if zero_masks:  # a caller's own masking, in place: only PLAN left for everyone
            for info in infos.values():
                info["action_mask"][1:] = 0
        e.step({agent: ob.LEFT if agent == f"air{a}" else ob.GREEDY for agent in e.agents})
        return float(u.world.fleet.heading[a]), a

    (kept, a), (zeroed, b) = heading_after(False), heading_after(True)
    assert a == b
    assert zeroed == kept  # LEFT applied both times (the env's own masks)
