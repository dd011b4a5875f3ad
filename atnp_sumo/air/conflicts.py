"""Conflict detection between airborne agents: loss of separation (LOS) and near mid-air collision.

Two agents are in conflict at a moment when both are airborne, on the same flight level, and
strictly closer than the threshold: LOS below 926 m (0.5 NM), NMAC below 150 m (the paper's
0.15 km for 500 ft). Strict ``<``: a pair exactly at the threshold distance is NOT in conflict.
Distances are ``np.hypot(x[j] - x[i], y[j] - y[i])`` for ``i < j``, one formula everywhere, so a
pair at the threshold is decided the same way by every caller and by the tests' brute force.

Three counting rules, all fed by the same samples (one per step end):

* **Encounters in continuous time** (:class:`EncounterTracker`, ``continuous=True``, the
  project's metric). Within a step the model moves every agent on a straight segment at constant
  speed (the paper's unicycle equations turn first and then fly straight, see
  :mod:`atnp_sumo.air.kinematics`), so the separation of a pair that is airborne on one level at
  both ends of a step is exactly ``|r0 + s dv|`` for ``s`` in [0, 1]: a convex function whose
  minimum (the closest point of approach, CPA) is found in closed form. An encounter starts when
  that minimum falls below the threshold while the pair was not already inside it at the step's
  start; it is dated and placed at the CPA. An agent that takes off during the step is checked at
  the step's end only (it climbs from the pad to its level during the step); one that lands leaves
  its level during the step and is not checked (its last airborne sample was the step's start).
  Candidate pairs are the segments whose midpoints are closer than the threshold plus their
  half lengths (no other pair can come within the threshold): a uniform grid per level in the
  compiled engine (:mod:`atnp_sumo.air.conflicts_kernel`), one ``cKDTree`` per level in the
  numpy reference, so the cost stays near-linear in the pairs.
* **Encounters at samples** (``sampled_counts``, the rule this project used before): the same
  encounters seen only at the step ends. Kept to measure what sampling misses.
* **The authors' cooldown rule** (:class:`CooldownCounter`), which the paper's tables use.

:func:`close_pairs` finds the pairs of one sample with one ``scipy.spatial.cKDTree`` per flight
level (O(n log n)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from atnp_sumo.air.conflicts_kernel import (
    _SPAN,
    candidate_pairs,
    cooldown_step,
    event_values,
    sorted_member,
    swept_candidates_and_geometry,
    track_grid,
    track_step,
    track_step_threaded,
)
from atnp_sumo.threads import kernel_threads

LOS_M = 926.0  # [m] loss of separation: 0.5 nautical mile
NMAC_M = 150.0  # [m] near mid-air collision: the paper's 0.15 km (500 ft is 152.4 m)
DEFAULT_THRESHOLDS = {"los": LOS_M, "nmac": NMAC_M}
#: a step with this many aircraft airborne and this many candidate pairs on its grid
#: (:func:`~atnp_sumo.air.conflicts_kernel.candidate_pairs`) spreads the tracker's rows over
#: threads (the same events and counts). Greedy formations of 10,000 aircraft hold
#: 140,000-1,600,000 candidates a step (the step a whole fleet takes off at once, the most),
#: the full controller's 10,000 fewer than 100,000 over its first 600 s; runs up to 3,000
#: aircraft keep to one core.
PARALLEL_MIN_AIRBORNE = 4000
PARALLEL_MIN_CANDIDATES = 100_000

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
    from scipy.spatial import cKDTree  # not at the top: a run's compiled engine never needs it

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


class Encounters:
    """Encounter events as parallel arrays (one element per event), sorted by ``(t, i, j)``.

    The compiled tracker hands its events over as pairs in ``(i, j)`` order; their times,
    distances and places are computed, and the events put in time order, when an array is
    first read (:meth:`in_time_order`): a run that only counts them (no conflict log) never
    pays for either, and one that reads them gets the same arrays.
    """

    __slots__ = ("_arrays", "_size", "_later")

    def __init__(self, t, i, j, distance, level, x, y):
        self._arrays = (t, i, j, distance, level, x, y)
        self._size = int(np.size(i))
        self._later = None

    @classmethod
    def in_time_order(cls, pair, level, step) -> Encounters:
        """The events of the pairs of columns ``pair`` (rows ``i, j``, sorted by ``(i, j)``),
        the agents' levels ``level``; ``step`` the arguments after the pairs of
        :func:`~atnp_sumo.air.conflicts_kernel.event_values`, which gives their times,
        distances and places when first read, then sorted by time (a stable sort: ``(t, i,
        j)``). The arrays must not change after; they are kept until then (an unread event set
        holds the fleet's levels and positions at its step)."""
        events = cls.__new__(cls)
        events._arrays = None
        events._size = int(pair.shape[1])
        events._later = (pair, level, step)
        return events

    def _columns(self):
        arrays = self._arrays
        if arrays is None:
            later = self._later
            if later is None:  # another thread has just ordered them
                return self._arrays
            pair, level, step = later
            value = event_values(pair[0], pair[1], *step)
            order = np.argsort(value[0], kind="stable")
            i = pair[0][order]
            arrays = (value[0][order], i, pair[1][order], value[1][order], level[i],
                      value[2][order], value[3][order])
            self._arrays = arrays  # before the inputs go, for a reader in another thread
            self._later = None
        return arrays

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self._size} events)"

    # [s] time of the closest approach (continuous) or of the sample (sampled)
    t = property(lambda self: self._columns()[0])
    i = property(lambda self: self._columns()[1])  # int64, first agent (i < j)
    j = property(lambda self: self._columns()[2])  # int64, second agent
    # [m] separation at that moment (the minimum over the step)
    distance = property(lambda self: self._columns()[3])
    level = property(lambda self: self._columns()[4])  # int64, the level both agents are on
    x = property(lambda self: self._columns()[5])  # [m] midpoint of the two agents then
    y = property(lambda self: self._columns()[6])  # [m]

    def __len__(self) -> int:
        return self._size

    @classmethod
    def empty(cls) -> Encounters:
        f, k = np.empty(0, np.float64), np.empty(0, np.int64)
        return cls(f, k, k, f, k, f, f)


@dataclass(frozen=True, eq=False)
class StepPairs:
    """Every pair of one step that came closer than a radius, with where and when.

    ``i < j`` sorted by ``(i, j)``; ``s`` is the step fraction of the closest approach (0 = the
    step's start, 1 = its end), ``d_min`` the separation there, ``d_end`` the separation at the
    step's end, ``x, y`` the pair's midpoint at the closest approach, ``across`` whether both
    agents were airborne on this level at both ends of the step.
    """

    i: np.ndarray
    j: np.ndarray
    d_min: np.ndarray
    d_end: np.ndarray
    s: np.ndarray
    x: np.ndarray
    y: np.ndarray
    across: np.ndarray


def _segments(x0, y0, x1, y1, level, airborne, across):
    x1, y1, level, airborne = _check_fleet(x1, y1, level, airborne)
    across = np.asarray(across, dtype=bool) & airborne
    sx = np.where(across, np.asarray(x0, np.float64), x1)
    sy = np.where(across, np.asarray(y0, np.float64), y1)
    if not (np.isfinite(sx[airborne]).all() and np.isfinite(sy[airborne]).all()):
        raise ValueError("start positions of agents airborne across the step must be finite")
    return sx, sy, x1, y1, level, airborne, across


def swept_pairs(x0, y0, x1, y1, level, airborne, across, radius: float) -> StepPairs:
    """The pairs whose separation over one step falls strictly below ``radius`` [m].

    ``(x0, y0)`` are the positions at the step's start, ``(x1, y1)`` at its end; ``airborne`` and
    ``level`` describe the end. Agents with ``across`` False (not airborne on this level at the
    start) are taken at their end position for the whole step. Exact for straight constant-speed
    motion between the two samples. Compiled (:mod:`atnp_sumo.air.conflicts_kernel`); every
    number is bit-identical to :func:`swept_pairs_reference`.
    """
    sx, sy, x1, y1, level, airborne, across = _segments(x0, y0, x1, y1, level, airborne, across)
    half, usual, grid = _sweep_grid(sx, sy, x1, y1, level, airborne, radius)
    if half[airborne].size < 2:
        f, k = np.empty(0, np.float64), np.empty(0, np.int64)
        return StepPairs(k, k, f, f, f, f, f, np.empty(0, bool))
    if not grid:
        # beyond the grid's keys (a fleet millions of kilometres wide): the tree's way
        return swept_pairs_reference(x0, y0, x1, y1, level, airborne, across, radius)
    return StepPairs(*swept_candidates_and_geometry(sx, sy, x1, y1, level, airborne, across,
                                                    half, usual, float(radius)))


def _sweep_grid(sx, sy, x1, y1, level, airborne, radius):
    """The compiled sweep's plan: ``(half, usual, grid)``, the segments' half lengths, the
    longest the grid covers, and whether the grid's keys can hold the fleet's cells."""
    half = np.hypot(x1 - sx, y1 - sy) / 2.0
    h = half[airborne]
    if h.size < 2:
        return half, 0.0, True
    # The grid covers the usual segments (one step long, give or take rounding); the longer
    # ones, a jump between samples, are checked against their whole level.
    usual = min(float(h.max()),
                float(np.percentile(h, 99)) * (1 + 1e-6) if h.size >= 100 else np.inf)
    cell = (radius + 2.0 * usual) * (1.0 + 1e-9) + 1e-6
    reach = max(float(np.abs((sx + x1)[airborne]).max()),
                float(np.abs((sy + y1)[airborne]).max())) / 2.0 / cell
    grid = reach < int(_SPAN) - 2 and int(level[airborne].max()) < 1 << 20
    return half, usual, grid


def swept_pairs_reference(x0, y0, x1, y1, level, airborne, across, radius: float) -> StepPairs:
    """:func:`swept_pairs` with one ``cKDTree`` per level in numpy: the compiled version's
    oracle in the tests and its fallback for coordinates beyond its grid."""
    from scipy.spatial import cKDTree

    sx, sy, x1, y1, level, airborne, across = _segments(x0, y0, x1, y1, level, airborne, across)
    mx, my = (sx + x1) / 2.0, (sy + y1) / 2.0
    half = np.hypot(x1 - sx, y1 - sy) / 2.0
    n = x1.size
    found_i, found_j = [], []
    flying = np.flatnonzero(airborne)
    flying_levels = level[flying]
    for lev in np.unique(flying_levels):
        idx = flying[flying_levels == lev]
        if idx.size < 2:
            continue
        # Two segments can only meet within the radius if their midpoints are closer than the
        # radius plus both half lengths. One query at the radius plus twice the usual half
        # length finds every pair of usual segments; the few longer ones (a jump between
        # samples) are queried one by one at their own reach, so they cannot widen the query
        # of everyone else.
        h = half[idx]
        # Segments within a millionth of the 99th percentile are "usual": every flown segment
        # is one step long, give or take rounding, and only a real jump should be long.
        usual = min(float(h.max()),
                    float(np.percentile(h, 99)) * (1 + 1e-6) if idx.size >= 100 else np.inf)
        tree = cKDTree(np.column_stack((mx[idx], my[idx])), balanced_tree=False)
        reach = (radius + 2.0 * usual) * _QUERY_SLACK + 1e-6
        pairs = tree.query_pairs(reach, output_type="ndarray")
        a, b = pairs[:, 0], pairs[:, 1]
        is_long = h > usual
        long_ = np.flatnonzero(is_long)
        if long_.size:
            # The long segments' pairs come from their own queries: drop them from the
            # usual query's (where some were found already) and add each once.
            widest = float(h.max())
            hits = tree.query_ball_point(np.column_stack((mx[idx[long_]], my[idx[long_]])),
                                         (radius + h[long_] + widest) * _QUERY_SLACK + 1e-6)
            extra_a = np.repeat(long_, [len(hit) for hit in hits])
            extra_b = np.concatenate([np.asarray(hit, dtype=np.int64) for hit in hits])
            lo, hi = np.minimum(extra_a, extra_b), np.maximum(extra_a, extra_b)
            extra = np.unique((lo * idx.size + hi)[lo < hi])
            plain = ~(is_long[a] | is_long[b])
            a = np.concatenate((a[plain], extra // idx.size))
            b = np.concatenate((b[plain], extra % idx.size))
        found_i.append(idx[a])
        found_j.append(idx[b])
    if not found_i:
        f, k = np.empty(0, np.float64), np.empty(0, np.int64)
        return StepPairs(k, k, f, f, f, f, f, np.empty(0, bool))
    i = np.concatenate(found_i).astype(np.int64, copy=False)
    j = np.concatenate(found_j).astype(np.int64, copy=False)
    rx, ry = sx[j] - sx[i], sy[j] - sy[i]  # separation at the start
    dvx = (x1[j] - sx[j]) - (x1[i] - sx[i])  # change of the separation over the step
    dvy = (y1[j] - sy[j]) - (y1[i] - sy[i])
    a = dvx * dvx + dvy * dvy
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(a > 0.0, np.clip(-(rx * dvx + ry * dvy) / a, 0.0, 1.0), 1.0)
    d_end = np.hypot(x1[j] - x1[i], y1[j] - y1[i])
    d_min = np.hypot(rx + s * dvx, ry + s * dvy)
    # A pair with an agent that was not on the level at the step's start is seen at the end
    # only; the closed form may also round a hair above an end sample.
    both = across[i] & across[j]
    at_end = ~both | (d_end <= d_min)
    d_min = np.where(at_end, d_end, d_min)
    s = np.where(at_end, 1.0, s)
    keep = d_min < radius
    order = np.flatnonzero(keep)[np.argsort(i[keep] * n + j[keep], kind="stable")]
    i, j, s, d_min, d_end, both = i[order], j[order], s[order], d_min[order], d_end[order], \
        both[order]
    px_i, py_i = sx[i] + s * (x1[i] - sx[i]), sy[i] + s * (y1[i] - sy[i])
    px_j, py_j = sx[j] + s * (x1[j] - sx[j]), sy[j] + s * (y1[j] - sy[j])
    return StepPairs(i, j, d_min, d_end, s, (px_i + px_j) / 2.0, (py_i + py_j) / 2.0, both)


class EncounterTracker:
    """Counts encounters per threshold over a sequence of samples of one fleet.

    ``continuous=True`` (the default): an encounter of a pair for a threshold starts when the
    pair's separation, followed through the step in continuous time (see the module docstring),
    falls strictly below the threshold while the pair was not inside it at the step's start.
    ``continuous=False``: only the samples are looked at, and an encounter starts at the first
    sample where the pair is in conflict. Either way a pair cannot start another encounter for a
    threshold until it is out of conflict again: at or beyond the threshold, either agent not
    airborne, or the two on different levels.

    ``counts[name]`` accumulates the encounters started under the tracker's rule and
    ``sampled_counts[name]`` those the samples alone show (equal to ``counts`` when
    ``continuous=False``). :attr:`last_pairs` holds the last step's pairs (computed when asked).

    ``engine="compiled"`` (the default) does a whole step in one compiled pass
    (:func:`~atnp_sumo.air.conflicts_kernel.track_step`: the swept pairs are decided one at a
    time, never stored); ``engine="reference"`` does it in numpy over
    :func:`swept_pairs_reference`, the tests' oracle. Every event and count is the same.
    From :data:`PARALLEL_MIN_AIRBORNE` aircraft airborne and :data:`PARALLEL_MIN_CANDIDATES`
    candidate pairs the compiled pass spreads its rows over ``threads`` threads (default:
    :func:`atnp_sumo.threads.kernel_threads`, numba's count in the main thread, one elsewhere),
    again with the same results.
    """

    ENGINES = ("compiled", "reference")

    def __init__(self, thresholds: dict[str, float] | None = None, *, continuous: bool = True,
                 engine: str = "compiled", threads: int | None = None):
        if threads is not None and (not isinstance(threads, int) or isinstance(threads, bool)
                                    or threads < 1):
            raise ValueError(f"threads must be an integer >= 1 or None, got {threads!r}")
        self.threads = threads
        thresholds = dict(DEFAULT_THRESHOLDS if thresholds is None else thresholds)
        if not thresholds:
            raise ValueError("thresholds must name at least one distance")
        for name, value in thresholds.items():
            if not isinstance(name, str) or not name:
                raise ValueError(f"threshold names must be non-empty strings, got {name!r}")
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"threshold {name!r} must be finite and > 0, got {value!r}")
        if engine not in self.ENGINES:
            raise ValueError(f"engine must be one of {self.ENGINES}, got {engine!r}")
        self.thresholds = {name: float(value) for name, value in thresholds.items()}
        self.continuous = bool(continuous)
        self.engine = engine
        self.counts = {name: 0 for name in self.thresholds}
        self.sampled_counts = {name: 0 for name in self.thresholds}
        self._radius = max(self.thresholds.values())
        self._threshold_array = np.array(list(self.thresholds.values()), np.float64)
        self.reset()

    def reset(self) -> None:
        """Forget the pairs in conflict, the last sample and the fleet size (counts are kept)."""
        # The pairs in conflict at the last sample, as keys i * n + j: the reference keeps one
        # sorted array per threshold, the compiled engine one array grouped by row i (any
        # order within a row), threshold k's keys in _ptr[k]:_ptr[k + 1].
        self._active = {name: np.empty(0, np.int64) for name in self.thresholds}
        self._keys = np.empty(0, np.int64)
        self._ptr = np.zeros(len(self.thresholds) + 1, np.int64)
        self._n: int | None = None
        self._t: float | None = None
        self._last = None  # (x, y, level, airborne) of the last sample
        self._last_step = None  # swept_pairs' arguments for the last step
        self._last_pairs: StepPairs | None = None

    @property
    def last_pairs(self) -> StepPairs | None:
        """The last step's :class:`StepPairs` (within the largest threshold), or None."""
        if self._last_pairs is None and self._last_step is not None:
            sweep = swept_pairs if self.engine == "compiled" else swept_pairs_reference
            self._last_pairs = sweep(*self._last_step, self._radius)
        return self._last_pairs

    def active_pairs(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """``(i, j)`` of the pairs in conflict for threshold ``name`` at the last sample,
        sorted."""
        if self.engine == "compiled":
            k = list(self.thresholds).index(name)
            keys = np.sort(self._keys[self._ptr[k]:self._ptr[k + 1]])
        else:
            keys = self._active[name]
        if self._n is None:
            return keys.copy(), keys.copy()
        return keys // self._n, keys % self._n

    def update(self, t: float, x, y, level, airborne,
               cooldown: CooldownCounter | None = None) -> dict[str, Encounters]:
        """Take the sample at time ``t`` [s]; return the encounters that start since the last
        sample, per threshold.

        The fleet size must stay the same between samples and ``t`` must increase. With
        ``cooldown``, that counter's check at ``t`` is made on the same pairs (its largest
        threshold must not exceed the tracker's), as ``cooldown.update`` with the pairs within
        its largest threshold at ``t`` would make it.
        """
        if not math.isfinite(t):
            raise ValueError(f"t must be finite, got {t!r}")
        if self._t is not None and not t > self._t:
            raise ValueError(f"t must increase: {t!r} after {self._t!r}")
        # the tracker's own copies: kept as the last sample, and read by events read later
        x, y, level, airborne = (a.copy() for a in _check_fleet(x, y, level, airborne))
        n = x.size
        if self._n is not None and n != self._n:
            raise ValueError(f"the fleet had {self._n} agents and now has {n}")
        if cooldown is not None:
            if cooldown._n is None:
                raise ValueError("call the cooldown's start() before the first update")
            if cooldown._n != n:
                raise ValueError(f"the cooldown counts {cooldown._n} agents, the fleet has {n}")
            if max(cooldown.thresholds.values()) > self._radius:
                raise ValueError("the cooldown's thresholds must not exceed the tracker's")
        if self.continuous and self._last is not None:
            x0, y0, level0, airborne0 = self._last
            across = airborne & airborne0 & (level == level0)
        else:
            x0, y0, across = x, y, np.zeros(n, dtype=bool)
        t0 = self._t if self._t is not None else t
        if self.engine == "compiled":
            events = self._update_compiled(t0, t, x0, y0, x, y, level, airborne, across,
                                           cooldown)
        else:
            events = self._update_reference(t0, t, x0, y0, x, y, level, airborne, across,
                                            cooldown)
        self._n = n
        self._t = float(t)
        self._last = (x, y, level, airborne)
        self._last_step = (x0, y0) + self._last + (across,)
        return events

    def _update_compiled(self, t0, t, x0, y0, x, y, level, airborne, across, cooldown):
        sx, sy, x1, y1, level, airborne, across = _segments(x0, y0, x, y, level, airborne,
                                                            across)
        half, usual, grid = _sweep_grid(sx, sy, x1, y1, level, airborne, self._radius)
        if cooldown is None:
            cool_thresholds, los_index, cool_radius = np.empty(0), 0, 0.0
            ground_t = np.zeros(x.size)
            los_keys, los_t = np.empty(0, np.int64), np.empty(0)
            reset_s, cooldown_s = 0.0, 0.0
        else:
            cool_names = list(cooldown.thresholds)
            cool_thresholds = np.array([cooldown.thresholds[k] for k in cool_names], np.float64)
            los_index, cool_radius = cool_names.index(cooldown.los), float(cool_thresholds.max())
            ground_t = cooldown._ground_t
            los_keys, los_t = cooldown._grouped_los()
            reset_s, cooldown_s = cooldown.ground_reset_s, cooldown.cooldown_s
        # the grid first: it tells how much work the step's rows hold
        shared = track_grid(sx, sy, x1, y1, level, airborne, half, usual, self._radius, grid)
        args = (sx, sy, x1, y1, level, airborne, across, half, usual, self._radius, grid,
                self._threshold_array, self.continuous, float(t0), float(t), self._keys,
                self._ptr, cooldown is not None, cool_thresholds, los_index, cool_radius,
                ground_t, los_keys, los_t, reset_s, cooldown_s)
        # the sizes first: asking numba its thread count starts its thread pool
        large = (np.count_nonzero(airborne) >= PARALLEL_MIN_AIRBORNE
                 and candidate_pairs(*shared) >= PARALLEL_MIN_CANDIDATES)
        threads = 1
        if large:
            threads = self.threads if self.threads is not None else kernel_threads()
        if threads > 1:
            stepped = track_step_threaded(threads, *args, shared=shared)
        else:
            stepped = track_step(*args, shared=shared)
        (sampled, ev_pair, ev_ptr, self._keys, self._ptr, cool_events, new_los_keys,
         new_los_t) = stepped
        if cooldown is not None:
            cooldown._absorb(float(t), cool_events, new_los_keys, new_los_t, airborne)
        events = {}
        step = (sx, sy, x1, y1, across, self.continuous, float(t0), float(t))
        for k, name in enumerate(self.thresholds):
            lo, hi = ev_ptr[k], ev_ptr[k + 1]
            events[name] = Encounters.in_time_order(ev_pair[:, lo:hi], level, step)
            self.counts[name] += int(hi - lo)
            self.sampled_counts[name] += int(sampled[k])
        self._last_pairs = None
        return events

    def _update_reference(self, t0, t, x0, y0, x, y, level, airborne, across, cooldown):
        n = x.size
        pairs = swept_pairs_reference(x0, y0, x, y, level, airborne, across, self._radius)
        keys = pairs.i * n + pairs.j  # sorted
        events = {}
        for name, threshold in self.thresholds.items():
            inside_end = pairs.d_end < threshold
            was = sorted_member(keys, self._active[name])
            self.sampled_counts[name] += int((inside_end & ~was).sum())
            if self.continuous:
                # Inside at the start and still on the level: the same encounter goes on.
                start = np.flatnonzero((pairs.d_min < threshold) & ~(was & pairs.across))
                when = t0 + pairs.s[start] * (t - t0)
                dist, mx, my = pairs.d_min[start], pairs.x[start], pairs.y[start]
            else:
                start = np.flatnonzero(inside_end & ~was)
                when = np.full(start.size, float(t))
                dist = pairs.d_end[start]
                i, j = pairs.i[start], pairs.j[start]
                mx, my = (x[i] + x[j]) / 2.0, (y[i] + y[j]) / 2.0
            order = np.lexsort((pairs.j[start], pairs.i[start], when))
            start, when, dist, mx, my = start[order], when[order], dist[order], mx[order], my[order]
            i, j = pairs.i[start], pairs.j[start]
            events[name] = Encounters(when, i, j, dist, level[i], mx, my)
            self.counts[name] += int(start.size)
            self._active[name] = keys[inside_end]
        if cooldown is not None:
            close = pairs.d_end < max(cooldown.thresholds.values())
            cooldown.update(t, pairs.i[close], pairs.j[close], pairs.d_end[close], airborne)
        self._last_pairs = pairs
        return events


class CooldownCounter:
    """The authors' event rule, which the paper's tables count (from their public code).

    At every step end, over *ordered* pairs ``(a, b)`` of airborne agents on one level: the pair's
    cooldown falls by the time since the last check (never below 0); an event is counted for
    each threshold the distance is strictly below while the cooldown is 0; a LOS event sets the
    pair's cooldown to ``cooldown_s`` (60 s); every agent on the ground at a step end has its row
    *and its column* (every pair ``(a, .)`` and ``(., a)``) reset to ``ground_reset_s`` (20 s),
    as the authors' ``event_cooldown[grounded] = 20; event_cooldown[:, grounded] = 20`` does, so
    a pair's first check after either of its agents took off is skipped in both orders (the
    initial fleet counts as on the ground). ``counts[name]`` is the number of ordered events
    halved, as the authors report it.

    The cooldown of ``(a, b)`` is whichever was set last, a LOS event of the pair or a ground
    reset of ``a`` or of ``b``, less the time elapsed since; it is kept sparsely (the pairs with a
    LOS cooldown, plus one ground time per agent), so memory is linear in the fleet.
    """

    def __init__(self, thresholds: dict[str, float] | None = None, *, cooldown_s: float = 60.0,
                 ground_reset_s: float = 20.0, los: str = "los"):
        self.thresholds = dict(DEFAULT_THRESHOLDS if thresholds is None else thresholds)
        if los not in self.thresholds:
            raise ValueError(f"the threshold that sets the cooldown ({los!r}) must be named")
        self.los = los
        self.cooldown_s = float(cooldown_s)
        self.ground_reset_s = float(ground_reset_s)
        self.ordered = {name: 0 for name in self.thresholds}
        # unordered pair keys a * n + b (a < b) grouped by row a ascending, and their LOS times
        self._keys = np.empty(0, np.int64)
        self._los_t = np.empty(0, np.float64)
        self._ground_t: np.ndarray | None = None  # last step end each agent was on the ground
        self._n: int | None = None

    @property
    def counts(self) -> dict[str, float]:
        return {name: value / 2.0 for name, value in self.ordered.items()}

    def start(self, t: float, n: int) -> None:
        """The fleet of ``n`` agents stands on the ground at ``t`` (the run's start)."""
        self._n = int(n)
        self._ground_t = np.full(self._n, float(t))

    def update(self, t: float, i, j, d_end, airborne) -> None:
        """The check at step end ``t`` [s]: ``(i, j, d_end)`` are the unordered pairs of
        airborne agents on one level within the largest threshold at ``t`` (``i < j``)."""
        airborne = np.asarray(airborne, dtype=bool)
        if self._n is None:
            raise ValueError("call start() with the run's first time before the first update")
        n = self._n
        i = np.asarray(i, np.int64)
        j = np.asarray(j, np.int64)
        d = np.asarray(d_end, np.float64)
        keys = i * n + j
        if keys.size > 1 and not (keys[1:] > keys[:-1]).all():
            order = np.argsort(keys, kind="stable")
            i, j, d, keys = i[order], j[order], d[order], keys[order]
        names = list(self.thresholds)
        los_keys, los_t = self._keys, self._los_t
        if los_keys.size > 1 and not (los_keys[1:] > los_keys[:-1]).all():
            # the fused tracker keeps them grouped by row only (see EncounterTracker.update)
            order = np.argsort(los_keys, kind="stable")
            los_keys, los_t = los_keys[order], los_t[order]
        # Every reset is symmetric (a LOS sets both orders, a ground reset a row and a column),
        # so both orders of a pair count alike: one unordered check, counted twice.
        events, los_keys, los_t = cooldown_step(
            float(t), keys, i, j, d, self._ground_t, los_keys, los_t,
            np.array([self.thresholds[name] for name in names], np.float64),
            names.index(self.los), self.ground_reset_s, self.cooldown_s)
        self._absorb(float(t), events, los_keys, los_t, airborne)

    def _grouped_los(self) -> tuple[np.ndarray, np.ndarray]:
        """The pairs' LOS times: keys ``a * n + b`` grouped by row ``a`` ascending, times."""
        return self._keys, self._los_t

    def _absorb(self, t, events, los_keys, los_t, airborne) -> None:
        """Keep the outcome of one check at ``t``: its unordered events per threshold, the
        pairs' LOS times after it, and the agents on the ground at ``t``."""
        for k, name in enumerate(self.thresholds):
            self.ordered[name] += 2 * int(events[k])
        self._keys, self._los_t = los_keys, los_t
        self._ground_t[~np.asarray(airborne, dtype=bool)] = float(t)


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
