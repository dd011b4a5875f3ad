"""Flight level selection by predicted airspace density (the paper's "Flight Level Selection").

Prediction
----------
Over a lookahead of ``K = round(lookahead_s / dt)`` steps (200 s / 10 s = 20) every airborne
agent is predicted to fly the greedy plan toward its current target
(:func:`atnp_sumo.air.kinematics.greedy_rollout`; an airborne agent without a target flies straight
on), and every departing agent from its vertiport on the bearing to its target (the greedy
takeoff). Sample ``k = 1..K`` is the position at ``t + k dt``, when the simulator checks conflicts.
In a wind (``world.wind``) the predictions fly it, crabbing as the greedy plan does, with the wind
of the decision's moment on each agent's level (a departure: level 0's, whichever level it gets).
An agent counts at a sample while it is still airborne there: from the sample after the one at
which it is first strictly within d_land of its target it has landed and no longer counts (an
airborne agent already within d_land lands this step and never counts). Holding patterns, MCTS
manoeuvres, re-assignments and the trajectory planner's orbit escape are not predicted; the spread
below stands for them.

The agent's position at sample ``k`` is a Gaussian ``N(p_k, sigma_k^2 I)`` with

    sigma_k = sigma0_m + sigma_growth_m_per_s * k * dt   [m]

Defaults: ``sigma0_m = 463 m`` (LOS / 2: at sample 1 the plan is nearly certain, and a LOS-wide
blob is the smallest spread that still "sees" a neighbour within LOS) and ``sigma_growth_m_per_s
= 7.5 m/s``, so ``sigma = 538 m`` at 10 s and 1,963 m (about 2 LOS) at 200 s. That is the size of
the deviations the planners produce within 200 s: one MCTS avoidance step (0.4 rad for one 900 m
step, then the greedy turn back) shifts an agent about 0.7 km sideways and a two-step one about
2 km, and the detour shows up as a similar along-track delay.

Density and risk
----------------
The level-``f`` density at sample ``k`` is ``rho_fk(x) = sum_a N(x; p_ak, sigma_k^2 I)``
[agents/m^2] over the agents counting on level ``f`` (the paper's density grid; drawn by
:func:`density_grids`). A candidate path ``c_k`` is uncertain in the same way, so the expected
number of level-``f`` agents within the LOS distance ``r`` of the candidate at sample ``k`` is,
for ``r`` small against the spread, ``pi r^2 E[rho_fk(X)]`` with ``X ~ N(c_k, sigma_k^2 I)``.
The overlap of two Gaussians is a Gaussian with the summed variance, so exactly

    E[pi r^2 rho_fk(X)] = sum_a  r^2 / (4 sigma_k^2) * exp(-|c_k - p_ak|^2 / (4 sigma_k^2)).

The **risk** of a path on level ``f`` is this sum over the samples at which the candidate is still
airborne: the expected number of (other agent, sample) pairs within LOS over the lookahead,
unitless ("expected LOS agent-steps"). Two agents crossing at right angles at the same time score
about 0.5 (crossing 100 s ahead, sigma = 1.2 km) to 1.1 (10 s ahead, sigma = 538 m); two taking off
together on the same route score 4.3 over the 20 samples (0.74 at the first, 0.06 at the last).
The small-disc form over-counts when the spread is close to LOS (two coincident agents at sigma =
538 m score 0.74 where the exact disc probability is 1 - exp(-0.74) = 0.52); it is exact in the
limit of wide spreads and keeps the risk a plain sum of Gaussians. The risk is tied to dt = 10 s
(a finer step samples more often and scores proportionally more).

**The decision uses this closed form** (no grid). The reference, :func:`pair_risk`, sums it
densely over all pairs; the default engine (:mod:`atnp_sumo.control.density_kernel`, compiled)
skips the pairs whose term is below 1e-16 (farther apart than about 12 sigma), which at city
scale is most of them, and agrees with the reference to rounding.
:func:`grid_path_risk` reads the same risk off :func:`density_grids`; the tests check that the
two agree within the grid's discretisation error.

Decision
--------
Departing agents are taken one at a time, in order of the passenger they serve (on board, else the
one assigned to them): the longest-waiting passenger (earliest arrival) first, agents serving no
passenger last, ties by agent index. Each agent gets the level with the least risk along its own
path; levels within ``tie_tolerance`` of the least risk count as equal and the lowest of them wins
(an empty sky gives level 0). If even that risk is above ``hold_threshold`` the agent is held on
the ground for this step (-1) and adds nothing; otherwise its path is added to the chosen level
before the next agent decides. Holding applies with a single flight level too (the paper's
holding "for traffic to pass"); ``hold_threshold = inf`` never holds.

Defaults: ``hold_threshold = 4.0`` expected LOS agent-steps (about a same-route companion for the
whole lookahead, or several well-timed crossings), ``tie_tolerance = 1e-3``. The threshold trades
safety for delay. On the New York map (12 vertiports, 100 agents, 1,000 passengers, greedy
assignment and trajectories, 3 seeds) it cut LOS / NMAC events per agent-hour from 73 / 17 (one
level, no holding) to 34 / 2.0 at the cost of a 5 % longer run and a mean trip ratio of 1.13; with
two levels, 22 / 1.4 against 37 / 8.5 for random levels at a trip ratio of 1.01. A threshold of 2
halves the LOS rate again on one level but stretches trips by 60 %.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from atnp_sumo.air.kinematics import greedy_rollout, ground_heading
from atnp_sumo.air.policy import FlightLevelPolicy
from atnp_sumo.air.world import AirWorld
from atnp_sumo.threads import kernel_threads

LOOKAHEAD_S = 200.0  # [s] the paper's flight level lookahead
SIGMA0_M = 463.0  # [m] spread of the prediction at lookahead 0 (LOS / 2)
SIGMA_GROWTH_M_PER_S = 7.5  # [m/s] growth of the spread with the lookahead time
HOLD_THRESHOLD = 4.0  # [expected LOS agent-steps] hold when the best level's risk is above this
TIE_TOLERANCE = 1e-3  # [expected LOS agent-steps] risks this close count as equal
CELL_M = 500.0  # [m] density grid cell (plots and the grid cross-check only)

ENGINES = ("compiled", "reference")  # control/density_kernel.py, or pair_risk (numpy, dense)
_STRAIGHT_ON_M = 1e7  # [m] a target this far ahead along the heading = fly straight


#: a problem this large (departures' paths x airborne aircraft x samples: about 1,000 x 5,000 x
#: 20 at 10,000 aircraft) spreads the rows of both tables over numba's threads (the same
#: tables to the bit: 1.9x on two cores for that step's airborne table); below it the threads
#: gain little (3,000 aircraft: about 3 million) and would compete with a sweep's other runs
PARALLEL_MIN_TERMS = 20_000_000


@dataclass(frozen=True)
class _MutualTable:
    """One step's departures' paths against each other: ``table[a, b]`` for the paths with
    sorted keys ``keys`` (vertiport, target), their samples, and the spread and LOS used."""

    keys: np.ndarray
    positions: np.ndarray
    airborne: np.ndarray
    sigmas: np.ndarray
    los_m: float
    table: np.ndarray


@dataclass(frozen=True)
class Prediction:
    """Predicted greedy paths of some agents over ``K`` lookahead samples."""

    agents: np.ndarray  # (n,) agent indices
    positions: np.ndarray  # (K, n, 2) [m] position at t + (k + 1) dt
    airborne: np.ndarray  # (K, n) bool: the agent still flies (counts) at that sample
    #: [s] world time of the state it was predicted from (nan: unknown, never reused as a sky)
    made_at_s: float = math.nan

    def prefix(self, steps: int) -> Prediction:
        """The first ``steps`` samples: exactly :func:`predict` over ``steps`` from the same
        state (the rollout and the airborne flags of sample ``k`` depend only on samples
        before it, never on the horizon)."""
        if steps > self.positions.shape[0]:
            raise ValueError(f"a prediction over {self.positions.shape[0]} samples has no "
                             f"prefix of {steps}")
        return Prediction(self.agents, self.positions[:steps], self.airborne[:steps],
                          self.made_at_s)


def lookahead_steps(lookahead_s: float, dt_s: float) -> int:
    """Number of lookahead samples ``round(lookahead_s / dt_s)``, at least 1."""
    _check_positive(lookahead_s, "lookahead_s")
    _check_positive(dt_s, "dt_s")
    return max(1, round(lookahead_s / dt_s))


def step_sigmas(steps: int, dt_s: float, sigma0_m: float = SIGMA0_M,
                sigma_growth_m_per_s: float = SIGMA_GROWTH_M_PER_S) -> np.ndarray:
    """Spread [m] ``sigma0 + growth * k * dt`` of samples ``k = 1..steps``, shape ``(steps,)``."""
    _check_positive(sigma0_m, "sigma0_m")
    if not (math.isfinite(sigma_growth_m_per_s) and sigma_growth_m_per_s >= 0):
        raise ValueError(f"sigma_growth_m_per_s must be finite and >= 0, "
                         f"got {sigma_growth_m_per_s!r}")
    return sigma0_m + sigma_growth_m_per_s * dt_s * np.arange(1, int(steps) + 1)


def predict(world: AirWorld, agents, steps: int, engine: str = "compiled") -> Prediction:
    """Greedy paths of ``agents`` (indices) over ``steps`` samples, from the current state.

    Airborne agents fly on from where they are; grounded agents take off from their vertiport on
    the bearing to their target, as the greedy plan does this step. An agent without a target
    flies straight on (airborne) or stands still (grounded, which never takes off). ``engine``:
    :func:`~atnp_sumo.air.kinematics.greedy_rollout`'s (the same bits).
    """
    f, p = world.fleet, world.params
    agents = _check_agents(agents, f.n)
    x, y = f.x[agents], f.y[agents]
    target = f.target[agents]
    has_target = target >= 0
    flying = f.grounded_at[agents] < 0
    heading = f.heading[agents].copy()
    tx = np.where(has_target, world.vertiport_x[np.maximum(target, 0)], 0.0)
    ty = np.where(has_target, world.vertiport_y[np.maximum(target, 0)], 0.0)
    ground = ~flying & has_target
    wind = world.wind_of(agents)
    heading[ground] = ground_heading(x[ground], y[ground], tx[ground], ty[ground],
                                     wind=None if wind is None else (wind[0][ground],
                                                                     wind[1][ground]),
                                     speed=p.speed_m_s)
    tx = np.where(has_target, tx, x + _STRAIGHT_ON_M * np.cos(heading))
    ty = np.where(has_target, ty, y + _STRAIGHT_ON_M * np.sin(heading))
    positions, landed = greedy_rollout(x, y, heading, tx, ty, steps=int(steps),
                                       speed=p.speed_m_s, dt=p.dt_s, omega_max=p.omega_max_rad_s,
                                       d_land=p.landing_radius_m, wind=wind, engine=engine)
    # Landed at sample k (first within d_land at or before it) -> on the ground from k + 1 on.
    airborne = np.empty_like(landed)
    if steps:
        near_now = np.hypot(tx - x, ty - y) < p.landing_radius_m
        # A flying agent within d_land now lands this step; a departing one always flies step 1.
        airborne[0] = np.where(flying, ~near_now, has_target)
        airborne[1:] = ~landed[:-1]
        airborne[1:] &= airborne[0]
    return Prediction(agents, positions, airborne, float(world.t))


def pair_risk(cand: Prediction, other: Prediction, sigmas, los_m: float) -> np.ndarray:
    """Risk between each candidate path and each other agent's path, shape ``(c, o)``.

    ``sum_k [both airborne at k] r^2/(4 sigma_k^2) exp(-|c_k - p_k|^2 / (4 sigma_k^2))``: the
    expected number of samples at which the other agent is within ``los_m`` of the candidate, both
    positions Gaussian with spread ``sigmas[k]`` (see the module docstring).
    """
    sigmas = np.asarray(sigmas, dtype=np.float64)
    steps = cand.positions.shape[0]
    if other.positions.shape[0] != steps or sigmas.shape != (steps,):
        raise ValueError("candidate, other and sigmas must have the same number of samples")
    _check_positive(los_m, "los_m")
    out = np.zeros((cand.agents.size, other.agents.size))
    if not out.size:
        return out
    term = np.empty_like(out)
    for k in range(steps):
        ci = cand.airborne[k]
        oi = other.airborne[k]
        if not (ci.any() and oi.any()):
            continue
        inv = 1.0 / (4.0 * sigmas[k] ** 2)
        cx, cy = cand.positions[k, :, 0], cand.positions[k, :, 1]
        ox, oy = other.positions[k, :, 0], other.positions[k, :, 1]
        np.subtract.outer(cx, ox, out=term)
        np.square(term, out=term)
        dy = np.subtract.outer(cy, oy)
        np.square(dy, out=dy)
        term += dy
        term *= -inv
        np.exp(term, out=term)
        term *= (los_m**2 * inv * ci)[:, None]
        term *= oi[None, :]
        out += term
    return out


def density_grids(world: AirWorld, level: int, steps: int, cell_m: float = CELL_M,
                  extent=None, *, sigma0_m: float = SIGMA0_M,
                  sigma_growth_m_per_s: float = SIGMA_GROWTH_M_PER_S) -> np.ndarray:
    """The paper's density grids of one flight level [agents/m^2], shape ``(steps, rows, cols)``.

    ``grids[k, i, j]`` is ``rho(x_j, y_i)`` at sample ``k + 1`` (t + (k + 1) dt): the sum of the
    airborne level-``level`` agents' Gaussians evaluated at the cell centre ``x_j = x_min +
    (j + 1/2) cell_m``, ``y_i = y_min + (i + 1/2) cell_m`` (row 0 is the southern edge: plot with
    ``origin="lower"``). ``extent = (x_min, x_max, y_min, y_max)`` [m], by default the
    vertiports' bounding box widened by 5 km; the grid covers it with whole cells.
    """
    _check_positive(cell_m, "cell_m")
    p = world.params
    x0, x1, y0, y1 = _grid_extent(world, extent)
    xc = x0 + (np.arange(max(1, math.ceil((x1 - x0) / cell_m))) + 0.5) * cell_m
    yc = y0 + (np.arange(max(1, math.ceil((y1 - y0) / cell_m))) + 0.5) * cell_m
    sigmas = step_sigmas(steps, p.dt_s, sigma0_m, sigma_growth_m_per_s)
    f = world.fleet
    agents = np.flatnonzero(f.flying & (f.level == level))
    pred = predict(world, agents, steps)
    grids = np.zeros((int(steps), yc.size, xc.size))
    for k in range(int(steps)):
        keep = pred.airborne[k]
        if keep.any():
            pos = pred.positions[k, keep]
            gx = _gauss_1d(xc, pos[:, 0], sigmas[k])  # (a, cols)
            gy = _gauss_1d(yc, pos[:, 1], sigmas[k])  # (a, rows)
            grids[k] = gy.T @ gx
    return grids


def grid_path_risk(grids, path, airborne, sigmas, los_m: float, cell_m: float,
                   extent) -> float:
    """The risk of ``path`` (shape ``(K, 2)``) read off density ``grids`` (``(K, rows, cols)``).

    ``pi r^2 sum_k [airborne_k] sum_cells rho_k(cell) N(cell; c_k, sigma_k^2) cell_m^2``: the
    grid form of :func:`pair_risk` summed over the agents in the grid (``extent`` as given to
    :func:`density_grids`; it must be an explicit 4-tuple here).
    """
    grids = np.asarray(grids, dtype=np.float64)
    path = np.asarray(path, dtype=np.float64)
    x0, _, y0, _ = (float(v) for v in extent)
    steps, rows, cols = grids.shape
    xc = x0 + (np.arange(cols) + 0.5) * cell_m
    yc = y0 + (np.arange(rows) + 0.5) * cell_m
    total = 0.0
    for k in range(steps):
        if airborne[k]:
            gx = _gauss_1d(xc, path[k:k + 1, 0], sigmas[k])[0]
            gy = _gauss_1d(yc, path[k:k + 1, 1], sigmas[k])[0]
            total += float(gy @ grids[k] @ gx)
    return math.pi * los_m**2 * cell_m**2 * total


class DensityLevel(FlightLevelPolicy):
    """The paper's density-based flight level selection with holding (module docstring).

    After each :meth:`choose`, ``last_order`` holds the positions in ``departing`` in the order
    they were decided and ``last_risk`` the ``(len(departing), F)`` risks each saw when deciding.
    ``engine``: ``"compiled"`` (:mod:`atnp_sumo.control.density_kernel`, one path per vertiport
    and destination) or ``"reference"`` (:func:`pair_risk`, dense numpy, one row per agent).
    """

    name = "density"

    def __init__(self, *, lookahead_s: float = LOOKAHEAD_S, sigma0_m: float = SIGMA0_M,
                 sigma_growth_m_per_s: float = SIGMA_GROWTH_M_PER_S,
                 hold_threshold: float = HOLD_THRESHOLD, tie_tolerance: float = TIE_TOLERANCE,
                 cell_m: float = CELL_M, engine: str = "compiled"):
        _check_positive(lookahead_s, "lookahead_s")
        step_sigmas(1, 1.0, sigma0_m, sigma_growth_m_per_s)  # validates both
        if math.isnan(hold_threshold) or hold_threshold < 0:
            raise ValueError(f"hold_threshold must be >= 0 (inf = never hold), "
                             f"got {hold_threshold!r}")
        if not (math.isfinite(tie_tolerance) and tie_tolerance >= 0):
            raise ValueError(f"tie_tolerance must be finite and >= 0, got {tie_tolerance!r}")
        _check_positive(cell_m, "cell_m")
        if engine not in ENGINES:
            raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
        self.engine = engine
        if engine == "compiled":
            from atnp_sumo.control import density_kernel

            density_kernel.warm_up()
        self.lookahead_s = float(lookahead_s)
        self.sigma0_m = float(sigma0_m)
        self.sigma_growth_m_per_s = float(sigma_growth_m_per_s)
        self.hold_threshold = float(hold_threshold)
        self.tie_tolerance = float(tie_tolerance)
        self.cell_m = float(cell_m)
        self.last_order = np.empty(0, np.int64)
        self.last_risk = np.empty((0, 0))
        #: the airborne traffic's prediction of the last :meth:`choose` (every flying agent,
        #: this policy's lookahead), for a hold rule deciding right after it (HoldingLevel,
        #: which clears it once the rule has decided)
        self.last_sky: Prediction | None = None
        #: a cost per flight level added to the risks when a level is chosen (not when holding
        #: is decided): the noise-aware choice (noise.level_weight_per_db); None = the paper's
        self.level_cost = None
        #: the last step's departures' paths against each other (see _mutual_table)
        self._last_mutual: _MutualTable | None = None
        #: agents never held at a :meth:`choose`, whatever their risk; None = none. A hold rule
        #: that bounds holds sets it through HoldingLevel for one call, which clears it after
        #: (a value set by hand on a wrapped selection is overwritten)
        self.must_leave: np.ndarray | None = None

    def sigmas(self, dt_s: float) -> np.ndarray:
        """Spread [m] of each lookahead sample for a step of ``dt_s``."""
        steps = lookahead_steps(self.lookahead_s, dt_s)
        return step_sigmas(steps, dt_s, self.sigma0_m, self.sigma_growth_m_per_s)

    def grids(self, world: AirWorld, level: int, extent=None) -> np.ndarray:
        """:func:`density_grids` of ``level`` with this policy's lookahead, spread and cell."""
        steps = lookahead_steps(self.lookahead_s, world.params.dt_s)
        return density_grids(world, level, steps, self.cell_m, extent, sigma0_m=self.sigma0_m,
                             sigma_growth_m_per_s=self.sigma_growth_m_per_s)

    def order(self, world: AirWorld, departing: np.ndarray) -> np.ndarray:
        """Positions in ``departing`` in decision order (longest-waiting passenger first)."""
        f, pax = world.fleet, world.passengers
        served = np.where(f.passenger[departing] >= 0, f.passenger[departing],
                          f.assigned[departing])
        since = np.full(departing.size, np.inf)
        has = served >= 0
        since[has] = pax.time_s[served[has]]
        return np.lexsort((departing, since))

    def _choose_compiled(self, world: AirWorld, departing, sky, sky_level, order, sigmas,
                         must_leave):
        # The same decision with control/density_kernel.py. Departing agents stand at their
        # vertiport and take off toward their target, so agents sharing both share a path:
        # each distinct path is predicted and scored once (at city scale hundreds of held
        # agents share a few dozen).
        from atnp_sumo.control import density_kernel

        f, p = world.fleet, world.params
        key = f.grounded_at[departing] * (world.m + 1) + f.target[departing] + 1
        keys, first, path_of = np.unique(key, return_index=True, return_inverse=True)
        path_of = path_of.reshape(-1)
        paths = predict(world, departing[first], sigmas.size)
        c = np.ascontiguousarray
        path_pos, path_air = c(paths.positions), c(paths.airborne)
        sky_pos, sky_air = c(sky.positions), c(sky.airborne)
        threaded = (first.size * sky_air.shape[1] * sigmas.size >= PARALLEL_MIN_TERMS
                    and kernel_threads() > 1)
        level_risk = (density_kernel.level_risk_parallel if threaded
                      else density_kernel.level_risk)
        risk = level_risk(path_pos, path_air, sky_pos, sky_air, sky_level.astype(np.int64),
                          int(p.flight_levels), sigmas, p.los_m)
        mutual = self._mutual_table(keys, path_pos, path_air, sigmas, float(p.los_m), threaded)
        cost = (np.zeros(int(p.flight_levels)) if self.level_cost is None
                else np.asarray(self.level_cost, dtype=np.float64))
        return density_kernel.decide(risk, mutual, path_of.astype(np.int64),
                                     order.astype(np.int64), self.hold_threshold,
                                     self.tie_tolerance, cost, must_leave)

    def _mutual_table(self, keys, pos, air, sigmas, los_m, threaded=False):
        # The paths against each other, the last step's entries reused where both paths are
        # the same to the bit (a held departure asks again with the path it had: at 10,000
        # aircraft about 85 % of the paths of a step were in the step before). Keys only find
        # the candidates; the equality of the samples is what makes an entry reusable.
        from atnp_sumo.control import density_kernel

        reuse = np.full(keys.size, -1, np.int64)
        last = self._last_mutual
        if (last is not None and last.los_m == los_m and last.keys.size
                and np.array_equal(last.sigmas, sigmas)):
            at = np.minimum(np.searchsorted(last.keys, keys), last.keys.size - 1)
            found = np.flatnonzero(last.keys[at] == keys)
            same = ((last.positions[:, at[found]] == pos[:, found]).all(axis=(0, 2))
                    & (last.airborne[:, at[found]] == air[:, found]).all(axis=0))
            reuse[found[same]] = at[found[same]]
        path_mutual = (density_kernel.path_mutual_parallel if threaded
                       else density_kernel.path_mutual)
        table = path_mutual(pos, air, sigmas, los_m, reuse,
                            last.table if last is not None else np.zeros((0, 0)))
        # copies: a caller that later changes its arrays in place must not leave a stale table
        self._last_mutual = _MutualTable(keys, pos.copy(), air.copy(), sigmas.copy(), los_m,
                                         table)
        return table

    def choose(self, world: AirWorld, departing: np.ndarray) -> np.ndarray:
        f, p = world.fleet, world.params
        departing = _check_agents(departing, f.n)
        if (f.grounded_at[departing] < 0).any():
            raise ValueError("departing agents must be grounded")
        levels_n = int(p.flight_levels)
        airborne = np.flatnonzero(f.flying)
        sky_level = f.level[airborne]
        if sky_level.size and sky_level.max() >= levels_n:
            raise ValueError(f"an airborne agent flies at level {sky_level.max()}, but there are "
                             f"only {levels_n} flight levels")
        sigmas = self.sigmas(p.dt_s)
        steps = sigmas.size
        sky = predict(world, airborne, steps, self.engine)
        self.last_sky = sky
        order = self.order(world, departing)
        must_leave = (np.zeros(departing.size, bool) if self.must_leave is None
                      else np.isin(departing, self.must_leave))
        if self.engine == "compiled":
            chosen, seen = self._choose_compiled(world, departing, sky, sky_level, order,
                                                 sigmas, must_leave)
            self.last_order = order
            self.last_risk = seen
            return chosen
        cand = predict(world, departing, steps, self.engine)
        # Risk from the airborne agents, per level: (d, F).
        on_level = (sky_level[:, None] == np.arange(levels_n)[None, :]).astype(np.float64)
        risk = pair_risk(cand, sky, sigmas, p.los_m) @ on_level
        mutual = pair_risk(cand, cand, sigmas, p.los_m)  # (d, d), added as agents commit
        seen = np.empty_like(risk)
        chosen = np.full(departing.size, -1, dtype=np.int64)
        for i in order:
            r = risk[i]
            seen[i] = r
            best = r.min()
            if best > self.hold_threshold and not must_leave[i]:
                continue
            if self.level_cost is not None:
                r = r + self.level_cost
                best = r.min()
            level = int(np.flatnonzero(r <= best + self.tie_tolerance)[0])
            chosen[i] = level
            risk[:, level] += mutual[:, i]
        self.last_order = order
        self.last_risk = seen
        return chosen


# ----------------------------------------------------------------------------------------------
# Helpers


def _gauss_1d(centres, means, sigma):
    """(len(means), len(centres)) 1-D normal densities [1/m]."""
    d = centres[None, :] - np.asarray(means)[:, None]
    return np.exp(-0.5 * (d / sigma) ** 2) / (math.sqrt(2.0 * math.pi) * sigma)


def _grid_extent(world: AirWorld, extent):
    if extent is None:
        pad = 5000.0
        return (float(world.vertiport_x.min()) - pad, float(world.vertiport_x.max()) + pad,
                float(world.vertiport_y.min()) - pad, float(world.vertiport_y.max()) + pad)
    x0, x1, y0, y1 = (float(v) for v in extent)
    if not (x1 > x0 and y1 > y0):
        raise ValueError(f"extent must be (x_min, x_max, y_min, y_max) with max > min, "
                         f"got {extent!r}")
    return x0, x1, y0, y1


def _check_agents(agents, n: int) -> np.ndarray:
    agents = np.asarray(agents)
    if agents.size and not np.issubdtype(agents.dtype, np.integer):
        raise ValueError(f"agent indices must be integers, got dtype {agents.dtype}")
    agents = agents.astype(np.int64, copy=False).reshape(-1)
    if agents.size and (agents.min() < 0 or agents.max() >= n):
        raise ValueError(f"agent indices must lie in 0..{n - 1}")
    # ascending (as np.flatnonzero gives them) is distinct; else count them, in linear time
    if agents.size > 1 and not (agents[1:] > agents[:-1]).all():
        seen = np.zeros(n, bool)
        seen[agents] = True
        if np.count_nonzero(seen) != agents.size:
            raise ValueError("agent indices must be distinct")
    return agents


def _check_positive(value, name: str) -> None:
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
