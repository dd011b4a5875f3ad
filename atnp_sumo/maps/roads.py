"""The synthetic ground road network of a region: a lattice on land, bridges and tunnels as data.

The default network is generated offline from data committed under ``networks/<region>/``:

* ``roads.toml``: lattice spacing, which lattice lines are freeways, speeds and lanes;
* ``crossings.toml``: the real bridges and tunnels (name, kind, road class, lon/lat path whose
  first and last points are the landings on each shore);
* the land model (GSHHG minus ``waterways.toml``, see :mod:`atnp_sumo.maps.land`).

Every lattice node must be on land and every lattice segment must stay on land along its whole
length (sampled every ``LAND_SAMPLE_M``), so roads meet water only where a crossing spans it. Each
crossing's landings are joined to the nearest lattice node on their shore. All roads are two-way;
only the largest connected component is kept, so the network is strongly connected.

The result, ``roads.net.xml.gz``, is built by SUMO's ``netconvert`` (:mod:`atnp_sumo.sumo.netbuild`)
in the region frame, and rebuilt only when one of its inputs changes (``roads.inputs.sha256``).
"""

from __future__ import annotations

import hashlib
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from atnp_sumo.errors import InputError
from atnp_sumo.maps.regions import Region

#: [m] spacing of the land checks along a road segment (narrower than any carved channel).
LAND_SAMPLE_M = 25.0
#: bump to force a rebuild when this module's output changes for the same inputs
GENERATOR_VERSION = "3"
NET_FILE = "roads.net.xml.gz"

_ROAD_KEYS = {
    "lattice_spacing_m": float,
    "freeway_every": int,
    "arterial_speed_m_s": float,
    "freeway_speed_m_s": float,
    "arterial_lanes": int,
    "freeway_lanes": int,
}


@dataclass(frozen=True)
class RoadSettings:
    lattice_spacing_m: float
    freeway_every: int
    arterial_speed_m_s: float
    freeway_speed_m_s: float
    arterial_lanes: int
    freeway_lanes: int

    def edge_types(self) -> dict[str, tuple[float, int, int]]:
        """SUMO edge types: id -> (speed [m/s], lanes, priority)."""
        return {
            "arterial": (self.arterial_speed_m_s, self.arterial_lanes, 5),
            "freeway": (self.freeway_speed_m_s, self.freeway_lanes, 10),
        }


def load_road_settings(path: Path) -> RoadSettings:
    if not path.is_file():
        raise InputError("road settings file not found", file=path)
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    values = {}
    for key, value in data.items():
        if key not in _ROAD_KEYS:
            raise InputError(f"unknown key (expected one of {sorted(_ROAD_KEYS)})", file=path,
                             key=key, value=value)
    for key, kind in _ROAD_KEYS.items():
        if key not in data:
            raise InputError("missing key", file=path, key=key, value=None)
        value = data[key]
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, kind) or isinstance(value, bool) or not value > 0:
            raise InputError(f"must be a positive {kind.__name__}", file=path, key=key,
                             value=value)
        values[key] = value
    return RoadSettings(**values)


@dataclass(frozen=True)
class Crossing:
    name: str
    kind: str  # "bridge" | "tunnel"
    road: str  # "freeway" | "arterial"
    lon: np.ndarray
    lat: np.ndarray


def load_crossings(path: Path) -> list[Crossing]:
    if not path.is_file():
        return []
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    out = []
    for k, entry in enumerate(data.get("crossing", [])):
        try:
            coords = np.asarray(entry["path"], dtype=float)
            crossing = Crossing(str(entry["name"]), str(entry["kind"]), str(entry["road"]),
                                coords[:, 0], coords[:, 1])
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise InputError(f"bad entry ({exc})", file=path, key=f"crossing[{k}]",
                             value=entry.get("name")) from None
        if crossing.road not in ("freeway", "arterial") or len(coords) < 2:
            raise InputError("road must be freeway|arterial and path >= 2 points", file=path,
                             key=f"crossing[{k}]", value=crossing.name)
        out.append(crossing)
    return out


@dataclass
class RoadGraphSpec:
    """Nodes and directed edges ready for netconvert (region-frame metres)."""

    node_id: np.ndarray
    node_x: np.ndarray
    node_y: np.ndarray
    edge_id: np.ndarray
    edge_from: np.ndarray  # node ids
    edge_to: np.ndarray
    edge_type: np.ndarray  # "arterial" | "freeway"
    edge_shape: list  # per edge: None or an (k, 2) array of interior shape points
    crossings_used: list[str]


def crossing_edge_id(name: str) -> str:
    """The edge id of a crossing's span, e.g. "Golden Gate Bridge" -> "x_golden_gate_bridge"."""
    return "x_" + re.sub(r"[^a-z0-9]+", "_", name.lower()).strip("_")


def _segment_on_land(is_land, x0, y0, x1, y1) -> np.ndarray:
    """True for each segment whose every LAND_SAMPLE_M sample is on land."""
    length = np.hypot(x1 - x0, y1 - y0)
    k = int(np.ceil(length.max() / LAND_SAMPLE_M)) if len(length) else 1
    t = np.linspace(0.0, 1.0, k + 1)
    sx = x0[:, None] + (x1 - x0)[:, None] * t[None, :]
    sy = y0[:, None] + (y1 - y0)[:, None] * t[None, :]
    return is_land(sx, sy).all(axis=1)


def lattice_roads(region: Region, settings: RoadSettings, is_land, crossings: list[Crossing]
                  ) -> RoadGraphSpec:
    """Generate the lattice + crossings road graph (see the module docstring)."""
    s = settings.lattice_spacing_m
    n = int(np.floor(region.side_m / s)) + 1
    axis = np.arange(n) * s
    gx, gy = np.meshgrid(axis, axis)  # [row, col]; row = y index
    node_land = is_land(gx, gy)
    index = np.arange(n * n).reshape(n, n)

    # Candidate segments: east and north neighbours. Line type: a horizontal segment lies on
    # row r (a freeway when r % freeway_every == 0); a vertical one on column c likewise.
    rows, cols = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    east = (cols < n - 1)
    north = (rows < n - 1)
    a = np.concatenate([index[east], index[north]])
    b = np.concatenate([index[east] + 1, index[north] + n])
    line = np.concatenate([rows[east], cols[north]])
    freeway = line % settings.freeway_every == 0
    xs, ys = gx.ravel(), gy.ravel()
    ok = node_land.ravel()[a] & node_land.ravel()[b]
    a, b, freeway = a[ok], b[ok], freeway[ok]
    on_land = _segment_on_land(is_land, xs[a], ys[a], xs[b], ys[b])
    a, b, freeway = a[on_land], b[on_land], freeway[on_land]

    # Crossings: each landing joins the nearest land lattice node that already has a road.
    node_x = list(xs)
    node_y = list(ys)
    node_names = [f"n{i}" for i in range(n * n)]
    seg_a, seg_b = list(a), list(b)
    seg_type = ["freeway" if f else "arterial" for f in freeway]
    seg_shape: list = [None] * len(seg_a)
    connected = np.zeros(n * n, dtype=bool)
    connected[a] = True
    connected[b] = True
    tree = cKDTree(np.column_stack([xs[connected], ys[connected]]))
    connected_idx = np.flatnonzero(connected)
    for k, c in enumerate(crossings):
        cx, cy = region.to_xy(c.lon, c.lat)
        if not (region.contains(cx[0], cy[0]) and region.contains(cx[-1], cy[-1])):
            continue
        ends = []
        for px, py in ((cx[0], cy[0]), (cx[-1], cy[-1])):
            # The nearest road node reachable over land from the landing: never one across
            # the water the crossing spans, or across another channel.
            dist, near = tree.query([px, py], k=16, distance_upper_bound=4.0 * s)
            near = near[np.isfinite(dist)]
            if len(near) == 0:
                break
            cand = connected_idx[near]
            ok = _segment_on_land(is_land, np.full(len(cand), px), np.full(len(cand), py),
                                  xs[cand], ys[cand])
            if not ok.any():
                break
            ends.append(cand[np.argmax(ok)])
        if len(ends) != 2 or ends[0] == ends[1]:
            continue
        start_id, end_id = len(node_x), len(node_x) + 1
        node_x += [float(cx[0]), float(cx[-1])]
        node_y += [float(cy[0]), float(cy[-1])]
        node_names += [f"x{k}a", f"x{k}b"]
        seg_a += [ends[0], start_id, end_id]
        seg_b += [start_id, end_id, ends[1]]
        seg_type += ["arterial", c.road, "arterial"]
        interior = np.column_stack([cx[1:-1], cy[1:-1]]) if len(cx) > 2 else None
        seg_shape += [None, interior, None]

    node_x = np.asarray(node_x)
    node_y = np.asarray(node_y)
    seg_a = np.asarray(seg_a)
    seg_b = np.asarray(seg_b)
    # Keep the largest connected component (two-way roads: weak = strong connectivity).
    total = len(node_x)
    graph = coo_matrix((np.ones(len(seg_a)), (seg_a, seg_b)), shape=(total, total))
    _, label = connected_components(graph, directed=False)
    has_road = np.zeros(total, dtype=bool)
    has_road[seg_a] = True
    has_road[seg_b] = True
    sizes = np.bincount(label[has_road], minlength=label.max() + 1)
    main = np.argmax(sizes)
    keep_node = has_road & (label == main)
    keep_seg = keep_node[seg_a]
    names = np.asarray(node_names)
    ids, frm, to, types, shapes = [], [], [], [], []
    for i in np.flatnonzero(keep_seg):
        u, v = names[seg_a[i]], names[seg_b[i]]
        shape = seg_shape[i]
        if u.startswith("x") and v.startswith("x"):  # a crossing span: named after it
            slug = crossing_edge_id(crossings[int(u[1:-1])].name)
            ids += [slug, f"{slug}-back"]
        else:
            ids += [f"{u}_{v}", f"{v}_{u}"]
        frm += [u, v]
        to += [v, u]
        types += [seg_type[i], seg_type[i]]
        shapes += [shape, None if shape is None else shape[::-1]]
    kept_names = set(names[keep_node])
    used = [crossings[k].name for k in range(len(crossings)) if f"x{k}a" in kept_names]
    return RoadGraphSpec(
        node_id=names[keep_node], node_x=node_x[keep_node], node_y=node_y[keep_node],
        edge_id=np.asarray(ids), edge_from=np.asarray(frm), edge_to=np.asarray(to),
        edge_type=np.asarray(types), edge_shape=shapes, crossings_used=used,
    )


def inputs_digest(region: Region) -> str:
    """A digest of everything the network is built from: the region's data files and the code
    that turns them into a network (this module and the netconvert options)."""
    h = hashlib.sha256(GENERATOR_VERSION.encode())
    package = Path(__file__).resolve().parents[1]
    for source in (package / "maps" / "roads.py", package / "sumo" / "netbuild.py",
                   package / "maps" / "land.py"):
        h.update(source.read_bytes())
    for name in ("region.toml", "roads.toml", "crossings.toml", "waterways.toml"):
        path = region.directory / name
        h.update(name.encode())
        h.update(path.read_bytes() if path.is_file() else b"-")
    return h.hexdigest()


def network_path(region: Region) -> Path:
    """The region's road network: the built-in lattice, or a user's own (``net_file``)."""
    if region.net_file is not None:
        return region.net_file
    return region.directory / NET_FILE


def network_is_current(region: Region) -> bool:
    digest_file = region.directory / "roads.inputs.sha256"
    return (network_path(region).is_file() and digest_file.is_file()
            and digest_file.read_text().strip() == inputs_digest(region))
