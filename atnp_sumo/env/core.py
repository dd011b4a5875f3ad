"""The PettingZoo ParallelEnv over one air-taxi run (see docs/rl.md).

The env is the run: :func:`atnp_sumo.runs.pipeline.prepare` builds the map, the demand and the
controllers from the scenario's one generator exactly as ``run()`` does, and each env step is one
:class:`~atnp_sumo.air.sim.AirTaxiSim` step, split at the decision the agents take
(:meth:`~atnp_sumo.air.sim.AirTaxiSim.assign`'s override for the assignment, the joint action
handed to :meth:`~atnp_sumo.air.sim.AirTaxiSim.finish` for the trajectory).
"""

from __future__ import annotations

import copy
import functools
import tempfile
import time
from collections.abc import Mapping
from itertools import repeat
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from atnp_sumo.air.policy import Actions
from atnp_sumo.air.world import AirWorld
from atnp_sumo.config import Scenario
from atnp_sumo.control.mcts import R_LAND, R_LOS, R_NMAC
from atnp_sumo.control.trajectory import GreedyTrajectory, greedy_actions
from atnp_sumo.env import observe as obs_mod
from atnp_sumo.env.observe_kernel import reward_terms
from atnp_sumo.errors import InputError

CONTROLS = ("trajectory", "assignment", "all")
#: the reward's terms and their default weights (the MCTS planner's constants, see
#: atnp_sumo.control.mcts): per passenger delivered, per LOS and per NMAC encounter the agent
#: is in, and per step length (v dt) of progress towards its target
REWARD_WEIGHTS = {"delivery": R_LAND, "los": R_LOS, "nmac": R_NMAC, "progress": 1.0}
assert tuple(REWARD_WEIGHTS) == ("delivery", "los", "nmac", "progress")  # as _infos spells them
NEIGHBOURS = 4


class AirTaxiParallelEnv(ParallelEnv):
    """The air taxis of one scenario as agents ``air0``, ``air1``, ... (see docs/rl.md)."""

    metadata = {"render_modes": ["rgb_array"], "name": "atnp_sumo_air_taxis_v0",
                "is_parallelizable": True}

    def __init__(self, scenario: Scenario | str, overrides: Mapping[str, Any] | None = None, *,
                 sumo: bool = False, control: str = "trajectory", render_mode: str | None = None,
                 max_steps: int | None = None, neighbours: int = NEIGHBOURS,
                 reward_weights: Mapping[str, float] | None = None):
        from atnp_sumo.api import check_controllers, load_scenario

        if control not in CONTROLS:
            raise InputError(f"unknown control (expected one of {', '.join(CONTROLS)})",
                             key="control", value=control)
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise InputError("unknown render mode (expected rgb_array or None)",
                             key="render_mode", value=render_mode)
        if max_steps is not None and not (isinstance(max_steps, int) and max_steps > 0):
            raise InputError("must be a whole number > 0 or None", key="max_steps",
                             value=max_steps)
        if not (isinstance(neighbours, int) and neighbours >= 0):
            raise InputError("must be a whole number >= 0", key="neighbours", value=neighbours)
        weights = dict(REWARD_WEIGHTS)
        for key, value in (reward_weights or {}).items():
            if key not in REWARD_WEIGHTS:
                raise InputError(f"unknown reward term (expected {', '.join(REWARD_WEIGHTS)})",
                                 key="reward_weights", value=key)
            weights[key] = float(value)
        if not isinstance(scenario, Scenario):
            scenario = load_scenario(scenario)
        if overrides:
            scenario = scenario.with_overrides(dict(overrides), origin="overrides")
        check_controllers(scenario)
        if scenario["demand.trips"] == "door-to-door":
            raise InputError("door-to-door trips are not available in the RL environment: the "
                             "travellers' ground legs are SUMO persons, whose arrivals the env's "
                             "ground side does not follow (use run(), or demand.trips = "
                             "vertiport)",
                             file=scenario.source, key="demand.trips", value="door-to-door")
        if not sumo:
            scenario = scenario.with_overrides({"mode": "air"}, origin="sumo=False")
        elif scenario["mode"] == "ground":
            raise InputError("needs the air fleet (mode air or both)", file=scenario.source,
                             key="mode", value="ground")
        self.scenario = scenario
        self.sumo = sumo
        self.control = control
        self.render_mode = render_mode
        self.max_steps = max_steps
        self.neighbours = neighbours
        self.reward_weights = weights
        self._seed = scenario["seed"]
        # unseeded resets after the first draw their seeds from the scenario's seed, so an
        # unseeded training loop sees new episodes (the first is the scenario's own: run()'s)
        self._reseed = np.random.default_rng(self._seed)
        self._episodes = 0
        self._ground = None
        self._renderer = None
        self._build(self._seed)  # the spaces need the fleet and the map
        n, m = scenario["air.agents"], len(self.prepared.table)
        self.possible_agents = list(self.air_run.agent_ids)
        self.agents = []
        # one space object per agent, cached: seeding one agent's space (PettingZoo's seed
        # test seeds agent i with 42 + i) must not reseed another's
        self._observation_spaces = {a: self._make_observation_space(m)
                                    for a in self.possible_agents}
        actions = len(obs_mod.TRAJECTORY_ACTIONS)

        def action_space():
            return {"trajectory": lambda: spaces.Discrete(actions),
                    "assignment": lambda: spaces.Discrete(m + 1),
                    "all": lambda: spaces.MultiDiscrete([m + 1, actions])}[control]()

        self._action_spaces = {a: action_space() for a in self.possible_agents}
        self._n = n

    # -- spaces -----------------------------------------------------------------------------

    def _make_observation_space(self, m: int) -> spaces.Dict:
        inf = np.inf
        own_low = np.array([0, 0, -1, -1, 0], np.float32)
        own_high = np.array([1, 1, 1, 1, inf], np.float32)
        target_low = np.array([0, -inf, -inf, 0, 0], np.float32)
        target_high = np.array([1, inf, inf, inf, 1], np.float32)
        near_low = np.tile(np.array([0, -inf, -inf, 0, -1, -1], np.float32),
                           (self.neighbours, 1))
        near_high = np.tile(np.array([1, inf, inf, inf, 1, 1], np.float32), (self.neighbours, 1))
        port_low = np.tile(np.array([-inf, -inf, 0, 0, 0], np.float32), (m, 1))
        port_high = np.full((m, 5), inf, np.float32)
        return spaces.Dict({
            "own": spaces.Box(own_low, own_high, dtype=np.float32),
            "target": spaces.Box(target_low, target_high, dtype=np.float32),
            "passenger": spaces.Box(np.zeros(3, np.float32),
                                    np.array([1, 1, inf], np.float32), dtype=np.float32),
            "neighbours": spaces.Box(near_low, near_high, dtype=np.float32),
            "vertiports": spaces.Box(port_low, port_high, dtype=np.float32),
        })

    def observation_space(self, agent: str) -> spaces.Dict:
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        return self._action_spaces[agent]

    # -- the run ----------------------------------------------------------------------------

    def _build(self, seed: int) -> None:
        from atnp_sumo.runs.pipeline import prepare

        self.close_ground()
        scenario = self.scenario.with_overrides({"seed": int(seed)}, origin="reset(seed)")
        self.prepared = prepare(scenario, sumo=self.sumo)
        self.air_run = self.prepared.air_run
        self.world: AirWorld = self.air_run.world
        self.sim = self.air_run.sim
        self._steps = 0
        self._fresh = True  # nothing simulated yet: reset() may use it as it is
        self._wall_s = 0.0
        self._encounters: list[tuple[float, str, float, float]] = []
        self._held = np.empty(0, np.int64)  # held on the ground at the last step (render)
        self._decision: dict | None = None  # what is computed once per decision (greedy, masks)
        self._offered = None  # a BaselinePolicy's actions of this decision (see offer())
        self._noise = None
        if scenario["noise.enabled"]:  # the summary's noise block, as a run records it
            from atnp_sumo.runs.noise import NoiseRecorder

            self._noise = NoiseRecorder(self.air_run, Path(tempfile.gettempdir()))

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._seed = int(seed)
            self._reseed = np.random.default_rng(self._seed)
        elif self._episodes:  # a new episode from the last seed's sequence
            self._seed = int(self._reseed.integers(2**31 - 1))
        self._episodes += 1
        if not self._fresh or seed is not None:
            self._build(self._seed)
        if self.sumo and self._ground is None:  # SUMO starts with the episode, not before
            from atnp_sumo.env.ground import GroundSide

            self._ground = GroundSide(self.prepared)
        self.agents = list(self.possible_agents)
        self._start = time.perf_counter()
        self._decide_next()
        observations = self._observations()
        return observations, self._infos()

    def _decide_next(self) -> None:
        """Advance the simulator to where the agents decide: after the assignment for
        trajectory control, before it otherwise."""
        self._fresh = False
        self._decision = None
        self.sim.begin()
        if self.control == "trajectory":
            self.sim.assign()

    def step(self, actions: Mapping[str, Any]):
        if not self.agents:
            raise RuntimeError("step() after the episode ended: call reset()")
        start = time.perf_counter()
        w, f = self.world, self.world.fleet
        offered, self._offered = self._offered, None
        joint, observe, plan = None, True, self._plan
        if offered is not None and offered[2] == self._steps:
            if offered[3] is not None:
                # a policy offered its decision for this step: PLAN codes mean its plan, so that
                # a copy of its dict (decoded) and the dict itself (below) are the same step
                plan = functools.partial(_copy_actions, offered[3])
            if offered[0] is actions and _same_actions(actions, offered[1]):
                # a BaselinePolicy's own actions, unchanged: the joint action they encode, as
                # it decided it (decoding the codes with its plan gives the same arrays:
                # tests/env/test_env_kernels.py)
                joint, observe = offered[3], offered[4]
        codes = self._codes(actions) if joint is None else None
        if codes is not None and self.control != "trajectory":
            self.sim.assign(override=functools.partial(_override_targets,
                                                       choice=codes[:, 0]))
        if codes is not None:
            trajectory = codes[:, -1] if self.control != "assignment" else None
        # where each aircraft was and where it was heading: its progress is the reward's
        start_state = (f.target.copy(), f.x.copy(), f.y.copy())
        if joint is not None:
            pass
        elif trajectory is None:
            joint = self.sim.plan()
        else:
            if self.control == "all":  # the assignment just changed the targets
                self._decision = None
            joint = obs_mod.joint_action(w, trajectory, plan, self.greedy(),
                                         self._trajectory_masks())
        report = self.air_run.record(self.sim.finish(joint))
        self._held = report.held
        self._steps += 1
        rewards, terms = self._rewards(report, *start_state)
        if self._ground is not None:
            self._ground.follow(self.air_run)
        terminated = self.sim.finished
        # (air_run.done is finished or the time cap: finished is known already)
        truncated = not terminated and (self.world.t >= self.air_run.cap_s or (
            self.max_steps is not None and self._steps >= self.max_steps))
        if not (terminated or truncated):
            self._decide_next()
        else:
            self._decision = None  # the end: no decision (the masks below are the last state's)
        observations = (self._observations() if observe
                        else dict.fromkeys(self.possible_agents))
        infos = self._infos(terms)
        agents = self.agents
        terminations = dict.fromkeys(agents, terminated)
        truncations = dict.fromkeys(agents, truncated)
        if terminated or truncated:
            self.agents = []
        if (terminated or truncated) and self._ground is not None:
            self._ground.finish(self.air_run)
        self._wall_s += time.perf_counter() - start
        return observations, rewards, terminations, truncations, infos

    def _codes(self, actions: Mapping[str, Any]) -> np.ndarray:
        width = 2 if self.control == "all" else 1
        if not self._index.keys() >= actions.keys():
            unknown = set(actions) - self._index.keys()
            raise ValueError(f"no agent {sorted(unknown)[0]!r} in this env")
        idle = (0,) * width if width > 1 else 0  # an agent left out: the plan
        codes = None
        if width == 1:
            try:  # the usual case, one whole number per agent, without a list in between
                codes = np.fromiter(map(actions.get, self.possible_agents, repeat(idle)),
                                    np.int64, self._n).reshape(self._n, 1)
            except (TypeError, ValueError):
                codes = None
        if codes is None:
            codes = np.asarray([actions.get(agent, idle) for agent in self.possible_agents],
                               dtype=np.int64).reshape(self._n, width)
        high = self._action_high
        if codes.min() < 0 or (codes.max(axis=0) >= high).any():
            a = int(np.flatnonzero(((codes < 0) | (codes >= high)).any(axis=1))[0])
            space = self._action_spaces[self.possible_agents[a]]
            raise ValueError(f"action {codes[a].tolist()} of {self.possible_agents[a]} is not "
                             f"in its action space {space}")
        return codes

    @functools.cached_property
    def _action_high(self) -> np.ndarray:
        """One past the largest code of each action component (every agent's space has one
        shape)."""
        space = self._action_spaces[self.possible_agents[0]]
        return np.asarray(space.nvec if isinstance(space, spaces.MultiDiscrete) else [space.n])

    def offer(self, actions: dict, joint: Actions | None = None, *, observe: bool = True
              ) -> None:
        """Called by a policy that decides from the world (:class:`~atnp_sumo.env.baseline.
        BaselinePolicy`) with the actions it returns: if the next :meth:`step` gets this very
        ``actions`` dict, unchanged, for every agent, it carries out ``joint`` (the joint
        trajectory action the codes encode exactly, ``control="trajectory"``) without decoding
        the codes, and with ``observe`` False it returns None as every agent's observation
        (the policy does not read them; the infos, rewards and ends are as always). Any other
        dict given to that step (a copy, a changed one) is decoded with ``joint`` as the plan
        the PLAN codes follow, so a copy of the policy's dict is the same step as the dict."""
        if len(actions) == self._n:
            if self.control != "trajectory":
                joint = None
            if set(map(type, actions.values())) <= {int}:
                # plain ints (a BaselinePolicy's trajectory codes): a shallow copy is the
                # snapshot, and the step compares by == (in C) whether they are unchanged
                snapshot = dict(actions)
            else:  # the values as they are now (a numpy value changed in place is a change)
                snapshot = {agent: value if isinstance(value, int | tuple)
                            else copy.deepcopy(value) for agent, value in actions.items()}
            self._offered = (actions, snapshot, self._steps, joint, observe)

    @functools.cached_property
    def _index(self) -> dict[str, int]:
        return {agent: a for a, agent in enumerate(self.possible_agents)}

    def _rewards(self, report, target: np.ndarray, x0: np.ndarray, y0: np.ndarray):
        """(rewards per agent, the terms (n, 4) in REWARD_WEIGHTS' order) of the step that
        started with the aircraft at ``x0, y0`` heading for ``target``."""
        w, f = self.world, self.world.fleet
        los, nmac = report.events["los"], report.events["nmac"]
        if self.render_mode is not None:  # the frames mark the encounters
            for kind, e in (("los", los), ("nmac", nmac)):
                for t, x, y in zip(e.t.tolist(), e.x.tolist(), e.y.tolist(), strict=True):
                    self._encounters.append((t, kind, x, y))
        terms = np.empty((self._n, len(REWARD_WEIGHTS)))
        total = np.empty(self._n)
        as_int = functools.partial(np.asarray, dtype=np.int64)
        reward_terms(target, x0, y0, f.x, f.y, w.vertiport_x, w.vertiport_y,
                     float(w.params.step_m), as_int(w.passengers.agent[report.delivered]),
                     as_int(los.i), as_int(los.j), as_int(nmac.i), as_int(nmac.j),
                     self._weights, terms, total)
        return dict(zip(self.possible_agents, total.tolist(), strict=True)), terms

    @functools.cached_property
    def _weights(self) -> np.ndarray:
        return np.array([self.reward_weights[key] for key in REWARD_WEIGHTS], np.float64)

    def _observations(self) -> dict[str, dict[str, np.ndarray]]:
        """Every agent's observation, fresh arrays each step (a caller may keep them); the
        trajectory masks of the same pass serve this decision's infos and actions."""
        blocks, mask = obs_mod.observe(self.world, self.neighbours, self.air_run.cap_s)
        if self._decision is None:
            self._decision = {}
        self._decision["mask"] = mask
        own, target, passenger, near, ports = (blocks[key] for key in obs_mod.BLOCKS)
        return {agent: {"own": o, "target": t, "passenger": p, "neighbours": k, "vertiports": v}
                for agent, o, t, p, k, v in zip(self.possible_agents, own, target, passenger,
                                                near, ports, strict=True)}

    def _infos(self, terms: np.ndarray | None = None) -> dict[str, dict]:
        masks = self._action_masks()
        if terms is None:
            return {agent: {"action_mask": mask}
                    for agent, mask in zip(self.possible_agents, masks, strict=True)}
        # (REWARD_WEIGHTS' keys, spelled out: a literal dict per agent is the cheap one)
        return {agent: {"action_mask": mask, "reward_terms": {
                    "delivery": delivery, "los": los, "nmac": nmac, "progress": progress}}
                for agent, mask, (delivery, los, nmac, progress)
                in zip(self.possible_agents, masks, terms.tolist(), strict=True)}

    def _plan(self):
        """The scenario controller's joint action; for the greedy one, the greedy action this
        decision has computed already (the same arrays: greedy_actions is deterministic)."""
        if type(self.sim.trajectory) is GreedyTrajectory:
            g = self.greedy()
            return Actions(g.omega.copy(), g.land.copy(), g.takeoff.copy(),
                           g.takeoff_heading.copy())
        return self.sim.plan()

    def greedy(self):
        """The greedy joint action at the decision in hand (computed once per decision)."""
        if self._decision is None:
            self._decision = {}
        if "greedy" not in self._decision:
            self._decision["greedy"] = greedy_actions(self.world)
        return self._decision["greedy"]

    def _trajectory_masks(self) -> np.ndarray:
        if self._decision is None:
            self._decision = {}
        if "mask" not in self._decision:
            self._decision["mask"] = obs_mod.action_masks(self.world)
        return self._decision["mask"]

    def _action_masks(self) -> np.ndarray | list:
        """Per agent, the mask ``action_space.sample(mask)`` takes: 1 where an action applies
        (an assignment to any vertiport for an aircraft with no passenger on board)."""
        # a copy: the env decodes this decision's actions with the masks, which a caller
        # changing an info's mask in place must not change
        trajectory = self._trajectory_masks().copy()
        if self.control == "trajectory":
            return trajectory  # its rows, one per agent
        f = self.world.fleet
        assignment = np.zeros((f.n, self.world.m + 1), np.int8)
        assignment[:, 0] = 1
        assignment[f.passenger < 0, 1:] = 1
        if self.control == "assignment":
            return list(assignment)
        return list(zip(assignment, trajectory, strict=True))

    # -- what the run left --------------------------------------------------------------------

    def summary(self) -> dict:
        """The summary ``run()`` returns for the same scenario and seed (summary.json's dict):
        the same keys and values, but for the wall-clock figures (``wall_time_s``,
        ``real_time_factor``, ``timing_s``) and ``files`` (the env writes only SUMO's files,
        into a temporary folder, with ``sumo=True``)."""
        from atnp_sumo.output.summary import to_json_value
        from atnp_sumo.runs.summary import run_summary

        run = self.air_run
        wall = self._wall_s
        timing = {"wall_s": wall, "air_s": wall, "sumo_s": 0.0, "air_steps": self.sim.steps,
                  "end_time_s": run.t,
                  "phases_s": {k: round(v, 6) for k, v in run.phase_s.items()}}
        extra = {"mode": self.scenario["mode"], "timing_s": timing}
        written: list[str] = []
        if self._ground is not None:
            extra.update(self._ground.summary_extra(run, timing))
            written = self._ground.written()
        else:
            extra["sumo"] = False
        extra["sumo_started"] = self._ground is not None  # as run() says whether SUMO ran
        if self._noise is not None:  # the block alone: the env writes no noise-exposure.csv
            from atnp_sumo.runs.noise import noise_summary

            extra["noise"] = noise_summary(self._noise.cells(), self._noise.exposure)
        # as summary.json holds it (and run() returns it): plain JSON values, floats rounded
        return to_json_value(run_summary(run, written, interrupted=False, wall_time_s=wall,
                                         extra=extra))

    def render(self):
        if self.render_mode is None:
            return None
        if self._renderer is None:
            from atnp_sumo.env.render import FrameRenderer

            self._renderer = FrameRenderer(self.scenario, self.prepared.table)
        return self._renderer.frame(self.air_run, self._encounters, self._held)

    def close_ground(self) -> None:
        if self._ground is not None:
            self._ground.close()
            self._ground = None

    def close(self) -> None:
        """Safe to call twice: stops SUMO (sumo=True) and frees the renderer's figure."""
        self.close_ground()
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def _override_targets(world: AirWorld, choice: np.ndarray) -> None:
    """The agents' assignment actions over the controller's: code k > 0 sends an agent with no
    passenger on board to vertiport k - 1, and drops the passenger it had claimed (if any)."""
    f, pax = world.fleet, world.passengers
    chosen = np.flatnonzero((choice > 0) & (f.passenger < 0))
    if not len(chosen):
        return
    claimed = chosen[f.assigned[chosen] >= 0]
    pax.agent[f.assigned[claimed]] = -1
    f.assigned[claimed] = -1
    f.target[chosen] = choice[chosen] - 1


def parallel_env(scenario: Scenario | str, overrides: Mapping[str, Any] | None = None, *,
                 sumo: bool = False, control: str = "trajectory",
                 render_mode: str | None = None, max_steps: int | None = None,
                 **options) -> AirTaxiParallelEnv:
    """The PettingZoo ParallelEnv of ``scenario`` (a :class:`Scenario` or its folder), with
    ``overrides`` as ``run()`` takes them; ``options``: ``neighbours`` (K, default 4) and
    ``reward_weights`` (a dict over :data:`REWARD_WEIGHTS`' keys). See docs/rl.md."""
    return AirTaxiParallelEnv(scenario, overrides, sumo=sumo, control=control,
                              render_mode=render_mode, max_steps=max_steps, **options)


def env(scenario: Scenario | str, overrides: Mapping[str, Any] | None = None, **kwargs):
    """The AEC form, through PettingZoo's own conversion of :func:`parallel_env`."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(parallel_env(scenario, overrides, **kwargs))


def _copy_actions(actions: Actions) -> Actions:
    """A joint action of its own (a step changes the one it carries out in place)."""
    return Actions(actions.omega.copy(), actions.land.copy(), actions.takeoff.copy(),
                   actions.takeoff_heading.copy())


def _same_actions(actions: Mapping[str, Any], snapshot: Mapping[str, Any]) -> bool:
    """Whether ``actions`` hold the values of ``snapshot``, compared by content (an array
    against an int or a tuple too)."""
    if actions.keys() != snapshot.keys():
        return False
    if set(map(type, actions.values())) <= {int} and set(map(type, snapshot.values())) <= {int}:
        return actions == snapshot  # ints both sides: == is their content
    for agent, value in snapshot.items():
        given = actions[agent]
        if type(given) is type(value) and isinstance(value, int | tuple):
            if given != value:
                return False
        elif not np.array_equal(given, value):
            return False
    return True
