"""Make a scenario from a user's own SUMO scenario; build and draw a scenario's vertiport map.

    python -m atnp_sumo.scenario new DIR (--sumocfg CFG | --net-file NET | --osm-file OSM)
        [--vertiports M] [--agents N] [--seed S] [--population geonames|RASTER] [--name NAME]
    python -m atnp_sumo.scenario build SCENARIO_DIR [--seed N] [--vertiports M] [--output-dir DIR]
    python -m atnp_sumo.scenario plot  SCENARIO_DIR [--seed N] [--vertiports M] [--output FILE.png]

``new`` writes DIR/scenario.toml, the region's derived data under DIR/networks/<name>/ and the
vertiport map files, so that ``python -m atnp_sumo.run DIR`` runs on the user's network (and,
with --sumocfg, their traffic): docs/your-scenario.md.

``build`` writes ``DIR/vertiports.add.xml`` (SUMO POIs of type "vertiport"), ``DIR/vertiports.csv``
and ``DIR/<name>.sumocfg`` (default DIR: the scenario folder itself). Bad input gets one line on
stderr and exit code 2; nothing is written unless everything succeeded.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from atnp_sumo.config import Scenario, load_scenario
from atnp_sumo.errors import CommandLineParser, InputError
from atnp_sumo.files import check_output_dir
from atnp_sumo.maps.vertiport_map import build_map
from atnp_sumo.sumo.mapfiles import attach_road_positions, network_file, write_map_files


def _apply(scenario: Scenario, args) -> Scenario:
    return scenario.with_overrides({"seed": args.seed, "map.vertiports": args.vertiports})


def cmd_build(args) -> int:
    scenario = _apply(load_scenario(args.scenario), args)
    out_dir = check_output_dir(args.output_dir or scenario.directory)
    table = attach_road_positions(build_map(scenario, np.random.default_rng(scenario["seed"])))
    for path in write_map_files(table, scenario, out_dir):
        print(f"wrote {path}")
    return 0


def cmd_plot(args) -> int:
    from atnp_sumo.maps.land import LandGrid
    from atnp_sumo.output.plots import plot_scenario_map
    from atnp_sumo.sumo.roadgraph import RoadGraph

    scenario = _apply(load_scenario(args.scenario), args)
    output = Path(args.output or scenario.directory / f"{scenario.name}-map.png")
    check_output_dir(output.parent, "--output")
    table = build_map(scenario, np.random.default_rng(scenario["seed"]))
    roads = RoadGraph.from_net(network_file(table))
    land_path = table.region.directory / "land.npz"
    land = LandGrid.load(land_path).mask if land_path.is_file() else None
    title = (f"{table.region.title}: {len(table)} vertiports, seed {scenario['seed']} "
             f"({table.population.total / 1e6:.1f} M people)")
    plot_scenario_map(output, title=title, region=table.region, population=table.population,
                      road_shapes=roads.edge_shapes, road_types=roads.edge_type,
                      vertiport_x=table.x, vertiport_y=table.y, rates=table.arrival_rate_per_h,
                      vertiport_ids=table.ids, land_mask=land,
                      crossing=np.char.startswith(roads.edge_id.astype(str), "x_"))
    print(f"wrote {output}")
    return 0


def cmd_new(args) -> int:
    from atnp_sumo.sumo.userscenario import new_scenario

    def note(line: str) -> None:
        print(line, file=sys.stderr)

    made = new_scenario(args.directory, sumocfg=args.sumocfg, net_file=args.net_file,
                        osm_file=args.osm_file, vertiports=args.vertiports, agents=args.agents,
                        seed=args.seed, population=args.population, name=args.name,
                        notify=note)
    plan, table = made["region"], made["vertiports"]
    total = sum(made["timings_s"].values())
    print(f"wrote {made['directory']}: {plan.name}, {plan.width_m / 1000:g} x "
          f"{plan.height_m / 1000:g} km ({plan.crs}), {made['people']:,.0f} people, "
          f"{len(table)} vertiports, in {total:.1f} s")
    for k in range(len(table)):
        print(f"  {table.ids[k]}: {table.lon[k]:.5f}, {table.lat[k]:.5f} -> road "
              f"{table.road_edge[k]} at {table.road_pos[k]:.1f} m")
    print("  times: " + ", ".join(f"{k} {v:.1f}" for k, v in made["timings_s"].items()))
    print(f"run it: python -m atnp_sumo.run {made['directory']}")
    return 0


def get_parser() -> argparse.ArgumentParser:
    parser = CommandLineParser(prog="python -m atnp_sumo.scenario", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("new", help="a scenario on your own SUMO network, configuration or OSM")
    p.add_argument("directory", help="the scenario folder to create (new, or empty)")
    way = p.add_mutually_exclusive_group(required=True)
    way.add_argument("--sumocfg", help="your SUMO configuration: its network and traffic")
    way.add_argument("--net-file", help="your SUMO network (.net.xml, .net.xml.gz)")
    way.add_argument("--osm-file", help="an OpenStreetMap file (.osm, .osm.gz, .osm.bz2, "
                     ".osm.pbf), imported with netconvert")
    p.add_argument("--vertiports", type=int, help="[map] vertiports (default 12)")
    p.add_argument("--agents", type=int, help="[air] agents (default 40)")
    p.add_argument("--seed", type=int, help="seed (default 1)")
    p.add_argument("--population", default="geonames",
                   help="geonames (default: GeoNames places worldwide) or a GPWv4 / WorldPop "
                   "GeoTIFF or ESRI ASCII grid")
    p.add_argument("--name", help="the scenario and region name (default: from the file name)")
    for name, helptext in (("build", "write the vertiport map files"),
                           ("plot", "draw population, roads and vertiports")):
        p = sub.add_parser(name, help=helptext)
        p.add_argument("scenario", help="scenario folder (holding scenario.toml)")
        p.add_argument("--seed", type=int, help="override the scenario's seed")
        p.add_argument("--vertiports", type=int, help="override [map] vertiports")
        if name == "build":
            p.add_argument("--output-dir", help="where to write (default: the scenario folder)")
        else:
            p.add_argument("--output", help="PNG path (default: SCENARIO/<name>-map.png)")
    return parser


def main(argv=None) -> int:
    from atnp_sumo.sumo.binaries import SumoError

    args = get_parser().parse_args(argv)
    try:
        if args.command == "new":
            return cmd_new(args)
        return cmd_build(args) if args.command == "build" else cmd_plot(args)
    except (InputError, SumoError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    try:
        sys.exit(main())
    except KeyboardInterrupt:  # every file is written atomically: nothing half-written stays
        print("\ninterrupted", file=sys.stderr)
        sys.exit(130)
