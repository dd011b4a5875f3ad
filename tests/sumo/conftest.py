"""Fixtures for the tests that run SUMO: a small synthetic lattice network over New York."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from atnp_sumo.maps.regions import Region, load_region

#: The OpenStreetMap extract the import tests use, in ../shared next to the project root.
WEST_OAKLAND = (Path(__file__).resolve().parents[3] / "shared" / "data" / "osm"
                / "West-Oakland.osm.bz2")

EDGE_TYPES = {"arterial": (16.67, 2, 3), "local": (11.11, 1, 1)}


@dataclass(frozen=True)
class Lattice:
    region: Region
    nodes: dict
    edges: dict
    edge_types: dict
    net_path: Path


def _lattice_arrays(n: int = 10, spacing: float = 1000.0, x0: float = 3000.0,
                   y0: float = 5000.0) -> tuple[dict, dict]:
    """An n x n lattice of two-way streets; every third row and column is an arterial."""
    ii, jj = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    ii, jj = ii.ravel(), jj.ravel()
    nodes = {"id": np.array([f"n{i}_{j}" for i, j in zip(ii, jj, strict=True)]),
             "x": x0 + spacing * ii + 0.25,  # off the metre grid, to see coordinates kept
             "y": y0 + spacing * jj - 0.5}
    ids, frm, to, kind = [], [], [], []
    for i, j in zip(ii.tolist(), jj.tolist(), strict=True):
        for a, b in ((i + 1, j), (i, j + 1)):
            if a >= n or b >= n:
                continue
            arterial = (a != i and j % 3 == 0) or (b != j and i % 3 == 0)
            for (p, q), (r, s) in (((i, j), (a, b)), ((a, b), (i, j))):
                ids.append(f"e{p}_{q}-{r}_{s}")
                frm.append(f"n{p}_{q}")
                to.append(f"n{r}_{s}")
                kind.append("arterial" if arterial else "local")
    edges = {"id": np.array(ids), "from": np.array(frm), "to": np.array(to),
             "type": np.array(kind)}
    return nodes, edges


@pytest.fixture(scope="session")
def lattice_arrays():
    """``lattice_arrays(n=10, spacing=1000.0, x0=3000.0, y0=5000.0) -> (nodes, edges)``."""
    return _lattice_arrays


@pytest.fixture(scope="session")
def edge_types() -> dict:
    return dict(EDGE_TYPES)


@pytest.fixture(scope="session")
def nyc() -> Region:
    return load_region("nyc")


@pytest.fixture(scope="session")
def lattice(nyc, tmp_path_factory) -> Lattice:
    """The 10 x 10 lattice at 1 km, built once per test session."""
    from atnp_sumo.sumo.netbuild import build_network

    nodes, edges = _lattice_arrays()
    path = tmp_path_factory.mktemp("lattice") / "lattice.net.xml.gz"
    build_network(nyc, nodes, edges, path, edge_types=EDGE_TYPES)
    return Lattice(nyc, nodes, edges, EDGE_TYPES, path)


@pytest.fixture(scope="session")
def west_oakland() -> Path:
    if not WEST_OAKLAND.is_file():
        pytest.skip(f"{WEST_OAKLAND} is absent (../shared next to the project root)")
    return WEST_OAKLAND
