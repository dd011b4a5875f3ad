"""The greedy trajectory plan (the paper's Greedy Planning), with a documented orbit escape.

Flying: turn toward the target's bearing within omega_max, land when strictly within d_land of
the target. Grounded with a target elsewhere: take off on the target's bearing.

**Orbit escape** (our addition; see :mod:`atnp_sumo.air.kinematics`): with the paper's parameters
the turning radius (2.27 km) exceeds d_land (1.7 km), so an agent whose target sits near the centre
of its turning circle orbits it for ever under the plain greedy rule. That happens after a
re-assignment in flight or a collision-avoidance manoeuvre. When the target lies inside that trap
(its distance from the turning-circle centre is below ``R - d_land``), the plan flies straight
(omega = 0) instead, which moves the circle off the target; the next steps turn in and land.
Fresh takeoffs point at the target and are never trapped, so the rule changes nothing else.

**Wind** (``world.wind``): the plan flies the ground track, heading for the bearing plus the
crab angle (:mod:`atnp_sumo.air.kinematics`); a takeoff leaves on that heading, with the wind of
level 0 (its level is chosen after the plan). The orbit test keeps the calm-air geometry: in a
wind the turning polygon drifts, so a calm trap is not a trap for ever; the escape still
straightens an agent whose target sits near the centre of its air-frame circle.
"""

from __future__ import annotations

import numpy as np

from atnp_sumo.air.kinematics import bearing, greedy_turn_rate, ground_heading, min_turn_radius
from atnp_sumo.air.policy import Actions, TrajectoryPolicy
from atnp_sumo.air.world import AirParams, AirWorld


def orbit_trapped(x, y, heading, tx, ty, params: AirParams) -> np.ndarray:
    """True where a saturated greedy turn would circle the target without reaching d_land."""
    turn = params.omega_max_rad_s * params.dt_s
    radius = min_turn_radius(speed=params.speed_m_s, dt=params.dt_s,
                             omega_max=params.omega_max_rad_s)
    error = np.angle(np.exp(1j * (bearing(x, y, tx, ty) - heading)))
    side = np.where(error >= 0, 1.0, -1.0)  # turn left (ccw) for a positive error
    # Centre of the polygon flown at the limit, seen from the current vertex.
    centre_dir = heading + side * (np.pi / 2 + turn / 2)
    cx = x + radius * np.cos(centre_dir)
    cy = y + radius * np.sin(centre_dir)
    r = np.hypot(tx - cx, ty - cy)
    return r < radius - params.landing_radius_m


def greedy_omega(world: AirWorld, agents: np.ndarray) -> np.ndarray:
    """Greedy turn rates [rad/s] of flying ``agents`` toward their targets, with orbit escape."""
    f, p = world.fleet, world.params
    tx = world.vertiport_x[f.target[agents]]
    ty = world.vertiport_y[f.target[agents]]
    x, y, h = f.x[agents], f.y[agents], f.heading[agents]
    omega = greedy_turn_rate(x, y, h, tx, ty, omega_max=p.omega_max_rad_s, dt=p.dt_s,
                             wind=world.wind_of(agents), speed=p.speed_m_s)
    return np.where(orbit_trapped(x, y, h, tx, ty, p), 0.0, omega)


def greedy_actions(world: AirWorld) -> Actions:
    f, p = world.fleet, world.params
    n = f.n
    actions = Actions.idle(n)
    has_target = f.target >= 0
    flying = np.flatnonzero(f.flying & has_target)
    if len(flying):
        tx = world.vertiport_x[f.target[flying]]
        ty = world.vertiport_y[f.target[flying]]
        actions.omega[flying] = greedy_omega(world, flying)
        actions.land[flying] = np.hypot(tx - f.x[flying], ty - f.y[flying]) < p.landing_radius_m
    departing = np.flatnonzero(~f.flying & has_target & (f.target != f.grounded_at))
    if len(departing):
        tx = world.vertiport_x[f.target[departing]]
        ty = world.vertiport_y[f.target[departing]]
        actions.takeoff[departing] = True
        actions.takeoff_heading[departing] = ground_heading(
            f.x[departing], f.y[departing], tx, ty, wind=world.wind_of(departing),
            speed=p.speed_m_s)
    return actions


class GreedyTrajectory(TrajectoryPolicy):
    name = "greedy"

    def plan(self, world: AirWorld) -> Actions:
        return greedy_actions(world)
