"""The UCT searches of :mod:`atnp_sumo.control.mcts`, compiled with numba.

:meth:`MctsTrajectory._search <atnp_sumo.control.mcts.MctsTrajectory._search>` is the reference:
this module runs the same search, operation for operation, so a plan is bit-identical to it (the
tests compare the two on random worlds and whole runs). What makes that hold:

* **The same floating-point operations in the same order.** numba compiles without fast-math,
  so LLVM neither reorders nor fuses them; ``min``/``max`` are written as the comparisons Python
  makes (the first of equal values wins), so even the sign of a zero turn rate is the same.
* **The same elementary functions.** ``cos``, ``sin`` and ``atan2`` call the C library as
  CPython does. CPython's ``math.hypot`` is its own algorithm (scaled, compensated, with a
  correction step), not the C library's, and differs from it in the last bit for about 0.1 % of
  arguments; :func:`cpython_hypot` is that algorithm. ``numpy.hypot``, which the reference uses
  for neighbourhoods, is the C library's, as numba's ``math.hypot`` is. ``math.remainder`` is
  exact in IEEE arithmetic; :func:`ieee_remainder` is CPython's way of computing it.
* **The same decisions, sooner.** Where the reference only compares a distance with a bound
  (the trigger's LOS, the neighbourhoods' reach), the squared distance decides when it is more
  than 1 m from the bound (:func:`_closer`) and the exact ``hypot`` decides the close calls;
  prunes that only stop a search early (pairs that cannot meet) use the squares alone.

Everything a search needs is passed in flat arrays: the joint rollout's samples (changed in place
by the re-flights, as :meth:`JointRollout.refly <atnp_sumo.control.mcts.JointRollout.refly>`
does), the neighbourhoods in compressed rows, and each searched agent's root actions. The tree
lives in arrays allocated once per call, sized by the iteration count (a search expands at most
one node per iteration). Compiled functions are cached on disk beside this file (numba's
``cache=True``), so only the first run on a machine pays the compilation (a few seconds).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange, types
from numba.extending import intrinsic

from atnp_sumo.air.kinematics_kernel import _clip, crab, unicycle_step, wrap

_TWO_PI = 2.0 * math.pi
_HALF_PI = math.pi / 2
_LAND = 0  # root-free action lists: 0 = "land", 1..3 = the turn rates 0, -omega_max, +omega_max
_DBL_MIN = 2.2250738585072014e-308
MAX_CHILDREN = 5  # a departing root: its greedy heading and the paper's four
_SPAN = np.int64(1) << 31  # grid cells as one int64 key: (cx + span) * 2 span + (cy + span)


@njit(cache=True)
def _split(x):
    t = x * 134217729.0  # Veltkamp's constant, 2 ** 27 + 1
    hi = t - (t - x)
    return hi, x - hi


@njit(cache=True)
def _exact_square(x):
    # Dekker's product: hi + lo == x * x exactly.
    xh, xl = _split(x)
    p = xh * xh
    q = xh * xl + xl * xh
    hi = p + q
    return hi, p - hi + q + xl * xl


@intrinsic
def _bits(typingctx, x):
    # The 64 bits of a double, as an int64 (a bitcast, no memory).
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], context.get_value_type(types.int64))
    return types.int64(types.float64), codegen


@intrinsic
def _from_bits(typingctx, bits):
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], context.get_value_type(types.float64))
    return types.float64(types.int64), codegen


@njit(cache=True)
def cpython_hypot(a, b):
    """``math.hypot(a, b)`` as CPython 3.11+ computes it (``vector_norm`` for two coordinates)."""
    a = abs(a)
    b = abs(b)
    largest = b if b > a else a
    if math.isinf(a) or math.isinf(b):
        return math.inf
    if math.isnan(a) or math.isnan(b):
        return math.nan
    if largest == 0.0:
        return largest
    # frexp's exponent, read from the bits of a normal number (math.frexp is a library call).
    biased = (_bits(largest) >> 52) & 0x7FF
    exponent = biased - 1022 if biased != 0 else math.frexp(largest)[1]
    if exponent < -1023:  # subnormal: scale up first, as CPython does
        scaled = largest / _DBL_MIN
        return _DBL_MIN * _hypot_normal(a / _DBL_MIN, b / _DBL_MIN, math.frexp(scaled)[1])
    return _hypot_normal(a, b, exponent)


@njit(cache=True)
def _hypot_normal(a, b, exponent):
    # 2 ** -exponent, exactly; built from its bits when it is a normal number.
    if -1023 <= exponent <= 1022:
        scale = _from_bits((1023 - exponent) << 52)
    else:
        scale = math.ldexp(1.0, -exponent)
    # CPython's loop over the two coordinates, unrolled.
    hi, lo = _exact_square(a * scale)
    csum = 1.0 + hi
    frac2 = 0.0 + ((1.0 - csum) + hi)
    frac1 = 0.0 + lo
    hi, lo = _exact_square(b * scale)
    total = csum + hi
    frac2 += (csum - total) + hi
    csum = total
    frac1 += lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    hi, lo = _exact_square(h)
    hi, lo = -hi, -lo
    total = csum + hi
    frac2 += (csum - total) + hi
    csum = total
    frac1 += lo
    x = csum - 1.0 + (frac1 + frac2)
    h += x / (2.0 * h)
    return h / scale


@njit(cache=True)
def ieee_remainder(x, y):
    """``math.remainder(x, y)`` for finite ``x`` and ``y > 0`` (exact, as CPython computes it)."""
    absx = abs(x)
    absy = abs(y)
    m = np.fmod(absx, absy)
    c = absy - m
    if m < c:
        r = m
    elif m > c:
        r = -c
    else:
        r = m - 2.0 * np.fmod(0.5 * (absx - m), absy)
    return math.copysign(1.0, x) * r


@njit(cache=True)
def _farther(dx, dy, r):
    """Certainly ``hypot(dx, dy) >= r``, from the squares alone (1 m of slack for rounding: exact
    for bounds under about 1e15 m, far beyond any map here)."""
    reach = r + 1.0
    return dx * dx + dy * dy > reach * reach


@njit(cache=True)
def _closer(dx, dy, r):
    """``math.hypot(dx, dy) < r`` (the C library's hypot, as numpy's), deciding from the squares
    alone when they are more than 1 m of rounding away from ``r``. The fixed 1 m of slack covers
    the squares' rounding for bounds under about 1e15 m (a reach is a few km)."""
    d2 = dx * dx + dy * dy
    far = r + 1.0
    if d2 >= far * far:
        return False
    near = r - 1.0
    if near > 0.0 and d2 < near * near:
        return True
    return math.hypot(dx, dy) < r


@njit(cache=True)
def greedy_turn(x, y, h, tx, ty, dt, omega_max, radius, half_turn, trap, wdx, wdy, step_m):
    """:meth:`atnp_sumo.control.mcts._Kernel.greedy`: the greedy turn rate with orbit escape
    (and the crab angle into a wind drifting ``wdx, wdy`` per step)."""
    aim = math.atan2(ty - y, tx - x)
    if wdx != 0.0 or wdy != 0.0:
        across = -wdx * math.sin(aim) + wdy * math.cos(aim)
        ratio = -across / step_m
        ratio = ratio if ratio > -1.0 else -1.0
        ratio = ratio if ratio < 1.0 else 1.0
        aim = aim + math.asin(ratio)
    error = ieee_remainder(aim - h, _TWO_PI)
    omega = error / dt
    if -omega_max > omega:
        omega = -omega_max
    if omega_max < omega:
        omega = omega_max
    side = 1.0 if error >= 0.0 else -1.0
    if trap > 0.0 and math.isfinite(radius):
        # The turning circle's centre is `radius` from the agent, so a target farther than
        # radius + trap cannot be trapped: skip the trigonometry (1 m covers rounding).
        if _farther(tx - x, ty - y, radius + trap):
            return omega
        centre = h + side * (_HALF_PI + half_turn)
        cx = x + radius * math.cos(centre)
        cy = y + radius * math.sin(centre)
        if cpython_hypot(tx - cx, ty - cy) < trap:
            return 0.0
    return omega


@njit(cache=True)
def _airborne_in_cells(x0, level, airborne1, cell):
    # The participants airborne after the first step, in cell order (cell_index's), with their
    # positions and levels copied out beside them: the neighbour loops read contiguous arrays.
    keep = np.flatnonzero(airborne1)
    _, _, order, sorted_key = cell_index(x0[0][keep], x0[1][keep], cell)
    member = keep[order]
    return member, x0[0][member], x0[1][member], level[member], sorted_key


@njit(cache=True)
def _near(li, xi, yi, level_i, ccx, ccy, member, sx, sy, slevel, sorted_key, reach, out,
          store):
    # The neighbours of participant li (see neighbourhoods), unsorted (in cell order), into
    # out, which must hold every candidate of the 3 x 3 cells; their count. ``store=False``
    # only counts. The 3 x 3 cells are three runs of the sorted order (column_members).
    # _closer's decisions without its branches: the squares decide all but the pairs within
    # 1 m of reach, which take the exact hypot (rare, so that branch is predicted), and every
    # candidate is written where the next neighbour goes before it is decided.
    far2 = (reach + 1.0) * (reach + 1.0)
    near = reach - 1.0
    near2 = near * near if near > 0.0 else -1.0
    m = 0
    for dx in (-1, 0, 1):
        lo, hi = column_members(sorted_key, ccx + dx, ccy)
        for q in range(lo, hi):
            j = member[q]
            level_j = slevel[q]
            ok = (j != li) & ((level_j == level_i) | (level_j < 0) | (level_i < 0))
            ex = sx[q] - xi
            ey = sy[q] - yi
            d2 = ex * ex + ey * ey
            take = ok & (d2 < near2)
            if ok & (d2 < far2) & (d2 >= near2):
                take = math.hypot(ex, ey) < reach
            if store:
                out[m] = j
            m += take
    return m


@njit(cache=True)
def _sort_runs(a, tmp, bounds):
    """Sort ``a`` (distinct integers) in place, ``a`` being a few ascending runs back to back (a
    neighbourhood: each cell's members come in index order): the runs are merged pairwise, a
    pass at a time, which for nine runs is a few passes over the row instead of a quicksort
    (numba's sort took most of the neighbourhoods' time). ``tmp`` and ``bounds`` are scratch
    at least ``a.size`` and ``a.size + 1`` long."""
    m = a.size
    if m < 2:
        return
    runs = 0
    bounds[0] = 0
    for q in range(1, m):
        if a[q] < a[q - 1]:
            runs += 1
            bounds[runs] = q
    runs += 1
    bounds[runs] = m
    src, dst = a, tmp[:m]
    in_a = True  # whether src is a
    while runs > 1:
        merged = 0
        for r in range(0, runs, 2):
            lo = bounds[r]
            if r + 1 == runs:  # an odd run out: copied as it is
                dst[lo:m] = src[lo:m]
                bounds[merged] = lo
                merged += 1
                continue
            mid, hi = bounds[r + 1], bounds[r + 2]
            i, j, k = lo, mid, lo
            while i < mid and j < hi:
                if src[i] < src[j]:
                    dst[k] = src[i]
                    i += 1
                else:
                    dst[k] = src[j]
                    j += 1
                k += 1
            while i < mid:
                dst[k] = src[i]
                i += 1
                k += 1
            while j < hi:
                dst[k] = src[j]
                j += 1
                k += 1
            bounds[merged] = lo
            merged += 1
        bounds[merged] = m
        runs = merged
        src, dst = dst, src
        in_a = not in_a
    if not in_a:
        a[:] = src


@njit(cache=True)
def _column_total(sorted_key, ccx, ccy):
    # How many agents the 3 x 3 cells around (ccx, ccy) hold: a bound on a neighbourhood.
    total = 0
    for dx in (-1, 0, 1):
        lo, hi = column_members(sorted_key, ccx + dx, ccy)
        total += hi - lo
    return total


@njit(cache=True)
def _searched_cells(x0, searched, cell):
    # The searched participants' cells, by cell_index's own expression.
    cx = np.floor(x0[0][searched] / cell).astype(np.int64)
    cy = np.floor(x0[1][searched] / cell).astype(np.int64)
    return cx, cy


@njit(cache=True)
def neighbourhoods(x0, level, airborne1, searched, reach, ascending=True):
    """For each searched participant, the others on a compatible level, airborne after the first
    step and closer than ``reach`` now (``numpy.hypot``), ascending; as compressed rows
    ``(start, index)``. A uniform grid of cells a little wider than ``reach`` finds them.
    ``ascending=False`` leaves each row in cell order (the same members): the planner's
    searches only count the neighbours within LOS or NMAC, so they need no order."""
    cell = reach * 1.001 + 1.0
    member, sx, sy, slevel, sorted_key = _airborne_in_cells(x0, level, airborne1, cell)
    ccx, ccy = _searched_cells(x0, searched, cell)
    start = np.zeros(searched.size + 1, np.int64)
    found = np.empty(max(16, 4 * searched.size), np.int64)
    scratch = np.empty(max(1, member.size), np.int64)
    tmp = np.empty(scratch.size, np.int64)
    bounds = np.empty(scratch.size + 1, np.int64)
    for s in range(searched.size):
        li = searched[s]
        m = _near(li, x0[0, li], x0[1, li], level[li], ccx[s], ccy[s], member, sx, sy, slevel,
                  sorted_key, reach, scratch, True)
        if ascending:
            _sort_runs(scratch[:m], tmp, bounds)
        if start[s] + m > found.size:
            grown = np.empty(max(2 * found.size, start[s] + m), np.int64)
            grown[:start[s]] = found[:start[s]]
            found = grown
        found[start[s]:start[s] + m] = scratch[:m]
        start[s + 1] = start[s] + m
    return start, found[:start[-1]]


@njit(cache=True, parallel=True)
def neighbourhoods_parallel(x0, level, airborne1, searched, reach, ascending=True):
    """:func:`neighbourhoods` over numba's threads, the same rows: a serial pass sizes a slot
    for each searched participant, as long as its 3 x 3 cells' population (a bound); the
    threads write each row in its slot (and sort it, if ``ascending``); the rows are then
    packed together."""
    cell = reach * 1.001 + 1.0
    member, sx, sy, slevel, sorted_key = _airborne_in_cells(x0, level, airborne1, cell)
    ccx, ccy = _searched_cells(x0, searched, cell)
    slot = np.zeros(searched.size + 1, np.int64)
    for s in range(searched.size):
        slot[s + 1] = slot[s] + _column_total(sorted_key, ccx[s], ccy[s])
    rows = np.empty(slot[-1], np.int64)
    counts = np.zeros(searched.size, np.int64)
    for s in prange(searched.size):
        li = searched[s]
        row = rows[slot[s]:slot[s + 1]]
        m = _near(li, x0[0, li], x0[1, li], level[li], ccx[s], ccy[s], member, sx, sy, slevel,
                  sorted_key, reach, row, True)
        if ascending:
            _sort_runs(row[:m], np.empty(m, np.int64), np.empty(m + 1, np.int64))
        counts[s] = m
    start = np.zeros(searched.size + 1, np.int64)
    for s in range(searched.size):
        start[s + 1] = start[s] + counts[s]
    found = np.empty(start[-1], np.int64)
    for s in range(searched.size):
        found[start[s]:start[s + 1]] = rows[slot[s]:slot[s] + counts[s]]
    return start, found


@njit(cache=True)
def _fly(x, y, h, omega, k, seen_from_end, tx, ty, dt, step_m, inverse, continuous, los2,
         nmac2, r_los, r_nmac, near, m, wdx, wdy):
    # Step k (0-based) of the searched agent: the new state and the step's reward. ``near``:
    # the m neighbours' samples of step k in near[:, k, :m], planes x, y at its start and end
    # and whether each was airborne at the start (1.0). One array, not five: numba counts an
    # array argument's references at every call, and this is called per node and rollout step.
    sx, sy = x, y
    h = h + omega * dt
    x = x + step_m * math.cos(h) + wdx
    y = y + step_m * math.sin(h) + wdy
    d = cpython_hypot(tx - x, ty - y)
    r = step_m / (1.0 if d < 1.0 else d) if inverse else -d / step_m
    if m > 0:
        # Only whether the closest neighbour is within NMAC or LOS matters, so the loops count
        # the neighbours within each instead of taking the minimum: the same verdicts (a NaN
        # distance is never within either, as it never was the minimum), and loops without a
        # data-dependent branch, which the compiler vectorises.
        within_nmac = 0
        within_los = 0
        if not continuous or seen_from_end:
            for q in range(m):
                ex = near[2, k, q] - x
                ey = near[3, k, q] - y
                g = ex * ex + ey * ey
                within_nmac += g < nmac2
                within_los += g < los2
        else:
            ux, uy = x - sx, y - sy
            for q in range(m):
                # a neighbour taking off (not across): seen at the step's end only
                ex = near[2, k, q] - x
                ey = near[3, k, q] - y
                end = ex * ex + ey * ey
                rx, ry = near[0, k, q] - sx, near[1, k, q] - sy
                vx, vy = (near[2, k, q] - near[0, k, q]) - ux, (near[3, k, q] - near[1, k, q]) - uy
                a = vx * vx + vy * vy
                moving = not a <= 0.0  # as the branch was: a NaN a clamps like a moving one
                # Python's min(1.0, max(0.0, v)): the first of equal values wins.
                s = -(rx * vx + ry * vy) / (a if moving else 1.0)
                s = s if s > 0.0 else 0.0
                s = s if s < 1.0 else 1.0
                s = s if moving else 1.0
                gx, gy = rx + s * vx, ry + s * vy
                g = gx * gx + gy * gy if near[4, k, q] != 0.0 else end
                within_nmac += g < nmac2
                within_los += g < los2
        if within_nmac:
            r += r_nmac
        elif within_los:
            r += r_los
    return x, y, h, r


@njit(cache=True)
def _search_and_refly(s, rx, ry, airborne, heading0, departing, tx, ty, searched, current,
                      root_actions, root_wrapped, root_count, near_start, near_index,
                      iterations, depth, dt, step_m, omega_max, d_land, radius, half_turn,
                      trap, los_m, slack, los2, nmac2, r_los, r_nmac, r_land, gamma, inverse,
                      continuous, c_sqrt_log, inv_sqrt, wind_dx, wind_dy, reach_step, work):
    # One UCT search for searched agent s; if its choice differs from current[s], it becomes
    # the agent's action and its row of the rollout is re-flown. Reads only the rows of s's
    # neighbourhood, writes only row s and current[s]. ``work`` is _workspace's arrays, every
    # entry written before it is read.
    li = searched[s]
    steps = rx.shape[0] - 1
    (near, ocount, nx, ny, nh, nr, nk, nleaf, nkind, nkids, nnkids, nN, nW, nQ, nB, path,
     turns) = work
    x0, y0, h0 = rx[0, li], ry[0, li], heading0[li]
    gx, gy = tx[li], ty[li]
    wdx, wdy = wind_dx[li], wind_dy[li]
    is_departing = departing[li]
    # The neighbourhood's samples 1..depth that could be within LOS of the agent.
    for k in range(1, depth + 1):
        reach = los_m + k * reach_step + slack
        m = 0
        for q in range(near_start[s], near_start[s + 1]):
            j = near_index[q]
            if not airborne[k, j]:
                continue
            qx, qy = rx[k, j] - x0, ry[k, j] - y0
            if continuous:
                # min(dq, dp) < reach + reach_step, dq and dp the hypots to samples k and k - 1
                # (a NaN dq, never the minimum's, rules the neighbour out; a NaN dp leaves it to
                # dq: the hypot's own NaN rule, inf beating NaN, kept exactly).
                wide = reach + reach_step
                if not (_closer(qx, qy, wide)
                        or (_closer(rx[k - 1, j] - x0, ry[k - 1, j] - y0, wide)
                            and not math.isnan(math.hypot(qx, qy)))):
                    continue
            elif not _closer(qx, qy, reach):
                continue
            near[0, k - 1, m] = rx[k - 1, j]
            near[1, k - 1, m] = ry[k - 1, j]
            near[2, k - 1, m] = rx[k, j]
            near[3, k - 1, m] = ry[k, j]
            near[4, k - 1, m] = 1.0 if airborne[k - 1, j] else 0.0
            m += 1
        ocount[k - 1] = m
    n_root = root_count[s]
    # Node 0 is the root (the agent now); a node is the state after the action that led
    # to it, and nr is that step's reward.
    nx[0], ny[0], nh[0], nr[0], nk[0] = x0, y0, h0, 0.0, 0
    nleaf[0], nkind[0], nnkids[0] = False, 0, 0
    nN[0], nW[0], nQ[0], nB[0] = 0, 0.0, 0.0, 0.0
    used = 1
    for _it in range(iterations):
        node = 0
        plen = 1
        path[0] = 0
        tail = 0.0
        while not nleaf[node]:
            kind = nkind[node]
            n_acts = n_root if kind == 0 else (3 if kind == 1 else 4)
            if nnkids[node] < n_acts:
                a = nnkids[node]
                k = nk[node] + 1
                if kind == 2 and a == _LAND:
                    x, y, h, r, leaf = nx[node], ny[node], nh[node], r_land, True
                else:
                    if kind == 0:
                        action = root_actions[s, a]
                    elif kind == 1:
                        action = turns[a]
                    else:
                        action = turns[a - 1]
                    if node == 0 and is_departing:
                        x, y, h, r = _fly(x0, y0, action, 0.0, 0, True, gx, gy, dt,
                                          step_m, inverse, continuous, los2, nmac2,
                                          r_los, r_nmac, near, ocount[0], wdx, wdy)
                    else:
                        x, y, h, r = _fly(nx[node], ny[node], nh[node], action, k - 1,
                                          False, gx, gy, dt, step_m, inverse,
                                          continuous, los2, nmac2, r_los, r_nmac, near,
                                          ocount[k - 1], wdx, wdy)
                    leaf = k >= depth
                child = used
                used += 1
                nx[child], ny[child], nh[child], nr[child], nk[child] = x, y, h, r, k
                nleaf[child] = leaf
                nnkids[child] = 0
                nN[child], nW[child], nQ[child], nB[child] = 0, 0.0, 0.0, 0.0
                if not leaf:
                    near_target = (not _farther(gx - x, gy - y, d_land)
                                   and cpython_hypot(gx - x, gy - y) < d_land)
                    nkind[child] = 2 if near_target else 1
                    # The greedy rollout from the new node down to the horizon.
                    value, weight = 0.0, 1.0
                    kk = k
                    landed = False
                    while kk < depth:
                        if (not _farther(gx - x, gy - y, d_land)
                                and cpython_hypot(gx - x, gy - y) < d_land):
                            tail = value + weight * r_land
                            landed = True
                            break
                        omega = greedy_turn(x, y, h, gx, gy, dt, omega_max, radius,
                                            half_turn, trap, wdx, wdy, step_m)
                        x, y, h, rr = _fly(x, y, h, omega, kk, False, gx, gy, dt,
                                           step_m, inverse, continuous, los2, nmac2,
                                           r_los, r_nmac, near, ocount[kk], wdx, wdy)
                        value += weight * rr
                        weight *= gamma
                        kk += 1
                    if not landed:
                        tail = value
                nkids[node, nnkids[node]] = child
                nnkids[node] += 1
                path[plen] = child
                plen += 1
                break
            # UCB1: Q + c sqrt(ln N / n); the first maximum wins ties.
            bonus = c_sqrt_log[nN[node]]
            best = nkids[node, 0]
            best_ucb = nQ[best] + bonus * nB[best]
            for c in range(1, nnkids[node]):
                kid = nkids[node, c]
                u = nQ[kid] + bonus * nB[kid]
                if u > best_ucb:
                    best, best_ucb = kid, u
            node = best
            path[plen] = node
            plen += 1
        # Back up: the return from each node on the path includes its own step's reward.
        value = tail
        for p in range(plen - 1, -1, -1):
            node = path[p]
            if node:
                value = nr[node] + gamma * value
            n = nN[node] + 1
            nN[node] = n
            nW[node] += value
            nQ[node] = nW[node] / n
            nB[node] = inv_sqrt[n]
    best_a = 0
    best_q = nQ[nkids[0, 0]]
    for c in range(1, nnkids[0]):
        q = nQ[nkids[0, c]]
        if q > best_q:
            best_a, best_q = c, q
    choice = root_actions[s, best_a]
    if choice == current[s]:
        return  # the rollout already flies this action
    current[s] = choice
    # Re-fly the agent greedily from its new first step, as later searches see it.
    px, py = x0, y0
    if is_departing:
        h = root_wrapped[s, best_a]
        omega = 0.0
    else:
        h = h0
        omega = choice
    live = True
    for k in range(steps):
        if k > 0:
            if not _farther(gx - px, gy - py, d_land) and cpython_hypot(gx - px,
                                                                     gy - py) < d_land:
                live = False
            omega = greedy_turn(px, py, h, gx, gy, dt, omega_max, radius, half_turn,
                                trap, wdx, wdy, step_m)
        h += omega * dt
        px += step_m * math.cos(h) + wdx
        py += step_m * math.sin(h) + wdy
        rx[k + 1, li], ry[k + 1, li], airborne[k + 1, li] = px, py, live


@njit(cache=True)
def plan_searches(rx, ry, airborne, heading0, departing, tx, ty, searched, current,
                  root_actions, root_wrapped, root_count, near_start, near_index,
                  passes, iterations, depth, dt, step_m, omega_max, d_land, radius, half_turn,
                  trap, los_m, slack, los2, nmac2, r_los, r_nmac, r_land, gamma, inverse,
                  continuous, c_sqrt_log, inv_sqrt, wind_dx, wind_dy, reach_step):
    """Alternating maximisation over ``searched`` (participant indices, ascending): one UCT
    search each, in order, ``passes`` times, re-flying an agent whose action changes.
    ``current`` (the joint action of each searched agent: a turn rate, or a takeoff heading for
    a departing one) is updated in place, as are the rollout's ``rx, ry, airborne``. Returns the
    number of searches run.

    (Searches whose neighbourhoods do not meet could run in parallel, in waves. Measured on
    two cores at 1,000 agents, the chains of neighbours in the formations over vertiports are
    long, 128 waves for 546 searches, and the threads' start-up per wave cost about what they
    saved; on a shared machine, or beside a second sweep worker, threads also compete for the
    cores. So everything here runs on one thread, as in the reference.)"""
    width = 1
    for s in range(searched.size):
        width = max(width, near_start[s + 1] - near_start[s])
    work = _workspace(depth, width, iterations + 1, omega_max)
    for _ in range(passes):
        for s in range(searched.size):
            _search_and_refly(s, rx, ry, airborne, heading0, departing, tx, ty, searched,
                              current, root_actions, root_wrapped, root_count, near_start,
                              near_index, iterations, depth, dt, step_m, omega_max, d_land,
                              radius, half_turn, trap, los_m, slack, los2, nmac2, r_los,
                              r_nmac, r_land, gamma, inverse, continuous, c_sqrt_log, inv_sqrt,
                              wind_dx, wind_dy, reach_step, work)
    return passes * searched.size


@njit(cache=True)
def _workspace(depth, width, nodes, omega_max):
    # One search's arrays, allocated once per plan (not per search): the neighbourhood's
    # samples (5 planes x depth x widest neighbourhood, as _fly reads them) and their count
    # per step, the tree (a node per iteration and the root), the path and the turn rates.
    return (np.empty((5, depth, width)), np.zeros(depth, np.int64),
            np.empty(nodes), np.empty(nodes), np.empty(nodes), np.empty(nodes),
            np.empty(nodes, np.int64), np.empty(nodes, np.bool_),
            np.empty(nodes, np.int64),  # kind: 0 root, 1 flying, 2 within d_land (land offered)
            np.empty((nodes, MAX_CHILDREN), np.int64), np.empty(nodes, np.int64),
            np.empty(nodes, np.int64), np.empty(nodes), np.empty(nodes), np.empty(nodes),
            np.empty(depth + 2, np.int64), np.array([0.0, -omega_max, omega_max]))


@njit(cache=True)
def cell_index(x, y, cell):
    # Agents sorted by grid cell: (cell x, cell y, the agents in cell order, their sorted keys).
    cx = np.floor(x / cell).astype(np.int64)
    cy = np.floor(y / cell).astype(np.int64)
    key = _cell_key(cx, cy)
    order = np.argsort(key, kind="mergesort")
    return cx, cy, order, key[order]


@njit(cache=True)
def _cell_key(cx, cy):
    # (cx + 2^31) * 2^32 exceeds int64 for cx >= 0: the product wraps (numba's and numpy's
    # int64 do, silently), which leaves the key the 64-bit pattern "cx + 2^31 high, cy + 2^31
    # low", still one-to-one for |cx|, |cy| < 2^31 but not ordered as (cx, cy) (cells with
    # cx >= 0 sort first). What matters: equality, one consistent order, and that the keys of
    # a column of cells are consecutive integers (column_members). The formula is kept as it
    # is, since another would reorder the agents of cell_index and so the results.
    return (cx + _SPAN) * (2 * _SPAN) + (cy + _SPAN)


@njit(cache=True)
def column_members(sorted_key, cx, cy):
    """``(lo, hi)``: the positions in :func:`cell_index`'s order of the agents in the three cells
    ``(cx, cy - 1)``, ``(cx, cy)``, ``(cx, cy + 1)``, in that order. They are one run: the keys of
    a column of cells are consecutive integers (:func:`_cell_key`), so the run is what the three
    cells' runs give one after the other. Only at the int64 wrap of the keys (a centre cell
    ``(-1, 2^31 - 1)`` or ``(0, -2^31)``: positions some 10^12 m from the origin) are they not;
    there the run is clamped to be empty rather than negative (``lo <= hi`` always, which the
    callers' buffers rely on)."""
    lo = np.searchsorted(sorted_key, _cell_key(cx, cy - 1), side="left")
    hi = np.searchsorted(sorted_key, _cell_key(cx, cy + 1), side="right")
    return lo, max(lo, hi)


@njit(cache=True)
def cell_members(sorted_key, cx, cy):
    """``(lo, hi)``: the positions in :func:`cell_index`'s order of the agents in cell
    ``(cx, cy)``."""
    key = _cell_key(cx, cy)
    return (np.searchsorted(sorted_key, key, side="left"),
            np.searchsorted(sorted_key, key, side="right"))


@njit(cache=True, inline="always")
def _meets_at(s, i, j, x, y, airborne, los_m, continuous, certain_clear2):
    # Whether i and j, both airborne at sample s, are strictly within los_m at it, or (with
    # ``continuous`` and both airborne at s - 1) at the closest approach on the segments from
    # s - 1 to s. Symmetric to the bit: swapping i and j negates every difference, exactly, and
    # nothing else.
    if continuous and airborne[s - 1, i] and airborne[s - 1, j]:
        rx = x[s - 1, j] - x[s - 1, i]
        ry = y[s - 1, j] - y[s - 1, i]
        dvx = (x[s, j] - x[s - 1, j]) - (x[s, i] - x[s - 1, i])
        dvy = (y[s, j] - y[s - 1, j]) - (y[s, i] - y[s - 1, i])
        a = dvx * dvx + dvy * dvy
        f = 1.0
        if a > 0.0:
            f = min(max(-(rx * dvx + ry * dvy) / a, 0.0), 1.0)
        gx, gy = rx + f * dvx, ry + f * dvy
        return gx * gx + gy * gy < certain_clear2 and math.hypot(gx, gy) < los_m
    ex = x[s, j] - x[s, i]
    ey = y[s, j] - y[s, i]
    return ex * ex + ey * ey < certain_clear2 and math.hypot(ex, ey) < los_m


@njit(cache=True, inline="always")
def _within_reach(j, xi0, yi0, li, x, y, level, reach2):
    """Whether participant ``j`` shares a level with one at (``xi0``, ``yi0``) on level ``li``
    (a negative level is every level) and is within reach of it now. The reference's pairs are
    those within reach (which carries 1 m of slack for rounding), so the trigger keeps the
    test even where the samples already decide."""
    if not (li == level[j] or li < 0 or level[j] < 0):
        return False
    ex0, ey0 = x[0, j] - xi0, y[0, j] - yi0
    return ex0 * ex0 + ey0 * ey0 <= reach2


@njit(cache=True)
def _sample_grid(s, x, y, airborne, los_m, up, mx, my):
    # The participants airborne at sample s in a grid of their segments' midpoints from s - 1
    # to s, cells wide enough that any pair within los_m at s, at its end or anywhere on the
    # segments, lies in neighbouring cells: two midpoints are within los_m plus the two half
    # segments of each other, and the cell takes the longest segment of this sample (measured,
    # so a jump between samples only widens the cells). Returns (m, members, starts, cell_cx,
    # cell_cy, sorted_key): the m airborne in cell order, where each occupied cell's run
    # starts (one past the last at the end), each cell's coordinates, the members' cell keys.
    n = x.shape[1]
    m = 0
    longest2 = 0.0
    for i in range(n):
        if airborne[s, i]:
            up[m] = i
            dx = x[s, i] - x[s - 1, i]
            dy = y[s, i] - y[s - 1, i]
            longest2 = max(longest2, dx * dx + dy * dy)
            mx[m] = (x[s - 1, i] + x[s, i]) / 2.0
            my[m] = (y[s - 1, i] + y[s, i]) / 2.0
            m += 1
    cell = (los_m + math.sqrt(longest2)) * (1.0 + 1e-9) + 2.0
    cx, cy, order, sorted_key = cell_index(mx[:m], my[:m], cell)
    members = up[:m][order]
    cells = 0
    for r in range(m):
        cells += r == 0 or sorted_key[r] != sorted_key[r - 1]
    starts = np.empty(cells + 1, np.int64)
    cell_cx = np.empty(cells, np.int64)
    cell_cy = np.empty(cells, np.int64)
    c = 0
    for r in range(m):
        if r == 0 or sorted_key[r] != sorted_key[r - 1]:
            starts[c] = r
            cell_cx[c] = cx[order[r]]
            cell_cy[c] = cy[order[r]]
            c += 1
    starts[cells] = m
    return m, members, starts, cell_cx, cell_cy, sorted_key


@njit(cache=True, inline="always")
def _mark_cell(c, s, members, starts, cell_cx, cell_cy, sorted_key, x, y, airborne, level,
               los_m, reach2, continuous, certain_clear2, hit):
    # Marks each participant of occupied cell c, not hit yet, that meets one of its neighbours
    # (within reach now, on a compatible level) at sample s, stopping at the first partner:
    # the pair test is symmetric, so the partner finds this one from its own cell, and the
    # writes stay within cell c's participants (what lets conflicted_parallel share cells
    # between threads). Scanning every participant's neighbours, rather than each pair once,
    # tests the clear pairs twice but stops early where traffic is dense; on one thread,
    # conflicted_parallel's scan was 1.03x (4 % hit) to 1.4x (66 % hit) faster than the
    # pairwise scan it replaced.
    lo0, hi0 = column_members(sorted_key, cell_cx[c] - 1, cell_cy[c])
    lo1, hi1 = column_members(sorted_key, cell_cx[c], cell_cy[c])
    lo2, hi2 = column_members(sorted_key, cell_cx[c] + 1, cell_cy[c])
    for r in range(starts[c], starts[c + 1]):
        i = members[r]
        if hit[i]:
            continue
        xi0, yi0, li = x[0, i], y[0, i], level[i]
        for d in range(3):  # the 3 x 3 cells around this one: three runs of columns
            lo, hi = (lo0, hi0) if d == 0 else ((lo1, hi1) if d == 1 else (lo2, hi2))
            for q in range(lo, hi):
                j = members[q]
                if j == i or not _within_reach(j, xi0, yi0, li, x, y, level, reach2):
                    continue
                if _meets_at(s, i, j, x, y, airborne, los_m, continuous, certain_clear2):
                    hit[i] = True
                    break
            if hit[i]:
                break


@njit(cache=True)
def conflicted(x, y, airborne, level, steps, los_m, reach, continuous, step_m):
    """:meth:`JointRollout.conflicted <atnp_sumo.control.mcts.JointRollout.conflicted>`: which
    participants come strictly within ``los_m`` of another on a compatible level, both airborne,
    at samples 1..``steps`` (or, ``continuous``, on the segments between them), the pair within
    ``reach`` now; the reference's arithmetic for every pair it decides.

    Sample by sample: a grid of the airborne's segments per sample (:func:`_sample_grid`, cells
    of LOS plus one step) finds the pairs that can be within LOS at that sample, instead of
    every pair within reach of each other now (a reach of 12 steps, 11.7 km with the paper's
    parameters) tested over all the samples. ``step_m`` is kept for the callers' signature: the
    cells come from the segments themselves."""
    n = x.shape[1]
    hit = np.zeros(n, np.bool_)
    reach2 = reach * reach
    certain_clear2 = (los_m + 1.0) * (los_m + 1.0)
    up = np.empty(n, np.int64)
    mx = np.empty(n)
    my = np.empty(n)
    for s in range(1, steps + 1):
        m, members, starts, cell_cx, cell_cy, sorted_key = _sample_grid(s, x, y, airborne,
                                                                         los_m, up, mx, my)
        for c in range(starts.size - 1):
            _mark_cell(c, s, members, starts, cell_cx, cell_cy, sorted_key, x, y, airborne,
                       level, los_m, reach2, continuous, certain_clear2, hit)
    return hit


@njit(cache=True, parallel=True)
def conflicted_parallel(x, y, airborne, level, steps, los_m, reach, continuous, step_m):
    """:func:`conflicted` over numba's threads, the same set: each sample's occupied cells are
    shared between the threads, and a cell's scan writes only its own participants' entries."""
    n = x.shape[1]
    hit = np.zeros(n, np.bool_)
    reach2 = reach * reach
    certain_clear2 = (los_m + 1.0) * (los_m + 1.0)
    up = np.empty(n, np.int64)
    mx = np.empty(n)
    my = np.empty(n)
    for s in range(1, steps + 1):
        m, members, starts, cell_cx, cell_cy, sorted_key = _sample_grid(s, x, y, airborne,
                                                                         los_m, up, mx, my)
        for c in prange(starts.size - 1):
            _mark_cell(c, s, members, starts, cell_cx, cell_cy, sorted_key, x, y, airborne,
                       level, los_m, reach2, continuous, certain_clear2, hit)
    return hit


@njit(cache=True)
def joint_fly(x0, y0, heading0, omega0, tx, ty, has_target, steps, speed, dt, omega_max, d_land,
              radius, trap, turn, wx, wy, windy):
    """The samples of :class:`JointRollout <atnp_sumo.control.mcts.JointRollout>`, ``(x, y,
    airborne)`` of shape ``(steps + 1, n)``: the numpy flight of its ``_fly_numpy``, agent by
    agent, with the same operations in the same order (greedy turn rate, crab angle, orbit
    test, unicycle step, drift) and so the same bits where numpy's trigonometry is the C
    library's (see :mod:`atnp_sumo.air.kinematics_kernel`). ``radius`` is the turning circle's,
    ``trap`` ``radius - d_land``, ``turn`` ``omega_max * dt``; ``wx, wy`` one wind per agent,
    used only when ``windy`` (but read always: pass zeros without wind).

    The orbit test's error is numpy's ``angle(exp(1j * v))``: the complex exponential of a
    pure imaginary number is ``(cos v, sin v)`` (the C library's ``cexp``; ``(1, v)`` below
    the smallest normal), and its angle ``atan2`` of the two; only its sign is used."""
    n = x0.size
    xs = np.empty((steps + 1, n))
    ys = np.empty((steps + 1, n))
    up = np.empty((steps + 1, n), np.bool_)
    centre_turn = _HALF_PI + turn / 2.0
    for a in range(n):
        x = x0[a]
        y = y0[a]
        h = heading0[a]
        gx = tx[a]
        gy = ty[a]
        target = has_target[a]
        live = True
        xs[0, a] = x
        ys[0, a] = y
        for k in range(steps):
            if k == 0:
                omega = omega0[a]
            else:
                if target and math.hypot(gx - x, gy - y) < d_land:
                    live = False
                omega = 0.0
                if target:
                    bearing = wrap(math.atan2(gy - y, gx - x))
                    aim = bearing
                    if windy:
                        aim = crab(aim, wx[a], wy[a], speed)
                    omega = _clip(wrap(aim - h) / dt, omega_max)
                    v = bearing - h
                    if abs(v) > _DBL_MIN:
                        error = math.atan2(math.sin(v), math.cos(v))
                    else:
                        error = math.atan2(v, 1.0)
                    side = 1.0 if error >= 0.0 else -1.0
                    centre = h + side * centre_turn
                    cx = x + radius * math.cos(centre)
                    cy = y + radius * math.sin(centre)
                    if math.hypot(gx - cx, gy - cy) < trap:
                        omega = 0.0
            x, y, h = unicycle_step(x, y, h, omega, speed, dt, omega_max, wx[a], wy[a], windy)
            xs[k + 1, a] = x
            ys[k + 1, a] = y
            up[k + 1, a] = live
    return xs, ys, up


_warm = False


def warm_up() -> None:
    """Load (or compile) every function of this module for the argument types the planner
    passes, on a tiny problem, so that a run's first step does not pay for it. Once per
    process; the planner calls it when it is made."""
    global _warm
    if _warm:
        return
    steps, n = 2, 2
    x = np.zeros((steps + 1, n))
    up = np.ones((steps + 1, n), np.bool_)
    one = np.ones(n)
    flags = np.zeros(n, np.bool_)
    searched = np.zeros(1, np.int64)
    level = np.zeros(n, np.int64)
    start, index = neighbourhoods(np.zeros((2, n)), level, np.ones(n, np.bool_), searched, 1.0,
                                  False)  # as the planner asks (unordered rows)
    neighbourhoods(np.zeros((2, n)), level, np.ones(n, np.bool_), searched, 1.0)
    conflicted(x, x.copy(), up, level, 1, 1.0, 1.0, False, 1.0)
    root = np.zeros((1, MAX_CHILDREN))
    plan_searches(x, x.copy(), up, one, flags, one, one, searched, np.zeros(1), root,
                  root.copy(), np.ones(1, np.int64), start, index, 1, 1, 1, 1.0, 1.0, 1.0,
                  1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, False, False,
                  np.ones(3), np.ones(3), np.zeros(n), np.zeros(n), 1.0)
    _warm = True
