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

from dataclasses import dataclass

import numpy as np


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
