"""``noise-exposure.csv`` read back, and ``noise-map.png``: the run's Lden over the population.

The file (written by :mod:`atnp_sumo.runs.noise`) has one row per populated cell of the
population grid, with the columns ``cell_x, cell_y, lon, lat, people, lden_db, lmax_db,
overflights`` (levels empty where nothing was heard).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from atnp_sumo.errors import InputError

FILE_NAME = "noise-exposure.csv"
COLUMNS = ("cell_x", "cell_y", "lon", "lat", "people", "lden_db", "lmax_db", "overflights")


def read_noise_exposure(path: Path) -> dict[str, np.ndarray]:
    """The file's columns as float arrays (NaN where a level is empty); a malformed file is an
    :class:`~atnp_sumo.errors.InputError` naming it and the line."""
    try:
        with open(path, newline="", encoding="utf-8") as handle:
            rows = list(csv.reader(handle))
    except OSError as exc:
        raise InputError(f"cannot read ({exc.strerror or exc})", file=path) from None
    except UnicodeDecodeError:
        raise InputError("not a UTF-8 text file", file=path) from None
    if not rows or tuple(c.strip() for c in rows[0]) != COLUMNS:
        raise InputError(f"the first line must be {','.join(COLUMNS)}", file=path)
    values = np.full((len(rows) - 1, len(COLUMNS)), np.nan)
    for k, row in enumerate(rows[1:]):
        if len(row) != len(COLUMNS):
            raise InputError(f"line {k + 2}: expected {len(COLUMNS)} fields", file=path,
                             value=",".join(row))
        try:
            values[k] = [float(v) if v.strip() else math.nan for v in row]
        except ValueError:
            raise InputError(f"line {k + 2}: not a number", file=path,
                             value=",".join(row)) from None
    return {name: values[:, i] for i, name in enumerate(COLUMNS)}


def plot_noise_map(path: Path, cells: dict[str, np.ndarray], *, title: str, vertiport_x,
                   vertiport_y, limit_db: float = 55.0) -> None:
    """Two panels over the region: people per cell, and Lden per cell with the cells at or
    above ``limit_db`` outlined in cyan and the vertiports as red dots."""
    from atnp_sumo.output.plots import _pyplot, _save_atomic

    plt = _pyplot()
    x, y = cells["cell_x"], cells["cell_y"]
    unique = np.unique(x)
    cell = float(np.min(np.diff(unique))) if unique.size > 1 else 1000.0
    x0, y0 = x.min() - cell / 2, y.min() - cell / 2
    cols = int(round((x.max() - x0) / cell + 0.5))
    rows = int(round((y.max() - y0) / cell + 0.5))
    j = np.round((x - x0) / cell - 0.5).astype(int)
    i = np.round((y - y0) / cell - 0.5).astype(int)
    people = np.full((rows, cols), np.nan)
    lden = np.full((rows, cols), np.nan)
    people[i, j] = cells["people"]
    lden[i, j] = cells["lden_db"]
    extent = (x0 / 1e3, (x0 + cols * cell) / 1e3, y0 / 1e3, (y0 + rows * cell) / 1e3)
    fig, axes = plt.subplots(1, 2, figsize=(13, 6), constrained_layout=True)
    shown = people.copy()
    shown[~(shown > 0)] = np.nan
    im = axes[0].imshow(np.log10(shown), origin="lower", extent=extent, cmap="Greys")
    fig.colorbar(im, ax=axes[0], shrink=0.8, label="people per cell (log10)")
    axes[0].set_title("population")
    heard = np.isfinite(lden)
    if heard.any():
        top = float(np.nanmax(lden))
        im = axes[1].imshow(lden, origin="lower", extent=extent, cmap="inferno",
                            vmin=max(top - 40.0, 0.0), vmax=top)
        fig.colorbar(im, ax=axes[1], shrink=0.8, label="Lden [dB(A)]")
        loud = np.where(heard & (lden >= limit_db), 1.0, 0.0)
        if loud.any():
            # at the cells' centres (imshow's extent is their outer edges)
            xs = extent[0] + (np.arange(cols) + 0.5) * (extent[1] - extent[0]) / cols
            ys = extent[2] + (np.arange(rows) + 0.5) * (extent[3] - extent[2]) / rows
            axes[1].contour(xs, ys, loud, levels=[0.5], colors="cyan", linewidths=0.8)
    axes[1].set_title(f"Lden (cyan: {limit_db:g} dB and above)")
    for ax in axes:
        ax.plot(np.asarray(vertiport_x) / 1e3, np.asarray(vertiport_y) / 1e3, "o", color="red",
                markersize=4)
        ax.set_xlabel("x [km]")
        ax.set_ylabel("y [km]")
        ax.set_aspect("equal")
    fig.suptitle(title)
    _save_atomic(fig, path)
