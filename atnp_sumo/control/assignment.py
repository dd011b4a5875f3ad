"""Agent-passenger assignment baselines: greedy and first-dispatch (the paper's two baselines).

Costs are straight-line distances [m] from an agent to a passenger's origin vertiport.
"""

from __future__ import annotations

import numpy as np

from atnp_sumo.air.policy import AssignmentPolicy
from atnp_sumo.air.world import AirWorld
from atnp_sumo.control.assignment_kernel import nearest


def distances_to_vertiports(world: AirWorld, agents: np.ndarray, vertiports: np.ndarray
                            ) -> np.ndarray:
    """(len(agents), len(vertiports)) straight-line distances [m]."""
    f = world.fleet
    dx = f.x[agents, None] - world.vertiport_x[None, vertiports]
    dy = f.y[agents, None] - world.vertiport_y[None, vertiports]
    return np.hypot(dx, dy)


def nearest_of(world: AirWorld, agents: np.ndarray, vertiports: np.ndarray) -> np.ndarray:
    """Per agent, the position in ``vertiports`` of the nearest (the first of equals):
    ``argmin`` of :func:`distances_to_vertiports`' rows, compiled, without the matrix."""
    f = world.fleet
    return nearest(f.x[agents], f.y[agents], world.vertiport_x[vertiports],
                   world.vertiport_y[vertiports])


def nearest_vertiport(world: AirWorld, agents: np.ndarray) -> np.ndarray:
    return nearest_of(world, agents, np.arange(world.m))


def battery_limited(world: AirWorld) -> bool:
    """The world has a battery model: trips must be checked against each aircraft's reserve
    (:meth:`~atnp_sumo.air.operations.Operations.affordable`)."""
    return world.ops is not None and world.ops.params.battery


def affordable_pairs(world: AirWorld, agents: np.ndarray, passengers: np.ndarray
                     ) -> np.ndarray:
    """(len(agents), len(passengers)) True where the agent can serve the passenger with its
    reserve intact; computed once per distinct (origin, destination) pair."""
    pax = world.passengers
    key = pax.origin[passengers] * world.m + pax.destination[passengers]
    pairs, column = np.unique(key, return_inverse=True)
    ok = world.ops.affordable(world, agents, pairs // world.m, pairs % world.m)
    return ok[:, column.reshape(-1)]


def park_idle(world: AirWorld, idle: np.ndarray) -> None:
    """Agents with nothing to do: grounded ones stay, flying ones head for the nearest vertiport."""
    f = world.fleet
    grounded = idle[f.grounded_at[idle] >= 0]
    f.target[grounded] = f.grounded_at[grounded]
    flying = idle[f.grounded_at[idle] < 0]
    if len(flying):
        f.target[flying] = nearest_vertiport(world, flying)


def carrying_targets(world: AirWorld) -> np.ndarray:
    """Agents with a passenger on board fly to its destination. Returns the other agents."""
    f = world.fleet
    riding = f.passenger >= 0
    f.target[riding] = world.passengers.destination[f.passenger[riding]]
    return np.flatnonzero(~riding)


#: the cost of a pair the battery forbids: more than any sum of real distances [m]
UNAFFORDABLE = 1e12


class GreedyAssignment(AssignmentPolicy):
    """Every agent without a passenger targets the origin of its nearest waiting passenger.

    Non-exclusive: several agents may chase the same passenger (the baseline's known flaw); the
    first to be grounded there boards it and the others re-target at the next step.
    """

    name = "greedy"

    def assign(self, world: AirWorld) -> None:
        free = carrying_targets(world)
        waiting = world.passengers.waiting()
        if len(free) == 0:
            return
        if len(waiting) == 0:
            park_idle(world, free)
            return
        if battery_limited(world):
            # Only passengers it can serve with its reserve intact; none: it parks (charges).
            d = distances_to_vertiports(world, free, world.passengers.origin[waiting])
            d[~affordable_pairs(world, free, waiting)] = np.inf
            best = np.argmin(d, axis=1)
            some = np.isfinite(d[np.arange(len(free)), best])
            world.fleet.target[free[some]] = world.passengers.origin[waiting[best[some]]]
            park_idle(world, free[~some])
            return
        origins = np.unique(world.passengers.origin[waiting])
        world.fleet.target[free] = origins[nearest_of(world, free, origins)]


class FirstDispatch(AssignmentPolicy):
    """The Hungarian algorithm over open agents x unassigned waiting passengers, every step.

    Once given, an assignment never changes: the agent flies to the origin, boards that passenger
    and takes it to its destination before it is open again.
    """

    name = "first-dispatch"

    def assign(self, world: AirWorld) -> None:
        f, pax = world.fleet, world.passengers
        free = carrying_targets(world)
        committed = free[f.assigned[free] >= 0]
        f.target[committed] = pax.origin[f.assigned[committed]]
        open_agents = free[f.assigned[free] < 0]
        waiting = pax.waiting()
        unassigned = waiting[pax.agent[waiting] < 0]
        if len(open_agents) and len(unassigned):
            cost = distances_to_vertiports(world, open_agents, pax.origin[unassigned])
            ok = (affordable_pairs(world, open_agents, unassigned) if battery_limited(world)
                  else None)
            if ok is not None:
                cost[~ok] = UNAFFORDABLE  # dearer than any feasible matching
            from scipy.optimize import linear_sum_assignment  # here: greedy runs never need it

            rows, cols = linear_sum_assignment(cost)
            if ok is not None:
                keep = ok[rows, cols]
                rows, cols = rows[keep], cols[keep]
            agents, chosen = open_agents[rows], unassigned[cols]
            f.assigned[agents] = chosen
            pax.agent[chosen] = agents
            f.target[agents] = pax.origin[chosen]
        park_idle(world, open_agents[f.assigned[open_agents] < 0])
