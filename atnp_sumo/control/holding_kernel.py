"""The metered hold's release loop (:class:`atnp_sumo.control.holding.MeteredHold`), compiled
with numba.

:func:`atnp_sumo.control.holding.release_reference` (plain Python over a dict of counts) is the
reference; the tests check the two give the same holds on random queues. Here the (sample,
level, cell) keys are first numbered densely (``np.unique`` of every key the step uses), so the
counts are an array and the loop over departures runs compiled.

:func:`meter` does a whole step's metering in one compiled pass when the step's (sample, level,
cell) frame is small enough to count in a dense array (a city's few thousand cells): the cells,
the frame and the counts without a key array, a sort or a search. It holds what
:func:`release` holds on :class:`~atnp_sumo.control.holding.MeteredHold`'s keys (tested), and
says when the frame is too large, for the rule to take the keyed way.
"""

from __future__ import annotations

import numpy as np
from numba import njit


def release(cand_keys, order, due, sky_keys, capacity: int) -> np.ndarray:
    """Which departures the meter holds: ``cand_keys`` ``(K, d)`` the (sample, level, cell)
    keys of each departure's track (-1: no longer airborne), ``order`` the serving order,
    ``due`` the departures released whatever the counts, ``sky_keys`` the airborne traffic's
    keys (any shape, -1 ignored). Bool mask over the ``d`` departures.

    ``order`` must be a permutation of ``range(d)`` and ``due`` have ``d`` entries (checked:
    the compiled loop does not check its indices, and a departure listed twice would add its
    track twice)."""
    c = np.ascontiguousarray
    cand_keys = np.asarray(cand_keys, np.int64)
    order, due = _checked_queue(order, due, cand_keys.shape[1])
    sky = np.asarray(sky_keys, np.int64).reshape(-1)
    sky = sky[sky >= 0]
    flown = cand_keys >= 0
    keys = np.unique(np.concatenate((sky, cand_keys[flown])))
    occupancy = c(np.bincount(np.searchsorted(keys, sky), minlength=keys.size), np.int64)
    slots = np.full(cand_keys.shape, -1, np.int64)
    slots[flown] = np.searchsorted(keys, cand_keys[flown])
    return release_slots(slots, order, due, occupancy, int(capacity))


def _checked_queue(order, due, d: int):
    """``order`` and ``due`` as contiguous int64 / bool arrays, checked to be a permutation of
    ``range(d)`` and ``d`` flags (the compiled loops do not check their indices, and a
    departure listed twice would add its track twice)."""
    c = np.ascontiguousarray
    order, due = c(order, np.int64).reshape(-1), c(due, np.bool_).reshape(-1)
    if due.size != d or not np.array_equal(np.sort(order), np.arange(d)):
        raise ValueError(f"order must be a permutation of range({d}) and due have {d} entries, "
                         f"got order of length {order.size} and due of length {due.size}")
    return order, due


@njit(cache=True)
def release_slots(slots, order, due, occupancy, capacity):
    """The loop: in ``order``, a departure not ``due`` whose track meets a slot at
    ``capacity`` is held; any other is released and adds one to each slot of its track.
    ``occupancy`` (counts per slot) is updated in place."""
    steps, d = slots.shape
    held = np.zeros(d, np.bool_)
    for i in order:
        if not due[i]:
            full = False
            for k in range(steps):
                s = slots[k, i]
                if s >= 0 and occupancy[s] >= capacity:
                    full = True
                    break
            if full:
                held[i] = True
                continue
        for k in range(steps):
            s = slots[k, i]
            if s >= 0:
                occupancy[s] += 1
    return held


#: the most (sample, level, cell) counters :func:`meter` keeps in one array (4 MB of int32):
#: a 2 km grid over 120 km, 3 levels and 6 samples needs 65,000
DENSE_LIMIT = 1 << 20


def meter(sky_positions, sky_airborne, sky_levels, cand_positions, cand_airborne, cand_levels,
          order, due, cell_m, levels_n, capacity):
    """The metered hold of one step: which departures to hold, or None when the frame of the
    step's cells is beyond :data:`DENSE_LIMIT` counters (or a level is outside ``0 ..
    levels_n - 1``), for the caller to take the keyed way. ``*_positions`` ``(K, n, 2)`` [m],
    ``*_airborne`` ``(K, n)``, ``*_levels`` ``(n,)`` of the airborne traffic and of the
    departures, ``order`` and ``due`` as :func:`release` takes them."""
    c = np.ascontiguousarray
    d = cand_airborne.shape[1]
    order, due = _checked_queue(order, due, d)
    sky_levels, cand_levels = c(sky_levels, np.int64), c(cand_levels, np.int64)
    for positions, airborne, levels in ((sky_positions, sky_airborne, sky_levels),
                                        (cand_positions, cand_airborne, cand_levels)):
        # the compiled pass does not check its indices: the keyed way takes (or refuses)
        # anything not shaped as it reads it
        steps, count = np.shape(airborne)
        if np.shape(positions) != (steps, count, 2) or levels.shape != (count,):
            return None
        if levels.size and (levels.min() < 0 or levels.max() >= levels_n):
            return None
    held = np.zeros(d, np.bool_)
    fits = meter_dense(c(sky_positions, np.float64), c(sky_airborne, np.bool_), sky_levels,
                       c(cand_positions, np.float64), c(cand_airborne, np.bool_), cand_levels,
                       order, due, float(cell_m), int(levels_n), int(capacity), DENSE_LIMIT,
                       held)
    return held if fits else None


@njit(cache=True)
def _frame(positions, airborne, cell_m, low, high):
    """Widens ``low``/``high`` (cell x, y) to the airborne samples' cells; False where a cell
    is beyond what an int64 holds (the keyed way then decides, and fails, as before)."""
    steps, n = airborne.shape
    for k in range(steps):
        for a in range(n):
            if airborne[k, a]:
                for axis in range(2):
                    # tested as a float: numba's math.floor is already an integer, whatever
                    # the value (nan and inf included)
                    v = np.floor(positions[k, a, axis] / cell_m)
                    if not abs(v) < 2.0 ** 52:
                        return False
                    cell = np.int64(v)
                    low[axis] = min(low[axis], cell)
                    high[axis] = max(high[axis], cell)
    return True


@njit(cache=True, inline="always")
def _counter(positions, k, a, level, cell_m, low, width, height, levels_n):
    cx = np.int64(np.floor(positions[k, a, 0] / cell_m)) - low[0]
    cy = np.int64(np.floor(positions[k, a, 1] / cell_m)) - low[1]
    return ((k * levels_n + level) * width + cx) * height + cy


@njit(cache=True)
def meter_dense(sky_positions, sky_airborne, sky_levels, cand_positions, cand_airborne,
                cand_levels, order, due, cell_m, levels_n, capacity, limit, held):
    """:func:`meter`'s pass: False (``held`` untouched) when the frame needs more than
    ``limit`` counters."""
    big = np.iinfo(np.int64).max
    low = np.array([big, big], np.int64)
    high = np.array([-big, -big], np.int64)
    if not (_frame(sky_positions, sky_airborne, cell_m, low, high)
            and _frame(cand_positions, cand_airborne, cell_m, low, high)):
        return False
    steps = max(sky_airborne.shape[0], cand_airborne.shape[0])
    if low[0] > high[0]:  # nothing flies
        low[:] = 0
        high[:] = 0
    width, height = high[0] - low[0] + 1, high[1] - low[1] + 1
    if float(steps) * levels_n * width * height > limit:
        return False
    occupancy = np.zeros(steps * levels_n * width * height, np.int32)
    for k in range(sky_airborne.shape[0]):
        for a in range(sky_airborne.shape[1]):
            if sky_airborne[k, a]:
                occupancy[_counter(sky_positions, k, a, sky_levels[a], cell_m, low, width,
                                   height, levels_n)] += 1
    for i in order:
        level = cand_levels[i]
        if not due[i]:
            full = False
            for k in range(cand_airborne.shape[0]):
                if cand_airborne[k, i] and occupancy[_counter(
                        cand_positions, k, i, level, cell_m, low, width, height,
                        levels_n)] >= capacity:
                    full = True
                    break
            if full:
                held[i] = True
                continue
        for k in range(cand_airborne.shape[0]):
            if cand_airborne[k, i]:
                occupancy[_counter(cand_positions, k, i, level, cell_m, low, width, height,
                                   levels_n)] += 1
    return True


_warm = False


def warm_up() -> None:
    """Load (or compile) the loop for the types the rule passes, once per process, so that a
    run's first step does not pay for it."""
    global _warm
    if not _warm:
        release(np.zeros((1, 1), np.int64), np.zeros(1, np.int64), np.zeros(1, np.bool_),
                np.zeros(1, np.int64), 1)
        one = np.zeros((1, 1, 2)), np.ones((1, 1), np.bool_), np.zeros(1, np.int64)
        meter(*one, *one, np.zeros(1, np.int64), np.zeros(1, np.bool_), 1.0, 1, 1)
        _warm = True
