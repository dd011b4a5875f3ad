"""What each air taxi is doing, over time: ``air-states.csv``, and the playback that rebuilds the
whole fleet at any time from it and ``air-fcd.xml`` (for ``atnp_sumo.replay`` and the animation).

``air-states.csv`` has the header ``time_s,agent,state,x_m,y_m,z_m`` and one line per change of
an agent's state: at time 0 one line for every agent (where it starts), then a line whenever one
changes. ``state`` is one of :data:`STATE_NAMES`; ``x_m, y_m`` [m] network coordinates and
``z_m`` [m] altitude (0 on the ground) at that moment. Between two changes a grounded taxi stays
where it is; a flying one is wherever ``air-fcd.xml`` puts it. The file is appended with whole
lines (one ``write`` per step), so an interrupted run leaves a valid CSV.

The colours (:data:`STATE_COLOURS`) are the ones sumo-gui, the replay and the animation all use,
picked from the Okabe-Ito palette so that no two are alike and none is like the vertiports'
blue or their road-access POIs' orange.
"""

from __future__ import annotations

import csv
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from atnp_sumo.output.events import LineLog
from atnp_sumo.output.xmlstream import fixed

FILE_NAME = "air-states.csv"
HEADER = ("time_s", "agent", "state", "x_m", "y_m", "z_m")

GROUNDED, EMPTY, OCCUPIED, HELD = 0, 1, 2, 3
STATE_NAMES = ("grounded", "empty", "occupied", "held")
#: what each state means, for legends
STATE_LABELS = ("on the ground, idle", "flying empty", "flying with a passenger",
                "held on the ground (no free level)")
#: RGBA per state: grey, reddish purple, bluish green, near-black
STATE_COLOURS = ((150, 150, 150, 255), (204, 121, 167, 255), (0, 158, 115, 255),
                 (40, 40, 40, 255))
#: loss of separation and near mid-air collision, flashed by the animation: yellow, vermillion
EVENT_COLOURS = {"los": (240, 228, 66, 255), "nmac": (213, 94, 0, 255)}


def taxi_states(flying: np.ndarray, passenger: np.ndarray, held: np.ndarray) -> np.ndarray:
    """The state code of every agent: flying with (``passenger >= 0``) or without a passenger,
    grounded, or held on the ground (``held``: agent indices)."""
    state = np.where(flying, np.where(passenger >= 0, OCCUPIED, EMPTY), GROUNDED)
    state[held] = HELD
    return state.astype(np.int64)


class StateLog(LineLog):
    """``air-states.csv``: :meth:`write_changes` once per step, with the whole fleet."""

    def __init__(self, path: str | Path, agent_ids: list[str]):
        super().__init__(path, HEADER)
        self.ids = list(agent_ids)
        self._state: np.ndarray | None = None

    def write_changes(self, time: float, state: np.ndarray, x, y, z) -> int:
        """Append a line for each agent whose state differs from the last call's (every agent
        on the first call); returns how many."""
        state = np.asarray(state, dtype=np.int64)
        changed = (np.arange(len(state)) if self._state is None
                   else np.flatnonzero(state != self._state))
        self._state = state.copy()
        if len(changed) == 0:
            return 0
        t = fixed(time)
        xs, ys, zs = (np.round(np.asarray(v, dtype=np.float64)[changed], 2) + 0.0
                      for v in (x, y, z))
        self._write("".join(
            f"{t},{self.ids[a]},{STATE_NAMES[s]},{xi:.2f},{yi:.2f},{zi:.2f}\n"
            for a, s, xi, yi, zi in zip(changed.tolist(), state[changed].tolist(), xs.tolist(),
                                        ys.tolist(), zs.tolist(), strict=True)))
        return len(changed)


class TrackError(ValueError):
    """A run folder's air files cannot be played back (missing, malformed): one line."""


@dataclass
class _Changes:
    time: np.ndarray   # sorted
    agent: np.ndarray  # index into ids
    state: np.ndarray
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray


@dataclass
class _Fcd:
    """The airborne samples of ``air-fcd.xml``, one slice per time step (CSR layout)."""
    time: np.ndarray    # (T,)
    start: np.ndarray   # (T + 1,) rows of step k are start[k]:start[k + 1]
    agent: np.ndarray
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    angle: np.ndarray   # SUMO's: degrees clockwise from north


def read_state_changes(path: Path) -> tuple[list[str], _Changes]:
    """The agents (in order of first appearance) and the changes of ``air-states.csv``."""
    try:
        with open(path, newline="", encoding="utf-8") as handle:
            rows = list(csv.reader(handle))
    except OSError as exc:
        raise TrackError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if not rows or tuple(rows[0]) != HEADER:
        raise TrackError(f"{path}: not an air-states file (its header is not "
                         f"{','.join(HEADER)})")
    ids: dict[str, int] = {}
    cols: list[list] = [[], [], [], [], [], []]
    codes = {name: k for k, name in enumerate(STATE_NAMES)}
    for line, row in enumerate(rows[1:], start=2):
        if not row:
            continue  # a blank line (an editor's last newline)
        try:
            t, agent, name, x, y, z = row
            values = (float(t), ids.setdefault(agent, len(ids)), codes[name], float(x),
                      float(y), float(z))
        except (ValueError, KeyError):
            raise TrackError(f"{path}: line {line} is not time,agent,state,x,y,z: "
                             f"{','.join(row)[:80]!r}") from None
        for col, v in zip(cols, values, strict=True):
            col.append(v)
    time = np.asarray(cols[0], dtype=np.float64)
    order = np.argsort(time, kind="stable")
    arrays = [np.asarray(c)[order] for c in cols]
    return list(ids), _Changes(arrays[0], arrays[1].astype(np.int64), arrays[2].astype(np.int64),
                               *(a.astype(np.float64) for a in arrays[3:]))


def read_fcd(path: Path, ids: dict[str, int]) -> _Fcd:
    """``air-fcd.xml`` as :class:`_Fcd`; vehicles not in ``ids`` are added to it."""
    times, start = [], [0]
    cols: list[list] = [[], [], [], [], []]
    try:
        for _, el in ET.iterparse(path, events=("end",)):
            if el.tag == "vehicle":
                cols[0].append(ids.setdefault(el.get("id"), len(ids)))
                cols[1].append(float(el.get("x")))
                cols[2].append(float(el.get("y")))
                cols[3].append(float(el.get("z", 0.0)))
                cols[4].append(float(el.get("angle", 0.0)))
            elif el.tag == "timestep":
                times.append(float(el.get("time")))
                start.append(len(cols[0]))
                el.clear()
    except OSError as exc:
        raise TrackError(f"{path}: cannot read ({exc.strerror or exc})") from None
    except (ET.ParseError, TypeError, ValueError) as exc:
        raise TrackError(f"{path}: not a readable FCD file ({exc})") from None
    time = np.asarray(times, dtype=np.float64)
    if np.any(np.diff(time) <= 0):
        raise TrackError(f"{path}: its time steps do not increase")
    return _Fcd(time, np.asarray(start, dtype=np.int64), np.asarray(cols[0], dtype=np.int64),
                *(np.asarray(c, dtype=np.float64) for c in cols[1:]))


class AirPlayback:
    """The air fleet of a finished run, at any time: ``at(t)`` sets ``x, y, z, angle, state``
    (arrays over :attr:`ids`) to where each taxi was and what it did at ``t`` [s].

    Flying taxis are placed by ``air-fcd.xml``; between two samples they move on the straight
    line between them (``interpolate``), as the viewer steps faster than the air model. Taxis
    on the ground stay where ``air-states.csv`` last put them. Times must not decrease from one
    call to the next (the playback moves forward through both files once)."""

    def __init__(self, run_dir: str | Path, *, interpolate: bool = True):
        run_dir = Path(run_dir)
        states, fcd = run_dir / FILE_NAME, run_dir / "air-fcd.xml"
        if not fcd.is_file():
            raise TrackError(f"{fcd}: not found (a run with output.fcd = true writes it)")
        if not states.is_file():
            raise TrackError(f"{states}: not found (the run is older than this file, or "
                             "output.fcd was false: run it again to play its air fleet back)")
        id_list, self._changes = read_state_changes(states)
        index = {aid: k for k, aid in enumerate(id_list)}
        self._fcd = read_fcd(fcd, index)
        if len(index) > len(id_list):
            stray = list(index)[len(id_list)]
            raise TrackError(f"{fcd}: vehicle {stray!r} is not in {states.name}: the two files "
                             "are not of one run")
        self.ids = list(index)
        n = len(self.ids)
        self.interpolate = interpolate
        self.x, self.y, self.z = np.zeros(n), np.zeros(n), np.zeros(n)
        self.angle = np.zeros(n)
        self.state = np.full(n, GROUNDED, dtype=np.int64)
        self._ground_x, self._ground_y = np.zeros(n), np.zeros(n)
        self._next_change = 0
        self._t = -np.inf
        self.end_s = float(max(self._fcd.time[-1] if len(self._fcd.time) else 0.0,
                               self._changes.time[-1] if len(self._changes.time) else 0.0))

    def recorded_xy(self) -> tuple[np.ndarray, np.ndarray]:
        """Every position [m] either file records (the area the fleet covers)."""
        return (np.concatenate([self._fcd.x, self._changes.x]),
                np.concatenate([self._fcd.y, self._changes.y]))

    def at(self, t: float) -> None:
        if t < self._t:
            raise ValueError(f"time {t} is before the playback's {self._t}")
        self._t = t
        c = self._changes
        stop = int(np.searchsorted(c.time, t, side="right"))
        if stop > self._next_change:
            sl = slice(self._next_change, stop)
            # later lines of the same agent overwrite earlier ones (fancy assignment is ordered)
            self.state[c.agent[sl]] = c.state[sl]
            self._ground_x[c.agent[sl]] = c.x[sl]
            self._ground_y[c.agent[sl]] = c.y[sl]
            self._next_change = stop
        self.x[:], self.y[:], self.z[:] = self._ground_x, self._ground_y, 0.0
        fcd = self._fcd
        k = int(np.searchsorted(fcd.time, t, side="right")) - 1  # the last sample at or before t
        if k < 0:
            return
        rows = slice(fcd.start[k], fcd.start[k + 1])
        agents = fcd.agent[rows]
        # the sample's taxis that still fly (one that has landed since is where the ground is)
        keep = (self.state[agents] == EMPTY) | (self.state[agents] == OCCUPIED)
        airborne = agents[keep]
        ax, ay = fcd.x[rows][keep], fcd.y[rows][keep]
        self.angle[airborne] = fcd.angle[rows][keep]
        self.z[airborne] = fcd.z[rows][keep]
        if self.interpolate and k + 1 < len(fcd.time) and t > fcd.time[k]:
            nxt = slice(fcd.start[k + 1], fcd.start[k + 2])
            row_of = np.full(len(self.ids), -1, dtype=np.int64)
            row_of[fcd.agent[nxt]] = np.arange(nxt.start, nxt.stop)
            r = row_of[airborne]
            both = r >= 0
            w = (t - fcd.time[k]) / (fcd.time[k + 1] - fcd.time[k])
            ax[both] += w * (fcd.x[r[both]] - ax[both])
            ay[both] += w * (fcd.y[r[both]] - ay[both])
        self.x[airborne], self.y[airborne] = ax, ay
