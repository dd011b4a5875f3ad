"""Airborne air taxis in SUMO's floating-car-data format (``fcd_file.xsd``), one step at a time.

Each call of :meth:`FcdWriter.write_step` appends ``<timestep time="..">`` holding one
``<vehicle id x y z angle type speed/>`` per airborne taxi, in the order given; the file is
complete after every step (see :mod:`atnp_sumo.output.xmlstream`), so sumo-gui, ``fcdDiff.py``
and the other FCD tools read an interrupted run.

Attributes and units: ``x, y`` [m] network coordinates with two decimals; ``z`` [m] altitude
(the flight level's height) with two decimals; ``angle`` SUMO's convention, degrees clockwise
from north in [0, 360), from our heading (radians counter-clockwise from +x, see
:func:`sumo_angle_deg`); ``speed`` [m/s] ground speed. ``pos``, ``lane`` and ``slope`` are
optional in the schema and left out: an aircraft is on no lane.

The schema has no ``lon``/``lat`` attributes, so one file cannot carry both coordinate kinds.
Like SUMO's ``--fcd-output.geo``, a writer made with ``geo=True`` puts longitude and latitude
[deg] into ``x`` and ``y`` (six decimals, SUMO's default ``--precision.geo``); write a second
file for the network coordinates if both are wanted.

Speed: the step's text is made by one ``%``-format per vehicle over pre-rounded numpy columns and
a single join (about 1 ms for 1,000 vehicles).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from atnp_sumo.output.xmlstream import StreamingFile, XmlStreamWriter, escape_attr, fixed
from atnp_sumo.output.xmlutil import bad_ids

SCHEMA = "fcd_file.xsd"
ROOT = "fcd-export"
TAXI_TYPE = "airtaxi"


def sumo_angle_deg(heading_rad):
    """SUMO's angle [deg], clockwise from north in [0, 360), for a heading [rad] measured
    counter-clockwise from +x (east): ``(90 - degrees(heading)) mod 360``.

    Heading 0 (east) is 90, pi/2 (north) is 0, pi (west) is 270, -pi/2 (south) is 180. Takes a
    float or an array and returns the same kind.
    """
    deg = np.mod(90.0 - np.degrees(heading_rad), 360.0)
    # mod can return 360.0 itself for inputs a hair below a multiple of 360.
    deg = np.where(deg >= 360.0, 0.0, deg)
    return float(deg) if np.ndim(deg) == 0 else deg


class FcdWriter(StreamingFile):
    """An ``<fcd-export>`` file written one time step at a time.

    ``geo=True`` writes longitude/latitude as ``x``/``y`` (see the module docstring).
    ``flush_every`` (in steps) and ``fsync`` are passed to :class:`XmlStreamWriter`. Use as a
    context manager or call :meth:`close` (safe to call twice).
    """

    def __init__(self, path: str | Path, *, geo: bool = False, flush_every: int = 1,
                 fsync: bool = False):
        self.geo = bool(geo)
        self._xml = XmlStreamWriter(path, ROOT, schema=SCHEMA, flush_every=flush_every,
                                    fsync=fsync)
        self._ids: dict[object, str] = {}  # id -> its escaped text, checked once
        self._last_time = -math.inf

    def write_step(
        self,
        time: float,
        ids: Sequence,
        x,
        y,
        z,
        heading,
        speed,
        *,
        lon=None,
        lat=None,
        type: str | Sequence[str] = TAXI_TYPE,
    ) -> None:
        """Append the time step ``time`` [s] for the airborne taxis ``ids``.

        ``x, y`` [m] network coordinates, ``z`` [m] altitude, ``heading`` [rad] counter-clockwise
        from +x, ``speed`` [m/s] >= 0 are arrays over ``ids``; ``lon, lat`` [deg] are needed
        only with ``geo=True`` (they replace ``x, y``). ``type`` is one vehicle type for all or
        one per taxi. Times must increase from step to step. An empty ``ids`` writes an empty
        time step, as SUMO does.
        """
        if not time > self._last_time:
            raise ValueError(f"time {time!r} does not increase (previous {self._last_time!r})")
        time_text = fixed(time)
        if time_text.startswith("-"):
            raise ValueError(f"time must be >= 0, got {time!r}")
        ids = list(ids)
        n = len(ids)
        if self.geo:
            if lon is None or lat is None:
                raise ValueError("an FcdWriter with geo=True needs lon and lat")
            x, y, digits = lon, lat, 6
        else:
            digits = 2
        cols = {}
        for name, values in (("x", x), ("y", y), ("z", z), ("heading", heading),
                             ("speed", speed)):
            a = np.asarray(values, dtype=np.float64)
            if a.shape != (n,):
                raise ValueError(f"{name} has shape {a.shape}, expected ({n},) like ids")
            if not np.isfinite(a).all():
                raise ValueError(f"{name} holds NaN or infinite values")
            cols[name] = a
        # Rounding before formatting makes the text depend on the rounded value only, and the
        # "+ 0.0" turns -0.0 into 0.0 (so -0.001 is written 0.00, not -0.00).
        xs = (np.round(cols["x"], digits) + 0.0).tolist()
        ys = (np.round(cols["y"], digits) + 0.0).tolist()
        zs = (np.round(cols["z"], 2) + 0.0).tolist()
        angles = (np.mod(np.round(sumo_angle_deg(cols["heading"]), 2), 360.0) + 0.0).tolist()
        speed_r = np.round(cols["speed"], 2) + 0.0
        if (speed_r < 0).any():
            raise ValueError("speed must be >= 0")
        speeds = speed_r.tolist()
        id_texts = [self._id_text(i) for i in ids]

        coord = f"%.{digits}f"
        if isinstance(type, str):
            type_text = escape_attr(type).replace("%", "%%")
            line = (f'        <vehicle id="%s" x="{coord}" y="{coord}" z="%.2f" angle="%.2f" '
                    f'type="{type_text}" speed="%.2f"/>\n')
            rows = zip(id_texts, xs, ys, zs, angles, speeds, strict=True)
        else:
            types = [escape_attr(str(t)) for t in type]
            if len(types) != n:
                raise ValueError(f"type has {len(types)} entries, expected {n} like ids")
            line = (f'        <vehicle id="%s" x="{coord}" y="{coord}" z="%.2f" angle="%.2f" '
                    'type="%s" speed="%.2f"/>\n')
            rows = zip(id_texts, xs, ys, zs, angles, types, speeds, strict=True)
        if n:
            body = "".join([line % row for row in rows])
            text = f'    <timestep time="{time_text}">\n{body}    </timestep>\n'
        else:
            text = f'    <timestep time="{time_text}"/>\n'
        self._xml.write_raw(text)
        self._last_time = float(time)

    def _id_text(self, agent_id) -> str:
        text = self._ids.get(agent_id)
        if text is None:
            if bad_ids([agent_id]):
                raise ValueError(f"vehicle id {agent_id!r} is not a valid SUMO id")
            text = self._ids[agent_id] = escape_attr(str(agent_id))
        return text

