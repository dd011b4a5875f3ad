"""A finished run played again in SUMO: the ground side from the run folder's own ``.sumocfg``
(SUMO simulates it again, to the same end, as the run did), the air fleet from ``air-fcd.xml``
and ``air-states.csv`` as ``airtaxi`` POIs drawn by :class:`~atnp_sumo.sumo.airview.AirMirror`,
the same drawing as the live ``--gui``, with the run's LOS and NMAC encounters flashed.

SUMO's outputs of a replay never replace the run's: every output file the configuration (or a
``--sumo-option``) names is written as ``replay-<name>``, in the run folder or ``output_dir``.
An air-only run has no configuration: the replay then loads the region's road network and the
run's vertiports on their own.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from atnp_sumo.errors import InputError
from atnp_sumo.files import atomic_write_text, check_output_dir, claim, recording
from atnp_sumo.output.airstates import FILE_NAME as STATES_FILE
from atnp_sumo.output.airstates import AirPlayback, TrackError
from atnp_sumo.output.events import FILE_NAME as CONFLICTS_FILE
from atnp_sumo.output.events import read_conflict_log
from atnp_sumo.output.xmlutil import attr, header
from atnp_sumo.sumo.additional import VERTIPORT_COLOR, VERTIPORT_LAYER, VERTIPORT_TYPE
from atnp_sumo.sumo.airview import AirMirror
from atnp_sumo.sumo.binaries import SumoError
from atnp_sumo.sumo.names import DOOR_LEGS_FILE, REPLAY_PREFIX
from atnp_sumo.sumo.session import SumoSession

FCD_FILE = "air-fcd.xml"
SUMMARY_FILE = "summary.json"
#: sumo options a replay sets itself: its clock, its inputs, its connection
REPLAY_OPTIONS = frozenset({
    "configuration-file", "net-file", "route-files", "additional-files", "begin", "end",
    "step-length", "seed", "random", "remote-port", "num-clients", "save-configuration",
    "quit-on-end", "start", "output-prefix", "device.taxi.dispatch-algorithm",
    "device.taxi.dispatch-period", "device.taxi.idle-algorithm",
})
VIEW = "View #0"
#: how many SUMO steps are simulated in one call before --begin (a stop request is read
#: between two)
UNSEEN_CHUNK = 300


def is_output_file_option(key: str) -> bool:
    """Whether the sumo option ``key`` names files SUMO writes."""
    from atnp_sumo.sumo.config import output_file_options

    return key in output_file_options()


def _replay_names(outputs: Mapping[str, str], out_dir: Path) -> dict[str, str]:
    """Every output file option's value renamed ``out_dir/replay-<name>`` (each of a list's);
    two outputs that would meet under one name are refused."""
    renamed, taken = {}, {}
    for key, value in outputs.items():
        names = []
        for part in (v.strip() for v in value.split(",")):
            if not part:
                continue
            target = out_dir / f"{REPLAY_PREFIX}{Path(part).name}"
            if target in taken:
                raise InputError(f"would write {target.name} as {taken[target]} does",
                                 key=key, value=value)
            taken[target] = key
            names.append(str(target))
        renamed[key] = ",".join(names)
    return renamed


@dataclass
class ReplayResult:
    end_s: float
    steps: int
    taxis: int
    outputs: list[Path] = field(default_factory=list)
    screenshot: Path | None = None
    #: at the screenshot: the view's (xmin, ymin, xmax, ymax) [m] and the taxis drawn
    view: dict | None = None
    interrupted: bool = False
    closed: bool = False  # sumo-gui's window was closed before the end
    door_legs: int = 0  # door-to-door access and egress legs added as the run added them


def find_config(run_dir: Path) -> Path | None:
    """The run's ``<scenario>.sumocfg``: the one its summary lists, else the only one there."""
    listed = []
    with contextlib.suppress(OSError, ValueError, AttributeError, TypeError):
        files = json.loads((run_dir / SUMMARY_FILE).read_text(encoding="utf-8"))["files"]
        listed = [run_dir / f for f in files if isinstance(f, str) and f.endswith(".sumocfg")
                  and f == Path(f).name]
    found = [p for p in listed if p.is_file()] or sorted(run_dir.glob("*.sumocfg"))
    if len(found) > 1:
        raise InputError(f"holds {len(found)} SUMO configurations "
                         f"({', '.join(p.name for p in found)}): which run is it?", file=run_dir)
    return found[0] if found else None


def _config_values(cfg: Path) -> dict[str, str]:
    try:
        root = ET.parse(cfg).getroot()
    except (ET.ParseError, OSError) as exc:
        raise InputError(f"not a readable SUMO configuration ({exc})", file=cfg) from None
    return {option.tag: option.get("value", "") for section in root for option in section}


def _air_only_config(run_dir: Path, work: Path) -> Path:
    """A configuration for an air-only run: the region's network and the run's vertiports."""
    from atnp_sumo.maps.regions import load_region
    from atnp_sumo.maps.roads import network_path

    summary = run_dir / SUMMARY_FILE
    try:
        region_name = json.loads(summary.read_text(encoding="utf-8"))["config"]["region"]
    except (OSError, ValueError, KeyError, TypeError):
        raise InputError("no SUMO configuration, and no summary naming the region to show",
                         file=run_dir) from None
    net = network_path(load_region(str(region_name)))
    if not net.is_file():
        raise InputError(f"the region's road network is missing (python -m atnp_sumo.build "
                         f"{region_name})", file=net)
    import csv

    rows = []
    with contextlib.suppress(OSError), open(run_dir / "vertiports.csv", newline="",
                                            encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    pois = "".join(f'    <poi id={attr(r["id"])} type="{VERTIPORT_TYPE}" '
                   f'color="{VERTIPORT_COLOR}" layer="{VERTIPORT_LAYER}" x="{r["x"]}" '
                   f'y="{r["y"]}"/>\n' for r in rows if {"id", "x", "y"} <= set(r))
    additional = work / "vertiports.add.xml"
    atomic_write_text(additional, header("additional") + pois + "</additional>\n")
    cfg = work / "air-only.sumocfg"
    atomic_write_text(cfg, header("sumoConfiguration") + "    <input>\n"
                      f"        <net-file value={attr(str(net))}/>\n"
                      f"        <additional-files value={attr(str(additional))}/>\n"
                      "    </input>\n</sumoConfiguration>\n")
    return cfg


class _Flashes:
    """The run's encounters in time order, each shown for ``hold_s`` after it happened."""

    def __init__(self, path: Path, hold_s: float):
        self.hold_s = hold_s
        try:
            log = read_conflict_log(path) if path.is_file() else None
        except (OSError, ValueError) as exc:
            raise InputError(str(exc), file=path) from None
        if log is None:
            log = {"time_s": np.empty(0), "kind": np.empty(0, object), "x_m": np.empty(0),
                   "y_m": np.empty(0)}
        keep = np.isfinite(log["x_m"]) & np.isfinite(log["y_m"])
        order = np.argsort(log["time_s"][keep], kind="stable")  # the log is by pair, per step
        self.log = {k: v[keep][order] for k, v in log.items()}
        self._next = 0

    def new(self, t: float) -> slice:
        """The events up to ``t`` not returned before and not already over (the first
        picture after ``--begin`` shows only those of the last ``hold_s``)."""
        times = self.log["time_s"]
        start = max(self._next, int(np.searchsorted(times, t - self.hold_s, side="right")))
        stop = max(int(np.searchsorted(times, t, side="right")), start)
        self._next = stop
        return slice(start, stop)


@dataclass
class _Leg:
    added_s: float  # the SUMO time the run added it at (after that step)
    person: str
    edge: str
    pos: float
    to_edge: str
    to_pos: float
    mode: str
    depart: float


class _DoorLegs:
    """A door-to-door run's access and egress legs (``door-legs.rou.xml``), added again at the
    steps the run added them, by the run's own calls (:func:`~atnp_sumo.sumo.doorside.
    add_leg`): SUMO then makes the same persons and cars in the same order, and its random
    draws, hence the whole ground side, come out as in the run."""

    def __init__(self, path: Path, step_s: float):
        from atnp_sumo.sumo.doorside import CAR, DOOR_LINE, TAXI, WALK

        try:
            root = ET.parse(path).getroot()
        except (ET.ParseError, OSError) as exc:
            raise InputError(f"not a readable route file ({exc})", file=path) from None
        self.legs: list[_Leg] = []
        try:
            for person in root.iter("person"):
                stages = list(person)
                depart = float(person.get("depart"))
                if stages[0].tag == "walk":
                    edges = " ".join(w.get("edges") for w in stages).split()
                    mode, edge, to_edge = WALK, edges[0], edges[-1]
                else:
                    ride = stages[0]
                    mode = TAXI if ride.get("lines") == DOOR_LINE else CAR
                    edge, to_edge = ride.get("from"), ride.get("to")
                self.legs.append(_Leg(
                    math.floor(depart / step_s + 1e-6) * step_s, person.get("id"), edge,
                    float(person.get("departPos")), to_edge, float(stages[-1].get("arrivalPos")),
                    mode, depart))
        except (TypeError, ValueError, IndexError, AttributeError):
            raise InputError("a person without a readable leg (depart, departPos, one walk or "
                             "ride with arrivalPos)", file=path) from None
        self.path = path
        self.next = 0
        self.skipped = 0

    def next_s(self) -> float:
        return self.legs[self.next].added_s if self.next < len(self.legs) else math.inf

    def add_due(self, conn, t: float) -> None:
        from atnp_sumo.sumo.doorside import add_leg

        while self.next < len(self.legs) and self.legs[self.next].added_s <= t + 1e-6:
            leg = self.legs[self.next]
            self.next += 1
            _, reason = add_leg(conn, leg.person, leg.edge, leg.pos, leg.to_edge, leg.to_pos,
                                leg.mode, leg.depart)
            if reason is not None:
                self.skipped += 1


def _door_legs(values: Mapping[str, str], cfg: Path, step_s: float
               ) -> tuple[_DoorLegs | None, list[str]]:
    """The door legs a configuration loads, fed live instead, and the sumo arguments that load
    its other route files (absolute: the command line reads paths from the working folder)."""
    routes = [r.strip() for r in values.get("route-files", "").split(",") if r.strip()]
    rest = [r for r in routes if r != DOOR_LEGS_FILE]
    if len(rest) == len(routes) or not rest or not (cfg.parent / DOOR_LEGS_FILE).is_file():
        return None, []
    return (_DoorLegs(cfg.parent / DOOR_LEGS_FILE, step_s),
            ["--route-files", ",".join(str(cfg.parent / r) for r in rest)])


def check_run_folder(run_dir: Path, *, incomplete: bool = False) -> dict | None:
    """The run's summary, once the folder is one a replay can trust: a summary that says the
    run is complete (``incomplete``: or interrupted, failed, or none at all), a run that
    simulated at least one step, and every file the summary lists still there. Refused with
    one line otherwise."""
    path = run_dir / SUMMARY_FILE
    hint = " (--incomplete replays what it has)"
    if not path.is_file():
        if incomplete:
            return None
        raise InputError(f"no {SUMMARY_FILE}: not a finished run{hint}", file=run_dir)
    try:
        summary = json.loads(path.read_text(encoding="utf-8"))
        if not isinstance(summary, dict):
            raise ValueError("not a JSON object")
    except (OSError, ValueError) as exc:
        raise InputError(f"not a readable summary ({exc})".splitlines()[0], file=path) from None
    status = summary.get("status")
    if status != "complete" and not incomplete:
        raise InputError(f"the run is {status or 'of unknown status'}, not complete{hint}",
                         file=path, key="status", value=status)
    steps = (summary.get("timing_s") or {}).get("air_steps") if isinstance(
        summary.get("timing_s"), dict) else None
    sim_time = summary.get("sim_time_s")
    if steps == 0 or (isinstance(sim_time, int | float) and sim_time <= 0):
        raise InputError("the run never simulated a step: there is nothing to replay",
                         file=path, key="sim_time_s", value=sim_time)
    listed = summary.get("files") if isinstance(summary.get("files"), list) else []
    for name in listed:
        if (isinstance(name, str) and name == Path(name).name and name not in ("", ".", "..")
                and not (run_dir / name).is_file()):
            raise InputError(f"is listed in {SUMMARY_FILE} but missing", file=run_dir / name)
    return summary


def _check_inputs(values: Mapping[str, str], cfg: Path) -> None:
    """Every file the configuration loads is there (one line naming it, not SUMO's)."""
    for key in ("net-file", "route-files", "additional-files"):
        for part in (p.strip() for p in values.get(key, "").split(",")):
            if part and not (cfg.parent / part).is_file():
                raise InputError(f"{key} names {part}, which is missing", file=cfg)


def _claim_outputs(out_dir: Path, written: list[Path], overwrite: bool) -> None:
    """SUMO's outputs of the replay, recorded in the output folder's replay manifest before
    SUMO starts. An earlier replay's outputs are replaced only with ``overwrite``; a file no
    replay wrote is never replaced."""
    from atnp_sumo.files import manifest_for

    manifest = manifest_for(out_dir / "x")
    earlier = [p for p in written if os.path.lexists(p)]
    for path in earlier:
        if path.name not in manifest or not path.is_file() or path.is_symlink():
            raise InputError("already exists and was not written by a replay; it is left as "
                             "it is: move it", file=path)
    if earlier and not overwrite:
        names = ", ".join(p.name for p in earlier[:3]) + (", ..." if len(earlier) > 3 else "")
        raise InputError(f"holds the outputs of an earlier replay ({names}); --overwrite "
                         "replaces them", key="--output-dir", value=str(out_dir))
    for path in earlier:
        path.unlink()
    for path in written:
        claim(path)


def _check_outputs(written: list[Path], *, fail: bool = True) -> None:
    """SUMO does not report a write it could not make (a full disk, a file-size limit): an
    XML output cut short is removed, and (``fail``) the replay fails in one line."""
    from atnp_sumo.files import WriteError
    from atnp_sumo.output.xmlutil import is_well_formed

    cut = [p for p in written if p.suffix == ".xml" and p.is_file() and not is_well_formed(p)]
    for path in cut:
        path.unlink(missing_ok=True)
    if cut and fail:
        raise WriteError("was cut short (is the disk full?): SUMO could not finish writing it; "
                         "removed", file=cut[0])


def replay(run_dir: str | Path, *, gui: bool = True, begin_s: float = 0.0,
           end_s: float | None = None, output_dir: str | Path | None = None,
           sumo_options: Mapping[str, str] | None = None, interface: str = "auto",
           screenshot: str | Path | None = None, window_size: tuple[int, int] = (1200, 900),
           delay_ms: float = 0.0, should_stop: Callable[[], bool] = lambda: False,
           incomplete: bool = False, overwrite: bool = False,
           on_step: Callable[[float, float], None] | None = None,
           on_message: Callable[[str], None] | None = None) -> ReplayResult:
    """Play the run in ``run_dir`` again from 0 to ``end_s`` (default: the run's end), drawing
    the air fleet from ``begin_s`` on; in sumo-gui (``gui``) or plain sumo. ``screenshot``
    (sumo-gui only): a picture of the view at ``end_s``, then the replay ends. Only a complete
    run (``incomplete``: any run folder, :func:`check_run_folder`); the output folder is made
    if needed, and an earlier replay's outputs there are replaced only with ``overwrite``.
    ``on_step(t, end_s)`` is called after every SUMO step (progress), and once with ``t = 0``
    before SUMO loads the run; ``on_message(text)``
    receives what libsumo's SUMO prints meanwhile (its warnings), instead of stderr.
    Raises InputError for a folder that cannot be replayed, SumoError when SUMO fails."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise InputError("no such run folder", file=run_dir)
    if screenshot is not None and not gui:
        raise InputError("a screenshot needs sumo-gui (leave out --headless)", key="--screenshot",
                         value=str(screenshot))
    if not any(run_dir.iterdir()):
        raise InputError("an empty folder: not a run folder", file=run_dir)
    check_run_folder(run_dir, incomplete=incomplete)
    cfg = find_config(run_dir)
    playback = None
    if (run_dir / FCD_FILE).is_file() or (run_dir / STATES_FILE).is_file():
        try:
            playback = AirPlayback(run_dir)
        except TrackError as exc:
            raise InputError(str(exc)) from None
    if cfg is None and playback is None:
        raise InputError(f"neither a SUMO configuration nor an air flight record ({FCD_FILE}): "
                         "not a run folder", file=run_dir)
    out_dir = run_dir if output_dir is None else Path(output_dir)
    if out_dir.exists() and not out_dir.is_dir() or out_dir.is_symlink() and not out_dir.exists():
        raise InputError("not a folder", key="--output-dir", value=str(out_dir))
    with tempfile.TemporaryDirectory(prefix="atnp-replay-") as work, \
            contextlib.ExitStack() as recorded:
        if cfg is None:
            cfg = _air_only_config(run_dir, Path(work))
        values = _config_values(cfg)
        _check_inputs(values, cfg)
        outputs = {k: v for k, v in values.items() if is_output_file_option(k) and v}
        run_end = _run_end(values, run_dir, playback, cfg)
        end = run_end if end_s is None else float(end_s)
        _check_window(begin_s, end, run_end)
        for key, value in (sumo_options or {}).items():
            if key in REPLAY_OPTIONS:
                raise InputError("set by the replay itself", key=f"--sumo-option {key}",
                                 value=value)
            if is_output_file_option(key):
                outputs[key] = value
        extra = {k: v for k, v in (sumo_options or {}).items() if k not in outputs}
        renamed = _replay_names(outputs, out_dir)
        written = [Path(p) for v in renamed.values() for p in v.split(",") if p]
        args = [a for k, v in {**extra, **renamed}.items() for a in (f"--{k}", v)]
        if gui:
            args += ["--window-size", f"{window_size[0]},{window_size[1]}",
                     "--delay", f"{delay_ms:g}"]
        step_s = _step_length(values, cfg)
        door, route_args = _door_legs(values, cfg, step_s)
        check_output_dir(out_dir, "--output-dir")  # the input is good: now it may be made
        recorded.enter_context(recording(out_dir, kind="replay"))
        _claim_outputs(out_dir, written, overwrite)
        session = SumoSession(cfg, gui=gui, step_length_s=step_s,
                              extra_args=(*route_args, *args), interface=interface, end_s=end,
                              output_prefix="")
        try:
            result = _play(session, playback, run_dir, begin_s, end, step_s, screenshot,
                           should_stop, door, on_step or (lambda t, end_s: None), on_message)
        except BaseException:
            session.close()
            with contextlib.suppress(Exception):  # the first error is the one to report
                _check_outputs(written)
            raise
        session.close()
        _check_outputs(written, fail=not result.closed)  # a closed window cuts them itself
    result.outputs = sorted(p for p in written if p.is_file())
    return result


def _summary_end(run_dir: Path) -> float | None:
    with contextlib.suppress(OSError, ValueError, KeyError, TypeError):
        return float(json.loads((run_dir / SUMMARY_FILE).read_text(encoding="utf-8"))
                     ["sim_time_s"])
    return None


def _check_window(begin_s: float, end_s: float, run_end: float) -> None:
    if not (math.isfinite(begin_s) and begin_s >= 0):
        raise InputError("must be a time >= 0 [s]", key="--begin", value=begin_s)
    if not (math.isfinite(end_s) and end_s > begin_s):
        raise InputError(f"must be after --begin ({begin_s:g} s)", key="--end", value=end_s)
    if end_s > run_end + 1e-9:
        raise InputError(f"is after the run's end ({run_end:g} s)", key="--end", value=end_s)


def _step_length(values: Mapping[str, str], cfg: Path) -> float:
    try:
        return float(values.get("step-length", "1"))
    except ValueError:
        raise InputError("step-length is not a number", file=cfg) from None


def _run_end(values: Mapping[str, str], run_dir: Path, playback: AirPlayback | None,
             cfg: Path) -> float:
    """The run's end: its configuration's, or later where the summary or the flight record
    says so (a door-to-door run's configuration keeps a placeholder end)."""
    try:
        configured = float(values.get("end", "nan"))
    except ValueError:
        configured = math.nan
    ends = [v for v in (configured, _summary_end(run_dir),
                        playback.end_s if playback is not None else None)
            if v is not None and math.isfinite(v)]
    if not ends:
        raise InputError("its configuration has no end time", file=cfg)
    return max(ends)


def _play(session: SumoSession, playback: AirPlayback | None, run_dir: Path, begin_s: float,
          end_s: float, step_s: float, screenshot, should_stop,
          door: _DoorLegs | None = None, on_step=lambda t, end_s: None,
          on_message=None) -> ReplayResult:
    from atnp_sumo.sumo.session import _sumo_exceptions

    if on_message is not None:  # from the start: SUMO's load warnings are beside the line too
        session.capture_console(on_message)
    on_step(0.0, end_s)  # SUMO loading the network and the routes takes a while
    conn = session.start()
    if door is not None:
        with session.captured():  # adding a leg may make SUMO warn
            door.add_due(conn, 0.0)
    mirror = flashes = None
    if playback is not None:
        playback.at(0.0)
        mirror = AirMirror(conn, playback.ids, playback.x, playback.y)
        flashes = _Flashes(run_dir / CONFLICTS_FILE, hold_s=30.0)
    n_steps = int(math.floor(end_s / step_s + 1e-9))
    first = max(int(math.ceil(begin_s / step_s - 1e-9)), 1)
    result = ReplayResult(end_s=end_s, steps=0, taxis=len(playback.ids) if playback else 0)
    k = 0
    try:
        while k < first - 1:  # SUMO alone, as fast as it goes, up to --begin
            if should_stop():
                result.interrupted = True
                return result
            target = min(k + UNSEEN_CHUNK, first - 1)
            if door is not None and door.next_s() < math.inf:  # stop where a leg is added
                target = min(target, int(round(door.next_s() / step_s)))
            k = target
            session.step_to(k * step_s)
            if door is not None:
                with session.captured():
                    door.add_due(conn, k * step_s)
            on_step(k * step_s, end_s)
        for k in range(first, n_steps + 1):
            if should_stop():
                result.interrupted = True
                break
            t = k * step_s
            if screenshot is not None and k == n_steps:
                path = Path(screenshot).resolve()
                conn.gui.screenshot(VIEW, str(path))  # taken when the step below is drawn
                result.screenshot = path
                result.view = _view(conn, playback, (k - 1) * step_s)  # what it shows
            session.step_to(t)
            result.steps += 1
            if door is not None:
                with session.captured():
                    door.add_due(conn, t)
            if mirror is not None:
                _draw(mirror, playback, flashes, t)
            on_step(t, end_s)
    except (SumoError, *_sumo_exceptions()) as exc:
        if not (session.gui and screenshot is None and "closed" in str(exc).lower()):
            raise SumoError(f"the replay failed at t = {k * step_s:g} s: {exc}") from None
        result.closed = True  # the window was closed: the replay ends there
        result.end_s = session.reached_s
    if door is not None:
        result.door_legs = door.next - door.skipped
    return result


def _draw(mirror: AirMirror, playback: AirPlayback, flashes: _Flashes, t: float) -> None:
    playback.at(t)
    # every taxi not where it is drawn: the flying, the landed, and (the first picture after
    # --begin) those that flew before it
    moved = np.flatnonzero((playback.x != mirror.x) | (playback.y != mirror.y))
    mirror.update(playback.x, playback.y, playback.state, moved, angle=playback.angle,
                  z=playback.z)
    new = flashes.new(t)
    log = flashes.log
    mirror.flash(t, log["kind"][new], log["x_m"][new], log["y_m"][new], hold_s=flashes.hold_s,
                 times=log["time_s"][new])


def _view(conn, playback: AirPlayback | None, t: float) -> dict:
    (xmin, ymin), (xmax, ymax) = conn.gui.getBoundary(VIEW)
    view = {"boundary": [xmin, ymin, xmax, ymax], "time_s": t, "taxis": []}
    if playback is not None:
        view["taxis"] = [{"id": aid, "x": float(x), "y": float(y), "state": int(s)}
                         for aid, x, y, s in zip(playback.ids, playback.x, playback.y,
                                                 playback.state, strict=True)]
    return view

