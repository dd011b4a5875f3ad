"""Passenger demand: per-vertiport Poisson arrivals, generated up front from the run's generator.

Each vertiport ``k`` receives passengers as a Poisson process of rate ``lambda_k`` per hour, and
each passenger's destination is uniform over the *other* vertiports (the paper draws from all
vertiports; a trip to where one already is needs no taxi, so we exclude it). Independent Poisson
processes superpose into one process of rate ``sum(lambda)`` whose arrivals pick their origin with
probability ``lambda_k / sum(lambda)``; that is how the schedule is drawn, exactly and vectorised.
A run holds the first ``count`` arrivals (the paper: 10 n).

The schedule depends only on the generator's state, so every controller of a run, and the ground
taxis of issue #5, see the same passengers.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from atnp_sumo.errors import InputError


@dataclass(frozen=True)
class Demand:
    """Passengers as parallel arrays, sorted by arrival time."""

    time_s: np.ndarray  # (P,) [s] arrival at the origin vertiport
    origin: np.ndarray  # (P,) int vertiport index
    destination: np.ndarray  # (P,) int vertiport index, != origin

    def __len__(self) -> int:
        return len(self.time_s)

    def ids(self) -> list[str]:
        return [f"p{j}" for j in range(len(self))]


def poisson_demand(rates_per_h: np.ndarray, count: int, rng: np.random.Generator,
                   *, start_s: float = 0.0) -> Demand:
    """The first ``count`` passengers of independent Poisson arrivals at each vertiport."""
    rates = np.asarray(rates_per_h, dtype=float)
    if rates.ndim != 1 or len(rates) < 2:
        raise ValueError(f"need the rates of >= 2 vertiports, got shape {rates.shape}")
    if not np.all(np.isfinite(rates)) or np.any(rates < 0) or rates.sum() <= 0:
        raise ValueError("rates must be finite, >= 0, and not all zero")
    if count < 0:
        raise ValueError(f"count must be >= 0, got {count}")
    total_per_s = rates.sum() / 3600.0
    gaps = rng.exponential(1.0 / total_per_s, size=count)
    time_s = start_s + np.cumsum(gaps)
    origin = rng.choice(len(rates), size=count, p=rates / rates.sum())
    # Uniform over the other m - 1 vertiports: shift by 1..m-1 modulo m.
    destination = (origin + 1 + rng.integers(0, len(rates) - 1, size=count)) % len(rates)
    return Demand(time_s, origin.astype(np.int64), destination.astype(np.int64))


# Hourly multipliers of the network's arrival rate, mean 1, hour 0 = midnight to 1 am: the shape
# of the US National Household Travel Survey 2017's person trips by start hour (FHWA, "Summary
# of Travel Trends: 2017 NHTS", the trips-by-start-time chart), read off in percent of the
# day's trips and rounded, with its morning (7-8 am) and evening (4-6 pm) peaks.
_NHTS_2017_PERCENT = (0.5, 0.3, 0.2, 0.2, 0.4, 1.2, 3.2, 6.2, 5.9, 4.9, 5.2, 5.9, 6.4, 6.2, 6.6,
                      7.6, 8.2, 8.4, 6.6, 4.9, 3.8, 2.9, 2.0, 1.1)
DIURNAL = np.asarray(_NHTS_2017_PERCENT) / np.mean(_NHTS_2017_PERCENT)


def gravity_weights(rates_per_h, x, y, exponent: float) -> np.ndarray:
    """(m, m) destination probabilities: row ``o`` is ``rate_d * D_od ** -exponent`` over the
    other vertiports ``d``, normalised (a vertiport's arrival rate stands for its population)."""
    rates = np.asarray(rates_per_h, float)
    d = np.hypot(np.subtract.outer(x, x), np.subtract.outer(y, y))
    np.fill_diagonal(d, 1.0)
    w = rates[None, :] * d ** -float(exponent)
    np.fill_diagonal(w, 0.0)
    return w / w.sum(axis=1, keepdims=True)


def profiled_demand(rates_per_h: np.ndarray, rng: np.random.Generator, *, count: int = 0,
                    duration_s: float = 0.0, profile=None, start_hour: int = 0,
                    destination_weights: np.ndarray | None = None) -> Demand:
    """Poisson arrivals whose network rate follows ``profile`` (24 hourly multipliers, hour
    ``start_hour`` first; None = constant), by time rescaling: unit-rate arrivals in the
    integrated intensity, mapped back through its piecewise-linear inverse. Either the first
    ``count`` arrivals or all of ``duration_s``. Origins as :func:`poisson_demand`;
    destinations uniform over the other vertiports, or drawn from ``destination_weights``
    (row per origin, e.g. :func:`gravity_weights`)."""
    rates = np.asarray(rates_per_h, dtype=float)
    m = len(rates)
    if m < 2 or not np.all(np.isfinite(rates)) or np.any(rates < 0) or rates.sum() <= 0:
        raise ValueError("need the finite, non-negative rates of >= 2 vertiports, not all zero")
    hourly = np.ones(24) if profile is None else np.asarray(profile, float)
    if hourly.shape != (24,) or not np.all(np.isfinite(hourly)) or np.any(hourly < 0) \
            or hourly.sum() <= 0:
        raise ValueError("a profile is 24 finite multipliers >= 0, not all zero")
    per_hour = np.roll(hourly, -int(start_hour)) * rates.sum()  # arrivals in each hour
    if count <= 0 and duration_s <= 0:
        raise ValueError("give a count or a duration")
    hours = int(np.ceil(duration_s / 3600.0)) if duration_s > 0 else None
    if hours is None:  # enough whole days for `count` arrivals, with a wide margin
        days = int(np.ceil((count + 10 * np.sqrt(count) + 10) / per_hour.sum())) + 1
        hours = 24 * days
    knots = np.concatenate([[0.0], np.cumsum(np.resize(per_hour, hours))])  # at whole hours
    total = knots[-1] if duration_s <= 0 else np.interp(duration_s / 3600.0,
                                                        np.arange(hours + 1), knots)
    if count > 0:
        integrated = np.cumsum(rng.exponential(1.0, size=count))
    else:
        integrated = np.empty(0)
        mean = float(total)
        while not len(integrated) or integrated[-1] < total:
            more = rng.exponential(1.0, size=int(mean + 10 * np.sqrt(mean) + 10))
            start = integrated[-1] if len(integrated) else 0.0
            integrated = np.concatenate([integrated, start + np.cumsum(more)])
        integrated = integrated[integrated < total]
    # Invert the integrated intensity (hours with no arrivals are skipped over).
    time_s = 3600.0 * np.interp(integrated, knots, np.arange(hours + 1))
    n = len(time_s)
    origin = rng.choice(m, size=n, p=rates / rates.sum()).astype(np.int64)
    if destination_weights is None:
        destination = (origin + 1 + rng.integers(0, m - 1, size=n)) % m
    else:
        cdf = np.cumsum(destination_weights, axis=1)
        cdf /= cdf[:, -1:]  # exactly 1 at the end: an origin's own column is never drawn
        u = rng.random(n)
        destination = np.minimum((u[:, None] >= cdf[origin]).sum(axis=1), m - 1)
    return Demand(time_s, origin, destination.astype(np.int64))


def read_hourly_table(scenario, key: str, header: list[str], what: str
                      ) -> tuple[Path, list[list[str]]]:
    """The CSV the scenario key ``key`` names (relative to the scenario folder), checked to
    exist, to read and to start with ``header``; (its path, its rows, the header first). The
    hourly files of the demand profile and of the wind share it; each checks its own rows."""
    spec = scenario[key]
    path = scenario.directory / spec
    if not path.is_file():
        raise InputError(f"{what} not found", file=scenario.source, key=key, value=spec)
    try:
        rows = list(csv.reader(path.read_text(encoding="utf-8").splitlines()))
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(f"cannot read: {error}", file=path) from None
    if not rows or [c.strip() for c in rows[0]] != header:
        raise InputError(f"the first line must be '{','.join(header)}'", file=path)
    return path, rows
