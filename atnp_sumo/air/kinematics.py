"""The paper's unicycle kinematics for flying agents, the greedy trajectory plan and its rollout.

One step of ``dt`` seconds with turn rate ``omega`` (clipped to ``|omega| <= omega_max``) updates
the heading first and then moves along the NEW heading (the paper's "Problem Statement", Agents)::

    theta' = theta + omega * dt
    x'     = x + v * cos(theta') * dt
    y'     = y + v * sin(theta') * dt

Headings are radians from +x, counter-clockwise, wrapped to (-pi, pi]. Every function is
vectorised over agents; the rollout loops in Python over time steps only.

Wind
----
With a wind ``w = (wx, wy)`` [m/s] (``wind=``, per agent or one for all; :mod:`atnp_sumo.air.wind`)
the heading and ``v`` are relative to the air and the ground position moves by the air velocity
plus the wind::

    x' = x + v * cos(theta') * dt + wx * dt
    y' = y + v * sin(theta') * dt + wy * dt

The greedy plan then steers the GROUND TRACK at the target: it points the heading at the
target's bearing ``b`` plus the crab angle ``c = asin(-w_perp / v)``, ``w_perp`` the wind's
component to the left of the track (``-wx sin b + wy cos b``), so the crosswind is cancelled and
the ground velocity points at the target at ``v cos c + w_along``. The turn-rate limit applies to
the heading, as in calm air. ``wind=None`` (calm) is the paper's model, to the last bit.

Greedy orbits
-------------
The greedy plan (``greedy_turn_rate``) points the heading at the target's CURRENT bearing, turning
at most ``omega_max * dt`` per step; it never plans for its own turning circle. Turning at the
limit, the agent visits the vertices of a regular polygon with side ``L = v * dt`` and exterior
angle ``omega_max * dt`` whose circumradius is :func:`min_turn_radius`,
``R = L / (2 sin(omega_max * dt / 2))`` (the continuous-time radius is ``v / omega_max``).

Measured from a vertex, the polygon's centre lies ``R`` away at ``pi/2 + omega_max*dt/2`` to the
side of the turn. An agent at distance ``d`` from its target with bearing error ``e`` (target
bearing minus heading) turning towards it therefore has the target at distance
``r = sqrt(d^2 + R^2 - 2 d R cos(|e| - pi/2 - omega_max*dt/2))`` from that centre. While
``r < R cos(omega_max*dt/2)`` the bearing error at every vertex exceeds ``omega_max * dt``, the
plan stays saturated, and the agent flies the same polygon for ever, at a distance between
``R - r`` and ``R + r`` from its target. So it never lands when ``R - r >= d_land``: the greedy
plan orbits for ever whenever the target lies within ``R - d_land`` of a turning-circle centre.

With the paper's parameters (v = 90 m/s, dt = 10 s, omega_max = 0.04 rad/s, d_land = 1,700 m),
``R = 2,265 m`` and the trap is a disc of radius 565 m around each turning-circle centre. A target
abeam at 2,000 m (``e`` = 90 degrees, ``r`` = 501 m) is orbited for ever at 1,764..2,766 m; one
abeam at 2,800 m (``r`` = 734 m) is reached on the first turn. (Checked against the rollout on
20,000 random starts: the rule above predicted every orbit and every landing.)

Takeoff points the heading at the target (e = 0), so a fresh flight is never trapped; an agent
whose target changes in flight (re-assignment) or that has been turned away by collision
avoidance can be. ``tests/test_kinematics.py`` demonstrates both sides of the boundary.
"""

from __future__ import annotations

import math

import numpy as np

_TWO_PI = 2.0 * np.pi


def wrap_angle(a):
    """Angles [rad] wrapped to (-pi, pi]; values already in (-pi, pi] are returned unchanged.

    Scalars give a numpy scalar, arrays a new array. NaN stays NaN.
    """
    a = np.asarray(a, dtype=np.float64)
    inside = (a > -np.pi) & (a <= np.pi)
    if inside.all():  # the common case, e.g. a heading that has not crossed the seam
        return a.copy()[()]
    wrapped = np.pi - np.mod(np.pi - a, _TWO_PI)
    # np.mod may round up to exactly 2*pi for tiny negative arguments, giving -pi: map it to +pi.
    wrapped = np.where(wrapped <= -np.pi, wrapped + _TWO_PI, wrapped)
    return np.where(inside, a, wrapped)[()]


def bearing(x, y, tx, ty):
    """Direction [rad, (-pi, pi]] from (x, y) to (tx, ty); 0 where the two points coincide."""
    return wrap_angle(np.arctan2(np.subtract(ty, y), np.subtract(tx, x)))


def distance(x, y, tx, ty):
    """Euclidean distance [m] from (x, y) to (tx, ty), as ``np.hypot`` of the differences."""
    return np.hypot(np.subtract(tx, x), np.subtract(ty, y))


def within_landing_radius(x, y, tx, ty, d_land):
    """True where the agent is strictly closer than ``d_land`` [m] to its target (``<``, not
    ``<=``: exactly at ``d_land`` the agent may not land yet, as in the paper's "less than")."""
    _check_positive(d_land, "d_land")
    return distance(x, y, tx, ty) < d_land


def min_turn_radius(*, speed: float, dt: float, omega_max: float) -> float:
    """Circumradius [m] of the polygon an agent flies while turning at ``omega_max`` each step.

    ``inf`` when ``omega_max`` is 0 (the agent cannot turn). For small ``omega_max * dt`` it tends
    to the continuous ``speed / omega_max``.
    """
    _check_params(speed=speed, dt=dt, omega_max=omega_max)
    half_turn = omega_max * dt / 2.0
    if half_turn == 0.0:
        return math.inf
    if half_turn >= np.pi / 2:
        return speed * dt / 2.0  # turning half a circle or more per step: back and forth
    return speed * dt / (2.0 * math.sin(half_turn))


def advance(x, y, heading, omega, *, speed, dt, omega_max, mask=None, wind=None):
    """One kinematic step; returns new arrays ``(x', y', heading')``.

    ``omega`` [rad/s] (an array like ``x`` or a scalar) is clipped to ``[-omega_max, omega_max]``;
    NaN is rejected. ``speed`` [m/s], ``dt`` [s]. Where ``mask`` is given and False the agent is
    left where it is (e.g. grounded agents). ``wind`` (``(wx, wy)`` [m/s], arrays like ``x``
    or scalars; None = calm) drifts the ground position. The inputs are not modified.
    """
    _check_params(speed=speed, dt=dt, omega_max=omega_max)
    x, y, heading = _check_xyh(x, y, heading)
    omega = np.asarray(omega, dtype=np.float64)
    if np.isnan(omega).any():
        raise ValueError("omega must not be NaN")
    try:
        omega = np.broadcast_to(omega, x.shape)
    except ValueError:
        raise ValueError(f"omega of shape {omega.shape} does not fit {x.shape} agents") from None
    nx, ny, nh = _step(x, y, heading, omega, speed, dt, omega_max)
    if wind is not None:
        nx, ny = _drift(nx, ny, wind, dt)
    if mask is not None:
        mask = np.asarray(mask)
        if mask.dtype != bool or mask.shape != x.shape:
            raise ValueError(f"mask must be a boolean array of shape {x.shape}")
        nx = np.where(mask, nx, x)
        ny = np.where(mask, ny, y)
        nh = np.where(mask, nh, heading)
    return nx, ny, nh


def crab_angle(track, wind, speed):
    """The angle [rad] to add to a ground ``track`` (radians from +x) to fly it at airspeed
    ``speed`` in ``wind = (wx, wy)``: ``asin(-w_perp / speed)``, clipped to a quarter turn."""
    wx, wy = wind
    across = -np.asarray(wx) * np.sin(track) + np.asarray(wy) * np.cos(track)
    return np.arcsin(np.clip(-across / speed, -1.0, 1.0))


def ground_heading(x, y, tx, ty, *, wind=None, speed=None):
    """The heading [rad] whose ground track points from (x, y) at (tx, ty): the bearing, plus
    the crab angle into ``wind`` (None = calm: the bearing itself)."""
    b = bearing(x, y, tx, ty)
    if wind is None:
        return b
    return wrap_angle(b + crab_angle(b, wind, speed))


def greedy_turn_rate(x, y, heading, tx, ty, *, omega_max, dt, wind=None, speed=None):
    """The paper's greedy plan: ``clip(wrap(bearing - heading) / dt, -omega_max, omega_max)``.

    This is the admissible turn rate that leaves the smallest heading error to the target's
    current bearing after one step. A target dead astern (error exactly pi) is turned towards
    counter-clockwise (positive omega); a target at the agent's own position counts as bearing 0.
    With ``wind`` (and the airspeed ``speed``) the heading aimed at is the bearing plus the crab
    angle, so the ground track points at the target.
    """
    _check_params(speed=0.0 if speed is None else speed, dt=dt, omega_max=omega_max)
    if wind is not None and not speed:
        raise ValueError("a wind needs the airspeed (speed > 0)")
    x, y, heading = _check_xyh(x, y, heading)
    tx, ty = _check_targets(tx, ty, x.shape)
    return _greedy_omega(x, y, heading, tx, ty, omega_max, dt, wind, speed)


ENGINES = ("compiled", "reference")


def greedy_rollout(x, y, heading, tx, ty, *, steps, speed, dt, omega_max, d_land, wind=None,
                   engine="compiled"):
    """Fly every agent on the greedy plan for ``steps`` steps; returns ``(positions, landed)``.

    ``positions[k, a]`` is agent ``a``'s ``(x, y)`` [m] after step ``k + 1`` (shape
    ``(steps, n, 2)``); ``landed[k, a]`` (shape ``(steps, n)``) is True once the agent has been
    strictly within ``d_land`` of its target at any sample from the start up to and including that
    one. A landed agent stops where it first came within ``d_land`` (its landing point, not the
    vertiport) and stays there; an agent already within ``d_land`` at the start never moves.
    ``engine``: ``"compiled"`` (:mod:`atnp_sumo.air.kinematics_kernel`, agent by agent) or
    ``"reference"`` (numpy, a step for all agents at a time): the same bits where numpy's
    trigonometry is the C library's (that module's docstring).
    """
    _check_params(speed=speed, dt=dt, omega_max=omega_max)
    _check_positive(d_land, "d_land")
    if not isinstance(steps, (int, np.integer)) or isinstance(steps, bool) or steps < 0:
        raise ValueError(f"steps must be an integer >= 0, got {steps!r}")
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    x, y, heading = _check_xyh(x, y, heading)
    if x.ndim != 1:
        raise ValueError(f"greedy_rollout takes 1-D agent arrays, got shape {x.shape}")
    tx, ty = _check_targets(tx, ty, x.shape)
    if engine == "compiled":
        from atnp_sumo.air import kinematics_kernel  # numba: imported only when used

        kinematics_kernel.warm_up()
        if wind is None:
            wx = wy = np.zeros(x.size)
        else:
            wx, wy = (np.ascontiguousarray(np.broadcast_to(np.asarray(w, np.float64), x.shape))
                      for w in wind)
        c = np.ascontiguousarray
        return kinematics_kernel.rollout(c(x), c(y), c(heading), c(tx), c(ty), int(steps),
                                         float(speed), float(dt), float(omega_max),
                                         float(d_land), wx, wy, wind is not None)
    return _numpy_rollout(x, y, heading, tx, ty, int(steps), speed, dt, omega_max, d_land, wind)


def _numpy_rollout(x, y, heading, tx, ty, steps, speed, dt, omega_max, d_land, wind):
    positions = np.empty((steps, x.size, 2))
    landed_at = np.empty((steps, x.size), dtype=bool)
    landed = distance(x, y, tx, ty) < d_land
    for k in range(steps):
        omega = _greedy_omega(x, y, heading, tx, ty, omega_max, dt, wind, speed)
        nx, ny, nh = _step(x, y, heading, omega, speed, dt, omega_max)
        if wind is not None:
            nx, ny = _drift(nx, ny, wind, dt)
        x = np.where(landed, x, nx)
        y = np.where(landed, y, ny)
        heading = np.where(landed, heading, nh)
        landed = landed | (distance(x, y, tx, ty) < d_land)
        positions[k, :, 0] = x
        positions[k, :, 1] = y
        landed_at[k] = landed
    return positions, landed_at


# ----------------------------------------------------------------------------------------------
# Unchecked kernels and input checks


def _step(x, y, heading, omega, speed, dt, omega_max):
    theta = heading + _clip(omega, omega_max) * dt
    # Move along the unwrapped new heading (the paper's equations); store it wrapped.
    nx = x + speed * np.cos(theta) * dt
    ny = y + speed * np.sin(theta) * dt
    return nx, ny, wrap_angle(theta)


def _drift(x, y, wind, dt):
    wx, wy = wind
    return x + np.multiply(wx, dt), y + np.multiply(wy, dt)


def _greedy_omega(x, y, heading, tx, ty, omega_max, dt, wind=None, speed=None):
    aim = bearing(x, y, tx, ty)
    if wind is not None:
        aim = aim + crab_angle(aim, wind, speed)
    error = wrap_angle(aim - heading)
    return _clip(error / dt, omega_max)


def _clip(omega, omega_max):
    # np.clip has a large fixed cost on small arrays; this is the same for omega_max >= 0.
    return np.minimum(np.maximum(omega, -omega_max), omega_max)


def _check_xyh(x, y, heading):
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    heading = np.asarray(heading, dtype=np.float64)
    if not x.shape == y.shape == heading.shape:
        raise ValueError(
            f"x, y and heading must have one shape, got {x.shape}, {y.shape}, {heading.shape}"
        )
    if not (np.isfinite(x).all() and np.isfinite(y).all() and np.isfinite(heading).all()):
        raise ValueError("x, y and heading must be finite")
    return x, y, heading


def _check_targets(tx, ty, shape):
    tx = np.asarray(tx, dtype=np.float64)
    ty = np.asarray(ty, dtype=np.float64)
    if tx.shape != shape or ty.shape != shape:
        raise ValueError(f"tx, ty must have the agents' shape {shape}, got {tx.shape}, {ty.shape}")
    if not (np.isfinite(tx).all() and np.isfinite(ty).all()):
        raise ValueError("tx and ty must be finite")
    return tx, ty


def _check_params(*, speed, dt, omega_max) -> None:
    if not (math.isfinite(speed) and speed >= 0):
        raise ValueError(f"speed must be finite and >= 0, got {speed!r}")
    _check_positive(dt, "dt")
    if not (math.isfinite(omega_max) and omega_max >= 0):
        raise ValueError(f"omega_max must be finite and >= 0, got {omega_max!r}")


def _check_positive(value, name: str) -> None:
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
