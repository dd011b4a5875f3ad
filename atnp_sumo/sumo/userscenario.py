"""``python -m atnp_sumo.scenario new DIR``: an air-taxi study on a user's own SUMO scenario.

Exactly one way in: ``--sumocfg CFG`` (their network and traffic), ``--net-file NET`` (their
network) or ``--osm-file OSM`` (an OpenStreetMap file, imported with netconvert). ``DIR`` gets

* ``scenario.toml``: ``region``, ``networks_dir = "networks"`` and (with ``--sumocfg``)
  ``[sumo] sumocfg``, the user's configuration by a path relative to ``DIR``;
* ``networks/<name>/``: ``region.toml`` (the network's frame, :mod:`atnp_sumo.maps.usernet`,
  naming the network relative to itself), ``land.npz``, ``population.npz`` and ``places.csv``
  (GeoNames) and, from OSM, the imported ``roads.net.xml.gz``;
* the vertiport map files of ``python -m atnp_sumo.scenario build``, with ``<name>.sumocfg``.

The user's files are read, never written, copied or cached beside (caches go to the region
folder). Everything is built in a hidden folder beside ``DIR`` and renamed into place at the
end, so bad input (one line, exit code 2) leaves nothing behind.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from atnp_sumo.config import SAFE_NAME, SCHEMA, load_scenario
from atnp_sumo.errors import InputError

NETWORKS_DIR = "networks"
OSM_NET_FILE = "roads.net.xml.gz"
#: [m] the paper's vertiport separation and landing radius, scaled down in a region too small
#: to hold vertiports that far apart (its shorter side below four of them)
PAPER_SEPARATION_M = 1700.0
_SUFFIXES = (".net.xml.gz", ".net.xml", ".sumocfg", ".osm.gz", ".osm.bz2", ".osm.pbf", ".osm",
             ".xml.gz", ".xml")


def default_name(path: Path) -> str:
    """A plain name from a file name: ``Berlin Mitte.net.xml`` -> ``Berlin-Mitte``."""
    stem = path.name
    for suffix in _SUFFIXES:
        if stem.lower().endswith(suffix):
            stem = stem[: -len(suffix)]
            break
    name = re.sub(r"[^A-Za-z0-9._+-]+", "-", stem).strip("-.") or "city"
    if not re.match(r"[A-Za-z0-9_+]", name):
        name = "city-" + name
    return name[:100]


def _relative(target: Path, folder: Path) -> str:
    return Path(os.path.relpath(target.resolve(), folder.resolve())).as_posix()


def _check_target(directory: Path) -> None:
    if directory.exists() and (not directory.is_dir() or any(directory.iterdir())):
        raise InputError("already exists and is not an empty folder (scenario new never "
                         "writes over anything)", file=directory)
    parent = directory.parent
    if not parent.is_dir():
        raise InputError("folder does not exist", file=parent)
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError("folder is not writable", file=parent)


def _toml_text(value) -> str:
    return json.dumps(value, ensure_ascii=False)


def new_scenario(directory: str | Path, *, sumocfg: str | Path | None = None,
                 net_file: str | Path | None = None, osm_file: str | Path | None = None,
                 vertiports: int | None = None, agents: int | None = None,
                 seed: int | None = None, population: str = "geonames",
                 name: str | None = None, notify=print) -> dict:
    """Write the scenario folder (see the module docstring). Returns what was derived, for the
    command's report: the region, its people, the vertiports' roads and the timings."""
    from atnp_sumo.maps.usernet import build_geonames_population, build_land, plan_region
    from atnp_sumo.sumo.usernet import import_osm_utm, network_location, read_user_config

    timings: dict[str, float] = {}
    clock = time.perf_counter()

    def lap(what: str) -> None:
        nonlocal clock
        now = time.perf_counter()
        timings[what] = round(now - clock, 3)
        clock = now

    given = [(flag, value) for flag, value in (("--sumocfg", sumocfg), ("--net-file", net_file),
                                               ("--osm-file", osm_file)) if value is not None]
    if len(given) != 1:
        raise InputError("give exactly one of --sumocfg, --net-file and --osm-file",
                         key="arguments", value=" ".join(flag for flag, _ in given) or None)
    flag, source = given[0]
    from atnp_sumo.config import SCHEMA, _check

    for option, dotted, value in (("--vertiports", "map.vertiports", vertiports),
                                  ("--agents", "air.agents", agents), ("--seed", "seed", seed)):
        if value is not None:  # checked as the scenario file's key will be, named as given
            section, _, key = dotted.rpartition(".")
            _check(SCHEMA[section][key], value, "command line", option)
    source = Path(source).resolve()
    directory = Path(directory).absolute()
    _check_target(directory)
    name = name or default_name(source)
    if not re.fullmatch(SAFE_NAME, name):
        raise InputError("must be a plain name: letters, digits and . _ + - (not starting with "
                         "a dot or a dash, at most 100 characters)", key="--name", value=name)
    raster = None
    if population != "geonames":
        raster = Path(population).resolve()
        if not raster.is_file():
            raise InputError("population raster not found", key="--population", value=population)
    user = read_user_config(source) if flag == "--sumocfg" else None
    if flag == "--osm-file" and not source.is_file():
        raise InputError("OpenStreetMap file not found", file=source)
    if user is not None:
        _check_user_clock(user, notify)
        from atnp_sumo.sumo.usernet import additional_outputs, colliding_id

        clash = colliding_id(user.route_files)
        if clash is not None:
            raise InputError("a person or vehicle id the air-taxi run uses for its own "
                             "(p<k>, gtaxi<k>, dtaxi<k>, bg<k>): rename yours (randomTrips "
                             "--prefix)", file=clash[0], key="id", value=clash[1])

        for path, element, output in additional_outputs(user.additional_files):
            notify(f"note: {path}: <{element}> writes {output!r}; a run loads a copy of that "
                   f"file that writes it into the run folder as user-{Path(output).name}")

    staging = Path(tempfile.mkdtemp(prefix=f".{directory.name}.new-", dir=directory.parent))
    umask = os.umask(0)
    os.umask(umask)
    staging.chmod(0o777 & ~umask)  # a folder like any other the user makes, once renamed
    try:
        region_dir = staging / NETWORKS_DIR / name
        region_dir.mkdir(parents=True)
        if flag == "--osm-file":
            net = region_dir / OSM_NET_FILE
            scratch = staging / ".osm-import"
            scratch.mkdir()
            import_osm_utm(source, net, scratch)
            shutil.rmtree(scratch)
            lap("osm_import_s")
            net_ref = OSM_NET_FILE
        else:
            net = user.net_file if user is not None else source
            # relative to where the region folder will be (beside the staging folder, at the
            # same depth: the same relative path)
            net_ref = _relative(net, directory / NETWORKS_DIR / name)
        location = network_location(net)
        plan = plan_region(name=name, title=name, net_file=net_ref,
                           net_offset=location.net_offset, conv_boundary=location.conv_boundary,
                           proj=location.proj_parameter, source=net)
        xmin, ymin = location.conv_boundary[:2]
        if max(xmin, ymin) > plan.cell_m:  # the region starts at the network's origin
            notify(f"note: {net}: its roads start {xmin:.0f} m east and {ymin:.0f} m north of "
                   "its origin (convBoundary); the region covers that strip too, with people "
                   "but no roads. netconvert -s NET -o NEW.net.xml (without "
                   "--offset.disable-normalization) moves the origin to the roads")
        (region_dir / "region.toml").write_text(plan.toml(str(source)), encoding="utf-8")
        from atnp_sumo.maps.regions import load_region

        region = load_region(name, staging / NETWORKS_DIR)
        lap("region_s")
        land = build_land(region, plan.mask_cell_m)
        land.save(region_dir / "land.npz")
        lap("land_s")
        if raster is None:
            from atnp_sumo.maps.geonames import write_places_csv

            grid, places, parent, residual = build_geonames_population(region, land)
            grid.save(region_dir / "population.npz")
            if parent is not None:
                write_places_csv(region_dir / "places.csv", places, parent, residual)
        else:
            from atnp_sumo.maps.rasters import load_population_raster

            grid = load_population_raster(raster, region)
        lap("population_s")
        if not land.fraction.any() and not grid.total > 0:
            raise InputError("the region lies over open sea: GSHHG has no land and "
                             f"{'GeoNames' if raster is None else 'the raster'} nobody in it",
                             file=net)
        if not grid.total > 0 and raster is None:
            raise InputError("nobody lives in the region by GeoNames (no populated place near "
                             "it): give a population raster (--population RASTER)", file=net)
        if not grid.total > 0:
            raise InputError("the raster holds nobody in the region", file=raster,
                             key="--population", value=str(raster))
        values = _scenario_values(plan, vertiports=vertiports, agents=agents, seed=seed,
                                  raster=raster, directory=directory, user=user)
        (staging / "scenario.toml").write_text(_scenario_toml(values, flag, source),
                                               encoding="utf-8")
        scenario = load_scenario(staging)
        from atnp_sumo.maps.vertiport_map import build_map
        from atnp_sumo.sumo.mapfiles import attach_road_positions, write_map_files

        try:
            table = attach_road_positions(build_map(scenario,
                                                    np.random.default_rng(scenario["seed"])))
        except InputError as exc:
            if exc.file is None or not exc.file.startswith(str(staging)):
                raise
            # the scenario file is the staging folder's, about to go: name the option instead
            flags = {"map.vertiports": "--vertiports", "air.agents": "--agents"}
            raise InputError(exc.message, key=flags.get(exc.key, exc.key),
                             value=exc.value) from None
        write_map_files(table, scenario, staging)
        lap("vertiports_s")
        with contextlib.suppress(FileNotFoundError):
            directory.rmdir()  # an empty folder given as DIR: replaced by the finished one
        os.rename(staging, directory)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return {"directory": directory, "name": name, "region": plan, "people": grid.total,
            "vertiports": table, "timings_s": timings, "network": net}


def _check_user_clock(user, notify) -> None:
    from atnp_sumo.sumo.usernet import sumo_seconds

    begin = user.options.get("begin", "0")
    try:
        begin_s = sumo_seconds(begin)
    except ValueError:
        raise InputError("must be seconds or a clock time HH:MM:SS", file=user.path,
                         key="begin", value=begin) from None
    if begin_s != 0:
        notify(f"note: {user.path} begins at {begin_s:g} s; a run starts SUMO at 0 s (its "
               "vehicles depart when they say, the air passengers from 0 s)")


def _scenario_values(plan, *, vertiports, agents, seed, raster, directory: Path, user) -> dict:
    values = {"": {"region": plan.name, "name": plan.name, "networks_dir": NETWORKS_DIR,
                   "seed": 1 if seed is None else seed, "mode": "both"}}
    values["map"] = {"vertiports": 12 if vertiports is None else vertiports,
                     "population": "embedded" if raster is None else _relative(raster,
                                                                               directory)}
    values["air"] = {"agents": 40 if agents is None else agents}
    short = min(plan.width_m, plan.height_m)
    if short < 4.0 * PAPER_SEPARATION_M:
        scaled = max(10.0, math.floor(short / 4.0 / 10.0) * 10.0)
        values["map"]["min_separation_m"] = scaled
        values["air"]["landing_radius_m"] = scaled
    if user is not None:
        values["sumo"] = {"sumocfg": _relative(user.path, directory)}
        step = user.options.get("step-length")
        if step is not None:
            try:
                values["sumo"]["step_length_s"] = float(step)
            except ValueError:
                raise InputError("must be a number of seconds", file=user.path,
                                 key="step-length", value=step) from None
            # the air model acts every air.dt_s of SUMO's clock: a whole number of SUMO steps
            dt = SCHEMA["air"]["dt_s"].default
            ratio = dt / float(step) if float(step) > 0 else math.inf
            if not (float(step) > 0 and abs(ratio - round(ratio)) <= 1e-9):
                raise InputError(f"must divide the air model's {dt:g} s step into whole SUMO "
                                 f"steps (for example 1, 0.5 or 0.1)", file=user.path,
                                 key="step-length", value=step)
    return values


def _scenario_toml(values: dict, flag: str, source: Path) -> str:
    lines = [f"# Written by python -m atnp_sumo.scenario new {flag} {source}",
             "# Every key: docs/scenario.md; what was derived and how: docs/your-scenario.md."]
    if "min_separation_m" in values["map"]:
        lines += ["# The region's shorter side is below four times the paper's 1.7 km: the",
                  "# vertiport separation and the landing radius are a quarter of it."]
    for section, keys in values.items():
        if section:
            lines += ["", f"[{section}]"]
        for key, value in keys.items():
            text = _toml_text(value) if isinstance(value, str) else repr(value)
            lines.append(f"{key} = {text}")
    return "\n".join(lines) + "\n"
