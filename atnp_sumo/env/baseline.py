"""The paper's controllers as policies of the env: ``BaselinePolicy(env, name)(observations)``.

A baseline reads the env's world (the observations are not enough for a planner such as MCTS,
which rolls the whole neighbourhood forward), asks the controller for its decision and writes
it as the env's action codes (:func:`atnp_sumo.env.observe.encode_actions`), so that the env
carries it out exactly. Driven through the env, ``BaselinePolicy(env)`` (the scenario's own
controllers) is the run: the same deliveries, LOS/NMAC and waits as ``run()`` for the same
scenario and seed (``tests/env/test_env.py``).
"""

from __future__ import annotations

import copy
from collections.abc import Mapping

import numpy as np

from atnp_sumo.air.policy import Actions
from atnp_sumo.control.registry import ASSIGNMENT, TRAJECTORY
from atnp_sumo.control.trajectory import GreedyTrajectory
from atnp_sumo.env.observe import PLAN, encode_actions


class BaselinePolicy:
    """Maps the env's observations to actions with the scenario's own controllers (``name``
    None), or with named ones: a trajectory controller (``"greedy"``, ``"mcts"``) for
    ``control="trajectory"``, an assignment controller (``"greedy"``, ``"first-dispatch"``,
    ``"proposed"``) for ``control="assignment"``, or a dict ``{"assignment": ...,
    "trajectory": ...}``.

    Exact reproduction of ``run()`` holds for the scenario's own controllers in every control
    mode, and for a named trajectory controller with ``control="trajectory"`` (against the
    run with ``control.trajectory`` set to it). A named assignment controller other than the
    scenario's only sends each aircraft where that controller would (an assignment action is a
    vertiport), without its exclusive claims on passengers; with ``control="all"`` the
    trajectory part must be the scenario's own controller (its decision follows the step's
    assignment, which the observation precedes).

    The env carries out the policy's actions as it decided them, without decoding the codes
    (:meth:`AirTaxiParallelEnv.offer <atnp_sumo.env.core.AirTaxiParallelEnv.offer>`), when it
    gets the dict the policy returned, unchanged. ``skip_observations=True``: the steps this
    policy drives return None as every agent's observation (a baseline reads the world, not
    the observations; the rewards, infos and ends are as always): the baseline at the run's
    speed.
    """

    def __init__(self, env, name: str | Mapping[str, str] | None = None, *,
                 skip_observations: bool = False):
        self.env = env.unwrapped
        self.skip_observations = skip_observations
        scenario = self.env.scenario
        control = self.env.control
        if isinstance(name, Mapping):
            names = dict(name)
            unknown = sorted(set(names) - {"assignment", "trajectory"})
            if unknown:
                raise ValueError(f"unknown phase {unknown[0]!r} (expected assignment or "
                                 "trajectory)")
        elif name is None:
            names = {}
        else:
            names = {phase: name for phase, table in (("assignment", ASSIGNMENT),
                                                      ("trajectory", TRAJECTORY))
                     if name in table}
            if not names:
                raise ValueError(f"unknown controller {name!r} (expected one of "
                                 f"{', '.join(sorted({*ASSIGNMENT, *TRAJECTORY}))})")
        for phase, table in (("assignment", ASSIGNMENT), ("trajectory", TRAJECTORY)):
            if phase in names and names[phase] not in table:
                raise ValueError(f"unknown {phase} controller {names[phase]!r} (expected one "
                                 f"of {', '.join(table)})")
        own = {phase: scenario[f"control.{phase}"] for phase in ("assignment", "trajectory")}
        self.names = {**own, **names}
        self.own = {phase: self.names[phase] == own[phase] for phase in own}
        if control == "all" and not self.own["trajectory"]:
            raise ValueError("with control='all' the trajectory baseline is the scenario's own "
                             f"({own['trajectory']}); use control='trajectory' for "
                             f"{self.names['trajectory']!r}")
        settings = dict(scenario.values["control"])
        rng = np.random.default_rng(scenario["seed"])  # the named controllers draw nothing
        self._trajectory = None
        if control == "trajectory" and not self.own["trajectory"]:
            self._trajectory = TRAJECTORY[self.names["trajectory"]](settings, rng)
        self._assignment = None
        if control != "trajectory" and not self.own["assignment"]:
            self._assignment = ASSIGNMENT[self.names["assignment"]](settings, rng)
        self.name = name

    def __call__(self, observations: Mapping) -> dict:
        """The actions of the env's live agents (``observations``' keys)."""
        env = self.env
        if env.control == "trajectory":
            codes, joint = self._trajectory_decision()
            actions = self._as_dict(codes.tolist(), observations)
            # the env carries out this decision as it is, if it gets these actions unchanged
            env.offer(actions, joint, observe=not self.skip_observations)
            return actions
        values = self.codes().tolist()
        if env.control == "all":
            values = [tuple(row) for row in values]
        actions = self._as_dict(values, observations)
        env.offer(actions, observe=not self.skip_observations)
        return actions

    act = __call__

    def _as_dict(self, values: list, observations: Mapping) -> dict:
        """``values`` (one per agent of the fleet) for the agents ``observations`` names."""
        env = self.env
        if observations.keys() == env._index.keys():  # every agent (the env's own dicts)
            return dict(zip(env.possible_agents, values, strict=True))
        index = env._index
        return {agent: values[index[agent]] for agent in observations}

    def codes(self) -> np.ndarray:
        """The action codes of every agent, as an array over the fleet (``(n,)``; ``(n, 2)``
        for ``control="all"``)."""
        env = self.env
        world = env.world
        n = world.fleet.n
        if env.control == "trajectory":
            return self._trajectory_decision()[0]
        assignment = np.zeros(n, np.int64)
        if self._assignment is not None:
            assignment = self._assigned_vertiports(world)
        if env.control == "assignment":
            return assignment
        return np.column_stack([assignment, np.full(n, PLAN, np.int64)])

    def _trajectory_decision(self) -> tuple[np.ndarray, Actions]:
        """(the codes, the joint action they encode) of the trajectory controller."""
        env = self.env
        world = env.world
        controller = self._trajectory or env.sim.trajectory
        greedy = env.greedy()
        if type(controller) is GreedyTrajectory:
            # the greedy controller's plan is the greedy action the env has already (a copy:
            # the step changes its joint action in place)
            plan = Actions(greedy.omega.copy(), greedy.land.copy(), greedy.takeoff.copy(),
                           greedy.takeoff_heading.copy())
        else:
            plan = controller.plan(world)
        return encode_actions(world, plan, greedy), plan

    def _assigned_vertiports(self, world) -> np.ndarray:
        """Where the named assignment controller would send each aircraft without a passenger
        (code vertiport + 1), decided on a copy of the fleet and the passengers."""
        scratch = copy.copy(world)
        scratch.fleet = world.fleet.copy()
        scratch.passengers = copy.deepcopy(world.passengers)
        self._assignment.assign(scratch)
        f = scratch.fleet
        codes = np.where((f.passenger < 0) & (f.target >= 0), f.target + 1, 0)
        return codes.astype(np.int64)
