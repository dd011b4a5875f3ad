"""The env's per-step work over the fleet, compiled with numba (the numpy forms in
:mod:`atnp_sumo.env.observe` are the references, ``tests/env/test_env_kernels.py``):

* :func:`observe_fleet`: every block of the observation and the trajectory action masks, in one
  pass (:func:`~atnp_sumo.env.observe.observe_reference`, :func:`~atnp_sumo.env.observe.
  action_masks`);
* :func:`encode_codes`: a controller's joint action as action codes
  (:func:`~atnp_sumo.env.observe.encode_actions_reference`);
* :func:`resolve_choice` and :func:`apply_choice`: the joint action from one code per agent
  (:func:`~atnp_sumo.env.observe.joint_action_reference`).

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
_PLAN, _GREEDY, _STRAIGHT, _RIGHT, _LEFT, _LAND, _TAKEOFF0 = 0, 1, 2, 3, 4, 5, 6
_SCREEN = 1.0 + 1e-9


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

        found = 0
        if with_neighbours and k > 0:
            for b in range(n):  # ascending: an equal distance stays behind the lower index
                if b == a or grounded_at[b] >= 0 or (flying and level[b] != level[a]):
                    continue
                dx = x[b] - x[a]
                dy = y[b] - y[a]
                # the squared distance screens out who is clearly farther than the K-th (the
                # margin covers its rounding); the order itself is hypot's, as the reference's
                if found == k and dx * dx + dy * dy > best_d[k - 1] * best_d[k - 1] * _SCREEN:
                    continue
                d = math.hypot(dx, dy)
                if found == k and d >= best_d[k - 1]:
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
        if with_neighbours:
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
        _mask_row(mask, a, flying, departing, near_target)


@njit(cache=True, inline="always")
def _mask_row(mask, a, flying, departing, near_target):
    """Agent ``a``'s row of the trajectory action mask: the plan always; greedy when active;
    the turns when airborne, landing when also within the landing radius of its target; the
    take-off headings when departing."""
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


@njit(cache=True)
def encode_codes(grounded_at, target, x, y, vertiport_x, vertiport_y, landing_radius_m,
                 omega_max, omega, land, takeoff, takeoff_heading, greedy_omega, greedy_land,
                 greedy_heading, headings, codes):
    """:func:`atnp_sumo.env.observe.encode_actions` per agent: the rules in the reference's
    order (a later rule overrides an earlier one), into ``codes`` (n,)."""
    for a in range(grounded_at.size):
        code = _PLAN
        if grounded_at[a] < 0:
            if land[a] and target[a] >= 0:
                dist = math.hypot(vertiport_x[target[a]] - x[a], vertiport_y[target[a]] - y[a])
                if dist < landing_radius_m:
                    code = _LAND
            else:
                if omega[a] == omega_max:
                    code = _LEFT
                if omega[a] == -omega_max:
                    code = _RIGHT
                if omega[a] == 0.0:
                    code = _STRAIGHT
                if omega[a] == greedy_omega[a] and not greedy_land[a]:
                    code = _GREEDY
        elif target[a] >= 0 and target[a] != grounded_at[a]:  # departing
            for i in range(headings.size):
                if takeoff_heading[a] == headings[i]:
                    code = _TAKEOFF0 + i
            if takeoff_heading[a] == greedy_heading[a]:
                code = _GREEDY
            if not takeoff[a]:
                code = _PLAN
        codes[a] = code


@njit(cache=True)
def resolve_choice(choice, mask, grounded_at, target):
    """PLAN where an agent's choice does not apply (its mask is 0), in place; whether the
    scenario's plan is needed (an active agent chose PLAN, or nobody is active)."""
    any_active = False
    plan_needed = False
    for a in range(choice.size):
        if mask[a, choice[a]] != 1:
            choice[a] = _PLAN
        active = grounded_at[a] < 0 or (target[a] >= 0 and target[a] != grounded_at[a])
        if active:
            any_active = True
            if choice[a] == _PLAN:
                plan_needed = True
    return plan_needed or not any_active


@njit(cache=True)
def apply_choice(choice, grounded_at, target, omega_max, headings, greedy_omega, greedy_land,
                 greedy_heading, omega, land, takeoff_heading):
    """:func:`atnp_sumo.env.observe.joint_action`'s overrides of the plan, in place."""
    for a in range(choice.size):
        code = choice[a]
        airborne = grounded_at[a] < 0
        departing = not airborne and target[a] >= 0 and target[a] != grounded_at[a]
        if not (airborne or departing):
            continue
        if code == _GREEDY:
            omega[a] = greedy_omega[a]
            land[a] = greedy_land[a]
            takeoff_heading[a] = greedy_heading[a]
        elif airborne and _STRAIGHT <= code <= _LEFT:
            omega[a] = 0.0 if code == _STRAIGHT else (-omega_max if code == _RIGHT
                                                     else omega_max)
            land[a] = False
        elif airborne and code == _LAND:
            land[a] = True
            omega[a] = 0.0
        elif departing and code >= _TAKEOFF0:
            takeoff_heading[a] = headings[code - _TAKEOFF0]


@njit(cache=True)
def reward_terms(target, x0, y0, x1, y1, vertiport_x, vertiport_y, step_m, delivered_by,
                 los_i, los_j, nmac_i, nmac_j, weights, terms, total):
    """One step's reward terms per agent into ``terms`` (n, 4): deliveries (``delivered_by``:
    the agent of each passenger delivered), LOS and NMAC encounters the agent is in, and its
    progress towards the target it had (``target``, from ``x0, y0`` to ``x1, y1``) in step
    lengths; ``total`` (n,) is their sum weighted by ``weights`` (4,), in the terms' order."""
    n = target.size
    for a in range(n):
        terms[a, 0] = 0.0
        terms[a, 1] = 0.0
        terms[a, 2] = 0.0
        if target[a] >= 0:
            tx, ty = vertiport_x[target[a]], vertiport_y[target[a]]
            before = math.hypot(tx - x0[a], ty - y0[a])
            after = math.hypot(tx - x1[a], ty - y1[a])
            terms[a, 3] = (before - after) / step_m
        else:
            terms[a, 3] = 0.0
    for a in delivered_by:
        terms[a, 0] += 1.0
    for e in range(los_i.size):
        terms[los_i[e], 1] += 1.0
        terms[los_j[e], 1] += 1.0
    for e in range(nmac_i.size):
        terms[nmac_i[e], 2] += 1.0
        terms[nmac_j[e], 2] += 1.0
    for a in range(n):
        total[a] = (weights[0] * terms[a, 0] + weights[1] * terms[a, 1]
                    + weights[2] * terms[a, 2] + weights[3] * terms[a, 3])


@njit(cache=True)
def trajectory_masks(grounded_at, target, x, y, vertiport_x, vertiport_y, landing_radius_m,
                     mask):
    """:func:`observe_fleet`'s action masks alone, into ``mask`` (n, 10)."""
    for a in range(grounded_at.size):
        flying = grounded_at[a] < 0
        has_target = target[a] >= 0
        departing = not flying and has_target and target[a] != grounded_at[a]
        near_target = flying and has_target and math.hypot(
            vertiport_x[target[a]] - x[a], vertiport_y[target[a]] - y[a]) < landing_radius_m
        _mask_row(mask, a, flying, departing, near_target)
