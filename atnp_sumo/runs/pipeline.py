"""How one run happens, for the command line and the Python API alike.

:func:`execute` builds the map and the demand from the scenario's one random generator, then
either co-simulates with SUMO (the air model stepped from SUMO's clock, SUMO's ground taxis
serving the same passengers) or, with ``sumo=False``, steps the air model alone; it records the
files as it goes and writes ``summary.json`` last. Ctrl-C and SIGTERM stop it after the current
step, so every file holds whole steps.
"""

from __future__ import annotations

import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from atnp_sumo.config import Scenario
from atnp_sumo.errors import InputError
from atnp_sumo.files import atomic_write_text
from atnp_sumo.maps.vertiport_map import VertiportTable, build_map, vertiports_csv_text
from atnp_sumo.output.summary import write_summary_json
from atnp_sumo.runs.airrun import SUMMARY, TRIPINFO, AirRun, initial_vertiports
from atnp_sumo.runs.recorder import AirRecorder
from atnp_sumo.runs.summary import run_summary

GROUND_ROUTES = "ground.rou.xml"
GROUND_TRIPINFO = "ground-tripinfo.xml"
GROUND_FCD = "ground-fcd.xml"
SUMO_LOG = "sumo-messages.log"
VERTIPORTS_CSV = "vertiports.csv"


class Progress:
    """One status line on stderr, redrawn at most twice a second."""

    def __init__(self, total: int, quiet: bool, *, air: bool = True, ground=None):
        self.total = total
        self.quiet = quiet
        self.air = air
        self.ground = ground  # a GroundWatch, which counts SUMO's deliveries
        self.start = time.perf_counter()
        self.last = 0.0

    def __call__(self, run) -> None:
        if self.quiet:
            return
        now = time.perf_counter()
        if now - self.last < 0.5 and not run.done:
            return
        self.last = now
        counts = []
        if self.air:
            counts.append(("air", int(np.count_nonzero(run.world.passengers.state == 3))))
        if self.ground is not None:
            counts.append(("ground", self.ground.delivered))
        wall = max(now - self.start, 1e-9)
        width = 20
        least = min(n for _, n in counts)
        filled = int(width * least / max(self.total, 1))
        t = run.t if self.ground is None else max(run.t, self.ground.now)
        sys.stderr.write(
            f"\r[{'#' * filled}{'.' * (width - filled)}] delivered "
            + ", ".join(f"{mode} {n}/{self.total}" for mode, n in counts)
            + f" | sim {int(t // 3600):d}:{int(t % 3600 // 60):02d}:{int(t % 60):02d}"
            f" | {t / wall:,.0f}x real time ")
        sys.stderr.flush()

    def close(self) -> None:
        if not self.quiet:
            sys.stderr.write("\n")


class StopRequest:
    """Ctrl-C and SIGTERM ask the run to stop after the current step (so every file holds
    whole steps); a second Ctrl-C stops at once."""

    def __init__(self):
        self.requested = False

    def __call__(self, signum, frame):
        if self.requested and signum == signal.SIGINT:
            raise KeyboardInterrupt
        self.requested = True


@dataclass
class Execution:
    """What :func:`execute` leaves: the summary (as written), the run and its map."""

    summary: dict
    air_run: AirRun
    table: VertiportTable
    output_dir: Path
    interrupted: bool


def check_step_length(scenario: Scenario) -> None:
    step = scenario["sumo.step_length_s"]
    ratio = scenario["air.dt_s"] / step
    if abs(ratio - round(ratio)) > 1e-9:
        raise InputError("air.dt_s must be a whole number of SUMO steps", file=scenario.source,
                         key="sumo.step_length_s", value=step)


def fly_alone(air_run: AirRun, *, on_step=None, should_stop=lambda: False) -> dict:
    """Step the air model without SUMO until it is done; the same timing figures as
    :func:`atnp_sumo.sumo.cosim.co_simulate` (SUMO's share zero)."""
    start = time.perf_counter()
    steps = 0
    while not air_run.done and not should_stop():
        air_run.advance()
        steps += 1
        if on_step is not None:
            on_step(air_run)
    wall = time.perf_counter() - start
    return {"wall_s": wall, "air_s": wall, "sumo_s": 0.0, "air_steps": steps,
            "end_time_s": air_run.t}


def execute(scenario: Scenario, output_dir: Path, *, sumo: bool = True, gui: bool = False,
            quiet: bool = True, notify: Callable[[str], None] = lambda line: None) -> Execution:
    """Run ``scenario`` into ``output_dir`` (which must exist); ``notify`` receives the
    warnings a user should see. ``sumo=False`` flies the air model alone (mode "air")."""
    if not sumo:
        scenario = scenario.with_overrides({"mode": "air"}, origin="sumo=False")
    out_dir = Path(output_dir)
    rng = np.random.default_rng(scenario["seed"])  # the run's one generator
    table = build_map(scenario, rng)
    if sumo:
        from atnp_sumo.sumo.mapfiles import attach_road_positions

        table = attach_road_positions(table)

    started = time.perf_counter()
    mode = scenario["mode"]
    air_run = AirRun(scenario, table, rng, fly=mode != "ground")
    recorder = AirRecorder(air_run, out_dir)
    ground = None
    if sumo:
        ground = _prepare_sumo(scenario, table, air_run, out_dir, gui, notify)
    else:
        atomic_write_text(out_dir / VERTIPORTS_CSV, vertiports_csv_text(table))
    watch = ground.watch if ground is not None else None
    progress = Progress(len(air_run.demand), quiet, air=mode != "ground", ground=watch)
    stop = StopRequest()
    # signal handlers belong to the main thread; elsewhere (a worker thread) nothing to catch
    catch = threading.current_thread() is threading.main_thread()
    previous = ({sig: signal.signal(sig, stop) for sig in (signal.SIGTERM, signal.SIGINT)}
                if catch else {})
    interrupted = False
    timing = {}
    session = ground.session if ground is not None else None
    try:
        if session is None:
            timing = fly_alone(air_run, on_step=progress, should_stop=lambda: stop.requested)
        else:
            from atnp_sumo.sumo.cosim import co_simulate

            session.start()
            timing = co_simulate(session, air_run, mirror=scenario["sumo.mirror_pois"],
                                 on_step=progress, should_stop=lambda: stop.requested,
                                 ground_done=watch)
        interrupted = stop.requested
    except KeyboardInterrupt:
        interrupted = True
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if session is not None:
            session.close()
        progress.close()
        wall = time.perf_counter() - started
        extra = {"mode": mode}
        if timing:
            extra["timing_s"] = timing
        if not sumo:
            extra["sumo"] = False
        if ground is not None and ground.counts is not None:
            order = {pid: i for i, pid in enumerate(air_run.passenger_ids)}
            stranded = sorted(watch.stranded, key=order.__getitem__)
            extra["ground"] = ground_summary(out_dir, table, air_run, ground.counts, stranded,
                                             timing, interrupted)
            if stranded:
                notify(f"warning: SUMO gave up on {len(stranded)} passenger(s) no ground taxi "
                       "could reach or deliver (summary: ground.unroutable_passengers)")
        recorder.finish()
        summary = run_summary(air_run, out_dir, interrupted=interrupted, wall_time_s=wall,
                              extra=extra)
        summary = write_summary_json(out_dir / SUMMARY, summary)  # as written
        if mode == "both":
            write_comparison_plot(out_dir, scenario)
        if ground is not None and ground.counts is not None and extra["ground"]["sumo_warnings"]:
            notify(f"note: SUMO wrote {extra['ground']['sumo_warnings']} warning(s) to "
                   f"{out_dir / SUMO_LOG}")
    return Execution(summary, air_run, table, out_dir, interrupted)


@dataclass
class _SumoSide:
    session: object
    counts: dict | None  # the ground fleet's counts (None: no ground taxis)
    watch: object | None


def _prepare_sumo(scenario: Scenario, table: VertiportTable, air_run: AirRun, out_dir: Path,
                  gui: bool, notify) -> _SumoSide:
    """The ground routes, the map files and the ``.sumocfg`` of a co-simulated run, and its
    (not yet started) SUMO session."""
    from atnp_sumo.sumo.ground import GroundWatch, ground_sumo_options, write_ground_routes
    from atnp_sumo.sumo.mapfiles import write_map_files
    from atnp_sumo.sumo.session import SumoSession

    ground_counts, sumo_options, ground_watch = None, None, None
    if scenario["mode"] != "air":
        from atnp_sumo.maps.roads import network_path
        from atnp_sumo.sumo.roadgraph import RoadGraph

        taxis = scenario["ground.taxis"] or scenario["air.agents"]
        d = air_run.demand
        roads = RoadGraph.from_net(network_path(table.region))  # read once for both uses
        reachable = roads.edge_reachability(table.road_edge)
        ground_counts = write_ground_routes(
            out_dir / GROUND_ROUTES, road_edge=table.road_edge, road_pos=table.road_pos,
            taxi_vertiports=initial_vertiports(table.arrival_rate_per_h, taxis),
            passenger_ids=air_run.passenger_ids, time_s=d.time_s, origin=d.origin,
            destination=d.destination, reachable=reachable,
            pickup_duration_s=scenario["ground.pickup_duration_s"],
            dropoff_duration_s=scenario["ground.dropoff_duration_s"])
        if ground_counts["unroutable"]:
            notify(f"warning: {len(ground_counts['unroutable'])} passenger(s) cannot travel by "
                   "road between their vertiports (disconnected road network); the ground "
                   "fleet skips them (summary: ground.unroutable_passengers)")
        route_files = [GROUND_ROUTES]
        if scenario["ground.background_vehicles_per_hour"] > 0:
            from atnp_sumo.sumo.background import write_background_traffic

            route_files.append(write_background_traffic(
                out_dir, network_path(table.region), table.population,
                vehicles_per_hour=scenario["ground.background_vehicles_per_hour"],
                end_s=air_run.cap_s, seed=scenario["seed"], graph=roads).name)
        sumo_options = {"route-files": ",".join(route_files), **ground_sumo_options(
            tripinfo=out_dir / GROUND_TRIPINFO, dispatch=scenario["ground.dispatch"],
            seed=scenario["seed"], message_log=out_dir / SUMO_LOG,
            fcd=out_dir / GROUND_FCD if scenario["output.ground_fcd"] else None,
            fcd_period_s=scenario["air.dt_s"])}
        ground_watch = GroundWatch(ground_counts["depart_s"])
    map_files = write_map_files(table, scenario, out_dir, sumo_options)
    sumocfg = next(p for p in map_files if p.suffix == ".sumocfg")
    session = SumoSession(sumocfg, gui=gui,
                          step_length_s=scenario["sumo.step_length_s"])
    return _SumoSide(session, ground_counts, ground_watch)


def write_comparison_plot(out_dir: Path, scenario: Scenario) -> None:
    from atnp_sumo.output.plots import plot_comparison
    from atnp_sumo.output.tripmetrics import ride_times

    files = {"air": out_dir / TRIPINFO, "ground": out_dir / GROUND_TRIPINFO}
    series = {mode: ride_times(p) for mode, p in files.items() if p.is_file()}
    plot_comparison(out_dir / "comparison.png", series,
                    f"{scenario.name}: the same passengers by air taxi and by ground taxi "
                    f"(seed {scenario['seed']})")


def ground_summary(out_dir: Path, table, air_run, counts: dict, stranded: list[str],
                   timing: dict, interrupted: bool) -> dict:
    """The ground block of summary.json, from SUMO's own tripinfo file (same metric names as
    the air block where they apply)."""
    from atnp_sumo.output.tripmetrics import tripinfo_metrics
    from atnp_sumo.sumo.ground import count_warnings

    d = air_run.demand
    straight = np.hypot(table.x[d.destination] - table.x[d.origin],
                        table.y[d.destination] - table.y[d.origin])
    od = dict(zip(air_run.passenger_ids, straight.tolist(), strict=True))
    end = float(timing.get("end_time_s", 0.0)) if timing else 0.0
    path = out_dir / GROUND_TRIPINFO
    metrics = tripinfo_metrics(path, sim_time_s=end, od_distance_m=od) if path.is_file() else {}
    delivered = metrics.get("passengers_delivered", 0)
    metrics["route_ratio_mean"] = metrics.get("trip_ratio_mean")  # the air block's name for it
    unroutable = counts["unroutable"] + stranded
    metrics.update({
        "sim_time_s": end,
        "passengers_total": len(d),
        "unroutable_passengers": len(unroutable),
        "unroutable_ids": unroutable,
        "sumo_aborted_passengers": len(stranded),
        "sumo_warnings": count_warnings(out_dir / SUMO_LOG),
        "dispatch_algorithm": air_run.scenario["ground.dispatch"],
        "taxis": counts["taxis"],
        "end_reason": ("interrupted" if interrupted else "all delivered"
                       if delivered + len(stranded) == counts["persons"] else "time cap"),
    })
    return metrics
