"""SUMO's clock drives the air model: a StepListener advances the air run every dt of SUMO time.

Each call of ``simulationStep(t)`` lets SUMO simulate up to ``t`` (its own steps, ground traffic
included); the listener then advances the air world until it has caught up with SUMO's clock,
mirrors the taxis as POIs and reports progress. One clock, so ground and air share timestamps.
"""

from __future__ import annotations

import time

import numpy as np
from traci.step import StepListener

from atnp_sumo.output.airstates import taxi_states
from atnp_sumo.output.fcd import sumo_angle_deg
from atnp_sumo.sumo.airview import AirMirror
from atnp_sumo.sumo.session import SumoSession


class AirStepListener(StepListener):
    """``door`` (a :class:`~atnp_sumo.sumo.doorside.DoorSide`): door-to-door travellers, told
    of every SUMO step before the air model moves and of every air step after it."""

    def __init__(self, session: SumoSession, air_run, mirror: AirMirror | None,
                 should_stop=lambda: False, door=None):
        self.session = session
        self.door = door
        self.should_stop = should_stop
        self.air_run = air_run
        self.mirror = mirror
        self.air_steps = 0
        self.air_wall_s = 0.0

    def step(self, t=0):
        now = self.session.time()
        run = self.air_run
        dt = run.world.params.dt_s
        # Half a SUMO step of slack: the air clock is k * dt exactly, SUMO's counts milliseconds.
        slack = 0.5 * self.session.step_length_s
        door = self.door
        if door is not None:
            door.before_air(self.session.conn, now)
        while run.t + dt <= now + slack and not run.done and not self.should_stop():
            start = time.perf_counter()
            report = run.advance()
            self.air_wall_s += time.perf_counter() - start
            self.air_steps += 1
            if self.mirror is not None:
                self._mirror(report)
            if door is not None:
                door.after_air(self.session.conn, report)
        return True

    def _mirror(self, report) -> None:
        f = self.air_run.world.fleet
        moved = np.union1d(np.flatnonzero(f.flying), report.landed)
        state = taxi_states(f.flying, f.passenger, report.held)
        self.mirror.update(f.x, f.y, state, moved, angle=sumo_angle_deg(f.heading),
                           z=self.air_run.altitude_m())
        events = [(kind, e) for kind, e in report.events.items() if len(e)]
        self.mirror.flash(report.t_end, [kind for kind, e in events for _ in range(len(e))],
                          np.concatenate([e.x for _, e in events] or [np.empty(0)]),
                          np.concatenate([e.y for _, e in events] or [np.empty(0)]))


def co_simulate(session: SumoSession, air_run, *, mirror: bool = True, on_step=None,
                should_stop=lambda: False, ground_done=None, door=None) -> dict:
    """Run SUMO and the air model together until both are done, or until ``should_stop()`` says
    so between two steps (a signal asked to stop: every file then holds whole steps only).

    The air model takes part when ``air_run.fly``; ``ground_done(conn) -> bool``, when given,
    says whether SUMO's ground taxis have delivered everyone. Both stop at the air run's time
    cap. ``on_step(air_run)`` is called after every dt of SUMO time (progress). With ``door``
    (door-to-door travellers) SUMO moves one of its own steps at a time, since SUMO reports a
    person's arrival only for the step it happened in. Returns timing figures."""
    conn = session.conn
    fly = air_run.fly
    listener = None
    if fly:
        f = air_run.world.fleet
        poi_mirror = (AirMirror(conn, air_run.agent_ids, f.x, f.y)
                      if mirror else None)
        listener = AirStepListener(session, air_run, poi_mirror, should_stop, door)
        listener_id = conn.addStepListener(listener)
    dt = air_run.world.params.dt_s
    stride = dt
    if door is not None:
        stride = session.step_length_s
        with session.captured():  # outside a step: SUMO's warnings still beside the line
            door.before_air(conn, session.time())  # those leaving in the first step

    def finished() -> bool:
        if session.time() >= air_run.cap_s - 1e-9:
            return True
        ground_ok = ground_done is None or ground_done(conn)  # called every step: it watches
        return ground_ok and (not fly or air_run.done)

    start = time.perf_counter()
    try:
        while not finished() and not should_stop():
            session.step_to(session.time() + stride)
            if on_step is not None:
                on_step(air_run)
    finally:
        # libsumo's listeners are global to the process: leave none behind for the next run.
        if listener is not None and session.conn is not None:
            conn.removeStepListener(listener_id)
    wall = time.perf_counter() - start
    air_s = listener.air_wall_s if listener else 0.0
    return {"wall_s": wall, "air_s": air_s, "sumo_s": wall - air_s,
            "air_steps": listener.air_steps if listener else 0, "end_time_s": session.time()}
