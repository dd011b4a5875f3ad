"""The moment a figure shows, and the air model replayed up to it from the run's scenario (for
the density figure's prediction at that moment).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from atnp_sumo.config import Scenario
from atnp_sumo.errors import (
    InputError,
)
from atnp_sumo.experiments.plot_folder import FlightRecord
from atnp_sumo.runs.airrun import SUMMARY

FCD_PRECISION_M = 0.005  # [m] x and y are written with two decimals


def choose_step(record: FlightRecord, time_s: float | None, dt_s: float) -> int:
    """The time step shown: the one nearest ``time_s``, by default the busiest one."""
    if time_s is None:
        return int(np.argmax(record.airborne_per_step()))
    t = record.times_s
    if not (t[0] - dt_s / 2 <= time_s <= t[-1] + dt_s / 2):
        raise InputError(f"outside the run's flight record ({t[0]:g} s to {t[-1]:g} s)",
                         key="--time", value=time_s)
    return int(np.argmin(np.abs(t - time_s)))


def replay_departure(world, agent_ids: list[str], record: FlightRecord, step: int
                     ) -> str | None:
    """How the replayed ``world`` (agents named ``agent_ids``) differs from time step ``step``
    of the record, or None."""
    t = record.times_s[step]
    if abs(world.t - t) > 1e-6:
        return f"the record's step {step + 1} is at {t:g} s, the replay's at {world.t:g} s"
    rows = record.rows_at(step)
    f = world.fleet
    flying = np.flatnonzero(f.flying)
    replay_ids = [agent_ids[a] for a in flying.tolist()]
    record_ids = [record.ids[a] for a in record.agent[rows].tolist()]
    if replay_ids != record_ids:
        only_replay = sorted(set(replay_ids) - set(record_ids))
        only_record = sorted(set(record_ids) - set(replay_ids))
        return (f"airborne only in the replay: {', '.join(only_replay[:5]) or 'none'}; only in "
                f"the record: {', '.join(only_record[:5]) or 'none'}")
    gap = np.hypot(f.x[flying] - record.x[rows], f.y[flying] - record.y[rows])
    if gap.size and gap.max() > 1.5 * FCD_PRECISION_M:  # both coordinates rounded
        worst = int(np.argmax(gap))
        return f"{replay_ids[worst]} is {gap[worst]:.2f} m from its recorded position"
    if np.any(f.level[flying] != record.level[rows]):
        return "an agent flies on another flight level than recorded"
    return None


def replay_world(scenario: Scenario, record: FlightRecord, step: int, *, fcd_path: Path):
    """Re-run the air model of the run (no SUMO) to time step ``step`` of its flight record,
    checking every step against the record; returns the world then.

    The run built its map, demand and controllers from one generator seeded with the run's
    seed, in this order (:func:`atnp_sumo.runs.pipeline.execute`), and SUMO never feeds back into
    the air model, so the same calls replay it exactly. Nothing is written.
    """
    from atnp_sumo.maps.vertiport_map import build_map
    from atnp_sumo.runs.airrun import AirRun

    # Output switches draw nothing from the generator: leave the heavy logs out.
    quiet = scenario.with_overrides({"output.fcd": False, "output.conflict_log": False},
                                    origin="replay")
    rng = np.random.default_rng(quiet["seed"])
    table = build_map(quiet, rng)
    run = AirRun(quiet, table, rng)  # no recorder: nothing written
    for s in range(step + 1):
        run.advance()
        problem = replay_departure(run.world, run.agent_ids, record, s)
        if problem is not None:
            raise InputError(
                f"replaying the run from {SUMMARY} leaves this flight record at t = "
                f"{record.times_s[s]:g} s ({problem}): was the code or the region's "
                "data changed since the run? (--no-replay draws without it)",
                file=fcd_path)
    return run.world


