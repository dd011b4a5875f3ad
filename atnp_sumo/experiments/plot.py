"""Figures of one finished run, drawn from its output folder.

    python -m atnp_sumo.plot RUN_DIR [--output-dir DIR] [--time SECONDS] [--scenario DIR]
        [--no-replay]
    python -m atnp_sumo.plot RUN_DIR --animate [--output-dir DIR] [--fps N]
        [--frame-step SECONDS] [--begin SECONDS] [--end SECONDS] [--format mp4|gif] [--dpi N]

``RUN_DIR`` is the folder ``python -m atnp_sumo.run SCENARIO --output-dir RUN_DIR`` wrote. The
PNGs go to ``RUN_DIR/plots/`` (or ``--output-dir``), one line printed per file:

* ``tracks.png``: the paper's map figure. The region (land, water, population, roads) in grey,
  vertiports as red dots, each airborne agent's positions over the 60 s up to the moment shown
  as blue dots (its position then larger, with an arrow along its heading), the agents standing
  at vertiports then in green, and every flight of the run faintly underneath.
* ``density.png``: the paper's density-grid figure. The predicted density of the busiest flight
  level at that moment, 1, 10 and 20 steps ahead, as the density flight-level policy models it
  (:func:`atnp_sumo.control.density.density_grids`), in expected agents per km².
* ``comparison.png``: air against ground taxis, wait and door-to-door distributions (as the run
  itself draws it), when the run had both (``--mode both``).
* ``timeline.png``: passengers waiting, riding and delivered over time (and SUMO's ground
  deliveries), and the agents airborne per flight level.
* ``noise-map.png``: with ``noise.enabled``, the population and the run's Lden per cell from
  ``noise-exposure.csv``, the cells at 55 dB or more outlined, the vertiports in red.

The moment shown is ``--time`` (snapped to the nearest step of the flight record), by default
the step with the most agents airborne.

Replay: the flight record (``air-fcd.xml``) holds where the airborne agents are but not where
they are going, which the density prediction needs. The air model is pure numpy driven by the
run's one seeded generator, so this command rebuilds the run from ``summary.json`` (the scenario
folder it names, every resolved setting of the run applied, the same seed), steps it without
SUMO up to the moment shown, and checks after every step that its airborne agents are those of
the flight record at the same places (to the record's 0.01 m) and flight levels. A replay that
leaves the record (the code or the region's data changed since the run) is an error;
``--no-replay`` skips it: then there is no ``density.png`` and ``tracks.png`` marks in green
only the agents whose flight ended within the window (at the vertiport nearest its end).

Animation: ``--animate`` writes ``animation.mp4`` and nothing else (no PNGs: it is the slow
one, and the PNGs are a run of the command without it). The air taxis move over the population
and road map in the colours sumo-gui gives their states (an arrow along its heading in the air,
a dot at its vertiport on the ground, ``×n`` where several stand); every LOS and NMAC of
``conflicts.csv`` flashes as a ring where it happened for 30 simulated seconds (and at least two
frames); a box in the corner shows the clock (H:MM:SS of simulated time), the taxis airborne and
the LOS and NMAC counts so far. One frame every ``--frame-step`` simulated seconds (default: the
run, or ``--begin`` to ``--end``, in about 30 s of video, but never less than the air model's
``dt``), ``--fps`` frames a second (default 12). The MP4 is H.264 from the ffmpeg binary the
imageio-ffmpeg package ships (never a system ffmpeg); without one, or with ``--format gif``, a
GIF is written through Pillow instead, and a note says so. It needs ``air-fcd.xml`` and
``air-states.csv``: a ground-only run, or a folder from before ``air-states.csv`` existed, is an
error; a run without ``conflicts.csv`` (``output.conflict_log = false``) is animated without
flashes, with a note. ``--time`` is refused with ``--animate``, and the animation's options
without it.

A ground-only run has no flight record, so no tracks or density. Bad input (no such folder, no
``summary.json``, a malformed file, a ``--time`` outside the run, an option out of range) prints
one line ``error: <file or option>: <what>`` on stderr and exits with code 2 before any figure
is drawn; every PNG and the animation are written under a temporary name and renamed, so none is
ever half written, and Ctrl-C or SIGTERM (exit code 130) leaves no temporary file behind.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import xml.etree.ElementTree as ET
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np

from atnp_sumo.config import SCHEMA, Scenario, load_scenario
from atnp_sumo.errors import (
    CommandLineParser,
    FieldError,
    InputError,
    number_field,
    os_error_line,
    text_field,
)
from atnp_sumo.files import recording
from atnp_sumo.output.animation import FORMATS, FPS, VIDEO_S
from atnp_sumo.output.noise import FILE_NAME as NOISE_FILE
from atnp_sumo.runs.airrun import FCD, PASSENGERS, SUMMARY
from atnp_sumo.runs.airrun import TRIPINFO as AIR_TRIPINFO
from atnp_sumo.runs.door import DOOR_TRIPS
from atnp_sumo.runs.pipeline import GROUND_TRIPINFO
from atnp_sumo.runs.pipeline import VERTIPORTS_CSV as VERTIPORTS

WINDOW_S = 60.0  # [s] the paper's track window
DENSITY_STEPS = (1, 10, 20)  # lookahead samples of the paper's density figure
# [m] finer than the controller's 500 m cell, so a 1-step blob (sigma ~ 540 m) looks round
DENSITY_CELL_M = 200.0
DENSITY_PAD_M = 5000.0  # [m] around the vertiports, as density_grids' default extent
VIEW_PAD_M = 3000.0  # [m] around the vertiports and flights on the track map
FCD_PRECISION_M = 0.005  # [m] x and y are written with two decimals
PROJECT_DIR = Path(__file__).resolve().parents[2]


# ----------------------------------------------------------------------------------------------
# Reading the run folder


@contextmanager
def reading(path: Path):
    """Turn what a malformed or unreadable file raises into an InputError naming it: bad XML,
    an unreadable or non-UTF-8 file, and a field that is missing or not a number (read with
    :func:`~atnp_sumo.errors.number_field` / :func:`~atnp_sumo.errors.text_field`). Anything
    else is a bug of ours and is not dressed up as the file's fault."""
    try:
        yield
    except ET.ParseError as exc:
        raise InputError(f"not well-formed XML ({exc})", file=path) from None
    except OSError as exc:
        raise InputError(f"cannot read ({exc.strerror or exc})", file=path) from None
    except UnicodeDecodeError:
        raise InputError("not a UTF-8 text file", file=path) from None
    except FieldError as exc:
        raise InputError(str(exc), file=path) from None


@dataclass(frozen=True)
class RunFolder:
    directory: Path
    summary: dict
    scenario: Scenario  # the run's scenario, every setting as the run resolved it

    def path(self, name: str) -> Path:
        return self.directory / name

    @property
    def label(self) -> str:
        s = self.scenario
        return f"{s.name} run '{self.directory.name}', seed {s['seed']}"


def load_summary(run_dir: Path) -> dict:
    if not run_dir.is_dir():
        raise InputError("run folder not found", file=run_dir)
    path = run_dir / SUMMARY
    if not path.is_file():
        raise InputError("not found (RUN_DIR must be an output folder of python -m "
                         "atnp_sumo.run)", file=path)
    with reading(path):
        try:
            summary = json.loads(path.read_text(encoding="utf-8"))
        except json.JSONDecodeError as exc:
            raise InputError(f"not valid JSON ({exc})", file=path) from None
    if not isinstance(summary, dict):
        raise InputError("not a run summary (expected a JSON object)", file=path)
    for key, kind in (("scenario", str), ("seed", int), ("config", dict)):
        if not isinstance(summary.get(key), kind):
            raise InputError(f"missing or not a {kind.__name__}", file=path, key=key,
                             value=summary.get(key))
    return summary


def locate_scenario(recorded: str, summary_path: Path) -> Path:
    """The scenario folder a summary names: the run records it as given on its command line,
    so a relative one is tried from here and from the project folder."""
    path = Path(recorded)
    candidates = [path] if path.is_absolute() else [Path.cwd() / path, PROJECT_DIR / path]
    for candidate in candidates:
        if (candidate / "scenario.toml").is_file():
            return candidate
    raise InputError(f"the run's scenario folder {recorded!r} is not found from here or from "
                     f"{PROJECT_DIR} (pass --scenario DIR)", file=summary_path)


def run_scenario(summary: dict, summary_path: Path, directory: Path) -> Scenario:
    """The scenario in ``directory`` with every resolved setting of the run applied."""
    overrides = {}
    for dotted, value in summary["config"].items():
        section, _, key = dotted.rpartition(".")
        spec = SCHEMA.get(section, {}).get(key)
        if value is None and spec is not None and spec.kind is float and spec.allow_inf:
            value = math.inf  # JSON has no infinity: the summary writes it as null
        overrides[dotted] = value
    return load_scenario(directory).with_overrides(overrides, origin=str(summary_path))


def load_run(run_dir: Path, scenario_dir: Path | None = None) -> RunFolder:
    run_dir = Path(run_dir)
    summary = load_summary(run_dir)
    summary_path = run_dir / SUMMARY
    directory = (Path(scenario_dir) if scenario_dir is not None
                 else locate_scenario(summary["scenario"], summary_path))
    return RunFolder(run_dir, summary, run_scenario(summary, summary_path, directory))


@dataclass(frozen=True)
class FlightRecord:
    """``air-fcd.xml`` as arrays: one row per (time step, airborne agent), in file order."""

    times_s: np.ndarray  # (S,) [s] every time step of the file, increasing
    step: np.ndarray  # (N,) index into times_s
    agent: np.ndarray  # (N,) index into ids
    x: np.ndarray  # (N,) [m] region frame (SUMO network coordinates)
    y: np.ndarray  # (N,) [m]
    level: np.ndarray  # (N,) flight level index, from the altitude z
    heading: np.ndarray  # (N,) [rad] counter-clockwise from +x, from SUMO's angle
    ids: list[str]  # vehicle ids in order of first appearance

    def rows_at(self, step: int) -> slice:
        """The rows of time step ``step`` (rows are in file order, so grouped by step)."""
        lo, hi = np.searchsorted(self.step, [step, step + 1])
        return slice(int(lo), int(hi))

    def airborne_per_step(self) -> np.ndarray:
        return np.bincount(self.step, minlength=len(self.times_s))


def read_flight_record(path: Path, *, lowest_level_m: float, level_spacing_m: float,
                       levels: int) -> FlightRecord:
    """Stream an FCD file (iterparse, each time step cleared once read) into arrays."""
    ids: dict[str, int] = {}
    times, step, agent, xs, ys, zs, angles = [], [], [], [], [], [], []
    with reading(path):
        events = ET.iterparse(str(path), events=("start", "end"))
        _, root = next(events)
        if root.tag != "fcd-export":
            raise InputError(f"not an FCD file (root element <{root.tag}>)", file=path)
        for event, element in events:
            if event != "end":
                continue
            if element.tag == "vehicle":
                a = element.attrib
                agent.append(ids.setdefault(text_field(a, "id"), len(ids)))
                step.append(len(times))  # the enclosing time step ends after its vehicles
                xs.append(number_field(a, "x"))
                ys.append(number_field(a, "y"))
                zs.append(number_field(a, "z"))
                angles.append(number_field(a, "angle"))
            elif element.tag == "timestep":
                times.append(number_field(element.attrib, "time"))
                root.clear()  # drop the parsed steps: the file may be large
    times_s = np.asarray(times)
    if np.any(np.diff(times_s) <= 0):
        raise InputError("time steps do not increase", file=path)
    z = np.asarray(zs)
    level = np.rint((z - lowest_level_m) / level_spacing_m).astype(np.int64)
    wrong = (level < 0) | (level >= levels) | (
        np.abs(lowest_level_m + level * level_spacing_m - z) > 0.01)
    if wrong.any():
        raise InputError(f"altitude z = {z[wrong][0]:g} m is none of the run's {levels} flight "
                         f"levels ({lowest_level_m:g} m + k x {level_spacing_m:g} m)", file=path)
    heading = np.angle(np.exp(1j * np.radians(90.0 - np.asarray(angles))))
    return FlightRecord(times_s, np.asarray(step, np.int64), np.asarray(agent, np.int64),
                        np.asarray(xs), np.asarray(ys), level, heading, list(ids))


@dataclass(frozen=True)
class Vertiports:
    ids: list[str]
    x: np.ndarray  # [m]
    y: np.ndarray  # [m]


def read_vertiports(path: Path) -> Vertiports:
    if not path.is_file():
        raise InputError("not found (the run writes it)", file=path)
    with reading(path), path.open(encoding="utf-8", newline="") as f:
        rows = list(csv.DictReader(f))
        ids = [text_field(r, "id") for r in rows]
        x = np.array([number_field(r, "x") for r in rows])
        y = np.array([number_field(r, "y") for r in rows])
    if not ids:
        raise InputError("no vertiports in it", file=path)
    return Vertiports(ids, x, y)


@dataclass(frozen=True)
class PassengerTimes:
    arrival_s: np.ndarray  # [s] at the origin vertiport
    pickup_s: np.ndarray  # [s] nan if never boarded
    dropoff_s: np.ndarray  # [s] nan if never delivered


def read_passengers(path: Path) -> PassengerTimes:
    with reading(path), path.open(encoding="utf-8", newline="") as f:
        rows = list(csv.DictReader(f))
        columns = [np.array([number_field(r, c, blank=math.nan) for r in rows], float)
                   for c in ("arrival_s", "pickup_s", "dropoff_s")]
    return PassengerTimes(*columns)


def ground_delivery_times(path: Path) -> np.ndarray:
    """Sorted times [s] at which SUMO's ground taxis delivered a passenger."""
    from atnp_sumo.output.tripmetrics import delivery_times

    with reading(path):
        return delivery_times(path)


# ----------------------------------------------------------------------------------------------
# The moment shown and the replay up to it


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


# ----------------------------------------------------------------------------------------------
# Figures: each prepared from the inputs first, drawn afterwards


def clock(t_s: float) -> str:
    t = int(round(t_s))
    return f"{t // 3600:d}:{t % 3600 // 60:02d}:{t % 60:02d}"


def flight_segments(record: FlightRecord) -> np.ndarray:
    """``(m, 2, 2)`` [m]: consecutive recorded positions of one agent, one step apart."""
    order = np.lexsort((record.step, record.agent))
    a, s = record.agent[order], record.step[order]
    xy = np.column_stack([record.x[order], record.y[order]])
    joined = (a[1:] == a[:-1]) & (s[1:] == s[:-1] + 1)
    return np.stack([xy[:-1][joined], xy[1:][joined]], axis=1)


def track_view(vertiports: Vertiports, record: FlightRecord, width_m: float,
               height_m: float | None = None) -> tuple:
    """(x0, x1, y0, y1) [m]: the vertiports and the flights, padded, within the region
    (``width_m`` by ``height_m``; a square when ``height_m`` is None)."""
    height_m = width_m if height_m is None else height_m
    x = np.concatenate([vertiports.x, record.x])
    y = np.concatenate([vertiports.y, record.y])
    return (max(0.0, x.min() - VIEW_PAD_M), min(width_m, x.max() + VIEW_PAD_M),
            max(0.0, y.min() - VIEW_PAD_M), min(height_m, y.max() + VIEW_PAD_M))


def landed_from_record(record: FlightRecord, vertiports: Vertiports, step: int,
                       first: int) -> np.ndarray:
    """Vertiport index of each agent whose flight ended in steps ``first..step`` (no replay:
    the vertiport nearest its last recorded position)."""
    upto = record.step <= step
    last = np.full(len(record.ids), -1, np.int64)
    np.maximum.at(last, record.agent[upto], np.flatnonzero(upto))
    ended = last[(last >= 0)]
    ended = ended[(record.step[ended] >= first) & (record.step[ended] < step)]
    d = np.hypot(record.x[ended, None] - vertiports.x[None, :],
                 record.y[ended, None] - vertiports.y[None, :])
    return np.argmin(d, axis=1) if len(ended) else np.empty(0, np.int64)


def tracks_figure(run: RunFolder, record: FlightRecord, vertiports: Vertiports, backdrop,
                  step: int, world=None) -> Callable[[Path], None]:
    from atnp_sumo.output.plots import plot_tracks

    s = run.scenario
    t = float(record.times_s[step])
    dt = s["air.dt_s"]
    first = int(np.searchsorted(record.times_s, t - WINDOW_S - 1e-6))
    window = (record.step >= first) & (record.step <= step)
    now = record.rows_at(step)
    if world is not None:
        grounded = world.fleet.grounded_at[world.fleet.grounded_at >= 0]
        landed_label = "agents on the ground at their vertiport"
    else:
        grounded = landed_from_record(record, vertiports, step, first)
        landed_label = f"landed in the last {WINDOW_S:.0f} s (nearest vertiport)"
    count = np.bincount(grounded, minlength=len(vertiports.ids))
    at = np.flatnonzero(count)
    airborne = now.stop - now.start
    agents = s["air.agents"]
    title = (f"{run.label}: air-taxi tracks at t = {t:g} s ({clock(t)})\n"
             f"{airborne} of {agents} agents airborne; {s['control.assignment']} / "
             f"{s['control.flight_level']} / {s['control.trajectory']}, "
             f"{s['air.flight_levels']} flight level{'s' if s['air.flight_levels'] > 1 else ''}")
    return partial(
        plot_tracks, backdrop=backdrop, title=title, vertiport_x=vertiports.x,
        vertiport_y=vertiports.y, vertiport_ids=vertiports.ids,
        view_m=track_view(vertiports, record, backdrop.region.width_m,
                          backdrop.region.height_m),
        window_s=min(WINDOW_S, t - record.times_s[first]),
        window_xy=np.vstack([record.x[window], record.y[window]]),
        now_xy=np.vstack([record.x[now], record.y[now]]), now_heading=record.heading[now],
        landed_xy=np.vstack([vertiports.x[at], vertiports.y[at]]), landed_count=count[at],
        landed_label=landed_label, history_segments=flight_segments(record),
        step_m=s["air.speed_m_s"] * dt)


def busiest_level(world) -> int | None:
    f = world.fleet
    flying = f.flying
    if not flying.any():
        return None
    return int(np.argmax(np.bincount(f.level[flying], minlength=world.params.flight_levels)))


def density_figure(run: RunFolder, world, vertiports: Vertiports, land_mask,
                   side_m: float) -> Callable[[Path], None] | None:
    from atnp_sumo.control.density import density_grids, predict, step_sigmas
    from atnp_sumo.output.plots import plot_density_panels

    level = busiest_level(world)
    if level is None:
        return None
    s = run.scenario
    dt = s["air.dt_s"]
    steps = max(DENSITY_STEPS)
    sigma0, growth = s["control.level_sigma0_m"], s["control.level_sigma_growth_m_s"]
    extent = (vertiports.x.min() - DENSITY_PAD_M, vertiports.x.max() + DENSITY_PAD_M,
              vertiports.y.min() - DENSITY_PAD_M, vertiports.y.max() + DENSITY_PAD_M)
    grids = density_grids(world, level, steps, DENSITY_CELL_M, extent, sigma0_m=sigma0,
                          sigma_growth_m_per_s=growth)
    sigmas = step_sigmas(steps, dt, sigma0, growth)
    f = world.fleet
    agents = np.flatnonzero(f.flying & (f.level == level))
    prediction = predict(world, agents, steps)
    chosen = [k - 1 for k in DENSITY_STEPS]
    cell_km2 = (DENSITY_CELL_M / 1000.0) ** 2
    panels = grids[chosen] * 1e6  # agents / m^2 -> agents / km^2
    titles = [f"{k} step{'s' if k > 1 else ''} ahead (t + {k * dt:g} s), σ = {sigmas[k - 1]:.0f} m"
              f"\n{panels[i].sum() * cell_km2:.1f} expected agents in view"
              for i, k in enumerate(DENSITY_STEPS)]
    predicted = [prediction.positions[k][prediction.airborne[k]].T for k in chosen]
    title = (f"{run.label}: predicted density of flight level {level} ({len(agents)} agents) at "
             f"t = {world.t:g} s ({clock(world.t)})\neach agent a Gaussian along its greedy path "
             "to its target, spreading with the lookahead; one colour scale per panel")
    return partial(plot_density_panels, grids_per_km2=panels, extent_m=extent,
                   panel_titles=titles, title=title, vertiport_x=vertiports.x,
                   vertiport_y=vertiports.y, agents_xy=np.vstack([f.x[agents], f.y[agents]]),
                   predicted_xy=predicted, land_mask=land_mask, region_side_m=side_m)


def comparison_figure(run: RunFolder) -> Callable[[Path], None]:
    """As :func:`atnp_sumo.runs.pipeline.write_comparison_plot` draws it, into another folder."""
    from atnp_sumo.output.plots import plot_comparison
    from atnp_sumo.output.tripmetrics import ride_times

    series = {}
    for mode, name in (("air", AIR_TRIPINFO), ("ground", GROUND_TRIPINFO)):
        with reading(run.path(name)):
            series[mode] = ride_times(run.path(name))
    s = run.scenario
    return partial(plot_comparison, series=series,
                   title=f"{s.name}: the same passengers by air taxi and by ground taxi "
                         f"(seed {s['seed']})")


def timeline_figure(run: RunFolder, record: FlightRecord | None, step: int | None
                    ) -> Callable[[Path], None]:
    from atnp_sumo.output.plots import plot_timeline

    s = run.scenario
    flew = run.summary.get("air") is not None  # passengers.csv then holds the air taxis' times
    recorded = record is not None
    pax = read_passengers(run.path(PASSENGERS))
    ground = None
    if run.path(GROUND_TRIPINFO).is_file():
        delivered = ground_delivery_times(run.path(GROUND_TRIPINFO))
        ground = (delivered, np.arange(1, len(delivered) + 1))
    end = float(run.summary.get("sim_time_s") or 0.0)
    events = [pax.arrival_s, pax.pickup_s, pax.dropoff_s, [0.0, end]]
    if ground is not None:
        events.append(ground[0])
    times = np.unique(np.concatenate([np.asarray(e, float) for e in events]))
    times = times[np.isfinite(times)]

    def so_far(values):
        return np.searchsorted(np.sort(values[np.isfinite(values)]), times, side="right")

    arrived, boarded, delivered_air = so_far(pax.arrival_s), so_far(pax.pickup_s), so_far(
        pax.dropoff_s)
    air_states = (arrived - boarded, boarded - delivered_air, delivered_air) if flew else None
    if ground is not None:  # start at 0 and hold the count to the end
        ground = (np.concatenate([[0.0], ground[0], [times[-1]]]),
                  np.concatenate([[0], ground[1], [len(ground[0])]]))
    flying_times = flying = None
    if recorded:
        levels = s["air.flight_levels"]
        steps = len(record.times_s)
        counts = np.bincount(record.level * steps + record.step, minlength=levels * steps)
        flying = np.hstack([np.zeros((levels, 1)), counts.reshape(levels, steps)])
        flying_times = np.concatenate([[0.0], record.times_s])
    mark = float(record.times_s[step]) if recorded and step is not None else None
    return partial(plot_timeline, title=f"{run.label}: passengers and aircraft over time",
                   times_s=times, arrived=arrived, air_states=air_states, ground=ground,
                   flying_times_s=flying_times, flying_per_level=flying,
                   fleet_size=s["air.agents"] if recorded else None, mark_s=mark)


def noise_figure(run: RunFolder) -> Callable[[Path], None]:
    """``noise-map.png``: the run's Lden per population cell, beside the population."""
    from atnp_sumo.output.noise import plot_noise_map, read_noise_exposure

    cells = read_noise_exposure(run.path(NOISE_FILE))
    vertiports = read_vertiports(run.path(VERTIPORTS))
    noise = run.summary.get("noise") or {}
    people = noise.get("people_lden_above_55_db")
    title = f"{run.label}: noise exposure" + (
        f", {people:,.0f} people at 55 dB Lden or more" if people is not None else "")
    return partial(plot_noise_map, cells=cells, title=title, vertiport_x=vertiports.x,
                   vertiport_y=vertiports.y)


def region_backdrop(scenario: Scenario):
    """The region, its population grid, land mask and roads (the scenario map's inputs)."""
    from atnp_sumo.maps.land import LandGrid
    from atnp_sumo.maps.regions import load_region
    from atnp_sumo.maps.roads import network_path
    from atnp_sumo.maps.vertiport_map import LAND_FILE, load_population
    from atnp_sumo.output.plots import Backdrop
    from atnp_sumo.sumo.roadgraph import RoadGraph

    region = load_region(scenario.region, scenario.networks_dir)
    land_path = region.directory / LAND_FILE
    land = LandGrid.load(land_path).mask if land_path.is_file() else None
    roads = RoadGraph.from_net(network_path(region))
    return Backdrop(region, load_population(scenario, region), roads.edge_shapes,
                    roads.edge_type, land, np.char.startswith(roads.edge_id.astype(str), "x_"))


def prepare_figures(run: RunFolder, *, time_s: float | None, replay: bool
                    ) -> tuple[list[tuple[str, Callable[[Path], None]]], list[str]]:
    """Read and check everything, replay the run if asked: ``([(file name, draw(path))],
    notes)``. Raises InputError before anything is drawn."""
    s = run.scenario
    figures, notes = [], []
    fcd_path = run.path(FCD)
    record = step = None
    if fcd_path.is_file():
        record = read_flight_record(fcd_path, lowest_level_m=s["air.lowest_level_m"],
                                    level_spacing_m=s["air.level_spacing_m"],
                                    levels=s["air.flight_levels"])
        if len(record.times_s) == 0:
            notes.append(f"{fcd_path} holds no time step: no tracks.png or density.png")
            record = None
    else:
        why = ("a ground-only run" if s["mode"] == "ground"
               else "output.fcd was off" if not s["output.fcd"] else "missing")
        notes.append(f"no {FCD} ({why}): no tracks.png or density.png")
    door = s["demand.trips"] == "door-to-door"
    if door and replay:
        replay = False  # SUMO fed the air demand: the air model alone cannot replay it
        notes.append("door to door: the air demand came from SUMO during the run, so the air "
                     "model cannot be replayed alone: no density.png")
    if record is not None:
        step = choose_step(record, time_s, s["air.dt_s"])
        vertiports = read_vertiports(run.path(VERTIPORTS))
        world = replay_world(s, record, step, fcd_path=fcd_path) if replay else None
        backdrop = region_backdrop(s)
        figures.append(("tracks.png", tracks_figure(run, record, vertiports, backdrop, step,
                                                    world)))
        if world is not None:
            density = density_figure(run, world, vertiports, backdrop.land_mask,
                                     backdrop.region.side_m)
            if density is None:
                notes.append(f"no agent airborne at t = {record.times_s[step]:g} s: no "
                             "density.png (pick another --time)")
            else:
                figures.append(("density.png", density))
        elif not door:
            notes.append("--no-replay: no density.png")
    if door:
        notes.append("door to door: no comparison.png (door-legs.png compares the modes)")
    elif run.path(AIR_TRIPINFO).is_file() and run.path(GROUND_TRIPINFO).is_file():
        figures.append(("comparison.png", comparison_figure(run)))
    else:
        notes.append(f"comparison.png needs both {AIR_TRIPINFO} and {GROUND_TRIPINFO} "
                     "(a --mode both run)")
    if run.path(PASSENGERS).is_file():
        figures.append(("timeline.png", timeline_figure(run, record, step)))
    else:
        notes.append(f"no {PASSENGERS}: no timeline.png")
    operations = any(s[f"vertiports.{k}"] for k in ("pads", "stands", "landing_s", "takeoff_s",
                                                     "board_s", "alight_s")) \
        or s["air.battery_kwh"] > 0 or s["demand.profile"] != "constant"
    if operations:
        more, why = operations_figures(run)
        figures += more
        notes += why
    if run.path(NOISE_FILE).is_file():
        figures.append(("noise-map.png", noise_figure(run)))
    elif s["noise.enabled"]:
        notes.append(f"no {NOISE_FILE}: no noise-map.png")
    if run.path(DOOR_TRIPS).is_file():
        figures += door_figures(run)
    elif door:
        notes.append(f"no {DOOR_TRIPS}: no door-to-door figures")
    return figures, notes


# ----------------------------------------------------------------------------------------------
# The animation


ANIMATION_EDGE_M = 500.0  # [m] beyond a flight that leaves the region square


def animation_view(vertiports: Vertiports, x: np.ndarray, y: np.ndarray,
                   width_m: float, height_m: float | None = None) -> tuple:
    """(x0, x1, y0, y1) [m]: the vertiports and every recorded position ``x, y``, padded as
    the track map is within the region (``width_m`` by ``height_m``; a square when
    ``height_m`` is None), and a flight that leaves the region kept in view."""
    height_m = width_m if height_m is None else height_m
    view = []
    for values, extent in ((np.concatenate([vertiports.x, x]), width_m),
                           (np.concatenate([vertiports.y, y]), height_m)):
        lo, hi = float(values.min()), float(values.max())
        view += [min(max(0.0, lo - VIEW_PAD_M), lo - ANIMATION_EDGE_M),
                 max(min(extent, hi + VIEW_PAD_M), hi + ANIMATION_EDGE_M)]
    return tuple(view)


def prepare_animation(run: RunFolder, *, fps: int, frame_step_s: float | None,
                      begin_s: float | None, end_s: float | None, fmt: str | None,
                      dpi: int | None) -> tuple[str, Callable[[Path], object], list[str]]:
    """Read and check what the animation needs: ``(file name, draw(path), notes)``; ``draw``
    returns the :class:`~atnp_sumo.output.animation.Animation` and can be called once (it plays
    the run forward). Raises InputError before anything is drawn."""
    from atnp_sumo.output import animation
    from atnp_sumo.output.airstates import FILE_NAME as AIR_STATES
    from atnp_sumo.output.airstates import AirPlayback, TrackError
    from atnp_sumo.output.events import FILE_NAME as CONFLICTS
    from atnp_sumo.output.events import read_conflict_log

    s = run.scenario
    notes = []
    fcd_path, states_path = run.path(FCD), run.path(AIR_STATES)
    if s["mode"] == "ground":
        raise InputError("a ground-only run: there is no air fleet to animate", file=run.directory)
    if not fcd_path.is_file():
        why = "output.fcd was off" if not s["output.fcd"] else "not found"
        raise InputError(f"{why}: there is no air fleet to animate", file=fcd_path)
    if not states_path.is_file():
        raise InputError("not found (runs made before air-states.csv existed lack it: run "
                         "again to animate)", file=states_path)
    try:
        playback = AirPlayback(run.directory)
    except TrackError as error:
        raise InputError(str(error)) from None
    if not playback.ids:
        raise InputError("no air taxi in it: there is no air fleet to animate", file=states_path)

    last = playback.end_s
    for flag, value in (("--begin", begin_s), ("--end", end_s)):
        if value is not None and value > last + 1e-9:
            raise InputError(f"after the run's end ({last:g} s)", key=flag, value=value)
    begin = 0.0 if begin_s is None else begin_s
    end = last if end_s is None else end_s
    if end <= begin:
        raise InputError(f"must be after the first frame ({begin:g} s)", key="--end", value=end)
    step = frame_step_s or animation.frame_step(begin, end, fps=fps, dt_s=s["air.dt_s"])
    count = int(math.floor((end - begin) / step + 1e-9)) + 1
    if count > animation.MAX_FRAMES:
        raise InputError(f"{count} frames, more than {animation.MAX_FRAMES}: take a longer "
                         "--frame-step or a shorter --begin/--end window", key="--frame-step",
                         value=step)
    times = animation.frame_times(begin, end, step)

    encounters = caption = None
    conflicts = run.path(CONFLICTS)
    if conflicts.is_file():
        try:
            encounters = read_conflict_log(conflicts)
        except OSError as exc:
            raise InputError(f"cannot read ({exc.strerror or exc})", file=conflicts) from None
        except UnicodeDecodeError:
            raise InputError("not a UTF-8 text file", file=conflicts) from None
        except ValueError as error:  # names the file and the line
            raise InputError(str(error)) from None
        unknown = sorted(set(encounters["kind"].tolist()) - {"los", "nmac"})
        if unknown:
            raise InputError(f"an event of kind {unknown[0]!r} (expected los or nmac)",
                             file=conflicts)
    else:
        why = "output.conflict_log = false" if not s["output.conflict_log"] else "missing"
        caption = f"no {CONFLICTS}: no LOS/NMAC"
        notes.append(f"no {CONFLICTS} ({why}): the animation flashes no LOS or NMAC")

    if fmt in (None, "mp4") and animation.ffmpeg_exe() is None:
        notes.append("no ffmpeg from imageio-ffmpeg (pip install imageio-ffmpeg): writing a "
                     "GIF with Pillow instead of an MP4")
        fmt = "gif"
    fmt = fmt or "mp4"
    notes.append(f"animation: {len(times)} frames, {step:g} simulated s each, {clock(begin)} to "
                 f"{clock(times[-1])}, at {fps} fps ({len(times) / fps:.1f} s of video)")

    vertiports = read_vertiports(run.path(VERTIPORTS))
    backdrop = region_backdrop(s)
    levels = s["air.flight_levels"]
    title = (f"{run.label}: the air fleet\n{len(playback.ids)} air taxis; "
             f"{s['control.assignment']} / {s['control.flight_level']} / "
             f"{s['control.trajectory']}, {levels} flight level{'s' if levels > 1 else ''}")
    scene = animation.Scene(
        backdrop=backdrop, title=title,
        view_m=animation_view(vertiports, *playback.recorded_xy(), backdrop.region.width_m,
                              backdrop.region.height_m),
        vertiport_x=vertiports.x, vertiport_y=vertiports.y, vertiport_ids=vertiports.ids,
        encounters=encounters, caption=caption)
    if fmt == "gif":  # a GIF is held in memory until written: frames x pixels, bounded
        from atnp_sumo.runs.resources import HEADROOM, available_bytes

        width_in, height_in = animation.figure_size(scene.view_m)
        frame_dpi = dpi or animation.DPI["gif"]
        need = len(times) * (width_in * frame_dpi) * (height_in * frame_dpi) * 1.2
        have = available_bytes()
        if need > HEADROOM * have:
            raise InputError(f"{len(times)} GIF frames need about {need / 1e9:,.1f} GB of "
                             f"memory, more than the {have / 1e9:,.1f} GB available: take a "
                             "longer --frame-step, a lower --dpi or --format mp4",
                             key="--frame-step", value=step)
    return f"animation.{fmt}", partial(animation.write_animation, scene=scene,
                                       playback=playback, times_s=times, fps=fps, fmt=fmt,
                                       dpi=dpi), notes


def check_animation_options(args: argparse.Namespace) -> None:
    """The animation's options alone (before the run folder is read)."""
    given = {"--fps": args.fps, "--frame-step": args.frame_step, "--begin": args.begin,
             "--end": args.end, "--format": args.format, "--dpi": args.dpi}
    if not args.animate:
        for flag, value in given.items():
            if value is not None:
                raise InputError("only with --animate", key=flag, value=value)
        return
    if args.time is not None:
        raise InputError("not with --animate (--begin and --end choose its window)",
                         key="--time", value=args.time)
    if args.fps is not None and not 1 <= args.fps <= 120:
        raise InputError("must be 1 to 120 frames per second", key="--fps", value=args.fps)
    if args.frame_step is not None and not (math.isfinite(args.frame_step)
                                            and args.frame_step > 0):
        raise InputError("must be a positive number of simulated seconds", key="--frame-step",
                         value=args.frame_step)
    for flag, value in (("--begin", args.begin), ("--end", args.end)):
        if value is not None and not (math.isfinite(value) and value >= 0):
            raise InputError("must be a finite number of seconds, 0 or more", key=flag,
                             value=value)
    if args.begin is not None and args.end is not None and args.end <= args.begin:
        raise InputError(f"must be after --begin ({args.begin:g} s)", key="--end",
                         value=args.end)
    if args.dpi is not None and not 20 <= args.dpi <= 400:
        raise InputError("must be 20 to 400", key="--dpi", value=args.dpi)


def operations_figures(run: RunFolder) -> tuple[list, list[str]]:
    """pad-occupancy.png (vertiport-events.csv), aircraft-charge.png (air-battery.xml) and
    demand-profile.png (passengers.csv), for runs with vertiport operations."""
    from atnp_sumo.output import plots
    from atnp_sumo.output.operations import BATTERY_FILE, EVENTS_FILE

    s = run.scenario
    figures, notes = [], []
    end_s = float(run.summary.get("sim_time_s") or 0.0)
    events_path = run.path(EVENTS_FILE)
    if events_path.is_file():
        times, occupancy, holding, ids = pad_timeline(events_path, read_vertiports(
            run.path(VERTIPORTS)).ids, end_s)
        figures.append(("pad-occupancy.png", partial(
            plots.plot_pad_occupancy, title=f"{run.label}: aircraft on pads and holding, per "
            "vertiport", times_s=times, occupancy=occupancy, holding=holding,
            vertiport_ids=ids, pads=s["vertiports.pads"], start_hour=s["demand.start_hour"])))
    else:
        notes.append(f"no {EVENTS_FILE} (no vertiport operations): no pad-occupancy.png")
    battery_path = run.path(BATTERY_FILE)
    if battery_path.is_file():
        series = charge_series(battery_path, s["air.battery_kwh"])
        figures.append(("aircraft-charge.png", partial(
            plots.plot_aircraft_charge, title=f"{run.label}: charge of {len(series)} aircraft "
            "(the lowest first)", series=series, reserve=s["air.reserve_fraction"],
            limit=s["air.charge_limit_fraction"])))
    elif s["air.battery_kwh"] > 0:
        notes.append(f"no {BATTERY_FILE} (output.battery is off): no aircraft-charge.png")
    if run.path(PASSENGERS).is_file():
        pax = read_passengers(run.path(PASSENGERS))
        hours = max(1, math.ceil(max(end_s, float(np.nanmax(pax.arrival_s, initial=0))) / 3600))
        edges = np.arange(hours + 1) * 3600.0
        arrivals = np.histogram(pax.arrival_s[np.isfinite(pax.arrival_s)], bins=edges)[0]
        deliveries = np.histogram(pax.dropoff_s[np.isfinite(pax.dropoff_s)], bins=edges)[0]
        expected = None
        try:
            from atnp_sumo.runs.airrun import demand_profile

            profile = demand_profile(s)
            rates = read_vertiport_rates(run.path(VERTIPORTS))
            hourly = np.ones(24) if profile is None else profile
            expected = rates.sum() * hourly[(s["demand.start_hour"] + np.arange(hours)) % 24]
            if s["demand.duration_h"] > 0:
                expected[np.arange(hours) >= s["demand.duration_h"]] = 0.0
        except InputError as error:
            notes.append(f"demand-profile.png without the expected line: {error}")
        figures.append(("demand-profile.png", partial(
            plots.plot_demand_profile, title=f"{run.label}: demand ({s['demand.profile']}) against "
            "deliveries", hour_edges_s=edges, arrivals=arrivals, deliveries=deliveries,
            expected=expected)))
    return figures, notes


def pad_timeline(path: Path, vertiport_ids: list[str], end_s: float):
    """From vertiport-events.csv: times, aircraft on pads ``(m, T)`` and aircraft holding
    ``(m, T)`` after each time (a landing or a move to a pad adds one, a takeoff or a move to a
    stand takes one away)."""
    index = {v: k for k, v in enumerate(vertiport_ids)}
    pad_delta = {"land": 1, "to_pad": 1, "takeoff": -1, "to_stand": -1}
    hold_delta = {"hold_start": 1, "hold_end": -1}
    with reading(path), path.open(encoding="utf-8", newline="") as f:
        rows = [(number_field(r, "time_s"), index[r["vertiport"]], text_field(r, "event"))
                for r in csv.DictReader(f) if text_field(r, "vertiport") in index]
    times = sorted({0.0, end_s, *(t for t, _, _ in rows)})
    slot = {t: k for k, t in enumerate(times)}
    on_pads = np.zeros((len(vertiport_ids), len(times)))
    holding = np.zeros_like(on_pads)
    for t, v, event in rows:
        on_pads[v, slot[t]] += pad_delta.get(event, 0)
        holding[v, slot[t]] += hold_delta.get(event, 0)
    return np.asarray(times), np.cumsum(on_pads, axis=1), np.cumsum(holding, axis=1), \
        vertiport_ids


def charge_series(path: Path, battery_kwh: float, count: int = 5) -> dict[str, tuple]:
    """State of charge (share) over time of ``count`` aircraft from air-battery.xml: the one
    that went lowest, then the first ids."""
    soc: dict[str, list] = {}
    times: list[float] = []
    with reading(path):
        for _, element in ET.iterparse(path, events=("end",)):
            if element.tag == "vehicle":
                soc.setdefault(text_field(element, "id"), []).append(
                    number_field(element, "actualBatteryCapacity") / 1000.0 / battery_kwh)
            elif element.tag == "timestep":
                times.append(number_field(element, "time"))
                element.clear()
    if not soc:
        return {}
    lowest = min(soc, key=lambda k: min(soc[k]))
    chosen = [lowest] + [k for k in soc if k != lowest][: count - 1]
    return {k: (np.asarray(times[: len(soc[k])]), np.asarray(soc[k])) for k in chosen}


def read_vertiport_rates(path: Path) -> np.ndarray:
    with reading(path), path.open(encoding="utf-8", newline="") as f:
        return np.array([number_field(r, "arrival_rate_per_h") for r in csv.DictReader(f)])


def door_figures(run: RunFolder) -> list[tuple[str, Callable[[Path], None]]]:
    """door-time-saved.png, door-legs.png and door-map.png from door-trips.csv."""
    from atnp_sumo.output.plots import plot_door_legs, plot_door_map, plot_door_time_saved
    from atnp_sumo.runs.door import read_door_trips

    trips = read_door_trips(run.path(DOOR_TRIPS))
    if not trips:
        return []
    block = run.summary.get("door_to_door") or {}
    saved = trips["car_total_s"] - trips["total_s"]
    label = f"{run.label}: door to door"
    vertiports = read_vertiports(run.path(VERTIPORTS))
    delivered = np.isfinite(trips["total_s"])

    def mean(values):
        values = values[np.isfinite(values)]
        return float(values.mean()) if len(values) else None

    legs = {k: mean(trips[k][delivered]) for k in ("access_s", "vertiport_wait_s", "flight_s",
                                                   "egress_s")}
    return [
        ("door-time-saved.png", partial(
            plot_door_time_saved, title=f"{label}: time saved by air against the car, per "
            "traveller", straight_m=trips["straight_m"], saved_s=saved,
            access_mode=trips["access_mode"], break_even_m=block.get("break_even_straight_m"))),
        ("door-legs.png", partial(
            plot_door_legs, title=f"{label}: where the time goes ({int(delivered.sum())} "
            "travellers by air)", legs_s=legs, car_s=mean(trips["car_total_s"]),
            taxi_s=mean(trips["taxi_total_s"]), taxi_wait_s=mean(trips["taxi_wait_s"]))),
        ("door-map.png", partial(
            plot_door_map, backdrop=region_backdrop(run.scenario),
            title=f"{label}: origins coloured by the time air saves against the car",
            origin_x=trips["origin_x"],
            origin_y=trips["origin_y"], saved_s=saved, vertiport_x=vertiports.x,
            vertiport_y=vertiports.y, vertiport_ids=vertiports.ids)),
    ]


# ----------------------------------------------------------------------------------------------
# Command line


def get_parser() -> argparse.ArgumentParser:
    p = CommandLineParser(prog="python -m atnp_sumo.plot", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dir", metavar="RUN_DIR", help="output folder of python -m atnp_sumo.run")
    p.add_argument("--output-dir",
                   help="where the PNGs or the animation go (default RUN_DIR/plots)")
    p.add_argument("--time", type=float, metavar="SECONDS",
                   help="simulated time shown by tracks.png and density.png (default: the "
                        "moment with the most agents airborne)")
    p.add_argument("--scenario", metavar="DIR",
                   help="the run's scenario folder, if the one summary.json names is not found")
    p.add_argument("--no-replay", action="store_true",
                   help="do not re-run the air model: no density.png")
    a = p.add_argument_group("animation", "with --animate: animation.mp4 (or .gif) and no PNGs")
    a.add_argument("--animate", action="store_true",
                   help="write the animation of the air fleet instead of the PNGs")
    a.add_argument("--fps", type=int, metavar="N",
                   help=f"frames per second of video (default {FPS})")
    a.add_argument("--frame-step", type=float, metavar="SECONDS",
                   help=f"simulated seconds per frame (default: the window in about "
                        f"{VIDEO_S:g} s of video, at least the air model's dt)")
    a.add_argument("--begin", type=float, metavar="SECONDS",
                   help="simulated time of the first frame (default 0)")
    a.add_argument("--end", type=float, metavar="SECONDS",
                   help="simulated time of the last frame (default: the run's end)")
    a.add_argument("--format", choices=FORMATS,
                   help="mp4 (default; GIF when imageio-ffmpeg's ffmpeg is missing) or gif")
    a.add_argument("--dpi", type=int, metavar="N",
                   help="pixels per inch of the frames, 9.6 in wide (default 100: 960 pixels; "
                        "GIF 72)")
    return p


def main(argv=None) -> int:
    args = get_parser().parse_args(argv)
    from atnp_sumo.files import check_folder_argument, check_output_dir

    try:
        if args.time is not None and not math.isfinite(args.time):
            raise InputError("must be a finite number of seconds", key="--time", value=args.time)
        check_animation_options(args)
        check_folder_argument(args.output_dir)
        run = load_run(Path(args.run_dir), Path(args.scenario) if args.scenario else None)
        if args.animate:
            name, draw, notes = prepare_animation(
                run, fps=args.fps or FPS, frame_step_s=args.frame_step, begin_s=args.begin,
                end_s=args.end, fmt=args.format, dpi=args.dpi)
            figures = [(name, draw)]
        else:
            figures, notes = prepare_figures(run, time_s=args.time, replay=not args.no_replay)
        out_dir = check_output_dir(Path(args.output_dir) if args.output_dir
                                   else run.directory / "plots")
    except InputError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except OSError as err:  # the machine refused a read
        print(f"error: {os_error_line(err)}", file=sys.stderr)
        return 2
    for note in notes:
        print(f"note: {note}", file=sys.stderr)
    # the figures replace only figures this command wrote (the folder's manifest)
    with recording(out_dir, adopt=[name for name, _ in figures], kind="plot"):
        for name, draw in figures:
            path = out_dir / name
            try:
                draw(path)
            except OSError as err:  # the folder filled up or went away meanwhile
                print(f"error: {os_error_line(err, path)}", file=sys.stderr)
                return 2
            except InputError as err:
                print(f"error: {err}", file=sys.stderr)
                return 2
            print(f"wrote {path}")
    return 0

