"""AirTaxiSim: one step of the whole air model. Imports nothing from SUMO.

A step advances the world from ``t`` to ``t + dt`` in this order (all array operations):

1. **Arrivals**: passengers whose arrival time is ``<= t`` start waiting.
2. **Boarding** (agents grounded at ``t``): an agent assigned to a passenger waiting where it
   stands boards that passenger; an agent with no passenger and no exclusive assignment boards the
   longest-waiting passenger at its vertiport that no other agent is assigned to (for policies
   that re-match every step, a claim by an agent that is not at that vertiport does not count:
   the claim is provisional and the passenger should not wait beside an idle taxi). Boarding takes
   no time (the paper has no loading time).
3. **Assignment** sets every agent's target (``fleet.target``): an agent with a passenger flies
   to its destination; the others follow the assignment policy. Agents just assigned to a
   passenger at the vertiport where they stand board at once (a second boarding pass).
4. **Flight levels**: every grounded agent about to take off gets a level, or is held (-1).
5. **Trajectory**: the joint action (turn rates, landing, takeoff headings), planned knowing
   which departures leave (4 comes first, so no search is spent on an aircraft held on the
   ground).
6. **Dynamics**: taking-off agents leave on their heading and fly one step; flying agents that
   land are put on their target vertiport at ``t + dt`` (a passenger whose destination it is is
   delivered then); the others move by the paper's unicycle equations.
7. **Conflicts** between airborne agents over the step (LOS, NMAC encounters in continuous
   time, see :mod:`atnp_sumo.air.conflicts`), and the authors' cooldown count at ``t + dt``.

:meth:`AirTaxiSim.step` returns a :class:`StepReport` of what happened, so writers and the SUMO
mirror never reach into the simulator.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from atnp_sumo.air.conflicts import CooldownCounter, Encounters, EncounterTracker
from atnp_sumo.air.kinematics import advance, ground_heading
from atnp_sumo.air.operations import READY, TAKING_OFF, steps_of
from atnp_sumo.air.policy import Actions, AssignmentPolicy, FlightLevelPolicy, TrajectoryPolicy
from atnp_sumo.air.world import DELIVERED, FUTURE, RIDING, WAITING, AirWorld

# The phases of a step, timed for the benchmarks and summary.json's timing_s.phases_s.
PHASES = ("assignment", "trajectory", "levels", "dynamics", "conflicts")


class PhaseClock:
    """Wall time per named phase: ``start()``, then ``lap(name)`` at the end of each phase."""

    def __init__(self, names):
        self.totals = dict.fromkeys(names, 0.0)
        self._last = 0.0

    def start(self) -> None:
        self._last = time.perf_counter()

    def lap(self, name: str) -> None:
        now = time.perf_counter()
        self.totals[name] += now - self._last
        self._last = now


@dataclass
class StepReport:
    t_end: float  # [s] time the step ended at
    boarded: np.ndarray  # passenger indices picked up at the step's start
    delivered: np.ndarray  # passenger indices delivered at t_end
    took_off: np.ndarray  # agent indices
    landed: np.ndarray  # agent indices
    held: np.ndarray  # agent indices held on the ground by flight-level selection
    events: dict[str, Encounters]  # new LOS / NMAC encounters at t_end
    #: vertiport events of the step (air.operations): (t, vertiport, agent, kind, pad, stand)
    operations: list = field(default_factory=list)


@dataclass
class _Departures:
    """Phase 4's decision for one step, made before the plan (:meth:`AirTaxiSim.clear`)."""

    wanting: np.ndarray  # agents that asked to take off (grounded, ready)
    departing: np.ndarray  # those cleared to leave, in agent order
    levels: np.ndarray  # the level of each cleared one
    held: np.ndarray  # those kept on the ground (flight-level selection or ground holding)


class AirTaxiSim:
    """Owns the world and applies the three phases' decisions, one ``dt`` at a time."""

    def __init__(self, world: AirWorld, assignment: AssignmentPolicy,
                 flight_level: FlightLevelPolicy, trajectory: TrajectoryPolicy):
        self.world = world
        self.assignment = assignment
        self.flight_level = flight_level
        self.trajectory = trajectory
        p = world.params
        thresholds = {"los": p.los_m, "nmac": p.nmac_m}
        self.tracker = EncounterTracker(thresholds)  # continuous time (the project's metric)
        self.cooldown = CooldownCounter(thresholds)  # the authors' rule (the paper's tables)
        self.cooldown.start(world.t, world.fleet.n)
        # Time is kept as a whole number of steps, so it never drifts from k * dt (SUMO's clock
        # counts milliseconds; a float sum of dt would slip past it after thousands of steps).
        self.steps = 0
        self.t0 = world.t
        self._clock = PhaseClock(PHASES)
        # what the phases of the step under way hand on (see step())
        self._boarded = np.empty(0, np.int64)
        self._holding = self._hold_targets = np.empty(0, np.int64)
        self._departures: _Departures | None = None

    @property
    def phase_s(self) -> dict[str, float]:
        """Wall seconds spent so far in each phase of :meth:`step` (:data:`PHASES`)."""
        return dict(self._clock.totals)

    @property
    def finished(self) -> bool:
        return bool(np.all(self.world.passengers.settled))

    def _release_arrivals(self) -> None:
        pax, t = self.world.passengers, self.world.t
        newly = int(np.searchsorted(pax.time_s, t, side="right"))
        if newly > pax.released:
            arriving = pax.state[pax.released:newly]  # a view: cancelled ones stay cancelled
            arriving[arriving == FUTURE] = WAITING
            pax.released = newly

    def _board(self) -> np.ndarray:
        w = self.world
        f, pax = w.fleet, w.passengers
        grounded = (f.grounded_at >= 0) & (f.passenger < 0)
        ops = w.ops
        if ops is not None:
            grounded &= ops.phase == READY
        boarded = []
        # Assigned agents standing at their passenger's origin.
        ready = np.flatnonzero(grounded & (f.assigned >= 0))
        if len(ready):
            j = f.assigned[ready]
            here = (pax.state[j] == WAITING) & (pax.origin[j] == f.grounded_at[ready])
            agents, j = ready[here], j[here]
            f.passenger[agents] = j
            f.assigned[agents] = -1
            pax.state[j] = RIDING
            pax.agent[j] = agents
            pax.pickup_s[j] = w.t
            boarded.append(j)
        # Uncommitted agents take the oldest unclaimed passenger at their vertiport.
        spare = np.flatnonzero(grounded & (f.assigned < 0) & (f.passenger < 0))
        if len(spare):
            waiting = pax.waiting()
            claimer = pax.agent[waiting]
            unclaimed = claimer < 0
            if self.assignment.rematches:
                # A provisional claim by an agent that is not standing here does not count.
                unclaimed |= f.grounded_at[np.maximum(claimer, 0)] != pax.origin[waiting]
            waiting = waiting[unclaimed]
            if len(waiting) and ops is not None and ops.params.battery:
                j = self._board_affordable(spare, waiting)
                if len(j):
                    boarded.append(j)
            elif len(waiting):
                # Rank the unclaimed passengers per vertiport (oldest first) and the spare
                # agents per vertiport (lowest index first), then pair equal ranks.
                j_order = waiting[np.lexsort((waiting, pax.origin[waiting]))]
                j_vp = pax.origin[j_order]
                j_rank = np.arange(len(j_order)) - np.searchsorted(j_vp, j_vp)
                a_order = spare[np.lexsort((spare, f.grounded_at[spare]))]
                a_vp = f.grounded_at[a_order]
                a_rank = np.arange(len(a_order)) - np.searchsorted(a_vp, a_vp)
                key_j = j_vp * (len(pax) + 1) + j_rank
                key_a = a_vp * (len(pax) + 1) + a_rank
                common, ij, ia = np.intersect1d(key_j, key_a, return_indices=True)
                if len(common):
                    j, agents = j_order[ij], a_order[ia]
                    stale = pax.agent[j]
                    f.assigned[stale[stale >= 0]] = -1  # those claims are void now
                    f.passenger[agents] = j
                    pax.state[j] = RIDING
                    pax.agent[j] = agents
                    pax.pickup_s[j] = w.t
                    boarded.append(j)
        if not boarded:
            return np.empty(0, np.int64)
        boarded = np.sort(np.concatenate(boarded))
        if ops is not None:
            ops.boarded(pax.agent[boarded], w.t, self.steps, w)
        return boarded

    def _board_affordable(self, spare: np.ndarray, waiting: np.ndarray) -> np.ndarray:
        """With batteries: each spare agent (lowest index first) boards the oldest unclaimed
        passenger at its vertiport whose trip it can finish with its reserve intact."""
        w = self.world
        f, pax = w.fleet, w.passengers
        taken = []
        free = np.ones(len(waiting), dtype=bool)
        for a in spare.tolist():
            here = np.flatnonzero(free & (pax.origin[waiting] == f.grounded_at[a]))
            if not len(here):
                continue
            ok = w.ops.affordable(w, [a], pax.origin[waiting[here]],
                                  pax.destination[waiting[here]])[0]
            if not ok.any():
                continue
            k = here[int(np.argmax(ok))]
            free[k] = False
            j = int(waiting[k])
            stale = pax.agent[j]
            if stale >= 0:
                f.assigned[stale] = -1
            f.passenger[a] = j
            pax.state[j] = RIDING
            pax.agent[j] = a
            pax.pickup_s[j] = w.t
            taken.append(j)
        return np.asarray(taken, dtype=np.int64)

    def step(self) -> StepReport:
        """One whole step: :meth:`begin`, :meth:`assign`, :meth:`clear`, :meth:`plan`, then
        :meth:`finish`.

        They are public so that an outside decision (:mod:`atnp_sumo.env`) can take the
        place of a policy's: the assignment through :meth:`assign`'s ``override``, the joint
        trajectory action by calling :meth:`finish` with it instead of :meth:`plan`'s
        (:meth:`plan` and :meth:`finish` call :meth:`clear` when it was not called).
        """
        self.begin()
        self.assign()
        self.clear()
        return self.finish(self.plan())

    def begin(self) -> None:
        """Phases 1-2: the step's arrivals and the boardings before the assignment."""
        w = self.world
        ops = w.ops
        clock = self._clock
        clock.start()
        if ops is not None:
            ops.step_used[:] = 0.0
            ops.step_charged[:] = 0.0
        self._departures = None
        self._release_arrivals()
        self._boarded = self._board()
        clock.lap("assignment")

    def assign(self, override: Callable[[AirWorld], None] | None = None) -> None:
        """Phase 3: the assignment policy sets the targets; ``override(world)``, when given, is
        called right after it (before the operations' constraints and the second boarding), to
        change what it decided. Then the targets are made ready for the trajectory plan."""
        w = self.world
        f, pax = w.fleet, w.passengers
        ops = w.ops
        clock = self._clock
        clock.start()
        boarded = self._boarded
        self.assignment.assign(w)
        if override is not None:
            override(w)
        if ops is not None:
            ops.constrain_idle(w)
        again = self._board()  # agents assigned where they stand leave now, not next step
        if len(again):
            boarded = np.sort(np.concatenate([boarded, again]))
        self._boarded = boarded
        # Agents with a passenger always fly to its destination, whatever the policy did.
        riding = f.passenger >= 0
        f.target[riding] = pax.destination[f.passenger[riding]]
        if ops is not None:
            diverting = np.flatnonzero(ops.divert_to >= 0)
            f.target[diverting] = ops.divert_to[diverting]
        clock.lap("assignment")
        if ops is not None:
            # Holding aircraft are traffic to the planners, flying on with no target (they
            # circle, see air.operations); their targets come back in finish().
            self._holding = ops.holding()
            self._hold_targets = f.target[self._holding].copy()
            f.target[self._holding] = -1

    def clear(self) -> None:
        """Phase 4, decided before the trajectory plan: which departures leave this step and on
        which level, and which are held (ground holding, then the flight-level controller and
        its hold rule). The plan then searches only aircraft that do take off.

        The departures asking to leave are the grounded agents with a target elsewhere (every
        trajectory policy's take-offs: the greedy plan's); the levels' inputs (the airborne
        agents' greedy predictions, the departures' bearings) do not depend on the plan."""
        w = self.world
        f = w.fleet
        self._clock.start()
        self._departures = self._decide(self._wanting(
            (f.grounded_at >= 0) & (f.target >= 0) & (f.target != f.grounded_at)))
        self._clock.lap("levels")

    def leaving(self) -> np.ndarray:
        """Bool mask over the fleet of the grounded agents that take off this step, as far as
        :meth:`clear` decided it: the cleared departures (unless a take-off roll of
        ``takeoff_s`` keeps them on the pad), and the rolls that end now."""
        w = self.world
        f = w.fleet
        if self._departures is None:
            self.clear()
        out = np.zeros(f.n, bool)
        ops = w.ops
        if ops is None or not steps_of(ops.params.takeoff_s, ops.dt):
            out[self._departures.departing] = True
        if ops is not None:
            out |= ((ops.phase == TAKING_OFF) & (ops.ready_at <= self.steps)
                    & (f.target >= 0) & (f.target != f.grounded_at))
        return out

    def plan(self) -> Actions:
        """Phase 5's decision: the trajectory policy's joint action for the world as it is,
        knowing which grounded agents leave (:meth:`leaving`)."""
        leaving = self.leaving()
        self._clock.start()
        actions = self.trajectory.plan_for(self.world, leaving)
        self._clock.lap("trajectory")
        return actions

    def finish(self, actions: Actions) -> StepReport:
        """Phases 4-7 with the joint trajectory ``actions`` (modified in place): flight
        levels, dynamics and conflicts; the world moves to ``t + dt``."""
        w = self.world
        clock = self._clock
        if self._departures is None:
            self.clear()
        clock.start()
        departing, held = self._take_off(actions)
        self._departures = None
        land_idx, air_m = self._fly(actions)
        t_end = self.t0 + (self.steps + 1) * w.params.dt_s
        delivered = self._settle(land_idx, air_m, t_end)
        clock.lap("dynamics")
        events = self._conflicts(t_end)
        clock.lap("conflicts")
        w.t = t_end
        self.steps += 1
        return StepReport(t_end, self._boarded, np.sort(delivered), departing, land_idx, held,
                          events, w.ops.drain_events() if w.ops is not None else [])

    def _decide(self, wanting: np.ndarray) -> _Departures:
        """Phase 4's decision for the grounded agents ``wanting`` to take off: the vertiport
        operations' ground holding, then the flight levels (-1: held). Changes nothing in the
        fleet, so it can come before the trajectory plan."""
        w = self.world
        ops = w.ops
        departing = wanting
        ground_held = np.empty(0, np.int64)
        if ops is not None and len(departing):
            admitted = ops.admit_departures(w, departing)
            ground_held, departing = departing[~admitted], departing[admitted]
        held = np.empty(0, np.int64)
        levels = np.empty(0, np.int64)
        if len(departing):
            levels = np.asarray(self.flight_level.choose(w, departing), dtype=np.int64)
            if ops is not None:
                # A departure on a pad that others hold for is never held on the ground (it
                # would block them while they add to the risk that holds it). It flies the
                # level its controller chose when a hold rule after the controller held it
                # (control.holding), else the level of least risk.
                blocking = (levels < 0) & ops.blocking(w, departing)
                risk = getattr(self.flight_level, "last_risk", None)
                if blocking.any():
                    levels[blocking] = (np.argmin(risk[blocking], axis=1) if risk is not None
                                        else 0)
                    chosen = getattr(self.flight_level, "last_chosen", None)
                    if chosen is not None and len(chosen) == len(departing):
                        chose = blocking & (chosen >= 0)
                        levels[chose] = chosen[chose]
            held = departing[levels < 0]
            departing, levels = departing[levels >= 0], levels[levels >= 0]
        if ops is not None:
            held = np.union1d(held, ground_held)
        return _Departures(wanting, departing, levels, held)

    def _wanting(self, takeoff: np.ndarray) -> np.ndarray:
        """The grounded agents asking to take off under the bool mask ``takeoff``, less those
        in a timed ground phase."""
        w = self.world
        wanting = takeoff & (w.fleet.grounded_at >= 0)
        if w.ops is not None:
            wanting &= w.ops.phase == READY
        return np.flatnonzero(wanting)

    def _take_off(self, actions: Actions) -> tuple[np.ndarray, np.ndarray]:
        """Phase 4 applied and the take-offs: the departing agents get the level decided by
        :meth:`clear` (or are held); returns ``(departing, held)``."""
        w = self.world
        f, p = w.fleet, w.params
        ops = w.ops
        if ops is not None:
            actions.takeoff &= ops.phase == READY  # a timed ground phase is under way
        wanting = self._wanting(actions.takeoff)
        decision = self._departures
        if decision is None or not np.isin(wanting, decision.wanting).all():
            # an outside joint action (atnp_sumo.env) asks for a take-off the decision before
            # the plan did not consider: decide for what it asks, as before the plan
            self._clock.start()
            decision = self._decide(wanting)
            self._clock.lap("levels")
        asks = np.zeros(f.n, bool)
        asks[wanting] = True
        go = asks[decision.departing]
        departing, levels = decision.departing[go], decision.levels[go]
        held = decision.held[asks[decision.held]]
        if ops is not None:
            holding = self._holding
            f.target[holding] = self._hold_targets
            actions.omega[holding] = p.omega_max_rad_s
            actions.land[holding] = False
            departing, levels = ops.start_takeoffs(w, departing, levels, w.t, self.steps)
            rolled = ops.rolled(w, self.steps)
            if len(rolled):
                departing = np.concatenate([departing, rolled])
                levels = np.concatenate([levels, ops.level[rolled]])
                order = np.argsort(departing)
                departing, levels = departing[order], levels[order]
                # the heading whose ground track points at the target: crabbed into the wind
                # of the level it climbs to, as every other take-off (calm: the bearing)
                actions.takeoff_heading[rolled] = ground_heading(
                    f.x[rolled], f.y[rolled], w.vertiport_x[f.target[rolled]],
                    w.vertiport_y[f.target[rolled]],
                    wind=w.wind_of(rolled, ops.level[rolled]), speed=p.speed_m_s)
            if len(departing):
                ops.depart(w, departing, w.t)
        if len(departing):
            f.level[departing] = levels
            f.heading[departing] = np.angle(np.exp(1j * actions.takeoff_heading[departing]))
            f.grounded_at[departing] = -1
            w.flight_start_s[departing] = w.t
        return departing, held

    def _fly(self, actions: Actions) -> tuple[np.ndarray, np.ndarray]:
        """Phase 6's motion: landers are put on their vertiport, the others move by the
        unicycle equations; the distances flown are booked. Returns ``(landed, air_m)``, the
        landing agents and each agent's distance through the air this step [m]."""
        w = self.world
        f, p, pax = w.fleet, w.params, w.passengers
        ops = w.ops
        dt = p.dt_s
        flying = f.flying
        landing = flying & actions.land & (f.target >= 0)
        if ops is not None:
            screened = ops.screen_landings(w, landing, w.t)
            denied = landing & ~screened
            actions.omega[denied] = p.omega_max_rad_s  # the first turn of the holding circle
            landing = screened
        moving = flying & ~landing
        # Distance flown this step: a full step for movers, the remaining gap for landers.
        step_m = np.zeros(f.n)
        step_m[moving] = p.step_m
        land_idx = np.flatnonzero(landing)
        vx = w.vertiport_x[f.target[land_idx]]
        vy = w.vertiport_y[f.target[land_idx]]
        step_m[land_idx] = np.hypot(vx - f.x[land_idx], vy - f.y[land_idx])
        wind = w.wind_of(np.arange(f.n))
        nx, ny, nh = advance(f.x, f.y, f.heading, actions.omega, speed=p.speed_m_s, dt=dt,
                             omega_max=p.omega_max_rad_s, mask=moving, wind=wind)
        air_m = step_m
        if wind is not None:
            # Over the ground a mover covers its ground speed's distance; the battery pays for
            # the air distance (airspeed x time), the lander's for the time its gap takes.
            air_m = step_m.copy()
            step_m[moving] = np.hypot(nx[moving] - f.x[moving], ny[moving] - f.y[moving])
            h = f.heading[land_idx]
            ground_speed = np.hypot(p.speed_m_s * np.cos(h) + wind[0][land_idx],
                                    p.speed_m_s * np.sin(h) + wind[1][land_idx])
            air_m[land_idx] = step_m[land_idx] * p.speed_m_s / np.maximum(ground_speed, 1e-9)
        f.x, f.y, f.heading = nx, ny, nh
        f.x[land_idx], f.y[land_idx] = vx, vy
        f.grounded_at[land_idx] = f.target[land_idx]

        w.flown_m += step_m
        carrying = flying & (f.passenger >= 0)
        w.occupied_m[carrying] += step_m[carrying]
        # Time with a customer aboard, flying or held on the ground (as SUMO's taxi device).
        w.occupied_s[f.passenger >= 0] += dt
        w.grounded_s[~flying] += dt  # a take-off this step counts as flying, a landing not yet
        pax.flown_m[f.passenger[carrying]] += step_m[carrying]
        if ops is not None:
            ops.use(np.flatnonzero(flying), air_m[flying] * ops.params.cruise_kwh_per_km / 1e3)
        return land_idx, air_m

    def _settle(self, land_idx: np.ndarray, air_m: np.ndarray, t_end: float) -> np.ndarray:
        """Phase 6's end at ``t_end``: landings, the vertiports' queues and chargers, and the
        passengers delivered (returned, unsorted)."""
        w = self.world
        f, pax = w.fleet, w.passengers
        ops = w.ops
        if ops is None:
            arrived = land_idx[(f.passenger[land_idx] >= 0)]
            arrived = arrived[pax.destination[f.passenger[arrived]] == f.grounded_at[arrived]]
        else:
            ops.land(w, land_idx, t_end, self.steps + 1)
            arrived = ops.settle(w, t_end, self.steps + 1)
            ops.release_queues(w, t_end)
            ops.charge(w, t_end)
            ops.account_pads()
        delivered = f.passenger[arrived]
        pax.state[delivered] = DELIVERED
        pax.dropoff_s[delivered] = t_end
        w.customers[arrived] += 1
        f.passenger[arrived] = -1
        return delivered

    def _conflicts(self, t_end: float) -> dict[str, Encounters]:
        """Phase 7: the encounters of the step ending at ``t_end`` and the authors' cooldown
        check there, on the same pairs."""
        f = self.world.fleet
        return self.tracker.update(t_end, f.x, f.y, f.level, f.flying, cooldown=self.cooldown)
