"""Vertiport operations and energy: pads, stands, turnaround times, holding, batteries, chargers.

The paper's model has none of these (unlimited pads, instant boarding, no battery); with every
:class:`OpsParams` value at its default the simulator never builds an :class:`Operations` and
steps exactly as before. When any is set, :class:`~atnp_sumo.air.sim.AirTaxiSim` calls into
this module at fixed points of its step, and the assignment policies ask it which trips an
aircraft can afford (:meth:`Operations.affordable`).

**Places.** A vertiport has ``pads`` take-off/landing pads and ``stands`` parking stands (0 =
unlimited). A landing aircraft is on a pad for ``landing_s``; it then moves to a free stand (its
pad is free again) or, all stands taken, stays on the pad, which it keeps until it leaves. A
departing aircraft on a stand needs a free pad for ``takeoff_s`` before it is airborne. A zero
duration holds no pad. Boarding (``board_s``) and alighting (``alight_s``) happen where the
aircraft is parked; the passenger is delivered when alighting ends. Durations are rounded up to
whole steps of the air model, since it acts every ``dt``.

**Holding, first come first served.** An aircraft that may land (strictly within d_land of its
target) but finds no free pad, or others already waiting, enters the vertiport's queue and holds:
it flies a circle at the maximum turn rate (radius ``v / omega_max`` in the limit, 2.3 km with
the paper's values) on its flight level, airborne, so it counts for conflicts and is traffic for
flight-level selection and MCTS (while it holds, the planners see it with no target: flying on
from where it is, never landing). When a pad frees, it is reserved for the queue's head, which is
then *cleared*: it is flown to the vertiport by the trajectory planner and lands when within
d_land; nobody else may take that pad. A holding aircraft given another target by its
assignment (one without a passenger, re-matched elsewhere) leaves the queue: that is the only
diversion. Holding time is the landing delay.

**Energy.** With ``battery_kwh > 0`` each aircraft has a charge [kWh]: it starts at
``charge_limit_fraction`` of the battery; a takeoff uses ``takeoff_kwh``, a landing
``landing_kwh`` and flight ``cruise_kwh_per_km`` per km flown (holding included). An aircraft
parked with nothing to do (no passenger, no assignment, not leaving) charges at ``charger_kw``
up to the limit when one of its vertiport's ``chargers`` is free (0 = every parked aircraft
can charge), first come first served by the time it parked; charging happens on the place it
is parked on (its stand, or its pad when it holds no stand), and ends when it is full, boards
someone or leaves. The charge is constant power to the limit (no taper).

**Reserve.** An aircraft may only be given a trip whose estimated energy leaves at least
``reserve_fraction`` of the battery: :meth:`Operations.trip_energy_kwh`, the takeoffs and
landings of every leg plus ``energy_margin`` times the cruise energy of the straight-line
distances (from where it is, via the delivery it owes, to the pickup, to the destination).
The margin covers the turns, the landing step and holding; the test suite checks over random
runs that no aircraft ever falls below the reserve.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

WAITING_STATE = 1  # air.world.WAITING (the world module imports this one)

# Phases of an aircraft at a vertiport (``Operations.phase``).
READY, LANDING, ALIGHTING, BOARDING, TAKING_OFF, HOLDING, CLEARED = range(7)
# Where an aircraft is (``Operations.on``): in the air, on a pad, on a stand. ``pad`` and
# ``stand`` give the place's index when the count is finite (-1 when unlimited).
AIR, PAD, STAND = 0, 1, 2
EVENTS = ("land", "takeoff", "hold_start", "hold_end", "charge_start", "charge_end", "board",
          "alight", "to_stand", "to_pad")  # the last two: a parked aircraft moves


@dataclass(frozen=True)
class OpsParams:
    pads: int = 0  # per vertiport; 0 = unlimited (the paper)
    stands: int = 0  # per vertiport; 0 = unlimited
    chargers: int = 0  # per vertiport; 0 = every parked aircraft can charge
    charger_kw: float = 300.0  # [kW] power of one charger
    landing_s: float = 0.0  # [s] a landing holds its pad this long
    takeoff_s: float = 0.0  # [s] a takeoff holds its pad this long
    board_s: float = 0.0  # [s]
    alight_s: float = 0.0  # [s]
    battery_kwh: float = 0.0  # [kWh] usable pack; 0 = no battery model (the paper)
    reserve_fraction: float = 0.2
    charge_limit_fraction: float = 0.9  # charge to (and start at) this share of the pack
    takeoff_kwh: float = 10.0  # [kWh] per takeoff (vertical climb and transition)
    landing_kwh: float = 10.0  # [kWh] per landing
    cruise_kwh_per_km: float = 0.6  # [kWh/km]
    energy_margin: float = 1.25  # planning factor on the cruise energy of straight lines
    holding_allowance_s: float = 300.0  # [s] of cruise per landing, planned for holding
    speed_m_s: float = 90.0  # [m/s] cruise speed (for the holding allowance)

    @property
    def enabled(self) -> bool:
        """Anything beyond the paper's model: only then does the simulator build Operations."""
        return bool(self.pads or self.stands or self.landing_s or self.takeoff_s
                    or self.board_s or self.alight_s or self.battery_kwh)

    @property
    def battery(self) -> bool:
        return self.battery_kwh > 0

    def check(self) -> None:
        if self.battery and self.reserve_fraction >= self.charge_limit_fraction:
            raise ValueError(f"reserve_fraction ({self.reserve_fraction:g}) must be below "
                             f"charge_limit_fraction ({self.charge_limit_fraction:g})")


def steps_of(seconds: float, dt: float) -> int:
    """A duration in whole steps, rounded up (a duration of 0 is 0 steps)."""
    return int(math.ceil(seconds / dt - 1e-9)) if seconds > 0 else 0


class Places:
    """Who occupies each of ``count`` places (pads or stands) at every vertiport; ``count`` 0
    means unlimited (nothing is tracked, every request succeeds with index -1)."""

    def __init__(self, m: int, count: int):
        self.count = int(count)
        self.holder = np.full((m, max(self.count, 0)), -1, dtype=np.int64)

    @property
    def unlimited(self) -> bool:
        return self.count == 0

    def free_count(self, v: int) -> int:
        """Free places at ``v`` (a large number when unlimited)."""
        if self.unlimited:
            return 1 << 30
        return int(np.count_nonzero(self.holder[v] < 0))

    def take(self, v: int, agent: int) -> int:
        """The lowest free place at ``v`` for ``agent``; -1 if unlimited. The caller checked
        that one is free."""
        if self.unlimited:
            return -1
        free = np.flatnonzero(self.holder[v] < 0)
        if not len(free):
            raise RuntimeError(f"no free place at vertiport {v}")
        self.holder[v, free[0]] = agent
        return int(free[0])

    def release(self, v: int, index: int) -> None:
        if index >= 0:
            self.holder[v, index] = -1

    def occupied(self) -> np.ndarray:
        """Occupied places per vertiport."""
        return np.count_nonzero(self.holder >= 0, axis=1)


class Operations:
    """The operations state of one run, parallel arrays over the fleet plus per-vertiport
    places, queues and counters; :meth:`drain_events` gives the events since the last call."""

    def __init__(self, params: OpsParams, n: int, m: int, dt: float, *,
                 grounded_at: np.ndarray):
        params.check()
        self.params = params
        self.n, self.m, self.dt = n, m, dt
        self.pads = Places(m, params.pads)
        self.stands = Places(m, params.stands)
        self.phase = np.zeros(n, dtype=np.int8)
        self.ready_at = np.zeros(n, dtype=np.int64)  # step at which the ground phase ends
        self.pad = np.full(n, -1, dtype=np.int64)  # pad held (parked, rolling or cleared)
        self.stand = np.full(n, -1, dtype=np.int64)
        self.on = np.zeros(n, dtype=np.int8)  # AIR, PAD or STAND
        self.parked_since = np.zeros(n)  # [s] for the chargers' order
        self.level = np.zeros(n, dtype=np.int64)  # level chosen for a takeoff roll
        self.hold_since = np.full(n, np.nan)
        self.hold_vp = np.full(n, -1, dtype=np.int64)  # vertiport held for (holding, cleared)
        self.queues: list[list[int]] = [[] for _ in range(m)]
        self.soc = np.full(n, params.charge_limit_fraction * params.battery_kwh)
        self.soc_min = self.soc.copy()
        self.used_kwh = np.zeros(n)
        self.charged_kwh = np.zeros(n)
        self.step_used = np.zeros(n)  # this step's use and charge, for air-battery.xml
        self.step_charged = np.zeros(n)
        self.charging = np.zeros(n, dtype=bool)
        self.short = np.zeros(n, dtype=bool)  # refused a takeoff for want of energy this step
        self.divert_to = np.full(n, -1, dtype=np.int64)  # emergency diversion of a holder
        self.sent_to = np.full(n, -1, dtype=np.int64)  # a make-room order, until airborne
        self.room_stuck = np.zeros(m, dtype=bool)  # holders wait for room nobody can make
        self.helping = np.full(n, -1, dtype=np.int64)  # stranded passenger an aircraft serves
        self.charging_s = np.zeros(n)
        #: on the planned cruise energy of straight lines: v / (v - the strongest wind), every
        #: leg planned as if flown into that wind (set by the run in a wind; 1 in calm air)
        self.headwind_factor = 1.0
        self.landing_delays: list[float] = []
        self.pad_busy_s = np.zeros(m)  # occupied pad-seconds per vertiport
        self.boardings = np.zeros(m, dtype=np.int64)
        self.landings = np.zeros(m, dtype=np.int64)
        self._events: list[tuple] = []
        # The fleet starts parked: on stands while they last, then on pads. With finite places
        # a start that does not fit is refused (a scenario error the caller reports).
        for a in range(n):
            v = int(grounded_at[a])
            if self.stands.free_count(v):
                self.stand[a] = self.stands.take(v, a)
                self.on[a] = STAND
            elif self.pads.free_count(v):
                self.pad[a] = self.pads.take(v, a)
                self.on[a] = PAD
                self.event(0.0, v, a, "to_pad", self.pad[a])
            else:
                raise ValueError(f"{np.count_nonzero(grounded_at == v)} aircraft start at "
                                 f"vertiport {v}, more than its {params.stands} stands and "
                                 f"{params.pads} pads")

    # -- events --------------------------------------------------------------------------------

    def event(self, t: float, v: int, agent: int, kind: str, pad: int = -1,
              stand: int = -1) -> None:
        self._events.append((t, v, agent, kind, pad, stand))

    def drain_events(self) -> list[tuple]:
        events, self._events = self._events, []
        # a step's events happen at its start or its end; in time order, stably
        return sorted(events, key=lambda e: e[0])

    # -- energy --------------------------------------------------------------------------------

    def use(self, agents: np.ndarray, kwh) -> None:
        if not self.params.battery or not len(agents):
            return
        np.add.at(self.step_used, agents, kwh)
        np.add.at(self.used_kwh, agents, kwh)
        np.subtract.at(self.soc, agents, kwh)
        self.soc_min[agents] = np.minimum(self.soc_min[agents], self.soc[agents])

    def leg_energy_kwh(self, distance_m) -> np.ndarray:
        """Planned energy of one flight over a straight ``distance_m`` (0 m: no flight)."""
        p = self.params
        d = np.asarray(distance_m, float)
        flight = p.takeoff_kwh + self.arrival_kwh(d)
        return np.where(d > 0, flight, 0.0)

    def arrival_kwh(self, distance_m):
        """Planned energy to fly ``distance_m`` in a straight line and land: the margin on the
        cruise, the holding allowance and the landing."""
        p = self.params
        hold_m = p.holding_allowance_s * p.speed_m_s
        margin = p.energy_margin * self.headwind_factor
        return (p.landing_kwh + p.cruise_kwh_per_km
                * (margin * np.asarray(distance_m, float) + hold_m) / 1e3)

    def trip_energy_kwh(self, world, agents: np.ndarray, origin: np.ndarray,
                        destination: np.ndarray) -> np.ndarray:
        """Planned energy for each agent (row) to serve a passenger from ``origin`` to
        ``destination`` (columns), from its state now: finish what it flies (a flying agent
        lands; one carrying someone delivers first), fly to the origin, then to the
        destination. Shape ``(len(agents), len(origin))``; ``destination`` -1 = reach the
        origin only (a repositioning flight)."""
        f, pax = world.fleet, world.passengers
        vx, vy = world.vertiport_x, world.vertiport_y
        agents = np.asarray(agents, dtype=np.int64)
        origin = np.asarray(origin, dtype=np.int64)
        destination = np.asarray(destination, dtype=np.int64)
        x, y = f.x[agents].copy(), f.y[agents].copy()
        owed = np.zeros(len(agents))
        flying = f.grounded_at[agents] < 0
        carrying = f.passenger[agents] >= 0
        # A carrying agent first flies to its passenger's destination and lands there.
        dest = pax.destination[np.maximum(f.passenger[agents], 0)]
        to_dest = np.hypot(vx[dest] - x, vy[dest] - y)
        owed[carrying] = np.where(flying[carrying], self.arrival_kwh(to_dest[carrying]),
                                  self.leg_energy_kwh(to_dest[carrying]))
        x[carrying], y[carrying] = vx[dest[carrying]], vy[dest[carrying]]
        free_flying = flying & ~carrying
        to_origin = np.hypot(vx[origin][None, :] - x[:, None], vy[origin][None, :] - y[:, None])
        reach = self.leg_energy_kwh(to_origin)
        # An agent already airborne has taken off: it owes only the landing and the cruise.
        reach[free_flying] = self.arrival_kwh(to_origin)[free_flying]
        ride = np.where(destination >= 0, self.leg_energy_kwh(
            np.hypot(vx[np.maximum(destination, 0)] - vx[origin],
                     vy[np.maximum(destination, 0)] - vy[origin])), 0.0)
        return owed[:, None] + reach + ride[None, :]

    def affordable(self, world, agents, origin, destination) -> np.ndarray:
        """Trips an agent can finish with its reserve intact (all True without a battery)."""
        agents = np.asarray(agents, dtype=np.int64)
        shape = (len(agents), len(np.atleast_1d(origin)))
        if not self.params.battery:
            return np.ones(shape, dtype=bool)
        reserve = self.params.reserve_fraction * self.params.battery_kwh
        need = self.trip_energy_kwh(world, agents, origin, destination)
        return self.soc[agents, None] - need >= reserve

    def out_of_range(self, world) -> np.ndarray:
        """Passengers no aircraft can fly: even a fully charged one standing at the origin
        would plan below the reserve for the ride alone (a remote pair of vertiports)."""
        p = self.params
        if not p.battery:
            return np.empty(0, dtype=np.int64)
        pax = world.passengers
        d = np.hypot(world.vertiport_x[pax.destination] - world.vertiport_x[pax.origin],
                     world.vertiport_y[pax.destination] - world.vertiport_y[pax.origin])
        budget = (p.charge_limit_fraction - p.reserve_fraction) * p.battery_kwh
        return np.flatnonzero(self.leg_energy_kwh(d) > budget)

    # -- charging ------------------------------------------------------------------------------

    def stop_charging(self, agents, t: float, world) -> None:
        for a in np.asarray(agents, dtype=np.int64).tolist():
            if self.charging[a]:
                self.charging[a] = False
                self.event(t, int(world.fleet.grounded_at[a]), a, "charge_end", self.pad[a],
                           self.stand[a])

    def charge(self, world, t: float) -> None:
        """Charge for the step that ends at ``t``: parked, idle aircraft below the limit, up to
        ``chargers`` at a time per vertiport, first come first served (by the time parked)."""
        p = self.params
        if not p.battery:
            return
        f = world.fleet
        limit = p.charge_limit_fraction * p.battery_kwh
        grounded = (f.grounded_at >= 0) & (self.phase == READY)
        idle = grounded & (f.passenger < 0) & (f.assigned < 0) & (
            (f.target < 0) | (f.target == f.grounded_at))
        # parked since the step began: one that landed (or ended its roll) at t charges from t
        wanting = ((idle | (grounded & self.short)) & (self.soc < limit - 1e-9)
                   & (self.parked_since <= t - self.dt + 1e-9))
        self.short[:] = False
        # not charged in this step: the charge ended at its start
        self.stop_charging(np.flatnonzero(self.charging & ~wanting), t - self.dt, world)
        candidates = np.flatnonzero(wanting & ~self.charging)
        if len(candidates):
            # aircraft on a pad first (they block it), then first come first served
            order = candidates[np.lexsort((candidates, self.parked_since[candidates],
                                           self.on[candidates] != PAD))]
            busy = np.bincount(f.grounded_at[self.charging], minlength=self.m)
            for a in order.tolist():
                v = int(f.grounded_at[a])
                if p.chargers and busy[v] >= p.chargers:
                    # one on a pad may take the charger of one on a stand
                    on_stand = np.flatnonzero(self.charging & (f.grounded_at == v)
                                              & (self.on == STAND))
                    if self.on[a] != PAD or not len(on_stand):
                        continue
                    self.stop_charging(on_stand[-1:], t, world)
                    busy[v] -= 1
                busy[v] += 1
                self.charging[a] = True
                self.event(t - self.dt, v, a, "charge_start", self.pad[a], self.stand[a])
        on = np.flatnonzero(self.charging)
        if len(on):
            add = np.minimum(p.charger_kw * self.dt / 3600.0, limit - self.soc[on])
            self.soc[on] += add
            self.charged_kwh[on] += add
            self.step_charged[on] += add
            self.charging_s[on] += self.dt
            self.stop_charging(on[self.soc[on] >= limit - 1e-9], t, world)

    # -- idle aircraft ------------------------------------------------------------------------

    def constrain_idle(self, world) -> None:
        """After any assignment policy: the rules for aircraft with no passenger and no
        assignment (the same for every policy).

        * **Range**: one sent to a vertiport it cannot reach with its reserve intact stays
          (and charges), or in the air heads for the nearest vertiport it can reach.
        * **Room**: with finite stands, one is not sent to a vertiport whose free stands are
          all claimed by aircraft already bound there; it stays, or heads for the nearest
          vertiport with room.
        * **Make room**: while aircraft hold for a vertiport whose stands are all needed, as
          many idle aircraft parked there as are short (those on pads first, then the
          longest parked) leave for the nearest vertiport with room they can reach.
        """
        f = world.fleet
        idle = (f.passenger < 0) & (f.assigned < 0)
        if self.params.battery:
            self._help_stranded(world, idle)
        # a make-room order stands until the aircraft is airborne (or is given a passenger)
        ordered = np.flatnonzero((self.sent_to >= 0) & idle & (f.grounded_at >= 0))
        f.target[ordered] = self.sent_to[ordered]
        self.sent_to[~idle | (f.grounded_at < 0)] = -1
        pickups = np.zeros(self.m, dtype=bool)  # a non-exclusive policy's pickup flights
        pickups[world.passengers.origin[world.passengers.waiting()]] = True
        moving = np.flatnonzero(idle & (f.target >= 0) & (f.target != f.grounded_at)
                                & (self.sent_to < 0))
        room = self._room(world)
        for a in moving.tolist():
            v = int(f.target[a])
            # _room counts an aircraft already flying there: not against itself
            own = int(f.grounded_at[a] < 0)
            if self._can_reach(world, a, v) and (room[v] + own > 0 or pickups[v]):
                continue
            room[v] += 1  # it no longer claims a stand there
            if f.grounded_at[a] >= 0:
                f.target[a] = f.grounded_at[a]
            else:
                f.target[a] = self._nearest_with_room(world, a, room)
            room[f.target[a]] -= 1
        self.room_stuck[:] = False
        for v in range(self.m):
            queue = self.queues[v]
            if not queue or self.stands.unlimited:
                continue
            here = (f.grounded_at == v) & (self.phase == READY)
            leaving = int(np.count_nonzero(here & (f.target >= 0) & (f.target != v)))
            short = len(queue) - max(self.landing_room(world, v), 0) - leaving
            if short <= 0:
                continue
            sent = 0
            # idle aircraft parked here, those on pads first, then the longest parked; not one
            # charging or kept for a stranded passenger (it is getting ready to serve)
            parked = np.flatnonzero(here & idle & ((f.target < 0) | (f.target == v))
                                    & ~self.charging & (self.helping < 0))
            parked = parked[np.lexsort((parked, self.parked_since[parked],
                                        self.on[parked] != PAD))]
            for a in parked[:short].tolist():
                u = self._nearest_with_room(world, a, room, exclude=v)
                if u != v:
                    f.target[a] = u
                    self.sent_to[a] = u
                    room[u] -= 1
                    sent += 1
            # nobody can make room (no vertiport in reach has any): landings may park on a
            # pad here (departures swap with them), or the holders would wait for ever
            self.room_stuck[v] = sent == 0 and leaving == 0

    def _help_stranded(self, world, idle: np.ndarray) -> None:
        """**Stranded passengers** (batteries): a waiting passenger whose trip no aircraft can
        afford from where it is now (a remote origin, every aircraft too far or too low) gets
        the nearest idle grounded aircraft that can reach its origin; it flies there, charges
        and serves it (boarding waits until the trip is affordable). The order stands while
        the passenger waits and the aircraft has nothing else to do."""
        f, pax = world.fleet, world.passengers
        j = self.helping
        if not len(pax):  # nobody to help (and nothing to look up)
            j[:] = -1
            return
        done = (j >= 0) & ((pax.state[np.maximum(j, 0)] != WAITING_STATE) | ~idle)
        self.helping[done] = -1
        waiting = pax.waiting()
        unclaimed = waiting[pax.agent[waiting] < 0]
        helped = set(self.helping[self.helping >= 0].tolist())
        unclaimed = np.asarray([k for k in unclaimed.tolist() if k not in helped],
                               dtype=np.int64)
        if len(unclaimed):
            key = pax.origin[unclaimed] * self.m + pax.destination[unclaimed]
            pairs, column = np.unique(key, return_inverse=True)
            can = self.affordable(world, np.arange(f.n), pairs // self.m, pairs % self.m)
            stranded = unclaimed[~can.any(axis=0)[column.reshape(-1)]]
            free = idle & (f.grounded_at >= 0) & (self.phase == READY) & (self.helping < 0)
            for k in stranded.tolist():
                o = int(pax.origin[k])
                agents = np.flatnonzero(free)
                if not len(agents):
                    break
                d = np.hypot(world.vertiport_x[o] - f.x[agents],
                             world.vertiport_y[o] - f.y[agents])
                for a in agents[np.argsort(d, kind="stable")].tolist():
                    if f.grounded_at[a] == o or self._can_reach(world, a, o):
                        self.helping[a] = k
                        free[a] = False
                        break
        on = np.flatnonzero(self.helping >= 0)
        f.target[on] = pax.origin[self.helping[on]]

    def landing_room(self, world, v: int) -> int:
        """Stands at ``v`` free for one more landing: free stands less the aircraft that will
        need one (on a pad and not leaving, or cleared to land there); large when unlimited.
        A landing is only admitted into this room, so that it never parks on a pad that
        departures need (the gridlock of full stands and pads)."""
        if self.stands.unlimited:
            return 1 << 30
        f = world.fleet
        on_pad = (self.on == PAD) & (f.grounded_at == v) & (self.phase != TAKING_OFF)
        # cleared to land there, or admitted to land this step: airborne with a pad there
        inbound = (f.grounded_at < 0) & (self.pad >= 0) & (self.hold_vp == v)
        return self.stands.free_count(v) - int(on_pad.sum()) - int(inbound.sum())

    def _room(self, world) -> np.ndarray:
        """Free stands per vertiport less the aircraft flying there (large when unlimited)."""
        if self.stands.unlimited:
            return np.full(self.m, 1 << 30)
        f = world.fleet
        free = self.params.stands - self.stands.occupied()
        inbound = f.flying & (f.target >= 0)
        return free - np.bincount(f.target[inbound], minlength=self.m)

    def _can_reach(self, world, a: int, v: int) -> bool:
        if not self.params.battery:
            return True
        return bool(self.affordable(world, [a], [v], [-1])[0, 0])

    def _nearest_with_room(self, world, a: int, room: np.ndarray, exclude: int = -1) -> int:
        """The nearest vertiport with room that ``a`` can reach; if none, the nearest one
        (``exclude``: not this one, unless nothing else will do)."""
        f = world.fleet
        d = np.hypot(world.vertiport_x - f.x[a], world.vertiport_y - f.y[a])
        order = np.argsort(d, kind="stable")
        for v in order.tolist():
            if v != exclude and room[v] > 0 and self._can_reach(world, a, v):
                return v
        if exclude >= 0:
            return exclude
        return int(order[0])

    # -- pads and holding ----------------------------------------------------------------------

    def account_pads(self) -> None:
        """Occupied pad time of the step just flown (for pad utilisation)."""
        if not self.pads.unlimited:
            occupied = self.pads.holder >= 0
            # a pad reserved for a cleared aircraft still in the air is not occupied yet
            if occupied.any():
                holders = self.pads.holder[occupied]
                occupied[occupied] = self.phase[holders] != CLEARED
            self.pad_busy_s += occupied.sum(axis=1) * self.dt

    def _park(self, a: int, v: int, t: float) -> None:
        """From its pad to a free stand, freeing the pad; or stay on the pad."""
        if self.on[a] == PAD and self.stands.free_count(v):
            self.stand[a] = self.stands.take(v, a)
            self.event(t, v, a, "to_stand", self.pad[a], self.stand[a])
            self.pads.release(v, int(self.pad[a]))
            self.pad[a] = -1
            self.on[a] = STAND

    def screen_landings(self, world, landing: np.ndarray, t: float) -> np.ndarray:
        """The landings the pads allow now (a boolean mask like ``landing``). A lander takes a
        free pad at once (so a second lander this step sees it taken); one that finds none, or
        others already waiting, joins the vertiport's queue and holds."""
        f = world.fleet
        self.release_queues(world, t)  # first drop holders re-targeted this step
        allowed = landing.copy()
        for a in np.flatnonzero(landing).tolist():
            v = int(f.target[a])
            if self.phase[a] == CLEARED or self.pads.unlimited:
                continue
            if (self.phase[a] != HOLDING and not self.queues[v] and self.pads.free_count(v)
                    and self.landing_room(world, v) > 0):
                self.pad[a] = self.pads.take(v, a)
                self.hold_vp[a] = v  # counted against the stand room until it lands
                continue
            allowed[a] = False
            if self.phase[a] != HOLDING:
                self.phase[a] = HOLDING
                self.hold_since[a] = t
                self.hold_vp[a] = v
                self.queues[v].append(a)
                self.event(t, v, a, "hold_start")
        return allowed

    def land(self, world, agents: np.ndarray, t: float, step: int) -> None:
        """``agents`` touched down at ``t`` (step ``step``) on their targets."""
        f = world.fleet
        for a in agents.tolist():
            v = int(f.grounded_at[a])
            held = np.isfinite(self.hold_since[a])
            self.landing_delays.append(t - float(self.hold_since[a]) if held else 0.0)
            self.hold_since[a] = np.nan
            self.hold_vp[a] = -1
            self.divert_to[a] = -1
            self.landings[v] += 1
            self.event(t, v, a, "land", self.pad[a])
            self.on[a] = PAD
            self.parked_since[a] = t
            self.phase[a] = LANDING
            self.ready_at[a] = step + steps_of(self.params.landing_s, self.dt)
        self.use(agents, self.params.landing_kwh)

    def release_queues(self, world, t: float) -> None:
        """Holders (and cleared aircraft) given another target leave; then each free pad is
        reserved for the head of its vertiport's queue, which is cleared to land."""
        f = world.fleet
        for a in np.flatnonzero((self.phase == CLEARED) & (f.target != self.hold_vp)).tolist():
            v = int(self.hold_vp[a])
            self.pads.release(v, int(self.pad[a]))
            self._leave_hold(a, v, t)
        for v in range(self.m):
            queue = self.queues[v]
            if not queue:
                continue
            for a in [a for a in queue if f.target[a] != v]:
                queue.remove(a)
                self._leave_hold(a, v, t)
                self.event(t, v, a, "hold_end")
            low = [a for a in queue if self._short_of_energy(world, a)]
            if low:  # aircraft short of energy land first (in their own order)
                queue[:] = low + [a for a in queue if a not in low]
            if low and not self.pads.free_count(v):
                # ... or, with no pad free here, divert to the nearest vertiport that can take
                # them now (a passenger on board stays on board)
                for a in list(low):
                    u = self._diversion(world, a, v)
                    if u >= 0:  # cleared at once to land there, on a pad kept for it
                        queue.remove(a)
                        self.event(t, v, a, "hold_end")
                        self.pad[a] = self.pads.take(u, a)
                        self.phase[a] = CLEARED
                        self.hold_vp[a] = u
                        self.divert_to[a] = u
                        f.target[a] = u
                low = [a for a in low if a in queue]
            # ... at the next free pad even when no stand is free for them (they may have to
            # stay on it): the reserve comes first
            while queue and self.pads.free_count(v) > 0 and (
                    self.landing_room(world, v) > 0 or queue[0] in low or self.room_stuck[v]):
                a = queue.pop(0)
                self.pad[a] = self.pads.take(v, a)
                self.phase[a] = CLEARED
                self.event(t, v, a, "hold_end", self.pad[a])

    def _diversion(self, world, a: int, v: int) -> int:
        """The nearest other vertiport with a free pad, room and no queue that ``a`` reaches
        with its reserve intact; -1 if none."""
        f, p = world.fleet, self.params
        d = np.hypot(world.vertiport_x - f.x[a], world.vertiport_y - f.y[a])
        for u in np.argsort(d, kind="stable").tolist():
            if u == v or self.queues[u] or not self.pads.free_count(u) \
                    or self.landing_room(world, u) <= 0:
                continue
            need = (p.landing_kwh + p.cruise_kwh_per_km * (p.energy_margin * self.headwind_factor)
                    * d[u] / 1e3)
            if self.soc[a] - need >= p.reserve_fraction * p.battery_kwh:
                return int(u)
        return -1

    def _short_of_energy(self, world, a: int) -> bool:
        """A holder whose charge, less a landing from one more circle, would dip into the
        reserve."""
        p = self.params
        if not p.battery:
            return False
        f = world.fleet
        v = int(self.hold_vp[a])
        circle_m = 2 * math.pi * p.speed_m_s / world.params.omega_max_rad_s
        d = np.hypot(world.vertiport_x - f.x[a], world.vertiport_y - f.y[a])
        others = np.delete(d, v)
        # one more circle, coming round to land once cleared, or the flight to the nearest
        # other vertiport, whichever is longer: it is short while a diversion is still possible
        # (and not the moment it arrives, since that is below the holding allowance a
        # departure is checked for)
        margin = p.energy_margin * self.headwind_factor
        away = margin * float(others.min()) if len(others) else 0.0
        back = circle_m + d[v] * self.headwind_factor
        need = p.landing_kwh + p.cruise_kwh_per_km * max(back, away) / 1e3
        return self.soc[a] - need < p.reserve_fraction * p.battery_kwh

    def _leave_hold(self, a: int, v: int, t: float) -> None:
        """A diversion: the aircraft was given another target while holding or cleared."""
        self.phase[a] = READY
        self.pad[a] = -1
        self.landing_delays.append(t - float(self.hold_since[a]))
        self.hold_since[a] = np.nan
        self.hold_vp[a] = -1

    def holding(self) -> np.ndarray:
        return np.flatnonzero(self.phase == HOLDING)

    def blocking(self, world, agents: np.ndarray) -> np.ndarray:
        """Which of the grounded ``agents`` hold a place that aircraft holding for their
        vertiport need: a pad, or a stand when the holders wait for stand room. Such a
        departure is never held on the ground (by flight-level selection or ground holding):
        otherwise two vertiports whose stands hold departures for each other lock up."""
        v = world.fleet.grounded_at[agents]
        out = np.zeros(len(agents), dtype=bool)
        for k, (a, u) in enumerate(zip(agents.tolist(), v.tolist(), strict=True)):
            if self.queues[u]:
                out[k] = self.on[a] == PAD or self.landing_room(world, u) <= 0
        return out

    # -- the ground phases ---------------------------------------------------------------------

    def boarded(self, agents: np.ndarray, t: float, step: int, world) -> None:
        """``agents`` took their passenger on board at ``t``."""
        f = world.fleet
        self.stop_charging(agents, t, world)
        steps = steps_of(self.params.board_s, self.dt)
        for a in agents.tolist():
            v = int(f.grounded_at[a])
            self.boardings[v] += 1
            self.event(t, v, a, "board", self.pad[a], self.stand[a])
        if steps:
            self.phase[agents] = BOARDING
            self.ready_at[agents] = step + steps

    def admit_departures(self, world, agents: np.ndarray) -> np.ndarray:
        """Ground holding (as air traffic control's ground delay): a departure bound for a
        vertiport where as many aircraft already hold as it has pads waits on the ground,
        unless it sits on a pad others hold for. Returns the mask of those that may go."""
        f = world.fleet
        go = np.ones(len(agents), dtype=bool)
        if not len(agents):
            return go
        if not self.pads.unlimited:
            waiting = np.asarray([len(q) for q in self.queues])
            go = (waiting[f.target[agents]] < self.params.pads) | self.blocking(world, agents)
        if self.params.battery:
            # no takeoff without the energy for the flight and the reserve (an aircraft that
            # diverted with a passenger on board charges first, see charge())
            for k, a in enumerate(agents.tolist()):
                if not self._can_reach(world, a, int(f.target[a])):
                    go[k] = False
                    self.short[a] = True
        return go

    def start_takeoffs(self, world, agents: np.ndarray, levels: np.ndarray, t: float,
                       step: int) -> tuple[np.ndarray, np.ndarray]:
        """Ready ``agents`` cleared by flight-level selection want to leave: each needs a pad
        (the one it is parked on, or a free one; landings were served first). Returns the
        agents and levels that leave now (the others roll for ``takeoff_s`` or wait)."""
        f = world.fleet
        steps = steps_of(self.params.takeoff_s, self.dt)
        now, now_levels = [], []
        departing = set(agents.tolist())
        for a, level in zip(agents.tolist(), levels.tolist(), strict=True):
            v = int(f.grounded_at[a])
            if self.on[a] != PAD:
                if self.pads.free_count(v):
                    self.pad[a] = self.pads.take(v, a)
                    self.event(t, v, a, "to_pad", self.pad[a], self.stand[a])
                    self.stands.release(v, int(self.stand[a]))
                elif not self._swap(world, a, v, t, departing):
                    continue  # waits on its stand for a pad
                self.stand[a] = -1
                self.on[a] = PAD
            self.stop_charging([a], t, world)
            if steps:
                self.phase[a] = TAKING_OFF
                self.ready_at[a] = step + steps
                self.level[a] = level
            else:
                now.append(a)
                now_levels.append(level)
        return np.asarray(now, dtype=np.int64), np.asarray(now_levels, dtype=np.int64)

    def _swap(self, world, a: int, v: int, t: float, departing: set) -> bool:
        """No pad free: a departure on a stand changes places with an aircraft parked on a pad
        (no stand was free for it when it landed), which is towed into the departure's stand;
        otherwise stands full of departures and pads full of parked aircraft lock each other."""
        f = world.fleet
        parked = np.flatnonzero((self.on == PAD) & (f.grounded_at == v) & (self.phase == READY))
        parked = [b for b in parked.tolist() if b != a and b not in departing]
        if not parked:
            return False
        b = parked[0]
        pad, stand = int(self.pad[b]), int(self.stand[a])
        self.event(t, v, b, "to_stand", pad, stand)
        self.event(t, v, a, "to_pad", pad, stand)
        self.pad[a], self.pad[b] = pad, -1
        self.stand[b] = stand
        self.on[b] = STAND
        if pad >= 0:
            self.pads.holder[v, pad] = a
        if stand >= 0:
            self.stands.holder[v, stand] = b
        return True

    def rolled(self, world, step: int) -> np.ndarray:
        """Aircraft whose takeoff roll ends at ``step`` and that still have somewhere to go;
        one re-assigned to stay stops rolling and parks again."""
        f = world.fleet
        done = np.flatnonzero((self.phase == TAKING_OFF) & (self.ready_at <= step))
        stay = done[(f.target[done] < 0) | (f.target[done] == f.grounded_at[done])]
        self.phase[stay] = READY
        return done[~np.isin(done, stay)]

    def depart(self, world, agents: np.ndarray, t: float) -> None:
        """``agents`` are airborne from ``t``: their pads are free."""
        f = world.fleet
        for a in agents.tolist():
            v = int(f.grounded_at[a])
            self.event(t, v, a, "takeoff", self.pad[a])
            self.pads.release(v, int(self.pad[a]))
            self.stands.release(v, int(self.stand[a]))
            self.pad[a] = self.stand[a] = -1
        self.on[agents] = AIR
        self.sent_to[agents] = -1
        self.phase[agents] = READY
        self.use(agents, self.params.takeoff_kwh)

    def settle(self, world, t: float, step: int) -> np.ndarray:
        """Timed ground phases ending at ``step`` (time ``t``): a landing roll ends (the
        aircraft parks; one carrying a passenger to here starts alighting), alighting ends (the
        passenger is delivered), boarding ends. Parked aircraft left on a pad move to a stand
        when one frees. Returns the agents whose passenger is delivered now."""
        f = world.fleet
        pax = world.passengers
        delivered = []
        alight = steps_of(self.params.alight_s, self.dt)
        for a in np.flatnonzero((self.phase == LANDING) & (self.ready_at <= step)).tolist():
            v = int(f.grounded_at[a])
            self._park(a, v, t)
            self.parked_since[a] = t
            j = int(f.passenger[a])
            if j >= 0 and pax.destination[j] == v:
                self.event(t, v, a, "alight", self.pad[a], self.stand[a])
                if alight:
                    self.phase[a] = ALIGHTING
                    self.ready_at[a] = step + alight
                    continue
                delivered.append(a)
            self.phase[a] = READY
        done = np.flatnonzero((self.phase == ALIGHTING) & (self.ready_at <= step))
        delivered.extend(done.tolist())
        self.phase[done] = READY
        self.phase[(self.phase == BOARDING) & (self.ready_at <= step)] = READY
        for a in np.flatnonzero((self.on == PAD) & (self.phase == READY)).tolist():
            self._park(a, int(f.grounded_at[a]), t)
        return np.asarray(sorted(delivered), dtype=np.int64)
