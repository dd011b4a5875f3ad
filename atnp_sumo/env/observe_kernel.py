"""The env's per-step observation and action mask, compiled with numba: one pass over the fleet
fills every block of :func:`atnp_sumo.env.observe.observe` and :func:`~atnp_sumo.env.observe.
action_masks` (the numpy forms stay as the reference, ``tests/env/test_env_speed.py``).

The arithmetic is the reference's, in float64, then stored as float32; distances are the C
library's ``hypot`` (as numpy's), so the neighbour order and its ties (to the lower agent index)
are the reference's. Compiled functions are cached on disk beside this file (``cache=True``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

SCALE_M = 10_000.0  # the same units as atnp_sumo.env.observe (which imports them from here)
QUEUE_SCALE = 10.0
# the trajectory action codes' columns in the mask (atnp_sumo.env.observe's PLAN, ...)
_PLAN, _GREEDY, _STRAIGHT, _LEFT, _LAND, _TAKEOFF0 = 0, 1, 2, 4, 5, 6


@njit(cache=True)
def observe_fleet(x, y, heading, level, grounded_at, target, passenger, assigned, pickup_s,
                  vertiport_x, vertiport_y, waiting_at, t, time_fraction, level_scale,
                  landing_radius_m, with_neighbours, own, tgt, pax, near, ports, mask):
    """Fill the blocks ``own (n, 5)``, ``tgt (n, 5)``, ``pax (n, 3)``, ``near (n, K, 6)``,
    ``ports (n, m, 5)`` and the trajectory ``mask (n, 10)`` (int8) of every agent.

    ``waiting_at`` (m,) counts the passengers waiting at each vertiport; ``time_fraction`` is
    the simulated time over the episode's cap; ``level_scale`` max(levels - 1, 1). With
    ``with_neighbours`` False, ``near`` is left as it is (a large fleet's come from trees)."""
    n = x.size
    m = vertiport_x.size
    k = near.shape[1]
    heading_to = np.zeros(m, np.float64)
    for a in range(n):
        if target[a] >= 0:
            heading_to[target[a]] += 1.0
    cos_h = np.empty(n)
    sin_h = np.empty(n)
    for a in range(n):
        cos_h[a] = math.cos(heading[a])
        sin_h[a] = math.sin(heading[a])
    best_d = np.empty(max(k, 1))
    best_b = np.empty(max(k, 1), np.int64)
    for a in range(n):
        c, s = cos_h[a], sin_h[a]
        flying = grounded_at[a] < 0
        own[a, 0] = 1.0 if flying else 0.0
        own[a, 1] = level[a] / level_scale
        own[a, 2] = c
        own[a, 3] = s
        own[a, 4] = time_fraction

        has_target = target[a] >= 0
        near_target = False
        if has_target:
            dx = vertiport_x[target[a]] - x[a]
            dy = vertiport_y[target[a]] - y[a]
            dist = math.hypot(dx, dy)
            near_target = dist < landing_radius_m
            tgt[a, 0] = 1.0
            tgt[a, 1] = (c * dx + s * dy) / SCALE_M
            tgt[a, 2] = (-s * dx + c * dy) / SCALE_M
            tgt[a, 3] = dist / SCALE_M
            tgt[a, 4] = 1.0 if near_target else 0.0
        else:
            for col in range(5):
                tgt[a, col] = 0.0
            # (the reference: body(0, 0) is -0.0 for some headings; 0 and -0 compare equal)

        riding = passenger[a] >= 0
        pax[a, 0] = 1.0 if riding else 0.0
        pax[a, 1] = 1.0 if assigned[a] >= 0 else 0.0
        pax[a, 2] = (t - pickup_s[passenger[a]]) / 3600.0 if riding else 0.0

        if with_neighbours:
            found = 0
            for b in range(n):  # ascending: an equal distance stays behind the lower index
                if b == a or grounded_at[b] >= 0 or (flying and level[b] != level[a]):
                    continue
                d = math.hypot(x[b] - x[a], y[b] - y[a])
                if found == k and (k == 0 or d >= best_d[k - 1]):
                    continue
                slot = found if found < k else k - 1
                while slot > 0 and best_d[slot - 1] > d:
                    best_d[slot] = best_d[slot - 1]
                    best_b[slot] = best_b[slot - 1]
                    slot -= 1
                best_d[slot] = d
                best_b[slot] = b
                if found < k:
                    found += 1
            for slot in range(k):
                if slot >= found:
                    for col in range(6):
                        near[a, slot, col] = 0.0
                    continue
                b = best_b[slot]
                dx = x[b] - x[a]
                dy = y[b] - y[a]
                rel = heading[b] - heading[a]
                near[a, slot, 0] = 1.0
                near[a, slot, 1] = (c * dx + s * dy) / SCALE_M
                near[a, slot, 2] = (-s * dx + c * dy) / SCALE_M
                near[a, slot, 3] = best_d[slot] / SCALE_M
                near[a, slot, 4] = math.cos(rel)
                near[a, slot, 5] = math.sin(rel)

        for j in range(m):
            dx = vertiport_x[j] - x[a]
            dy = vertiport_y[j] - y[a]
            ports[a, j, 0] = (c * dx + s * dy) / SCALE_M
            ports[a, j, 1] = (-s * dx + c * dy) / SCALE_M
            ports[a, j, 2] = math.hypot(dx, dy) / SCALE_M
            ports[a, j, 3] = waiting_at[j] / QUEUE_SCALE
            ports[a, j, 4] = heading_to[j] / QUEUE_SCALE

        departing = not flying and has_target and target[a] != grounded_at[a]
        for col in range(mask.shape[1]):
            mask[a, col] = 0
        mask[a, _PLAN] = 1
        if flying or departing:
            mask[a, _GREEDY] = 1
        if flying:
            for col in range(_STRAIGHT, _LEFT + 1):
                mask[a, col] = 1
            if near_target:
                mask[a, _LAND] = 1
        if departing:
            for col in range(_TAKEOFF0, mask.shape[1]):
                mask[a, col] = 1
