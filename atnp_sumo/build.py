"""Rebuild the derived files committed under ``networks/<region>/``.

    python -m atnp_sumo.build nyc [--only land population roads] [--force] [--networks-dir DIR]

* ``land.npz``: land share per population cell and a fine land mask (GSHHG via roaring-landmask,
  minus ``waterways.toml``);
* ``population.npz`` and ``places.csv``: the embedded population default (GeoNames, see
  :mod:`atnp_sumo.maps.geonames`);
* ``roads.net.xml.gz``: the ground road network (see :mod:`atnp_sumo.maps.roads`), rebuilt only
  when its inputs changed.

Needs the ``build`` extra (``pip install -e '.[build]'``).
"""

from __future__ import annotations

import argparse
import sys
import time

from atnp_sumo.errors import CommandLineParser, InputError
from atnp_sumo.maps.regions import DEFAULT_NETWORKS_DIR, load_region

STEPS = ("land", "population", "roads")
#: [m] resolution of the committed fine land mask, per region size
MASK_CELL_M = {"nyc": 50.0, "bayarea": 100.0}


def build_land(region):
    from atnp_sumo.maps.land import LandGrid, LandModel

    model = LandModel(region)
    grid = LandGrid.build(model, region.cell_m, MASK_CELL_M.get(region.name, 100.0))
    grid.save(region.directory / "land.npz")
    return grid


def build_population(region):
    from atnp_sumo.maps.geonames import (
        population_from_places,
        read_geonames_places,
        write_places_csv,
    )
    from atnp_sumo.maps.land import LandGrid

    land = LandGrid.load(region.directory / "land.npz")
    places = read_geonames_places(region)
    grid, parent, residual = population_from_places(region, places, land)
    grid.save(region.directory / "population.npz")
    write_places_csv(region.directory / "places.csv", places, parent, residual)
    return grid


def build_roads(region, force=False) -> str:
    """Build ``roads.net.xml.gz`` unless it is current. Returns a one-line description."""
    from atnp_sumo.maps.land import LandModel
    from atnp_sumo.maps.roads import (
        inputs_digest,
        lattice_roads,
        load_crossings,
        load_road_settings,
        network_is_current,
        network_path,
    )
    from atnp_sumo.sumo.netbuild import build_network

    if not force and network_is_current(region):
        return "up to date"
    settings = load_road_settings(region.directory / "roads.toml")
    crossings = load_crossings(region.directory / "crossings.toml")
    land = LandModel(region)
    spec = lattice_roads(region, settings, land.is_land, crossings)
    nodes = {"id": spec.node_id, "x": spec.node_x, "y": spec.node_y}
    edges = {"id": spec.edge_id, "from": spec.edge_from, "to": spec.edge_to,
             "type": spec.edge_type, "shape": spec.edge_shape}
    build_network(region, nodes, edges, network_path(region), edge_types=settings.edge_types())
    (region.directory / "roads.inputs.sha256").write_text(inputs_digest(region) + "\n")
    return (f"{len(spec.node_id)} nodes, {len(spec.edge_id)} edges, "
            f"{len(spec.crossings_used)}/{len(crossings)} crossings used")


def main(argv=None) -> int:
    parser = CommandLineParser(prog="python -m atnp_sumo.build", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("regions", nargs="+", help="region names under networks/")
    parser.add_argument("--only", nargs="+", choices=STEPS, default=list(STEPS))
    parser.add_argument("--force", action="store_true", help="rebuild roads even if up to date")
    parser.add_argument("--networks-dir", default=str(DEFAULT_NETWORKS_DIR),
                        help="the folder holding the regions (default: the project's networks/)")
    args = parser.parse_args(argv)
    try:
        for name in args.regions:
            region = load_region(name, args.networks_dir)
            for step in STEPS:
                if step not in args.only:
                    continue
                start = time.perf_counter()
                if step == "land":
                    build_land(region)
                    detail = ""
                elif step == "population":
                    grid = build_population(region)
                    detail = f"  total {grid.total / 1e6:.2f} M people"
                else:
                    detail = f"  {build_roads(region, force=args.force)}"
                print(f"{name}: {step} built in {time.perf_counter() - start:.1f} s{detail}")
    except InputError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except KeyboardInterrupt:  # every file is written atomically: nothing half-written stays
        print("\ninterrupted", file=sys.stderr)
        sys.exit(130)
