"""The density flight-level risks of :mod:`atnp_sumo.control.density`, compiled with numba.

:func:`atnp_sumo.control.density.pair_risk` (numpy, dense over every pair) is the reference.
Here each candidate path meets only the agents near it: at lookahead sample ``k`` a pair farther
apart than ``sqrt(CUTOFF) * 2 sigma_k`` adds ``r^2 / (4 sigma_k^2) exp(-CUTOFF)`` or less, under
``1e-16`` with ``CUTOFF = 37``, so the risks agree with the reference to rounding (the tests allow
1e-12) while the work grows with the neighbours instead of the fleet. A uniform grid per sample,
cells as wide as the cutoff, finds them. The sums run per level straight into the ``(paths,
levels)`` table the decision reads.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from atnp_sumo.control.mcts_kernel import cell_index, cell_members

CUTOFF = 37.0  # exp(-37) = 8.5e-17: a pair beyond sqrt(CUTOFF) * 2 sigma adds nothing visible


@njit(cache=True)
def level_risk(cand_pos, cand_air, other_pos, other_air, other_column, columns, sigmas, los_m):
    """``out[c, other_column[o]] += sum_k [both airborne] r^2/(4 s_k^2) exp(-d^2/(4 s_k^2))``,
    shape ``(candidates, columns)``; ``other_column`` < 0 leaves an agent out.

    Each ``out[c, col]`` adds its terms in one fixed order (sample, then neighbouring cell,
    then agent index), so the result is the same to the bit however the work is arranged. At
    each sample the agents that can add (airborne, in a column) are copied out in cell order
    first: the inner loop then reads three contiguous arrays instead of gathering from the
    whole fleet's, the same terms in the same order."""
    steps, n_cand = cand_air.shape
    out = np.zeros((n_cand, columns))
    n_other = other_air.shape[1]
    if n_cand == 0 or n_other == 0:
        return out
    for k in range(steps):
        inv = 1.0 / (4.0 * sigmas[k] ** 2)
        weight = los_m * los_m * inv
        cell = math.sqrt(CUTOFF / inv) * 1.001 + 1.0
        # a stable selection: the agents kept keep their index order within a cell
        kept = np.flatnonzero(other_air[k] & (other_column >= 0))
        if kept.size == 0:
            continue
        _, _, order, sorted_key = cell_index(other_pos[k, kept, 0], other_pos[k, kept, 1], cell)
        member = kept[order]
        sx = other_pos[k, member, 0]
        sy = other_pos[k, member, 1]
        scol = other_column[member]
        for c in range(n_cand):
            if not cand_air[k, c]:
                continue
            px, py = cand_pos[k, c, 0], cand_pos[k, c, 1]
            ccx = np.int64(math.floor(px / cell))
            ccy = np.int64(math.floor(py / cell))
            for dx in (-1, 0, 1):
                for dy in (-1, 0, 1):
                    lo, hi = cell_members(sorted_key, ccx + dx, ccy + dy)
                    for q in range(lo, hi):
                        ex = px - sx[q]
                        ey = py - sy[q]
                        d2 = (ex * ex + ey * ey) * inv
                        if d2 < CUTOFF:
                            out[c, scol[q]] += weight * math.exp(-d2)
    return out


@njit(cache=True)
def decide(path_risk, path_mutual, path_of, order, hold_threshold, tie_tolerance, level_cost):
    """The decision loop of :meth:`DensityLevel.choose
    <atnp_sumo.control.density.DensityLevel.choose>`, compiled: agents in ``order`` take their
    least-risk level (ties within ``tie_tolerance`` to the lowest) or are held (-1) above
    ``hold_threshold``; a committed agent adds its path's column of ``path_mutual`` to that
    level. Risks are kept per distinct path (``path_of[agent]``): agents on one path have equal
    rows in the reference at every moment (the same start, the same additions in the same
    order), so one row each gives the same numbers with ``paths x paths`` memory instead of
    ``agents x agents``. ``level_cost`` (one per level, zeros for the paper's rule) is added
    to the risks when a level is chosen, not when holding is decided. ``path_risk`` is updated
    in place; returns ``(chosen, seen)``."""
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
        if best > hold_threshold:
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
            path_risk[a, level] += path_mutual[a, row]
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
    decide(risk, np.zeros((1, 1)), np.zeros(1, np.int64), np.zeros(1, np.int64), 1.0, 1.0,
           np.zeros(risk.shape[1]))
    _warm = True
