"""Figures drawn from arrays (matplotlib figures on Agg canvases of their own, PNG; pyplot and
the process's backend are left alone). No SUMO here."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from atnp_sumo.files import atomic_file


class _Figures:
    """pyplot's ``figure``, ``subplots``, ``close``, ``get_cmap`` and ``rcParams`` without
    pyplot: each figure is a plain :class:`~matplotlib.figure.Figure` on an Agg canvas of its
    own, so drawing never selects a backend for the host program (a notebook or a GUI that
    imports the API keeps its own) and no figure is kept in pyplot's registry."""

    _SUBPLOT_KEYS = ("sharex", "sharey", "squeeze", "width_ratios", "height_ratios",
                     "subplot_kw", "gridspec_kw")

    def __init__(self):
        import matplotlib

        self.rcParams = matplotlib.rcParams
        self._colormaps = matplotlib.colormaps

    @staticmethod
    def figure(**figure_kw):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        fig = Figure(**figure_kw)
        FigureCanvasAgg(fig)
        return fig

    def subplots(self, nrows: int = 1, ncols: int = 1, **kw):
        grid = {k: kw.pop(k) for k in self._SUBPLOT_KEYS if k in kw}
        fig = self.figure(**kw)
        return fig, fig.subplots(nrows, ncols, **grid)

    def get_cmap(self, name: str):
        return self._colormaps[name]

    @staticmethod
    def close(fig) -> None:
        """Nothing holds our figures but their drawer: dropping it frees them (clearing now
        frees a large one at once)."""
        fig.clear()


def _pyplot() -> _Figures:
    return _Figures()


LAND_COLOUR = "#f2efe6"
WATER_COLOUR = "#c9dff0"


def _save_atomic(fig, path: Path, **savefig) -> None:
    """Save ``fig`` through :func:`atnp_sumo.files.atomic_file`: readers never see half a
    PNG, a failed save leaves no file behind, and only a file the program wrote is replaced."""
    plt = _pyplot()
    try:
        with atomic_file(path) as tmp:
            fmt = savefig.pop("format", None) or Path(path).suffix.lstrip(".") or "png"
            fig.savefig(tmp, format=fmt, **savefig)
    finally:
        plt.close(fig)


#: Road styles (type, colour, line width, legend label); the muted set keeps blue for the tracks.
ROAD_STYLES = (("arterial", "#7a7a7a", 0.25, "arterial roads"),
               ("freeway", "#1f3f8c", 1.1, "freeways"))
MUTED_ROAD_STYLES = (("arterial", "#a8a8a8", 0.2, "arterial roads"),
                     ("freeway", "#6e6e6e", 0.8, "freeways"))


#: a colorbar's gap from a map whose latitude ticks are on its right edge (the muted maps,
#: :func:`_geographic_ticks`): wide enough to keep the bar clear of the labels
GEOGRAPHIC_PAD = 0.11


def _draw_backdrop(fig, ax, *, region, population, road_shapes, road_types, land_mask=None,
                   crossing=None, muted: bool = False) -> None:
    """Land and water, population density (with its colorbar) and roads, in km of the region
    frame. ``muted`` draws them in greys, as a quiet background for flight tracks."""
    from matplotlib.collections import LineCollection
    from matplotlib.colors import LogNorm

    extent = [0, region.width_m / 1000.0, 0, region.height_m / 1000.0]  # a square or not
    if land_mask is not None:
        from matplotlib.colors import ListedColormap

        ax.imshow(land_mask.astype(float), origin="lower", extent=extent,
                  cmap=ListedColormap([WATER_COLOUR, LAND_COLOUR]), vmin=0, vmax=1,
                  interpolation="nearest")
    density = population.density_per_km2()
    shown = np.where(density >= 100.0, density, np.nan)
    image = ax.imshow(shown, origin="lower", extent=extent, cmap="Greys" if muted else "YlOrRd",
                      norm=LogNorm(vmin=100.0, vmax=max(1000.0, float(np.nanmax(density)))),
                      interpolation="nearest", alpha=0.22 if muted else 0.7)
    fig.colorbar(image, ax=ax, shrink=0.5 if muted else 0.7,
                 pad=GEOGRAPHIC_PAD if muted else 0.05,
                 label="people / km² (GeoNames-derived grid)")
    crossing = np.zeros(len(road_shapes), bool) if crossing is None else np.asarray(crossing)
    for kind, colour, width, label in MUTED_ROAD_STYLES if muted else ROAD_STYLES:
        lines = [s / 1000.0 for s, t, c in zip(road_shapes, road_types, crossing, strict=True)
                 if t == kind and not c]
        if lines:
            ax.add_collection(LineCollection(lines, colors=colour, linewidths=width,
                                             label=label, zorder=2))
    bridges = [s / 1000.0 for s, c in zip(road_shapes, crossing, strict=True) if c]
    if bridges:
        ax.add_collection(LineCollection(bridges, colors="#9e8aa6" if muted else "#8e24aa",
                                         linewidths=1.0 if muted else 1.8,
                                         label="bridges and tunnels",
                                         zorder=3))


def _geographic_ticks(ax, region, x_km: tuple[float, float], y_km: tuple[float, float]) -> None:
    """Longitude ticks along the top edge and latitude ticks along the right one (pyproj), for
    the view ``x_km`` x ``y_km`` of the region frame."""
    xt = np.linspace(x_km[0], x_km[1], 5)
    yt = np.linspace(y_km[0], y_km[1], 5)
    lon_top, _ = region.to_lonlat(xt * 1000.0, np.full_like(xt, y_km[1] * 1000.0))
    _, lat_right = region.to_lonlat(np.full_like(yt, x_km[1] * 1000.0), yt * 1000.0)
    top = ax.secondary_xaxis("top")
    top.set_xticks(xt, [f"{v:.2f}°" for v in lon_top])
    right = ax.secondary_yaxis("right")
    right.set_yticks(yt, [f"{v:.2f}°" for v in lat_right])


def plot_scenario_map(path: Path, *, title: str, region, population, road_shapes, road_types,
                      vertiport_x, vertiport_y, rates, vertiport_ids, land_mask=None,
                      crossing=None) -> None:
    """The paper's map figure: population density, roads and vertiports sized by arrival rate,
    axes in kilometres of the region frame with longitude/latitude ticks on the opposite axes."""
    plt = _pyplot()

    width_km, height_km = region.width_m / 1000.0, region.height_m / 1000.0
    fig, ax = plt.subplots(figsize=(9, 8.2), dpi=110)
    _draw_backdrop(fig, ax, region=region, population=population, road_shapes=road_shapes,
                   road_types=road_types, land_mask=land_mask, crossing=crossing)
    rates = np.asarray(rates, float)
    sizes = 40.0 + 360.0 * rates / max(rates.max(), 1e-9)
    ax.scatter(np.asarray(vertiport_x) / 1000.0, np.asarray(vertiport_y) / 1000.0, s=sizes,
               c="#d62728", edgecolors="white", linewidths=1.2, zorder=4,
               label="vertiports (area ∝ arrival rate)")
    for k, vid in enumerate(vertiport_ids):
        ax.annotate(f"{vid}\n{rates[k]:.0f}/h", (vertiport_x[k] / 1000.0, vertiport_y[k] / 1000.0),
                    xytext=(6, 6), textcoords="offset points", fontsize=7, zorder=5)
    ax.set_xlim(0, width_km)
    ax.set_ylim(0, height_km)
    ax.set_xlabel(f"x [km] ({region.crs}, offset)")
    ax.set_ylabel("y [km]")
    ax.set_title(title)
    ax.legend(loc="lower right", fontsize=8, framealpha=0.9)
    _geographic_ticks(ax, region, (0.0, width_km), (0.0, height_km))
    ax.set_aspect("equal")
    fig.tight_layout()
    _save_atomic(fig, path)


def plot_comparison(path: Path, series: dict[str, tuple[np.ndarray, np.ndarray]],
                    title: str) -> None:
    """Air vs ground: cumulative distributions of passenger wait and door-to-door time.

    ``series`` maps a mode name to (waits [s], door-to-door times [s])."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), dpi=110)
    colours = {"air": "#1f77b4", "ground": "#ff7f0e"}
    # the air passenger waits at the vertiport, the ground one at the kerb: a wait for the taxi
    for ax, k, label in ((axes[0], 0, "wait for the taxi, air or ground [min]"),
                         (axes[1], 1, "door-to-door time [min]")):
        for mode, values in series.items():
            v = np.sort(np.asarray(values[k], float)) / 60.0
            if len(v) == 0:
                continue
            ax.step(v, np.arange(1, len(v) + 1) / len(v), where="post", color=colours.get(mode),
                    label=f"{mode} (n = {len(v)}, median {np.median(v):.1f} min)")
        ax.set_xlabel(label)
        ax.set_ylabel("share of passengers")
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:  # nobody delivered yet: no curve, no legend
            ax.legend(fontsize=8, loc="lower right")
        else:
            ax.text(0.5, 0.5, "no passenger delivered", ha="center", transform=ax.transAxes)
    fig.suptitle(title)
    fig.tight_layout()
    _save_atomic(fig, path)


@dataclass(frozen=True)
class Backdrop:
    """What the map figures draw beneath their data: the region, its people, land and roads."""

    region: object  # atnp_sumo.maps.regions.Region
    population: object  # atnp_sumo.maps.population.PopulationGrid
    road_shapes: list  # (k, 2) arrays [m], one per road edge
    road_types: np.ndarray  # (E,) str
    land_mask: np.ndarray | None = None  # (k, k) bool over the region square, row 0 = south
    crossing: np.ndarray | None = None  # (E,) bool: bridge or tunnel


VERTIPORT_RED = "#d62728"
TRACK_BLUE = "#1f77b4"
NOW_BLUE = "#0b3d91"
LANDED_GREEN = "#2ca02c"


def plot_tracks(path: Path, backdrop: Backdrop, *, title: str, vertiport_x, vertiport_y,
                vertiport_ids, view_m, window_s: float, window_xy, now_xy, now_heading,
                landed_xy, landed_count, landed_label: str, history_segments=None,
                step_m: float | None = None) -> None:
    """The paper's track figure: vertiports (red), each airborne agent's positions over the
    last ``window_s`` seconds (blue dots, the newest larger with an arrow along its heading)
    and landed agents (green, at their vertiport, with a count where several stand).

    Positions are in metres of the region frame: ``window_xy`` and ``now_xy`` are ``(2, n)``
    arrays, ``now_heading`` [rad] counter-clockwise from +x, ``landed_xy`` ``(2, k)`` with
    ``landed_count`` agents at each. ``history_segments`` ``(m, 2, 2)`` [m] are the whole run's
    flights, drawn faintly underneath; ``view_m = (x0, x1, y0, y1)`` the shown part. Arrows are
    ``step_m`` long (the distance flown in one step), else 900 m.
    """
    plt = _pyplot()
    from matplotlib.collections import LineCollection

    fig, ax = plt.subplots(figsize=(9.5, 8.4), dpi=130)
    _draw_backdrop(fig, ax, region=backdrop.region, population=backdrop.population,
                   road_shapes=backdrop.road_shapes, road_types=backdrop.road_types,
                   land_mask=backdrop.land_mask, crossing=backdrop.crossing, muted=True)
    if history_segments is not None and len(history_segments):
        ax.add_collection(LineCollection(np.asarray(history_segments) / 1000.0, colors=TRACK_BLUE,
                                         linewidths=0.6, alpha=0.18, zorder=4,
                                         label="every flight of the run"))
    vx, vy = np.asarray(vertiport_x) / 1000.0, np.asarray(vertiport_y) / 1000.0
    ax.scatter(vx, vy, s=150, c=VERTIPORT_RED, edgecolors="white", linewidths=1.2, zorder=5,
               label="vertiports")
    for k, vid in enumerate(vertiport_ids):
        ax.annotate(vid, (vx[k], vy[k]), xytext=(7, 7), textcoords="offset points", fontsize=8,
                    fontweight="bold", color="#7f1010", zorder=8)
    wx, wy = np.asarray(window_xy, float) / 1000.0
    ax.scatter(wx, wy, s=10, c=TRACK_BLUE, linewidths=0, zorder=6,
               label=f"airborne agents over the last {window_s:.0f} s (a dot per step)")
    nx, ny = np.asarray(now_xy, float) / 1000.0
    if len(nx):
        arrow_km = (step_m or 900.0) / 1000.0
        heading = np.asarray(now_heading, float)
        ax.quiver(nx, ny, arrow_km * np.cos(heading), arrow_km * np.sin(heading), angles="xy",
                  scale_units="xy", scale=1.0, color=NOW_BLUE, width=0.0035, zorder=7)
        ax.scatter(nx, ny, s=34, c=NOW_BLUE, edgecolors="white", linewidths=0.6, zorder=7,
                   label="their position now, heading arrow")
    lx, ly = np.asarray(landed_xy, float) / 1000.0
    count = np.asarray(landed_count, int)
    if len(lx):
        ax.scatter(lx, ly, s=55, c=LANDED_GREEN, edgecolors="white", linewidths=0.8, zorder=7,
                   label=landed_label)
        for x, y, n in zip(lx, ly, count, strict=True):
            if n > 1:
                ax.annotate(f"×{n}", (x, y), xytext=(7, -11), textcoords="offset points",
                            fontsize=8, color="#145214", fontweight="bold", zorder=8)
    x0, x1, y0, y1 = (v / 1000.0 for v in view_m)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel(f"x [km] ({backdrop.region.crs}, offset)")
    ax.set_ylabel("y [km]")
    _geographic_ticks(ax, backdrop.region, (x0, x1), (y0, y1))
    ax.set_title(title, fontsize=10)
    _legend_below(ax)
    fig.tight_layout()
    _save_atomic(fig, path, bbox_inches="tight")


def _legend_below(ax) -> None:
    """The legend under a map's x label, in two columns; hairline roads get a line that can be
    seen in the legend."""
    legend = ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=2, fontsize=8,
                       frameon=False)
    for handle in legend.legend_handles:
        if hasattr(handle, "get_linewidth") and not hasattr(handle, "get_sizes"):
            widths = np.atleast_1d(handle.get_linewidth())
            if len(widths) and float(np.max(widths)) < 1.0:
                handle.set_linewidth(1.0)


def plot_density_panels(path: Path, grids_per_km2, *, extent_m, panel_titles, title: str,
                        vertiport_x, vertiport_y, agents_xy, predicted_xy, land_mask=None,
                        region_side_m: float | None = None) -> None:
    """Flight-level density grids side by side (the paper's heat-map figure), one colour scale
    per panel (the spread grows with the lookahead, so a shared scale would leave the later
    panels blank).

    ``grids_per_km2`` ``(p, rows, cols)`` [expected agents / km²] over ``extent_m = (x0, x1,
    y0, y1)`` [m], row 0 south. Drawn over each: the coast (``land_mask`` over the region square
    of ``region_side_m``), vertiports (red), the agents' positions now (``agents_xy``, ``(2, n)``
    [m], white rings) and the predicted means of the panel's sample (``predicted_xy[i]``, cyan).
    """
    plt = _pyplot()
    grids = np.asarray(grids_per_km2, float)
    x0, x1, y0, y1 = (v / 1000.0 for v in extent_m)
    panels = len(grids)
    fig, axes = plt.subplots(1, panels, figsize=(5.0 * panels, 6.0), dpi=130, squeeze=False,
                             layout="constrained")
    ax_x, ax_y = np.asarray(agents_xy, float) / 1000.0
    for i, ax in enumerate(axes[0]):
        peak = float(grids[i].max())
        image = ax.imshow(grids[i], origin="lower", extent=[x0, x1, y0, y1], cmap="viridis",
                          vmin=0.0, vmax=peak if peak > 0 else 1.0, interpolation="bilinear")
        if land_mask is not None and region_side_m:
            # the mask's cells are square and span the region's width (side_m); a rectangle
            # has as many rows as its height holds
            rows, cols = land_mask.shape
            cell_km = region_side_m / 1000.0 / cols
            ax.contour((np.arange(cols) + 0.5) * cell_km, (np.arange(rows) + 0.5) * cell_km,
                       land_mask.astype(float), levels=[0.5], colors="white", linewidths=0.5,
                       alpha=0.6)
        ax.scatter(np.asarray(vertiport_x) / 1000.0, np.asarray(vertiport_y) / 1000.0, s=40,
                   c=VERTIPORT_RED, edgecolors="white", linewidths=0.8, zorder=4,
                   label="vertiports")
        ax.scatter(ax_x, ax_y, s=22, facecolors="none", edgecolors="white", linewidths=0.9,
                   zorder=5, label="agents now")
        px, py = np.asarray(predicted_xy[i], float).reshape(2, -1) / 1000.0
        ax.scatter(px, py, s=9, c="#7fffff", linewidths=0, zorder=6,
                   label="predicted positions")
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_aspect("equal")
        ax.set_xlabel("x [km]")
        if i == 0:
            ax.set_ylabel("y [km]")
            ax.legend(loc="lower left", fontsize=7, framealpha=0.85)
        if peak == 0:
            ax.text(0.5, 0.5, "every agent of this level\nis predicted to have landed",
                    transform=ax.transAxes, ha="center", va="center", color="white", fontsize=9)
        ax.set_title(panel_titles[i], fontsize=9)
        fig.colorbar(image, ax=ax, orientation="horizontal", shrink=0.9,
                     label="expected agents / km²")
    fig.suptitle(title, fontsize=11)
    _save_atomic(fig, path)


def plot_timeline(path: Path, *, title: str, times_s, arrived, air_states=None, ground=None,
                  flying_times_s=None, flying_per_level=None, fleet_size: int | None = None,
                  mark_s: float | None = None) -> None:
    """Passengers and aircraft over the run.

    Top: passengers arrived so far (``arrived`` at ``times_s`` [s]); with ``air_states =
    (waiting, riding, delivered)`` the same split by their air-taxi state (stacked), and with
    ``ground = (times_s, delivered)`` SUMO's ground-taxi deliveries so far. Bottom (when
    ``flying_per_level`` ``(levels, steps)`` is given at ``flying_times_s``): agents airborne,
    stacked by flight level, against the fleet size. ``mark_s`` draws the moment the other
    figures show.
    """
    plt = _pyplot()
    air_flights = flying_per_level is not None and len(flying_times_s)
    rows = 2 if air_flights else 1
    fig, axes = plt.subplots(rows, 1, figsize=(12, 3.4 * rows + 0.6), dpi=130, sharex=True,
                             squeeze=False, layout="constrained")
    top = axes[0, 0]
    minutes = np.asarray(times_s, float) / 60.0
    if air_states is not None:
        waiting, riding, delivered = air_states
        top.stackplot(minutes, delivered, riding, waiting,
                      labels=("delivered by air taxi", "riding", "waiting at the vertiport"),
                      colors=(LANDED_GREEN, TRACK_BLUE, "#ff9f1c"), alpha=0.85, step="post")
    top.step(minutes, arrived, where="post", color="black", linewidth=1.0,
             label="arrived so far")
    if ground is not None:
        g_minutes = np.asarray(ground[0], float) / 60.0
        top.step(g_minutes, ground[1], where="post", color="#8c564b", linestyle="--",
                 linewidth=1.4, label="delivered by ground taxi (SUMO)")
    top.set_ylabel("passengers")
    top.set_ylim(bottom=0)
    top.grid(alpha=0.3)
    if air_flights:
        bottom = axes[1, 0]
        counts = np.asarray(flying_per_level, float)
        blues = plt.get_cmap("Blues")(np.linspace(0.45, 0.9, len(counts)))
        bottom.stackplot(np.asarray(flying_times_s, float) / 60.0, *counts,
                         labels=[f"flight level {f}" for f in range(len(counts))], colors=blues,
                         step="post")
        if fleet_size:
            bottom.axhline(fleet_size, color="black", linestyle=":", linewidth=1.0,
                           label=f"fleet ({fleet_size} agents)")
        bottom.set_ylabel("agents airborne")
        bottom.set_ylim(0, max(fleet_size or 0, float(counts.sum(axis=0).max(initial=0))) * 1.08
                        or 1)
        bottom.grid(alpha=0.3)
    if mark_s is not None:
        for ax in axes[:, 0]:
            ax.axvline(mark_s / 60.0, color="#555555", linestyle="--", linewidth=0.9,
                       label=f"t = {mark_s:g} s, shown by the maps")
    for ax in axes[:, 0]:  # outside on the right: the curves fill the axes
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    axes[-1, 0].set_xlabel("simulated time [min]")
    axes[-1, 0].set_xlim(left=0)
    fig.suptitle(title, fontsize=11)
    _save_atomic(fig, path)


# ----------------------------------------------------------------------------------------------
# Door to door


DOOR_COLOURS = {"access": "#8c6d31", "wait": "#e6ab02", "flight": "#1f77b4",
                "egress": "#6a3d9a", "car": "#555555", "taxi": "#ff7f0e"}


def plot_door_time_saved(path: Path, *, title: str, straight_m, saved_s, access_mode,
                         break_even_m: float | None) -> None:
    """Time saved by air over the car (car - air) against the straight door-to-door distance,
    one dot per traveller (by access mode), the least-squares line and the break-even mark."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8.5, 5.0), dpi=120)
    d_km = np.asarray(straight_m, float) / 1000.0
    saved_min = np.asarray(saved_s, float) / 60.0
    modes = np.asarray(access_mode, dtype=object)
    ok = np.isfinite(d_km) & np.isfinite(saved_min)
    markers = {"walk": ("o", "#2ca02c"), "taxi": ("s", DOOR_COLOURS["taxi"]),
               "car": ("^", DOOR_COLOURS["car"])}
    for mode, (marker, colour) in markers.items():
        pick = ok & (modes == mode)
        if pick.any():
            ax.scatter(d_km[pick], saved_min[pick], s=14, marker=marker, color=colour,
                       alpha=0.7, linewidths=0, label=f"access by {mode} (n = {pick.sum()})")
    if ok.sum() >= 3 and np.ptp(d_km[ok]) > 0:
        slope, intercept = np.polyfit(d_km[ok], saved_min[ok], 1)
        xs = np.array([d_km[ok].min(), d_km[ok].max()])
        ax.plot(xs, intercept + slope * xs, color="black", linewidth=1.2,
                label=f"least squares: {slope * 60:+.0f} s per km")
    ax.axhline(0.0, color="#999999", linewidth=0.8)
    if break_even_m is not None:
        ax.axvline(break_even_m / 1000.0, color=VERTIPORT_RED, linestyle="--", linewidth=1.2,
                   label=f"break-even {break_even_m / 1000:.1f} km")
    if not ok.any():
        ax.text(0.5, 0.5, "no traveller with both an air and a car trip", ha="center",
                transform=ax.transAxes)
    ax.set_xlabel("straight distance door to door [km]")
    ax.set_ylabel("time saved by air vs car [min] (> 0: air faster)")
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8, loc="upper left")
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    _save_atomic(fig, path)


def plot_door_legs(path: Path, *, title: str, legs_s: dict[str, float | None],
                   car_s: float | None, taxi_s: float | None, taxi_wait_s: float | None) -> None:
    """Mean door-to-door time: the air trip stacked by leg (access, wait, flight, egress)
    beside the car and the ground taxi (its wait stacked under its ride)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7.0, 4.6), dpi=120)

    def minutes(v):
        return 0.0 if v is None else float(v) / 60.0

    bottom = 0.0
    for leg, key in (("access", "access_s"), ("wait", "vertiport_wait_s"),
                     ("flight", "flight_s"), ("egress", "egress_s")):
        height = minutes(legs_s.get(key))
        ax.bar(0, height, bottom=bottom, color=DOOR_COLOURS[leg], width=0.6,
               label=f"{leg} {height:.1f} min")
        bottom += height
    ax.bar(1, minutes(car_s), color=DOOR_COLOURS["car"], width=0.6,
           label=f"car {minutes(car_s):.1f} min")
    wait = minutes(taxi_wait_s)
    ax.bar(2, wait, color="#ffbb78", width=0.6, label=f"taxi wait {wait:.1f} min")
    ax.bar(2, max(minutes(taxi_s) - wait, 0.0), bottom=wait, color=DOOR_COLOURS["taxi"],
           width=0.6, label=f"taxi ride {max(minutes(taxi_s) - wait, 0.0):.1f} min")
    ax.set_xticks([0, 1, 2], ["air taxi", "car", "ground taxi"])
    ax.set_ylabel("mean door-to-door time [min]")
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    _save_atomic(fig, path, bbox_inches="tight")


def plot_door_map(path: Path, backdrop: Backdrop, *, title: str, origin_x, origin_y, saved_s,
                  vertiport_x, vertiport_y, vertiport_ids) -> None:
    """The travellers' origins over the region, coloured by the time air saves them against
    the car (grey: no comparison), and the vertiports."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(9.0, 8.0), dpi=120)
    _draw_backdrop(fig, ax, region=backdrop.region, population=backdrop.population,
                   road_shapes=backdrop.road_shapes, road_types=backdrop.road_types,
                   land_mask=backdrop.land_mask, crossing=backdrop.crossing, muted=True)
    x, y = np.asarray(origin_x, float) / 1000.0, np.asarray(origin_y, float) / 1000.0
    saved = np.asarray(saved_s, float) / 60.0
    ok = np.isfinite(saved)
    ax.scatter(x[~ok], y[~ok], s=10, c="#bbbbbb", linewidths=0, zorder=5,
               label="no air and car trip to compare")
    if ok.any():
        limit = max(float(np.nanmax(np.abs(saved[ok]))), 1.0)
        dots = ax.scatter(x[ok], y[ok], s=16, c=saved[ok], cmap="RdYlGn", vmin=-limit,
                          vmax=limit, linewidths=0.2, edgecolors="#333333", zorder=6)
        fig.colorbar(dots, ax=ax, shrink=0.5, pad=GEOGRAPHIC_PAD,
                     label="time saved by air vs car [min]")
    vx, vy = np.asarray(vertiport_x) / 1000.0, np.asarray(vertiport_y) / 1000.0
    ax.scatter(vx, vy, s=120, marker="P", c=VERTIPORT_RED, edgecolors="white", linewidths=1.0,
               zorder=7, label="vertiports")
    for k, vid in enumerate(vertiport_ids):
        ax.annotate(vid, (vx[k], vy[k]), xytext=(6, 6), textcoords="offset points",
                    fontsize=7, color="#7f1010", zorder=8)
    width, height = backdrop.region.width_m / 1000.0, backdrop.region.height_m / 1000.0
    ax.set_xlim(0, width)
    ax.set_ylim(0, height)
    ax.set_aspect("equal")
    ax.set_xlabel(f"x [km] ({backdrop.region.crs}, offset)")
    ax.set_ylabel("y [km]")
    _geographic_ticks(ax, backdrop.region, (0, width), (0, height))
    ax.set_title(title, fontsize=10)
    _legend_below(ax)
    fig.tight_layout()
    _save_atomic(fig, path, bbox_inches="tight")


# ----------------------------------------------------------------------------------------------
# Vertiport operations and energy


def plot_pad_occupancy(path: Path, *, title: str, times_s, occupancy, vertiport_ids,
                       pads: int, holding=None, start_hour: float = 0.0) -> None:
    """Aircraft on pads over the run, one panel row per vertiport (``occupancy`` ``(m, T)`` at
    ``times_s``), the pad count as a line; ``holding`` ``(m, T)``: aircraft holding for it.
    The time axis is the run's clock of day: ``start_hour`` (the demand's) at t = 0."""
    plt = _pyplot()
    occupancy = np.asarray(occupancy, float)
    m = len(vertiport_ids)
    fig, axes = plt.subplots(m, 1, figsize=(11, 0.9 * m + 1.2), dpi=120, sharex=True,
                             squeeze=False, layout="constrained")
    hours = float(start_hour) + np.asarray(times_s, float) / 3600.0
    top = max(float(occupancy.max(initial=0)), pads, 1.0)
    if holding is not None:
        top = max(top, float(np.asarray(holding).max(initial=0)))
    for k, ax in enumerate(axes[:, 0]):
        ax.fill_between(hours, occupancy[k], step="post", color=TRACK_BLUE, alpha=0.8,
                        label="on a pad")
        if holding is not None:
            ax.step(hours, np.asarray(holding)[k], where="post", color="#d62728",
                    linewidth=0.9, label="holding for it")
        if pads:
            ax.axhline(pads, color="black", linestyle=":", linewidth=0.9, label="pads")
        ax.set_ylim(0, top * 1.1)
        ax.set_ylabel(vertiport_ids[k], rotation=0, ha="right", va="center", fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0, 0].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    axes[-1, 0].set_xlabel("time of day [h] (the run's clock: demand.start_hour at its start; "
                           "24 and beyond is the next day)")
    fig.suptitle(title, fontsize=11)
    _save_atomic(fig, path)


def plot_aircraft_charge(path: Path, *, title: str, series: dict[str, tuple], reserve: float,
                         limit: float) -> None:
    """State of charge (share of the battery) over time of a few aircraft: ``series`` maps an
    id to ``(times_s, share)``; the reserve and the charge limit as lines."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(11, 4.2), dpi=120, layout="constrained")
    for name, (times_s, share) in series.items():
        ax.plot(np.asarray(times_s, float) / 3600.0, 100 * np.asarray(share), linewidth=1.0,
                label=name)
    ax.axhline(100 * reserve, color="#d62728", linestyle="--", linewidth=1.0, label="reserve")
    ax.axhline(100 * limit, color="black", linestyle=":", linewidth=0.9, label="charge limit")
    ax.set_ylabel("state of charge [% of battery]")
    ax.set_xlabel("simulated time [h]")
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.suptitle(title, fontsize=11)
    _save_atomic(fig, path)


def plot_demand_profile(path: Path, *, title: str, hour_edges_s, arrivals, deliveries,
                        expected=None) -> None:
    """Passengers arriving and delivered per hour (bars), against the profile's expectation."""
    plt = _pyplot()
    edges = np.asarray(hour_edges_s, float) / 3600.0
    centres = (edges[:-1] + edges[1:]) / 2
    width = float(np.diff(edges).min(initial=1.0))
    fig, ax = plt.subplots(figsize=(11, 4.2), dpi=120, layout="constrained")
    ax.bar(centres - width * 0.2, arrivals, width=width * 0.4, color="#ff9f1c",
           label="arrived at a vertiport")
    ax.bar(centres + width * 0.2, deliveries, width=width * 0.4, color=LANDED_GREEN,
           label="delivered")
    if expected is not None:
        ax.step(edges, np.append(expected, expected[-1]), where="post", color="black",
                linewidth=1.0, label="expected by the profile")
    ax.set_xlabel("simulated time [h]")
    ax.set_ylabel("passengers per hour")
    ax.grid(alpha=0.3, axis="y")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.suptitle(title, fontsize=11)
    _save_atomic(fig, path)
