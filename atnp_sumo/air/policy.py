"""Protocols of the three phases and the joint action they produce.

Each phase reads the :class:`~atnp_sumo.air.world.AirWorld` and returns arrays; the simulator
applies them. The do-nothing behaviour is each base class itself (BlueSky's pattern): a real method
overrides one function.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from atnp_sumo.air.world import AirWorld


@dataclass
class Actions:
    """The joint action for one step, arrays over the fleet."""

    omega: np.ndarray  # [rad/s] turn rate of flying agents
    land: np.ndarray  # bool: flying agent lands at its target this step
    takeoff: np.ndarray  # bool: grounded agent takes off this step
    takeoff_heading: np.ndarray  # [rad] heading at takeoff

    @classmethod
    def idle(cls, n: int) -> Actions:
        return cls(np.zeros(n), np.zeros(n, bool), np.zeros(n, bool), np.zeros(n))


class AssignmentPolicy:
    """Sets ``fleet.target`` (and, if exclusive, ``fleet.assigned`` / ``passengers.agent``) for
    every agent without a passenger on board. The base class assigns nobody."""

    name = "none"
    #: True for policies that redo every assignment each step (``proposed``): their claims on
    #: passengers are provisional, so an idle agent standing at a claimed passenger's vertiport
    #: may board it when the claiming agent is elsewhere (see :mod:`atnp_sumo.air.sim`).
    rematches = False

    def assign(self, world: AirWorld) -> None:
        return None


class FlightLevelPolicy:
    """Chooses the flight level of each departing agent, or -1 to hold it on the ground."""

    name = "single"

    def choose(self, world: AirWorld, departing: np.ndarray) -> np.ndarray:
        return np.zeros(len(departing), dtype=np.int64)


class TrajectoryPolicy:
    """Maps the state and the targets to the joint action. The base class does nothing."""

    name = "none"

    def plan(self, world: AirWorld) -> Actions:
        return Actions.idle(world.fleet.n)

    def plan_for(self, world: AirWorld, leaving: np.ndarray) -> Actions:
        """The joint action when, of the grounded agents, only those in the bool mask
        ``leaving`` take off this step (the flight levels and holds are decided before the
        plan). The take-off flags it returns are still every take-off the policy asks for (the
        simulator keeps the cleared ones). The base class ignores ``leaving``."""
        return self.plan(world)
