"""What an aircraft sees, and the joint trajectory action from one choice per aircraft.

Every observation is computed for the whole fleet at once (arrays over the agents; the env
hands out one row per agent). Positions are relative to the aircraft, in its own frame: ``dx``
along its heading, ``dy`` to its left, in units of :data:`SCALE_M` (10 km).

The observation of agent ``a`` (a ``gymnasium.spaces.Dict``):

* ``own`` (5): flying (0/1), flight level / max(levels - 1, 1), cos heading, sin heading,
  the simulated time / the episode's time cap;
* ``target`` (5): has a target (0/1), dx, dy, distance, strictly within d_land (0/1);
* ``passenger`` (3): a passenger on board (0/1), a passenger claimed and not yet picked up
  (0/1), hours on board of the current passenger;
* ``neighbours`` (K, 6): the K nearest airborne aircraft on the same flight level (for an
  aircraft on the ground: on any level, as it does not know its level before take-off),
  nearest first: present (0/1), dx, dy, distance, cos and sin of their heading relative to
  the aircraft's; rows without a neighbour are zero;
* ``vertiports`` (m, 5): per vertiport, dx, dy, distance, and its queues: passengers waiting
  there / 10 and aircraft heading there / 10.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from atnp_sumo.air.policy import Actions
from atnp_sumo.air.world import AirWorld
from atnp_sumo.control.mcts import TAKEOFF_HEADINGS
from atnp_sumo.control.trajectory import greedy_actions
from atnp_sumo.env.observe_kernel import (
    QUEUE_SCALE,
    SCALE_M,
    apply_choice,
    encode_codes,
    observe_fleet,
    resolve_choice,
    trajectory_masks,
)

# SCALE_M [m]: the unit of relative positions and distances; QUEUE_SCALE (passengers or
# aircraft): the unit of the vertiport queues
NEIGHBOUR_FIELDS = 6

# The trajectory actions (gymnasium Discrete(10)). PLAN is the scenario's own trajectory
# controller; an action that does not apply to the aircraft's situation means PLAN.
PLAN, GREEDY, STRAIGHT, RIGHT, LEFT, LAND = range(6)
TAKEOFF = (6, 7, 8, 9)  # take off heading east, north, west, south (the paper's four)
TRAJECTORY_ACTIONS = ("plan", "greedy", "straight", "right", "left", "land", "takeoff east",
                      "takeoff north", "takeoff west", "takeoff south")


#: the blocks of an observation, in the order of the observation space
BLOCKS = ("own", "target", "passenger", "neighbours", "vertiports")


def observe(world: AirWorld, neighbours: int, cap_s: float
            ) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """The observation blocks of every agent (arrays with the agents along axis 0, fresh each
    call) and the trajectory action masks (:func:`action_masks`), in one compiled pass
    (:func:`atnp_sumo.env.observe_kernel.observe_fleet`; :func:`observe_reference` and
    :func:`action_masks` are the numpy forms)."""
    f, p, pax = world.fleet, world.params, world.passengers
    n, m = f.n, world.m
    blocks = {"own": np.empty((n, 5), np.float32), "target": np.empty((n, 5), np.float32),
              "passenger": np.empty((n, 3), np.float32),
              "neighbours": np.empty((n, neighbours, NEIGHBOUR_FIELDS), np.float32),
              "vertiports": np.empty((n, m, 5), np.float32)}
    mask = np.empty((n, len(TRAJECTORY_ACTIONS)), np.int8)
    brute = n <= BRUTE_FORCE_AGENTS
    if not brute:
        blocks["neighbours"][:] = 0.0
        if neighbours:
            _neighbours(world, blocks["neighbours"])
    waiting_at = np.bincount(pax.origin[pax.waiting()], minlength=m).astype(np.float64)
    observe_fleet(f.x, f.y, f.heading, f.level, f.grounded_at, f.target, f.passenger,
                  f.assigned, pax.pickup_s, world.vertiport_x, world.vertiport_y, waiting_at,
                  float(world.t), world.t / cap_s if cap_s > 0 else 0.0,
                  float(max(p.flight_levels - 1, 1)), float(p.landing_radius_m), brute,
                  blocks["own"], blocks["target"], blocks["passenger"], blocks["neighbours"],
                  blocks["vertiports"], mask)
    return blocks, mask


def observe_reference(world: AirWorld, neighbours: int, cap_s: float
                      ) -> dict[str, np.ndarray]:
    """The observation blocks of every agent in numpy (the reference of :func:`observe`)."""
    f, p, pax = world.fleet, world.params, world.passengers
    n, m = f.n, world.m
    flying = f.flying
    cos, sin = np.cos(f.heading), np.sin(f.heading)

    def body(dx, dy):  # world-frame offsets of shape (n, ...) -> the aircraft's frame
        c, s = cos.reshape((n,) + (1,) * (dx.ndim - 1)), sin.reshape((n,) + (1,) * (dx.ndim - 1))
        return (c * dx + s * dy) / SCALE_M, (-s * dx + c * dy) / SCALE_M

    own = np.empty((n, 5), np.float32)
    own[:, 0] = flying
    own[:, 1] = f.level / max(p.flight_levels - 1, 1)
    own[:, 2], own[:, 3] = cos, sin
    own[:, 4] = world.t / cap_s if cap_s > 0 else 0.0

    has_target = f.target >= 0
    t = np.maximum(f.target, 0)
    tdx = np.where(has_target, world.vertiport_x[t] - f.x, 0.0)
    tdy = np.where(has_target, world.vertiport_y[t] - f.y, 0.0)
    target = np.empty((n, 5), np.float32)
    target[:, 0] = has_target
    target[:, 1], target[:, 2] = body(tdx, tdy)
    dist = np.hypot(tdx, tdy)
    target[:, 3] = dist / SCALE_M
    target[:, 4] = has_target & (dist < p.landing_radius_m)

    passenger = np.zeros((n, 3), np.float32)
    riding = f.passenger >= 0
    passenger[:, 0] = riding
    passenger[:, 1] = f.assigned >= 0
    passenger[riding, 2] = (world.t - pax.pickup_s[f.passenger[riding]]) / 3600.0

    near = np.zeros((n, neighbours, NEIGHBOUR_FIELDS), np.float32)
    if neighbours:
        _neighbours(world, near)

    vdx = world.vertiport_x[None, :] - f.x[:, None]
    vdy = world.vertiport_y[None, :] - f.y[:, None]
    ports = np.empty((n, m, 5), np.float32)
    ports[:, :, 0], ports[:, :, 1] = body(vdx, vdy)
    ports[:, :, 2] = np.hypot(vdx, vdy) / SCALE_M
    ports[:, :, 3] = (np.bincount(pax.origin[pax.waiting()], minlength=m) / QUEUE_SCALE)[None]
    ports[:, :, 4] = (np.bincount(f.target[has_target], minlength=m) / QUEUE_SCALE)[None]
    return {"own": own, "target": target, "passenger": passenger, "neighbours": near,
            "vertiports": ports}


#: up to this many agents the neighbours come from the full distance matrix (faster than trees)
BRUTE_FORCE_AGENTS = 256


def _neighbours(world: AirWorld, out: np.ndarray) -> None:
    """Fill ``out`` (n, K, 6) with each agent's K nearest airborne aircraft (same level when
    flying, any level on the ground), nearest first; ties to the lower agent index."""
    f = world.fleet
    k = out.shape[1]
    flying = f.flying
    if not flying.any():
        return
    if f.n <= BRUTE_FORCE_AGENTS:
        rows, slot, other, dist = _nearest_brute_force(f, flying, k)
    else:
        rows, slot, other, dist = _nearest_by_tree(f, flying, k)
    a, b = rows, other
    dx, dy = f.x[b] - f.x[a], f.y[b] - f.y[a]
    c, s = np.cos(f.heading[a]), np.sin(f.heading[a])
    rel = f.heading[b] - f.heading[a]
    out[a, slot, 0] = 1.0
    out[a, slot, 1] = (c * dx + s * dy) / SCALE_M
    out[a, slot, 2] = (-s * dx + c * dy) / SCALE_M
    out[a, slot, 3] = dist / SCALE_M
    out[a, slot, 4] = np.cos(rel)
    out[a, slot, 5] = np.sin(rel)


def _nearest_brute_force(f, flying: np.ndarray, k: int):
    """(agent, slot, neighbour, distance) of every neighbour shown, from all n x n distances."""
    d = np.hypot(f.x[None, :] - f.x[:, None], f.y[None, :] - f.y[:, None])
    allowed = flying[None, :] & ~np.eye(f.n, dtype=bool)
    allowed &= ~flying[:, None] | (f.level[:, None] == f.level[None, :])
    d = np.where(allowed, d, np.inf)
    order = np.argsort(d, axis=1, kind="stable")[:, :k]  # stable: ties to the lower index
    nearest = np.take_along_axis(d, order, axis=1)
    rows, slot = np.nonzero(np.isfinite(nearest))
    return rows, slot, order[rows, slot], nearest[rows, slot]


def _nearest_by_tree(f, flying: np.ndarray, k: int):
    """The same as :func:`_nearest_brute_force` with one cKDTree per level (large fleets)."""
    airborne = np.flatnonzero(flying)
    groups = [(np.flatnonzero(~flying), airborne)]  # grounded: everyone in the air
    for level in np.unique(f.level[airborne]):
        on = airborne[f.level[airborne] == level]
        groups.append((on, on))
    found = []
    for askers, candidates in groups:
        if not len(askers) or not len(candidates):
            continue
        tree = cKDTree(np.column_stack((f.x[candidates], f.y[candidates])))
        want = min(k + 1, len(candidates))  # one more than K: a flying asker finds itself
        d, j = tree.query(np.column_stack((f.x[askers], f.y[askers])), k=want)
        d, j = d.reshape(len(askers), want), j.reshape(len(askers), want)
        other = candidates[j]
        valid = other != askers[:, None]
        rank = np.cumsum(valid, axis=1) - 1
        rows, cols = np.nonzero(valid & (rank < k))
        found.append((askers[rows], rank[rows, cols], other[rows, cols], d[rows, cols]))
    if not found:
        empty = np.empty(0, np.int64)
        return empty, empty, empty, np.empty(0)
    return tuple(np.concatenate(parts) for parts in zip(*found, strict=True))


def decision_masks(world: AirWorld) -> tuple[np.ndarray, np.ndarray]:
    """(airborne, departing): the agents whose trajectory action matters this step, as the
    greedy plan sees them (flying with a target; on the ground with a target elsewhere)."""
    f = world.fleet
    has_target = f.target >= 0
    airborne = f.flying
    departing = ~airborne & has_target & (f.target != f.grounded_at)
    return airborne, departing


def action_masks(world: AirWorld) -> np.ndarray:
    """(n, 10) int8: 1 where a trajectory action applies (PLAN always does). (Compiled;
    :func:`action_masks_reference` is the numpy form.)"""
    f = world.fleet
    mask = np.empty((f.n, len(TRAJECTORY_ACTIONS)), np.int8)
    trajectory_masks(f.grounded_at, f.target, f.x, f.y, world.vertiport_x, world.vertiport_y,
                     float(world.params.landing_radius_m), mask)
    return mask


def action_masks_reference(world: AirWorld) -> np.ndarray:
    """:func:`action_masks` in numpy (its reference)."""
    f, p = world.fleet, world.params
    airborne, departing = decision_masks(world)
    mask = np.zeros((f.n, len(TRAJECTORY_ACTIONS)), np.int8)
    mask[:, PLAN] = 1
    mask[airborne | departing, GREEDY] = 1
    mask[airborne, STRAIGHT:LAND] = 1
    t = np.maximum(f.target, 0)
    near = (f.target >= 0) & (np.hypot(world.vertiport_x[t] - f.x, world.vertiport_y[t] - f.y)
                              < p.landing_radius_m)
    mask[airborne & near, LAND] = 1
    mask[np.ix_(departing, TAKEOFF)] = 1
    return mask


_HEADINGS = np.asarray(TAKEOFF_HEADINGS, np.float64)


def joint_action(world: AirWorld, choice: np.ndarray, plan, greedy: Actions | None = None,
                 mask: np.ndarray | None = None) -> Actions:
    """The joint trajectory action from one action code per agent. ``plan()`` returns the
    scenario controller's joint action; it is called only if some agent's choice needs it.
    ``greedy`` and ``mask``: :func:`greedy_actions` and :func:`action_masks` of the world as it
    is, when the caller has them already. (Compiled; :func:`joint_action_reference` is the
    numpy form.)"""
    f, p = world.fleet, world.params
    greedy = greedy_actions(world) if greedy is None else greedy
    mask = action_masks(world) if mask is None else mask
    choice = np.array(choice, dtype=np.int64)
    if resolve_choice(choice, mask, f.grounded_at, f.target):
        actions = plan()
    else:  # nobody follows the plan: greedy's take-offs (which the paper's planners share)
        actions = Actions(greedy.omega.copy(), greedy.land.copy(), greedy.takeoff.copy(),
                          greedy.takeoff_heading.copy())
    apply_choice(choice, f.grounded_at, f.target, float(p.omega_max_rad_s), _HEADINGS,
                 greedy.omega, greedy.land, greedy.takeoff_heading, actions.omega, actions.land,
                 actions.takeoff_heading)
    return actions


def joint_action_reference(world: AirWorld, choice: np.ndarray, plan,
                           greedy: Actions | None = None, mask: np.ndarray | None = None
                           ) -> Actions:
    """:func:`joint_action` in numpy (its reference)."""
    f, p = world.fleet, world.params
    greedy = greedy_actions(world) if greedy is None else greedy
    mask = action_masks(world) if mask is None else mask
    choice = np.where(mask[np.arange(f.n), choice] == 1, choice, PLAN)
    airborne, departing = decision_masks(world)
    active = airborne | departing
    if np.any(active & (choice == PLAN)) or not np.any(active):
        actions = plan()
    else:  # nobody follows the plan: greedy's take-offs (which the paper's planners share)
        actions = Actions(greedy.omega.copy(), greedy.land.copy(), greedy.takeoff.copy(),
                          greedy.takeoff_heading.copy())
    pick = active & (choice == GREEDY)
    actions.omega[pick] = greedy.omega[pick]
    actions.land[pick] = greedy.land[pick]
    actions.takeoff_heading[pick] = greedy.takeoff_heading[pick]
    for code, omega in ((STRAIGHT, 0.0), (RIGHT, -p.omega_max_rad_s), (LEFT, p.omega_max_rad_s)):
        pick = airborne & (choice == code)
        actions.omega[pick] = omega
        actions.land[pick] = False
    pick = airborne & (choice == LAND)
    actions.land[pick] = True
    actions.omega[pick] = 0.0
    for code, heading in zip(TAKEOFF, TAKEOFF_HEADINGS, strict=True):
        pick = departing & (choice == code)
        actions.takeoff_heading[pick] = heading
    return actions


def encode_actions(world: AirWorld, actions: Actions, greedy: Actions | None = None
                   ) -> np.ndarray:
    """The action codes that reproduce ``actions`` exactly (a controller's joint action, for
    :class:`~atnp_sumo.env.baseline.BaselinePolicy`); PLAN where no other code does.
    (Compiled; :func:`encode_actions_reference` is the numpy form.)"""
    f, p = world.fleet, world.params
    greedy = greedy_actions(world) if greedy is None else greedy
    codes = np.empty(f.n, np.int64)
    encode_codes(f.grounded_at, f.target, f.x, f.y, world.vertiport_x, world.vertiport_y,
                 float(p.landing_radius_m), float(p.omega_max_rad_s), actions.omega,
                 actions.land, actions.takeoff, actions.takeoff_heading, greedy.omega,
                 greedy.land, greedy.takeoff_heading, _HEADINGS, codes)
    return codes


def encode_actions_reference(world: AirWorld, actions: Actions, greedy: Actions | None = None
                             ) -> np.ndarray:
    """:func:`encode_actions` in numpy (its reference)."""
    f, p = world.fleet, world.params
    greedy = greedy_actions(world) if greedy is None else greedy
    airborne, departing = decision_masks(world)
    codes = np.full(f.n, PLAN, np.int64)
    landing = airborne & actions.land & (f.target >= 0)
    t = np.maximum(f.target, 0)
    near = np.hypot(world.vertiport_x[t] - f.x, world.vertiport_y[t] - f.y) < p.landing_radius_m
    codes[landing & near] = LAND
    turning = airborne & ~landing
    omega = actions.omega
    for code, value in ((LEFT, p.omega_max_rad_s), (RIGHT, -p.omega_max_rad_s), (STRAIGHT, 0.0)):
        codes[turning & (omega == value)] = code
    same = turning & (omega == greedy.omega) & ~greedy.land
    codes[same] = GREEDY
    for code, heading in zip(TAKEOFF, TAKEOFF_HEADINGS, strict=True):
        codes[departing & (actions.takeoff_heading == heading)] = code
    codes[departing & (actions.takeoff_heading == greedy.takeoff_heading)] = GREEDY
    codes[departing & ~actions.takeoff] = PLAN  # a held take-off: only the plan says so
    return codes

