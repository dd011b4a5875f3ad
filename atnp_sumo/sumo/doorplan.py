"""Door-to-door trips planned before the run: who travels, from where, through which vertiports.

Each traveller has a departure time (Poisson at the scenario's network rate, the sum of the
vertiports' arrival rates), an origin and a destination point drawn from the population grid
(:mod:`atnp_sumo.maps.doors`), both snapped to the nearest road a car may use (SUMO lane
positions, :func:`~atnp_sumo.sumo.additional.nearest_road_positions`; every piece of the network
counts, so a point on a road island stays there and is found unreachable below).

**Which vertiports.** The pair (origin vertiport, destination vertiport), distinct, that
minimises the *estimated* door-to-door time::

    access(origin -> o) + flight(o -> d) + egress(d -> destination)

* a ground leg is walked when its road distance is at most ``door.walk_limit_m``, at
  :data:`WALK_SPEED_M_S`; otherwise ridden (``door.ride``: a SUMO ground taxi or the
  traveller's car) at the roads' free-flow speed along the fastest road path;
* the flight is the air model's shortest flight between the two vertiports
  (:meth:`~atnp_sumo.air.world.AirParams.min_flight_time_s`);
* waiting (for a ground taxi, for an air taxi) is left out: it is not known before the run.

Road distances and times are exact shortest paths on the network's junction graph (scipy
Dijkstra from each vertiport's road edge, forward and backward), so a vertiport that cannot be
reached by road is never chosen; a traveller who can reach no vertiport pair by road is
*unreachable*: counted, no air trip, but still offered the ground alternatives.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from atnp_sumo.maps.doors import draw_points
from atnp_sumo.maps.vertiport_map import VertiportTable
from atnp_sumo.sumo.additional import nearest_road_positions
from atnp_sumo.sumo.roadgraph import RoadGraph

#: [m/s] walking speed of the estimate (SUMO's pedestrians: 1.39 m/s times a speed factor
#: around 1 with a cap of 1.3 m/s in the default type's distribution, measured ~1.3)
WALK_SPEED_M_S = 1.3
#: [m] how far from a drawn point its road may be
SNAP_RADIUS_M = 3000.0
#: access / egress modes as door-trips.csv writes them
WALK, TAXI, CAR = "walk", "taxi", "car"


@dataclass(frozen=True)
class DoorPlan:
    """The travellers as parallel arrays, in departure order (ids ``p0``, ``p1``, ...)."""

    ids: list[str]
    depart_s: np.ndarray  # [s] leaving the origin door
    origin_x: np.ndarray  # [m] region frame
    origin_y: np.ndarray
    dest_x: np.ndarray
    dest_y: np.ndarray
    origin_edge: list[str]  # road edge ("" = no road within SNAP_RADIUS_M)
    origin_pos: np.ndarray  # [m] along it
    dest_edge: list[str]
    dest_pos: np.ndarray
    origin_vp: np.ndarray  # vertiport index, -1 = unreachable
    dest_vp: np.ndarray
    access_mode: list[str]  # walk / taxi / car ("" for the unreachable)
    egress_mode: list[str]
    estimate_s: np.ndarray  # [s] the estimated door-to-door time of the chosen pair
    straight_m: np.ndarray  # [m] origin door to destination door

    def __len__(self) -> int:
        return len(self.ids)

    @property
    def reachable(self) -> np.ndarray:
        return self.origin_vp >= 0


def _graphs(roads: RoadGraph) -> tuple[csr_matrix, csr_matrix]:
    """Junction graphs weighted by length [m] and by free-flow time [s]."""
    return roads._matrix(), roads._matrix(roads.edge_length / np.maximum(roads.edge_speed, 0.1))


def leg_costs(roads: RoadGraph, vp_edge: list[str], vp_pos: np.ndarray, edge: list[str],
              pos: np.ndarray, *, to_vertiport: bool) -> tuple[np.ndarray, np.ndarray]:
    """Road distance [m] and free-flow time [s] between each point (on ``edge`` at ``pos``)
    and each vertiport's road position: ``(P, m)`` arrays, inf where no road leads there.
    ``to_vertiport``: from the point to the vertiport (access), else back (egress)."""
    index = {str(e): k for k, e in enumerate(roads.edge_id)}
    length_graph, time_graph = _graphs(roads)
    v = np.array([index[e] for e in vp_edge], dtype=np.int64)
    known = np.array([e in index for e in edge])
    k = np.array([index.get(e, 0) for e in edge], dtype=np.int64)
    speed = np.maximum(roads.edge_speed, 0.1)
    p_len, v_len = roads.edge_length[k], roads.edge_length[v]
    pos = np.asarray(pos, float)
    vp_pos = np.asarray(vp_pos, float)
    out = []
    for graph, per_m in ((length_graph, np.ones_like(speed)), (time_graph, 1.0 / speed)):
        if to_vertiport:
            # point -> end of its edge -> ... -> start of the vertiport's edge -> its position
            through = dijkstra(graph.T.tocsr(), directed=True, indices=roads.edge_from[v])
            middle = through[:, roads.edge_to[k]].T  # (P, m)
            cost = ((p_len - pos) * per_m[k])[:, None] + middle + (vp_pos * per_m[v])[None, :]
            same = (k[:, None] == v[None, :]) & (pos[:, None] <= vp_pos[None, :])
            direct = ((vp_pos[None, :] - pos[:, None]) * per_m[k][:, None])
        else:
            through = dijkstra(graph, directed=True, indices=roads.edge_to[v])
            middle = through[:, roads.edge_from[k]].T
            cost = ((v_len - vp_pos) * per_m[v])[None, :] + middle + (pos * per_m[k])[:, None]
            same = (k[:, None] == v[None, :]) & (vp_pos[None, :] <= pos[:, None])
            direct = ((pos[:, None] - vp_pos[None, :]) * per_m[k][:, None])
        cost = np.where(same, np.minimum(cost, direct), cost)
        cost[~known] = np.inf
        out.append(cost)
    return out[0], out[1]


def leg_estimate(distance_m: np.ndarray, drive_s: np.ndarray, walk_limit_m: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Estimated leg time [s] and whether it is walked, from road distance and drive time."""
    walked = distance_m <= walk_limit_m
    return np.where(walked, distance_m / WALK_SPEED_M_S, drive_s), walked


def choose_vertiports(access_s: np.ndarray, flight_s: np.ndarray, egress_s: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The distinct pair (o, d) minimising access[p, o] + flight[o, d] + egress[p, d] per
    traveller; ties go to the lowest o, then d. Returns o, d (-1: no finite pair) and the
    estimate."""
    p, m = access_s.shape
    best = np.empty(p, dtype=np.int64)
    estimate = np.empty(p)
    chunk = max(1, int(2e7 // max(m * m, 1)))  # at most ~160 MB of (chunk, m, m) at a time
    for start in range(0, p, chunk):
        stop = min(start + chunk, p)
        total = (access_s[start:stop, :, None] + flight_s[None, :, :]
                 + egress_s[start:stop, None, :])
        total[:, np.arange(m), np.arange(m)] = np.inf
        flat = total.reshape(stop - start, m * m)
        best[start:stop] = np.argmin(flat, axis=1)
        estimate[start:stop] = flat[np.arange(stop - start), best[start:stop]]
    o, d = np.divmod(best, m)
    bad = ~np.isfinite(estimate)
    return np.where(bad, -1, o), np.where(bad, -1, d), estimate


def plan_door_trips(table: VertiportTable, roads: RoadGraph, net_path, *, count: int,
                    rate_per_h: float, rng: np.random.Generator, walk_limit_m: float,
                    ride: str, flight_time_s, step_length_s: float = 1.0) -> DoorPlan:
    """Draw ``count`` travellers and choose their vertiports (module docstring). Departures
    are rounded up to SUMO's step, so that SUMO's depart times are the plan's.
    ``flight_time_s(distance_m)`` is the air model's shortest flight."""
    gaps = rng.exponential(3600.0 / rate_per_h, size=count)
    depart = np.ceil(np.cumsum(gaps) / step_length_s - 1e-9) * step_length_s
    ox, oy = draw_points(table.population, count, rng)
    dx, dy = draw_points(table.population, count, rng)
    keep = None
    if table.region.net_file is not None:  # a user's network: doors on streets, as vertiports
        from atnp_sumo.sumo.usernet import keep_off_motorways

        keep = keep_off_motorways(net_path)
    o_edge, o_pos, _ = nearest_road_positions(net_path, ox, oy, max_radius_m=SNAP_RADIUS_M,
                                              strongly_connected=False, keep_edge=keep)
    d_edge, d_pos, _ = nearest_road_positions(net_path, dx, dy, max_radius_m=SNAP_RADIUS_M,
                                              strongly_connected=False, keep_edge=keep)
    o_edge, d_edge = [str(e) for e in o_edge], [str(e) for e in d_edge]
    o_pos, d_pos = np.nan_to_num(o_pos), np.nan_to_num(d_pos)
    a_m, a_s = leg_costs(roads, table.road_edge, table.road_pos, o_edge, o_pos,
                         to_vertiport=True)
    e_m, e_s = leg_costs(roads, table.road_edge, table.road_pos, d_edge, d_pos,
                         to_vertiport=False)
    access_s, access_walk = leg_estimate(a_m, a_s, walk_limit_m)
    egress_s, egress_walk = leg_estimate(e_m, e_s, walk_limit_m)
    between = np.hypot(table.x[:, None] - table.x[None, :], table.y[:, None] - table.y[None, :])
    flight = np.asarray(flight_time_s(between), float)
    o_vp, d_vp, estimate = choose_vertiports(access_s, flight, egress_s)
    rows = np.arange(count)
    ok = o_vp >= 0
    mode_a = np.where(access_walk[rows, np.maximum(o_vp, 0)], WALK, ride)
    mode_e = np.where(egress_walk[rows, np.maximum(d_vp, 0)], WALK, ride)
    return DoorPlan(
        ids=[f"p{j}" for j in range(count)], depart_s=depart, origin_x=ox, origin_y=oy,
        dest_x=dx, dest_y=dy, origin_edge=o_edge, origin_pos=o_pos, dest_edge=d_edge,
        dest_pos=d_pos, origin_vp=o_vp, dest_vp=d_vp,
        access_mode=[str(m) if k else "" for m, k in zip(mode_a, ok, strict=True)],
        egress_mode=[str(m) if k else "" for m, k in zip(mode_e, ok, strict=True)],
        estimate_s=np.where(ok, estimate, np.nan),
        straight_m=np.hypot(dx - ox, dy - oy))
