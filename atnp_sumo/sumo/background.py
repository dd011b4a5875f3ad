"""Background car traffic for the ground taxis to meet, made with SUMO's own tools.

``[ground] background_vehicles_per_hour`` cars (default 0: none) drive between random road edges
whose odds follow the population grid: each edge is weighted by the population density around
its middle (the same grid the vertiports come from), for both origins and destinations.
SUMO's ``randomTrips.py`` draws the trips (``--weights-prefix``, ``--insertion-rate``, seeded by
the run's seed) and routes them with ``duarouter`` (``-r``), so the cars take shortest paths.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from atnp_sumo.files import atomic_write_text, claim
from atnp_sumo.maps.population import PopulationGrid
from atnp_sumo.output.xmlutil import attr
from atnp_sumo.sumo.binaries import run_tool
from atnp_sumo.sumo.roadgraph import RoadGraph

#: a floor on the weight of an edge (relative to the densest), so every road gets some traffic
WEIGHT_FLOOR = 0.01


def edge_weights(graph: RoadGraph, population: PopulationGrid) -> tuple[list[str], np.ndarray]:
    """Population density [people / km^2] at each normal edge's middle, floored."""
    mid = np.array([s[len(s) // 2] if len(s) > 2 else s.mean(axis=0) for s in graph.edge_shapes])
    row, col = population.cell_of(mid[:, 0], mid[:, 1])
    density = np.where(row >= 0, population.density_per_km2()[np.maximum(row, 0),
                                                            np.maximum(col, 0)], 0.0)
    density = np.maximum(density, WEIGHT_FLOOR * max(density.max(), 1.0))
    return [str(e) for e in graph.edge_id], density


def write_background_traffic(out_dir: Path, net_path: Path, population: PopulationGrid, *,
                             vehicles_per_hour: float, end_s: float, seed: int,
                             graph: RoadGraph | None = None) -> Path:
    """Write ``background.rou.xml`` (routed cars); returns its path. ``graph`` is the network
    already read (parsing a region's network takes seconds)."""
    graph = RoadGraph.from_net(net_path) if graph is None else graph
    ids, weights = edge_weights(graph, population)
    body = "".join(f"        <edge id={attr(e)} value=\"{w:.3f}\"/>\n"
                   for e, w in zip(ids, weights, strict=True))
    text = (f'<edgedata>\n    <interval begin="0" end="{end_s:.0f}">\n{body}    </interval>\n'
            '</edgedata>\n')
    prefix = out_dir / "background-weights"
    for kind in ("src", "dst"):
        atomic_write_text(Path(f"{prefix}.{kind}.xml"), text)
    routes = out_dir / "background.rou.xml"
    # what randomTrips.py and its duarouter write: recorded as the run's before they start
    for name in ("background.trips.xml", routes.name, "background.rou.alt.xml"):
        claim(out_dir / name)
    run_tool(["randomTrips.py", "-n", net_path, "-o", out_dir / "background.trips.xml",
              "-r", routes, "-b", "0", "-e", f"{end_s:.0f}", "--insertion-rate",
              f"{vehicles_per_hour:g}", "--weights-prefix", prefix, "--seed", str(seed),
              "--prefix", "bg", "--vehicle-class", "passenger", "--min-distance", "1000",
              "--validate"], what="background traffic")
    return routes


def write_background_trips(out_dir: Path, graph: RoadGraph, population: PopulationGrid, *,
                           vehicles_per_hour: float, end_s: float, rng: np.random.Generator,
                           min_distance_m: float = 1000.0) -> Path:
    """The same background traffic drawn in-process, for door-to-door runs: Poisson departures
    at ``vehicles_per_hour`` until ``end_s``, origin and destination edges drawn by the same
    population weights (:func:`edge_weights`) from the network's largest strongly connected
    piece, at least ``min_distance_m`` apart (straight, between edge middles), from the run's
    generator. Written as ``<trip>`` elements (``background.trips.xml``, returned) that SUMO
    routes when it inserts each car. Measured on NYC: randomTrips.py takes 28 s to draw such
    trips, this a fraction of a second. Routing them first with duarouter (12 s for the 6,000
    of a run's time cap) made a whole run only 6 % faster than SUMO routing the 2,250 cars a
    run meets, so SUMO routes them."""
    from scipy.sparse.csgraph import connected_components

    ids, weights = edge_weights(graph, population)
    _, label = connected_components(graph._matrix(), directed=True, connection="strong")
    largest = np.bincount(label).argmax()
    usable = (label[graph.edge_from] == largest) & (label[graph.edge_to] == largest)
    pool = np.flatnonzero(usable)
    p = weights[pool] / weights[pool].sum()
    mid = np.array([s[len(s) // 2] if len(s) > 2 else s.mean(axis=0)
                    for s in graph.edge_shapes])
    count = int(rng.poisson(vehicles_per_hour * end_s / 3600.0))
    depart = np.sort(rng.uniform(0.0, end_s, size=count))
    origin = rng.choice(pool, size=count, p=p)
    destination = rng.choice(pool, size=count, p=p)
    for _ in range(100):  # redraw the destinations that are too close
        near = np.hypot(*(mid[origin] - mid[destination]).T) < min_distance_m
        if not near.any():
            break
        destination[near] = rng.choice(pool, size=int(near.sum()), p=p)
    keep = np.hypot(*(mid[origin] - mid[destination]).T) >= min_distance_m
    lines = ['<routes xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" '
             'xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/routes_file.xsd">']
    lines += [f'    <trip id="bg{k}" depart="{t:.2f}" from={attr(ids[o])} to={attr(ids[d])}/>'
              for k, (t, o, d) in enumerate(zip(depart[keep], origin[keep], destination[keep],
                                                strict=True))]
    lines.append("</routes>")
    path = out_dir / "background.trips.xml"
    atomic_write_text(path, "\n".join(lines) + "\n")
    return path
