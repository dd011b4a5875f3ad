"""The greedy rollout of :func:`atnp_sumo.air.kinematics.greedy_rollout`, compiled with numba.

Every prediction of the density selection and of the hold rules flies it, hundreds of agents
over 6 to 20 samples each step; in numpy each sample is a dozen array operations on a few
hundred numbers, so the time went to numpy's per-call overhead. This is the same arithmetic,
agent by agent, and gives the same bits where numpy's ``cos``, ``sin``, ``arctan2`` and
``hypot`` are the C library's (numba calls the C library):

* ``np.mod`` is numpy's floored remainder: ``fmod``, then the divisor added where the signs
  differ, and a zero given the divisor's sign (:func:`floored_mod`);
* ``np.maximum(a, b)`` is ``a if a >= b else b`` and ``np.minimum(a, b)`` ``a if a <= b else
  b`` for numbers that are not NaN (the first of equal values wins, so even a zero's sign is
  numpy's);
* the operations keep numpy's order: ``x + speed * cos(theta) * dt`` is ``x + ((speed *
  cos(theta)) * dt)``.

:func:`atnp_sumo.air.kinematics.numpy_greedy_rollout` is the reference; the tests compare the
two bit for bit on random agents, seams of the heading and winds, and skip where this machine's
numpy has its own ``sin`` or ``cos`` (some AVX-512 builds).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_PI = math.pi
_TWO_PI = 2.0 * math.pi


@njit(cache=True)
def floored_mod(a, b):
    """``numpy.mod(a, b)`` for float64: the remainder with the divisor's sign."""
    mod = np.fmod(a, b)
    if mod != 0.0:
        if (b < 0.0) != (mod < 0.0):
            mod += b
    else:
        mod = math.copysign(0.0, b)
    return mod


@njit(cache=True)
def wrap(a):
    """:func:`atnp_sumo.air.kinematics.wrap_angle` of one angle."""
    if a > -_PI and a <= _PI:
        return a
    wrapped = _PI - floored_mod(_PI - a, _TWO_PI)
    if wrapped <= -_PI:
        wrapped = wrapped + _TWO_PI
    return wrapped


# Squares within this relative margin of the bound's are decided by hypot: the square's rounding
# (a few units in the last place) is far inside it.
_MARGIN = 1e-12
_TINY = 1e-290  # below, a square loses precision as a subnormal: hypot decides


@njit(cache=True, inline="always")
def within(u, v, limit):
    """``math.hypot(u, v) < limit``, decided by the square where it is clear: a hypot costs as
    much as the rest of a rollout sample. Overflow, underflow, NaN and a limit not above zero
    go to hypot."""
    square = u * u + v * v
    bound = limit * limit
    if (limit > 0.0 and square < math.inf and _TINY < bound < math.inf
            and abs(square - bound) > bound * _MARGIN):
        return square < bound
    return math.hypot(u, v) < limit


@njit(cache=True)
def _clip(omega, omega_max):
    # np.minimum(np.maximum(omega, -omega_max), omega_max), NaN aside
    low = -omega_max
    omega = omega if omega >= low else low
    return omega if omega <= omega_max else omega_max


@njit(cache=True, inline="always")
def crab(aim, wx, wy, speed):
    """The heading that flies the bearing ``aim`` in the wind ``(wx, wy)``: the aim turned
    into the wind by ``asin`` of the cross-wind over the airspeed, the ratio clipped to [-1,
    1] (numpy's clip, NaN aside)."""
    across = -wx * math.sin(aim) + wy * math.cos(aim)
    ratio = -across / speed
    ratio = ratio if ratio >= -1.0 else -1.0
    ratio = ratio if ratio <= 1.0 else 1.0
    return aim + math.asin(ratio)


@njit(cache=True, inline="always")
def unicycle_step(x, y, h, omega, speed, dt, omega_max, wx, wy, windy):
    """One step of :func:`atnp_sumo.air.kinematics.advance` for one agent, then the wind's
    drift when ``windy``: ``(x, y, heading)``."""
    theta = h + _clip(omega, omega_max) * dt
    nx = x + speed * math.cos(theta) * dt
    ny = y + speed * math.sin(theta) * dt
    if windy:
        nx = nx + wx * dt
        ny = ny + wy * dt
    return nx, ny, wrap(theta)


@njit(cache=True)
def rollout(x0, y0, heading0, tx, ty, steps, speed, dt, omega_max, d_land, wx, wy, windy):
    """``(positions, landed)`` as :func:`~atnp_sumo.air.kinematics.greedy_rollout` returns
    them; ``wx, wy`` one wind per agent, used only when ``windy`` but read always (zeros
    without wind)."""
    n = x0.size
    positions = np.empty((steps, n, 2))
    landed_at = np.empty((steps, n), np.bool_)
    for a in range(n):
        x = x0[a]
        y = y0[a]
        h = heading0[a]
        gx = tx[a]
        gy = ty[a]
        landed = within(gx - x, gy - y, d_land)
        for k in range(steps):
            if not landed:
                aim = wrap(math.atan2(gy - y, gx - x))
                if windy:
                    aim = crab(aim, wx[a], wy[a], speed)
                omega = _clip(wrap(aim - h) / dt, omega_max)
                x, y, h = unicycle_step(x, y, h, omega, speed, dt, omega_max, wx[a], wy[a],
                                        windy)
                landed = within(gx - x, gy - y, d_land)
            positions[k, a, 0] = x
            positions[k, a, 1] = y
            landed_at[k, a] = landed
    return positions, landed_at


_warm = False


def warm_up() -> None:
    """Load (or compile) the rollout for the types the caller passes, once per process."""
    global _warm
    if _warm:
        return
    one = np.zeros(1)
    rollout(one, one, one, one + 1e4, one, 1, 1.0, 1.0, 0.1, 1.0, one, one, False)
    _warm = True
