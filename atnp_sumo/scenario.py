"""Build and draw a scenario's vertiport map.

    python -m atnp_sumo.scenario build SCENARIO_DIR [--seed N] [--vertiports M] [--output-dir DIR]
    python -m atnp_sumo.scenario plot  SCENARIO_DIR [--seed N] [--vertiports M] [--output FILE.png]

``build`` writes ``DIR/vertiports.add.xml`` (SUMO POIs of type "vertiport"), ``DIR/vertiports.csv``
and ``DIR/<name>.sumocfg`` (default DIR: the scenario folder itself). Bad input gets one line on
stderr and exit code 2; nothing is written unless everything succeeded.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

from atnp_sumo.config import Scenario, load_scenario
from atnp_sumo.errors import InputError
from atnp_sumo.vertiport_map import (
    VertiportTable,
    build_map,
    vertiports_csv_text,
    write_text_atomic,
)

ADDITIONAL_FILE = "vertiports.add.xml"
CSV_FILE = "vertiports.csv"
#: [m] how far from a vertiport its ground-trip road position may lie
ROAD_SEARCH_RADIUS_M = 5000.0


def network_file(table: VertiportTable) -> Path:
    from atnp_sumo.roads import network_path

    path = network_path(table.region)
    if not path.is_file():
        raise InputError(f"network file missing (build it: python -m atnp_sumo.build "
                         f"{table.region.name})", file=path)
    return path


def attach_road_positions(table: VertiportTable) -> VertiportTable:
    """The nearest drivable road position of every vertiport, for ground trips."""
    from dataclasses import replace

    from atnp_sumo.sumo.additional import nearest_road_positions

    net = network_file(table)
    edges, positions, _ = nearest_road_positions(net, table.x, table.y,
                                                 max_radius_m=ROAD_SEARCH_RADIUS_M)
    missing = [table.ids[k] for k, e in enumerate(edges) if not e]
    if missing:
        raise InputError(f"no drivable road within {ROAD_SEARCH_RADIUS_M / 1000:g} km of "
                         f"vertiport(s) {', '.join(missing)}", file=net)
    return replace(table, road_edge=list(edges), road_pos=np.asarray(positions, float))


def check_output_dir(path: Path, what: str = "--output-dir") -> Path:
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create ({exc.strerror})", key=what, value=str(path)) from None
    if not os.access(path, os.W_OK):
        raise InputError("not writable", key=what, value=str(path))
    return path


def write_map_files(table: VertiportTable, scenario: Scenario, out_dir: Path,
                    sumo_options: dict | None = None) -> list[Path]:
    """Write the additional file, the CSV and the .sumocfg; each atomically, CSV last.
    ``sumo_options`` go into the .sumocfg (e.g. the ground taxis' route file and outputs)."""
    from atnp_sumo.sumo.additional import write_vertiports_additional
    from atnp_sumo.sumo.config import write_sumocfg

    net = network_file(table)
    add_path = out_dir / ADDITIONAL_FILE
    write_vertiports_additional(add_path, table.ids, table.x, table.y, table.lon, table.lat,
                                table.arrival_rate_per_h, table.road_edge, table.road_pos)
    cfg_path = out_dir / f"{scenario.name}.sumocfg"
    write_sumocfg(cfg_path, net_file=net, additional_files=[add_path], begin=0, end=3600,
                  step_length=scenario["sumo.step_length_s"], extra=sumo_options)
    csv_path = out_dir / CSV_FILE
    write_text_atomic(csv_path, vertiports_csv_text(table))
    return [add_path, csv_path, cfg_path]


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
    from atnp_sumo.land import LandGrid
    from atnp_sumo.plots import plot_scenario_map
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


def get_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m atnp_sumo.scenario", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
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
        return cmd_build(args) if args.command == "build" else cmd_plot(args)
    except (InputError, SumoError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
