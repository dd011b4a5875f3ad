"""Figures drawn from arrays (matplotlib, Agg backend, PNG). No SUMO here."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


LAND_COLOUR = "#f2efe6"
WATER_COLOUR = "#c9dff0"


def plot_scenario_map(path: Path, *, title: str, region, population, road_shapes, road_types,
                      vertiport_x, vertiport_y, rates, vertiport_ids, land_mask=None,
                      crossing=None) -> None:
    """The paper's map figure: population density, roads and vertiports sized by arrival rate,
    axes in kilometres of the region frame with longitude/latitude ticks on the opposite axes."""
    plt = _pyplot()
    from matplotlib.collections import LineCollection
    from matplotlib.colors import LogNorm

    side_km = region.side_m / 1000.0
    fig, ax = plt.subplots(figsize=(9, 8.2), dpi=110)
    extent = [0, side_km, 0, side_km]
    if land_mask is not None:
        from matplotlib.colors import ListedColormap

        ax.imshow(land_mask.astype(float), origin="lower", extent=extent,
                  cmap=ListedColormap([WATER_COLOUR, LAND_COLOUR]), vmin=0, vmax=1,
                  interpolation="nearest")
    density = population.density_per_km2()
    shown = np.where(density >= 100.0, density, np.nan)
    image = ax.imshow(shown, origin="lower", extent=extent, cmap="YlOrRd",
                      norm=LogNorm(vmin=100.0, vmax=max(1000.0, float(np.nanmax(density)))),
                      interpolation="nearest", alpha=0.7)
    fig.colorbar(image, ax=ax, shrink=0.7, label="people / km² (GeoNames-derived grid)")
    crossing = np.zeros(len(road_shapes), bool) if crossing is None else np.asarray(crossing)
    styles = (("arterial", "#7a7a7a", 0.25, "arterial roads"),
              ("freeway", "#1f3f8c", 1.1, "freeways"))
    for kind, colour, width, label in styles:
        lines = [s / 1000.0 for s, t, c in zip(road_shapes, road_types, crossing, strict=True)
                 if t == kind and not c]
        if lines:
            ax.add_collection(LineCollection(lines, colors=colour, linewidths=width,
                                             label=label, zorder=2))
    bridges = [s / 1000.0 for s, c in zip(road_shapes, crossing, strict=True) if c]
    if bridges:
        ax.add_collection(LineCollection(bridges, colors="#8e24aa", linewidths=1.8,
                                         label="bridges and tunnels", zorder=3))
    rates = np.asarray(rates, float)
    sizes = 40.0 + 360.0 * rates / max(rates.max(), 1e-9)
    ax.scatter(np.asarray(vertiport_x) / 1000.0, np.asarray(vertiport_y) / 1000.0, s=sizes,
               c="#d62728", edgecolors="white", linewidths=1.2, zorder=4,
               label="vertiports (area ∝ arrival rate)")
    for k, vid in enumerate(vertiport_ids):
        ax.annotate(f"{vid}\n{rates[k]:.0f}/h", (vertiport_x[k] / 1000.0, vertiport_y[k] / 1000.0),
                    xytext=(6, 6), textcoords="offset points", fontsize=7, zorder=5)
    ax.set_xlim(0, side_km)
    ax.set_ylim(0, side_km)
    ax.set_xlabel(f"x [km] ({region.crs}, offset)")
    ax.set_ylabel("y [km]")
    ax.set_title(title)
    ax.legend(loc="lower right", fontsize=8, framealpha=0.9)
    # Geographic ticks along the top and right, through pyproj.
    ticks = np.linspace(0, side_km, 5)
    lon_top, _ = region.to_lonlat(ticks * 1000.0, np.full_like(ticks, region.side_m))
    _, lat_right = region.to_lonlat(np.full_like(ticks, region.side_m), ticks * 1000.0)
    top = ax.secondary_xaxis("top")
    top.set_xticks(ticks, [f"{v:.2f}°" for v in lon_top])
    right = ax.secondary_yaxis("right")
    right.set_yticks(ticks, [f"{v:.2f}°" for v in lat_right])
    ax.set_aspect("equal")
    fig.tight_layout()
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    tmp.replace(path)


def plot_comparison(path: Path, series: dict[str, tuple[np.ndarray, np.ndarray]],
                    title: str) -> None:
    """Air vs ground: cumulative distributions of passenger wait and door-to-door time.

    ``series`` maps a mode name to (waits [s], door-to-door times [s])."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), dpi=110)
    colours = {"air": "#1f77b4", "ground": "#ff7f0e"}
    for ax, k, label in ((axes[0], 0, "wait at the vertiport [min]"),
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
        ax.legend(fontsize=8, loc="lower right")
    fig.suptitle(title)
    fig.tight_layout()
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    tmp.replace(path)
