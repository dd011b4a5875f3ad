"""The figures of one run (tracks, density, comparison, timeline, noise map), each prepared
from its inputs first and drawn afterwards, on the region's backdrop.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from pathlib import Path

import numpy as np

from atnp_sumo.config import Scenario
from atnp_sumo.experiments.plot_folder import (
    FlightRecord,
    RunFolder,
    Vertiports,
    ground_delivery_times,
    read_passengers,
    read_vertiports,
    reading,
)
from atnp_sumo.output.noise import FILE_NAME as NOISE_FILE
from atnp_sumo.runs.airrun import PASSENGERS
from atnp_sumo.runs.airrun import TRIPINFO as AIR_TRIPINFO
from atnp_sumo.runs.pipeline import GROUND_TRIPINFO
from atnp_sumo.runs.pipeline import VERTIPORTS_CSV as VERTIPORTS

WINDOW_S = 60.0  # [s] the paper's track window
DENSITY_STEPS = (1, 10, 20)  # lookahead samples of the paper's density figure
# [m] finer than the controller's 500 m cell, so a 1-step blob (sigma ~ 540 m) looks round
DENSITY_CELL_M = 200.0
DENSITY_PAD_M = 5000.0  # [m] around the vertiports, as density_grids' default extent
VIEW_PAD_M = 3000.0  # [m] around the vertiports and flights on the track map


def clock(t_s: float) -> str:
    t = int(round(t_s))
    return f"{t // 3600:d}:{t % 3600 // 60:02d}:{t % 60:02d}"


def flight_segments(record: FlightRecord) -> np.ndarray:
    """``(m, 2, 2)`` [m]: consecutive recorded positions of one agent, one step apart."""
    order = np.lexsort((record.step, record.agent))
    a, s = record.agent[order], record.step[order]
    xy = np.column_stack([record.x[order], record.y[order]])
    joined = (a[1:] == a[:-1]) & (s[1:] == s[:-1] + 1)
    return np.stack([xy[:-1][joined], xy[1:][joined]], axis=1)


def track_view(vertiports: Vertiports, record: FlightRecord, width_m: float,
               height_m: float | None = None) -> tuple:
    """(x0, x1, y0, y1) [m]: the vertiports and the flights, padded, within the region
    (``width_m`` by ``height_m``; a square when ``height_m`` is None)."""
    height_m = width_m if height_m is None else height_m
    x = np.concatenate([vertiports.x, record.x])
    y = np.concatenate([vertiports.y, record.y])
    return (max(0.0, x.min() - VIEW_PAD_M), min(width_m, x.max() + VIEW_PAD_M),
            max(0.0, y.min() - VIEW_PAD_M), min(height_m, y.max() + VIEW_PAD_M))


def landed_from_record(record: FlightRecord, vertiports: Vertiports, step: int,
                       first: int) -> np.ndarray:
    """Vertiport index of each agent whose flight ended in steps ``first..step`` (no replay:
    the vertiport nearest its last recorded position)."""
    upto = record.step <= step
    last = np.full(len(record.ids), -1, np.int64)
    np.maximum.at(last, record.agent[upto], np.flatnonzero(upto))
    ended = last[(last >= 0)]
    ended = ended[(record.step[ended] >= first) & (record.step[ended] < step)]
    d = np.hypot(record.x[ended, None] - vertiports.x[None, :],
                 record.y[ended, None] - vertiports.y[None, :])
    return np.argmin(d, axis=1) if len(ended) else np.empty(0, np.int64)


def tracks_figure(run: RunFolder, record: FlightRecord, vertiports: Vertiports, backdrop,
                  step: int, world=None) -> Callable[[Path], None]:
    from atnp_sumo.output.plots import plot_tracks

    s = run.scenario
    t = float(record.times_s[step])
    dt = s["air.dt_s"]
    first = int(np.searchsorted(record.times_s, t - WINDOW_S - 1e-6))
    window = (record.step >= first) & (record.step <= step)
    now = record.rows_at(step)
    if world is not None:
        grounded = world.fleet.grounded_at[world.fleet.grounded_at >= 0]
        landed_label = "agents on the ground at their vertiport"
    else:
        grounded = landed_from_record(record, vertiports, step, first)
        landed_label = f"landed in the last {WINDOW_S:.0f} s (nearest vertiport)"
    count = np.bincount(grounded, minlength=len(vertiports.ids))
    at = np.flatnonzero(count)
    airborne = now.stop - now.start
    agents = s["air.agents"]
    title = (f"{run.label}: air-taxi tracks at t = {t:g} s ({clock(t)})\n"
             f"{airborne} of {agents} agents airborne; {s['control.assignment']} / "
             f"{s['control.flight_level']} / {s['control.trajectory']}, "
             f"{s['air.flight_levels']} flight level{'s' if s['air.flight_levels'] > 1 else ''}")
    return partial(
        plot_tracks, backdrop=backdrop, title=title, vertiport_x=vertiports.x,
        vertiport_y=vertiports.y, vertiport_ids=vertiports.ids,
        view_m=track_view(vertiports, record, backdrop.region.width_m,
                          backdrop.region.height_m),
        window_s=min(WINDOW_S, t - record.times_s[first]),
        window_xy=np.vstack([record.x[window], record.y[window]]),
        now_xy=np.vstack([record.x[now], record.y[now]]), now_heading=record.heading[now],
        landed_xy=np.vstack([vertiports.x[at], vertiports.y[at]]), landed_count=count[at],
        landed_label=landed_label, history_segments=flight_segments(record),
        step_m=s["air.speed_m_s"] * dt)


def busiest_level(world) -> int | None:
    f = world.fleet
    flying = f.flying
    if not flying.any():
        return None
    return int(np.argmax(np.bincount(f.level[flying], minlength=world.params.flight_levels)))


def density_figure(run: RunFolder, world, vertiports: Vertiports, land_mask,
                   side_m: float) -> Callable[[Path], None] | None:
    from atnp_sumo.control.density import density_grids, predict, step_sigmas
    from atnp_sumo.output.plots import plot_density_panels

    level = busiest_level(world)
    if level is None:
        return None
    s = run.scenario
    dt = s["air.dt_s"]
    steps = max(DENSITY_STEPS)
    sigma0, growth = s["control.level_sigma0_m"], s["control.level_sigma_growth_m_s"]
    extent = (vertiports.x.min() - DENSITY_PAD_M, vertiports.x.max() + DENSITY_PAD_M,
              vertiports.y.min() - DENSITY_PAD_M, vertiports.y.max() + DENSITY_PAD_M)
    grids = density_grids(world, level, steps, DENSITY_CELL_M, extent, sigma0_m=sigma0,
                          sigma_growth_m_per_s=growth)
    sigmas = step_sigmas(steps, dt, sigma0, growth)
    f = world.fleet
    agents = np.flatnonzero(f.flying & (f.level == level))
    prediction = predict(world, agents, steps)
    chosen = [k - 1 for k in DENSITY_STEPS]
    cell_km2 = (DENSITY_CELL_M / 1000.0) ** 2
    panels = grids[chosen] * 1e6  # agents / m^2 -> agents / km^2
    titles = [f"{k} step{'s' if k > 1 else ''} ahead (t + {k * dt:g} s), σ = {sigmas[k - 1]:.0f} m"
              f"\n{panels[i].sum() * cell_km2:.1f} expected agents in view"
              for i, k in enumerate(DENSITY_STEPS)]
    predicted = [prediction.positions[k][prediction.airborne[k]].T for k in chosen]
    title = (f"{run.label}: predicted density of flight level {level} ({len(agents)} agents) at "
             f"t = {world.t:g} s ({clock(world.t)})\neach agent a Gaussian along its greedy path "
             "to its target, spreading with the lookahead; one colour scale per panel")
    return partial(plot_density_panels, grids_per_km2=panels, extent_m=extent,
                   panel_titles=titles, title=title, vertiport_x=vertiports.x,
                   vertiport_y=vertiports.y, agents_xy=np.vstack([f.x[agents], f.y[agents]]),
                   predicted_xy=predicted, land_mask=land_mask, region_side_m=side_m)


def comparison_figure(run: RunFolder) -> Callable[[Path], None]:
    """As :func:`atnp_sumo.runs.pipeline.write_comparison_plot` draws it, into another folder."""
    from atnp_sumo.output.plots import plot_comparison
    from atnp_sumo.output.tripmetrics import ride_times

    series = {}
    for mode, name in (("air", AIR_TRIPINFO), ("ground", GROUND_TRIPINFO)):
        with reading(run.path(name)):
            series[mode] = ride_times(run.path(name))
    s = run.scenario
    return partial(plot_comparison, series=series,
                   title=f"{s.name}: the same passengers by air taxi and by ground taxi "
                         f"(seed {s['seed']})")


def timeline_figure(run: RunFolder, record: FlightRecord | None, step: int | None
                    ) -> Callable[[Path], None]:
    from atnp_sumo.output.plots import plot_timeline

    s = run.scenario
    flew = run.summary.get("air") is not None  # passengers.csv then holds the air taxis' times
    recorded = record is not None
    pax = read_passengers(run.path(PASSENGERS))
    ground = None
    if run.path(GROUND_TRIPINFO).is_file():
        delivered = ground_delivery_times(run.path(GROUND_TRIPINFO))
        ground = (delivered, np.arange(1, len(delivered) + 1))
    end = float(run.summary.get("sim_time_s") or 0.0)
    events = [pax.arrival_s, pax.pickup_s, pax.dropoff_s, [0.0, end]]
    if ground is not None:
        events.append(ground[0])
    times = np.unique(np.concatenate([np.asarray(e, float) for e in events]))
    times = times[np.isfinite(times)]

    def so_far(values):
        return np.searchsorted(np.sort(values[np.isfinite(values)]), times, side="right")

    arrived, boarded, delivered_air = so_far(pax.arrival_s), so_far(pax.pickup_s), so_far(
        pax.dropoff_s)
    air_states = (arrived - boarded, boarded - delivered_air, delivered_air) if flew else None
    if ground is not None:  # start at 0 and hold the count to the end
        ground = (np.concatenate([[0.0], ground[0], [times[-1]]]),
                  np.concatenate([[0], ground[1], [len(ground[0])]]))
    flying_times = flying = None
    if recorded:
        levels = s["air.flight_levels"]
        steps = len(record.times_s)
        counts = np.bincount(record.level * steps + record.step, minlength=levels * steps)
        flying = np.hstack([np.zeros((levels, 1)), counts.reshape(levels, steps)])
        flying_times = np.concatenate([[0.0], record.times_s])
    mark = float(record.times_s[step]) if recorded and step is not None else None
    return partial(plot_timeline, title=f"{run.label}: passengers and aircraft over time",
                   times_s=times, arrived=arrived, air_states=air_states, ground=ground,
                   flying_times_s=flying_times, flying_per_level=flying,
                   fleet_size=s["air.agents"] if recorded else None, mark_s=mark)


def noise_figure(run: RunFolder) -> Callable[[Path], None]:
    """``noise-map.png``: the run's Lden per population cell, beside the population."""
    from atnp_sumo.output.noise import plot_noise_map, read_noise_exposure

    cells = read_noise_exposure(run.path(NOISE_FILE))
    vertiports = read_vertiports(run.path(VERTIPORTS))
    noise = run.summary.get("noise") or {}
    people = noise.get("people_lden_above_55_db")
    title = f"{run.label}: noise exposure" + (
        f", {people:,.0f} people at 55 dB Lden or more" if people is not None else "")
    return partial(plot_noise_map, cells=cells, title=title, vertiport_x=vertiports.x,
                   vertiport_y=vertiports.y)


def region_backdrop(scenario: Scenario):
    """The region, its population grid, land mask and roads (the scenario map's inputs)."""
    from atnp_sumo.maps.land import LandGrid
    from atnp_sumo.maps.regions import load_region
    from atnp_sumo.maps.roads import network_path
    from atnp_sumo.maps.vertiport_map import LAND_FILE, load_population
    from atnp_sumo.output.plots import Backdrop
    from atnp_sumo.sumo.roadgraph import RoadGraph

    region = load_region(scenario.region, scenario.networks_dir)
    land_path = region.directory / LAND_FILE
    land = LandGrid.load(land_path).mask if land_path.is_file() else None
    roads = RoadGraph.from_net(network_path(region))
    return Backdrop(region, load_population(scenario, region), roads.edge_shapes,
                    roads.edge_type, land, np.char.startswith(roads.edge_id.astype(str), "x_"))


