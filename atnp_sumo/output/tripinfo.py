"""Air passengers and air taxis in SUMO's tripinfo format (``tripinfo_file.xsd``).

One :class:`TripinfoWriter` file holds ``<personinfo>`` elements (one per air passenger, written
when the passenger arrives or when the run ends) and ``<tripinfo>`` elements (one per air taxi,
written when it leaves service or when the run ends), in the order they are written, as SUMO
does. The file is complete after every element (see :mod:`atnp_sumo.output.xmlstream`), so SUMO's
tools (``sumolib.output.parse``, ``tools/output/tripinfoDiff.py``, ``attributeStats.py``,
``tripinfoByType.py``) read it even from an interrupted run. Times are seconds and lengths
metres, written with two decimals like SUMO's default ``--precision``; ``None`` (or ``-1``) is
SUMO's "did not happen" value ``-1`` where the schema allows it (``...WithErrorValue`` types).

**Passengers.** ``<personinfo id depart type="airPassenger" speedFactor duration waitingTime
timeLoss traveltime>`` with one ``<ride waitingTime vehicle depart arrival arrivalPos duration
routeLength timeLoss/>``. As in SUMO, ``personinfo@depart`` is when the passenger appears (here:
at the origin vertiport, requesting a flight); ``ride@depart`` is boarding, ``ride@waitingTime``
the wait from appearing to boarding, ``ride@duration`` the time on board (arrival - boarding),
and the personinfo totals mean what SUMO's do (checked against a SUMO-written personinfo in
the tests): ``duration`` = arrival - ``depart``, the wait included; ``waitingTime`` =
``ride@waitingTime``; ``traveltime`` = ``duration - waitingTime`` (= ``ride@duration``, time
on board); ``timeLoss = ride@timeLoss``. A passenger not yet arrived has ``duration`` and
``traveltime`` -1, as SUMO writes an unfinished person.
``arrivalPos`` is 0 (a vertiport pad has no position along a lane), -1 when not arrived. A
passenger never picked up gets ``vehicle="NULL"`` (SUMO's word) and ``-1`` for the times that
did not happen.

Origin and destination vertiports have no place in this format: SUMO's ``ride`` carries no
``from``/``to`` (the schema allows none, and SUMO writes none), and ``personinfo`` admits no
``param`` children. They belong in the run's own outputs (summary, passenger log).

**Air taxis.** ``<tripinfo>`` needs every attribute SUMO writes for a road vehicle; for an
aircraft this module writes:

- ``departLane`` / ``arrivalLane``: the vertiport of the first take-off / last landing (a
  vertiport id where SUMO has a lane id; ``""`` if not given);
- ``departPos`` / ``arrivalPos``: 0.00 (on the pad); ``arrivalPos`` -1 when ``arrival`` is None;
- ``departSpeed`` / ``arrivalSpeed``: 0.00 (vertical take-off from rest, landing to rest);
  ``arrivalSpeed`` -1 when ``arrival`` is None (SUMO's unfinished vehicle);
- ``departDelay``: 0.00 unless given (the fleet enters service when scheduled);
- ``duration`` / ``routeLength``: time in service [s] and air distance flown [m], as given;
- ``waitingTime`` / ``waitingCount``: time held on the ground for traffic (flight-level holds)
  and the number of holds, 0 unless given (SUMO: time and episodes at <= 0.1 m/s off stops);
- ``stopTime``: time stopped at vertiports (boarding, idle), 0 unless given;
- ``timeLoss``: 0.00 unless given;
- ``rerouteNo``: reassignments to another passenger or vertiport, 0 unless given;
- ``devices``: ``tripinfo_<id>``, plus ``taxi_<id>`` when a ``taxi`` summary is given;
- ``vType``: ``airtaxi``; ``speedFactor``: 1.00;
- ``vaporized``: ``""`` (ended normally) or ``"end"`` (still in service when the run ended);

and, with ``taxi=``, a ``<taxi customers occupiedDistance occupiedTime/>`` child as SUMO's taxi
device writes it (passengers served, metres and seconds flown with a passenger on board).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from atnp_sumo.output.xmlstream import StreamingFile, XmlStreamWriter, element_text, fixed
from atnp_sumo.output.xmlutil import bad_ids

SCHEMA = "tripinfo_file.xsd"
ROOT = "tripinfos"
PASSENGER_TYPE = "airPassenger"
TAXI_TYPE = "airtaxi"

_RIDE_KEYS = frozenset(
    {"vehicle", "depart", "arrival", "waitingTime", "duration", "routeLength", "timeLoss",
     "arrivalPos"})
_TAXI_KEYS = ("customers", "occupiedDistance", "occupiedTime")
# tripinfo@vaporized, from the schema's enumeration.
_VAPORIZED = frozenset(
    {"", "end", "gui", "traci", "calibrator", "vaporizer", "collision", "teleport"})


class TripinfoWriter(StreamingFile):
    """A ``<tripinfos>`` file written as the run goes (a complete file after every element).

    ``flush_every`` and ``fsync`` are passed to :class:`XmlStreamWriter`. Use as a context
    manager or call :meth:`close` (safe to call twice).
    """

    def __init__(self, path: str | Path, *, flush_every: int = 1, fsync: bool = False):
        self._xml = XmlStreamWriter(path, ROOT, schema=SCHEMA, flush_every=flush_every,
                                    fsync=fsync)

    def write_person(
        self,
        id: str,
        depart: float,
        arrival: float | None,
        ride: Mapping[str, object],
        *,
        type: str = PASSENGER_TYPE,
        speedFactor: float = 1.0,
    ) -> None:
        """One air passenger: ``<personinfo>`` with one ``<ride>``.

        ``depart`` [s] is when the passenger appeared at the origin vertiport and ``arrival``
        [s] when the ride ended (``None``: not arrived). ``ride`` holds ``vehicle`` (the air
        taxi's id, ``""`` if never picked up), ``depart`` (boarding time, ``None`` if never),
        ``routeLength`` [m], and optionally ``waitingTime`` (default boarding - ``depart``),
        ``duration`` (default ``arrival`` - boarding), ``timeLoss`` (default 0),
        ``arrivalPos`` (default 0) and ``arrival`` (must equal the argument). For a passenger
        still waiting when the run ends, pass ``waitingTime`` (end - ``depart``) explicitly;
        otherwise what did not happen is written as ``-1``.
        """
        unknown = set(ride) - _RIDE_KEYS
        if unknown:
            raise ValueError(
                f"person {id!r}: unknown ride keys {sorted(unknown)}; SUMO's ride has only "
                f"{sorted(_RIDE_KEYS)} (no from/to: the schema has no place for vertiports)")
        for key in ("vehicle", "depart", "routeLength"):
            if key not in ride:
                raise ValueError(f"person {id!r}: ride needs {key!r}")
        _check_id(id, "person")
        vehicle = str(ride["vehicle"])
        if vehicle:
            _check_id(vehicle, "vehicle")
        depart_text = _time(depart, "depart", error_value=False)
        boarded = _known(ride["depart"])
        arrived = _known(arrival)
        if "arrival" in ride and _time(ride["arrival"], "ride arrival") != _time(arrival,
                                                                                 "arrival"):
            raise ValueError(f"person {id!r}: ride arrival {ride['arrival']!r} differs from "
                             f"arrival {arrival!r}")
        waiting = ride.get("waitingTime", None if boarded is None else boarded - float(depart))
        duration = ride.get("duration",
                            None if boarded is None or arrived is None else arrived - boarded)
        time_loss = ride.get("timeLoss", 0.0 if arrived is not None else None)
        ride_attrs = {
            "waitingTime": _time(waiting, "waitingTime"),
            "vehicle": vehicle or "NULL",  # SUMO's word for a ride nobody picked up
            "depart": _time(ride["depart"], "ride depart"),
            "arrival": _time(arrival, "arrival"),
            "arrivalPos": _length(ride.get("arrivalPos", 0.0 if arrived is not None else None),
                                  "arrivalPos"),
            "duration": _time(duration, "duration"),
            "routeLength": _length(ride["routeLength"], "routeLength"),
            "timeLoss": _time(time_loss, "timeLoss"),
        }
        # SUMO's personinfo: duration = arrival - depart (waiting included), traveltime = that
        # minus the waiting; -1 for a person not arrived. The ride's own duration is in-vehicle.
        total = None if arrived is None else arrived - float(depart)
        travel = None if total is None or waiting is None else total - float(waiting)
        person_attrs = {
            "id": str(id),
            "depart": depart_text,
            "type": str(type),
            "speedFactor": _positive(speedFactor, "speedFactor"),
            "duration": _time(total, "duration"),
            "waitingTime": ride_attrs["waitingTime"],
            "timeLoss": ride_attrs["timeLoss"],
            "traveltime": _time(travel, "traveltime"),
        }
        self._xml.write_raw(element_text("personinfo", person_attrs, [("ride", ride_attrs)]))

    def write_vehicle(
        self,
        id: str,
        depart: float,
        arrival: float | None,
        duration: float,
        routeLength: float,
        *,
        vType: str = TAXI_TYPE,
        taxi: Mapping[str, object] | None = None,
        departLane: str = "",
        arrivalLane: str = "",
        departDelay: float = 0.0,
        waitingTime: float = 0.0,
        waitingCount: int = 0,
        stopTime: float = 0.0,
        timeLoss: float = 0.0,
        rerouteNo: int = 0,
        speedFactor: float = 1.0,
        vaporized: str = "",
    ) -> None:
        """One air taxi: ``<tripinfo>``, with a ``<taxi>`` child when ``taxi`` is given
        (``customers``, ``occupiedDistance`` [m], ``occupiedTime`` [s]). See the module
        docstring for what each attribute means for an aircraft."""
        _check_id(id, "vehicle")
        if vaporized not in _VAPORIZED:
            raise ValueError(f"vaporized must be one of {sorted(_VAPORIZED)}, got {vaporized!r}")
        devices = f"tripinfo_{id}" + (f" taxi_{id}" if taxi is not None else "")
        attrs = {
            "id": str(id),
            "depart": _time(depart, "depart", error_value=False),
            "departLane": str(departLane),
            "departPos": "0.00",
            "departSpeed": "0.00",
            "departDelay": _time(departDelay, "departDelay"),
            "arrival": _time(arrival, "arrival"),
            "arrivalLane": str(arrivalLane),
            "arrivalPos": "0.00" if arrival is not None else "-1.00",  # SUMO's, not arrived
            "arrivalSpeed": "0.00" if arrival is not None else "-1.00",
            "duration": _time(duration, "duration", error_value=False),
            "routeLength": _length(routeLength, "routeLength"),
            "waitingTime": _time(waitingTime, "waitingTime", error_value=False),
            "waitingCount": _count(waitingCount, "waitingCount"),
            "stopTime": _time(stopTime, "stopTime", error_value=False),
            "timeLoss": _time(timeLoss, "timeLoss", error_value=False),
            "rerouteNo": _count(rerouteNo, "rerouteNo"),
            "devices": devices,
            "vType": str(vType),
            "speedFactor": _positive(speedFactor, "speedFactor"),
            "vaporized": vaporized,
        }
        children = []
        if taxi is not None:
            if set(taxi) != set(_TAXI_KEYS):
                raise ValueError(f"taxi needs exactly the keys {list(_TAXI_KEYS)}, got "
                                 f"{sorted(taxi)}")
            children.append(("taxi", {
                "customers": _count(taxi["customers"], "customers"),
                "occupiedDistance": _length(taxi["occupiedDistance"], "occupiedDistance",
                                            error_value=False),
                "occupiedTime": _length(taxi["occupiedTime"], "occupiedTime",
                                        error_value=False),
            }))
        self._xml.write_raw(element_text("tripinfo", attrs, children))



# -- values, checked against the schema's types ---------------------------------------------------

def _known(value) -> float | None:
    """``value`` as a float, or None for SUMO's "did not happen" (None or -1)."""
    if value is None:
        return None
    value = float(value)
    return None if value == -1 else value


def _time(value, name: str, *, error_value: bool = True) -> str:
    """A time [s] >= 0 with two decimals; ``None``/``-1`` give ``"-1"`` if the type allows it."""
    return _non_negative(value, name, error_value)


def _length(value, name: str, *, error_value: bool = True) -> str:
    """A length [m] (or other non-negative float) with two decimals."""
    return _non_negative(value, name, error_value)


def _non_negative(value, name: str, error_value: bool) -> str:
    if value is None or (not isinstance(value, str) and float(value) == -1):
        if not error_value:
            raise ValueError(f"{name} must be given (>= 0), got {value!r}")
        return "-1"
    text = fixed(value)
    if text.startswith("-"):
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return text


def _positive(value, name: str) -> str:
    text = fixed(value)
    if float(text) <= 0:
        raise ValueError(f"{name} must be > 0 (after rounding to 0.01), got {value!r}")
    return text


def _count(value, name: str) -> str:
    if isinstance(value, bool) or int(value) != value or value < 0:
        raise ValueError(f"{name} must be an integer >= 0, got {value!r}")
    return str(int(value))


def _check_id(value, what: str) -> None:
    if bad_ids([value]):
        raise ValueError(f"{what} id {value!r} is not a valid SUMO id (empty, or holding a "
                         "blank or one of | \\ ; , ' or a leading ':')")
