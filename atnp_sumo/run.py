"""Run an air-taxi scenario co-simulated with SUMO.

    python -m atnp_sumo.run SCENARIO_DIR [--output-dir DIR] [--seed N] [--agents N]
        [--vertiports M] [--passengers P] [--assignment NAME] [--flight-level NAME]
        [--trajectory NAME] [--levels F] [--gui] [--quiet]

Command-line values override ``scenario.toml``. Outputs go to ``--output-dir`` (default
``output/<scenario name>`` under the current folder); see :mod:`atnp_sumo.airrun`. Bad input:
one line on stderr, exit code 2. Interrupted (Ctrl-C, SIGTERM): files stay well-formed, the
summary says ``"interrupted": true``, exit code 130.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from pathlib import Path

import numpy as np

from atnp_sumo.config import Scenario, load_scenario
from atnp_sumo.control.registry import PHASES
from atnp_sumo.errors import InputError

# flag -> scenario key
OVERRIDES = {
    "seed": "seed", "agents": "air.agents", "vertiports": "map.vertiports",
    "passengers": "demand.passengers", "assignment": "control.assignment",
    "flight_level": "control.flight_level", "trajectory": "control.trajectory",
    "levels": "air.flight_levels",
}


def get_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m atnp_sumo.run", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scenario", help="scenario folder (holding scenario.toml)")
    p.add_argument("--output-dir", help="where the run's files go (default output/<name>)")
    p.add_argument("--seed", type=int, help="seed of the run's random generator")
    p.add_argument("--agents", type=int, help="air fleet size")
    p.add_argument("--vertiports", type=int, help="number of vertiports")
    p.add_argument("--passengers", type=int, help="passengers in the run (default 10 x agents)")
    p.add_argument("--assignment", help=f"one of {', '.join(PHASES['assignment'])}")
    p.add_argument("--flight-level", help=f"one of {', '.join(PHASES['flight_level'])}")
    p.add_argument("--trajectory", help=f"one of {', '.join(PHASES['trajectory'])}")
    p.add_argument("--levels", type=int, help="number of flight levels")
    p.add_argument("--gui", action="store_true", help="watch in sumo-gui (through TraCI)")
    p.add_argument("--quiet", action="store_true", help="no progress bar or results table")
    return p


def apply_overrides(scenario: Scenario, args) -> Scenario:
    for attr, key in OVERRIDES.items():
        value = getattr(args, attr)
        if value is None:
            continue
        flag = "--" + attr.replace("_", "-")
        try:
            scenario = scenario.with_overrides({key: value})
        except InputError as err:
            raise InputError(err.message, key=flag, value=value) from None
    for phase, table in PHASES.items():
        name = scenario[f"control.{phase}"]
        if name not in table:
            flag = "--" + phase.replace("_", "-")
            from_cli = getattr(args, phase) is not None
            raise InputError(f"unknown {phase.replace('_', ' ')} controller (expected one of "
                             f"{', '.join(table)})", file=None if from_cli else scenario.source,
                             key=flag if from_cli else f"control.{phase}", value=name)
    return scenario


class Progress:
    """One status line on stderr, redrawn at most twice a second."""

    def __init__(self, total: int, quiet: bool):
        self.total = total
        self.quiet = quiet
        self.start = time.perf_counter()
        self.last = 0.0

    def __call__(self, run) -> None:
        if self.quiet:
            return
        now = time.perf_counter()
        if now - self.last < 0.5 and not run.done:
            return
        self.last = now
        delivered = int(np.count_nonzero(run.world.passengers.state == 3))
        wall = max(now - self.start, 1e-9)
        width = 30
        filled = int(width * delivered / max(self.total, 1))
        t = run.t
        sys.stderr.write(
            f"\r[{'#' * filled}{'.' * (width - filled)}] {delivered}/{self.total} delivered"
            f" | sim {int(t // 3600):d}:{int(t % 3600 // 60):02d}:{int(t % 60):02d}"
            f" | {t / wall:,.0f}x real time ")
        sys.stderr.flush()

    def close(self) -> None:
        if not self.quiet:
            sys.stderr.write("\n")


def results_table(summary: dict) -> str:
    air = summary["air"]

    def show(value, fmt):
        return "-" if value is None else format(value, fmt)

    rows = [
        ("passengers delivered", f"{air['passengers_delivered']} / {air['passengers_total']}"),
        ("end", air["end_reason"]),
        ("simulated time", f"{air['sim_time_s'] / 3600:.2f} h"),
        ("LOS events (per agent-hour)",
         f"{air['los_events']} ({show(air['los_per_agent_hour'], '.3f')})"),
        ("NMAC events (per agent-hour)",
         f"{air['nmac_events']} ({show(air['nmac_per_agent_hour'], '.3f')})"),
        ("passengers per agent-hour", show(air["passengers_per_agent_hour"], ".2f")),
        ("wait mean / max", f"{show(air['wait_mean_s'], '.0f')} s / "
                            f"{show(air['wait_max_s'], '.0f')} s"),
        ("trip ratio mean", show(air["trip_ratio_mean"], ".3f")),
        ("wall time", f"{summary['wall_time_s']:.1f} s "
                      f"({show(summary['real_time_factor'], ',.0f')}x real time)"),
    ]
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"  {k:<{width}}  {v}" for k, v in rows)


class StopRequest:
    """Ctrl-C and SIGTERM ask the run to stop after the current step (so every file holds
    whole steps); a second Ctrl-C stops at once."""

    def __init__(self):
        self.requested = False

    def __call__(self, signum, frame):
        if self.requested and signum == signal.SIGINT:
            raise KeyboardInterrupt
        self.requested = True


def main(argv=None) -> int:
    args = get_parser().parse_args(argv)
    from atnp_sumo.sumo.binaries import SumoError

    try:
        scenario = apply_overrides(load_scenario(args.scenario), args)
        return run(scenario, args)
    except InputError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except SumoError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2


def run(scenario: Scenario, args) -> int:
    from atnp_sumo.airrun import AirRun
    from atnp_sumo.scenario import attach_road_positions, check_output_dir, write_map_files
    from atnp_sumo.sumo.cosim import co_simulate
    from atnp_sumo.sumo.session import SumoSession
    from atnp_sumo.vertiport_map import build_map

    step = scenario["sumo.step_length_s"]
    ratio = scenario["air.dt_s"] / step
    if abs(ratio - round(ratio)) > 1e-9:
        raise InputError("air.dt_s must be a whole number of SUMO steps", file=scenario.source,
                         key="sumo.step_length_s", value=step)
    out_dir = Path(args.output_dir) if args.output_dir else Path("output") / scenario.name
    out_dir = check_output_dir(out_dir)
    rng = np.random.default_rng(scenario["seed"])  # the run's one generator
    table = attach_road_positions(build_map(scenario, rng))
    map_files = write_map_files(table, scenario, out_dir)
    sumocfg = next(p for p in map_files if p.suffix == ".sumocfg")

    started = time.perf_counter()
    air_run = AirRun(scenario, table, rng, out_dir)
    progress = Progress(len(air_run.demand), args.quiet)
    session = SumoSession(sumocfg, gui=args.gui, step_length_s=step)
    stop = StopRequest()
    previous = {sig: signal.signal(sig, stop) for sig in (signal.SIGTERM, signal.SIGINT)}
    interrupted = False
    timing = {}
    try:
        session.start()
        timing = co_simulate(session, air_run, mirror=scenario["sumo.mirror_pois"],
                             on_step=progress, should_stop=lambda: stop.requested)
        interrupted = stop.requested
    except KeyboardInterrupt:
        interrupted = True
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        session.close()
        progress.close()
        wall = time.perf_counter() - started
        summary = air_run.finish(interrupted=interrupted, wall_time_s=wall,
                                 extra={"timing_s": timing} if timing else None)
    if not args.quiet:
        print(f"{scenario.name}: {scenario['control.assignment']} / "
              f"{scenario['control.flight_level']} / {scenario['control.trajectory']}, "
              f"{scenario['air.agents']} agents, {len(table)} vertiports, seed "
              f"{scenario['seed']}")
        print(results_table(summary))
        print(f"  files in {out_dir}")
    return 130 if interrupted else 0


if __name__ == "__main__":
    sys.exit(main())
