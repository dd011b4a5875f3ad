"""The noise exposure of a run (``[noise] enabled``): accumulated step by step, then written.

:class:`NoiseRecorder` observes an :class:`~atnp_sumo.runs.airrun.AirRun` like the
:class:`~atnp_sumo.runs.recorder.AirRecorder`: after each step it adds every aircraft's straight
segment of the step and the step's take-offs and landings to a
:class:`~atnp_sumo.air.noise.NoiseExposure` over the population grid that placed the vertiports.
:meth:`NoiseRecorder.finish` writes ``noise-exposure.csv`` (one row per populated cell) and
returns the summary's ``noise`` block. The model: :mod:`atnp_sumo.air.noise`, docs/wind-noise.md.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np

from atnp_sumo.air.noise import NoiseExposure, NoiseParams
from atnp_sumo.air.sim import StepReport
from atnp_sumo.files import atomic_write_text

NOISE_FILE = "noise-exposure.csv"
NOISE_COLUMNS = ("cell_x", "cell_y", "lon", "lat", "people", "lden_db", "lmax_db",
                 "overflights")
LDEN_LIMIT_DB = 55.0  # the EU's reporting threshold for Lden (Directive 2002/49/EC)
LMAX_LIMIT_DB = 65.0


def noise_params(scenario) -> NoiseParams:
    keys = ("cruise_db", "cruise_reference_m", "terminal_db", "terminal_reference_m",
            "terminal_s", "terminal_height_m", "absorption_db_per_km", "cutoff_m",
            "overflight_db")
    return NoiseParams(**{k: scenario[f"noise.{k}"] for k in keys},
                       start_hour=scenario["demand.start_hour"])


class NoiseRecorder:
    """The noise exposure of ``run`` over its map's population grid."""

    def __init__(self, run, out_dir: Path):
        self.run = run
        self.directory = Path(out_dir)
        grid = run.table.population
        rows, cols = grid.shape
        self.grid = grid
        self.exposure = NoiseExposure(noise_params(run.scenario), rows=rows, cols=cols,
                                      cell_m=grid.cell_m, x0=grid.x0, y0=grid.y0)
        f = run.world.fleet
        self._x, self._y = f.x.copy(), f.y.copy()
        self._t = run.world.t
        self.finished = False
        run.observers.append(self.record)

    def record(self, report: StepReport) -> None:
        w = self.run.world
        f = w.fleet
        moved = np.flatnonzero(f.flying)
        if len(report.landed):
            moved = np.union1d(moved, report.landed)
        # (every step, even with nobody airborne: a pass ends when its aircraft is gone)
        self.exposure.add_segments(self._t, report.t_end, moved, self._x[moved],
                                   self._y[moved], f.x[moved], f.y[moved],
                                   self.run.level_altitude_m(f.level[moved]))
        took_off = np.asarray(report.took_off, dtype=np.int64)
        if len(took_off):
            self.exposure.add_terminal(self._t, self._x[took_off], self._y[took_off])
        if len(report.landed):
            self.exposure.add_terminal(report.t_end, f.x[report.landed], f.y[report.landed])
        self._x[:], self._y[:] = f.x, f.y
        self._t = report.t_end

    def cells(self) -> dict[str, np.ndarray]:
        """The populated cells' columns of ``noise-exposure.csv`` (row-major order: south to
        north, west to east)."""
        grid, e = self.grid, self.exposure
        row, col = np.nonzero(grid.people > 0)
        cx = grid.x0 + (col + 0.5) * grid.cell_m
        cy = grid.y0 + (row + 0.5) * grid.cell_m
        lon, lat = self.run.table.region.to_lonlat(cx, cy)
        return {"cell_x": cx, "cell_y": cy, "lon": np.asarray(lon), "lat": np.asarray(lat),
                "people": grid.people[row, col], "lden_db": e.lden_db()[row, col],
                "lmax_db": e.lmax[row, col], "overflights": e.overflights[row, col]}

    def finish(self) -> dict:
        """Write ``noise-exposure.csv``; the summary's ``noise`` block. Idempotent."""
        cells = self.cells()
        if not self.finished:
            atomic_write_text(self.directory / NOISE_FILE, exposure_csv(cells))
            self.finished = True
        return noise_summary(cells, self.exposure)


def exposure_csv(cells: dict[str, np.ndarray]) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(NOISE_COLUMNS)

    def level(v):  # nothing heard: empty
        return f"{v:.2f}" if np.isfinite(v) else ""

    for k in range(len(cells["people"])):
        writer.writerow([f"{cells['cell_x'][k]:.1f}", f"{cells['cell_y'][k]:.1f}",
                         f"{cells['lon'][k]:.6f}", f"{cells['lat'][k]:.6f}",
                         f"{cells['people'][k]:.1f}", level(cells["lden_db"][k]),
                         level(cells["lmax_db"][k]), int(cells["overflights"][k])])
    return out.getvalue()


def noise_summary(cells: dict[str, np.ndarray], exposure: NoiseExposure) -> dict:
    """The ``noise`` block: people at or above 55 dB Lden and 65 dB Lmax, the population-
    weighted (energy-mean) Lden and the mean overflights per person."""
    people = cells["people"]
    total = float(people.sum())
    lden, lmax = cells["lden_db"], cells["lmax_db"]
    heard = np.isfinite(lden)
    if total > 0 and heard.any():
        weighted = float(10.0 * np.log10(np.sum(people[heard] * 10.0 ** (lden[heard] / 10.0))
                                         / total))
    else:
        weighted = None
    return {
        "people_lden_above_55_db": round(float(people[heard & (lden >= LDEN_LIMIT_DB)].sum()),
                                         1),
        "people_lmax_above_65_db": round(float(people[np.isfinite(lmax)
                                                      & (lmax >= LMAX_LIMIT_DB)].sum()), 1),
        "population_weighted_lden_db": None if weighted is None else round(weighted, 2),
        "overflights_per_person_mean": (round(float(np.sum(people * cells["overflights"])
                                                    / total), 4) if total > 0 else None),
        "people": round(total, 1),
        "cells": int(people.size),
        "days": exposure.days(),
        "max_lden_db": round(float(lden[heard].max()), 2) if heard.any() else None,
        "max_lmax_db": (round(float(lmax[np.isfinite(lmax)].max()), 2)
                        if np.isfinite(lmax).any() else None),
    }
