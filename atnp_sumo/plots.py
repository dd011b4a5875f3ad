"""Figures drawn from arrays (matplotlib, Agg backend, PNG). No SUMO here."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_scenario_map(path: Path, *, title: str, region, population, road_shapes, road_types,
                      vertiport_x, vertiport_y, rates, vertiport_ids, land_mask=None) -> None:
    """The paper's map figure: population density, roads and vertiports sized by arrival rate,
    axes in kilometres of the region frame with longitude/latitude ticks on the opposite axes."""
    plt = _pyplot()
    from matplotlib.collections import LineCollection
    from matplotlib.colors import LogNorm

    side_km = region.side_m / 1000.0
    fig, ax = plt.subplots(figsize=(9, 8.2), dpi=110)
    extent = [0, side_km, 0, side_km]
    if land_mask is not None:
        ax.imshow(np.where(land_mask, 1.0, np.nan), origin="lower", extent=extent,
                  cmap="Greys", vmin=0, vmax=8, interpolation="nearest")
    density = population.density_per_km2()
    shown = np.where(density >= 50.0, density, np.nan)
    image = ax.imshow(shown, origin="lower", extent=extent, cmap="YlOrRd",
                      norm=LogNorm(vmin=50.0, vmax=max(100.0, float(np.nanmax(density)))),
                      interpolation="nearest", alpha=0.85)
    fig.colorbar(image, ax=ax, shrink=0.7, label="people / km²")
    for kind, colour, width in (("arterial", "#666666", 0.35), ("freeway", "#1f4e9c", 1.0)):
        lines = [s / 1000.0 for s, t in zip(road_shapes, road_types, strict=True) if t == kind]
        if lines:
            ax.add_collection(LineCollection(lines, colors=colour, linewidths=width,
                                             label=f"{kind} roads", zorder=2))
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
