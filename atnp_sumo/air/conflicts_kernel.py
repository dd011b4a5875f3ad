"""The encounter tracker's inner loops of :mod:`atnp_sumo.air.conflicts`, compiled with numba.

* :func:`swept_candidates_and_geometry` finds every pair of one step whose separation falls
  below a radius, with the same arithmetic, in the same order, as the tree-based reference
  (:func:`atnp_sumo.air.conflicts.swept_pairs_reference`), so every number is bit-identical.
  Candidates come from a uniform grid per level, cells as wide as the radius plus two usual
  half-segments; the few longer segments (a jump between samples) are checked against every
  agent of their level. Both are supersets of the pairs that can meet, and the exact test
  decides, so the grid changes the work, never the result.
* :func:`track_step` is one whole step of the encounter tracker and the cooldown rule, fused:
  the same candidates and arithmetic, each pair decided as it is found and never stored, the
  pairs' state kept as keys grouped by row and looked up through per-agent marks. It is what
  :class:`~atnp_sumo.air.conflicts.EncounterTracker` runs; the numpy bookkeeping over the
  tree-based sweep stays as its reference (``engine="reference"``).
  Its rows' loops (:func:`_rows_while_room`) are a function whose arrays are never rebound, and
  an event's arithmetic takes scalars (:func:`_event_values`): numba then counts no references
  inside them. Each count is an atomic operation on the array's header, and with a rebound
  buffer or an array argument in the loop they came twelve to a pair and ten to an event, more
  than the arithmetic.
* :func:`sorted_member` tells which sorted keys are in another sorted array (a merge).
* :func:`cooldown_step` is one check of the authors' cooldown rule over sorted unordered pairs.

Numba's ``np.hypot`` is the C library's, as numpy's is (checked in the tests), and nothing here
is compiled with fast-math, so no product is fused into another.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from numba import njit

_SPAN = np.int64(1) << 20  # cell coordinates as one key with the level: 2^20 cells a side
#: track_step_threaded's blocks of rows per thread: enough for the busy first rows to
#: even out between threads, few enough that each block's own marks cost nothing
ROW_BLOCKS_PER_THREAD = 8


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
    """The first index of the sorted ``values`` not below ``key``."""
    return _lower_bound_in(values, 0, values.size, key)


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
    for q in range(m):
        a = flying[q]
        is_long[a] = half[a] > usual
    longs = flying[is_long[flying]]
    members, cell_of, near_lo, near_hi = _level_grid(mx, my, level, flying, cell)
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
        _, _, ex, ey, cx, cy, s = _geometry(sx, sy, x1, y1, i, j)
        end = np.hypot(ex, ey)
        closest = np.hypot(cx, cy)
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


# Squares of distances within this relative margin of each other are decided by np.hypot: the
# square's rounding (a few units in the last place) is far inside it.
_MARGIN = 1e-12


@njit(cache=True, inline="always")
def _below(square, u, v, limit):
    """``np.hypot(u, v) < limit``, given ``square = u * u + v * v``: the square decides unless it
    is within the margin of the limit's (rare, so the branch is predictable)."""
    bound = limit * limit
    if abs(square - bound) <= bound * _MARGIN:
        return np.hypot(u, v) < limit
    return square < bound


@njit(cache=True, inline="always")
def _approach(sxa, sya, x1a, y1a, sxb, syb, x1b, y1b):
    """The closest approach over the step of agents ``a`` and ``b``, from their start and end
    positions, as the reference computes it: the separation at the start ``(rx, ry)``, at the
    end ``(ex, ey)``, at the closest approach ``(cx, cy)``, and its step fraction ``s``."""
    rx = sxb - sxa
    ry = syb - sya
    dvx = (x1b - sxb) - (x1a - sxa)
    dvy = (y1b - syb) - (y1a - sya)
    a2 = dvx * dvx + dvy * dvy
    if a2 > 0.0:
        s = -(rx * dvx + ry * dvy) / a2
        s = min(max(s, 0.0), 1.0)
    else:
        s = 1.0
    return rx, ry, x1b - x1a, y1b - y1a, rx + s * dvx, ry + s * dvy, s


@njit(cache=True, inline="always")
def _geometry(sx, sy, x1, y1, a, b):
    """:func:`_approach` of the pair ``(a, b)``."""
    return _approach(sx[a], sy[a], x1[a], y1[a], sx[b], sy[b], x1[b], y1[b])


@njit(cache=True, inline="always")
def _event_values(sxa, sya, x1a, y1a, sxb, syb, x1b, y1b, both, continuous, t0, t):
    """An encounter of ``a`` and ``b`` dated, placed and measured as the reference does (the
    closest approach, or the end when no closer): ``(t, distance, x, y)``. Scalars only: an
    array argument would count a reference per event."""
    _, _, ex, ey, cx, cy, s = _approach(sxa, sya, x1a, y1a, sxb, syb, x1b, y1b)
    end = np.hypot(ex, ey)
    if continuous:
        closest = end
        if both:
            closest = np.hypot(cx, cy)
            if end <= closest:
                closest = end
                s = 1.0
        else:
            s = 1.0
        px_a = sxa + s * (x1a - sxa)
        py_a = sya + s * (y1a - sya)
        px_b = sxb + s * (x1b - sxb)
        py_b = syb + s * (y1b - syb)
        return t0 + s * (t - t0), closest, (px_a + px_b) / 2.0, (py_a + py_b) / 2.0
    return t, end, (x1a + x1b) / 2.0, (y1a + y1b) / 2.0


@njit(cache=True)
def _doubled(size, needed):
    """``size`` (at least 16) doubled as often as it takes to reach ``needed``."""
    size = max(size, 16)
    while size < needed:
        size *= 2
    return size


@njit(cache=True)
def _grown(buffer, needed):
    """``buffer`` with room for ``needed`` rows."""
    if needed <= buffer.shape[0]:
        return buffer
    out = np.empty((_doubled(buffer.shape[0], needed),) + buffer.shape[1:], buffer.dtype)
    out[:buffer.shape[0]] = buffer
    return out


@njit(cache=True)
def _wider(buffer, needed):
    """The 2-D ``buffer`` with room for ``needed`` columns."""
    if needed <= buffer.shape[1]:
        return buffer
    out = np.empty((buffer.shape[0], _doubled(buffer.shape[1], needed)), buffer.dtype)
    out[:, :buffer.shape[1]] = buffer
    return out


@njit(cache=True)
def _level_grid(mx, my, level, flying, cell):
    """The occupied cells of the flying agents' midpoints and, per cell, the member ranges of
    its 9 neighbours: ``(members, cell_of, near_lo, near_hi)``."""
    n = mx.size
    m = flying.size
    keys = np.empty(m, np.int64)
    cxs = np.empty(n, np.int64)
    cys = np.empty(n, np.int64)
    for q in range(m):
        a = flying[q]
        cxs[a] = np.int64(math.floor(mx[a] / cell))
        cys[a] = np.int64(math.floor(my[a] / cell))
        keys[q] = _cell_key(level[a], cxs[a], cys[a])
    order = np.argsort(keys, kind="mergesort")
    sorted_keys = keys[order]
    members = flying[order]
    starts = np.flatnonzero(np.concatenate((np.ones(min(m, 1), np.bool_),
                                            sorted_keys[1:] != sorted_keys[:-1])))
    cells = starts.size
    cell_keys = sorted_keys[starts]
    cell_of = np.empty(n, np.int64)
    for c in range(cells):
        stop = starts[c + 1] if c + 1 < cells else m
        for r in range(starts[c], stop):
            cell_of[members[r]] = c
    near_lo = np.zeros((cells, 9), np.int64)
    near_hi = np.zeros((cells, 9), np.int64)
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
                w += 1
    return members, cell_of, near_lo, near_hi


@njit(cache=True)
def track_grid(sx, sy, x1, y1, level, airborne, half, usual, radius, grid):
    """What every row of :func:`track_rows` reads: the segments' midpoints, the flying agents,
    the long segments and the grid of :func:`_level_grid` (all pairs of a level when ``grid``
    is False). ``(mx, my, flying, is_long, longs, members, cell_of, near_lo, near_hi)``."""
    n = sx.size
    mx = (sx + x1) / 2.0
    my = (sy + y1) / 2.0
    flying = np.flatnonzero(airborne)
    is_long = np.zeros(n, np.bool_)
    if grid:
        for a in flying:
            is_long[a] = half[a] > usual
        cell = (radius + 2.0 * usual) * (1.0 + 1e-9) + 1e-6
        members, cell_of, near_lo, near_hi = _level_grid(mx, my, level, flying, cell)
    else:
        is_long[flying] = True
        members = flying
        cell_of = np.zeros(n, np.int64)
        near_lo = np.zeros((0, 9), np.int64)
        near_hi = np.zeros((0, 9), np.int64)
    longs = flying[is_long[flying]]
    return mx, my, flying, is_long, longs, members, cell_of, near_lo, near_hi


@njit(cache=True, nogil=True, inline="always")
def _lower_bound_in(values, lo, hi, key):
    """:func:`_lower_bound` of ``values[lo:hi]``, as an index of ``values`` (a slice would
    count a reference)."""
    while lo < hi:
        mid = (lo + hi) >> 1
        if values[mid] < key:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(cache=True, nogil=True)
def track_rows(first_row, end_row, sx, sy, x1, y1, level, airborne, across, half, radius,
               thresholds, continuous, t0, t, active_keys, active_ptr, cool, cool_thresholds,
               cool_los, ground_t, los_keys, los_t, ground_reset_s, cooldown_s, mx, my,
               flying, is_long, longs, members, cell_of, near_lo, near_hi):
    """Rows ``first_row <= a < end_row`` of :func:`track_step` (the pairs ``(a, b)``, ``b >
    a``), with the grid of :func:`track_grid`. Rows are independent: the state they read and
    write is their own keys, so ranges of rows may run at once (the GIL is released) and their
    outputs, put one after the other in row order, are those of the whole range.

    Returns ``(sampled, ev_pair, ev_count, new_active, new_count, cool_events, los_keys,
    los_t)``: the events as :func:`_events_in_order` orders them; threshold ``k``'s
    new active pairs are ``new_active[k, :new_count[k]]``."""
    n = sx.size
    nt = thresholds.size
    mark = np.full((nt, n), -1, np.int64)  # mark[k, b] == a: (a, b) was active for k
    los_mark = np.full(n, -1, np.int64)  # los_mark[b] == a: (a, b) has a LOS time, at los_pos
    los_pos = np.zeros(n, np.int64)
    # the rows' keys: from first_row * n (the keys are grouped by row, ascending)
    key_lo = np.int64(first_row) * n
    key_hi = np.int64(end_row) * n
    read = np.empty(nt, np.int64)
    old_active = 0
    for k in range(nt):
        lo, hi = active_ptr[k], active_ptr[k + 1]
        read[k] = _lower_bound_in(active_keys, lo, hi, key_lo)
        old_active += _lower_bound_in(active_keys, lo, hi, key_hi) - read[k]
    los_first = _lower_bound(los_keys, key_lo)
    los_end = _lower_bound(los_keys, key_hi)
    sampled = np.zeros(nt, np.int64)
    cool_events = np.zeros(cool_thresholds.size, np.int64)
    new_active = np.empty((nt, old_active // max(nt, 1) + 64), np.int64)
    new_count = np.zeros(nt, np.int64)
    ev_int = np.empty((64, 3), np.int64)
    out_los_keys = np.empty(los_end - los_first + 64, np.int64)
    out_los_t = np.empty(los_end - los_first + 64)
    # the next LOS time to read, the events, the LOS times kept; the candidates and the LOS
    # times of the row that did not fit
    cursor = np.array([los_first, 0, 0, 0, 0], np.int64)
    a = first_row
    while True:
        a = _rows_while_room(a, end_row, cursor, read, sx, sy, x1, y1, level, airborne,
                             across, half, radius, thresholds, continuous, t0, t, active_keys,
                             active_ptr, cool, cool_thresholds, cool_los, ground_t, los_keys,
                             los_t, ground_reset_s, cooldown_s, mx, my, flying, is_long, longs,
                             members, cell_of, near_lo, near_hi, los_first, los_end, mark,
                             los_mark, los_pos, sampled, cool_events, new_active, new_count,
                             ev_int, out_los_keys, out_los_t)
        if a == end_row:
            break
        # row a did not fit: room for it, doubled
        found, row_los = cursor[3], cursor[4]
        new_active = _wider(new_active, new_count.max() + found)
        ev_int = _grown(ev_int, cursor[1] + nt * found)
        out_los_keys = _grown(out_los_keys, cursor[2] + found + row_los)
        out_los_t = _grown(out_los_t, cursor[2] + found + row_los)
    events, kept = cursor[1], cursor[2]
    ev_pair, ev_count = _events_in_order(ev_int, events, nt, n, first_row, end_row)
    return (sampled, ev_pair, ev_count, new_active, new_count, cool_events,
            out_los_keys[:kept], out_los_t[:kept])


@njit(cache=True, nogil=True)
def _rows_while_room(a, end_row, cursor, read, sx, sy, x1, y1, level, airborne, across, half,
                     radius, thresholds, continuous, t0, t, active_keys, active_ptr, cool,
                     cool_thresholds, cool_los, ground_t, los_keys, los_t, ground_reset_s,
                     cooldown_s, mx, my, flying, is_long, longs, members, cell_of, near_lo,
                     near_hi, los_first, los_end, mark, los_mark, los_pos, sampled, cool_events,
                     new_active, new_count, ev_int, out_los_keys, out_los_t):
    """The rows of :func:`track_rows` from ``a`` on, while its buffers have room for the next
    (a row adds at most its candidates per threshold, and its LOS times); returns the first row
    not done, its candidates and LOS times in ``cursor[3:5]``.
    Its own function, its arrays never rebound: numba then counts no references in its loops
    (a rebound array's increments and decrements, atomic, cost more than the arithmetic)."""
    n = sx.size
    nt = thresholds.size
    m = max(flying.size, 1)
    read_from = np.empty(nt, np.int64)
    neighbours = np.empty(m, np.int64)
    passing = np.empty(m, np.int64)
    passing_flags = np.empty(m, np.int64)
    renewed = np.zeros(los_end - los_first + 1, np.bool_)  # the last: pairs without LOS time
    no_los = los_end - los_first
    both_bit = 2 * nt
    cool_bit = 2 * nt + 1
    tol = 1e-9 * max(1.0, abs(t))
    p_los, events, kept = cursor[0], cursor[1], cursor[2]
    while a < end_row:
        row_lo = np.int64(a) * n
        row_hi = row_lo + n
        for k in range(nt):
            read_from[k] = read[k]
            p = read[k]
            stop = active_ptr[k + 1]
            while p < stop and active_keys[p] < row_hi:
                mark[k, active_keys[p] - row_lo] = a
                p += 1
            read[k] = p
        los_start = p_los
        while p_los < los_keys.size and los_keys[p_los] < row_hi:
            b = los_keys[p_los] - row_lo
            los_mark[b] = a
            los_pos[b] = p_los
            p_los += 1
        los_stop = p_los
        found = 0
        if airborne[a]:
            # the candidates b > a: as swept_candidates_and_geometry finds them
            if is_long[a]:
                for r in range(flying.size):
                    b = flying[r]
                    if b <= a or level[b] != level[a]:
                        continue
                    reach = (radius + half[a] + half[b]) * (1.0 + 1e-9) + 1e-6
                    if math.hypot(mx[b] - mx[a], my[b] - my[a]) < reach:
                        neighbours[found] = b
                        found += 1
            else:
                c = cell_of[a]
                for w in range(9):
                    lo, hi = near_lo[c, w], near_hi[c, w]
                    # a cell's members ascend: start past a
                    for r in range(_lower_bound_in(members, lo, hi, a + 1), hi):
                        b = members[r]
                        neighbours[found] = b
                        found += not is_long[b]
                for r in range(longs.size):
                    b = longs[r]
                    if b <= a or level[b] != level[a]:
                        continue
                    reach = (radius + half[a] + half[b]) * (1.0 + 1e-9) + 1e-6
                    if math.hypot(mx[b] - mx[a], my[b] - my[a]) < reach:
                        neighbours[found] = b
                        found += 1
        most = 0
        for k in range(nt):
            most = max(most, new_count[k])
        if (most + found > new_active.shape[1] or events + nt * found > ev_int.shape[0]
                or kept + found + (los_stop - los_start) > out_los_keys.size):
            # no room: the row again once the caller has grown the buffers (marking its
            # entries again marks the same)
            for k in range(nt):
                read[k] = read_from[k]
            p_los = los_start
            cursor[3], cursor[4] = found, los_stop - los_start
            break
        if found:
            # Pass 1, without branches on the data (a mispredicted branch per candidate costs
            # more than its arithmetic): the exact test of every candidate as bits, the pairs
            # within the radius compacted into passing / flags.
            passed = 0
            for q in range(found):
                b = neighbours[q]
                rx, ry, ex, ey, cx, cy, s = _geometry(sx, sy, x1, y1, a, b)
                e2 = ex * ex + ey * ey
                c2 = cx * cx + cy * cy
                both = across[a] & across[b]
                # The reference's d_min is the smaller of two distances (the closest
                # approach's, or the end's when it is no larger or the pair is not across), so
                # "d_min < limit" is "either is"; which one it is matters only for an event.
                flags = np.int64(both) << both_bit
                for k in range(nt):
                    inside_end = _below(e2, ex, ey, thresholds[k])
                    inside_min = inside_end | (both & _below(c2, cx, cy, thresholds[k]))
                    flags |= (np.int64(inside_end) << k) | (np.int64(inside_min) << (nt + k))
                for k in range(cool_thresholds.size):
                    flags |= np.int64(_below(e2, ex, ey, cool_thresholds[k])) << (cool_bit + k)
                inside = _below(e2, ex, ey, radius) | (both & _below(c2, cx, cy, radius))
                passing[passed] = b
                passing_flags[passed] = flags
                passed += inside
            # Pass 2: the bookkeeping of the pairs within the radius.
            for q in range(passed):
                b = passing[q]
                flags = passing_flags[q]
                key = row_lo + b
                both = (flags >> both_bit) & 1
                for k in range(nt):
                    was = np.int64(mark[k, b] == a)
                    inside_end = (flags >> k) & 1
                    sampled[k] += inside_end & (1 - was)
                    if continuous:
                        # inside at the start and still on the level: the same encounter goes on
                        start = ((flags >> (nt + k)) & 1) & (1 - (was & both))
                    else:
                        start = inside_end & (1 - was)
                    if start:  # its time, place and distance: event_values, when read
                        ev_int[events, 0] = k
                        ev_int[events, 1] = a
                        ev_int[events, 2] = b
                        events += 1
                    # written always, kept when inside
                    new_active[k, new_count[k]] = key
                    new_count[k] += inside_end
                if cool and (flags >> cool_bit) != 0:
                    # the authors' rule as cooldown_step checks it (see there)
                    g = max(ground_t[a], ground_t[b])
                    has = los_mark[b] == a
                    at = los_pos[b] - los_first if has else no_los
                    last = los_t[los_pos[b]] if has else -np.inf
                    left = last + cooldown_s - t if last > g else g + ground_reset_s - t
                    due = np.int64(left <= tol)
                    for k in range(cool_thresholds.size):
                        cool_events[k] += due & ((flags >> (cool_bit + k)) & 1)
                    fresh = due & ((flags >> (cool_bit + cool_los)) & 1)
                    out_los_keys[kept] = key
                    out_los_t[kept] = t
                    kept += fresh
                    renewed[at] |= fresh != 0
        # the row's LOS times that were not renewed and have not run out
        for p in range(los_start, los_stop):
            if not renewed[p - los_first] and los_t[p] + cooldown_s - t > 0:
                out_los_keys[kept] = los_keys[p]
                out_los_t[kept] = los_t[p]
                kept += 1
        a += 1
    cursor[0], cursor[1], cursor[2] = p_los, events, kept
    return a


@njit(cache=True, nogil=True, inline="always")
def _event_key(ev_int, e, rows, first_row, n):
    """Event ``e``'s place in (threshold, i, j) order among a block's rows."""
    return (ev_int[e, 0] * rows + ev_int[e, 1] - first_row) * n + ev_int[e, 2]


@njit(cache=True, nogil=True)
def _events_in_order(ev_int, events, nt, n, first_row, end_row):
    """The rows' events (``ev_int`` rows ``(k, i, j)`` with ``first_row <= i < end_row``, in row
    order, any order within a row) sorted by threshold, then ``(i, j)``, as columns: ``(pair,
    count)``, ``pair[0]`` the ``i``, ``pair[1]`` the ``j``, threshold ``k``'s events being the
    ``count[k]`` after those of the thresholds before it. Two stable counting passes
    (by ``j``, then by ``(k, i)``): linear in the events, where a comparison sort of a step's
    hundreds of thousands of events cost more than finding them."""
    rows = end_row - first_row
    order = np.empty(events, np.int64)
    count = np.zeros(nt, np.int64)
    for e in range(events):
        count[ev_int[e, 0]] += 1
    if events < 64:
        # few: an insertion sort on the whole key
        for e in range(events):
            order[e] = e
        for e in range(1, events):
            moving = order[e]
            key = _event_key(ev_int, moving, rows, first_row, n)
            q = e
            while q > 0 and _event_key(ev_int, order[q - 1], rows, first_row, n) > key:
                order[q] = order[q - 1]
                q -= 1
            order[q] = moving
    else:
        by_j = np.empty(events, np.int64)
        start = np.zeros(n + 1, np.int64)
        for e in range(events):
            start[ev_int[e, 2] + 1] += 1
        for b in range(n):
            start[b + 1] += start[b]
        for e in range(events):
            b = ev_int[e, 2]
            by_j[start[b]] = e
            start[b] += 1
        start = np.zeros(nt * rows + 1, np.int64)
        for e in range(events):
            start[ev_int[e, 0] * rows + ev_int[e, 1] - first_row + 1] += 1
        for c in range(nt * rows):
            start[c + 1] += start[c]
        for q in range(events):
            e = by_j[q]
            c = ev_int[e, 0] * rows + ev_int[e, 1] - first_row
            order[start[c]] = e
            start[c] += 1
    pair = np.empty((2, events), np.int64)
    for q in range(events):
        e = order[q]
        pair[0, q] = ev_int[e, 1]
        pair[1, q] = ev_int[e, 2]
    return pair, count


@njit(cache=True)
def event_values(i, j, sx, sy, x1, y1, across, continuous, t0, t):
    """The encounters of the pairs ``(i[e], j[e])`` over the step from ``t0`` to ``t`` that
    :func:`track_step` found (its arguments of these names): rows ``t, distance, x, y``, each
    dated, placed and measured as the reference does. Computed when an event set is first
    read: a run that only counts its events never computes them."""
    value = np.empty((4, i.size))
    for e in range(i.size):
        a, b = i[e], j[e]
        both = across[a] & across[b]
        (value[0, e], value[1, e], value[2, e], value[3, e]) = _event_values(
            sx[a], sy[a], x1[a], y1[a], sx[b], sy[b], x1[b], y1[b], both, continuous, t0, t)
    return value


@njit(cache=True)
def track_step_on_grid(sx, sy, x1, y1, level, airborne, across, half, radius, thresholds,
                       continuous, t0, t, active_keys, active_ptr, cool, cool_thresholds,
                       cool_los, ground_t, los_keys, los_t, ground_reset_s, cooldown_s, mx, my,
                       flying, is_long, longs, members, cell_of, near_lo, near_hi):
    """:func:`track_step` on the grid of :func:`track_grid`: every row, one thread."""
    nt = thresholds.size
    (sampled, ev_pair, ev_count, new_active, new_count, cool_events, out_los_keys,
     out_los_t) = track_rows(0, sx.size, sx, sy, x1, y1, level, airborne, across, half, radius,
                             thresholds, continuous, t0, t, active_keys, active_ptr, cool,
                             cool_thresholds, cool_los, ground_t, los_keys, los_t,
                             ground_reset_s, cooldown_s, mx, my, flying, is_long, longs,
                             members, cell_of, near_lo, near_hi)
    ev_ptr = np.zeros(nt + 1, np.int64)
    new_ptr = np.zeros(nt + 1, np.int64)
    for k in range(nt):
        ev_ptr[k + 1] = ev_ptr[k] + ev_count[k]
        new_ptr[k + 1] = new_ptr[k] + new_count[k]
    flat = np.empty(new_ptr[nt], np.int64)
    for k in range(nt):
        flat[new_ptr[k]:new_ptr[k + 1]] = new_active[k, :new_count[k]]
    return (sampled, ev_pair, ev_ptr, flat, new_ptr, cool_events, out_los_keys, out_los_t)


@njit(cache=True)
def candidate_pairs(mx, my, flying, is_long, longs, members, cell_of, near_lo, near_hi):
    """How many candidate pairs :func:`track_rows` will test on this grid (each pair of agents
    in neighbouring cells, once; the long segments' own not counted, and none without a grid):
    what the tracker weighs before it spreads its rows over threads."""
    cells = near_lo.shape[0]
    if cells == 0:
        return 0
    around = np.zeros(cells, np.int64)
    for c in range(cells):
        for w in range(9):
            around[c] += near_hi[c, w] - near_lo[c, w]
    total = 0
    for r in range(members.size):
        total += around[cell_of[members[r]]]
    return (total - members.size) // 2


def track_step(sx, sy, x1, y1, level, airborne, across, half, usual, radius, grid, thresholds,
               continuous, t0, t, active_keys, active_ptr, cool, cool_thresholds, cool_los,
               cool_radius, ground_t, los_keys, los_t, ground_reset_s, cooldown_s, shared=None):
    """One step of :class:`~atnp_sumo.air.conflicts.EncounterTracker` and, when ``cool``, of
    :class:`~atnp_sumo.air.conflicts.CooldownCounter`, fused: the swept pairs of
    :func:`swept_candidates_and_geometry` (the same candidates, the same arithmetic) are
    decided one at a time and never stored (:func:`track_grid`, then :func:`track_rows` over
    every row, :func:`track_step_on_grid`; :func:`track_step_threaded` spreads the rows over
    threads). ``shared``: :func:`track_grid` of these arguments, when the caller made it
    already (the tracker does, to weigh the step's work first).

    Per-pair state is kept as keys ``i * n + j`` (``i < j``) grouped by row ``i`` ascending, in
    any order within a row: the old active pairs per threshold (``active_keys``, threshold
    ``k``'s in ``active_ptr[k]:active_ptr[k + 1]``) and the pairs' LOS times of the cooldown
    rule (``los_keys``, ``los_t``). A row's old entries are marked in per-agent arrays, so each
    candidate's lookup is one comparison. ``grid`` False checks every pair of a level (for
    coordinates beyond the grid's keys).

    Returns ``(sampled, ev_pair, ev_ptr, new_active, new_ptr, cool_events, new_los_keys,
    new_los_t)``: the encounters the samples show per threshold; the pairs whose encounters
    start, threshold ``k``'s in columns ``ev_ptr[k]:ev_ptr[k + 1]`` sorted by ``(i, j)``
    (``ev_pair`` rows ``i, j``; :func:`event_values` gives their times, distances and places);
    the new active pairs in the layout of the old; the cooldown rule's (unordered) events per
    threshold and its LOS times.
    """
    if shared is None:
        shared = track_grid(sx, sy, x1, y1, level, airborne, half, usual, radius, grid)
    return track_step_on_grid(sx, sy, x1, y1, level, airborne, across, half, radius,
                              thresholds, continuous, t0, t, active_keys, active_ptr, cool,
                              cool_thresholds, cool_los, ground_t, los_keys, los_t,
                              ground_reset_s, cooldown_s, *shared)


_POOLS: dict[int, ThreadPoolExecutor] = {}
# A forked child inherits the pools but not their threads: it would wait on them for ever.
os.register_at_fork(after_in_child=_POOLS.clear)


def track_step_threaded(threads, sx, sy, x1, y1, level, airborne, across, half, usual, radius,
                        grid, thresholds, continuous, t0, t, active_keys, active_ptr, cool,
                        cool_thresholds, cool_los, cool_radius, ground_t, los_keys, los_t,
                        ground_reset_s, cooldown_s, shared=None):
    """:func:`track_step` with its rows on ``threads`` threads, the same outputs to the bit.
    ``shared``: :func:`track_grid` of these arguments, when the caller made it already.

    The rows go in :data:`ROW_BLOCKS_PER_THREAD` blocks per thread of equal size, taken in
    turn by whichever thread is free (row ``a`` has the candidates ``b > a``, so the first
    rows hold most of the work), and the blocks' outputs are put one after the other in row
    order, which is the serial pass's order."""
    nt = thresholds.size
    n = sx.size
    if shared is None:
        shared = track_grid(sx, sy, x1, y1, level, airborne, half, usual, radius, grid)
    blocks = max(1, min(n, threads * ROW_BLOCKS_PER_THREAD))
    edges = [n * b // blocks for b in range(blocks + 1)]
    pool = _POOLS.get(threads)
    if pool is None:
        pool = _POOLS[threads] = ThreadPoolExecutor(threads, thread_name_prefix="tracker")
    args = (sx, sy, x1, y1, level, airborne, across, half, radius, thresholds, continuous, t0,
            t, active_keys, active_ptr, cool, cool_thresholds, cool_los, ground_t, los_keys,
            los_t, ground_reset_s, cooldown_s) + tuple(shared)
    parts = [f.result() for f in [pool.submit(track_rows, edges[b], edges[b + 1], *args)
                                  for b in range(blocks)]]
    sampled = np.sum([part[0] for part in parts], axis=0, dtype=np.int64)
    cool_events = np.sum([part[5] for part in parts], axis=0, dtype=np.int64)

    def by_threshold(counts):  # the parts' per-threshold counts: their columns' starts
        counts = np.array(counts, np.int64).reshape(len(parts), nt)
        ptr = np.zeros(nt + 1, np.int64)
        ptr[1:] = np.cumsum(counts.sum(axis=0))
        return counts, ptr

    ev_counts, ev_ptr = by_threshold([part[2] for part in parts])
    ev_starts = np.cumsum(ev_counts, axis=1) - ev_counts  # each part's threshold k's columns
    ev_pair = np.concatenate([np.empty((2, 0), np.int64)]
                             + [parts[b][1][:, ev_starts[b, k]:ev_starts[b, k] + ev_counts[b, k]]
                                for k in range(nt) for b in range(len(parts))], axis=1)
    _, new_ptr = by_threshold([part[4] for part in parts])
    flat = np.concatenate([np.empty(0, np.int64)]
                          + [part[3][k, :part[4][k]] for k in range(nt) for part in parts])
    return (sampled, ev_pair, ev_ptr, flat, new_ptr, cool_events,
            np.concatenate([part[6] for part in parts]),
            np.concatenate([part[7] for part in parts]))
