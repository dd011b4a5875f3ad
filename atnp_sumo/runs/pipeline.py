"""How one run happens, for the command line and the Python API alike.

:func:`execute` builds the map and the demand from the scenario's one random generator, then
either co-simulates with SUMO (the air model stepped from SUMO's clock, SUMO's ground taxis
serving the same passengers) or, with ``sumo=False``, steps the air model alone; it records the
files as it goes and writes ``summary.json`` last. Ctrl-C and SIGTERM stop it after the current
step, so every file holds whole steps.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from atnp_sumo.config import Scenario
from atnp_sumo.errors import STOPPED_BEFORE_START, InputError, RunStopped
from atnp_sumo.files import atomic_write_text
from atnp_sumo.lifetime import StopRequest
from atnp_sumo.maps.vertiport_map import VertiportTable, build_map, vertiports_csv_text
from atnp_sumo.output.summary import write_summary_json
from atnp_sumo.runs.airrun import SUMMARY, TRIPINFO, AirRun, initial_vertiports
from atnp_sumo.runs.folder import RunFolder
from atnp_sumo.runs.progress import Progress
from atnp_sumo.runs.recorder import AirRecorder
from atnp_sumo.runs.summary import failed_summary, run_summary
from atnp_sumo.sumo.console import CAPTURE_FILE, without_warnings

GROUND_ROUTES = "ground.rou.xml"
#: the ground taxis' line beside a user's own scenario (``sumo.sumocfg``): a taxi group of SUMO's
USER_SCENARIO_TAXI_LINE = "taxi:airtaxi-study"
GROUND_TRIPINFO = "ground-tripinfo.xml"
GROUND_FCD = "ground-fcd.xml"
SUMO_LOG = "sumo-messages.log"
VERTIPORTS_CSV = "vertiports.csv"


@dataclass
class Execution:
    """What :func:`execute` leaves: the summary (as written), the run and its map."""

    summary: dict
    air_run: AirRun
    table: VertiportTable


def check_user_network(region) -> None:
    """A user's network still has the ``<location>`` its region was derived from: a network
    rebuilt since (another netOffset or projection) would shift every vertiport and person
    silently, so it is refused in one line."""
    from atnp_sumo.sumo.usernet import network_location

    location = network_location(region.net_file)
    offset = tuple(round(v, 2) for v in location.net_offset)
    expected = tuple(round(v, 2) for v in region.net_offset)
    if offset != expected or not _same_projection(location.proj_parameter, region.crs):
        raise InputError(f"its <location> (netOffset {offset}, {location.proj_parameter}) is "
                         f"not the one its scenario was made from (netOffset {expected}, "
                         f"{region.crs}): the network changed; make the scenario again with "
                         f"python -m atnp_sumo.scenario new", file=region.net_file,
                         key="netOffset", value=",".join(map(str, offset)))


def _same_projection(proj_parameter: str, crs: str) -> bool:
    import pyproj

    try:
        return pyproj.CRS(proj_parameter).equals(pyproj.CRS(crs), ignore_axis_order=True)
    except pyproj.exceptions.CRSError:
        return False


def check_step_length(scenario: Scenario) -> None:
    step = scenario["sumo.step_length_s"]
    ratio = scenario["air.dt_s"] / step
    if abs(ratio - round(ratio)) > 1e-9:
        raise InputError("air.dt_s must be a whole number of SUMO steps", file=scenario.source,
                         key="sumo.step_length_s", value=step)
    if ratio > MAX_SUMO_STEPS_PER_AIR_STEP:
        raise InputError(f"air.dt_s is {ratio:,.0f} SUMO steps, more than "
                         f"{MAX_SUMO_STEPS_PER_AIR_STEP:,} (a signal waits for SUMO's step)",
                         file=scenario.source, key="sumo.step_length_s", value=step)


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


@dataclass
class Prepared:
    """What a run computes before it writes anything: its map, its demand and controllers (the
    air run), from the run's one generator."""

    scenario: Scenario
    table: VertiportTable
    air_run: AirRun
    sumo: bool
    gui: bool
    door: object = None  # a DoorSetup (door-to-door trips), else None
    #: the scenario's own mode, before ``sumo=False`` made it "air"
    asked_mode: str = "air"


#: the most air steps a run may take (its time cap over dt): beyond, it would run for days
MAX_STEPS = 10_000_000
#: the most SUMO steps in one air step: SUMO's step cannot be interrupted, so this bounds how
#: long a signal waits
MAX_SUMO_STEPS_PER_AIR_STEP = 10_000


def prepare(scenario: Scenario, *, sumo: bool = True, gui: bool = False) -> Prepared:
    """Everything a run can check before it claims its folder: bad input is refused here,
    with nothing written. ``sumo=False`` flies the air model alone (mode "air")."""
    from atnp_sumo.runs.door import check_door_scenario, is_door_to_door, plan_run

    check_door_scenario(scenario, sumo=sumo)
    asked_mode = scenario["mode"]
    if not sumo:
        scenario = scenario.with_overrides({"mode": "air"}, origin="sumo=False")
    else:
        check_step_length(scenario)
    rng = np.random.default_rng(scenario["seed"])  # the run's one generator
    table = build_map(scenario, rng)
    if sumo:
        from atnp_sumo.sumo.mapfiles import attach_road_positions

        if table.region.net_file is not None:
            check_user_network(table.region)
        table = attach_road_positions(table)
    door = None
    if is_door_to_door(scenario):
        door = plan_run(scenario, table, rng)  # from the generator, after the map
        air_run = AirRun(scenario, table, rng, demand=door.demand, passenger_ids=door.plan.ids,
                         cap_s=door.cap_s)
    else:
        air_run = AirRun(scenario, table, rng, fly=scenario["mode"] != "ground")
    steps = air_run.cap_s / scenario["air.dt_s"]
    if steps > MAX_STEPS:
        raise InputError(f"the run would take {steps:,.0f} steps of air.dt_s (its time cap "
                         f"{air_run.cap_s:,.0f} s), more than {MAX_STEPS:,}: raise air.dt_s or "
                         "the demand, or set demand.time_cap_s", file=scenario.source,
                         key="air.dt_s", value=scenario["air.dt_s"])
    if sumo:  # TraCI refused while LIBSUMO_AS_TRACI is set: say so before any file is made
        from atnp_sumo.sumo.session import resolve_interface

        resolve_interface(scenario["sumo.interface"], gui=gui)
    if sumo and gui:
        from atnp_sumo.sumo.session import check_display

        check_display()
    return Prepared(scenario, table, air_run, sumo, gui, door, asked_mode)


@dataclass
class _Attempt:
    """What the failure path of :func:`execute` needs to know: what is open, whether a step
    was simulated (before that, no summary is possible)."""

    prepared: Prepared
    folder: RunFolder
    started: float
    recorder: AirRecorder | None = None
    noise: object | None = None  # a NoiseRecorder when noise.enabled
    stepped: bool = False


def execute(prepared: Prepared, folder: RunFolder, *, quiet: bool = True,
            notify: Callable[[str], None] = lambda line: None,
            stop: StopRequest | None = None, hide_sumo_warnings: bool = False) -> Execution:
    """Run ``prepared`` into the claimed ``folder`` (:mod:`atnp_sumo.runs.folder`); ``notify``
    receives the warnings a user should see. ``stop.requested`` (set by a signal) ends the run
    after its current step. ``hide_sumo_warnings`` (the command line's ``--quiet``): SUMO's
    warnings (libsumo) stay in ``sumo-console.log``, kept, instead of reaching the terminal.

    ``summary.json`` is written last, once every other file is complete: ``"status":
    "complete"`` or ``"interrupted"``. A run that fails after its first step writes ``"status":
    "failed"`` with the error, then raises it. Before the first step nothing is worth keeping:
    the run removes what it wrote and raises (a stop: :class:`~atnp_sumo.errors.RunStopped`).
    """
    stop = stop or StopRequest()
    attempt = _Attempt(prepared, folder, time.perf_counter())
    try:
        for line in ignored_ground_settings(prepared):
            notify(line)
        _check_stop(stop)
        attempt.recorder = AirRecorder(prepared.air_run, folder.path)
        if prepared.scenario["noise.enabled"] and prepared.air_run.fly:
            from atnp_sumo.runs.noise import NoiseRecorder

            attempt.noise = NoiseRecorder(prepared.air_run, folder.path)
        ground = _write_inputs(prepared, folder.path, notify)
        _check_stop(stop)
        timing = _simulate(attempt, ground, quiet, stop, hide_sumo_warnings)
        if stop.requested and not attempt.stepped:
            raise RunStopped(STOPPED_BEFORE_START)
        return _finish(attempt, ground, timing, stop, notify)
    except Exception as exc:
        stop.requested = True  # a signal from now on changes nothing
        _fail(attempt, exc)
        raise


#: the ground-side settings a run with mode "air" has no use for, with their "off" values
_GROUND_ONLY_SETTINGS = {"ground.background_vehicles_per_hour": 0.0}


def ignored_ground_settings(prepared: Prepared) -> list[str]:
    """The warning (one line, or none) for a run in mode "air" whose scenario asks for ground
    traffic: no ground vehicle runs then, so those settings change nothing. The line names the
    cause: the scenario's own mode "air", or ``sumo=False`` overriding its mode."""
    scenario = prepared.scenario
    if scenario["mode"] != "air":
        return []
    ignored = [f"{key} = {scenario[key]:g}" for key, off in _GROUND_ONLY_SETTINGS.items()
               if scenario[key] != off]
    if not ignored:
        return []
    if prepared.asked_mode != "air":
        cause = (f"sumo=False flies the air model alone, in mode \"air\" instead of the "
                 f"scenario's mode = \"{prepared.asked_mode}\", so no ground traffic runs "
                 "(the background cars need SUMO)")
    else:
        cause = ("mode = \"air\" runs no ground traffic (the background cars need mode "
                 "\"ground\" or \"both\")")
    return [f"warning: {', '.join(ignored)} ignored: {cause}"]


def _write_inputs(prepared: Prepared, out_dir: Path, notify) -> _SumoSide | None:
    """Before the first step: SUMO's inputs and the (not yet started) session, or, without
    SUMO, the vertiport table alone."""
    if prepared.sumo:
        return _prepare_sumo(prepared.scenario, prepared.table, prepared.air_run, out_dir,
                             prepared.gui, notify, prepared.door)
    atomic_write_text(out_dir / VERTIPORTS_CSV, vertiports_csv_text(prepared.table))
    return None


def _simulate(attempt: _Attempt, ground: _SumoSide | None, quiet: bool,
              stop: StopRequest, hide_sumo_warnings: bool = False) -> dict:
    """Step the air model, with SUMO or alone, until done or stopped; the timing figures. SUMO
    is closed however it ends, and its outputs made whole files of the run."""
    prepared = attempt.prepared
    air_run, scenario, out_dir = prepared.air_run, prepared.scenario, attempt.folder.path
    watch = ground.watch if ground is not None else None
    door_side = ground.door_side if ground is not None else None
    progress = Progress(len(air_run.demand), quiet, air=scenario["mode"] != "ground",
                        ground=watch, door=door_side)

    def on_step(run) -> None:
        attempt.stepped = True
        progress(run)

    session = ground.session if ground is not None else None
    if session is None:
        try:
            timing = fly_alone(air_run, on_step=on_step, should_stop=lambda: stop.requested)
        finally:
            progress.close()
        if ground is not None:  # SUMO's inputs written, SUMO not needed: the replay's end
            _finish_replay_config(ground.sumocfg, out_dir, timing["end_time_s"], None)
        return timing
    from atnp_sumo.sumo.cosim import co_simulate

    try:
        # SUMO's warnings beside the line, not in it, from its loading on; the capture file
        # in the run folder keeps SUMO's last words should the process die mid-step. Hidden
        # warnings (--quiet): in that file alone (kept), SUMO's errors still on the terminal
        sink = without_warnings(progress.message) if hide_sumo_warnings else progress.message
        session.capture_console(sink, out_dir / CAPTURE_FILE, keep=hide_sumo_warnings)
        session.start()
        timing = co_simulate(session, air_run, mirror=scenario["sumo.mirror_pois"],
                             on_step=on_step, should_stop=lambda: stop.requested,
                             ground_done=door_side.done if door_side else watch,
                             door=door_side)
    except BaseException:
        session.close()
        with contextlib.suppress(Exception):  # the first error is the one to report
            _normalise_sumo_outputs(out_dir)
        raise
    finally:
        progress.close()
    session.close()
    _check_sumo_outputs(out_dir, prepared.scenario.name)
    _normalise_sumo_outputs(out_dir)
    _finish_replay_config(session.sumocfg, out_dir, timing["end_time_s"], ground.door_side)
    return timing


def _finish(attempt: _Attempt, ground: _SumoSide | None, timing: dict, stop: StopRequest,
            notify) -> Execution:
    """After the last step: the summary's blocks, the air files completed, the comparison
    figure, and ``summary.json`` last."""
    prepared, folder = attempt.prepared, attempt.folder
    scenario, table, air_run, out_dir = (prepared.scenario, prepared.table, prepared.air_run,
                                         folder.path)
    mode, interrupted = scenario["mode"], stop.requested
    extra = {"mode": mode}
    if timing:
        timing["phases_s"] = {k: round(v, 6) for k, v in air_run.phase_s.items()}
        extra["timing_s"] = timing
    if not prepared.sumo:
        extra["sumo"] = False
    extra["sumo_started"] = ground is not None and ground.session is not None
    if ground is not None and ground.door_side is not None:
        extra["door_to_door"] = _finish_door(prepared, ground, out_dir, timing, stop, notify)
    elif ground is not None and ground.counts is not None:
        watch = ground.watch
        order = {pid: i for i, pid in enumerate(air_run.passenger_ids)}
        stranded = sorted(watch.stranded, key=order.__getitem__)
        extra["ground"] = ground_summary(out_dir, table, air_run, ground.counts, stranded,
                                         timing, interrupted)
        if stranded:
            notify(f"warning: SUMO gave up on {len(stranded)} passenger(s) no ground taxi "
                   "could reach or deliver (summary: ground.unroutable_passengers)")
    attempt.recorder.finish()
    if attempt.noise is not None:
        extra["noise"] = attempt.noise.finish()
    if mode == "both" and prepared.door is None:  # door to door: plot draws its own
        write_comparison_plot(out_dir, scenario)
    summary = run_summary(air_run, folder.written(), interrupted=interrupted,
                          wall_time_s=time.perf_counter() - attempt.started, extra=extra)
    summary = write_summary_json(out_dir / SUMMARY, summary)  # last, as written
    if "ground" in extra and extra["ground"]["sumo_warnings"]:
        notify(f"note: SUMO wrote {extra['ground']['sumo_warnings']} warning(s) to "
               f"{out_dir / SUMO_LOG}")
    return Execution(summary, air_run, prepared.table)


def _fail(attempt: _Attempt, exc: Exception) -> None:
    """The failure path, each step in its own guard so that one failing (a full disk) never
    skips the next; the first error is the one the caller raises."""
    folder = attempt.folder
    if attempt.recorder is not None:
        with contextlib.suppress(Exception):
            attempt.recorder.finish()  # whatever was opened ends valid
    with contextlib.suppress(Exception):
        folder.remove_unfinished_xml()  # what SUMO or a full disk cut short
    if not attempt.stepped:
        with contextlib.suppress(Exception):
            folder.discard()  # nothing was simulated: nothing to keep
    elif not isinstance(exc, RunStopped):
        with contextlib.suppress(Exception):
            write_summary_json(folder.path / SUMMARY, failed_summary(
                attempt.prepared.scenario, folder.written(), exc,
                wall_time_s=time.perf_counter() - attempt.started))


#: the XML files SUMO and its tools write into a run's folder
SUMO_XML_OUTPUTS = (GROUND_TRIPINFO, GROUND_FCD, "ground-persons-fcd.xml", "background.trips.xml",
                    "background.rou.xml", "background.rou.alt.xml", "ground-taxi-tripinfo.xml")


def _check_sumo_outputs(out_dir: Path, scenario_name: str) -> None:
    """SUMO does not report a write it could not make (a full disk, a file-size limit): its
    XML outputs (ours, and those a user's SUMO option asked for) are checked whole once it is
    closed, and one cut short fails the run."""
    from atnp_sumo.files import WriteError, manifest_for
    from atnp_sumo.output.xmlutil import is_well_formed
    from atnp_sumo.runs.folder import RUN_FILES

    manifest = manifest_for(out_dir / SUMMARY)
    recorded = manifest.names if manifest is not None else set()
    ours = set(RUN_FILES) | {f"{scenario_name}.sumocfg"}
    sumo_written = set(SUMO_XML_OUTPUTS) | {"ground-statistics.xml"}
    for name in sorted((recorded & sumo_written) | (recorded - ours)):
        path = out_dir / name
        if name.endswith(".xml") and path.is_file() and not is_well_formed(path):
            raise WriteError("was cut short (is the disk full?): SUMO could not finish "
                             "writing it", file=path)


def _normalise_sumo_outputs(out_dir: Path) -> None:
    """SUMO's files without the date and configuration of their header comment (same seed,
    same bytes); see :func:`atnp_sumo.sumo.ground.normalise_sumo_header`."""
    from atnp_sumo.sumo.ground import normalise_sumo_header

    for name in SUMO_XML_OUTPUTS:
        if (out_dir / name).is_file():
            normalise_sumo_header(out_dir / name)


def _finish_replay_config(cfg: Path, out_dir: Path, end_s: float, door_side) -> None:
    """The run's ``.sumocfg`` replays its ground side: to the run's end, and (door to door)
    with the access and egress legs SUMO was fed live, from ``door-legs.rou.xml`` (written
    first: the configuration never names a file that is not there)."""
    from atnp_sumo.sumo.mapfiles import set_replay_end

    routes: tuple[str, ...] = ()
    if door_side is not None:
        from atnp_sumo.runs.door import DOOR_LEGS

        atomic_write_text(out_dir / DOOR_LEGS, door_side.legs_xml())
        routes = (DOOR_LEGS,)
    set_replay_end(cfg, end_s, routes)


def _check_stop(stop: StopRequest) -> None:
    if stop.requested:
        raise RunStopped(STOPPED_BEFORE_START)


def sumo_needed(scenario: Scenario, *, gui: bool = False) -> str | None:
    """Why a co-simulated run starts SUMO, or None when nothing it writes or shows needs SUMO
    running: an air-only run writes its air files itself (the same bytes either way) and the
    run folder's ``.sumocfg`` for replays, so it is stepped alone, without waiting for
    libsumo to load a network it would not use. The POI mirror is seen only in sumo-gui.
    Door-to-door runs always need SUMO (their legs are SUMO's)."""
    if gui:
        return "sumo-gui (--gui)"
    if scenario["mode"] != "air":
        return f"SUMO's ground taxis (mode {scenario['mode']!r})"
    if scenario["sumo.sumocfg"]:
        return "the user's own SUMO configuration (sumo.sumocfg)"
    if scenario["sumo.options"]:
        return "SUMO options of the user's ([sumo] options, --sumo-option)"
    return None


@dataclass
class _SumoSide:
    session: object  # None: SUMO is not needed (sumo_needed), its inputs written all the same
    counts: dict | None  # the ground fleet's counts (None: no ground taxis)
    watch: object | None
    door_side: object = None  # door to door: the DoorSide
    door_inputs: dict | None = None  # and what write_sumo_inputs counted
    background: list | None = None  # route files of the background traffic
    sumocfg: Path | None = None  # the run folder's configuration


def _background(scenario: Scenario, table: VertiportTable, out_dir: Path, end_s: float,
                roads=None) -> list[str]:
    if scenario["ground.background_vehicles_per_hour"] <= 0:
        return []
    from atnp_sumo.maps.roads import network_path
    from atnp_sumo.sumo.background import write_background_traffic

    return [write_background_traffic(
        out_dir, network_path(table.region), table.population,
        vehicles_per_hour=scenario["ground.background_vehicles_per_hour"],
        end_s=end_s, seed=scenario["seed"], graph=roads).name]


def _prepare_door_sumo(scenario: Scenario, table: VertiportTable, air_run: AirRun,
                       out_dir: Path, gui: bool, notify, door) -> _SumoSide:
    """Door to door: the fleets, the alternatives, the background, the map files, the
    ``.sumocfg`` and the (not yet started) session; the DoorSide that drives the legs."""
    from atnp_sumo.runs.door import write_sumo_inputs
    from atnp_sumo.sumo.config import claim_sumo_outputs
    from atnp_sumo.sumo.doorside import DOOR_SUMO_OPTIONS, DoorSide
    from atnp_sumo.sumo.ground import ground_sumo_options
    from atnp_sumo.sumo.mapfiles import write_map_files
    from atnp_sumo.sumo.session import SumoSession

    plan = door.plan
    files, inputs = write_sumo_inputs(out_dir, scenario, table, plan)
    unreachable = int((~plan.reachable).sum())
    if unreachable:
        notify(f"warning: {unreachable} traveller(s) can reach no vertiport pair by road; "
               "they get no air trip (summary: door_to_door.unreachable_passengers)")
    background = []
    if scenario["ground.background_vehicles_per_hour"] > 0:
        from atnp_sumo.maps.roads import network_path
        from atnp_sumo.sumo.background import write_background_trips
        from atnp_sumo.sumo.roadgraph import RoadGraph

        background = [write_background_trips(
            out_dir, RoadGraph.from_net(network_path(table.region)), table.population,
            vehicles_per_hour=scenario["ground.background_vehicles_per_hour"],
            end_s=air_run.cap_s, rng=door.rng).name]
    sumo_options = {"route-files": ",".join(files + background), **ground_sumo_options(
        tripinfo=out_dir / GROUND_TRIPINFO, dispatch=scenario["ground.dispatch"],
        seed=scenario["seed"], message_log=out_dir / SUMO_LOG,
        fcd=out_dir / GROUND_FCD if scenario["output.ground_fcd"] else None,
        fcd_period_s=scenario["air.dt_s"]), **DOOR_SUMO_OPTIONS}
    sumo_options.update(_user_sumo_options(scenario, sumo_options))
    claim_sumo_outputs(sumo_options, out_dir)  # recorded as the run's before SUMO writes them
    map_files = write_map_files(table, scenario, out_dir, sumo_options, absolute_net=True)
    sumocfg = next(p for p in map_files if p.suffix == ".sumocfg")
    session = SumoSession(sumocfg, gui=gui, step_length_s=scenario["sumo.step_length_s"],
                          interface=scenario["sumo.interface"])
    side = DoorSide(plan, table, air_run, alternatives=inputs["alternatives"])
    return _SumoSide(session, None, side, door_side=side, door_inputs=inputs,
                     background=background)


def _finish_door(prepared: Prepared, ground: _SumoSide, out_dir: Path, timing: dict,
                 stop: StopRequest, notify) -> dict:
    """After the co-simulation: size the ground taxis if asked, write door-trips.csv and
    the itineraries; the door_to_door block."""
    from atnp_sumo.runs.door import (
        backlog_warnings,
        door_taxi_wait_share,
        size_ground_taxis,
        write_door_outputs,
    )

    scenario, table, air_run = prepared.scenario, prepared.table, prepared.air_run
    plan, side = prepared.door.plan, ground.door_side
    _normalise_sumo_outputs(out_dir)
    extra = {"taxi_fleet": ground.door_inputs["alt_taxis"], "taxi_fleet_sized": False,
             "no_road_between_doors": len(ground.door_inputs["no_road"])}
    if scenario["ground.taxis"] == "auto" and not stop.requested:
        from atnp_sumo.runs.door import TAXI_TRIPINFO, door_columns

        # the target: the mean vertiport wait as door-trips.csv gives it (from SUMO's arrival)
        waits = door_columns(out_dir, plan, table, air_run, side,
                             out_dir / TAXI_TRIPINFO)["vertiport_wait_s"]
        wait = float(np.nanmean(waits)) if np.isfinite(waits).any() else None
        notify("sizing the ground-taxi fleet (ground.taxis = auto) by re-running SUMO ...")
        extra.update(size_ground_taxis(out_dir, scenario, table, plan, wait,
                                       ground.background or [], air_run.cap_s,
                                       ground.door_inputs["drivable"],
                                       should_stop=lambda: stop.requested))
        _normalise_sumo_outputs(out_dir)
    extra["stranded_alternatives"] = sum(1 for p in side.stranded if p.endswith((".car",
                                                                                 ".taxi")))
    legs_stranded = len(side.stranded) - extra["stranded_alternatives"]
    if legs_stranded or side.unroutable:
        notify(f"warning: SUMO stranded {legs_stranded} and could not route "
               f"{len(side.unroutable)} door-to-door leg(s) (summary: door_to_door)")
    if extra["stranded_alternatives"]:
        notify(f"warning: SUMO stranded {extra['stranded_alternatives']} car or taxi "
               "alternative(s) (summary: door_to_door.stranded_alternatives)")
    block = write_door_outputs(out_dir, plan, table, air_run, side, extra)
    block["end_time_s"] = float(timing.get("end_time_s", 0.0)) if timing else 0.0
    share = (door_taxi_wait_share(out_dir / GROUND_TRIPINFO, block["end_time_s"])[0]
             if scenario["door.ride"] == "taxi" else None)
    for line in backlog_warnings(block, scenario, share):
        notify(line)
    return block


def _prepare_sumo(scenario: Scenario, table: VertiportTable, air_run: AirRun, out_dir: Path,
                  gui: bool, notify, door=None) -> _SumoSide:
    """The ground routes, the map files and the ``.sumocfg`` of a co-simulated run, and its
    (not yet started) SUMO session."""
    from atnp_sumo.sumo.config import claim_sumo_outputs
    from atnp_sumo.sumo.ground import GroundWatch, ground_sumo_options, write_ground_routes
    from atnp_sumo.sumo.mapfiles import write_map_files
    from atnp_sumo.sumo.session import SumoSession

    if door is not None:
        return _prepare_door_sumo(scenario, table, air_run, out_dir, gui, notify, door)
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
            dropoff_duration_s=scenario["ground.dropoff_duration_s"],
            # beside a user's scenario, a group of their own: their taxis never take our
            # passengers, ours never take their riders
            line=USER_SCENARIO_TAXI_LINE if scenario["sumo.sumocfg"] else "taxi")
        if ground_counts["unroutable"]:
            notify(f"warning: {len(ground_counts['unroutable'])} passenger(s) cannot travel by "
                   "road between their vertiports (disconnected road network); the ground "
                   "fleet skips them (summary: ground.unroutable_passengers)")
        route_files = [GROUND_ROUTES, *_background(scenario, table, out_dir, air_run.cap_s,
                                                   roads)]
        sumo_options = {"route-files": ",".join(route_files), **ground_sumo_options(
            tripinfo=out_dir / GROUND_TRIPINFO, dispatch=scenario["ground.dispatch"],
            seed=scenario["seed"], message_log=out_dir / SUMO_LOG,
            fcd=out_dir / GROUND_FCD if scenario["output.ground_fcd"] else None,
            fcd_period_s=scenario["air.dt_s"])}
        # a user's own scenario (sumo.sumocfg) may have persons of its own: count ours only
        ground_watch = GroundWatch(ground_counts["depart_s"], ours=frozenset(
            air_run.passenger_ids) if scenario["sumo.sumocfg"] else None)
    sumo_options = {**(sumo_options or {}), **_user_sumo_options(scenario, sumo_options or {})}
    claim_sumo_outputs(sumo_options, out_dir)  # recorded as the run's before SUMO writes them
    map_files = write_map_files(table, scenario, out_dir, sumo_options, absolute_net=True)
    sumocfg = next(p for p in map_files if p.suffix == ".sumocfg")
    session = (SumoSession(sumocfg, gui=gui, step_length_s=scenario["sumo.step_length_s"],
                           interface=scenario["sumo.interface"])
               if sumo_needed(scenario, gui=gui) else None)
    return _SumoSide(session, ground_counts, ground_watch, sumocfg=sumocfg)


def _user_sumo_options(scenario: Scenario, ours: dict) -> dict[str, str]:
    """``[sumo] options`` (and ``--sumo-option``), checked against what the run sets itself
    and the run's own file names (:func:`~atnp_sumo.sumo.config.user_sumo_options`)."""
    from atnp_sumo.runs.folder import RUN_FILES
    from atnp_sumo.sumo.config import user_sumo_options

    return user_sumo_options(scenario["sumo.options"], origin=scenario.source, ours=ours,
                             protected_files=[*RUN_FILES, f"{scenario.name}.sumocfg"])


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
    from atnp_sumo.sumo.ground import TAXI_TYPE, count_warnings

    d = air_run.demand
    straight = np.hypot(table.x[d.destination] - table.x[d.origin],
                        table.y[d.destination] - table.y[d.origin])
    od = dict(zip(air_run.passenger_ids, straight.tolist(), strict=True))
    end = float(timing.get("end_time_s", 0.0)) if timing else 0.0
    path = out_dir / GROUND_TRIPINFO
    theirs = bool(air_run.scenario["sumo.sumocfg"])  # a user's scenario: its own persons, taxis
    metrics = tripinfo_metrics(
        path, sim_time_s=end, od_distance_m=od,
        taxi_types=(TAXI_TYPE,) if theirs else None,
        person_ids=frozenset(air_run.passenger_ids) if theirs else None) if path.is_file() else {}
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
