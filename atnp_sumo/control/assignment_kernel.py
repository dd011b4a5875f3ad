"""The authors' round-robin rebalancing of idle agents (:func:`atnp_sumo.control.proposed
.rebalance_idle`), compiled with numba.

The reference visits the vertiports in index order, each taking the closest idle agent not yet
placed (``argmin``: ties to the lower index), round after round. Here each vertiport walks its
own list of idle agents sorted by distance once (a stable sort keeps the ``argmin`` ties) past
those placed already, so the work is a sort per vertiport instead of a scan per placement: the
same choices, at 10,000 idle agents in milliseconds rather than seconds.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange


@njit(cache=True)
def round_robin(by_distance, slots):
    """Vertiport of each idle agent (-1: none), given ``by_distance[:, v]``, the idle agents'
    positions sorted by distance to vertiport ``v`` (stable), and the ``slots`` per vertiport."""
    idle, m = by_distance.shape
    slots = slots.copy()
    placed = np.full(idle, -1, np.int64)
    cursor = np.zeros(m, np.int64)
    left = idle
    open_slots = 0
    for v in range(m):
        open_slots += slots[v]
    while left and open_slots:
        for v in range(m):
            if slots[v] == 0:
                continue
            while placed[by_distance[cursor[v], v]] >= 0:
                cursor[v] += 1
            a = by_distance[cursor[v], v]
            placed[a] = v
            slots[v] -= 1
            open_slots -= 1
            left -= 1
            if left == 0:
                break
    return placed


@njit(cache=True, parallel=True)
def by_distance_parallel(dist):
    """``np.argsort(dist, axis=0, kind="stable")`` with the columns (vertiports) spread over
    numba's threads: a stable sort has one result, so the same array."""
    idle, m = dist.shape
    out = np.empty((idle, m), np.int64)
    for v in prange(m):
        out[:, v] = np.argsort(dist[:, v], kind="mergesort")
    return out


_warm = False


def warm_up() -> None:
    """Load (or compile) :func:`round_robin` for the types the policy passes. Once per
    process."""
    global _warm
    if not _warm:
        round_robin(np.zeros((1, 1), np.int64), np.ones(1, np.int64))
        _warm = True


# Squares within this relative margin of the least are decided by hypot: the squares' rounding
# (a few units in the last place) is far inside it.
_MARGIN = 1e-12
_TINY = 1e-290  # below, a square loses precision as a subnormal


@njit(cache=True)
def nearest(x, y, to_x, to_y):
    """Per point ``(x[i], y[i])``, the first ``j`` at the least ``np.hypot(x[i] - to_x[j], y[i] -
    to_y[j])``: ``np.argmin`` of the distance matrix's rows without the matrix. The squares find
    the least; the few within rounding of it are decided by hypot, and a row with a square not
    finite or too small for the squares' precision by hypot alone (NaN first, as argmin)."""
    n, m = x.size, to_x.size
    out = np.zeros(n, np.int64)
    for i in range(n):
        least = np.inf
        for j in range(m):
            dx = x[i] - to_x[j]
            dy = y[i] - to_y[j]
            least = min(least, dx * dx + dy * dy)  # a NaN square is caught below
        exact = not (_TINY < least < np.inf)
        cut = least * (1.0 + _MARGIN)
        best = np.inf
        for j in range(m):
            dx = x[i] - to_x[j]
            dy = y[i] - to_y[j]
            square = dx * dx + dy * dy
            if exact or not square > cut:  # a NaN square is looked at too
                d = np.hypot(dx, dy)
                if np.isnan(d):
                    out[i] = j
                    break
                if d < best:
                    best = d
                    out[i] = j
    return out
