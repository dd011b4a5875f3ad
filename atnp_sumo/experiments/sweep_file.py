"""Reading a sweep file: its blocks and axes crossed into runs, each run's settings checked
against the scenario schema and the controller registry, and each run's id (a safe folder
name).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from atnp_sumo.config import SCHEMA, Scenario, load_scenario
from atnp_sumo.errors import InputError, read_toml

RESULTS = "results.csv"
SWEEP_COPY = "sweep.toml"
LOGS = "logs"

#: the most runs one sweep may describe (its grid's product, over all blocks)
MAX_RUNS = 100_000
SWEEP_KEYS = ("scenario", "seeds", "set", "block", "report")

@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep: its id and the scenario keys it sets."""

    run_id: str
    settings: dict[str, Any]

@dataclass
class Sweep:
    source: Path
    scenario: Scenario
    runs: list[RunSpec]
    swept_keys: list[str]  # every key any run sets, in the order the file names them
    report: dict = field(default_factory=dict)


def _is_scenario_key(dotted: str) -> bool:
    section, _, key = dotted.rpartition(".")
    return section in SCHEMA and key in SCHEMA[section]


def _check_key(dotted: str, value: Any, source: Path, where: str) -> None:
    if not _is_scenario_key(dotted):
        raise InputError(f"unknown scenario key in {where} (see docs/scenario.md)", file=source,
                         key=dotted, value=value)


def _block_axes(block: dict, source: Path, where: str) -> list[list[dict[str, Any]]]:
    """A block as a list of axes; each axis a list of ``{key: value}`` choices."""
    axes = []
    for name, value in block.items():
        if isinstance(value, list):
            if not value:
                raise InputError(f"empty axis in {where}", file=source, key=name, value=value)
            if all(isinstance(v, dict) for v in value):  # entries that set several keys
                for entry in value:
                    for key, v in entry.items():
                        _check_key(key, v, source, f"{where} {name}")
                axes.append([dict(entry) for entry in value])
            elif any(isinstance(v, dict | list) for v in value):
                raise InputError(f"an axis is a list of values or a list of tables ({where})",
                                 file=source, key=name, value=value)
            else:
                _check_key(name, value[0], source, where)
                axes.append([{name: v} for v in value])
        elif isinstance(value, dict):
            raise InputError(f"a table is not a value; use a list of tables for an axis "
                             f"({where})", file=source, key=name, value=value)
        else:
            _check_key(name, value, source, where)
            axes.append([{name: value}])
    return axes


def _slug(key: str, value: Any) -> str:
    short = key.rpartition(".")[2]
    text = ("true" if value else "false") if isinstance(value, bool) else f"{value}"
    if isinstance(value, int | float) and not isinstance(value, bool):
        text = f"{short.removesuffix('_s').removesuffix('_m')}{value:g}"
    return re.sub(r"[^A-Za-z0-9.+-]+", "-", text).strip("-")


#: names the sweep itself uses in its folder: no run may be called so
RESERVED_NAMES = frozenset({RESULTS, SWEEP_COPY, LOGS, "plots", "report.md", ".sweep.lock"})
MAX_RUN_ID = 120


def safe_run_id(text: str, settings: dict[str, Any]) -> str:
    """``text`` as a single safe folder name: only ``A-Za-z0-9 . + _ -``, not starting with a
    dot or a dash (so never ``.``, ``..`` or hidden), not a name the sweep uses, at most
    MAX_RUN_ID characters (longer ids keep their start and gain a hash of the settings)."""
    name = re.sub(r"[^A-Za-z0-9.+_-]+", "-", text).lstrip(".-") or "run"
    digest = hashlib.sha1(json.dumps(settings, sort_keys=True, default=str).encode()).hexdigest()
    if len(name) > MAX_RUN_ID:
        name = f"{name[:MAX_RUN_ID - 9]}_{digest[:8]}"
    if name.lower() in {n.lower() for n in RESERVED_NAMES}:
        name = f"run_{name}"
    return name


def _run_ids(settings_list: list[dict[str, Any]], fixed: dict[str, Any],
             axes: list[str]) -> list[str]:
    """Readable ids from the keys the file makes axes (always, even with one value: cutting
    ``--seeds`` or an axis must not rename the runs already done) and the keys that vary
    between blocks; a short hash where two runs differ only in keys some leave out."""
    varying = []
    for settings in settings_list:
        for key, value in settings.items():
            if key not in varying and (key not in fixed or fixed[key] != value):
                varying.append(key)
    varying = [k for k in varying if k in axes
               or len({json.dumps(s.get(k), sort_keys=True) for s in settings_list}) > 1]
    ids = [safe_run_id("_".join(_slug(k, s[k]) for k in varying if k in s), s)
           for s in settings_list]
    # compared without case: "A" and "a" are one folder on macOS's and Windows' file systems
    seen: dict[str, int] = {}
    for run_id in ids:
        seen[run_id.lower()] = seen.get(run_id.lower(), 0) + 1
    for i, settings in enumerate(settings_list):
        if seen[ids[i].lower()] > 1:
            digest = hashlib.sha1(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:6]
            ids[i] = f"{ids[i]}_{digest}"
    return ids


def _read_sweep_file(source: Path, seeds: int | None):
    """The sweep file's top level, checked: ``(base scenario, seed list or None, [set],
    [[block]]s, [report])``."""
    if not source.is_file():
        raise InputError("sweep file not found", file=source)
    data = read_toml(source)
    for name, value in data.items():
        if name not in SWEEP_KEYS:
            raise InputError(f"unknown key (expected one of {', '.join(SWEEP_KEYS)})",
                             file=source, key=name, value=value)
    if "scenario" not in data or not isinstance(data["scenario"], str):
        raise InputError("missing or not a path", file=source, key="scenario",
                         value=data.get("scenario"))
    scenario_dir = (source.parent / data["scenario"]).resolve()
    try:
        base = load_scenario(scenario_dir)
    except InputError as err:
        raise InputError(f"cannot load the base scenario ({err})", file=source, key="scenario",
                         value=data["scenario"]) from None
    seed_list = data.get("seeds")
    if seeds is not None:
        if not 1 <= seeds <= MAX_RUNS:  # before the list is made
            raise InputError(f"must be 1 to {MAX_RUNS:,} (the most runs a sweep may have)",
                             key="--seeds", value=seeds)
        seed_list = list(range(1, seeds + 1))
    if seed_list is not None and (not isinstance(seed_list, list) or not seed_list or not all(
            isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seed_list)):
        raise InputError("must be a list of seeds (whole numbers >= 0)", file=source,
                         key="seeds", value=seed_list)
    fixed = data.get("set", {})
    if not isinstance(fixed, dict):
        raise InputError("must be a table", file=source, key="set", value=fixed)
    for key, value in fixed.items():
        _check_key(key, value, source, "[set]")
    blocks = data.get("block", [{}])
    if not isinstance(blocks, list) or not all(isinstance(b, dict) for b in blocks):
        raise InputError("must be [[block]] tables", file=source, key="block", value=None)
    report = data.get("report", {})
    if not isinstance(report, dict):
        raise InputError("must be a table", file=source, key="report", value=report)
    return base, seed_list, fixed, blocks, report


def _grid(source: Path, seed_list: list | None, fixed: dict[str, Any], blocks: list[dict]
          ) -> tuple[list[dict[str, Any]], list[str]]:
    """Every run's settings, each block's axes crossed (a run two blocks name is one run), and
    the keys of the axes in the order they first appear; the grid's size is bounded before a
    single combination is made."""
    settings_list: list[dict[str, Any]] = []
    seen: set[str] = set()
    axis_keys: list[str] = []
    block_axes = []
    for number, block in enumerate(blocks, start=1):
        axes = _block_axes(block, source, f"block {number}")
        if seed_list is not None:
            axes.append([{"seed": s} for s in seed_list])
        block_axes.append(axes)
    # the grid's size, before a single combination is made (--list included)
    total = sum(math.prod(len(axis) for axis in axes) for axes in block_axes)
    if total > MAX_RUNS:
        raise InputError(f"its grid has {total:,} runs, more than {MAX_RUNS:,}: split it into "
                         "several sweeps", file=source, key="block", value=len(blocks))
    for block, axes in zip(blocks, block_axes, strict=True):
        for name, value in list(block.items()) + [("seed", seed_list)]:
            if isinstance(value, list):
                keys = {k for entry in value if isinstance(entry, dict) for k in entry} or {name}
                axis_keys += sorted(k for k in keys if k not in axis_keys)
        for combination in itertools.product(*axes):
            settings = dict(fixed)
            for choice in combination:
                settings.update(choice)
            key = json.dumps(settings, sort_keys=True, default=str)
            if key not in seen:  # the same run named by two blocks runs once
                seen.add(key)
                settings_list.append(settings)
    return settings_list, axis_keys


def _check_runs(source: Path, base: Scenario, settings_list: list[dict[str, Any]]) -> None:
    """Every run is a valid scenario whose controllers are registered."""
    from atnp_sumo.control.registry import PHASES

    for settings in settings_list:
        try:
            scenario = base.with_overrides(settings, origin=str(source))
        except InputError as err:
            raise InputError(err.message, file=source, key=err.key, value=err.value) from None
        for phase, table in PHASES.items():
            name = scenario[f"control.{phase}"]
            if name not in table:
                raise InputError(f"unknown {phase.replace('_', ' ')} controller (expected one "
                                 f"of {', '.join(table)})", file=source,
                                 key=f"control.{phase}", value=name)


def load_sweep(path: str | Path, *, seeds: int | None = None) -> Sweep:
    """Read and check a sweep file: every run it describes is a valid scenario."""
    source = Path(path)
    base, seed_list, fixed, blocks, report = _read_sweep_file(source, seeds)
    settings_list, axis_keys = _grid(source, seed_list, fixed, blocks)
    _check_runs(source, base, settings_list)
    swept: list[str] = []
    for settings in settings_list:
        swept += [k for k in settings if k not in swept]
    ids = _run_ids(settings_list, fixed, axis_keys)
    runs = [RunSpec(i, s) for i, s in zip(ids, settings_list, strict=True)]
    return Sweep(source, base, runs, swept, report)


