"""Wind: a horizontal air-mass velocity per flight level, optionally varying hour by hour.

An aircraft flies at its airspeed ``v`` along its heading relative to the air; the wind carries
the air mass, so its ground velocity is ``v (cos h, sin h) + w`` (see
:mod:`atnp_sumo.air.kinematics`). Wind is given the meteorological way: ``from_deg`` is the
direction it blows FROM, clockwise from north, so a wind "from 270" (a westerly) blows toward
the east: ``w = -speed (sin from, cos from)`` in the region frame (x east, y north).

A scenario gives one speed for every level (``wind.speed_m_s``), or one per level
(``wind.level_speeds_m_s``), and optionally an hourly CSV (``wind.hourly_csv``) whose rows
replace the speed and direction hour by hour on the run's clock (``demand.start_hour`` is the
hour the run starts at). A calm wind (every speed 0) is no wind at all: the run takes exactly
the paper's code paths (:func:`wind_from_scenario` returns None).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from atnp_sumo.air.demand import read_hourly_table
from atnp_sumo.errors import InputError

#: the most a wind may blow, as a share of the airspeed: beyond, a crosswind cannot be crabbed
#: into with margin, and a headwind could stop an aircraft over the ground
MAX_WIND_SHARE = 0.5


@dataclass(frozen=True)
class Wind:
    """The wind of a run: ``speed_m_s[hour, level]`` from ``from_deg[hour]``.

    ``hours`` is 1 (steady) or 24 (the hour of the day on the run's clock selects the row).
    """

    speed_m_s: np.ndarray  # (hours, levels) [m/s]
    from_deg: np.ndarray  # (hours,) [deg] meteorological: blowing from, clockwise from north
    start_hour: int = 0  # hour of the day at t = 0

    def __post_init__(self):
        speed = np.atleast_2d(np.asarray(self.speed_m_s, dtype=np.float64))
        direction = np.atleast_1d(np.asarray(self.from_deg, dtype=np.float64))
        if speed.shape[0] != direction.shape[0] or speed.shape[0] not in (1, 24):
            raise ValueError("wind needs 1 or 24 hours of speeds and directions")
        if not (np.isfinite(speed).all() and (speed >= 0).all() and np.isfinite(direction).all()):
            raise ValueError("wind speeds must be finite and >= 0, directions finite")
        object.__setattr__(self, "speed_m_s", speed)
        object.__setattr__(self, "from_deg", direction)
        rad = np.radians(direction)
        # Per hour and level: the velocity the air mass moves with (toward from_deg + 180).
        object.__setattr__(self, "_wx", -speed * np.sin(rad)[:, None])
        object.__setattr__(self, "_wy", -speed * np.cos(rad)[:, None])

    @property
    def calm(self) -> bool:
        return not bool(np.any(self.speed_m_s > 0))

    @property
    def max_speed_m_s(self) -> float:
        """The strongest wind at any level and hour (bounds how far anyone drifts in a step)."""
        return float(self.speed_m_s.max())

    def hour_row(self, t_s: float) -> int:
        if self.speed_m_s.shape[0] == 1:
            return 0
        return int((self.start_hour + math.floor(t_s / 3600.0)) % 24)

    def velocity(self, t_s: float, level) -> tuple[np.ndarray, np.ndarray]:
        """``(wx, wy)`` [m/s] at time ``t_s`` on flight levels ``level`` (an int array; -1, a
        departure whose level is not chosen yet, and levels beyond the profile take level 0's
        and the top level's wind)."""
        row = self.hour_row(t_s)
        level = np.asarray(level, dtype=np.int64)
        top = self.speed_m_s.shape[1] - 1
        index = np.minimum(np.maximum(level, 0), top)
        return self._wx[row, index], self._wy[row, index]


def wind_from_scenario(scenario) -> Wind | None:
    """The ``[wind]`` section as a :class:`Wind`, or None when the wind is calm everywhere.

    Refuses (one line naming the key) a wind at or above :data:`MAX_WIND_SHARE` of the airspeed,
    a per-level list whose length is not ``air.flight_levels``, and a malformed hourly CSV.
    """
    levels = scenario["air.flight_levels"]
    per_level = scenario["wind.level_speeds_m_s"]
    source = scenario.source
    if per_level:
        if len(per_level) != levels:
            raise InputError(f"needs one speed per flight level ({levels})", file=source,
                             key="wind.level_speeds_m_s", value=per_level)
        profile = np.asarray(per_level, dtype=np.float64)
        key = "wind.level_speeds_m_s"
    else:
        profile = np.full(levels, scenario["wind.speed_m_s"])
        key = "wind.speed_m_s"
    speeds, directions = profile[None, :], np.asarray([scenario["wind.from_deg"]])
    if scenario["wind.hourly_csv"]:
        if per_level:
            raise InputError("give either wind.level_speeds_m_s or wind.hourly_csv, not both",
                             file=source, key="wind.hourly_csv",
                             value=scenario["wind.hourly_csv"])
        hourly_speed, directions = read_hourly_csv(scenario)
        speeds = np.repeat(hourly_speed[:, None], levels, axis=1)
        key = "wind.hourly_csv"
    limit = MAX_WIND_SHARE * scenario["air.speed_m_s"]
    if speeds.max() >= limit:
        raise InputError(f"a wind of {speeds.max():g} m/s is at least {MAX_WIND_SHARE:g} x the "
                         f"airspeed air.speed_m_s ({limit:g} m/s): aircraft could not hold "
                         "their tracks", file=source, key=key, value=float(speeds.max()))
    wind = Wind(speeds, directions, start_hour=scenario["demand.start_hour"])
    return None if wind.calm else wind


def read_hourly_csv(scenario) -> tuple[np.ndarray, np.ndarray]:
    """``wind.hourly_csv``: a header ``hour,speed_m_s,from_deg`` and a row for each hour
    0..23 (relative to the scenario folder). Returns ``(speed[24], from_deg[24])``."""
    path, rows = read_hourly_table(scenario, "wind.hourly_csv",
                                   ["hour", "speed_m_s", "from_deg"], "wind file")
    speed, direction = {}, {}
    for number, row in enumerate(rows[1:], start=2):
        if not row:
            continue
        try:
            hour, s, d = int(row[0]), float(row[1]), float(row[2])
        except (ValueError, IndexError):
            raise InputError(f"line {number}: expected an hour, a speed and a direction",
                             file=path, value=",".join(row)) from None
        ok = (0 <= hour <= 23 and hour not in speed and math.isfinite(s) and s >= 0
              and math.isfinite(d) and 0 <= d <= 360)
        if not ok:
            raise InputError(f"line {number}: hours 0..23 once each, speeds finite and >= 0, "
                             "directions 0..360", file=path, value=",".join(row))
        speed[hour], direction[hour] = s, d
    if sorted(speed) != list(range(24)):
        raise InputError("needs a row for each hour 0..23", file=path)
    return (np.asarray([speed[h] for h in range(24)]),
            np.asarray([direction[h] for h in range(24)]))
