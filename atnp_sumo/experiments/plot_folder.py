"""Reading a finished run's folder for its figures: the summary and scenario, the flight record
(FCD), the vertiports, the passengers' times; a malformed file is an InputError naming it.
"""

from __future__ import annotations

import csv
import json
import math
import xml.etree.ElementTree as ET
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from atnp_sumo.config import SCHEMA, Scenario, load_scenario
from atnp_sumo.errors import (
    FieldError,
    InputError,
    number_field,
    text_field,
)
from atnp_sumo.runs.airrun import SUMMARY

PROJECT_DIR = Path(__file__).resolve().parents[2]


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


