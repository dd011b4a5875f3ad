"""The SUMO mirror of a vertiport map: the POI additional file, the CSV, the ``.sumocfg``, and
each vertiport's nearest road position for ground trips."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from atnp_sumo.config import Scenario
from atnp_sumo.errors import InputError
from atnp_sumo.files import atomic_write_text
from atnp_sumo.maps.roads import network_path
from atnp_sumo.maps.vertiport_map import VertiportTable, vertiports_csv_text
from atnp_sumo.sumo.additional import nearest_road_positions, write_vertiports_additional
from atnp_sumo.sumo.config import write_sumocfg
from atnp_sumo.sumo.names import REPLAY_PREFIX

ADDITIONAL_FILE = "vertiports.add.xml"
CSV_FILE = "vertiports.csv"
#: [m] how far from a vertiport its ground-trip road position may lie
ROAD_SEARCH_RADIUS_M = 5000.0


def network_file(table: VertiportTable) -> Path:
    path = network_path(table.region)
    if not path.is_file():
        raise InputError(f"network file missing (build it: python -m atnp_sumo.build "
                         f"{table.region.name})", file=path)
    return path


def attach_road_positions(table: VertiportTable) -> VertiportTable:
    """The nearest drivable road position of every vertiport, for ground trips (on a user's
    network, never a motorway or a ramp: :func:`~atnp_sumo.sumo.usernet.keep_off_motorways`)."""
    net = network_file(table)
    keep = None
    if table.region.net_file is not None:
        from atnp_sumo.sumo.usernet import keep_off_motorways

        keep = keep_off_motorways(net)
    edges, positions, _ = nearest_road_positions(net, table.x, table.y,
                                                 max_radius_m=ROAD_SEARCH_RADIUS_M,
                                                 keep_edge=keep)
    missing = [table.ids[k] for k, e in enumerate(edges) if not e]
    if missing:
        raise InputError(f"no drivable road within {ROAD_SEARCH_RADIUS_M / 1000:g} km of "
                         f"vertiport(s) {', '.join(missing)}", file=net)
    return replace(table, road_edge=list(edges), road_pos=np.asarray(positions, float))


def write_map_files(table: VertiportTable, scenario: Scenario, out_dir: Path,
                    sumo_options: dict | None = None, *, absolute_net: bool = False
                    ) -> list[Path]:
    """Write the additional file, the CSV and the .sumocfg; each atomically, CSV last.
    ``sumo_options`` go into the .sumocfg (e.g. the ground taxis' route file and outputs);
    ``absolute_net``: the network by its absolute path (a run's folder, not a scenario's).
    A scenario on a user's own configuration (``sumo.sumocfg``) loads it beneath: their route
    and additional files first, their options (:func:`~atnp_sumo.sumo.usernet.user_run_options`)."""
    net = network_file(table)
    add_path = out_dir / ADDITIONAL_FILE
    write_vertiports_additional(add_path, table.ids, table.x, table.y, table.lon, table.lat,
                                table.arrival_rate_per_h, table.road_edge, table.road_pos)
    cfg_path = out_dir / f"{scenario.name}.sumocfg"
    extra = dict(sumo_options or {})
    additional = [add_path]
    if scenario["sumo.sumocfg"]:
        from atnp_sumo.sumo.usernet import load_scenario_config, user_run_options

        user = load_scenario_config(scenario)
        if user.net_file.resolve() != Path(net).resolve():
            raise InputError(f"loads the network {user.net_file}, not the region's {net}",
                             file=user.path, key="net-file", value=str(user.net_file))
        extra, theirs = user_run_options(user, extra,
                                         relative_to=None if absolute_net else out_dir)
        if absolute_net:  # a run folder: their detectors write here, never beside their file
            theirs = [_redirected(path, out_dir) for path in theirs]
        additional = [*theirs, add_path]
    if absolute_net:
        # a run folder's configuration replays the run's ground side: its outputs go to
        # replay-<name> beside the run's own (the run itself passes an empty prefix)
        extra["output-prefix"] = REPLAY_PREFIX
    write_sumocfg(cfg_path, net_file=net, additional_files=additional, begin=0, end=3600,
                  step_length=scenario["sumo.step_length_s"], extra=extra,
                  absolute_net=absolute_net)
    csv_path = out_dir / CSV_FILE
    atomic_write_text(csv_path, vertiports_csv_text(table))
    return [add_path, csv_path, cfg_path]


def _redirected(path, out_dir: Path):
    """The user's additional file, or the run folder's copy of it that writes its outputs
    there (:func:`~atnp_sumo.sumo.usernet.redirected_additional`), the outputs recorded as the
    run's before SUMO writes them."""
    from atnp_sumo.files import claim
    from atnp_sumo.sumo.usernet import redirected_additional

    copy = redirected_additional(Path(path), out_dir)
    if copy is None:
        return path
    for name in copy[1]:
        claim(out_dir / name)
    return copy[0]


def set_replay_end(cfg_path: Path, end_s: float, route_files: tuple[str, ...] = ()) -> None:
    """After the run: the configuration's ``end`` becomes the run's end, so that ``sumo -c``
    replays the ground side to the same moment (the run itself stepped SUMO with ``--end
    1e9`` and stopped when the air model was done); ``route_files`` (beside the configuration)
    join its route files: what the run fed SUMO live, written down (door to door)."""
    import re

    text = cfg_path.read_text(encoding="utf-8")
    new, count = re.subn(r'<end value="[^"]*"/>', f'<end value="{float(end_s)!r}"/>', text,
                         count=1)
    if route_files:
        listed = re.search(r'<route-files value="([^"]*)"/>', new)
        if listed is None:
            raise ValueError(f"{cfg_path}: no route-files to add {route_files} to")
        names = [n for n in listed.group(1).split(",") if n] + list(route_files)
        new = new[:listed.start(1)] + ",".join(names) + new[listed.end(1):]
    if count or route_files:
        atomic_write_text(cfg_path, new)
