"""Run an air-taxi scenario co-simulated with SUMO.

    python -m atnp_sumo.run SCENARIO_DIR [--output-dir DIR] [--seed N] [--agents N]
        [--vertiports M] [--passengers P] [--assignment NAME] [--flight-level NAME]
        [--trajectory NAME] [--levels F] [--mode air|ground|both] [--ground-taxis N]
        [--dispatch NAME] [--set KEY=VALUE ...] [--gui] [--quiet]

Command-line values override ``scenario.toml``; ``--set KEY=VALUE`` overrides any of its keys
(dotted, as in ``docs/scenario.md``; VALUE is read as a TOML value, bare words as strings).
Outputs go to ``--output-dir`` (default ``output/<scenario name>`` under the current folder);
see :mod:`atnp_sumo.airrun`. Bad input: one line on stderr, exit code 2. Interrupted (Ctrl-C,
SIGTERM): files stay well-formed, the summary says ``"interrupted": true``, exit code 130.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
import tomllib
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
    "levels": "air.flight_levels", "ground_taxis": "ground.taxis", "dispatch": "ground.dispatch",
    "mode": "mode",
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
    p.add_argument("--mode", choices=("air", "ground", "both"),
                   help="air taxis, SUMO ground taxis serving the same passengers, or both in "
                        "one run (default: the scenario's mode, both unless it says otherwise)")
    p.add_argument("--ground-taxis", type=int, help="ground fleet size (default: the air fleet's)")
    p.add_argument("--dispatch",
                   help="SUMO's taxi dispatch algorithm: greedy, greedyClosest, greedyShared, "
                        "routeExtension (default: greedy)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="settings",
                   help="override any scenario.toml key, e.g. --set control.k_best=5 "
                        "--set output.fcd=false (repeatable)")
    p.add_argument("--gui", action="store_true", help="watch in sumo-gui (through TraCI)")
    p.add_argument("--quiet", action="store_true", help="no progress bar or results table")
    return p


def parse_setting(text: str) -> tuple[str, object]:
    """``"air.agents=10"`` -> ``("air.agents", 10)``: the value as TOML, else a bare string."""
    key, sep, raw = text.partition("=")
    if not sep or not key.strip():
        raise InputError("expected KEY=VALUE", key="--set", value=text)
    try:
        value = tomllib.loads(f"value = {raw}")["value"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key.strip(), value


def apply_overrides(scenario: Scenario, args) -> Scenario:
    for text in getattr(args, "settings", []):
        key, value = parse_setting(text)
        try:
            scenario = scenario.with_overrides({key: value}, origin="--set")
        except InputError as err:
            raise InputError(err.message, key=f"--set {key}", value=value) from None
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


def results_table(summary: dict) -> str:
    """Air and ground side by side (whichever ran), same metric names."""

    def show(value, fmt):
        return "-" if value is None else format(value, fmt)

    air, ground = summary.get("air"), summary.get("ground")
    rows = [("", "air" if air else None, "ground" if ground else None)]

    def row(label, air_text, ground_text):
        rows.append((label, air_text if air else None, ground_text if ground else None))

    a, g = air or {}, ground or {}
    row("passengers delivered", f"{a.get('passengers_delivered')} / {a.get('passengers_total')}",
        f"{g.get('passengers_delivered')} / {g.get('passengers_total')}")
    row("end", a.get("end_reason"), g.get("end_reason"))
    row("simulated time", f"{a.get('sim_time_s', 0) / 3600:.2f} h",
        f"{g.get('sim_time_s', 0) / 3600:.2f} h")
    row("LOS events (per agent-hour)",
        f"{a.get('los_events')} ({show(a.get('los_per_agent_hour'), '.3f')})", "-")
    row("NMAC events (per agent-hour)",
        f"{a.get('nmac_events')} ({show(a.get('nmac_per_agent_hour'), '.3f')})", "-")
    row("passengers per vehicle-hour", show(a.get("passengers_per_agent_hour"), ".2f"),
        show(g.get("passengers_per_vehicle_hour"), ".2f"))
    row("wait mean / max", f"{show(a.get('wait_mean_s'), '.0f')} s / "
        f"{show(a.get('wait_max_s'), '.0f')} s", f"{show(g.get('wait_mean_s'), '.0f')} s / "
        f"{show(g.get('wait_max_s'), '.0f')} s")
    row("door-to-door mean", f"{show(a.get('door_to_door_mean_s'), '.0f')} s",
        f"{show(g.get('door_to_door_mean_s'), '.0f')} s")
    row("trip ratio mean (time, paper)", show(a.get("trip_ratio_mean"), ".3f"), "-")
    row("route / straight line mean", show(a.get("route_ratio_mean"), ".3f"),
        show(g.get("route_ratio_mean"), ".3f"))
    rows.append(("wall time", f"{summary['wall_time_s']:.1f} s "
                 f"({show(summary['real_time_factor'], ',.0f')}x real time)", None))
    width = max(len(r[0]) for r in rows)
    col = max(len(r[1] or "") for r in rows)
    return "\n".join(
        f"  {r[0]:<{width}}  {r[1] or '':<{col}}  {r[2] or ''}".rstrip() for r in rows)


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
    from atnp_sumo.lifetime import die_with_parent

    die_with_parent()  # started by a sweep: go when it goes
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


GROUND_ROUTES = "ground.rou.xml"
GROUND_TRIPINFO = "ground-tripinfo.xml"
GROUND_FCD = "ground-fcd.xml"
SUMO_LOG = "sumo-messages.log"


def write_comparison_plot(out_dir: Path, scenario: Scenario, args) -> None:
    from atnp_sumo.airrun import TRIPINFO
    from atnp_sumo.plots import plot_comparison
    from atnp_sumo.tripmetrics import ride_times

    files = {"air": out_dir / TRIPINFO, "ground": out_dir / GROUND_TRIPINFO}
    series = {mode: ride_times(p) for mode, p in files.items() if p.is_file()}
    plot_comparison(out_dir / "comparison.png", series,
                    f"{scenario.name}: the same passengers by air taxi and by ground taxi "
                    f"(seed {scenario['seed']})")


def ground_summary(out_dir: Path, table, air_run, counts: dict, stranded: list[str],
                   timing: dict, interrupted: bool) -> dict:
    """The ground block of summary.json, from SUMO's own tripinfo file (same metric names as
    the air block where they apply)."""
    from atnp_sumo.sumo.ground import count_warnings
    from atnp_sumo.tripmetrics import tripinfo_metrics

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


def run(scenario: Scenario, args) -> int:
    from atnp_sumo.airrun import AirRun, initial_vertiports
    from atnp_sumo.scenario import attach_road_positions, check_output_dir, write_map_files
    from atnp_sumo.sumo.cosim import co_simulate
    from atnp_sumo.sumo.ground import GroundWatch, ground_sumo_options, write_ground_routes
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

    started = time.perf_counter()
    mode = scenario["mode"]
    air_run = AirRun(scenario, table, rng, out_dir, fly=mode != "ground")
    ground_counts, sumo_options, ground_watch = None, None, None
    if mode != "air":
        taxis = scenario["ground.taxis"] or scenario["air.agents"]
        d = air_run.demand
        from atnp_sumo.roads import network_path
        from atnp_sumo.sumo.roadgraph import RoadGraph

        roads = RoadGraph.from_net(network_path(table.region))  # read once for both uses
        reachable = roads.edge_reachability(table.road_edge)
        ground_counts = write_ground_routes(
            out_dir / GROUND_ROUTES, road_edge=table.road_edge, road_pos=table.road_pos,
            taxi_vertiports=initial_vertiports(table.arrival_rate_per_h, taxis),
            passenger_ids=air_run.passenger_ids, time_s=d.time_s, origin=d.origin,
            destination=d.destination, reachable=reachable,
            pickup_duration_s=scenario["ground.pickup_duration_s"],
            dropoff_duration_s=scenario["ground.dropoff_duration_s"])
        if ground_counts["unroutable"] and not args.quiet:
            print(f"warning: {len(ground_counts['unroutable'])} passenger(s) cannot travel by "
                  "road between their vertiports (disconnected road network); the ground "
                  "fleet skips them (summary: ground.unroutable_passengers)", file=sys.stderr)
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
    progress = Progress(len(air_run.demand), args.quiet, air=mode != "ground",
                        ground=ground_watch)
    session = SumoSession(sumocfg, gui=args.gui, step_length_s=step)
    stop = StopRequest()
    previous = {sig: signal.signal(sig, stop) for sig in (signal.SIGTERM, signal.SIGINT)}
    interrupted = False
    timing = {}
    try:
        session.start()
        timing = co_simulate(session, air_run, mirror=scenario["sumo.mirror_pois"],
                             on_step=progress, should_stop=lambda: stop.requested,
                             ground_done=ground_watch)
        interrupted = stop.requested
    except KeyboardInterrupt:
        interrupted = True
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        session.close()
        progress.close()
        wall = time.perf_counter() - started
        extra = {"mode": mode}
        if timing:
            extra["timing_s"] = timing
        if ground_counts is not None:
            order = {pid: i for i, pid in enumerate(air_run.passenger_ids)}
            stranded = sorted(ground_watch.stranded, key=order.__getitem__)
            extra["ground"] = ground_summary(out_dir, table, air_run, ground_counts, stranded,
                                             timing, interrupted)
            if stranded and not args.quiet:
                print(f"warning: SUMO gave up on {len(stranded)} passenger(s) no ground taxi "
                      "could reach or deliver (summary: ground.unroutable_passengers)",
                      file=sys.stderr)
        summary = air_run.finish(interrupted=interrupted, wall_time_s=wall, extra=extra)
        if mode == "both":
            write_comparison_plot(out_dir, scenario, args)
        if ground_counts is not None and extra["ground"]["sumo_warnings"] and not args.quiet:
            print(f"note: SUMO wrote {extra['ground']['sumo_warnings']} warning(s) to "
                  f"{out_dir / SUMO_LOG}", file=sys.stderr)
    if not args.quiet:
        print(f"{scenario.name} ({mode}): {scenario['control.assignment']} / "
              f"{scenario['control.flight_level']} / {scenario['control.trajectory']}, "
              f"{scenario['air.agents']} agents, {len(table)} vertiports, seed "
              f"{scenario['seed']}")
        print(results_table(summary))
        print(f"  files in {out_dir}")
    return 130 if interrupted else 0


if __name__ == "__main__":
    sys.exit(main())
