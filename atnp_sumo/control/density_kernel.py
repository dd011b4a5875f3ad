"""The density flight-level risks of :mod:`atnp_sumo.control.density`, compiled with numba.

:func:`atnp_sumo.control.density.pair_risk` (numpy, dense over every pair) is the reference.
Here each candidate path meets only the agents near it: at lookahead sample ``k`` a pair farther
apart than ``sqrt(CUTOFF) * 2 sigma_k`` adds ``r^2 / (4 sigma_k^2) exp(-CUTOFF)`` or less, under
``1e-16`` with ``CUTOFF = 37``, so the risks agree with the reference to rounding (the tests allow
1e-12) while the work grows with the neighbours instead of the fleet. A uniform grid per sample,
cells as wide as the cutoff, finds them. The sums run per level straight into the ``(paths,
levels)`` table the decision reads.

The departures' paths against each other (:func:`path_mutual`) change little from one step to
the next: a held departure asks again with the same path, so the caller hands in the last step's
table and only the pairs with a new path are summed. On a large problem the rows of the
airborne traffic's table spread over numba's threads (:func:`level_risk_parallel`). Both give
the serial tables to the bit.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from atnp_sumo.control.mcts_kernel import cell_index, column_members

LANES = 16  # level_risk_parallel's interleaved lanes of rows (a multiple of common thread counts)
CUTOFF = 37.0  # exp(-37) = 8.5e-17: a pair beyond sqrt(CUTOFF) * 2 sigma adds nothing visible


@njit(cache=True)
def _sky_in_cells(other_pos, other_air, other_column, sigmas):
    # Per sample, the agents that can add (airborne, in a column) in cell order, all samples
    # back to back: ``start[k]:start[k + 1]`` are sample k's. A stable selection: the agents
    # kept keep their index order within a cell.
    steps = other_air.shape[0]
    cells = np.empty(steps)
    start = np.zeros(steps + 1, np.int64)
    for k in range(steps):
        inv = 1.0 / (4.0 * sigmas[k] ** 2)
        cells[k] = math.sqrt(CUTOFF / inv) * 1.001 + 1.0
        start[k + 1] = start[k] + np.count_nonzero(other_air[k] & (other_column >= 0))
    sx = np.empty(start[steps])
    sy = np.empty(start[steps])
    scol = np.empty(start[steps], np.int64)
    skey = np.empty(start[steps], np.int64)
    for k in range(steps):
        if start[k + 1] == start[k]:
            continue
        kept = np.flatnonzero(other_air[k] & (other_column >= 0))
        _, _, order, sorted_key = cell_index(other_pos[k, kept, 0], other_pos[k, kept, 1],
                                             cells[k])
        member = kept[order]
        lo, hi = start[k], start[k + 1]
        sx[lo:hi] = other_pos[k, member, 0]
        sy[lo:hi] = other_pos[k, member, 1]
        scol[lo:hi] = other_column[member]
        skey[lo:hi] = sorted_key
    return cells, start, sx, sy, scol, skey


@njit(cache=True)
def _risk_row(c, out, cand_pos, cand_air, sigmas, los_m, cells, start, sx, sy, scol, skey,
              d2, inside):
    # Row c of level_risk's table, sample by sample. In each cell the squared distances are
    # computed first (a loop the compiler vectorises) and the agents inside the cut-off listed
    # without a branch, so that only the exp loop remains, over the same terms in the same
    # order (about half the agents of the 3 x 3 cells are inside: a branch per agent was
    # mispredicted half the time). ``d2`` and ``inside`` are scratch, one entry per agent.
    for k in range(cand_air.shape[0]):
        if not cand_air[k, c] or start[k + 1] == start[k]:
            continue
        inv = 1.0 / (4.0 * sigmas[k] ** 2)
        weight = los_m * los_m * inv
        cell = cells[k]
        base = start[k]
        keys = skey[base:start[k + 1]]
        px, py = cand_pos[k, c, 0], cand_pos[k, c, 1]
        ccx = np.int64(math.floor(px / cell))
        ccy = np.int64(math.floor(py / cell))
        # the three cells of a column are one run of the cell order (column_members): the
        # same terms in the same order as cell by cell
        for dx in (-1, 0, 1):
            lo, hi = column_members(keys, ccx + dx, ccy)
            lo += base
            n = hi + base - lo
            for j in range(n):
                ex = px - sx[lo + j]
                ey = py - sy[lo + j]
                d2[j] = (ex * ex + ey * ey) * inv
            kept = 0
            for j in range(n):
                inside[kept] = j
                kept += d2[j] < CUTOFF
            for t in range(kept):
                j = inside[t]
                out[c, scol[lo + j]] += weight * math.exp(-d2[j])


@njit(cache=True)
def level_risk(cand_pos, cand_air, other_pos, other_air, other_column, columns, sigmas, los_m):
    """``out[c, other_column[o]] += sum_k [both airborne] r^2/(4 s_k^2) exp(-d^2/(4 s_k^2))``,
    shape ``(candidates, columns)``; ``other_column`` < 0 leaves an agent out.

    Each ``out[c, col]`` adds its terms in one fixed order (sample, then neighbouring cell,
    then agent index), so the result is the same to the bit however the work is arranged. At
    each sample the agents that can add (airborne, in a column) are copied out in cell order
    first: the inner loop then reads three contiguous arrays instead of gathering from the
    whole fleet's, the same terms in the same order. The table is built row by row
    (:func:`_risk_row`), which keeps each entry's order."""
    steps, n_cand = cand_air.shape
    out = np.zeros((n_cand, columns))
    if n_cand == 0 or other_air.shape[1] == 0:
        return out
    cells, start, sx, sy, scol, skey = _sky_in_cells(other_pos, other_air, other_column, sigmas)
    d2, inside = np.empty(other_air.shape[1]), np.empty(other_air.shape[1], np.int64)
    for c in range(n_cand):
        _risk_row(c, out, cand_pos, cand_air, sigmas, los_m, cells, start, sx, sy, scol, skey,
                  d2, inside)
    return out


@njit(cache=True, parallel=True)
def level_risk_parallel(cand_pos, cand_air, other_pos, other_air, other_column, columns,
                        sigmas, los_m):
    """:func:`level_risk` with the candidates' rows spread over numba's threads: each row is
    one thread's, added in the same order, so the table is the same to the bit."""
    steps, n_cand = cand_air.shape
    out = np.zeros((n_cand, columns))
    if n_cand == 0 or other_air.shape[1] == 0:
        return out
    cells, start, sx, sy, scol, skey = _sky_in_cells(other_pos, other_air, other_column, sigmas)
    n_other = other_air.shape[1]
    # Rows interleaved over LANES lanes (row c in lane c mod LANES), the lanes split among the
    # threads: neighbouring rows are paths from one vertiport and cost alike, so contiguous
    # blocks of rows, prange's split, would not balance.
    lanes = min(LANES, n_cand)
    for lane in prange(lanes):
        d2, inside = np.empty(n_other), np.empty(n_other, np.int64)
        for c in range(lane, n_cand, lanes):
            _risk_row(c, out, cand_pos, cand_air, sigmas, los_m, cells, start, sx, sy, scol,
                      skey, d2, inside)
    return out


@njit(cache=True, inline="always")
def _mutual_row(a, out, pos, air, inv, weight, reuse, previous):
    # Row a of path_mutual's table.
    steps, n = air.shape
    ra = reuse[a]
    for b in range(n):
        rb = reuse[b]
        if ra >= 0 and rb >= 0:
            out[a, b] = previous[ra, rb]
            continue
        total = 0.0
        for k in range(steps):
            if air[k, a] and air[k, b]:
                ex = pos[k, a, 0] - pos[k, b, 0]
                ey = pos[k, a, 1] - pos[k, b, 1]
                d2 = (ex * ex + ey * ey) * inv[k]
                if d2 < CUTOFF:
                    total += weight[k] * math.exp(-d2)
        out[a, b] = total


@njit(cache=True)
def _sample_weights(sigmas, los_m):
    # level_risk's 1 / (4 sigma_k^2) and r^2 / (4 sigma_k^2), the same expressions
    inv = np.empty(sigmas.size)
    weight = np.empty(sigmas.size)
    for k in range(sigmas.size):
        inv[k] = 1.0 / (4.0 * sigmas[k] ** 2)
        weight[k] = los_m * los_m * inv[k]
    return inv, weight


@njit(cache=True)
def path_mutual(pos, air, sigmas, los_m, reuse, previous):
    """The departures' paths against each other: ``level_risk(pos, air, pos, air, arange(n),
    n, sigmas, los_m)`` to the bit (each entry is one pair's terms, added in sample order), but
    an entry whose two paths both have ``reuse >= 0`` is copied from ``previous[reuse[a],
    reuse[b]]`` (the caller vouches that those are the same two paths, bit for bit, with the
    same ``sigmas`` and ``los_m``). A pair in cells that are not neighbours is beyond the
    cut-off, so the plain pair loop adds exactly the terms the cell search finds."""
    n = air.shape[1]
    out = np.empty((n, n))
    inv, weight = _sample_weights(sigmas, los_m)
    for a in range(n):
        _mutual_row(a, out, pos, air, inv, weight, reuse, previous)
    return out


@njit(cache=True, parallel=True)
def path_mutual_parallel(pos, air, sigmas, los_m, reuse, previous):
    """:func:`path_mutual` with its rows spread over numba's threads (the same table)."""
    n = air.shape[1]
    out = np.empty((n, n))
    inv, weight = _sample_weights(sigmas, los_m)
    for a in prange(n):
        _mutual_row(a, out, pos, air, inv, weight, reuse, previous)
    return out


@njit(cache=True)
def decide(path_risk, mutual, path_of, order, hold_threshold, tie_tolerance, level_cost,
           must_leave):
    """The decision loop of :meth:`DensityLevel.choose
    <atnp_sumo.control.density.DensityLevel.choose>`, compiled: agents in ``order`` take their
    least-risk level (ties within ``tie_tolerance`` to the lowest) or are held (-1) above
    ``hold_threshold``; a committed agent adds its path's column of ``mutual`` to that
    level. Risks are kept per distinct path (``path_of[agent]``): agents on one path have equal
    rows in the reference at every moment (the same start, the same additions in the same
    order), so one row each gives the same numbers with ``paths x paths`` memory instead of
    ``agents x agents``. ``level_cost`` (one per level, zeros for the paper's rule) is added
    to the risks when a level is chosen, not when holding is decided; an agent with
    ``must_leave`` set is never held (a hold rule's bound). ``path_risk`` is updated in place;
    returns ``(chosen, seen)``."""
    d = path_of.size
    paths, levels = path_risk.shape
    seen = np.empty((d, levels))
    chosen = np.full(d, -1, np.int64)
    for i in order:
        row = path_of[i]
        best = path_risk[row, 0]
        for f in range(1, levels):
            if path_risk[row, f] < best:
                best = path_risk[row, f]
        seen[i] = path_risk[row]
        if best > hold_threshold and not must_leave[i]:
            continue
        best = path_risk[row, 0] + level_cost[0]
        for f in range(1, levels):
            if path_risk[row, f] + level_cost[f] < best:
                best = path_risk[row, f] + level_cost[f]
        level = 0
        while not path_risk[row, level] + level_cost[level] <= best + tie_tolerance:
            level += 1
        chosen[i] = level
        for a in range(paths):
            path_risk[a, level] += mutual[a, row]
    return chosen, seen

_warm = False


def warm_up() -> None:
    """Load (or compile) this module's functions for the types the policy passes, on a tiny
    problem, so that a run's first step does not pay for it. Once per process."""
    global _warm
    if _warm:
        return
    pos = np.zeros((1, 1, 2))
    air = np.ones((1, 1), np.bool_)
    risk = level_risk(pos, air, pos.copy(), air.copy(), np.zeros(1, np.int64), 1,
                      np.ones(1), 1.0)
    path_mutual(pos, air, np.ones(1), 1.0, np.full(1, -1, np.int64), np.zeros((0, 0)))
    decide(risk, np.zeros((1, 1)), np.zeros(1, np.int64), np.zeros(1, np.int64), 1.0, 1.0,
           np.zeros(risk.shape[1]), np.zeros(1, np.bool_))
    _warm = True
