"""``sumo=True``: SUMO co-simulates the ground side of the episode, as in a run.

The run's own pieces do the work: :func:`atnp_sumo.runs.pipeline._prepare_sumo` writes the
ground taxis' routes (the same passengers), the map files and the ``.sumocfg`` into a temporary
folder of the episode's own, and SUMO is stepped to the air clock after every env step (a run's
step listener does the same from SUMO's side: one clock). When the air side is done, SUMO goes
on, as in a run, until its taxis have delivered everyone or the time cap; the ground block of
the summary is then read from SUMO's tripinfo file, as a run reads it. libsumo holds one
simulation per process: for several such envs at once use :mod:`atnp_sumo.env.vector`.
"""

from __future__ import annotations

import shutil
import tempfile
import time
from pathlib import Path


class GroundSide:
    def __init__(self, prepared):
        from atnp_sumo.runs.pipeline import _prepare_sumo

        self.prepared = prepared
        scenario = prepared.scenario
        self.notes: list[str] = []
        self.folder = Path(tempfile.mkdtemp(prefix=f"atnp_sumo-env-{scenario.name}-"))
        self.block: dict | None = None
        self.end_s = 0.0
        self.sumo_s = 0.0  # wall seconds in SUMO's steps
        try:
            self.side = _prepare_sumo(scenario, prepared.table, prepared.air_run, self.folder,
                                      False, self.notes.append)
            self.session = self.side.session
            self.session.start()
        except BaseException:
            self.close()
            raise
        self.dt = scenario["air.dt_s"]

    def follow(self, air_run) -> None:
        """SUMO up to the air clock (ground taxis, background traffic)."""
        start = time.perf_counter()
        self.session.step_to(air_run.t)
        if self.side.watch is not None:
            self.side.watch(self.session.conn)
        self.sumo_s += time.perf_counter() - start

    def finish(self, air_run) -> None:
        """The air side is done: SUMO until the ground is too (or the cap), then its block."""
        from atnp_sumo.runs.pipeline import _normalise_sumo_outputs, ground_summary

        session, watch = self.session, self.side.watch
        start = time.perf_counter()
        if watch is not None:
            while session.time() < air_run.cap_s - 1e-9 and not watch(session.conn):
                session.step_to(session.time() + self.dt)
        self.end_s = session.time()
        session.close()
        self.sumo_s += time.perf_counter() - start
        _normalise_sumo_outputs(self.folder)
        if self.side.counts is not None:
            stranded = sorted(watch.stranded,
                              key={p: i for i, p in enumerate(air_run.passenger_ids)}.__getitem__)
            self.block = ground_summary(self.folder, self.prepared.table, air_run,
                                        self.side.counts, stranded, {"end_time_s": self.end_s},
                                        False)

    def summary_extra(self, air_run, timing: dict) -> dict:
        timing["end_time_s"] = max(timing["end_time_s"], self.end_s)
        timing["sumo_s"] = self.sumo_s
        timing["air_s"] = max(timing["wall_s"] - self.sumo_s, 0.0)
        return {"ground": self.block} if self.block is not None else {}

    def written(self) -> list[str]:
        return sorted(p.name for p in self.folder.iterdir()) if self.folder.is_dir() else []

    def close(self) -> None:
        """Stops SUMO and removes the episode's folder (the env made it and all it holds)."""
        session = getattr(self, "session", None)
        if session is not None:
            session.close()
        shutil.rmtree(self.folder, ignore_errors=True)
