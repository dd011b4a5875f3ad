"""The encounter tracker's inner loops of :mod:`atnp_sumo.air.conflicts`, compiled with numba.

* :func:`swept_candidates_and_geometry` finds every pair of one step whose separation falls
  below a radius, with the same arithmetic, in the same order, as the tree-based reference
  (:func:`atnp_sumo.air.conflicts.swept_pairs_reference`), so every number is bit-identical.
  Candidates come from a uniform grid per level, cells as wide as the radius plus two usual
  half-segments; the few longer segments (a jump between samples) are checked against every
  agent of their level. Both are supersets of the pairs that can meet, and the exact test
  decides, so the grid changes the work, never the result.
* :func:`sorted_member` tells which sorted keys are in another sorted array (a merge).
* :func:`cooldown_step` is one check of the authors' cooldown rule over sorted unordered pairs.

Numba's ``np.hypot`` is the C library's, as numpy's is (checked in the tests), and nothing here
is compiled with fast-math, so no product is fused into another.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_SPAN = np.int64(1) << 20  # cell coordinates as one key with the level: 2^20 cells a side


@njit(cache=True)
def _cell_key(level, cx, cy):
    return (level * (2 * _SPAN) + (cx + _SPAN)) * (2 * _SPAN) + (cy + _SPAN)


@njit(cache=True)
def _push(buffer, found, b):
    """``buffer[found] = b``, the buffer doubled when full; (buffer, found + 1)."""
    if found == buffer.size:
        buffer = np.concatenate((buffer, np.empty(buffer.size, np.int64)))
    buffer[found] = b
    return buffer, found + 1


@njit(cache=True)
def _lower_bound(values, key):
    lo, hi = 0, values.size
    while lo < hi:
        mid = (lo + hi) >> 1
        if values[mid] < key:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(cache=True)
def swept_candidates_and_geometry(sx, sy, x1, y1, level, airborne, across, half, usual,
                                  radius):
    """The pairs ``i < j`` (sorted) of airborne agents on one level whose separation over the
    step falls strictly below ``radius``; returns ``(i, j, d_min, d_end, s, x, y, both)`` as the
    reference's :class:`StepPairs` holds them. ``sx, sy`` are the start positions (the end for an
    agent not ``across``), ``half`` the segments' half lengths, ``usual`` the longest half length
    the grid covers."""
    n = sx.size
    mx = (sx + x1) / 2.0
    my = (sy + y1) / 2.0
    cell = (radius + 2.0 * usual) * (1.0 + 1e-9) + 1e-6
    flying = np.flatnonzero(airborne)
    m = flying.size
    is_long = np.zeros(n, np.bool_)
    keys = np.empty(m, np.int64)
    cxs = np.empty(n, np.int64)
    cys = np.empty(n, np.int64)
    for q in range(m):
        a = flying[q]
        cxs[a] = np.int64(math.floor(mx[a] / cell))
        cys[a] = np.int64(math.floor(my[a] / cell))
        keys[q] = _cell_key(level[a], cxs[a], cys[a])
        is_long[a] = half[a] > usual
    order = np.argsort(keys, kind="mergesort")
    sorted_keys = keys[order]
    members = flying[order]
    longs = flying[is_long[flying]]
    # the occupied cells, and for each the member ranges of its 9 neighbours (found once a
    # cell, not once an agent)
    starts = np.flatnonzero(np.concatenate((np.ones(1, np.bool_),
                                            sorted_keys[1:] != sorted_keys[:-1])))
    cells = starts.size
    cell_keys = sorted_keys[starts]
    cell_of = np.empty(n, np.int64)
    for c in range(cells):
        stop = starts[c + 1] if c + 1 < cells else m
        for r in range(starts[c], stop):
            cell_of[members[r]] = c
    near_lo = np.empty((cells, 9), np.int64)
    near_hi = np.empty((cells, 9), np.int64)
    for c in range(cells):
        a = members[starts[c]]
        w = 0
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                key = _cell_key(level[a], cxs[a] + dx, cys[a] + dy)
                u = _lower_bound(cell_keys, key)
                if u < cells and cell_keys[u] == key:
                    near_lo[c, w] = starts[u]
                    near_hi[c, w] = starts[u + 1] if u + 1 < cells else m
                else:
                    near_lo[c, w] = 0
                    near_hi[c, w] = 0
                w += 1
    # per agent, the neighbours j > a in ascending order: the output comes out sorted
    cap = 1024
    out_i = np.empty(cap, np.int64)
    out_j = np.empty(cap, np.int64)
    count = 0
    buffer = np.empty(64, np.int64)
    for q in range(m):
        a = flying[q]
        found = 0
        if is_long[a]:
            for r in range(m):
                b = flying[r]
                if b <= a or level[b] != level[a]:
                    continue
                reach = (radius + half[a] + half[b]) * (1.0 + 1e-9) + 1e-6
                if math.hypot(mx[b] - mx[a], my[b] - my[a]) < reach:
                    buffer, found = _push(buffer, found, b)
        else:
            c = cell_of[a]
            for w in range(9):
                for r in range(near_lo[c, w], near_hi[c, w]):
                    b = members[r]
                    if b <= a or is_long[b]:
                        continue
                    buffer, found = _push(buffer, found, b)
            for b in longs:  # a long segment after a: its pair is found from here
                if b <= a or level[b] != level[a]:
                    continue
                reach = (radius + half[a] + half[b]) * (1.0 + 1e-9) + 1e-6
                if math.hypot(mx[b] - mx[a], my[b] - my[a]) < reach:
                    buffer, found = _push(buffer, found, b)
        buffer[:found] = np.sort(buffer[:found])
        if count + found > cap:
            while count + found > cap:
                cap *= 2
            out_i = np.concatenate((out_i, np.empty(cap - out_i.size, np.int64)))
            out_j = np.concatenate((out_j, np.empty(cap - out_j.size, np.int64)))
        for k in range(found):
            out_i[count] = a
            out_j[count] = buffer[k]
            count += 1
    # the exact test, as the reference computes it
    i_all = out_i[:count]
    j_all = out_j[:count]
    keep = np.zeros(count, np.bool_)
    d_min = np.empty(count)
    d_end = np.empty(count)
    s_out = np.empty(count)
    both = np.empty(count, np.bool_)
    for k in range(count):
        i = i_all[k]
        j = j_all[k]
        rx = sx[j] - sx[i]
        ry = sy[j] - sy[i]
        dvx = (x1[j] - sx[j]) - (x1[i] - sx[i])
        dvy = (y1[j] - sy[j]) - (y1[i] - sy[i])
        a2 = dvx * dvx + dvy * dvy
        if a2 > 0.0:
            s = -(rx * dvx + ry * dvy) / a2
            s = min(max(s, 0.0), 1.0)
        else:
            s = 1.0
        end = np.hypot(x1[j] - x1[i], y1[j] - y1[i])
        closest = np.hypot(rx + s * dvx, ry + s * dvy)
        b = across[i] and across[j]
        if not b or end <= closest:
            closest = end
            s = 1.0
        d_min[k] = closest
        d_end[k] = end
        s_out[k] = s
        both[k] = b
        keep[k] = closest < radius
    idx = np.flatnonzero(keep)
    i_k = i_all[idx]
    j_k = j_all[idx]
    s_k = s_out[idx]
    px = np.empty(idx.size)
    py = np.empty(idx.size)
    for k in range(idx.size):
        i = i_k[k]
        j = j_k[k]
        s = s_k[k]
        px_i = sx[i] + s * (x1[i] - sx[i])
        py_i = sy[i] + s * (y1[i] - sy[i])
        px_j = sx[j] + s * (x1[j] - sx[j])
        py_j = sy[j] + s * (y1[j] - sy[j])
        px[k] = (px_i + px_j) / 2.0
        py[k] = (py_i + py_j) / 2.0
    return i_k, j_k, d_min[idx], d_end[idx], s_k, px, py, both[idx]


@njit(cache=True)
def sorted_member(keys, sorted_set):
    """``out[k]``: whether ``keys[k]`` is in ``sorted_set``; both sorted ascending."""
    out = np.zeros(keys.size, np.bool_)
    p = 0
    for k in range(keys.size):
        while p < sorted_set.size and sorted_set[p] < keys[k]:
            p += 1
        out[k] = p < sorted_set.size and sorted_set[p] == keys[k]
    return out


@njit(cache=True)
def cooldown_step(t, keys, i, j, d, ground_t, los_keys, los_t, thresholds, los_index,
                  ground_reset_s, cooldown_s):
    """One check of the authors' rule over the unordered pairs ``keys = i * n + j`` (sorted,
    ``i < j``) at distance ``d``: the events per threshold (one per pair; both orders agree, as
    every reset is symmetric), and the pairs' LOS times after it (sorted keys, times), the
    expired ones dropped."""
    events = np.zeros(thresholds.size, np.int64)
    fresh = np.zeros(keys.size, np.bool_)
    tol = 1e-9 * max(1.0, abs(t))
    p = 0
    for k in range(keys.size):
        g = max(ground_t[i[k]], ground_t[j[k]])
        left = g + ground_reset_s - t
        while p < los_keys.size and los_keys[p] < keys[k]:
            p += 1
        if p < los_keys.size and los_keys[p] == keys[k] and los_t[p] > g:
            left = los_t[p] + cooldown_s - t
        if left <= tol:
            for name in range(thresholds.size):
                if d[k] < thresholds[name]:
                    events[name] += 1
            fresh[k] = d[k] < thresholds[los_index]
    # merge: a fresh pair's time is t; every other keeps its own
    out_keys = np.empty(los_keys.size + keys.size, np.int64)
    out_t = np.empty(los_keys.size + keys.size)
    count = 0
    p = 0
    for k in range(keys.size + 1):
        limit = keys[k] if k < keys.size else np.iinfo(np.int64).max
        while p < los_keys.size and los_keys[p] < limit:
            if los_t[p] + cooldown_s - t > 0:
                out_keys[count] = los_keys[p]
                out_t[count] = los_t[p]
                count += 1
            p += 1
        if k == keys.size:
            break
        if p < los_keys.size and los_keys[p] == keys[k]:
            if fresh[k]:
                out_keys[count] = keys[k]
                out_t[count] = t
                count += 1
            elif los_t[p] + cooldown_s - t > 0:
                out_keys[count] = los_keys[p]
                out_t[count] = los_t[p]
                count += 1
            p += 1
        elif fresh[k]:
            out_keys[count] = keys[k]
            out_t[count] = t
            count += 1
    return events, out_keys[:count], out_t[:count]
