"""The metered hold's release loop (:class:`atnp_sumo.control.holding.MeteredHold`), compiled
with numba.

:func:`atnp_sumo.control.holding.release_reference` (plain Python over a dict of counts) is the
reference; the tests check the two give the same holds on random queues. Here the (sample,
level, cell) keys are first numbered densely (``np.unique`` of every key the step uses), so the
counts are an array and the loop over departures runs compiled.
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
    d = cand_keys.shape[1]
    order, due = c(order, np.int64).reshape(-1), c(due, np.bool_).reshape(-1)
    if due.size != d or not np.array_equal(np.sort(order), np.arange(d)):
        raise ValueError(f"order must be a permutation of range({d}) and due have {d} entries, "
                         f"got order of length {order.size} and due of length {due.size}")
    sky = np.asarray(sky_keys, np.int64).reshape(-1)
    sky = sky[sky >= 0]
    flown = cand_keys >= 0
    keys = np.unique(np.concatenate((sky, cand_keys[flown])))
    occupancy = c(np.bincount(np.searchsorted(keys, sky), minlength=keys.size), np.int64)
    slots = np.full(cand_keys.shape, -1, np.int64)
    slots[flown] = np.searchsorted(keys, cand_keys[flown])
    return release_slots(slots, order, due, occupancy, int(capacity))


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


_warm = False


def warm_up() -> None:
    """Load (or compile) the loop for the types the rule passes, once per process, so that a
    run's first step does not pay for it."""
    global _warm
    if not _warm:
        release(np.zeros((1, 1), np.int64), np.zeros(1, np.int64), np.zeros(1, np.bool_),
                np.zeros(1, np.int64), 1)
        _warm = True
