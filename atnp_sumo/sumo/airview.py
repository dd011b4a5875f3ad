"""The air fleet drawn in SUMO: per taxi a POI of type ``airtaxi`` (its id, its state, altitude
and heading as parameters and ``angle``) under a filled arrow polygon along its heading, both
coloured by its state, and a legend. The live run (``--gui``) and ``atnp_sumo.replay`` draw
through the same :class:`AirMirror`.

The arrow is a polygon rather than a POI image: sumo-gui draws an image's transparent corners
as an opaque square that hides the roads beneath. :func:`write_view_settings` makes the view
settings (``-g``) that write each POI's ``label`` parameter beside it. Plain ``sumo`` keeps the
same objects, only nobody looks at them.
"""

from __future__ import annotations

from collections import deque
from pathlib import Path

import numpy as np

from atnp_sumo.output.airstates import (
    EVENT_COLOURS,
    GROUNDED,
    STATE_COLOURS,
    STATE_LABELS,
    STATE_NAMES,
)
from atnp_sumo.sumo.additional import ROAD_COLOR, ROAD_TYPE, VERTIPORT_COLOR, VERTIPORT_TYPE

AIR_TAXI_TYPE = "airtaxi"
#: drawn sizes [m]: large enough to see over a 40 km city at the default zoom
TAXI_SIZE_M = 1200.0
VERTIPORT_SIZE_M = 700.0
ROAD_ACCESS_SIZE_M = 350.0
TAXI_LAYER = 120  # above the vertiports (110)
FLASH_SIZE_M = 1800.0  # an encounter's mark: about the LOS distance across
FLASH_LAYER = 115  # under the taxis
LEGEND_PREFIX = "legend:"
LABEL = "label"  # the parameter the view settings write beside every POI
SETTINGS_NAME = "atnp-view.xml"
TAXI_POI_SIZE_M = 250.0  # the POI under the arrow: where its label hangs
ARROW_TYPE = "airtaxi-arrow"
ARROW_SUFFIX = ":arrow"
#: the arrow's outline in units of TAXI_SIZE_M: (right, forward) from the taxi, tip first
ARROW = np.array([(0.0, 0.5), (0.4, -0.45), (0.0, -0.2), (-0.4, -0.45)])


def _rgb(text: str) -> tuple[int, int, int, int]:
    r, g, b = (int(v) for v in text.split(","))
    return r, g, b, 255


#: the legend's lines: what it shows, its colour (the taxis' states, then the vertiports)
LEGEND = (*zip(STATE_LABELS, STATE_COLOURS, strict=True),
          ("vertiport", _rgb(VERTIPORT_COLOR)), ("vertiport's road access", _rgb(ROAD_COLOR)),
          ("loss of separation (LOS)", EVENT_COLOURS["los"]),
          ("near mid-air collision (NMAC)", EVENT_COLOURS["nmac"]))


def write_view_settings(directory: Path) -> Path:
    """The view settings sumo-gui needs to label the fleet, in ``directory``."""
    settings = directory / SETTINGS_NAME
    settings.write_text(
        '<viewsettings>\n'
        '    <scheme name="atnp_sumo">\n'
        '        <background backgroundColor="white" showGrid="0"/>\n'
        f'        <pois poiName_show="0" poiText_show="1" poiTextParam="{LABEL}"'
        ' poiText_size="40" poiText_color="black" poiText_bgColor="255,255,255,160"'
        ' poiText_constantSize="1"/>\n'
        '        <legend showSizeLegend="1"/>\n'
        '    </scheme>\n'
        '</viewsettings>\n', encoding="utf-8")
    return settings


def arrow_shape(x: float, y: float, angle_deg: float, size_m: float = TAXI_SIZE_M
                ) -> list[tuple[float, float]]:
    """The arrow's corners at ``x, y`` [m] pointing along SUMO's ``angle_deg`` (clockwise
    from north)."""
    a = np.radians(angle_deg)
    forward, right = np.array([np.sin(a), np.cos(a)]), np.array([np.cos(a), -np.sin(a)])
    corners = np.array([x, y]) + size_m * (ARROW[:, :1] * right + ARROW[:, 1:] * forward)
    return [(float(cx), float(cy)) for cx, cy in corners]


class AirMirror:
    """The taxis ``agent_ids`` as POIs under arrows, placed at ``x, y`` [m] on the ground;
    :meth:`update` moves, turns and recolours them; ``legend`` puts one labelled POI per state
    and for the vertiports in the network's top-left corner."""

    def __init__(self, conn, agent_ids: list[str], x, y, *, legend: bool = True):
        self.conn = conn
        self.ids = list(agent_ids)
        n = len(self.ids)
        self._state = np.full(n, GROUNDED, dtype=np.int64)
        self._z = np.zeros(n)
        self._angle = np.zeros(n)
        self.x = np.array(x, dtype=np.float64)  # where each taxi is drawn
        self.y = np.array(y, dtype=np.float64)
        # (until [s], POI id), oldest first; a deque: a busy sky retires thousands a step
        self._flashes: deque[tuple[float, str]] = deque()
        self._flash_count = 0
        poi, polygon = conn.poi, conn.polygon
        for aid, xi, yi in zip(self.ids, x, y, strict=True):
            poi.add(aid, float(xi), float(yi), STATE_COLOURS[GROUNDED], poiType=AIR_TAXI_TYPE,
                    layer=TAXI_LAYER, width=TAXI_POI_SIZE_M, height=TAXI_POI_SIZE_M)
            polygon.add(aid + ARROW_SUFFIX, arrow_shape(float(xi), float(yi), 0.0),
                        STATE_COLOURS[GROUNDED], fill=True, polygonType=ARROW_TYPE,
                        layer=TAXI_LAYER)
            poi.setParameter(aid, "state", STATE_NAMES[GROUNDED])
            poi.setParameter(aid, "altitude", "0")
            # on the ground a taxi stands on its vertiport: the vertiport's label says where,
            # and a label per parked taxi would pile up over it
            poi.setParameter(aid, LABEL, "")
        for pid in poi.getIDList():
            kind = poi.getType(pid)
            size = {VERTIPORT_TYPE: VERTIPORT_SIZE_M, ROAD_TYPE: ROAD_ACCESS_SIZE_M}.get(kind)
            if size is not None:
                poi.setWidth(pid, size)
                poi.setHeight(pid, size)
            if kind == VERTIPORT_TYPE:
                poi.setParameter(pid, LABEL, pid)
        if legend:
            self._add_legend()

    def _add_legend(self) -> None:
        (xmin, _), (xmax, ymax) = self.conn.simulation.getNetBoundary()
        gap = 0.035 * (xmax - xmin)
        for k, (label, colour) in enumerate(LEGEND):
            pid = f"{LEGEND_PREFIX}{k}"
            self.conn.poi.add(pid, xmin + gap, ymax - gap * (k + 1), colour,
                              poiType="legend", layer=TAXI_LAYER, width=0.6 * gap,
                              height=0.6 * gap)
            self.conn.poi.setParameter(pid, LABEL, label)

    def update(self, x, y, state: np.ndarray, moved: np.ndarray, *, angle=None, z=None) -> None:
        """Move the agents in ``moved`` (indices) to ``x, y`` and turn them to ``angle`` (SUMO's
        degrees, arrays over all agents); recolour those whose ``state`` changed; ``z`` [m]
        (altitude) updates their ``altitude`` parameter and label when it changed."""
        poi, polygon = self.conn.poi, self.conn.polygon
        for a in moved.tolist():
            poi.setPosition(self.ids[a], float(x[a]), float(y[a]))
        self.x[moved] = np.asarray(x, dtype=np.float64)[moved]
        self.y[moved] = np.asarray(y, dtype=np.float64)[moved]
        turned = moved[:0]
        if angle is not None:  # the heading changes at the air model's steps only
            angle = np.asarray(angle, dtype=np.float64)
            turned = np.flatnonzero(angle != self._angle)
            for a in turned.tolist():
                poi.setAngle(self.ids[a], float(angle[a]))
            self._angle[turned] = angle[turned]
        for a in np.union1d(moved, turned).tolist():
            polygon.setShape(self.ids[a] + ARROW_SUFFIX,
                             arrow_shape(self.x[a], self.y[a], self._angle[a]))
        for a in np.flatnonzero(state != self._state).tolist():
            poi.setColor(self.ids[a], STATE_COLOURS[int(state[a])])
            polygon.setColor(self.ids[a] + ARROW_SUFFIX, STATE_COLOURS[int(state[a])])
            poi.setParameter(self.ids[a], "state", STATE_NAMES[int(state[a])])
        self._state = np.asarray(state).copy()
        if z is not None:
            z = np.asarray(z, dtype=np.float64)
            for a in np.flatnonzero(np.abs(z - self._z) > 0.005).tolist():
                aid = self.ids[a]
                poi.setParameter(aid, "altitude", f"{z[a]:.0f}")
                poi.setParameter(aid, LABEL, f"{aid} {z[a]:.0f} m" if z[a] > 0 else "")
            self._z = z.copy()

    @property
    def state(self) -> np.ndarray:
        """The state each taxi is drawn in."""
        return self._state

    def flash(self, t: float, kinds, x, y, *, hold_s: float = 30.0, times=None) -> None:
        """Mark the encounters ``kinds`` (``los``, ``nmac``) at ``x, y`` [m] until ``hold_s``
        after their ``times`` [s] (default ``t``, in time order over the calls) and remove
        the marks whose time is over."""
        poi = self.conn.poi
        while self._flashes and self._flashes[0][0] <= t:
            poi.remove(self._flashes.popleft()[1])
        kinds = list(kinds)
        times = [t] * len(kinds) if times is None else np.asarray(times, float).tolist()
        for kind, xi, yi, te in zip(kinds, np.asarray(x).tolist(), np.asarray(y).tolist(),
                                    times, strict=True):
            pid = f"{kind}:{self._flash_count}"
            self._flash_count += 1
            poi.add(pid, float(xi), float(yi), EVENT_COLOURS.get(kind, (255, 0, 0, 255)),
                    poiType=f"encounter-{kind}", layer=FLASH_LAYER, width=FLASH_SIZE_M,
                    height=FLASH_SIZE_M)
            poi.setParameter(pid, LABEL, str(kind).upper())
            self._flashes.append((te + hold_s, pid))
