"""Vertiports on the SUMO road network: their nearest road positions and their additional file.

Every vertiport is written twice as a point of interest (``<poi>``), the neutral element SUMO's
additional files allow:

* ``<poi id="ID" type="vertiport" x= y=>`` at the vertiport, with ``<param>`` children for its
  ``lon``, ``lat``, ``arrival_rate_per_h``, ``road_edge`` and ``road_pos``;
* ``<poi id="ID.road" type="vertiport_road" lane= pos=>`` at its road access. SUMO places this
  one itself from the lane and position: loading fails if the lane does not exist and SUMO warns
  if the position is off the lane, so the file is checked against the network it is loaded with.

The two cannot be one element: POIs may carry ``lane`` and ``pos`` in SUMO's schema, but when a
POI also has ``x`` and ``y`` SUMO uses those and never looks at the lane (it is not even checked).
"""

from __future__ import annotations

import gzip
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import shapely

from atnp_sumo.errors import InputError
from atnp_sumo.files import atomic_open
from atnp_sumo.output.xmlutil import attr, bad_ids, fmt, header
from atnp_sumo.sumo.netcache import cached_arrays, pack_lines

VERTIPORT_TYPE = "vertiport"
ROAD_TYPE = "vertiport_road"
ROAD_SUFFIX = ".road"
VERTIPORT_COLOR = "0,153,255"
ROAD_COLOR = "255,153,0"
VERTIPORT_LAYER = 110  # above the roads (0) and SUMO's default POI layer (4)
ROAD_LAYER = 105
#: the classes a taxi's road is for (:func:`nearest_road_positions`' default): SUMO classes, so
#: a run asking for them needs no import of sumolib's list to check them (a test checks them)
CAR_CLASSES = ("passenger", "taxi")


class _Lanes:
    """The lanes of a network that a set of vehicle classes may use, one per edge.

    ``edge_ids``, ``lengths`` [m] and ``lines`` (shapely LineStrings of the lane centre lines)
    are parallel arrays over the usable edges. They are made from the centre lines packed as
    :func:`~atnp_sumo.sumo.netcache.pack_lines` packs them (``counts`` points each, ``points``
    one after the other).
    """

    def __init__(self, edge_ids, lengths, counts, points):
        self.edge_ids = np.array(edge_ids, dtype=str)
        self.lengths = np.array(lengths, dtype=float)
        counts = np.asarray(counts, dtype=np.int64)
        # All in one call into GEOS: building the ~18,000 lines of NYC one by one took a
        # quarter of a second of every run. Same coordinates, so the same geometries.
        owner = np.repeat(np.arange(len(counts)), counts)
        self.lines = (shapely.linestrings(np.asarray(points, dtype=float).reshape(-1, 2),
                                          indices=owner)
                      if len(counts) else np.empty(0, dtype=object))
        if len(self.lines) != len(self.edge_ids):  # a lane of no points (refused when parsed)
            raise ValueError("usable lanes: one centre line per edge expected")


def _parse_shape(text: str) -> np.ndarray:
    return np.array([[float(v) for v in p.split(",")[:2]] for p in text.split()], dtype=float)


def _usable_lanes(net_path: Path, vclasses: tuple[str, ...], strongly_connected: bool) -> _Lanes:
    """:func:`_parse_usable_lanes`, cached beside the network as ``<net>.lanes.npz`` (the
    strongly connected piece: vertiports) or ``<net>.lanes-all.npz`` (every piece: doors), so
    that runs of both kinds never rewrite each other's cache."""

    def build():
        lanes = _parse_usable_lanes(net_path, vclasses, strongly_connected)
        return {"edge_ids": np.asarray(lanes.edge_ids, dtype=str),
                "lengths": np.asarray(lanes.lengths, dtype=float),
                **pack_lines([np.asarray(line.coords)[:, :2] for line in lanes.lines])}

    kind = "lanes" if strongly_connected else "lanes-all"
    data = cached_arrays(net_path, kind, f"{','.join(sorted(vclasses))}|{strongly_connected}",
                         build)
    return _Lanes(data["edge_ids"], data["lengths"], data["counts"], data["points"])


def _parse_usable_lanes(net_path: Path, vclasses: tuple[str, ...], strongly_connected: bool
                        ) -> _Lanes:
    """For each normal edge, its rightmost lane that allows every class in ``vclasses``.

    With ``strongly_connected``, only the edges of the largest strongly connected piece of the
    network those lanes form: from any of them a vehicle can reach any other and come back.
    """
    # here, not at the top: a run reads the lanes from their cache (:func:`_usable_lanes`)
    from scipy.sparse import coo_array
    from scipy.sparse.csgraph import connected_components
    from sumolib.net.lane import get_allowed

    opener = gzip.open if net_path.name.endswith(".gz") else open
    edge_ids, lengths, shapes = [], [], []
    conn_from, conn_to = [], []
    wanted = set(vclasses)
    with opener(net_path, "rb") as stream:
        context = ET.iterparse(stream, events=("start", "end"))
        _, root = next(context)
        in_edge = None  # the id of the normal edge being read, if any
        chosen = False  # whether that edge's usable lane is found
        for event, element in context:
            tag = element.tag
            if event == "start":
                if tag == "edge":
                    in_edge = element.get("id") if element.get("function") is None else None
                    chosen = False
                continue
            if tag == "lane" and in_edge is not None and not chosen:
                allowed = get_allowed(element.get("allow"), element.get("disallow"))
                if wanted <= allowed:
                    chosen = True
                    edge_ids.append(in_edge)
                    lengths.append(float(element.get("length")))
                    shape = _parse_shape(element.get("shape") or "")
                    if len(shape) < 2:  # netconvert never writes one; a hand-edited file may
                        raise InputError(f"{net_path}: lane {element.get('id')!r}: shape = "
                                         f"{element.get('shape')!r}: a lane needs at least "
                                         "two points")
                    shapes.append(shape)
                continue
            if tag == "lane":
                continue
            if tag == "edge":
                in_edge = None
            elif tag == "connection":
                a, b = element.get("from"), element.get("to")
                if not a.startswith(":") and not b.startswith(":"):
                    conn_from.append(a)
                    conn_to.append(b)
            if element is not root:
                root.clear()  # the elements seen so far hang from the root: drop them
    packed = pack_lines(shapes)
    lanes = _Lanes(edge_ids, lengths, packed["counts"], packed["points"])
    if strongly_connected and len(edge_ids) > 1:
        index = {e: i for i, e in enumerate(edge_ids)}
        pairs = [(index[a], index[b]) for a, b in zip(conn_from, conn_to, strict=True)
                 if a in index and b in index]
        rows = np.array([p[0] for p in pairs], dtype=np.int64)
        cols = np.array([p[1] for p in pairs], dtype=np.int64)
        n = len(edge_ids)
        graph = coo_array((np.ones(len(rows)), (rows, cols)), shape=(n, n)).tocsr()
        _, label = connected_components(graph, directed=True, connection="strong")
        keep = label == np.bincount(label).argmax()
        lanes.edge_ids = lanes.edge_ids[keep]
        lanes.lengths = lanes.lengths[keep]
        lanes.lines = lanes.lines[keep]
    return lanes


def nearest_road_positions(net_path: str | Path, x, y, *,
                           vclass: str | Sequence[str] = CAR_CLASSES,
                           max_radius_m: float = 2000.0, margin_m: float = 1.0,
                           strongly_connected: bool = True, keep_edge=None):
    """For each point, the nearest road a car may use, and where on it the point is.

    A road is a normal edge with a lane allowing every class in ``vclass`` (by default private
    cars and taxis); distance is to the centre line of its rightmost such lane. With
    ``strongly_connected`` (the default) only the edges of the network's largest strongly
    connected piece count, so that a taxi can drive between any two of the positions returned.
    ``keep_edge`` (an array of edge ids -> bools), when given, leaves out the edges it says
    False for (a user's network: motorways and ramps, :mod:`atnp_sumo.sumo.usernet`), after the
    connected piece is found: the positions stay reachable through them.

    Returns ``(edge_ids, positions, distances)``, arrays parallel to ``x`` and ``y``: the edge
    id (str), the position along the edge [m] (SUMO's lane position: the projection of the point
    onto the lane, scaled to the lane's length, and kept ``margin_m`` from each end so that a
    vehicle can stop or depart there) and the distance from the point to the lane [m]. A point
    with no road within ``max_radius_m`` gets ``""``, NaN and inf.
    """
    net_path = Path(net_path)
    if not net_path.is_file():
        raise InputError("no such network file", file=net_path)
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError(f"x and y must be 1-d arrays of one length, got {x.shape}, {y.shape}")
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise ValueError("x and y must be finite")
    if not (max_radius_m > 0 and margin_m >= 0):
        raise ValueError("max_radius_m must be > 0 and margin_m >= 0")
    vclasses = (vclass,) if isinstance(vclass, str) else tuple(vclass)
    unknown = sorted(_unknown_vclasses(vclasses))
    if unknown or not vclasses:
        raise ValueError(f"not SUMO vehicle classes: {unknown or vclasses}")

    lanes = _usable_lanes(net_path, vclasses, strongly_connected)
    if keep_edge is not None and len(lanes.edge_ids):
        keep = np.asarray(keep_edge(lanes.edge_ids), dtype=bool)
        lanes.edge_ids, lanes.lengths, lanes.lines = (lanes.edge_ids[keep], lanes.lengths[keep],
                                                      lanes.lines[keep])
    n = len(x)
    edge_ids = np.full(n, "", dtype=lanes.edge_ids.dtype if len(lanes.edge_ids) else str)
    positions = np.full(n, np.nan)
    distances = np.full(n, np.inf)
    if n == 0 or len(lanes.lines) == 0:
        return edge_ids, positions, distances

    points = shapely.points(x, y)
    tree = shapely.STRtree(lanes.lines)
    (point_i, lane_i), dist = tree.query_nearest(points, max_distance=max_radius_m,
                                                 return_distance=True, all_matches=False)
    lines = lanes.lines[lane_i]
    along = shapely.line_locate_point(lines, points[point_i])
    geometric = shapely.length(lines)
    length = lanes.lengths[lane_i]
    # SUMO measures positions in the lane's length, which may differ a little from the length
    # of its drawn shape; it scales between the two the same way.
    pos = np.where(geometric > 0, along * length / np.where(geometric > 0, geometric, 1), 0.0)
    low = np.minimum(margin_m, length / 2)
    high = np.maximum(length - margin_m, length / 2)
    edge_ids[point_i] = lanes.edge_ids[lane_i]
    positions[point_i] = np.clip(pos, low, high)
    distances[point_i] = dist
    return edge_ids, positions, distances


def _unknown_vclasses(vclasses: tuple[str, ...]) -> set[str]:
    if set(vclasses) <= set(CAR_CLASSES):
        return set()
    from sumolib.net.lane import SUMO_VEHICLE_CLASSES

    return set(vclasses) - SUMO_VEHICLE_CLASSES


def write_vertiports_additional(path: str | Path, ids, x, y, lon, lat, arrival_rate_per_h,
                                road_edge, road_pos) -> None:
    """Write the vertiports as a SUMO additional file (two POIs each, see the module docstring).

    ``x``, ``y`` are region-frame metres (the network frame), ``lon``, ``lat`` degrees,
    ``arrival_rate_per_h`` passengers per hour, ``road_edge`` and ``road_pos`` [m] the road
    access from :func:`nearest_road_positions`. Written atomically.
    """
    ids = [str(i) for i in np.asarray(ids).tolist()]
    road_edge = [str(e) for e in np.asarray(road_edge).tolist()]
    numbers = {name: np.asarray(values, dtype=float) for name, values in (
        ("x", x), ("y", y), ("lon", lon), ("lat", lat),
        ("arrival_rate_per_h", arrival_rate_per_h), ("road_pos", road_pos))}
    n = len(ids)
    for name, values in (*numbers.items(), ("road_edge", road_edge)):
        if np.shape(values) != (n,):
            raise ValueError(f"{name} must have one value per vertiport ({n}), "
                             f"got shape {np.shape(values)}")
    for name, values in numbers.items():
        if not np.isfinite(values).all():
            raise ValueError(f"{name} must be finite")
    if (numbers["arrival_rate_per_h"] < 0).any() or (numbers["road_pos"] < 0).any():
        raise ValueError("arrival_rate_per_h and road_pos must be >= 0")
    roadless = [vid for vid, edge in zip(ids, road_edge, strict=True) if edge == ""]
    if roadless:
        raise ValueError(f"{len(roadless)} vertiport(s) have no road edge (none within reach "
                         f"of nearest_road_positions), e.g. {roadless[:5]}")
    bad = bad_ids(ids) + bad_ids(road_edge)
    if bad:
        raise ValueError(f"ids SUMO cannot take: {bad[:5]}")
    if len(set(ids)) != n:
        raise ValueError("vertiport ids must be unique")

    columns = zip(ids, *(numbers[k].tolist() for k in ("x", "y", "lon", "lat",
                                                        "arrival_rate_per_h", "road_pos")),
                  road_edge, strict=True)
    with atomic_open(path) as out:
        out.write(header("additional"))
        for vid, xi, yi, loni, lati, rate, pos, edge in columns:
            out.write(
                f"    <poi id={attr(vid)} type=\"{VERTIPORT_TYPE}\" color=\"{VERTIPORT_COLOR}\""
                f" layer=\"{VERTIPORT_LAYER}\" x=\"{fmt(xi)}\" y=\"{fmt(yi)}\">\n"
                f"        <param key=\"lon\" value=\"{fmt(loni, 7)}\"/>\n"
                f"        <param key=\"lat\" value=\"{fmt(lati, 7)}\"/>\n"
                f"        <param key=\"arrival_rate_per_h\" value=\"{fmt(rate, 6)}\"/>\n"
                f"        <param key=\"road_edge\" value={attr(edge)}/>\n"
                f"        <param key=\"road_pos\" value=\"{fmt(pos)}\"/>\n"
                f"    </poi>\n"
                f"    <poi id={attr(vid + ROAD_SUFFIX)} type=\"{ROAD_TYPE}\""
                f" color=\"{ROAD_COLOR}\" layer=\"{ROAD_LAYER}\" lane={attr(edge + '_0')}"
                f" pos=\"{fmt(pos)}\"/>\n"
            )
        out.write("</additional>\n")
