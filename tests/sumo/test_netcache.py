"""Arrays cached beside a built-in network: equal to a fresh parse, never reused for another
network; a network of no region is read and never written beside."""

from __future__ import annotations

import shutil

import numpy as np

from atnp_sumo.sumo.roadgraph import RoadGraph, _parse_graph


def test_the_cached_graph_is_the_parsed_one_and_follows_the_network(tmp_path, lattice, nyc,
                                                                    lattice_arrays, edge_types):
    from atnp_sumo.sumo.netbuild import build_network

    # a region folder of the program's own, as networks/<region>/ is
    (tmp_path / "region.toml").write_text("# a region folder\n")
    net = tmp_path / "roads.net.xml.gz"
    shutil.copy(lattice.net_path, net)
    first = RoadGraph.from_net(net)
    cache = tmp_path / "roads.net.xml.gz.graph.npz"
    assert cache.is_file()
    again = RoadGraph.from_net(net)  # from the cache
    fresh = _parse_graph(net)
    for graph in (first, again):
        assert graph.edge_id.tolist() == fresh["edge_id"].tolist()
        assert np.array_equal(graph.edge_from, fresh["edge_from"])
        assert np.allclose(np.concatenate(graph.edge_shapes), fresh["points"])
        assert [len(s) for s in graph.edge_shapes] == fresh["counts"].tolist()
    # another network at the same path: the cache's key no longer matches, it is rebuilt
    nodes, edges = lattice_arrays(n=3)
    build_network(nyc, nodes, edges, net, edge_types=edge_types)
    smaller = RoadGraph.from_net(net)
    assert len(smaller.edge_id) < len(first.edge_id)
    assert smaller.edge_id.tolist() == _parse_graph(net)["edge_id"].tolist()


def test_a_network_of_no_region_is_not_cached_beside(tmp_path, lattice):
    user = tmp_path / "user"
    user.mkdir()
    net = user / "city.net.xml.gz"
    shutil.copy(lattice.net_path, net)
    graph = RoadGraph.from_net(net)
    assert graph.edge_id.tolist() == _parse_graph(net)["edge_id"].tolist()
    assert sorted(p.name for p in user.iterdir()) == ["city.net.xml.gz"]  # nothing beside
