"""Building SUMO road networks whose coordinates are the region frame.

Two ways in, one result: a ``.net.xml`` (or ``.net.xml.gz``) whose ``<location>`` has
``netOffset = region.net_offset`` and ``projParameter = region.proj_parameter``, so that SUMO's
network coordinates are the region frame and SUMO's (and sumolib's) lon/lat conversion is the
region's.

* :func:`build_network` takes nodes and edges already in region-frame metres (a synthetic
  network). The plain-XML node file carries a ``<location>`` element; netconvert then takes the
  coordinates as network coordinates and copies the location into the network, and
  ``--offset.disable-normalization`` stops it from shifting the network to start at (0, 0).
* :func:`import_osm` takes an OpenStreetMap file. netconvert projects its lon/lat with the
  region's PROJ string (``--proj``), adds the region's offset (``--offset.x/y``) and again keeps
  it from normalising.

netconvert writes coordinates and the offset with 2 decimals (its ``--precision``), so a network
frame matches the region frame to 5 mm unless the region's origin is itself a whole centimetre.
"""

from __future__ import annotations

import bz2
import contextlib
import gzip
import math
import os
import shutil
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Mapping
from pathlib import Path

import numpy as np

from atnp_sumo.errors import InputError
from atnp_sumo.maps.regions import Region
from atnp_sumo.output.xmlutil import attr, bad_ids, fmt, header
from atnp_sumo.sumo.binaries import run_tool, sumo_home

#: netconvert options for synthetic networks, each with the reason.
SYNTHETIC_OPTIONS = (
    # The caller's coordinates are the region frame: never shift them to start at (0, 0).
    "--offset.disable-normalization", "true",
    # The caller's nodes and edges are kept one to one, so their ids stay valid: no joining of
    # close junctions, no merging of edges through nodes of degree two (--geometry.remove), no
    # dropping of disconnected parts (--keep-edges.components).
    "--junctions.join", "false",
    "--geometry.remove", "false",
    # Every junction is a priority junction: the main road (higher priority, then more lanes)
    # goes first. Guessed traffic lights would add waiting the synthetic network has no data
    # for, and netconvert's default right-before-left rule where equal slow streets meet (below
    # 13.6 m/s) lets dense traffic lock itself up at four-way junctions.
    "--tls.guess", "false",
    "--junctions.right-before-left.speed-threshold", "0",
    # Turnarounds stay (netconvert's default): a taxi reaches a pickup behind it, or leaves a
    # dead end, by turning around.
    "--no-turnarounds", "false",
    # No internal (junction) lanes: a vehicle crosses a junction in one step instead of
    # following a turning lane. Region-scale lattices have some 20,000 junctions, and their
    # internal lanes made the network four times larger (86,000 of 104,000 edges for NYC) and
    # SUMO's load time 7.5 s instead of about 2 s, paid at the start of every run; yielding at
    # junctions (the priority rules) still applies.
    "--no-internal-links", "true",
)

#: netconvert options for OpenStreetMap imports, each with the reason.
OSM_OPTIONS = (
    # The region's projection and offset; no normalisation (see the module docstring).
    "--offset.disable-normalization", "true",
    # Roads a car can use, and only those: footways, cycleways, rail and the like go.
    "--keep-edges.by-vclass", "passenger",
    # Only the largest connected piece: islands a taxi could never leave or reach go.
    "--keep-edges.components", "1",
    # SUMO's recommended OSM options: OSM draws road bends as nodes of degree two, and big
    # intersections as clusters of nodes; merge them. Ramps get their acceleration lanes.
    "--geometry.remove", "true",
    "--junctions.join", "true",
    "--ramps.guess", "true",
    # Traffic lights where OSM maps them, joined per intersection, and none where a plain
    # priority rule does the job.
    "--tls.guess-signals", "true",
    "--tls.discard-simple", "true",
    "--tls.join", "true",
    "--tls.default-type", "actuated",
    # Street names go into the network (they help when reading routes and trip logs).
    "--output.street-names", "true",
)

#: Keys of the dicts :func:`build_network` takes.
NODE_KEYS = ("id", "x", "y")
EDGE_KEYS = ("id", "from", "to", "type")


def _columns(table: Mapping, keys: tuple[str, ...], what: str) -> dict[str, np.ndarray]:
    missing = [k for k in keys if k not in table]
    if missing:
        raise ValueError(f"{what} lack the column(s) {missing}")
    columns = {k: np.asarray(table[k]) for k in keys}
    shapes = {k: v.shape for k, v in columns.items()}
    if len(set(shapes.values())) != 1 or len(shapes[keys[0]]) != 1:
        raise ValueError(f"{what} columns must be 1-d arrays of one length, got shapes {shapes}")
    return columns


def _check_ids(ids: np.ndarray, what: str) -> list[str]:
    ids = [str(i) for i in ids.tolist()]
    bad = bad_ids(ids)
    if bad:
        raise ValueError(f"{what} ids SUMO cannot take: {bad[:5]}")
    if len(set(ids)) != len(ids):
        seen, dup = set(), []
        for i in ids:
            if i in seen:
                dup.append(i)
            seen.add(i)
        raise ValueError(f"duplicate {what} ids: {dup[:5]}")
    return ids


def _edge_shapes(edges: Mapping, count: int) -> list[np.ndarray | None]:
    """The optional ``shape`` column: per edge None or a (k, 2) array of interior points [m]."""
    if "shape" not in edges:
        return [None] * count
    column = list(edges["shape"])
    if len(column) != count:
        raise ValueError(f"edges: 'shape' has {len(column)} entries for {count} edges")
    shapes = []
    for k, shape in enumerate(column):
        if shape is None or len(shape) == 0:
            shapes.append(None)
            continue
        shape = np.asarray(shape, dtype=float)
        if shape.ndim != 2 or shape.shape[1] != 2 or not np.isfinite(shape).all():
            raise ValueError(f"edges: shape of edge #{k} must be finite (k, 2) points, "
                             f"got shape {shape.shape}")
        shapes.append(shape)
    return shapes


def _shape_attr(shape: np.ndarray | None) -> str:
    """The plain-XML ``shape`` attribute: the edge's geometry points between its two nodes
    (netconvert adds the node positions at the ends)."""
    if shape is None:
        return ""
    points = " ".join(f"{fmt(px)},{fmt(py)}" for px, py in shape.tolist())
    return f' shape="{points}"'


def _location_element(region: Region, xmin: float, ymin: float, xmax: float, ymax: float,
                      lonlat: tuple[float, float, float, float]) -> str:
    off_x, off_y = region.net_offset
    west, south, east, north = lonlat
    return (
        f"    <location netOffset=\"{fmt(off_x, 6)},{fmt(off_y, 6)}\""
        f" convBoundary=\"{fmt(xmin)},{fmt(ymin)},{fmt(xmax)},{fmt(ymax)}\""
        f" origBoundary=\"{fmt(west, 7)},{fmt(south, 7)},{fmt(east, 7)},{fmt(north, 7)}\""
        f" projParameter={attr(region.proj_parameter)}/>\n"
    )


def build_network(region: Region, nodes: Mapping, edges: Mapping, net_path: str | Path, *,
                  edge_types: Mapping[str, tuple[float, int, int]]) -> None:
    """Build a SUMO network from nodes and one-way edges given in region-frame metres.

    ``nodes`` maps ``id`` (str), ``x``, ``y`` [m] to equal-length arrays; ``edges`` maps ``id``,
    ``from``, ``to`` (node ids) and ``type`` to equal-length arrays, one record per direction (a
    two-way road is two records), and optionally ``shape`` to a list holding per edge None (a
    straight edge) or a (k, 2) array of the points [m] the edge bends through between its
    nodes. ``edge_types`` maps each type id to (speed [m/s], lanes, priority).

    The network is written to ``net_path`` (gzip-compressed if it ends in ``.gz``) atomically;
    nodes keep their ids and coordinates (to netconvert's 1 cm), edges their ids.
    Raises ValueError for malformed arrays and :class:`~atnp_sumo.sumo.binaries.SumoError` when
    netconvert fails.
    """
    node_cols = _columns(nodes, NODE_KEYS, "nodes")
    edge_cols = _columns(edges, EDGE_KEYS, "edges")
    node_ids = _check_ids(node_cols["id"], "node")
    edge_ids = _check_ids(edge_cols["id"], "edge")
    x = node_cols["x"].astype(float)
    y = node_cols["y"].astype(float)
    if not node_ids or not edge_ids:
        raise ValueError("a network needs at least one node and one edge")
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise ValueError("node coordinates must be finite")

    types = {}
    for type_id, spec in edge_types.items():
        if bad_ids([type_id]):
            raise ValueError(f"edge type id SUMO cannot take: {type_id!r}")
        try:
            speed, lanes, priority = spec
        except (TypeError, ValueError):
            raise ValueError(f"edge type {type_id!r}: need (speed m/s, lanes, priority), "
                             f"got {spec!r}") from None
        if not (math.isfinite(speed) and speed > 0):
            raise ValueError(f"edge type {type_id!r}: speed must be > 0 m/s, got {speed!r}")
        if int(lanes) != lanes or lanes < 1:
            raise ValueError(f"edge type {type_id!r}: lanes must be an integer >= 1, "
                             f"got {lanes!r}")
        if int(priority) != priority:
            raise ValueError(f"edge type {type_id!r}: priority must be an integer, "
                             f"got {priority!r}")
        types[str(type_id)] = (float(speed), int(lanes), int(priority))

    known = set(node_ids)
    frm = [str(v) for v in edge_cols["from"].tolist()]
    to = [str(v) for v in edge_cols["to"].tolist()]
    kind = [str(v) for v in edge_cols["type"].tolist()]
    for a, b, k, e in zip(frm, to, kind, edge_ids, strict=True):
        if a not in known or b not in known:
            raise ValueError(f"edge {e!r} joins unknown node(s): {a!r} -> {b!r}")
        if a == b:
            raise ValueError(f"edge {e!r} is a loop at node {a!r}")
        if k not in types:
            raise ValueError(f"edge {e!r} has type {k!r}, not in edge_types {sorted(types)}")

    shapes = _edge_shapes(edges, len(edge_ids))
    inner = [s for s in shapes if s is not None]
    all_x = np.concatenate([x, *(s[:, 0] for s in inner)])
    all_y = np.concatenate([y, *(s[:, 1] for s in inner)])
    lon, lat = region.to_lonlat(all_x, all_y)
    lonlat = (float(np.min(lon)), float(np.min(lat)), float(np.max(lon)), float(np.max(lat)))
    location = _location_element(region, all_x.min(), all_y.min(), all_x.max(), all_y.max(),
                                 lonlat)

    parts = [header("nodes", "nodes_file.xsd"), location]
    parts += [f"    <node id={attr(i)} x=\"{fmt(xi)}\" y=\"{fmt(yi)}\"/>\n"
              for i, xi, yi in zip(node_ids, x.tolist(), y.tolist(), strict=True)]
    parts.append("</nodes>\n")
    node_xml = "".join(parts)

    parts = [header("edges", "edges_file.xsd")]
    parts += [f"    <edge id={attr(e)} from={attr(a)} to={attr(b)} type={attr(k)}"
              f"{_shape_attr(sh)}/>\n"
              for e, a, b, k, sh in zip(edge_ids, frm, to, kind, shapes, strict=True)]
    parts.append("</edges>\n")
    edge_xml = "".join(parts)

    parts = [header("types", "types_file.xsd")]
    parts += [f"    <type id={attr(t)} speed=\"{fmt(s, 4)}\" numLanes=\"{n}\" priority=\"{p}\"/>\n"
              for t, (s, n, p) in types.items()]
    parts.append("</types>\n")
    type_xml = "".join(parts)

    net_path = Path(net_path)
    with _scratch(net_path) as tmp:
        (tmp / "plain.nod.xml").write_text(node_xml, encoding="utf-8")
        (tmp / "plain.edg.xml").write_text(edge_xml, encoding="utf-8")
        (tmp / "plain.typ.xml").write_text(type_xml, encoding="utf-8")
        out = tmp / net_path.name
        run_tool(["netconvert",
                  "--node-files", tmp / "plain.nod.xml",
                  "--edge-files", tmp / "plain.edg.xml",
                  "--type-files", tmp / "plain.typ.xml",
                  *SYNTHETIC_OPTIONS,
                  "--output-file", out],
                 what=f"building {net_path}")
        os.replace(out, net_path)


def import_osm(region: Region, osm_path: str | Path, net_path: str | Path) -> None:
    """Import an OpenStreetMap file (``.osm``, ``.osm.gz`` or ``.osm.bz2``) into the region frame.

    Keeps the roads a passenger car may use (SUMO's standard OSM type map) in their largest
    connected piece, projected with the region's CRS and shifted by its offset, so that the
    network coordinates are region-frame metres. Writes ``net_path`` atomically.
    """
    osm_path = Path(osm_path)
    if not osm_path.is_file():
        raise InputError("no such OpenStreetMap file", file=osm_path)
    net_path = Path(net_path)
    off_x, off_y = region.net_offset
    type_map = sumo_home() / "data" / "typemap" / "osmNetconvert.typ.xml"
    with _scratch(net_path) as tmp:
        source = osm_path
        if osm_path.name.endswith(".bz2"):
            # netconvert reads plain and gzip-compressed XML, not bzip2.
            source = tmp / "input.osm.gz"
            with bz2.open(osm_path, "rb") as src, gzip.open(source, "wb", compresslevel=1) as dst:
                shutil.copyfileobj(src, dst, length=1 << 20)
        out = tmp / net_path.name
        run_tool(["netconvert",
                  "--osm-files", source,
                  "--type-files", type_map,
                  "--proj", region.proj_parameter,
                  "--offset.x", repr(off_x),
                  "--offset.y", repr(off_y),
                  *OSM_OPTIONS,
                  "--output-file", out],
                 what=f"importing {osm_path}")
        os.replace(out, net_path)


@contextlib.contextmanager
def _scratch(net_path: Path) -> Iterator[Path]:
    """A temporary folder next to ``net_path`` (same file system, so the rename is atomic)."""
    if not net_path.parent.is_dir():
        raise InputError("folder does not exist", file=net_path.parent)
    path = Path(tempfile.mkdtemp(prefix=".netbuild-", dir=net_path.parent))
    try:
        yield path
    finally:
        shutil.rmtree(path, ignore_errors=True)


def _float_list(text: str) -> tuple[float, ...]:
    return tuple(float(v) for v in text.split(","))


def read_location(net_path: str | Path) -> dict:
    """The ``<location>`` of a network: ``netOffset`` (x, y), ``projParameter`` (str),
    ``convBoundary`` (xmin, ymin, xmax, ymax) [m] and ``origBoundary`` (west, south, east,
    north) [deg] (projected metres instead when the network has no projection).

    Reads only the start of the file (``.gz`` allowed).
    """
    net_path = Path(net_path)
    opener = gzip.open if net_path.name.endswith(".gz") else open
    with opener(net_path, "rb") as stream:
        for _, element in ET.iterparse(stream, events=("start",)):
            if element.tag == "location":
                a = element.attrib
                return {
                    "netOffset": _float_list(a.get("netOffset", "0,0")),
                    "projParameter": a.get("projParameter", "!"),
                    "convBoundary": _float_list(a.get("convBoundary", "0,0,0,0")),
                    "origBoundary": _float_list(a.get("origBoundary", "0,0,0,0")),
                }
    raise InputError("no <location> element: not a SUMO network", file=net_path)
