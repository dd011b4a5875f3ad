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
stop where they are (``idle-algorithm stop``). Pick-up and drop-off take SUMO's default stop
durations; air taxis board and alight instantly (the paper has no loading time).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from atnp_sumo.xmlutil import atomic_write_text, attr, fmt, header

DISPATCH_ALGORITHMS = ("greedy", "greedyClosest", "greedyShared", "routeExtension")
TAXI_TYPE = "groundtaxi"


def write_ground_routes(path: Path, *, road_edge: list[str], road_pos: np.ndarray,
                        taxi_vertiports: np.ndarray, passenger_ids: list[str],
                        time_s: np.ndarray, origin: np.ndarray, destination: np.ndarray,
                        reachable: np.ndarray | None = None) -> dict:
    """Write the ground taxis and persons; returns counts (``taxis``, ``persons``,
    ``unroutable``: the passengers SUMO could not carry, left out and counted: their origin and
    destination share one road edge, or ``reachable[o, d]`` (vertiport road edge o can drive to
    d, e.g. :meth:`RoadGraph.edge_reachability`) is False on a disconnected network)."""
    lines = [header("routes", "routes_file.xsd").rstrip("\n")]
    lines.append(f'    <vType id="{TAXI_TYPE}" vClass="taxi" personCapacity="1" '
                 'color="255,200,0">')
    lines.append('        <param key="has.taxi.device" value="true"/>')
    lines.append("    </vType>")
    for i, vp in enumerate(np.asarray(taxi_vertiports).tolist()):
        lines.append(f'    <vehicle id="gtaxi{i}" type="{TAXI_TYPE}" depart="0.00" '
                     f'departPos={attr(fmt(road_pos[vp]))} line="taxi">'
                     f'<route edges={attr(road_edge[vp])}/></vehicle>')
    unroutable = []
    for j, pid in enumerate(passenger_ids):
        o, d = int(origin[j]), int(destination[j])
        if road_edge[o] == road_edge[d] or (reachable is not None and not reachable[o, d]):
            unroutable.append(pid)
            continue
        lines.append(f'    <person id={attr(pid)} depart="{time_s[j]:.2f}" '
                     f'departPos={attr(fmt(road_pos[o]))}><ride from={attr(road_edge[o])} '
                     f'to={attr(road_edge[d])} arrivalPos={attr(fmt(road_pos[d]))} '
                     'lines="taxi"/></person>')
    lines.append("</routes>")
    atomic_write_text(path, "\n".join(lines) + "\n")
    return {"taxis": len(taxi_vertiports), "persons": len(passenger_ids) - len(unroutable),
            "unroutable": unroutable}


def ground_sumo_options(*, tripinfo: Path, dispatch: str, seed: int,
                        message_log: Path | None = None) -> dict[str, str]:
    """The SUMO options of a run with ground taxis (for ``write_sumocfg(extra=...)``). SUMO's
    warnings go to ``message_log`` (counted in the summary) instead of flooding the terminal."""
    logs = {"message-log": message_log.name, "no-warnings": "false"} if message_log else {}
    return {
        **logs,
        "tripinfo-output": tripinfo.name,
        "tripinfo-output.write-unfinished": "true",
        "device.taxi.dispatch-algorithm": dispatch,
        "device.taxi.dispatch-period": "10",
        "device.taxi.idle-algorithm": "stop",
        "seed": str(seed),
    }


def ground_done(conn, last_depart_s: float) -> bool:
    """Every person has appeared and none is left in the simulation (all delivered)."""
    return conn.simulation.getTime() > last_depart_s and conn.person.getIDCount() == 0


def count_warnings(log: Path) -> int:
    """Warnings SUMO wrote to its message log."""
    if not log.is_file():
        return 0
    with open(log, encoding="utf-8", errors="replace") as f:
        return sum(1 for line in f if line.startswith("Warning:"))
