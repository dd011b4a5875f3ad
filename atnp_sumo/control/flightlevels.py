"""Flight level baselines: one level for everyone, or a uniformly random one per takeoff."""

from __future__ import annotations

import numpy as np

from atnp_sumo.air.policy import FlightLevelPolicy
from atnp_sumo.air.world import AirWorld


class SingleLevel(FlightLevelPolicy):
    """Everyone flies at level 0 (the paper's main tables use a single level)."""

    name = "single"


class RandomLevel(FlightLevelPolicy):
    """A level drawn uniformly for each takeoff, from the run's generator."""

    name = "random"

    def __init__(self, rng: np.random.Generator):
        self.rng = rng

    def choose(self, world: AirWorld, departing: np.ndarray) -> np.ndarray:
        return self.rng.integers(0, world.params.flight_levels, size=len(departing))
