"""The paper's agent-passenger assignment (Algorithms Matching and GetCosts), re-matched every step.

1. **Costs** (GetCosts, with the Euclidean distances the paper's pseudo-code meant): over *all*
   agents and the waiting passengers, ``C[i, j]`` is the distance from agent ``i`` to passenger
   ``j``'s origin; for an agent carrying someone it is the distance to that passenger's destination
   plus the distance from there to ``j``'s origin (an agent about to land next to a waiting
   passenger is the natural one to serve it).
2. **Candidates**: the ``k`` cheapest assignments of the rectangular matrix (Murty's algorithm,
   :mod:`atnp_sumo.control.murty`), each of size ``min(agents, waiting)``.
3. **Final choice**: for each candidate, the distribution of agents over vertiports once every
   agent has delivered its assigned passenger; the candidate with the smallest L1 distance to the
   desired distribution (proportional to the arrival rates, summing to n) wins; ties go to the
   cheaper candidate. An agent the candidate leaves unassigned counts where it will end up anyway:
   at its current passenger's destination if it carries one, else at the vertiport it stands at
   or, in flight, the nearest vertiport (where an idle agent parks).
4. **Dynamic reassignment**: the matching is redone every step from scratch. An agent not yet
   carrying its assigned passenger may be switched to another; an agent carrying one may be given
   its next passenger in advance. A passenger is never dropped (it stays waiting until boarded)
   and never served twice (boarding happens once, see :mod:`atnp_sumo.air.sim`).

**Structure used for speed.** A passenger's cost column depends only on its origin vertiport, so
the waiting passengers of one vertiport are interchangeable columns, and an optimal assignment that
sends ``r_v`` agents to vertiport ``v`` with ``q_v`` waiting passengers comes with
``prod_v q_v! / (q_v - r_v)!`` optimal twins (the same agents, other passengers of the same
vertiports, in other orders). When that count reaches ``k``, the ``k`` best assignments are all
optimal, and :func:`k_best_candidates` lists ``k`` of those twins directly from one Hungarian
solve, in a fixed order (sets of passengers before re-pairings of a set, longest-waiting first),
instead of running Murty's algorithm:
the same costs, so the same candidates up to the order of equal-cost ties (which Murty's
algorithm leaves open as well). Otherwise it runs Murty's algorithm on the full matrix. The
candidates differ in which passengers (so which destinations) they serve, which is exactly what
the distribution matching then chooses among. The matrix itself is built from the n x m
agent-vertiport distances and expanded by indexing.
"""

from __future__ import annotations

from math import fsum

import numpy as np

from atnp_sumo.air.policy import AssignmentPolicy
from atnp_sumo.air.world import AirWorld
from atnp_sumo.control import transport, transport_grouped
from atnp_sumo.control.assignment import (
    UNAFFORDABLE,
    affordable_pairs,
    battery_limited,
    nearest_vertiport,
    park_idle,
)
from atnp_sumo.control.murty import Assignment, k_best_assignments
from atnp_sumo.threads import kernel_threads

#: idle agents x vertiports from which the rebalancing sorts its columns on numba's threads
#: (the same order: about 7,000 x 100 at 10,000 aircraft, 1.5x on two cores)
PARALLEL_MIN_SORTED = 200_000


def k_best_candidates(cost: np.ndarray, column_class: np.ndarray, k: int) -> list:
    """The ``k`` cheapest assignments of ``cost`` whose columns of equal ``column_class`` are
    identical (see the module docstring). Columns of a class are taken in index order (pass
    them oldest first). Returns :class:`~atnp_sumo.control.murty.Assignment` values."""
    from itertools import islice, product
    from math import fsum, perm

    from scipy.optimize import linear_sum_assignment

    from atnp_sumo.control.murty import Assignment

    n, p = cost.shape
    if n == 0 or p == 0:
        return k_best_assignments(cost, k)
    rows, cols = linear_sum_assignment(cost)
    classes = np.unique(column_class[cols])
    factors, twins = [], 1
    for c in classes.tolist():
        agents = np.sort(rows[column_class[cols] == c])
        members = np.flatnonzero(column_class == c)
        factors.append((agents, members))
        twins *= perm(len(members), len(agents))
        if twins >= k:
            twins = k  # enough; the exact count does not matter
    if twins < k:
        return k_best_assignments(cost, k)
    # The first k of the product of each class's selections, the last class varying fastest: it
    # never needs more than the first k selections of any class. Within a class, every *set* of
    # passengers comes first (paired with the agents in order), then the re-pairings of a set:
    # the sets decide the destinations, so the candidates differ where the choice matters.
    choices = [list(islice(_selections(members.tolist(), len(agents)), k))
               for agents, members in factors]
    out = []
    all_agents = np.concatenate([agents for agents, _ in factors])
    order = np.argsort(all_agents)
    for combo in islice(product(*choices), k):
        picked = np.concatenate([np.asarray(sel, dtype=np.intp) for sel in combo])
        r, c = all_agents[order].astype(np.intp), picked[order]
        out.append(Assignment(fsum(cost[r, c].tolist()), r, c))
    return out


def _selections(members: list[int], r: int):
    """Every ordered choice of ``r`` of ``members``: the sorted ones (one per set, oldest sets
    first) before the others."""
    from itertools import combinations, permutations

    yield from combinations(members, r)
    for choice in permutations(members, r):
        if any(a > b for a, b in zip(choice, choice[1:], strict=False)):
            yield choice


def matching_costs(world: AirWorld, waiting: np.ndarray) -> np.ndarray:
    """GetCosts: (agents, waiting passengers) distances [m]."""
    return matching_costs_by_vertiport(world)[:, world.passengers.origin[waiting]]


def desired_distribution(rates: np.ndarray, n: int) -> np.ndarray:
    return np.asarray(rates, float) / np.sum(rates) * n


def resting_vertiports(world: AirWorld, *, follow_targets: bool = False) -> np.ndarray:
    """Where each agent ends up if it is given no new passenger (see the module docstring).

    ``follow_targets`` (idle rebalancing): a flying agent counts at the vertiport it is flying
    to, since a free agent keeps flying toward its slot. Counting it at the nearest vertiport
    instead makes the choice flip between two agents from one step to the next while each
    turns toward the other's goal, and neither arrives (seen with 3 agents on 4 vertiports).
    """
    f = world.fleet
    end = np.where(f.grounded_at >= 0, f.grounded_at, -1)
    flying = np.flatnonzero(f.grounded_at < 0)
    if len(flying):
        end[flying] = nearest_vertiport(world, flying)
        if follow_targets:
            heading = flying[f.target[flying] >= 0]
            end[heading] = f.target[heading]
    carrying = f.passenger >= 0
    end[carrying] = world.passengers.destination[f.passenger[carrying]]
    return end


def desired_slots(rates: np.ndarray, n: int) -> np.ndarray:
    """The authors' slots: ``round(n x share)`` per vertiport, the largest vertiport absorbing
    the rounding so that the slots sum to ``n``."""
    share = np.asarray(rates, float) / np.sum(rates)
    slots = np.round(n * share).astype(np.int64)
    largest = int(np.argmax(share))
    slots[largest] += n - int(slots.sum())
    # With fewer agents than vertiports the largest may not absorb it all: the surplus then
    # comes off the smallest shares holding a slot (not in the paper's settings, n >= 2 m).
    order = [v for v in np.argsort(share, kind="stable").tolist() if v != largest]
    while slots[largest] < 0:
        v = next(v for v in order if slots[v] > 0)  # exists: the slots sum to n >= 0
        slots[v] -= 1
        slots[largest] += 1
    return slots


def rebalance_idle(world: AirWorld, idle: np.ndarray, *, compiled: bool = True) -> None:
    """Send the agents left without a passenger toward slots of the desired distribution.

    The authors' rule: slots from :func:`desired_slots`; the vertiports are visited round-robin
    in index order (our maps number them in generation order, densest first), and each, while
    it has slots left, takes the closest idle agent not yet placed (ties to the lower agent
    index). A grounded agent placed at its own vertiport stays; the others fly there.
    ``compiled``: the same choices from :mod:`atnp_sumo.control.assignment_kernel` (this
    function's loop is its reference).
    """
    f = world.fleet
    idle = np.asarray(idle, dtype=np.int64)
    if len(idle) == 0:
        return
    slots = desired_slots(world.arrival_rate_per_h, f.n)
    dist = np.hypot(f.x[idle, None] - world.vertiport_x[None, :],
                    f.y[idle, None] - world.vertiport_y[None, :])
    if compiled:
        from atnp_sumo.control import assignment_kernel

        if dist.size >= PARALLEL_MIN_SORTED and kernel_threads() > 1:
            by_distance = assignment_kernel.by_distance_parallel(dist)
        else:
            by_distance = np.argsort(dist, axis=0, kind="stable")
        where = assignment_kernel.round_robin(by_distance, slots.astype(np.int64))
        placed = where >= 0
        f.target[idle[placed]] = where[placed]
        park_idle(world, idle[~placed])
        return
    placed = np.zeros(len(idle), dtype=bool)
    left = len(idle)
    while left and slots.any():
        for v in range(world.m):
            if slots[v] == 0:
                continue
            a = int(np.argmin(np.where(placed, np.inf, dist[:, v])))
            f.target[idle[a]] = v
            placed[a] = True
            slots[v] -= 1
            left -= 1
            if left == 0:
                break
    park_idle(world, idle[~placed])  # only if the slots ran out (they sum to n)


class Candidates(list):
    """:func:`distinct_candidates`' assignments; ``truncated``: the tie bound cut the search
    short (see :func:`~atnp_sumo.control.transport.k_best_flows`)."""

    truncated: bool = False


def distinct_candidates(world: AirWorld, waiting: np.ndarray, k: int, *,
                        engine: str = "compiled", grouped: bool = True) -> Candidates:
    """The ``k`` cheapest agent -> vertiport assignments of pairwise distinct cost
    (:func:`~atnp_sumo.control.transport.k_best_flows`), as agent x passenger assignments.

    Agents with identical cost rows form one class, the waiting passengers of a vertiport one
    column. Within a candidate, each vertiport's longest-waiting passengers are served (its
    queue's order), paired with the agents sent there in index order: the cost and the
    destinations' counts do not depend on the pairing, the passengers served do (first come,
    first served). ``engine``: that of :func:`~atnp_sumo.control.transport.k_best_flows` (the
    same flows either way). ``grouped``: agents whose rows differ by a constant (carrying to
    one destination) are one group (:func:`~atnp_sumo.control.transport_grouped.
    k_best_grouped_flows`): the same distinct costs, without the ties that truncate the search
    at scale; within a group, the soonest free serve the cheapest vertiports.
    """
    pax = world.passengers
    origins = pax.origin[waiting]
    vertiports, column, capacity = np.unique(origins, return_inverse=True, return_counts=True)
    owed, onward = matching_cost_parts(world)
    per_vertiport = (owed[:, None] + onward)[:, vertiports]
    if grouped:
        base, group, offset, supply, row_class = transport_grouped.groups_of(
            onward[:, vertiports], owed)
        n_rows, n_cols = supply.size, vertiports.size
    else:
        classes, row_class, supply = transport_grouped.unique_rows(per_vertiport)
        n_rows, n_cols = classes.shape
    # Agents by class, lowest index first; waiting passengers by vertiport, oldest first.
    agents_by_class = np.argsort(row_class, kind="stable")
    rank_in_class = np.arange(row_class.size) - np.repeat(np.cumsum(supply) - supply, supply)
    queue = np.argsort(column, kind="stable")
    queue_start = np.cumsum(capacity) - capacity
    if grouped:
        flows = transport_grouped.k_best_grouped_flows(base, group, offset, supply, capacity, k,
                                                       engine=engine)
    else:
        flows = transport.k_best_flows(classes, supply, capacity, k, engine=engine)
    out = Candidates()
    out.truncated = flows.truncated
    for _, flow in flows:
        # Class r sends its first units (agents in index order) to its columns in order.
        sent = flow.sum(axis=1)
        keep = rank_in_class < sent[row_class[agents_by_class]]
        agents = agents_by_class[keep]
        cols = np.repeat(np.tile(np.arange(n_cols), n_rows), flow.ravel())
        # At each vertiport the agents sent there, in index order, take its oldest passengers.
        order = np.lexsort((agents, cols))
        agents, cols = agents[order], cols[order]
        rank = np.arange(cols.size) - np.searchsorted(cols, cols)
        passengers = queue[queue_start[cols] + rank]
        by_agent = np.argsort(agents)
        rows_a = agents[by_agent].astype(np.intp)
        cols_a = passengers[by_agent].astype(np.intp)
        total = fsum(per_vertiport[rows_a, column[cols_a]].tolist())
        out.append(Assignment(total, rows_a, cols_a))
    return out


def affordable_candidates(world: AirWorld, waiting: np.ndarray, k: int) -> list:
    """With batteries: the ``k`` cheapest matchings of GetCosts in which a pair the agent
    cannot fly with its reserve intact costs :data:`UNAFFORDABLE` (so no matching uses one
    while a feasible one exists), such pairs then dropped. Passengers with the same origin and
    destination have identical columns (:func:`k_best_candidates`)."""
    pax = world.passengers
    cost = matching_costs(world, waiting)
    agents = np.arange(world.fleet.n)
    ok = affordable_pairs(world, agents, waiting)
    cost[~ok] = UNAFFORDABLE
    column_class = pax.origin[waiting] * world.m + pax.destination[waiting]
    out = []
    for cand in k_best_candidates(cost, column_class, k):
        keep = ok[cand.rows, cand.cols]
        rows, cols = cand.rows[keep], cand.cols[keep]
        out.append(Assignment(fsum(cost[rows, cols].tolist()), rows, cols))
    return out


def matching_costs_by_vertiport(world: AirWorld) -> np.ndarray:
    """GetCosts per origin vertiport: (agents, vertiports) [m]; a passenger's column is its
    origin's."""
    owed, onward = matching_cost_parts(world)
    return owed[:, None] + onward


def matching_cost_parts(world: AirWorld) -> tuple[np.ndarray, np.ndarray]:
    """:func:`matching_costs_by_vertiport` in its two parts, ``(owed, onward)``: an agent's
    remaining flight to its passenger's destination (0 if it carries none) and the flight
    from there (or from where it is) to each vertiport."""
    f, pax = world.fleet, world.passengers
    vx, vy = world.vertiport_x, world.vertiport_y
    start_x, start_y = f.x.copy(), f.y.copy()
    owed = np.zeros(f.n)
    carrying = np.flatnonzero(f.passenger >= 0)
    dest = pax.destination[f.passenger[carrying]]
    owed[carrying] = np.hypot(vx[dest] - f.x[carrying], vy[dest] - f.y[carrying])
    start_x[carrying], start_y[carrying] = vx[dest], vy[dest]
    to_vertiport = np.hypot(start_x[:, None] - vx[None, :], start_y[:, None] - vy[None, :])
    return owed, to_vertiport


CANDIDATES = ("distinct", "grouped", "all")
IDLE = ("rebalance", "stay")


class ProposedAssignment(AssignmentPolicy):
    """Murty k-best candidates, final choice by distribution matching, re-matched every step.

    ``candidates``: ``"grouped"`` (k candidates of distinct cost, the authors' behaviour,
    searched over groups of agents that differ by a constant, see
    :mod:`~atnp_sumo.control.transport_grouped`), ``"distinct"`` (the same set searched over
    agents with identical costs only, whose ties cut it short at scale) or
    ``"all"`` (the k best agent x passenger matchings, relabelled twins included). ``idle``:
    ``"rebalance"`` (agents the chosen matching leaves free fly toward slots of the desired
    distribution, the authors' behaviour) or ``"stay"`` (they stay where they landed).
    ``cheapest_after_demand``: once every passenger has arrived, take the cheapest candidate
    instead of the best-distributed one (the authors' code does; the paper does not say so).
    ``engine``: ``"compiled"`` rebalances idle agents with
    :mod:`atnp_sumo.control.assignment_kernel`, ``"reference"`` with the Python loop (the same
    choices).
    """

    name = "proposed"
    rematches = True

    def __init__(self, k: int = 10, *, candidates: str = "grouped", idle: str = "rebalance",
                 cheapest_after_demand: bool = False, engine: str = "compiled"):
        if k < 1:
            raise ValueError(f"k must be >= 1, got {k}")
        if candidates not in CANDIDATES:
            raise ValueError(f"candidates must be one of {CANDIDATES}, got {candidates!r}")
        if idle not in IDLE:
            raise ValueError(f"idle must be one of {IDLE}, got {idle!r}")
        if engine not in ("compiled", "reference"):
            raise ValueError(f"engine must be 'compiled' or 'reference', got {engine!r}")
        self.engine = engine
        if engine == "compiled" and idle == "rebalance":
            from atnp_sumo.control import assignment_kernel

            assignment_kernel.warm_up()
        if engine == "compiled":
            from atnp_sumo.control import transport_kernel

            transport_kernel.warm_up()
            if candidates == "grouped":
                from atnp_sumo.control import transport_grouped_kernel

                transport_grouped_kernel.warm_up()
        self.k = k
        self.candidates = candidates
        self.idle = idle
        self.cheapest_after_demand = bool(cheapest_after_demand)
        self.last_candidates = 0  # for reports and tests
        self.matchings = 0  # candidate sets made (steps with someone waiting)
        self.truncated = 0  # distinct sets cut short by the tie bound (see transport.k_best_flows)
        self.last_scores = np.empty(0)
        self.last_costs: list[float] = []

    def _place_idle(self, world: AirWorld, idle: np.ndarray) -> None:
        if self.idle == "rebalance":
            rebalance_idle(world, idle, compiled=self.engine == "compiled")
        else:
            park_idle(world, idle)

    def assign(self, world: AirWorld) -> None:
        f, pax = world.fleet, world.passengers
        # Start from nothing: last step's assignments are all open for change.
        assigned = f.assigned >= 0
        pax.agent[f.assigned[assigned]] = -1
        f.assigned[:] = -1
        waiting = pax.waiting()
        free = np.flatnonzero(f.passenger < 0)
        if len(waiting) == 0:
            self._place_idle(world, free)
            return
        if battery_limited(world):
            candidates = affordable_candidates(world, waiting, self.k)
        elif self.candidates in ("distinct", "grouped"):
            candidates = distinct_candidates(world, waiting, self.k, engine=self.engine,
                                             grouped=self.candidates == "grouped")
            self.truncated += candidates.truncated
        else:
            cost = matching_costs(world, waiting)
            candidates = k_best_candidates(cost, pax.origin[waiting], self.k)
        self.matchings += 1
        self.last_costs = [c.cost for c in candidates]
        base = resting_vertiports(world, follow_targets=self.idle == "rebalance")
        target = desired_distribution(world.arrival_rate_per_h, f.n)
        scores = np.empty(len(candidates))
        for c, cand in enumerate(candidates):
            end = base.copy()
            end[cand.rows] = pax.destination[waiting[cand.cols]]
            scores[c] = np.abs(np.bincount(end, minlength=world.m) - target).sum()
        self.last_candidates, self.last_scores = len(candidates), scores
        if self.cheapest_after_demand and pax.released == len(pax):
            best = candidates[0]
        else:
            best = candidates[int(np.argmin(scores))]  # argmin: first (cheapest) of equal scores
        agents, chosen = best.rows, waiting[best.cols]
        f.assigned[agents] = chosen
        pax.agent[chosen] = agents
        heading_out = f.passenger[agents] < 0
        f.target[agents[heading_out]] = pax.origin[chosen[heading_out]]
        self._place_idle(world, free[f.assigned[free] < 0])
