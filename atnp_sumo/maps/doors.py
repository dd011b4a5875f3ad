"""Where door-to-door travellers live and go: points drawn from the population grid.

A point is drawn in two stages, both from the run's one generator: a cell with probability
proportional to its people, then a uniform position inside that cell. Origins and destinations
are independent draws (a trip's two ends follow where people are, not each other).
"""

from __future__ import annotations

import numpy as np

from atnp_sumo.maps.population import PopulationGrid


def draw_points(population: PopulationGrid, count: int, rng: np.random.Generator
                ) -> tuple[np.ndarray, np.ndarray]:
    """``count`` population-weighted points (x, y) [m] in the region frame."""
    if count < 0:
        raise ValueError(f"count must be >= 0, got {count}")
    people = population.people.ravel()
    total = people.sum()
    if not total > 0:
        raise ValueError("the population grid holds nobody: no door-to-door trips to draw")
    cells = rng.choice(len(people), size=count, p=people / total)
    row, col = np.divmod(cells, population.shape[1])
    offset = rng.random((count, 2))
    x = population.x0 + (col + offset[:, 0]) * population.cell_m
    y = population.y0 + (row + offset[:, 1]) * population.cell_m
    return x, y
