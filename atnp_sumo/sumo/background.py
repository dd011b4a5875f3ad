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

from atnp_sumo.files import atomic_write_text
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
    run_tool(["randomTrips.py", "-n", net_path, "-o", out_dir / "background.trips.xml",
              "-r", routes, "-b", "0", "-e", f"{end_s:.0f}", "--insertion-rate",
              f"{vehicles_per_hour:g}", "--weights-prefix", prefix, "--seed", str(seed),
              "--prefix", "bg", "--vehicle-class", "passenger", "--min-distance", "1000",
              "--validate"], what="background traffic")
    return routes
