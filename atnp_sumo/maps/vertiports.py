"""Vertiport maps (the paper's Algorithm GenerateVertiports) and per-vertiport arrival rates.

Generation, for ``m`` vertiports over a :class:`~atnp_sumo.maps.population.PopulationGrid`:

1. Each vertiport should serve ``target = total / m`` people.
2. Vertiport ``k`` is drawn from the *remaining* population: a cell is picked with probability
   proportional to its remaining people, and the vertiport is put at a uniformly random point
   inside that cell (not at the centre, so layouts are not locked to the grid lattice).
3. Its circle is the smallest circle centred on the vertiport that holds ``target`` remaining
   people, never wider than ``max_radius_m``. **Cells count whole, by their centre**: a cell is
   inside a circle of radius ``r`` when its centre is within ``r``. So the radius is found exactly
   by sorting the cell-centre distances and taking the cumulative sum of remaining people: it is
   the distance of the first cell at which the sum reaches ``target``, and every cell at that
   distance or nearer is inside (ties included). A circle that would pass the cap takes every
   remaining person whose cell centre is within the cap, and its radius is the distance of the
   farthest such cell; in short, the radius is always the smallest one holding
   ``min(target, remaining people within the cap)``.
4. The remaining population inside the circle is zeroed ("served"), and the next vertiport is
   drawn.

Choices the paper leaves open, made here:

- **Separation.** No two vertiports are closer than ``min_separation_m`` (default the paper's
  landing radius of 1.7 km: closer vertiports would make landing ambiguous). A draw that lands
  too close to a placed vertiport is rejected and redrawn (the rejection conditions the draw; it
  does not reshape the distribution elsewhere).
- **Exhaustion.** Whole-cell circles usually take a little more than ``target``, so the remaining
  population can run out before all ``m`` are placed, or what remains can lie entirely within
  ``min_separation_m`` of placed vertiports. Then the vertiport is drawn instead in proportion to
  the *original* population (any populated cell, still at least ``min_separation_m`` from the
  others); its circle is grown on the remaining grid as usual, which normally holds nobody, giving
  ``served_radius_m = 0`` and ``served_population = 0``. So exactly ``m`` vertiports always come
  back, every one in a cell populated in the original grid, and the served populations never sum
  to more than the total.
- **Failure.** If ``_MAX_DRAWS`` draws from each distribution are all rejected, the grid cannot
  hold ``m`` vertiports that far apart (in practice), and a ``ValueError`` says so.

Arrival rates (the paper: "in proportion to a vertiport's population density"): the original grid
is smoothed with a Gaussian kernel (``smoothing_m``, default 2 km, zero outside the grid), read at
each vertiport by bilinear interpolation between cell centres, and scaled so the rates sum to the
network rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from atnp_sumo.maps.population import PopulationGrid

#: Paper's vertiport landing radius d_land [m]: the default minimum vertiport separation.
LANDING_RADIUS_M = 1700.0
#: Default Gaussian sigma [m] of the density that arrival rates follow.
DEFAULT_SMOOTHING_M = 2000.0
#: A vertiport's density is raised to at least this fraction of the densest one's (rates > 0).
RATE_FLOOR_FRACTION = 0.01
#: Draws tried per vertiport from each distribution (remaining, then original) before giving up.
_MAX_DRAWS = 4096
#: Draws taken from the generator at a time while looking for an acceptable point.
_BATCH = 64
#: Relative slack when comparing a cumulative population with the target (float round-off).
_REL_TOL = 1e-12


@dataclass(frozen=True)
class VertiportMap:
    """``m`` vertiports as parallel arrays, in the order they were generated."""

    x: np.ndarray  # (m,) [m] region-frame x
    y: np.ndarray  # (m,) [m] region-frame y
    served_radius_m: np.ndarray  # (m,) [m] radius of the circle grown for the vertiport
    served_population: np.ndarray  # (m,) people zeroed by that circle

    def __post_init__(self):
        arrays = [np.asarray(getattr(self, name), dtype=np.float64)
                  for name in ("x", "y", "served_radius_m", "served_population")]
        if any(a.ndim != 1 or a.shape != arrays[0].shape for a in arrays):
            raise ValueError("x, y, served_radius_m and served_population must be 1-D and "
                             f"equally long, got shapes {[a.shape for a in arrays]}")
        for name, a in zip(("x", "y", "served_radius_m", "served_population"), arrays,
                           strict=True):
            a.flags.writeable = False
            object.__setattr__(self, name, a)

    def __len__(self) -> int:
        return int(self.x.shape[0])


def _check_real(name: str, value, *, minimum: float = 0.0, strict: bool = True) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    value = float(value)
    ok = value > minimum if strict else value >= minimum
    if not (math.isfinite(value) and ok):
        raise ValueError(f"{name} must be finite and {'>' if strict else '>='} {minimum}, "
                         f"got {value!r}")
    return value


def _check_int(name: str, value, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")
    return int(value)


def _draw_point(weights, cell_x0, cell_y0, cell_m, placed_x, placed_y, min_sep, rng,
                is_land=None):
    """A point drawn cell-proportional-to-``weights`` then uniform in the cell, at least
    ``min_sep`` from every placed point and on land (when ``is_land`` is given); ``None`` if
    ``_MAX_DRAWS`` draws were all rejected."""
    cdf = np.cumsum(weights)
    total = cdf[-1]
    if not total > 0.0:
        return None
    last = len(cdf) - 1
    for _ in range(_MAX_DRAWS // _BATCH):
        u = rng.random((3, _BATCH))
        # side="right": a zero-weight cell (equal consecutive cdf values) is never picked.
        cell = np.minimum(np.searchsorted(cdf, u[0] * total, side="right"), last)
        px = cell_x0[cell] + u[1] * cell_m
        py = cell_y0[cell] + u[2] * cell_m
        d2 = (px[:, None] - placed_x[None, :]) ** 2 + (py[:, None] - placed_y[None, :]) ** 2
        accept = np.all(d2 >= min_sep * min_sep, axis=1)
        if is_land is not None:
            accept &= np.asarray(is_land(px, py), dtype=bool)
        ok = np.flatnonzero(accept)
        if ok.size:
            return float(px[ok[0]]), float(py[ok[0]])
    return None


def _grow_circle(cx, cy, remaining, x, y, target, max_radius):
    """Smallest whole-cell circle at (x, y) holding ``min(target, people within max_radius)``.

    ``cx, cy, remaining`` are flat arrays over cells. Returns (radius, indices of the cells inside
    that hold people, people inside).
    """
    d2 = (cx - x) ** 2 + (cy - y) ** 2
    near = np.flatnonzero((d2 <= max_radius * max_radius) & (remaining > 0.0))
    if near.size == 0:
        return 0.0, near, 0.0
    order = np.argsort(d2[near], kind="stable")
    near = near[order]
    cum = np.cumsum(remaining[near])
    goal = min(target, float(cum[-1]))
    i = min(int(np.searchsorted(cum, goal * (1.0 - _REL_TOL), side="left")), near.size - 1)
    r2 = d2[near[i]]
    # Cells tied at the radius are inside too: the circle is closed.
    j = int(np.searchsorted(d2[near], r2, side="right"))
    inside = near[:j]
    return math.sqrt(float(r2)), inside, float(cum[j - 1])


def generate_vertiports(
    grid: PopulationGrid,
    m: int,
    rng: np.random.Generator,
    *,
    min_separation_m: float = LANDING_RADIUS_M,
    max_radius_m: float | None = None,
    is_land=None,
) -> VertiportMap:
    """Algorithm GenerateVertiports: ``m`` vertiports drawn from the population (module docstring).

    ``max_radius_m`` caps each served circle (default a quarter of the grid's longer side, so a
    draw in a sparse area cannot zero most of the map); it must be at least one cell side so a
    circle always takes the cell its vertiport stands in. Raises ``ValueError`` for ``m < 2``,
    ``m`` above the number of populated cells, an empty grid, or a grid that cannot hold ``m``
    vertiports ``min_separation_m`` apart. Deterministic for a given ``rng`` state.

    ``is_land(x, y) -> bool array``, when given, rejects draws that fall on water (a coastal
    cell is partly sea: a vertiport must stand on its land part), like the separation rule.
    """
    if not isinstance(grid, PopulationGrid):
        raise ValueError(f"grid must be a PopulationGrid, got {type(grid).__name__}")
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    m = _check_int("m (number of vertiports)", m, 2)
    min_sep = _check_real("min_separation_m", min_separation_m, strict=False)
    cell_m = grid.cell_m
    rows, cols = grid.shape
    if max_radius_m is None:
        max_radius = max(rows, cols) * cell_m / 4.0
        max_radius = max(max_radius, cell_m)
    else:
        max_radius = _check_real("max_radius_m", max_radius_m)
        if max_radius < cell_m:
            raise ValueError(f"max_radius_m must be >= the cell side {cell_m} m, got {max_radius}")

    people = grid.people.ravel()
    populated = np.flatnonzero(people > 0.0)
    total = float(people[populated].sum())
    if not total > 0.0:
        raise ValueError("the population grid is empty (total population 0)")
    if m > populated.size:
        raise ValueError(f"m = {m} vertiports but only {populated.size} populated cells")

    # Work over the populated cells only: the others never hold a vertiport or a person.
    original = people[populated]
    remaining = original.copy()
    row, col = np.divmod(populated, cols)
    cell_x0 = grid.x0 + col * cell_m  # west edge of each cell
    cell_y0 = grid.y0 + row * cell_m  # south edge
    cx = cell_x0 + 0.5 * cell_m
    cy = cell_y0 + 0.5 * cell_m
    target = total / m

    xs = np.empty(m)
    ys = np.empty(m)
    radius = np.empty(m)
    served = np.empty(m)
    for k in range(m):
        placed_x, placed_y = xs[:k], ys[:k]
        point = _draw_point(remaining, cell_x0, cell_y0, cell_m, placed_x, placed_y, min_sep, rng,
                            is_land)
        if point is None:
            point = _draw_point(original, cell_x0, cell_y0, cell_m, placed_x, placed_y,
                                min_sep, rng, is_land)
        if point is None:
            raise ValueError(
                f"could not place vertiport {k + 1} of {m} at least {min_sep:g} m from the "
                f"others after {_MAX_DRAWS} draws; use fewer vertiports or a smaller separation")
        xs[k], ys[k] = point
        radius[k], inside, served[k] = _grow_circle(cx, cy, remaining, xs[k], ys[k], target,
                                                    max_radius)
        remaining[inside] = 0.0
    return VertiportMap(xs, ys, radius, served)


def sample_density(grid: PopulationGrid, x, y, *, smoothing_m: float = DEFAULT_SMOOTHING_M):
    """People per km^2 of ``grid`` smoothed by a Gaussian of sigma ``smoothing_m`` (0: none),
    read at frame points by bilinear interpolation between cell centres.

    Outside the grid counts as nobody (``mode="constant"``). Within half a cell of the grid edge
    the value of the nearest edge cell centre is used. Points outside the grid raise ValueError.
    """
    smoothing_m = _check_real("smoothing_m", smoothing_m, strict=False)
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if x.shape != y.shape or not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise ValueError("x and y must be finite and equally shaped")
    row, _ = grid.cell_of(x, y)
    if np.any(row < 0):
        raise ValueError("every point must lie inside the population grid")
    density = grid.density_per_km2()
    if smoothing_m > 0.0:
        density = ndimage.gaussian_filter(density, sigma=smoothing_m / grid.cell_m,
                                          mode="constant", cval=0.0)
    rows, cols = grid.shape
    # Fractional (row, col) with cell centres at integers.
    fr = np.clip((y - grid.y0) / grid.cell_m - 0.5, 0.0, rows - 1)
    fc = np.clip((x - grid.x0) / grid.cell_m - 0.5, 0.0, cols - 1)
    return ndimage.map_coordinates(density, np.stack([fr.ravel(), fc.ravel()]), order=1,
                                   mode="nearest").reshape(x.shape)


def arrival_rates(
    grid: PopulationGrid,
    x,
    y,
    network_rate_per_h: float,
    *,
    smoothing_m: float = DEFAULT_SMOOTHING_M,
) -> np.ndarray:
    """Passenger arrival rate lambda_k [1/h] of each vertiport at (x[k], y[k]).

    Proportional to the smoothed population density at the vertiport (:func:`sample_density`)
    and summing to ``network_rate_per_h``. Each density is first raised to at least
    ``RATE_FLOOR_FRACTION`` of the largest one, so every rate is > 0 (and if every density is 0
    the rates are equal).
    """
    rate = _check_real("network_rate_per_h", network_rate_per_h)
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if x.ndim != 1 or x.size < 1:
        raise ValueError(f"x and y must be non-empty 1-D arrays, got shape {x.shape}")
    density = sample_density(grid, x, y, smoothing_m=smoothing_m)
    top = float(density.max())
    weight = np.ones_like(density) if not top > 0.0 else np.maximum(
        density, RATE_FLOOR_FRACTION * top)
    return rate * weight / weight.sum()


def nominal_network_rate_per_h(
    side_m: float, speed_m_s: float, n_agents: int, scale: float = 1.0
) -> float:
    """The paper's nominal network-wide passenger arrival rate [1/h].

    A trip is taken to last the time to fly two thirds of the map side at ``speed_m_s``; each agent
    then makes ``3600 / trip_s`` trips an hour, the fleet ``n_agents`` times that, and ``scale``
    (the arrival-rate scale factor) multiplies the result. E.g. NYC, 40 km at 90 m/s: a trip is
    26,667 m / 90 m/s = 296.3 s, so 12.15 trips per hour per agent.
    """
    side_m = _check_real("side_m", side_m)
    speed = _check_real("speed_m_s", speed_m_s)
    n = _check_int("n_agents", n_agents, 1)
    scale = _check_real("scale", scale)
    trip_s = (2.0 / 3.0) * side_m / speed
    return 3600.0 / trip_s * n * scale
