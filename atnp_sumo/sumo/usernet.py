"""A user's own SUMO scenario as the ground side of a run: their network, configuration and
OpenStreetMap files, read and never written.

* :func:`network_location` reads a network's ``<location>`` (its projection, offset and boundary)
  and refuses, in one line, a file that is not a SUMO network or one without a geo-reference.
* :func:`read_user_config` reads a ``.sumocfg``: its network, route and additional files (each
  checked to exist) and its other options.
* :func:`import_osm_utm` turns an OpenStreetMap file (``.osm``, ``.osm.gz``, ``.osm.bz2`` or
  ``.osm.pbf``) into a network with netconvert, SUMO's own OSM type map and the options of
  SUMO's ``osmBuild.py``, projected to its UTM zone.
* :func:`user_run_options` merges a user's configuration into a run's: their routes and
  additional files first, their options (their outputs moved into the run folder), the run's
  own on top.
* :func:`keep_off_motorways` is the road filter of vertiport access on a user's network.
"""

from __future__ import annotations

import bz2
import gzip
import math
import os
import re
import shutil
import xml.etree.ElementTree as ET
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from atnp_sumo.errors import InputError
from atnp_sumo.sumo.binaries import run_tool, sumo_home
from atnp_sumo.sumo.config import _INPUT_FILES, option_sections, output_file_options
from atnp_sumo.sumo.netbuild import OSM_OPTIONS

#: OSM file names netconvert (or, for PBF, osmium first) can read
OSM_SUFFIXES = (".osm", ".osm.gz", ".osm.bz2", ".osm.pbf")
#: before the name of every output a user's configuration asks for, moved into the run folder:
#: never one of the run's own files
USER_OUTPUT_PREFIX = "user-"
#: SUMO's seed when a configuration gives none (sumo --help: "--seed INT ... default 23423")
SUMO_DEFAULT_SEED = 23423

_NO_GEOREFERENCE = (
    "has no geo-reference (projParameter=\"!\"), so it cannot be placed on Earth: build it "
    "from geo data (netconvert --osm-files ... --proj.utm, or python -m atnp_sumo.scenario new "
    "DIR --osm-file FILE), or give its <location> a projParameter (e.g. \"+proj=utm +zone=33 "
    "+ellps=WGS84 +datum=WGS84 +units=m +no_defs\") and the netOffset of its origin")


@dataclass(frozen=True)
class Location:
    """A network's ``<location>``: network coordinates = projected coordinates + net_offset."""

    net_offset: tuple[float, float]  # [m]
    conv_boundary: tuple[float, float, float, float]  # [m] xmin, ymin, xmax, ymax (network)
    orig_boundary: tuple[float, float, float, float]  # [deg] west, south, east, north
    proj_parameter: str


def _floats(text: str | None, count: int, what: str, net: Path) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in (text or "").split(","))
    except ValueError:
        values = ()
    if len(values) != count or not all(math.isfinite(v) for v in values):
        raise InputError(f"<location> {what} must be {count} numbers", file=net, key=what,
                         value=text)
    return values


def network_location(net: str | Path) -> Location:
    """The ``<location>`` of a SUMO network (``.net.xml`` or ``.net.xml.gz``). One-line
    :class:`InputError` for a missing file, a file that is not XML or not a SUMO network, and
    a network without a geo-reference or a projection pyproj cannot use."""
    import pyproj

    net = Path(net)
    if not net.is_file():
        raise InputError("network file not found", file=net)
    opener = gzip.open if net.name.endswith(".gz") else open
    try:
        with opener(net, "rb") as stream:
            for _, element in ET.iterparse(stream, events=("start",)):
                if element.tag == "location":
                    break
                if element.tag != "net":
                    raise InputError(f"not a SUMO network (its root element is <{element.tag}>,"
                                     " not <net>)", file=net)
            else:
                raise InputError("not a SUMO network (no <location> element)", file=net)
    except (ET.ParseError, OSError, EOFError, zlib.error, UnicodeDecodeError) as exc:
        detail = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise InputError(f"not a SUMO network: not readable XML ({detail})", file=net) from None
    a = element.attrib
    proj = a.get("projParameter", "!").strip()
    if proj in ("", "!"):
        raise InputError(_NO_GEOREFERENCE, file=net, key="projParameter", value=proj)
    if proj == "-":
        raise InputError("has projParameter=\"-\" (network coordinates are lon/lat degrees): "
                         "convert it to metres, e.g. netconvert -s NET --proj.utm -o NEW",
                         file=net, key="projParameter", value=proj)
    try:
        crs = pyproj.CRS(proj)
    except pyproj.exceptions.CRSError:
        raise InputError("a projection pyproj does not know", file=net, key="projParameter",
                         value=proj) from None
    if not crs.is_projected:
        raise InputError("not a projection in metres", file=net, key="projParameter",
                         value=proj)
    return Location(net_offset=_floats(a.get("netOffset"), 2, "netOffset", net),
                    conv_boundary=_floats(a.get("convBoundary"), 4, "convBoundary", net),
                    orig_boundary=_floats(a.get("origBoundary"), 4, "origBoundary", net),
                    proj_parameter=proj)


@dataclass(frozen=True)
class UserConfig:
    """A user's ``.sumocfg``: absolute paths of its inputs, and its other options as written
    (input files among them made absolute)."""

    path: Path
    net_file: Path
    route_files: tuple[Path, ...] = ()
    additional_files: tuple[Path, ...] = ()
    options: dict[str, str] = field(default_factory=dict)


#: the long synonyms sumo accepts for its options in a configuration file (sumo -c loads
#: <net value=...> as net-file, and so on)
OPTION_SYNONYMS = {"net": "net-file", "routes": "route-files", "additional": "additional-files",
                   "weights": "weight-files", "tripinfo": "tripinfo-output",
                   "summary": "summary-output", "vehroutes": "vehroute-output"}


#: the ids a run gives SUMO's persons and vehicles: passengers p<k> (and a door traveller's
#: p<k>.car / .taxi / .access / .egress, car.p<k>), ground and door taxis, background trips
OUR_IDS = re.compile(r"(?:car\.)?p\d+(?:\.(?:car|taxi|access|egress))?|[gd]taxi\d+|bg\d+")
#: the elements of a route file that name a person or a vehicle
_ID_ELEMENTS = frozenset({"vehicle", "trip", "flow", "person", "personFlow", "container",
                          "containerFlow"})


def colliding_id(route_files) -> tuple[Path, str] | None:
    """The first (file, id) of the user's route files that a run's own persons or vehicles
    could take (SUMO refuses a second person or vehicle of one id), or None."""
    for path in route_files:
        opener = gzip.open if str(path).endswith(".gz") else open
        try:
            with opener(path, "rb") as stream:
                for _, element in ET.iterparse(stream, events=("start",)):
                    name = element.get("id")
                    if element.tag in _ID_ELEMENTS and name and OUR_IDS.fullmatch(name):
                        return Path(path), name
        except (ET.ParseError, OSError, EOFError, zlib.error):
            continue  # SUMO says what is wrong with it when it loads it
    return None


def sumo_seconds(text: str) -> float:
    """A SUMO time value in seconds: ``3600``, ``3600.5`` or a clock time ``[D:]HH:MM:SS``
    (SUMO accepts both). Raises ValueError for anything else."""
    text = text.strip()
    if ":" not in text:
        return float(text)
    parts = [float(p) for p in text.split(":")]
    if len(parts) not in (3, 4) or any(p < 0 for p in parts):
        raise ValueError(f"not a time: {text!r}")
    days = parts[0] if len(parts) == 4 else 0.0
    hours, minutes, seconds = parts[-3:]
    return ((days * 24 + hours) * 60 + minutes) * 60 + seconds


def _file_list(value: str) -> list[str]:
    return [v.strip() for v in value.replace(";", ",").split(",") if v.strip()]


def read_user_config(cfg: str | Path) -> UserConfig:
    """Read a SUMO configuration; every file it names must exist (the error names the file)."""
    cfg = Path(cfg)
    if not cfg.is_file():
        raise InputError("SUMO configuration not found", file=cfg)
    try:
        root = ET.parse(cfg).getroot()
    except (ET.ParseError, OSError, UnicodeDecodeError) as exc:
        raise InputError(f"not a readable SUMO configuration ({exc})", file=cfg) from None
    if root.tag not in ("configuration", "sumoConfiguration"):
        raise InputError(f"not a SUMO configuration (root element <{root.tag}>)", file=cfg)
    known = option_sections()
    options: dict[str, str] = {}
    for element in root.iter():
        if element is root or "value" not in element.attrib:
            continue
        name = OPTION_SYNONYMS.get(element.tag, element.tag)  # <net> is <net-file>, ...
        if name not in known:
            raise InputError("not an option of sumo", file=cfg, key=element.tag,
                             value=element.get("value"))
        options[name] = element.get("value", "")
    folder = cfg.parent

    def existing(option: str) -> list[Path]:
        paths = []
        for name in _file_list(options.pop(option, "")):
            path = (folder / name).resolve() if not Path(name).is_absolute() else Path(name)
            if not path.exists():
                raise InputError(f"names a missing file: {path}", file=cfg, key=option,
                                 value=name)
            paths.append(path)
        return paths

    nets = existing("net-file")
    if len(nets) != 1:
        raise InputError("must name one network (net-file)", file=cfg, key="net-file",
                         value=",".join(map(str, nets)))
    routes = existing("route-files")
    additional = existing("additional-files")
    for option in sorted(set(options) & _INPUT_FILES):
        options[option] = ",".join(str(p) for p in existing(option))
    return UserConfig(cfg, nets[0], tuple(routes), tuple(additional), options)


#: options of a user's configuration the co-simulation decides itself: its clock, its network
#: and demand lists (merged, not replaced), its connection and the seconds its readers expect
_RUN_DECIDES = frozenset({
    "begin", "end", "step-length", "net-file", "route-files", "additional-files",
    "configuration-file", "save-configuration", "save-configuration.relative", "remote-port",
    "num-clients", "output-prefix", "human-readable-time", "start", "quit-on-end", "seed",
    "random", "gui-settings-file",
})


def load_scenario_config(scenario) -> UserConfig:
    """The user's configuration a scenario names (``sumo.sumocfg``, relative to the scenario
    folder), checked as :func:`read_user_config` checks it; its network must be the region's."""
    name = scenario["sumo.sumocfg"]
    path = (scenario.directory / name).resolve()
    if not path.is_file():
        raise InputError("SUMO configuration not found", file=scenario.source,
                         key="sumo.sumocfg", value=name)
    return read_user_config(path)


#: additional-file elements whose ``file`` (or, for calibrators, ``output``) is an output
#: SUMO writes, relative to the additional file; every other file reference there is an input
OUTPUT_ELEMENTS = {"inductionLoop": "file", "e1Detector": "file",
                   "instantInductionLoop": "file", "laneAreaDetector": "file",
                   "e2Detector": "file", "entryExitDetector": "file", "e3Detector": "file",
                   "edgeData": "file", "laneData": "file", "routeProbe": "file",
                   "vTypeProbe": "file", "calibrator": "output"}
#: attributes of additional-file elements that name an input file
_INPUT_ATTRIBUTES = ("href", "file", "imgFile")


def additional_outputs(paths) -> list[tuple[Path, str, str]]:
    """(file, element, output name) of every output an additional file asks for itself (a
    detector's, a meandata's or a calibrator's): SUMO would write those beside the additional
    file. A run loads a copy that writes them into the run folder instead
    (:func:`redirected_additional`)."""
    found = []
    for path in paths:
        opener = gzip.open if str(path).endswith(".gz") else open
        try:
            with opener(path, "rb") as stream:
                for _, element in ET.iterparse(stream, events=("start",)):
                    attribute = OUTPUT_ELEMENTS.get(element.tag)
                    if attribute and element.get(attribute):
                        found.append((Path(path), element.tag, element.get(attribute)))
        except (ET.ParseError, OSError, EOFError, zlib.error):
            continue  # SUMO says what is wrong with it when it loads it
    return found


def redirected_additional(path: Path, out_dir: Path) -> tuple[Path, list[str]] | None:
    """A user's additional file that writes outputs, copied into the run folder as
    ``user-<name>`` with every output it names written there as ``user-<its name>`` and every
    file it reads named by its absolute path; returns (the copy, the outputs' names), or None
    for a file that writes nothing (the run loads the user's own). The user's file is read,
    never written."""
    from atnp_sumo.files import atomic_write_text

    path = Path(path)
    if not additional_outputs([path]):
        return None
    opener = gzip.open if str(path).endswith(".gz") else open
    with opener(path, "rb") as stream:
        tree = ET.parse(stream)
    outputs: list[str] = []
    for element in tree.getroot().iter():
        output = OUTPUT_ELEMENTS.get(element.tag)
        for attribute in (*_INPUT_ATTRIBUTES, "output"):
            value = element.get(attribute)
            if not value:
                continue
            if attribute == output:
                name = f"{USER_OUTPUT_PREFIX}{Path(value).name}"
                element.set(attribute, name)
                if name not in outputs:
                    outputs.append(name)
            elif attribute in _INPUT_ATTRIBUTES and not Path(value).is_absolute():
                element.set(attribute, str((path.parent / value).resolve()))
    name = path.name[:-3] if path.name.endswith(".gz") else path.name
    copy = Path(out_dir) / f"{USER_OUTPUT_PREFIX}{name}"
    text = ET.tostring(tree.getroot(), encoding="unicode")
    atomic_write_text(copy, '<?xml version="1.0" encoding="UTF-8"?>\n'
                      f"<!-- {path}, its outputs written into this run folder -->\n"
                      f"{text}\n")
    return copy, outputs


def user_run_options(user: UserConfig, ours: dict[str, str], *,
                     relative_to: Path | None = None) -> tuple[dict[str, str], list[Path]]:
    """A run's SUMO options with a user's configuration beneath: ``route-files`` the user's
    then the run's, the user's other options where the run sets none (their outputs moved into
    the run folder, named ``user-<their name>``), and SUMO's seed
    the user's (so their traffic draws what it draws in their own scenario). Returns (options,
    the user's additional files, to be loaded before the run's). ``relative_to``: the folder
    of the configuration written, when the user's files are named relative to it (a scenario
    folder, which may move with them); None: by absolute paths (a run folder)."""
    outputs = output_file_options()

    def named(path: Path | str) -> str:
        if relative_to is None:
            return str(path)
        return Path(os.path.relpath(Path(path), Path(relative_to).resolve())).as_posix()

    merged: dict[str, str] = {}
    for option, value in user.options.items():
        if option in _RUN_DECIDES or option in ours:
            continue
        if option in _INPUT_FILES:
            value = ",".join(named(p) for p in _file_list(value))
        elif option in outputs:
            value = ",".join(f"{USER_OUTPUT_PREFIX}{Path(name).name}"
                             for name in _file_list(value))
        merged[option] = value
    merged.update(ours)
    routes = [named(p) for p in user.route_files] + _file_list(ours.get("route-files", ""))
    if routes:
        merged["route-files"] = ",".join(routes)
    # the user's seed, or SUMO's own default: their vehicles see the randomness they see in
    # their own scenario (the run's seed still decides the map, the demand and the controllers)
    merged["seed"] = user.options.get("seed", str(SUMO_DEFAULT_SEED))
    # their route files come first and are read as in their scenario (route-steps theirs), so
    # without ground taxis their vehicles draw their speed factors in their own order
    return merged, list(user.additional_files)


def _osm_reader_input(osm: Path, scratch: Path) -> Path:
    """An OSM file netconvert reads: plain or gzip XML as given; bzip2 as gzip; PBF converted
    to gzip XML by osmium (pyosmium, libosmium's Python bindings)."""
    name = osm.name.lower()
    if name.endswith(".bz2"):
        out = scratch / "input.osm.gz"
        try:
            with bz2.open(osm, "rb") as src, gzip.open(out, "wb", compresslevel=1) as dst:
                shutil.copyfileobj(src, dst, length=1 << 20)
        except (OSError, EOFError) as exc:
            raise InputError(f"not a readable bzip2 file ({exc})", file=osm) from None
        return out
    if name.endswith(".pbf"):
        try:
            import osmium
        except ImportError:  # a dependency: only a broken install lacks it
            raise InputError("reading PBF needs the osmium package (pip install osmium)",
                             file=osm) from None
        out = scratch / "input.osm.gz"
        try:
            with osmium.SimpleWriter(str(out)) as writer:
                for obj in osmium.FileProcessor(str(osm)):
                    writer.add(obj)
        except RuntimeError as exc:
            raise InputError(f"not a readable OSM PBF file ({exc})", file=osm) from None
        return out
    return osm


#: netconvert's options for a user's OpenStreetMap file: the project's OSM options (the
#: recommended ones of SUMO's osmBuild.py, cars only, the largest connected piece) without the
#: fixed region offset: netconvert projects to the file's own UTM zone and moves the network to
#: start at (0, 0), recording both in the network's <location>
OSM_UTM_OPTIONS = (
    *(opt for pair in zip(OSM_OPTIONS[0::2], OSM_OPTIONS[1::2], strict=True)
      if pair[0] != "--offset.disable-normalization" for opt in pair),
    "--proj.utm", "true",
    "--output.original-names", "true",
)


def import_osm_utm(osm: str | Path, net_path: str | Path, scratch: Path) -> None:
    """Import ``osm`` with netconvert into ``net_path`` (written whole or not at all), using
    SUMO's ``osmNetconvert.typ.xml`` and :data:`OSM_UTM_OPTIONS`. ``scratch``: a folder for
    the converted input. Refuses, in one line, a file of another kind and one without roads a
    car may use."""
    osm = Path(osm)
    if not osm.is_file():
        raise InputError("OpenStreetMap file not found", file=osm)
    if not osm.name.lower().endswith(OSM_SUFFIXES):
        raise InputError(f"not an OpenStreetMap file name (expected {', '.join(OSM_SUFFIXES)})",
                         file=osm)
    source = _osm_reader_input(osm, scratch)
    type_map = sumo_home() / "data" / "typemap" / "osmNetconvert.typ.xml"
    net_path = Path(net_path)
    out = scratch / f"import-{net_path.name}"
    from atnp_sumo.sumo.binaries import SumoError

    try:
        run_tool(["netconvert", "--osm-files", source, "--type-files", type_map,
                  *OSM_UTM_OPTIONS, "--output-file", out], what=f"importing {osm}")
    except SumoError as exc:
        if "No edges loaded" in str(exc) or "No nodes loaded" in str(exc):
            raise InputError("holds no roads a car may use (netconvert: no edges loaded)",
                             file=osm) from None
        raise
    if not out.is_file() or _count_normal_edges(out) == 0:
        raise InputError("holds no roads a car may use (netconvert kept no edge of "
                         "osmNetconvert.typ.xml's passenger roads)", file=osm)
    os.replace(out, net_path)


def _count_normal_edges(net: Path) -> int:
    opener = gzip.open if net.name.endswith(".gz") else open
    count = 0
    with opener(net, "rb") as stream:
        for _, element in ET.iterparse(stream, events=("start",)):
            if element.tag == "edge" and element.get("function") is None:
                count += 1
    return count


#: OSM road types (SUMO's ``highway.*`` type ids) a vertiport's road access never uses:
#: motorways, and the ramps (``*_link``) of every road class
MOTORWAY_TYPES = ("highway.motorway", "highway.motorway_link", "highway.trunk",
                  "highway.trunk_link", "highway.primary_link", "highway.secondary_link",
                  "highway.tertiary_link")
#: [m/s] on a network without OSM types, an edge this fast counts as a motorway (90 km/h:
#: above any urban or rural arterial's limit in Europe or North America but a few US ones)
MOTORWAY_SPEED_M_S = 90.0 / 3.6 + 0.01


def keep_off_motorways(net: Path):
    """A filter for :func:`~atnp_sumo.sumo.additional.nearest_road_positions`: True for the
    edges a vertiport's road access may use on a user's network: not a motorway, a trunk road
    or a ramp (by any part of its OSM type), and not faster than 90 km/h. Internal edges and
    lanes cars may not use are left out already."""
    ids, types, speeds = _edge_types_and_speeds(Path(net))
    # a composite type ("highway.primary|highway.motorway_link") is a motorway if any of its
    # parts is, and any edge faster than 90 km/h is one whatever its type says
    barred = set(MOTORWAY_TYPES)
    motorway = np.array([any(part in barred for part in str(t).split("|")) for t in types],
                        dtype=bool)
    motorway |= speeds > MOTORWAY_SPEED_M_S
    allowed = set(ids[~motorway].tolist())
    return np.vectorize(lambda e: e in allowed, otypes=[bool])


def _edge_types_and_speeds(net: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(id, type, speed of its first lane [m/s]) of every normal edge, in one pass (sumolib
    builds the whole network, many times slower on a city of 25,000 edges)."""
    opener = gzip.open if net.name.endswith(".gz") else open
    ids, types, speeds = [], [], []
    current = None
    with opener(net, "rb") as stream:
        context = ET.iterparse(stream, events=("start", "end"))
        _, root = next(context)
        for event, element in context:
            if event == "start":
                if element.tag == "edge":
                    current = element if element.get("function") is None else None
                elif element.tag == "lane" and current is not None:
                    ids.append(current.get("id"))
                    types.append(current.get("type", ""))
                    speeds.append(float(element.get("speed", "0")))
                    current = None
            elif element.tag in ("edge", "connection", "junction"):
                root.clear()
    return (np.array(ids, dtype=str), np.array(types, dtype=str),
            np.array(speeds, dtype=float))


def write_georeferenced_grid(net_path: str | Path, *, proj: str, origin: tuple[float, float],
                             size_m: tuple[float, float], spacing_m: float = 500.0,
                             speed_m_s: float = 13.89, lanes: int = 1) -> None:
    """A netgenerate grid of ``size_m`` (width, height) with junctions every ``spacing_m``,
    geo-referenced: its ``<location>`` says ``proj`` and the netOffset that puts the grid's
    south-west corner at the projected ``origin`` (easting, northing). A city of known extent
    for tests and benchmarks; SUMO reads its lon/lat like any imported network's."""
    import pyproj

    net_path = Path(net_path)
    nx = int(round(size_m[0] / spacing_m)) + 1
    ny = int(round(size_m[1] / spacing_m)) + 1
    raw = net_path.with_name(f".{net_path.name}.grid.xml")
    try:
        run_tool(["netgenerate", "--grid", "--grid.x-number", str(nx), "--grid.y-number",
                  str(ny), "--grid.x-length", repr(float(spacing_m)), "--grid.y-length",
                  repr(float(spacing_m)), "--default.speed", repr(float(speed_m_s)),
                  "--default.lanenumber", str(lanes), "--no-turnarounds", "false",
                  "--output-file", raw], what=f"generating {net_path}")
        text = raw.read_text(encoding="utf-8")
    finally:
        raw.unlink(missing_ok=True)
    to_lonlat = pyproj.Transformer.from_crs(pyproj.CRS(proj), "EPSG:4326", always_xy=True)
    xs = np.array([0.0, size_m[0], 0.0, size_m[0]]) + origin[0]
    ys = np.array([0.0, 0.0, size_m[1], size_m[1]]) + origin[1]
    lon, lat = to_lonlat.transform(xs, ys)
    location = (f'<location netOffset="{-origin[0]:.2f},{-origin[1]:.2f}" '
                f'convBoundary="0.00,0.00,{size_m[0]:.2f},{size_m[1]:.2f}" '
                f'origBoundary="{min(lon):.6f},{min(lat):.6f},{max(lon):.6f},{max(lat):.6f}" '
                f'projParameter="{proj}"/>')
    text, count = re.subn(r"<location [^>]*/>", location, text, count=1)
    if count != 1:
        raise RuntimeError(f"netgenerate wrote no <location> into {net_path}")
    from atnp_sumo.files import atomic_write_text

    atomic_write_text(net_path, text)
