"""Conflict detection between airborne agents: loss of separation (LOS) and near mid-air collision.

Two agents are in conflict at a sample when both are airborne, on the same flight level, and
strictly closer than the threshold: LOS below 926 m (0.5 NM), NMAC below 150 m (the paper's
0.15 km for 500 ft). Strict ``<``: a pair exactly at the threshold distance is NOT in conflict.
Distances are ``np.hypot(x[j] - x[i], y[j] - y[i])`` for ``i < j``, one formula everywhere, so a
pair at the threshold is decided the same way by every caller and by the tests' brute force.

:func:`close_pairs` finds the pairs with one ``scipy.spatial.cKDTree`` per flight level
(O(n log n)); :class:`EncounterTracker` turns per-sample pairs into encounter events (an
encounter is counted once, when it starts).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

LOS_M = 926.0  # [m] loss of separation: 0.5 nautical mile
NMAC_M = 150.0  # [m] near mid-air collision: the paper's 0.15 km (500 ft is 152.4 m)
DEFAULT_THRESHOLDS = {"los": LOS_M, "nmac": NMAC_M}

# The tree is queried slightly beyond the radius so that its own distance arithmetic cannot drop a
# pair that np.hypot puts strictly inside; the exact strict test is applied afterwards.
_QUERY_SLACK = 1.0 + 1e-9


def close_pairs(x, y, level, airborne, radius: float):
    """All pairs of airborne agents on the same level strictly closer than ``radius`` [m].

    ``x, y`` [m] and ``level`` (int) are arrays over the ``n`` agents and ``airborne`` a boolean
    mask; positions of agents that are not airborne are ignored (they may be NaN). Returns
    ``(i, j, dist)``: int64 agent indices with ``i < j`` and float64 distances [m], sorted by
    ``(i, j)``.
    """
    x, y, level, airborne = _check_fleet(x, y, level, airborne)
    if not (math.isfinite(radius) and radius > 0):
        raise ValueError(f"radius must be finite and > 0, got {radius!r}")
    return _close_pairs(x, y, level, airborne, float(radius))


def _close_pairs(x, y, level, airborne, radius):
    n = x.size
    found_i, found_j = [], []
    flying = np.flatnonzero(airborne)
    flying_levels = level[flying]
    for lev in np.unique(flying_levels):
        idx = flying[flying_levels == lev]  # ascending, so local i < j maps to global i < j
        if idx.size < 2:
            continue
        # Sliding-midpoint tree (balanced_tree=False): quicker to build, as fast to query here.
        tree = cKDTree(np.column_stack((x[idx], y[idx])), balanced_tree=False)
        pairs = tree.query_pairs(radius * _QUERY_SLACK, output_type="ndarray")
        found_i.append(idx[pairs[:, 0]])
        found_j.append(idx[pairs[:, 1]])
    if not found_i:
        return np.empty(0, np.int64), np.empty(0, np.int64), np.empty(0, np.float64)
    i = np.concatenate(found_i).astype(np.int64, copy=False)
    j = np.concatenate(found_j).astype(np.int64, copy=False)
    dist = np.hypot(x[j] - x[i], y[j] - y[i])
    keep = dist < radius
    i, j, dist = i[keep], j[keep], dist[keep]
    order = np.argsort(i * n + j, kind="stable")
    return i[order], j[order], dist[order]


@dataclass(frozen=True, eq=False)
class Encounters:
    """Encounter events as parallel arrays (one element per event), sorted by ``(t, i, j)``."""

    t: np.ndarray  # [s] simulation time of the sample where the encounter started
    i: np.ndarray  # int64, first agent (i < j)
    j: np.ndarray  # int64, second agent
    distance: np.ndarray  # [m] separation at that sample
    level: np.ndarray  # int64, the flight level both agents are on
    x: np.ndarray  # [m] midpoint of the two agents
    y: np.ndarray  # [m]

    def __len__(self) -> int:
        return int(self.i.size)

    @classmethod
    def empty(cls) -> Encounters:
        f, k = np.empty(0, np.float64), np.empty(0, np.int64)
        return cls(f, k, k, f, k, f, f)


class EncounterTracker:
    """Counts encounters per threshold over a sequence of samples of one fleet.

    An encounter of a pair for a threshold starts at the first sample where the pair is in
    conflict (both airborne, same level, distance strictly below the threshold). The pair cannot
    start another encounter for that threshold until a sample where it is not in conflict: at or
    beyond the threshold, either agent not airborne, or the two on different levels.

    ``counts[name]`` accumulates the number of encounters started. The pairs currently in
    conflict are kept per threshold as a sorted int64 array of keys ``i * n + j``.
    """

    def __init__(self, thresholds: dict[str, float] | None = None):
        thresholds = dict(DEFAULT_THRESHOLDS if thresholds is None else thresholds)
        if not thresholds:
            raise ValueError("thresholds must name at least one distance")
        for name, value in thresholds.items():
            if not isinstance(name, str) or not name:
                raise ValueError(f"threshold names must be non-empty strings, got {name!r}")
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"threshold {name!r} must be finite and > 0, got {value!r}")
        self.thresholds = {name: float(value) for name, value in thresholds.items()}
        self.counts = {name: 0 for name in self.thresholds}
        self._radius = max(self.thresholds.values())
        self.reset()

    def reset(self) -> None:
        """Forget the pairs in conflict, the time and the fleet size (counts are kept)."""
        self._active = {name: np.empty(0, np.int64) for name in self.thresholds}
        self._n: int | None = None
        self._t: float | None = None

    def active_pairs(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """``(i, j)`` of the pairs in conflict for threshold ``name`` at the last sample."""
        keys = self._active[name]
        if self._n is None:
            return keys.copy(), keys.copy()
        return keys // self._n, keys % self._n

    def update(self, t: float, x, y, level, airborne) -> dict[str, Encounters]:
        """Take the sample at time ``t`` [s]; return the encounters that start now, per threshold.

        The fleet size must stay the same between samples and ``t`` must increase.
        """
        if not math.isfinite(t):
            raise ValueError(f"t must be finite, got {t!r}")
        if self._t is not None and not t > self._t:
            raise ValueError(f"t must increase: {t!r} after {self._t!r}")
        x, y, level, airborne = _check_fleet(x, y, level, airborne)
        n = x.size
        if self._n is not None and n != self._n:
            raise ValueError(f"the fleet had {self._n} agents and now has {n}")
        i, j, dist = _close_pairs(x, y, level, airborne, self._radius)
        keys = i * n + j  # sorted, as close_pairs sorts by (i, j)
        events = {}
        for name, threshold in self.thresholds.items():
            inside = dist < threshold
            now = keys[inside]
            before = self._active[name]
            pos = np.searchsorted(before, now)
            seen = np.zeros(now.size, dtype=bool)
            hit = pos < before.size
            seen[hit] = before[pos[hit]] == now[hit]
            start = np.flatnonzero(inside)[~seen]
            events[name] = _events(t, i[start], j[start], dist[start], level, x, y)
            self.counts[name] += int(start.size)
            self._active[name] = now
        self._n = n
        self._t = float(t)
        return events


def _events(t, i, j, dist, level, x, y) -> Encounters:
    return Encounters(
        t=np.full(i.size, float(t)),
        i=i,
        j=j,
        distance=dist,
        level=level[i],
        x=(x[i] + x[j]) / 2.0,
        y=(y[i] + y[j]) / 2.0,
    )


def _check_fleet(x, y, level, airborne):
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    level = np.asarray(level)
    airborne = np.asarray(airborne)
    if x.ndim != 1 or not x.shape == y.shape == level.shape == airborne.shape:
        raise ValueError(
            "x, y, level and airborne must be 1-D arrays of one length, got shapes "
            f"{x.shape}, {y.shape}, {level.shape}, {airborne.shape}"
        )
    if airborne.dtype != bool:
        raise ValueError(f"airborne must be a boolean mask, got dtype {airborne.dtype}")
    if level.size and not np.issubdtype(level.dtype, np.integer):
        raise ValueError(f"level must hold integers, got dtype {level.dtype}")
    level = level.astype(np.int64, copy=False)
    if not (np.isfinite(x[airborne]).all() and np.isfinite(y[airborne]).all()):
        raise ValueError("positions of airborne agents must be finite")
    return x, y, level, airborne
