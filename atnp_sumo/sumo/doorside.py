"""Door-to-door travellers in SUMO, handed to and from the air model on SUMO's clock.

Each traveller ``pK`` of the plan (:mod:`atnp_sumo.sumo.doorplan`) is up to four SUMO persons,
each with SUMO's own stages:

* ``pK.access``, added through libsumo at the departure time: from the origin door to the
  origin vertiport's road position, walking (a route from ``findIntermodalRoute``), riding a
  SUMO ground taxi of the door fleet (``lines="taxi:door"``) or driving its own car (a vehicle
  ``car.pK.access`` that departs when its driver boards, ``depart="triggered"``). When SUMO
  reports it arrived, the traveller is a passenger of the air model from that moment
  (:meth:`~atnp_sumo.runs.airrun.AirRun.arrive`): the air demand comes from SUMO.
* ``pK.egress``, added through libsumo when the air taxi lands: from the destination
  vertiport's road position to the destination door, again walking or riding.
* ``pK.car`` and ``pK.taxi``, the ground alternatives for the same traveller, from the
  route files of :func:`write_alternatives`: door to door in its own car, or by a SUMO ground
  taxi of the alternative fleet (``lines="taxi:alt"``), leaving at the same time.

SUMO's ``taxi:<name>`` lines keep the fleets apart: a ride on ``taxi:door`` is only served by a
taxi whose line is ``taxi:door``. Pedestrians move with SUMO's ``nonInteracting`` model (no
sidewalks on the synthetic lattice: they walk along the roads at their own speed).

Faults, counted and never dropped: a traveller with no road to any vertiport pair (plan) gets no
air trip; SUMO finding no route for a leg, and persons SUMO strands (a taxi reservation it
aborts), are noticed like :class:`~atnp_sumo.sumo.ground.GroundWatch` does: a person waiting to
ride, with no reservation and no vehicle at two checks in a row, is stranded. A stranded access
leg cancels the air trip (the run does not wait for it).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from atnp_sumo.files import atomic_write_text
from atnp_sumo.output.xmlutil import attr, fmt, header
from atnp_sumo.sumo.doorplan import CAR, TAXI, WALK, DoorPlan
from atnp_sumo.sumo.ground import taxi_fleet_xml, taxi_type_xml

#: [s] SUMO's device.taxi.dispatch-keep-unreachable default: how long it keeps a reservation
#: no taxi can reach before it gives up on it
KEEP_UNREACHABLE_S = 3600.0
DOOR_LINE = "taxi:door"
ALT_LINE = "taxi:alt"
DOOR_PREFIX, ALT_PREFIX = "dtaxi", "gtaxi"  # the fleets' vehicle ids
ACCESS, EGRESS, BY_CAR, BY_TAXI = ".access", ".egress", ".car", ".taxi"
#: SUMO options a door-to-door run adds. A* finds the same shortest routes as SUMO's default
#: Dijkstra with fewer edges searched: SUMO's taxi dispatch routes every idle taxi to every
#: new reservation, and that dominates a door-to-door run (measured: 1.8x faster, same taxis).
DOOR_SUMO_OPTIONS = {"pedestrian.model": "nonInteracting", "ignore-route-errors": "true",
                     "routing-algorithm": "astar"}
_STAGE_DRIVING = 3


def _exact(value: float) -> str:
    """A time or position as the run passed it to SUMO: the shortest text that reads back as
    the same double, so a replay inserts each person at the same step."""
    return repr(float(value))


def write_fleets(path: Path, fleets: list[tuple[str, str, np.ndarray]], road_edge, road_pos,
                 *, pickup_s: float, dropoff_s: float) -> None:
    """The taxi type and fleets ``(id prefix, line, vertiport per taxi)`` as a route file."""
    lines = [header("routes", "routes_file.xsd").rstrip("\n"), *taxi_type_xml(pickup_s,
                                                                              dropoff_s)]
    for prefix, line, vertiports in fleets:
        lines += taxi_fleet_xml(prefix, line, vertiports, road_edge, road_pos)
    lines.append("</routes>")
    atomic_write_text(path, "\n".join(lines) + "\n")


def write_alternatives(path: Path, plan: DoorPlan, mode: str, drivable: np.ndarray) -> list[str]:
    """The ground alternative ``mode`` ("car" or "taxi") of every traveller as SUMO persons
    (``pK.car`` riding its triggered car ``car.pK``, or ``pK.taxi`` riding ``taxi:alt``).
    ``drivable[k]``: a road leads from the origin to the destination. Returns the ids of the
    travellers left out (no road): counted by the caller."""
    lines = [header("routes", "routes_file.xsd").rstrip("\n")]
    left_out = []
    for k, pid in enumerate(plan.ids):
        if not drivable[k]:
            left_out.append(pid)
            continue
        o, d = attr(plan.origin_edge[k]), attr(plan.dest_edge[k])
        depart = f"{plan.depart_s[k]:.2f}"
        ends = f'departPos={attr(fmt(plan.origin_pos[k]))}'
        arrive = f'arrivalPos={attr(fmt(plan.dest_pos[k]))}'
        if mode == CAR:
            lines.append(f'    <trip id="car.{pid}" depart="triggered" from={o} to={d} '
                         f'{ends} {arrive}/>')
            lines.append(f'    <person id="{pid}{BY_CAR}" depart="{depart}" {ends}>'
                         f'<ride from={o} to={d} {arrive} lines="car.{pid}"/></person>')
        else:
            lines.append(f'    <person id="{pid}{BY_TAXI}" depart="{depart}" {ends}>'
                         f'<ride from={o} to={d} {arrive} lines="{ALT_LINE}"/></person>')
    lines.append("</routes>")
    atomic_write_text(path, "\n".join(lines) + "\n")
    return left_out


def add_leg(conn, person: str, edge: str, pos: float, to_edge: str, to_pos: float, mode: str,
            depart: float) -> tuple[list[str], str | None]:
    """Add ``person`` to SUMO on one leg, walking, riding the door fleet or driving its own
    car; returns the leg as route-file XML lines, or why SUMO found no way or refused the leg
    (then nothing of it stays in SUMO). The run and its replay both add legs through here: the
    same calls in the same order give the same SUMO (its random draws follow the order persons
    and cars are made)."""
    try:
        return _add_leg(conn, person, edge, pos, to_edge, to_pos, mode, depart)
    except Exception as exc:
        if not _refused(exc):
            raise
        # a car added for a driver SUMO then refused would wait for its driver for good
        for domain, name in ((conn.person, person), (conn.vehicle, f"car.{person}")):
            try:
                domain.remove(name)
            except Exception as gone:
                if not _refused(gone):  # refused: it was never added
                    raise
        return [], f"refused by SUMO: {str(exc).strip()[:200]}"


def _refused(exc: BaseException) -> bool:
    """SUMO refused a call: libsumo and TraCI each raise a TraCIException class of their own
    (TraCI's FatalTraCIError, a lost connection, is not a refusal)."""
    return exc.__class__.__name__ == "TraCIException"


def _add_leg(conn, person: str, edge: str, pos: float, to_edge: str, to_pos: float, mode: str,
             depart: float) -> tuple[list[str], str | None]:
    import libsumo

    if edge == to_edge and to_pos < pos and mode != WALK:
        return [], "destination behind the start on one road edge"
    before = []
    if mode == WALK:
        stages = conn.simulation.findIntermodalRoute(edge, to_edge, modes="", depart=depart,
                                                     departPos=pos, arrivalPos=to_pos)
        if not stages or not any(s.edges for s in stages):
            return [], "no walking route"
        conn.person.add(person, edge, pos, depart=depart)
        for stage in stages:
            conn.person.appendStage(person, stage)
        walks = [s for s in stages if s.edges]
        legs = [f'<walk edges={attr(" ".join(s.edges))}'
                + (f' arrivalPos={attr(_exact(to_pos))}/>' if s is walks[-1] else '/>')
                for s in walks]
    elif mode == TAXI:
        conn.person.add(person, edge, pos, depart=depart)
        conn.person.appendStage(person, libsumo.TraCIStage(
            _STAGE_DRIVING, "", DOOR_LINE, "", [edge, to_edge], arrivalPos=to_pos))
        legs = [f'<ride from={attr(edge)} to={attr(to_edge)} arrivalPos={attr(_exact(to_pos))} '
                f'lines="{DOOR_LINE}"/>']
    else:  # the traveller's own car, leaving when its driver gets in
        route = conn.simulation.findRoute(edge, to_edge)
        if not route.edges:
            return [], "no road route"
        vehicle = f"car.{person}"
        conn.route.add(f"route.{vehicle}", list(route.edges))
        conn.vehicle.add(vehicle, f"route.{vehicle}", depart="triggered",
                         departPos=f"{pos:.2f}", arrivalPos=f"{to_pos:.2f}")
        conn.person.add(person, edge, pos, depart=depart)
        conn.person.appendStage(person, libsumo.TraCIStage(
            _STAGE_DRIVING, "", vehicle, "", [edge, to_edge], arrivalPos=to_pos))
        before = [f'<vehicle id={attr(vehicle)} depart="triggered" departPos="{pos:.2f}" '
                  f'arrivalPos="{to_pos:.2f}"><route edges={attr(" ".join(route.edges))}/>'
                  '</vehicle>']
        legs = [f'<ride from={attr(edge)} to={attr(to_edge)} arrivalPos={attr(_exact(to_pos))} '
                f'lines={attr(vehicle)}/>']
    return [*before, f'<person id={attr(person)} depart={attr(_exact(depart))} '
                     f'departPos={attr(_exact(pos))}>{"".join(legs)}</person>'], None


class DoorSide:
    """The access and egress legs during a co-simulated run (module docstring).

    Called by the air step listener: :meth:`before_air` after every SUMO step (new travellers,
    arrivals at vertiports), :meth:`after_air` after every air step (egress of the delivered);
    :meth:`done` says whether SUMO has nothing left to do for them."""

    def __init__(self, plan: DoorPlan, table, air_run, *, check_period_s: float = 300.0,
                 alternatives: int = 0):
        self.plan = plan
        self.table = table
        self.air_run = air_run
        self.order = np.argsort(plan.depart_s, kind="stable")
        self.next = 0  # travellers [order[:next]] have been added
        self.index = {pid: k for k, pid in enumerate(plan.ids)}
        self.access_arrival_s = np.full(len(plan), np.nan)  # SUMO's report of the vertiport
        self.unroutable: dict[str, str] = {}  # SUMO person id -> why SUMO could not route it
        self.stranded: set[str] = set()
        self.suspects: set[str] = set()
        self.live: set[str] = set()  # access and egress persons in SUMO now
        self.alternatives_total = alternatives  # car and taxi alternatives in SUMO's routes
        self.alternatives_left = alternatives  # alternative persons not arrived yet
        self.counted: set[str] = set()  # alternatives counted off (arrived or stranded)
        self.check_period_s = check_period_s
        self.next_check_s = check_period_s
        self.egress_added = 0
        self.egress_done = 0  # egress legs SUMO is done with (arrived, unroutable, stranded)
        self.delivered = 0  # travellers at their destination door (the progress line's count)
        self.last_depart_s = float(plan.depart_s.max()) if len(plan) else 0.0
        self.now = 0.0
        # every leg SUMO took, in the order they were added, as route-file XML lines: written
        # to door-legs.rou.xml so that the run's .sumocfg replays the legs fed live
        self.legs: list[list[str]] = []
        self._cancel_unreachable()

    def _cancel_unreachable(self) -> None:
        for k in np.flatnonzero(~self.plan.reachable).tolist():
            self.air_run.cancel(self.plan.ids[k])

    # --- adding persons -------------------------------------------------------------------
    def _add_leg(self, conn, person: str, edge: str, pos: float, to_edge: str, to_pos: float,
                 mode: str, depart: float) -> bool:
        """One person on one leg; False (and recorded) when SUMO finds no way or refuses the
        leg."""
        lines, reason = add_leg(conn, person, edge, pos, to_edge, to_pos, mode, depart)
        if reason is not None:
            self.unroutable[person] = reason
            return False
        self.legs.append(lines)
        self.live.add(person)
        return True

    def legs_xml(self) -> str:
        """Every leg added so far as a SUMO route file, in the order they were added (a car
        before its driver): what ``sumo -c`` needs to play the access and egress legs again.
        Each leg was added in the SUMO step its ``depart`` falls in (departures are sorted to
        the step, the order SUMO's loader needs)."""
        out = [header("routes", "routes_file.xsd").rstrip("\n")]
        for lines in self.legs:
            out += ["    " + line for line in lines]
        out.append("</routes>")
        return "\n".join(out) + "\n"

    def before_air(self, conn, now: float) -> None:
        """Add the travellers leaving by the next SUMO step; hand over those SUMO reports at
        their vertiport; watch for stranded persons."""
        self.now = now
        plan, vp_edge, vp_pos = self.plan, self.table.road_edge, self.table.road_pos
        step = self._step_s(conn)
        while self.next < len(plan) and plan.depart_s[self.order[self.next]] < now + step:
            k = int(self.order[self.next])
            self.next += 1
            if not plan.reachable[k]:
                continue
            pid = plan.ids[k]
            vp = int(plan.origin_vp[k])
            ok = self._add_leg(conn, pid + ACCESS, plan.origin_edge[k], float(plan.origin_pos[k]),
                               vp_edge[vp], float(vp_pos[vp]), plan.access_mode[k],
                               max(float(plan.depart_s[k]), now))
            if not ok:
                self.air_run.cancel(pid)
        for person in conn.simulation.getArrivedPersonIDList():
            if person in self.live:
                self.live.discard(person)
                if person.endswith(ACCESS):
                    pid = person[: -len(ACCESS)]
                    self.access_arrival_s[self.index[pid]] = now
                    self.air_run.arrive(pid, now)
                else:
                    self.egress_done += 1
                    self.delivered += 1
            elif person.endswith((BY_CAR, BY_TAXI)) and person not in self.counted:
                self.counted.add(person)
                self.alternatives_left -= 1
        if now >= self.next_check_s:
            self.next_check_s = now + self.check_period_s
            self._check_stranded(conn)

    def after_air(self, conn, report) -> None:
        """Delivered passengers continue on the ground from the destination vertiport."""
        if not len(report.delivered):
            return
        plan, vp_edge, vp_pos = self.plan, self.table.road_edge, self.table.road_pos
        now = float(conn.simulation.getTime())
        for j in report.delivered.tolist():
            pid = self.air_run.passenger_ids[j]
            k = self.index[pid]
            vp = int(plan.dest_vp[k])
            self.egress_added += 1
            if not self._add_leg(conn, pid + EGRESS, vp_edge[vp], float(vp_pos[vp]),
                                 plan.dest_edge[k], float(plan.dest_pos[k]),
                                 plan.egress_mode[k], now):
                self.egress_done += 1  # nothing will follow in SUMO: counted as unroutable

    def _step_s(self, conn) -> float:
        return float(conn.simulation.getDeltaT())

    # --- faults -----------------------------------------------------------------------------
    def _check_stranded(self, conn) -> None:
        """Loose: riding next, with no vehicle and either no reservation (SUMO aborted it) or
        one no taxi has taken for longer than SUMO keeps unreachable ones while taxis of its
        fleet stand idle (a pickup no taxi can reach may stay open for good; a busy fleet is
        not a fault). Loose at two checks in a row: stranded."""
        reserved = set()
        now = float(conn.simulation.getTime())
        idle = conn.vehicle.getTaxiFleet(0)  # empty taxis, both fleets
        idle_lines = {ALT_LINE if v.startswith(ALT_PREFIX) else DOOR_LINE for v in idle}
        for reservation in conn.person.getTaxiReservations(0):
            unassigned = reservation.state in (1, 2)  # new / retrieved, not yet assigned
            line = ALT_LINE if any(p.endswith(BY_TAXI) for p in reservation.persons) \
                else DOOR_LINE
            if not (unassigned and line in idle_lines
                    and now - reservation.reservationTime > KEEP_UNREACHABLE_S):
                reserved.update(reservation.persons)
        loose = set()
        for person in conn.person.getIDList():
            if person in reserved or person in self.stranded:
                continue
            if (conn.person.getStage(person).type == _STAGE_DRIVING
                    and not conn.person.getVehicle(person)):
                loose.add(person)
        newly = loose & self.suspects
        self.suspects = loose - newly
        for person in sorted(newly):
            self.stranded.add(person)
            if person in self.live:
                self.live.discard(person)
                if person.endswith(ACCESS):
                    self.air_run.cancel(person[: -len(ACCESS)])
                else:
                    self.egress_done += 1
            elif person.endswith((BY_CAR, BY_TAXI)) and person not in self.counted:
                self.counted.add(person)
                self.alternatives_left -= 1

    # --- the end ----------------------------------------------------------------------------
    def done(self, conn) -> bool:
        """Every traveller has left and SUMO is done with all of them but the stranded; the air
        side is the air run's own ``done``. Besides our own counts, SUMO's: once everyone has
        departed, no person left in SUMO but the stranded (a person SUMO discarded, e.g. a
        plan it could not route, never arrives and must not hold the run to its time cap)."""
        if self.next < len(self.plan) or self.egress_done < self.egress_added:
            return False
        if not self.live and self.alternatives_left <= 0:
            return True
        departed = self.now > self.last_depart_s + 1.0
        return departed and conn.person.getIDCount() <= len(self.stranded)
