"""Ground-hold rules (``control.hold``): which departures wait on the ground for traffic.

The flight-level controller (``control.flight_level``) says *where* a departure flies; the hold
rule says *whether* it leaves this step. Four rules:

``threshold`` (the default, by issue 25's test; the rule before that issue)
    Inside the density selection (:mod:`atnp_sumo.control.density`): a departure whose best
    level's risk exceeds ``control.hold_threshold`` expected LOS agent-steps is held. It exists
    only there: with ``single`` or ``random`` levels nothing is held, as before.

``authors``
    The rule of the authors' public code, ``matching/lookahead_matching.py`` (class
    ``LookaheadMatching.match``) of github.com/alex-vesel/uam-planning, re-implemented:
    :class:`AuthorsHold`.

``metered`` (for city-scale fleets: docs/controllers.md)
    Departure metering, after air traffic management's ground-delay programmes (the default for
    a while, until issue 25's test found more LOS than ``threshold`` at NYC 100 / 16):
    :class:`MeteredHold`. It bounds every hold, releases holders first held, first served, and
    keeps the predicted number of aircraft per cell and level under a capacity; with density
    levels it also holds, within the same bound, what the threshold rule would hold
    (``control.hold_risk``).

``off``
    Nobody is held (the density selection's threshold is then infinite).

``authors`` and ``metered`` act after the flight-level controller, whichever it is
(:class:`HoldingLevel` wraps it), so ``single`` with ``metered`` meters; ``metered`` also
tells the density selection which departures have reached the bound, so that its risk no
longer holds them. The controller chose the level of every departure it did not hold itself as
if all of those left (each adds its path for the ones after it); the rule then holds some. A
departure that blocks a pad others hold for is released by the simulator whatever the rule
says (:mod:`atnp_sumo.air.sim`): on the level its controller chose, or, if the controller
held it (the density selection's risk), on its level of least risk, as under ``threshold``;
and ground holding for a full vertiport (``air.operations``) comes
before every rule and is not bounded by them.
"""

from __future__ import annotations

import math

import numpy as np

from atnp_sumo.air.policy import FlightLevelPolicy
from atnp_sumo.air.world import AirWorld
from atnp_sumo.control.density import Prediction, lookahead_steps, predict

RULES = ("threshold", "authors", "metered", "off")
ENGINES = ("compiled", "reference")  # the meter's release loop: holding_kernel, or plain Python

AUTHORS_CELL_M = 1000.0  # [m] their grid: one cell per km of map
AUTHORS_STEPS = 20  # their ``sim_steps``: 20 steps of 10 s ahead

METER_CELL_M = 2000.0  # [m] side of a metering cell (about two LOS distances)
METER_CAPACITY = 6  # aircraft per cell, level and lookahead sample
METER_MAX_HOLD_S = 60.0  # [s] the longest an aircraft is metered on the ground
METER_RISK = 4.0  # [expected LOS agent-steps] with density levels, hold above this risk too
METER_LOOKAHEAD_S = 60.0  # [s] how far ahead the meter counts a track


class HoldRule:
    """Decides which departures to hold, after their levels were chosen. ``hold`` returns a
    bool mask over ``departing``; ``levels`` may be read (the level each would fly). ``sky``,
    when given, is :func:`~atnp_sumo.control.density.predict` of every flying agent from the
    current state over at least the rule's samples (the density selection's, made this step):
    a rule may use its prefix instead of predicting the same tracks again."""

    name = "off"

    def hold(self, world: AirWorld, departing: np.ndarray, levels: np.ndarray,
             sky: Prediction | None = None) -> np.ndarray:
        return np.zeros(departing.size, bool)


def sky_prediction(world: AirWorld, airborne: np.ndarray, steps: int,
                   shared: Prediction | None) -> Prediction:
    """``predict(world, airborne, steps)``: the prefix of ``shared`` when it predicts the same
    agents from the same moment (``made_at_s == world.t``) over at least ``steps`` samples,
    else predicted anew. The moment and the agents only guard against a prediction handed on
    by mistake (the caller hands on this step's, :class:`HoldingLevel`); they cannot tell a
    state changed in between."""
    if (shared is not None and shared.made_at_s == world.t
            and shared.positions.shape[0] >= steps
            and np.array_equal(shared.agents, airborne)):
        return shared.prefix(steps)
    return predict(world, airborne, steps)


class HoldingLevel(FlightLevelPolicy):
    """A flight-level controller followed by a hold rule: held departures get level -1.

    Attributes of the controller (``last_risk``, ``last_order``, ``level_cost``, ``name``) read
    and write through, so the simulator and the noise-aware costs see the controller itself.
    ``last_chosen`` is the controller's own choice at the last call, the rule's holds included
    (-1 where the controller held a departure itself): the level a departure the simulator
    releases anyway (a pad-blocker) flies. The
    controller's ``last_sky`` is handed to the rule and cleared after it (None between calls).
    """

    def __init__(self, levels: FlightLevelPolicy, rule: HoldRule):
        object.__setattr__(self, "inner", levels)
        object.__setattr__(self, "rule", rule)
        object.__setattr__(self, "last_chosen", np.empty(0, np.int64))

    @property
    def name(self) -> str:
        return self.inner.name

    def __getattr__(self, name):
        # Only reached for names not on the wrapper. Before __init__ ran (copy, pickle), there
        # is no inner to ask: reading it here again would recurse without end.
        if name in ("inner", "rule", "last_chosen") or (
                name.startswith("__") and name.endswith("__")):
            raise AttributeError(name)
        return getattr(self.inner, name)

    def __setattr__(self, name, value):
        setattr(self.inner, name, value)

    def choose(self, world: AirWorld, departing: np.ndarray) -> np.ndarray:
        departing = np.asarray(departing, np.int64).reshape(-1)
        shares = hasattr(self.inner, "last_sky")
        if shares:
            self.inner.last_sky = None  # only this call's prediction may be handed on
        # A rule that bounds holds tells a controller that holds by itself (the density
        # selection's risk) which departures it may no longer keep.
        bounds = hasattr(self.rule, "due") and hasattr(self.inner, "must_leave")
        try:
            if bounds and departing.size:
                self.inner.must_leave = departing[self.rule.due(world, departing)]
            levels = np.asarray(self.inner.choose(world, departing), np.int64)
            object.__setattr__(self, "last_chosen", levels)
            levels = levels.copy()
            if departing.size:
                going = levels >= 0
                if hasattr(self.rule, "record"):
                    self.rule.record(world, departing[~going])
                held = np.zeros(departing.size, bool)
                # The controller predicted the airborne traffic from this very state (nothing
                # moves between the two calls): the rule reads that prediction, not redo it.
                sky = self.inner.last_sky if shares else None
                held[going] = self.rule.hold(world, departing[going], levels[going], sky)
                levels[held] = -1
        finally:
            if shares:
                self.inner.last_sky = None  # no prediction outlives the call it was made in
            if bounds:
                self.inner.must_leave = None
        return levels


# ----------------------------------------------------------------------------------------------
# The authors' rule


def opencv_gaussian_kernel(sigma: float) -> np.ndarray:
    """The 1-D kernel OpenCV's ``GaussianBlur(img, (0, 0), sigma)`` uses on a float image:
    ``ksize = round(8 sigma + 1) | 1`` taps of ``exp(-d^2 / (2 sigma^2))``, summing to 1."""
    size = int(np.rint(8.0 * sigma + 1.0)) | 1
    d = np.arange(size) - (size - 1) / 2
    g = np.exp(-d * d / (2.0 * sigma * sigma))
    return g / g.sum()


def authors_sigmas(steps: int) -> np.ndarray:
    """Their blur per lookahead step ``t = 0..steps-1``: ``sigma_t = 3 t / steps + 1`` cells."""
    return 3.0 * np.arange(steps) / steps + 1.0


def _kernel_lookup(sigmas):
    """Per step, the kernel and its half width: ``value(d) = g[d + half]`` for ``|d| <= half``."""
    kernels = [opencv_gaussian_kernel(s) for s in sigmas]
    return kernels, [(k.size - 1) // 2 for k in kernels]


def authors_pair_scores(cand_cells, other_cells, other_counts, sigmas) -> np.ndarray:
    """``out[c, o] = sum_t [other counts at t] g_t(dx) g_t(dy)``: what other aircraft ``o``
    adds to candidate ``c``'s score, cells ``(steps, n, 2)`` integers, ``other_counts``
    ``(steps, o)`` bool. Offsets beyond the kernel's half width add 0 (OpenCV's kernel ends
    there)."""
    kernels, halves = _kernel_lookup(sigmas)
    steps = cand_cells.shape[0]
    out = np.zeros((cand_cells.shape[1], other_cells.shape[1]))
    for t in range(steps):
        g, half = kernels[t], halves[t]
        dx = cand_cells[t, :, 0][:, None] - other_cells[t, :, 0][None, :]
        dy = cand_cells[t, :, 1][:, None] - other_cells[t, :, 1][None, :]
        inside = (np.abs(dx) <= half) & (np.abs(dy) <= half) & other_counts[t][None, :]
        gx = g[np.clip(dx + half, 0, 2 * half)]
        gy = g[np.clip(dy + half, 0, 2 * half)]
        out += np.where(inside, gx * gy, 0.0)
    return out


class AuthorsHold(HoldRule):
    """The authors' hold rule (``matching/lookahead_matching.py`` of alex-vesel/uam-planning).

    Over ``steps = 20`` lookahead steps every aircraft's predicted position is put in a 1 km
    cell; airborne aircraft that still fly at step ``t`` add one unit on their level's heat map.
    Each map is blurred with OpenCV's Gaussian of ``sigma_t = 3 t / 20 + 1`` cells. Departures
    are taken in agent order; a departure's score on a level is the sum over the 20 steps of
    that level's blurred map at its own predicted cell, and it is held when its least score
    exceeds ``steps / 30`` (0.67). Otherwise its own blurred track (every step, landed or not,
    as theirs) is added to its level before the next departure is scored.

    Where ours differs, and why: their grid is the map (positions clamped into it, the blur
    reflected at its edges); ours has no edge (a vertiport network lies well inside any
    region), so an aircraft near the edge of their map would score a little higher there.
    Their departure takes the level of least score; here the flight-level controller picks the
    level and this rule only decides holding (with one level the two are the same). Their
    predictions fly the greedy plan of every aircraft together; ours are the density selection's
    (:func:`atnp_sumo.control.density.predict`: the greedy plan toward each aircraft's target).
    """

    name = "authors"

    def __init__(self, *, steps: int = AUTHORS_STEPS, cell_m: float = AUTHORS_CELL_M):
        if steps < 1:
            raise ValueError(f"steps must be >= 1, got {steps!r}")
        self.steps = int(steps)
        self.cell_m = float(cell_m)
        self.threshold = self.steps / 30.0
        self.last_score = np.empty((0, 0))

    def cells(self, positions) -> np.ndarray:
        return np.floor(np.asarray(positions) / self.cell_m).astype(np.int64)

    def hold(self, world: AirWorld, departing: np.ndarray, levels: np.ndarray,
             sky: Prediction | None = None) -> np.ndarray:
        f = world.fleet
        levels_n = int(world.params.flight_levels)
        sigmas = authors_sigmas(self.steps)
        airborne = np.flatnonzero(f.flying)
        sky = sky_prediction(world, airborne, self.steps, sky)
        cand = predict(world, departing, self.steps)
        sky_cells, cand_cells = self.cells(sky.positions), self.cells(cand.positions)
        on_level = (f.level[airborne][:, None] == np.arange(levels_n)[None, :]).astype(float)
        score = authors_pair_scores(cand_cells, sky_cells, sky.airborne, sigmas) @ on_level
        every_step = np.ones((self.steps, departing.size), bool)
        mutual = authors_pair_scores(cand_cells, cand_cells, every_step, sigmas)
        held = np.zeros(departing.size, bool)
        seen = np.empty_like(score)
        for i in np.argsort(departing, kind="stable"):
            seen[i] = score[i]
            if score[i].min() > self.threshold:
                held[i] = True
                continue
            score[:, levels[i]] += mutual[:, i]
        self.last_score = seen
        return held


# ----------------------------------------------------------------------------------------------
# Metering


class MeteredHold(HoldRule):
    """Departure metering: bounded holds, first held first served, capacity per cell and level.

    **Prediction.** Every airborne aircraft and every departure flies the density selection's
    prediction (:func:`atnp_sumo.control.density.predict`) over ``K = round(lookahead_s / dt)``
    samples; at each sample where it is still airborne it occupies one square cell of side
    ``cell_m`` on its level (cells fixed to the region frame). ``occupancy[k, level, cell]``
    counts them: the predicted density, in aircraft per cell.

    **Slots.** Departures are served in order of the moment they were first held (one not held
    before: now), then of the arrival of the passenger they serve (on board, else assigned;
    none: last), then agent index: first held, first scheduled, first served. A departure is
    released when adding its track keeps every cell it crosses at or under ``capacity`` on its
    level at every sample; its track then counts for the departures after it. One that does not
    fit waits, and the next one in the order is tried (a departure on another route is not kept
    behind one whose route is full; on a shared route the earlier holder always goes first).

    **Risk.** Under the density selection (:class:`~atnp_sumo.control.density.DensityLevel`
    built with ``hold_threshold = control.hold_risk``), a departure whose best level's risk is
    above that threshold is held by the selection itself, as under the ``threshold`` rule, and
    counts as held here: its hold has one start and one bound, whichever test held it at each
    step, and a place in the cells' queue by that start. The risk test itself decides in the
    selection's order (the longest-waiting passenger first), not by the start of a hold; the
    bound is what makes it fair. This is what holds at the paper's sizes, where 2 km cells
    seldom fill but a same-route companion or a close crossing is still ahead
    (docs/controllers.md); at city scale, where nearly every departure's risk is high, the
    bound turns that hold into a delay of at most ``max_hold_s``. With ``control.hold_risk =
    inf``, or other levels than density, the cells alone decide.

    **Bound.** A departure held for ``max_hold_s`` or more is released whatever the occupancy
    and its risk (its track counts too): no aircraft waits longer than ``max_hold_s`` plus one
    step for the meter. The capacity can be exceeded only by these releases, and by airborne
    traffic the meter did not release (aircraft already flying when the run starts, or
    released by the bound): the meter never adds to a cell that is full.

    A hold lasts from the aircraft's first held step for as long as it is held at every step
    (it stays on the ground asking to leave), whatever targets it is given meanwhile: the
    greedy assignments re-target empty aircraft at every step, and a hold counted per target
    would never reach its bound nor keep its place in the queue. It ends when the aircraft
    leaves, or at the first step it is not held (it no longer asks to leave, or another rule
    than the meter keeps it).
    """

    name = "metered"

    def __init__(self, *, lookahead_s: float = METER_LOOKAHEAD_S, cell_m: float = METER_CELL_M,
                 capacity: int = METER_CAPACITY, max_hold_s: float = METER_MAX_HOLD_S,
                 engine: str = "compiled"):
        for value, what in ((lookahead_s, "lookahead_s"), (cell_m, "cell_m")):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{what} must be finite and > 0, got {value!r}")
        if int(capacity) != capacity or capacity < 1:
            raise ValueError(f"capacity must be an integer >= 1, got {capacity!r}")
        if math.isnan(max_hold_s) or max_hold_s < 0:
            raise ValueError(f"max_hold_s must be >= 0 (inf = no bound), got {max_hold_s!r}")
        if engine not in ENGINES:
            raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
        if engine == "compiled":
            from atnp_sumo.control import holding_kernel  # numba: imported only when used

            holding_kernel.warm_up()
        #: "compiled" (control/holding_kernel.py) or "reference" (release_reference): the
        #: same holds
        self.engine = engine
        self.lookahead_s = float(lookahead_s)
        self.cell_m = float(cell_m)
        self.capacity = int(capacity)
        self.max_hold_s = float(max_hold_s)
        self.held_since = np.empty(0)  # [s] per agent: start of its current hold; nan = none
        self._last_held = np.empty(0)  # [s] per agent: the last step it was held; nan = never
        self.last_order = np.empty(0, np.int64)

    def _refresh(self, world: AirWorld) -> None:
        """Ends the holds of aircraft that were not held at the step before this one."""
        f = world.fleet
        if self.held_since.size != f.n:
            self.held_since = np.full(f.n, np.nan)
            self._last_held = np.full(f.n, np.nan)
        # the step before is t - dt; half a step of slack absorbs the clock's rounding
        recent = world.t - self._last_held <= 1.5 * world.params.dt_s
        self.held_since[~recent | (f.grounded_at < 0)] = np.nan

    def due(self, world: AirWorld, departing: np.ndarray) -> np.ndarray:
        """Bool mask over ``departing``: held for ``max_hold_s`` or more, to be released."""
        self._refresh(world)
        since = self.held_since[departing]
        return ~np.isnan(since) & (world.t - since >= self.max_hold_s)

    def record(self, world: AirWorld, agents: np.ndarray) -> None:
        """Counts ``agents`` as held at this step (a hold starts now unless one goes on)."""
        self._refresh(world)
        agents = np.asarray(agents, np.int64)
        new = np.isnan(self.held_since[agents])
        self.held_since[agents[new]] = world.t
        self._last_held[agents] = world.t

    def order(self, world: AirWorld, departing: np.ndarray) -> np.ndarray:
        """Positions in ``departing`` in serving order (class docstring)."""
        f, pax = world.fleet, world.passengers
        since = np.where(np.isnan(self.held_since[departing]), world.t,
                         self.held_since[departing])
        served = np.where(f.passenger[departing] >= 0, f.passenger[departing],
                          f.assigned[departing])
        scheduled = np.full(departing.size, np.inf)
        has = served >= 0
        scheduled[has] = pax.time_s[served[has]]
        return np.lexsort((departing, scheduled, since))

    def cells(self, positions) -> np.ndarray:
        return np.floor(np.asarray(positions) / self.cell_m).astype(np.int64)

    @staticmethod
    def occupancy_frame(levels_n: int, *tracks) -> tuple[np.ndarray, tuple[int, ...]]:
        """The cell origin and the (sample, level, x, y) shape that index every airborne
        sample of ``tracks`` (pairs of cells ``(K, n, 2)`` and airborne ``(K, n)``)."""
        flown = [cells[airborne] for cells, airborne in tracks]
        flown = np.concatenate(flown) if flown else np.zeros((0, 2), np.int64)
        if not flown.size:
            flown = np.zeros((1, 2), np.int64)
        low, high = flown.min(axis=0), flown.max(axis=0)
        steps = tracks[0][0].shape[0] if tracks else 1
        return low, (steps, int(levels_n), *(int(v) for v in high - low + 1))

    @staticmethod
    def occupancy_keys(cells, airborne, levels, origin, shape) -> np.ndarray:
        """One integer per (sample, level, cell) a track occupies, shape ``(K, n)``; -1 where
        the aircraft no longer flies. ``origin`` and ``shape``: :meth:`occupancy_frame`'s, so
        distinct (sample, level, cell) never share a key (numpy refuses a shape too large
        for its integers)."""
        cells = np.asarray(cells, np.int64) - origin
        steps, n = cells.shape[:2]
        k = np.broadcast_to(np.arange(steps, dtype=np.int64)[:, None], (steps, n))
        lv = np.broadcast_to(np.asarray(levels, np.int64)[None, :], (steps, n))
        out = np.full((steps, n), -1, np.int64)
        at = np.asarray(airborne, bool)
        out[at] = np.ravel_multi_index((k[at], lv[at], cells[..., 0][at], cells[..., 1][at]),
                                       shape)
        return out

    def hold(self, world: AirWorld, departing: np.ndarray, levels: np.ndarray,
             sky: Prediction | None = None) -> np.ndarray:
        f, p = world.fleet, world.params
        due = self.due(world, departing)  # ends the holds of the step before, as order needs
        steps = lookahead_steps(self.lookahead_s, p.dt_s)
        airborne = np.flatnonzero(f.flying)
        sky = sky_prediction(world, airborne, steps, sky)
        cand = predict(world, departing, steps)
        order = self.order(world, departing)
        held = None
        if self.engine == "compiled":
            from atnp_sumo.control import holding_kernel

            # one pass over dense counters; None: a frame too large for them
            held = holding_kernel.meter(sky.positions, sky.airborne, f.level[airborne],
                                        cand.positions, cand.airborne, levels, order, due,
                                        self.cell_m, p.flight_levels, self.capacity)
        if held is None:
            sky_cells, cand_cells = self.cells(sky.positions), self.cells(cand.positions)
            origin, shape = self.occupancy_frame(p.flight_levels, (sky_cells, sky.airborne),
                                                 (cand_cells, cand.airborne))
            sky_keys = self.occupancy_keys(sky_cells, sky.airborne, f.level[airborne], origin,
                                           shape)
            cand_keys = self.occupancy_keys(cand_cells, cand.airborne, levels, origin, shape)
            release = holding_kernel.release if self.engine == "compiled" else release_reference
            held = release(cand_keys, order, due, sky_keys, self.capacity)
        self.record(world, departing[held])
        self.last_order = order
        return held


def release_reference(cand_keys, order, due, sky_keys, capacity: int) -> np.ndarray:
    """The meter's release loop in plain Python (the reference of
    :func:`atnp_sumo.control.holding_kernel.release`, same arguments): counts per key in a
    dict; in ``order``, a departure not ``due`` whose track meets a full key is held, any
    other adds its track."""
    sky_keys = np.asarray(sky_keys).reshape(-1)
    keys, counts = np.unique(sky_keys[sky_keys >= 0], return_counts=True)
    occupancy = dict(zip(keys.tolist(), counts.tolist(), strict=True))
    held = np.zeros(np.shape(cand_keys)[1], bool)
    for i in np.asarray(order).tolist():
        track = [key for key in cand_keys[:, i].tolist() if key >= 0]
        if not due[i] and any(occupancy.get(key, 0) >= capacity for key in track):
            held[i] = True
            continue
        for key in track:
            occupancy[key] = occupancy.get(key, 0) + 1
    return held


def build_hold_rule(settings: dict) -> HoldRule | None:
    """The rule that wraps the flight-level controller (None: ``threshold``, which lives in the
    density selection, or ``off``). ``settings``: the scenario's ``[control]`` values."""
    rule = settings.get("hold", "threshold")
    if rule == "authors":
        return AuthorsHold()
    if rule == "metered":
        return MeteredHold(lookahead_s=settings.get("hold_lookahead_s", METER_LOOKAHEAD_S),
                           cell_m=settings.get("hold_cell_m", METER_CELL_M),
                           capacity=settings.get("hold_capacity", METER_CAPACITY),
                           max_hold_s=settings.get("hold_max_s", METER_MAX_HOLD_S))
    if rule in ("threshold", "off"):
        return None
    raise ValueError(f"hold must be one of {', '.join(RULES)}, got {rule!r}")
