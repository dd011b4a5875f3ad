"""A SUMO network read once into arrays: edge geometry for plots, shortest road distances.

sumolib parses the network; scipy's Dijkstra answers the distance queries, which is orders of
magnitude faster than sumolib's pure-Python shortest paths for hundreds of pairs.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from atnp_sumo.errors import InputError
from atnp_sumo.sumo.netcache import cached_arrays, pack_lines, unpack_lines


@dataclass(frozen=True)
class RoadGraph:
    node_xy: np.ndarray  # (N, 2) [m] junction positions
    edge_id: np.ndarray  # (E,) str
    edge_from: np.ndarray  # (E,) node index
    edge_to: np.ndarray  # (E,) node index
    edge_length: np.ndarray  # (E,) [m]
    edge_speed: np.ndarray  # (E,) [m/s]
    edge_type: np.ndarray  # (E,) str
    edge_shapes: list  # (E,) each an (k, 2) array [m]

    @classmethod
    def from_net(cls, net_path: str | Path) -> RoadGraph:
        """The network's junctions and normal edges, cached beside it (``<net>.graph.npz``)."""
        net_path = Path(net_path)
        if not net_path.is_file():
            raise InputError("network file not found (build it: python -m atnp_sumo.build "
                             "REGION)", file=net_path)
        data = cached_arrays(net_path, "graph", "v1", lambda: _parse_graph(net_path))
        return cls(node_xy=data["node_xy"], edge_id=data["edge_id"],
                   edge_from=data["edge_from"], edge_to=data["edge_to"],
                   edge_length=data["edge_length"], edge_speed=data["edge_speed"],
                   edge_type=data["edge_type"], edge_shapes=unpack_lines(data))

    def _matrix(self, weight: np.ndarray | None = None) -> csr_matrix:
        """The junction graph weighted by ``weight`` per edge (default: length [m])."""
        n = len(self.node_xy)
        weight = self.edge_length if weight is None else np.asarray(weight, float)
        # Parallel edges between the same junctions: csr sums duplicates, so keep the lightest.
        order = np.lexsort((weight, self.edge_to, self.edge_from))
        f, t, w = self.edge_from[order], self.edge_to[order], weight[order]
        first = np.ones(len(f), dtype=bool)
        first[1:] = (f[1:] != f[:-1]) | (t[1:] != t[:-1])
        return csr_matrix((w[first], (f[first], t[first])), shape=(n, n))

    def road_distances(self, ox, oy, dx, dy) -> np.ndarray:
        """Shortest road distance [m] between the junctions nearest each origin and destination,
        plus the straight legs from the points to those junctions. inf where unreachable."""
        tree = cKDTree(self.node_xy)
        d_o, i_o = tree.query(np.column_stack([ox, oy]))
        d_d, i_d = tree.query(np.column_stack([dx, dy]))
        sources, inverse = np.unique(i_o, return_inverse=True)
        dist = dijkstra(self._matrix(), directed=True, indices=sources)
        return dist[inverse, i_d] + d_o + d_d

    def components(self) -> int:
        from scipy.sparse.csgraph import connected_components

        count, _ = connected_components(self._matrix(), directed=True, connection="strong")
        return int(count)

    def route_edges(self, origin_xy, destination_xy) -> list[str]:
        """Edge ids of the shortest road route between the junctions nearest two points."""
        tree = cKDTree(self.node_xy)
        _, source = tree.query(origin_xy)
        _, sink = tree.query(destination_xy)
        _, predecessors = dijkstra(self._matrix(), directed=True, indices=int(source),
                                   return_predecessors=True)
        if source != sink and predecessors[sink] < 0:
            return []
        lookup = {}
        for k in np.argsort(-self.edge_length):  # the shortest parallel edge wins
            lookup[(int(self.edge_from[k]), int(self.edge_to[k]))] = str(self.edge_id[k])
        route, node = [], int(sink)
        while node != source:
            previous = int(predecessors[node])
            route.append(lookup[(previous, node)])
            node = previous
        return route[::-1]

    def edge_reachability(self, edge_ids: list[str]) -> np.ndarray:
        """``reach[a, b]``: a vehicle on edge ``edge_ids[a]`` can drive to edge ``edge_ids[b]``
        (from the end of a to the start of b; an edge reaches itself). Unknown edges reach
        nothing."""
        index = {str(e): k for k, e in enumerate(self.edge_id)}
        known = np.array([e in index for e in edge_ids])
        k = np.array([index.get(e, 0) for e in edge_ids])
        starts, ends = self.edge_from[k], self.edge_to[k]
        dist = dijkstra(self._matrix(), directed=True, indices=np.unique(ends))
        row = {n: r for r, n in enumerate(np.unique(ends).tolist())}
        reach = np.isfinite(dist[[row[n] for n in ends.tolist()]][:, starts])
        np.fill_diagonal(reach, True)
        return reach & known[:, None] & known[None, :]


def _parse_graph(net_path: Path) -> dict[str, np.ndarray]:
    import sumolib

    net = sumolib.net.readNet(str(net_path))
    nodes = net.getNodes()
    index = {n.getID(): k for k, n in enumerate(nodes)}
    edges = [e for e in net.getEdges() if e.getFunction() != "internal"]
    return {
        "node_xy": np.array([n.getCoord()[:2] for n in nodes], dtype=float).reshape(-1, 2),
        "edge_id": np.array([e.getID() for e in edges], dtype=str),
        "edge_from": np.array([index[e.getFromNode().getID()] for e in edges], dtype=np.int64),
        "edge_to": np.array([index[e.getToNode().getID()] for e in edges], dtype=np.int64),
        "edge_length": np.array([e.getLength() for e in edges], dtype=float),
        "edge_speed": np.array([e.getSpeed() for e in edges], dtype=float),
        "edge_type": np.array([e.getType() for e in edges], dtype=str),
        **pack_lines([np.asarray(e.getShape(), dtype=float)[:, :2] for e in edges]),
    }
