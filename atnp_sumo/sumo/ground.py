"""Ground taxis in the same SUMO run: SUMO's taxi device serving the air run's passengers.

:func:`write_ground_routes` turns the run's one demand schedule into a SUMO route file: a fleet of
taxis (vType ``groundtaxi``, vClass taxi, one seat like an air taxi, the taxi device on) placed at
the vertiports' road positions the way the air fleet is placed at the vertiports, and one
``<person>`` per passenger, appearing at its origin vertiport's road position at its arrival time
and riding a taxi (``lines="taxi"``) to its destination vertiport's road position. Passenger ids
are the air run's (``p0``, ``p1``, ...), so both copies of a passenger carry the same id.

SUMO does the rest (dispatch, routing, driving) and writes ``ground-tripinfo.xml`` itself.
Defaults (documented in ``docs/scenario.md``): dispatch algorithm ``greedy`` (SUMO's default:
reservations in order, closest free taxi), dispatch every 10 s (the air model's dt), idle taxis
stop where they are (``idle-algorithm stop``). Pick-up and drop-off durations are set explicitly
on the taxi type (``ground.pickup_duration_s``, ``ground.dropoff_duration_s``, default 0 s): air
taxis board and alight instantly (the paper has no loading time), so by default both modes do.
SUMO's own defaults are 0 s to pick up and 60 s to drop off, and the drop-off stop ends the ride:
with them a ground ride is 60 s longer than the same ride with 0 (measured, and tested).

Faults SUMO finds during the run: a reservation no taxi can serve is aborted by SUMO after
``device.taxi.dispatch-keep-unreachable`` (3600 s) with a warning; :class:`GroundWatch` notices
those stranded persons so the run does not wait for them until the time cap, and counts them.
SUMO's warnings go to the run's message log; past 10 of one kind SUMO stops printing them and
writes one "N total messages of type" line instead (:func:`count_warnings` counts all N).
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np

from atnp_sumo.files import atomic_file, atomic_write_text
from atnp_sumo.output.xmlutil import attr, fmt, header
from atnp_sumo.sumo.binaries import SumoError

DISPATCH_ALGORITHMS = ("greedy", "greedyClosest", "greedyShared", "routeExtension")
TAXI_TYPE = "groundtaxi"
AGGREGATE_WARNINGS = 10  # SUMO prints this many warnings of one kind, then one total line


def taxi_type_xml(pickup_s: float, dropoff_s: float) -> list[str]:
    """The ground taxis' ``<vType>``: vClass taxi, one seat, the taxi device, the pick-up and
    drop-off durations."""
    return [f'    <vType id="{TAXI_TYPE}" vClass="taxi" personCapacity="1" color="255,200,0">',
            '        <param key="has.taxi.device" value="true"/>',
            f'        <param key="device.taxi.pickUpDuration" value={attr(fmt(pickup_s))}/>',
            f'        <param key="device.taxi.dropOffDuration" value={attr(fmt(dropoff_s))}/>',
            "    </vType>"]


def taxi_fleet_xml(prefix: str, line: str, vertiports: np.ndarray, road_edge: list[str],
                   road_pos: np.ndarray) -> list[str]:
    """``<vehicle>`` lines of one taxi fleet parked at vertiports' road positions."""
    return [f'    <vehicle id="{prefix}{i}" type="{TAXI_TYPE}" depart="0.00" '
            f'departPos={attr(fmt(road_pos[vp]))} line={attr(line)}>'
            f'<route edges={attr(road_edge[vp])}/></vehicle>'
            for i, vp in enumerate(np.asarray(vertiports).tolist())]


def write_ground_routes(path: Path, *, road_edge: list[str], road_pos: np.ndarray,
                        taxi_vertiports: np.ndarray, passenger_ids: list[str],
                        time_s: np.ndarray, origin: np.ndarray, destination: np.ndarray,
                        reachable: np.ndarray | None = None, pickup_duration_s: float = 0.0,
                        dropoff_duration_s: float = 0.0, line: str = "taxi") -> dict:
    """Write the ground taxis and persons; returns counts (``taxis``, ``persons``, their
    ``depart_s``, ``unroutable``: the passengers SUMO could not carry, left out and counted: their
    origin and
    destination share one road edge, or ``reachable[o, d]`` (vertiport road edge o can drive to
    d, e.g. :meth:`RoadGraph.edge_reachability`) is False on a disconnected network).
    ``line``: the taxi line the fleet serves and the persons ride (a group of SUMO's own, e.g.
    ``taxi:air``, keeps them apart from the taxis and taxi riders of a user's scenario)."""
    lines = [header("routes", "routes_file.xsd").rstrip("\n"),
             *taxi_type_xml(pickup_duration_s, dropoff_duration_s),
             *taxi_fleet_xml("gtaxi", line, taxi_vertiports, road_edge, road_pos)]
    unroutable, depart_s = [], []
    for j, pid in enumerate(passenger_ids):
        o, d = int(origin[j]), int(destination[j])
        if road_edge[o] == road_edge[d] or (reachable is not None and not reachable[o, d]):
            unroutable.append(pid)
            continue
        depart_s.append(float(time_s[j]))
        lines.append(f'    <person id={attr(pid)} depart="{time_s[j]:.2f}" '
                     f'departPos={attr(fmt(road_pos[o]))}><ride from={attr(road_edge[o])} '
                     f'to={attr(road_edge[d])} arrivalPos={attr(fmt(road_pos[d]))} '
                     f'lines={attr(line)}/></person>')
    lines.append("</routes>")
    atomic_write_text(path, "\n".join(lines) + "\n")
    return {"taxis": len(taxi_vertiports), "persons": len(passenger_ids) - len(unroutable),
            "unroutable": unroutable, "depart_s": depart_s}


#: SUMO's statistic output of the ground side (statistic_file.xsd), written by every SUMO run
STATISTICS = "ground-statistics.xml"


def ground_sumo_options(*, tripinfo: Path, dispatch: str, seed: int,
                        message_log: Path | None = None, fcd: Path | None = None,
                        fcd_period_s: float = 10.0) -> dict[str, str]:
    """The SUMO options of a run with ground taxis (for ``write_sumocfg(extra=...)``). SUMO's
    warnings go to ``message_log`` (counted in the summary) instead of flooding the terminal;
    ``fcd``: SUMO's own FCD output of the vehicles on the roads, every ``fcd_period_s``, and of
    the persons in :func:`person_fcd_name` beside it."""
    logs = ({"log": message_log.name, "no-warnings": "false",
             "aggregate-warnings": str(AGGREGATE_WARNINGS)} if message_log else {})
    if fcd is not None:
        # persons go to a file of their own: mixed into one timestep, SUMO writes a riding person
        # right after its taxi, which its own fcd_file.xsd (vehicles first) rejects
        logs.update({"fcd-output": fcd.name, "device.fcd.period": fmt(fcd_period_s),
                     "person-fcd-output": person_fcd_name(fcd),
                     "person-device.fcd.period": fmt(fcd_period_s)})
    return {
        **logs,
        "tripinfo-output": tripinfo.name,
        "tripinfo-output.write-unfinished": "true",
        # SUMO's own run statistics (vehicles, persons, teleports, ride and trip means)
        "statistic-output": STATISTICS,
        "device.taxi.dispatch-algorithm": dispatch,
        "device.taxi.dispatch-period": "10",
        "device.taxi.idle-algorithm": "stop",
        "seed": str(seed),
    }


def person_fcd_name(fcd: Path) -> str:
    """``ground-fcd.xml`` -> ``ground-persons-fcd.xml``."""
    return fcd.name.replace("-fcd.xml", "-persons-fcd.xml")


def run_to_ground_end(command: list[str], depart_s, cap_s: float, should_stop, *,
                      what: str) -> None:
    """Run ``command`` (a ``sumo`` command line) in this process through libsumo until the
    ground side is done (:class:`GroundWatch` over the persons departing at ``depart_s``), SUMO's
    clock reaches ``cap_s`` or ``should_stop()``; a SUMO that refuses to start is a
    :class:`SumoError` saying it failed to ``what``. Paths in ``command`` are read against this
    process's working folder: pass them whole."""
    import libsumo

    try:
        libsumo.start(command)
    except Exception as exc:  # libsumo raises its own TraCIException or RuntimeError
        raise SumoError(f"sumo failed to {what}: {exc}") from None
    watch = GroundWatch(depart_s)
    try:
        while (not watch(libsumo) and libsumo.simulation.getTime() < cap_s
               and not should_stop()):
            libsumo.simulationStep(libsumo.simulation.getTime() + 10.0)
    finally:
        libsumo.close()


class GroundWatch:
    """When the ground side is done: every person has appeared and none is left except those
    SUMO gave up on (a reservation no taxi can reach, aborted with a warning). Those stay in
    SUMO, waiting, and are written unfinished to the tripinfo file; a person counts as stranded
    once it has had no reservation and no vehicle at two checks in a row."""

    def __init__(self, depart_s: np.ndarray, check_period_s: float = 300.0,
                 ours: frozenset[str] | None = None):
        self.depart_s = np.sort(np.asarray(depart_s, dtype=float))  # of the persons SUMO has
        self.last_depart_s = float(self.depart_s[-1]) if len(self.depart_s) else 0.0
        self.check_period_s = check_period_s
        self.delivered = 0  # as of the last call, at SUMO time now
        self.now = 0.0
        self.next_check_s = check_period_s
        self.suspects: set[str] = set()
        self.stranded: set[str] = set()
        # the passengers' ids when SUMO has persons of a user's own scenario too (None: every
        # person is a passenger)
        self.ours = ours

        self.seen: set[str] = set()  # our persons SUMO has held at some check

    def __call__(self, conn) -> bool:
        now = self.now = conn.simulation.getTime()
        present = conn.person.getIDList()
        if self.ours is not None:
            present = [p for p in present if p in self.ours]
        count = len(present)
        if count and now >= self.next_check_s:
            self.next_check_s = now + self.check_period_s
            self._check(conn)
        # A person is delivered once SUMO held it and no longer does: counted from the persons
        # themselves, not from their scheduled departures (SUMO loads persons ahead of time and
        # inserts some late, which made a count by the schedule jump back and forth).
        self.seen.update(present)
        self.delivered = len(self.seen) - count
        return now > self.last_depart_s and count <= len(self.stranded)

    def _check(self, conn) -> None:
        reserved = set()
        for reservation in conn.person.getTaxiReservations(0):
            reserved.update(reservation.persons)
        loose = {p for p in conn.person.getIDList()
                 if p not in reserved and (self.ours is None or p in self.ours)
                 and not conn.person.getVehicle(p)}
        self.stranded |= loose & self.suspects
        self.suspects = loose - self.stranded


_AGGREGATED = re.compile(r"(\d+) total messages of type: (.*)")


def count_warnings(log: Path) -> int:
    """Warnings SUMO wrote to its log, including those it aggregated into a total line."""
    if not log.is_file():
        return 0
    with open(log, encoding="utf-8", errors="replace") as f:
        texts = [line[len("Warning: "):].rstrip("\n") for line in f
                 if line.startswith("Warning: ")]
    count, kinds = 0, []
    for text in texts:
        if match := _AGGREGATED.fullmatch(text):
            count += int(match.group(1))  # the total includes the ones SUMO printed first
            kinds.append(re.compile(".*".join(map(re.escape, match.group(2).split("%")))))
    count += sum(1 for text in texts if not _AGGREGATED.fullmatch(text)
                 and not any(kind.fullmatch(text) for kind in kinds))
    return count


# SUMO's own header comment: "generated on <date> by <program>" and the whole configuration,
# with absolute paths. Neither can be switched off (SUMO 1.28: --write-metadata moves the date
# into an element), so two same-seed runs would differ in it.
_SUMO_HEADER = re.compile(rb"<!-- generated on [^\n]*? by (?P<program>[^\n]*?)\s*\n.*?-->", re.S)
_HEAD_BYTES = 1 << 20


def _prolog_end(head: bytes) -> int:
    """Where the root element starts: after the XML declaration and the comments."""
    pos = 0
    while True:
        while pos < len(head) and head[pos:pos + 1].isspace():
            pos += 1
        for start, end in ((b"<?", b"?>"), (b"<!--", b"-->")):
            if head.startswith(start, pos):
                close = head.find(end, pos)
                if close < 0:
                    return len(head)
                pos = close + len(end)
                break
        else:
            return pos


def _header_note(match: re.Match) -> bytes:
    return (b"<!-- generated by " + match.group("program").replace(b"--", b"- -")
            + b"; its date and configuration were left out by atnp_sumo, so that the same "
            b"seed gives the same bytes (the run's .sumocfg and summary.json hold its "
            b"settings) -->")


def normalise_sumo_header(path: Path) -> bool:
    """Rewrite the header comment of an XML file SUMO (or one of its tools) wrote so that it
    holds no date and no configuration: the program's name stays, the options are the run's
    ``.sumocfg``. Atomic; the body is copied unchanged. Returns whether it changed the file."""
    path = Path(path)
    with open(path, "rb") as src:
        head = src.read(_HEAD_BYTES)
        prolog = head[:_prolog_end(head)]
        # a tool chain (randomTrips.py, then duarouter) leaves one comment each
        clean, count = _SUMO_HEADER.subn(_header_note, prolog)
        if count == 0:
            return False
        with atomic_file(path) as tmp, open(tmp, "wb") as dst:
            dst.write(clean + head[len(prolog):])
            shutil.copyfileobj(src, dst, 1 << 20)
    return True
