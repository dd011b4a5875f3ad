"""MCTS trajectory planning (the paper's "MCTS Planning"): UCT with alternating maximisation.

The planner refines the greedy joint action (:func:`~atnp_sumo.control.trajectory.greedy_actions`,
orbit escape included) only where the greedy plan runs into a loss of separation. Each decision:

1. **Greedy joint action** for everyone.
2. **Trigger.** Every agent that is airborne after this step (flying and not landing now, or
   taking off now from its vertiport on the greedy takeoff heading) is flown on the greedy plan for
   ``lookahead_s`` (60 s = 6 steps) with its current target (:func:`joint_rollout`). Agents that
   lose separation (``< LOS``, same level, both airborne) with anyone in that rollout are
   *conflicted*; every other agent keeps its greedy action exactly.
3. **Alternating maximisation.** The conflicted agents are searched one at a time in ascending
   index order (one pass by default, ``passes``). For agent ``i`` the other agents' actions are
   fixed at the current joint action (greedy, or the MCTS action already chosen for an earlier
   agent of the pass); the search branches on agent ``i``'s actions only and the best one is
   written into the joint action before the next agent is searched.
4. **Search** (UCT, Kocsis & Szepesvari 2006): ``iterations`` (50) iterations over a tree of at
   most ``depth`` (4) steps. At every node the other agents take the greedy joint action of the
   node's state (the paper's key heuristic); on the first step they take the fixed joint action.

Actions
-------
Flying: ``omega in {0, -omega_max, +omega_max}`` and, strictly within d_land of the target,
"land" (listed first; it ends the episode). Taking off (the root of a departing agent only):
the paper's four headings ``{0, pi/2, pi, 3 pi/2}``, after which the agent flies one step straight
as the simulator does. **Our addition:** the root also offers agent ``i``'s own greedy action (the
greedy turn rate with orbit escape, or the greedy takeoff heading), listed first, so the search can
always keep the plan it refines; if it wins (ties included) the agent's action is left exactly as
the greedy plan made it. Deeper nodes offer only the paper's discrete set. A discrete action equal
to the greedy one is dropped. The order also breaks ties among equal values: greedy first, then
straight, then right (clockwise) before left, which in a symmetric head-on turns both agents to
their right, as the rules of the air prescribe.

Reward (agent ``i``'s own, per step; ``step_m = v * dt``)
--------------------------------------------------------
* flying, ``distance_reward = "negative"`` (the default): ``-d / step_m`` with ``d`` the distance
  to the target after the step (minus the steps still to fly, so a detour costs about what it
  costs in time); ``"inverse"``: ``step_m / d``, the paper's "inversely proportional to the
  distance" (its constant is not given; ours makes it 1 one step from the target). The choice
  and its measured effect are in ``docs/results.md``;
* plus :data:`R_LOS` if the agent ends the step strictly within LOS of an airborne agent on its
  level, or :data:`R_NMAC` instead if within NMAC (once per step, however many neighbours);
  with ``conflict_check = "continuous"`` (scenario key ``control.mcts_conflict_check``), if it
  comes that close at any moment of the step (closest approach on the straight segments between
  samples, as :mod:`atnp_sumo.air.conflicts` counts), and the trigger uses the same rule. The
  default, ``"samples"``, checks the step ends as the authors' planner does;
* landing: :data:`R_LAND`, and the episode ends (nothing after it, no conflict: the agent is on
  the pad at the end of the step).

The constants -100 (LOS), -300 (NMAC), +100 (landing) and the discount are ours: the paper gives
none of them. Returns are discounted by :data:`DISCOUNT` per step. A node expanded above the
maximum depth is evaluated by a **greedy rollout** of agent ``i`` (with orbit escape and
landing) down to ``depth`` steps from the root; there is no heuristic value beyond the horizon.
UCB1 picks among expanded children with ``Q + c sqrt(ln N / n)``, ``c =`` :data:`EXPLORATION`
(in the reward's units, steps of flight); untried actions are expanded first, in the fixed order
above. The decision is the root child with the highest mean return (ties to the earlier action).
Dynamics and the others' plans are deterministic and no choice is random, so the search is
deterministic without using the generator (kept for the protocol and for future stochastic
variants).

Simulating only what is needed
------------------------------
The other agents follow the fixed joint action and then greedy, whatever agent ``i`` does, so
their trajectories do not depend on the tree. They are flown once per decision, vectorised over
every participant (:class:`JointRollout`, the trigger's own rollout, ``max(lookahead, depth)``
steps long), and the row of an agent whose action the search changes is re-flown. A search reads
the samples of its *neighbourhood* only: the participants on a compatible level closer than
``LOS + 2 * depth * step_m`` now (everyone moves exactly ``step_m`` per step, so nobody farther can
come within LOS in ``depth`` steps; in a wind ``step_m + max |w| dt``, the most anyone moves over
the ground). The tree then simulates one agent with scalar arithmetic; nothing copies the world
or the fleet. **Wind** (``world.wind``): every rollout, search and re-flight adds each agent's
wind drift to its step and crabs the greedy plan into it, with the wind of the decision's moment
on the agent's level (a departure: level 0's), as the simulator does. (Scalar, not numpy: for
one agent and a handful of neighbours, numpy's per-call cost exceeds the arithmetic.)

Two engines run this search (``engine``, scenario key ``control.engine``): ``"compiled"``, the
default, is :mod:`atnp_sumo.control.mcts_kernel` (numba), bit-identical to ``"reference"``,
:meth:`MctsTrajectory._search` in pure Python, which the tests keep as the oracle. A search costs
about 20-25 us compiled (at 1,000 agents, 50 iterations, a few dozen neighbours; most of it is
the exact trigonometry of the rollouts) against about 0.5-1 ms in CPython; the trigger and the
neighbourhoods are compiled too. ``bench/bench_mcts.py`` and ``bench/bench_scale.py`` measure
them.

Flight levels of departing agents
---------------------------------
:class:`~atnp_sumo.air.sim.AirTaxiSim` decides the flight levels and the ground holds before the
trajectory plan and hands the planner the departures that leave (:meth:`MctsTrajectory.plan_for`):
a departure held on the ground is neither searched nor counted as traffic (at city scale most
grounded departures are held, and searching them was most of the planner's time). A departure
that leaves is still treated as being on every level (``level == -1`` in the rollout), as
before: conservative, a takeoff may be steered around an agent on another level.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from atnp_sumo.air.kinematics import advance, greedy_turn_rate, min_turn_radius
from atnp_sumo.air.policy import Actions, TrajectoryPolicy
from atnp_sumo.air.world import AirParams, AirWorld
from atnp_sumo.control.trajectory import greedy_actions, orbit_trapped
from atnp_sumo.threads import kernel_threads, may_thread, numba_threads

R_LOS = -100.0  # reward of a step that ends strictly within LOS of an agent on i's level
R_NMAC = -300.0  # replaces R_LOS for a step that ends strictly within NMAC
R_LAND = 100.0  # reward of landing at the target (ends the episode)
DISCOUNT = 0.95  # per step (dt) of the search
EXPLORATION = 2.0  # UCB1 constant c, in reward units (steps of flight still to go)
LOOKAHEAD_S = 60.0  # [s] the paper's trigger rollout
ITERATIONS = 50  # the paper's UCT iterations per search
DEPTH = 4  # the paper's maximum search depth [steps]
TAKEOFF_HEADINGS = (0.0, math.pi / 2, math.pi, -math.pi / 2)  # [rad]; -pi/2 is 3 pi / 2 wrapped
# [m] added to the neighbourhood radius so that rounding in the positions cannot drop an agent.
NEIGHBOUR_SLACK_M = 1.0
#: a plan searching this many aircraft finds their neighbourhoods on numba's threads (the same
#: rows; about 4,800 searched, 230 neighbours each, at 10,000 aircraft); fewer stay on one
PARALLEL_MIN_SEARCHED = 4000
#: a trigger over this many participants spreads over numba's threads (the same set; 1.65-1.75x
#: on two cores from 700 to 8,000 participants of synthetic traffic), but runs up to 3,000
#: aircraft stay on one thread, not to compete with a sweep's other runs
PARALLEL_MIN_PARTICIPANTS = 4000
_SAME = 1e-12  # [rad/s or rad] a discrete action this close to the greedy one duplicates it

DISTANCE_REWARDS = ("negative", "inverse")
CONFLICT_CHECKS = ("samples", "continuous")
ENGINES = ("compiled", "reference")  # numba (control/mcts_kernel.py) or the Python oracle
_LAND = None  # the "land" action in a node's action list
_TWO_PI = 2.0 * math.pi


class JointRollout:
    """The joint action then the greedy plan, flown for ``steps`` steps by every participant.

    Participants are the agents airborne after this step under ``actions``: flying agents that do
    not land now, and grounded agents taking off now (from their vertiport, on their takeoff
    heading). Arrays are over the participants, in ascending agent order (``agents`` holds the
    fleet indices); row ``k`` of ``x, y, airborne`` is the sample after ``k`` steps (row 0 is now,
    where departing agents are still grounded). An agent lands (and stops being airborne) at the
    first decision where it is strictly within d_land of its target; one without a target flies
    straight. This is exactly what :class:`~atnp_sumo.air.sim.AirTaxiSim` does with the greedy
    policy and fixed targets.

    ``flight``: ``"compiled"`` (:func:`~atnp_sumo.control.mcts_kernel.joint_fly`) or ``"numpy"``
    (the reference it follows to the bit).
    """

    def __init__(self, world: AirWorld, actions: Actions, steps: int,
                 leaving: np.ndarray | None = None, *, flight: str = "compiled"):
        if not isinstance(steps, (int, np.integer)) or isinstance(steps, bool) or steps < 1:
            raise ValueError(f"steps must be an integer >= 1, got {steps!r}")
        f, p = world.fleet, world.params
        self.params = p
        self.steps = int(steps)
        flying = f.flying
        departing = actions.takeoff & ~flying
        if leaving is not None:
            departing &= leaving  # the others stay on the ground: neither searched nor traffic
        self.agents = np.flatnonzero((flying & ~(actions.land & (f.target >= 0))) | departing)
        a = self.agents
        self.departing = departing[a]
        self.level = np.where(self.departing, -1, f.level[a])
        self.has_target = f.target[a] >= 0
        target = np.maximum(f.target[a], 0)
        self.tx = np.where(self.has_target, world.vertiport_x[target], f.x[a])
        self.ty = np.where(self.has_target, world.vertiport_y[target], f.y[a])
        # The simulator wraps the takeoff heading this way before the first step.
        self.heading0 = np.where(self.departing,
                                 np.angle(np.exp(1j * actions.takeoff_heading[a])), f.heading[a])
        self.omega0 = np.where(self.departing, 0.0, actions.omega[a])
        # The wind over the rollout: each participant's level's at the decision (a departure's
        # level is not chosen yet: level 0's), steady for the few steps the planners look ahead.
        self.wind = world.wind_of(a, np.maximum(self.level, 0))
        if self.wind is None:
            self.wdx = self.wdy = np.zeros(a.size)
            #: [m] the most anyone moves over the ground in a step (bounds the neighbourhoods)
            self.reach_step = p.step_m
        else:
            self.wdx, self.wdy = self.wind[0] * p.dt_s, self.wind[1] * p.dt_s
            self.reach_step = p.step_m + world.wind.max_speed_m_s * p.dt_s
        self._kernel = _Kernel(p)
        if flight == "compiled":
            self._fly_compiled(f.x[a], f.y[a])
        elif flight == "numpy":
            self._fly_numpy(f.x[a], f.y[a])
        else:
            raise ValueError(f"flight must be 'compiled' or 'numpy', got {flight!r}")

    def _fly_compiled(self, x, y) -> None:
        # _fly_numpy agent by agent in numba (mcts_kernel.joint_fly), the same bits: a dozen
        # numpy calls a sample on a few hundred numbers cost more than the arithmetic.
        from atnp_sumo.control import mcts_kernel

        p, kernel = self.params, self._kernel
        n = x.size
        if self.wind is None:
            wx = wy = np.zeros(n)
        else:
            wx, wy = (np.ascontiguousarray(np.broadcast_to(np.asarray(w, np.float64), (n,)))
                      for w in self.wind)
        self.x, self.y, self.airborne = mcts_kernel.joint_fly(
            np.ascontiguousarray(x, np.float64), np.ascontiguousarray(y, np.float64),
            np.ascontiguousarray(self.heading0, np.float64),
            np.ascontiguousarray(self.omega0, np.float64), np.ascontiguousarray(self.tx),
            np.ascontiguousarray(self.ty), np.ascontiguousarray(self.has_target), self.steps,
            p.speed_m_s, p.dt_s, p.omega_max_rad_s, p.landing_radius_m, kernel.radius,
            kernel.radius - p.landing_radius_m, p.omega_max_rad_s * p.dt_s, wx, wy,
            self.wind is not None)
        self.airborne[0] = ~self.departing

    def _fly_numpy(self, x, y) -> None:
        # The reference flight (numpy), which joint_fly follows to the bit.
        self.x = np.empty((self.steps + 1, x.size))
        self.y = np.empty((self.steps + 1, x.size))
        self.airborne = np.empty((self.steps + 1, x.size), dtype=bool)
        p = self.params
        kw = {"speed": p.speed_m_s, "dt": p.dt_s, "omega_max": p.omega_max_rad_s}
        heading = self.heading0
        live = np.ones(x.size, dtype=bool)
        self.x[0], self.y[0], self.airborne[0] = x, y, ~self.departing
        for k in range(self.steps):
            if k == 0:
                omega = self.omega0
            else:
                # The same expressions as greedy_actions / greedy_omega, so the rollout is the
                # greedy plan to the last bit.
                dist = np.hypot(self.tx - x, self.ty - y)
                live = live & ~(self.has_target & (dist < p.landing_radius_m))
                omega = greedy_turn_rate(x, y, heading, self.tx, self.ty,
                                         omega_max=p.omega_max_rad_s, dt=p.dt_s,
                                         wind=self.wind, speed=p.speed_m_s)
                trapped = orbit_trapped(x, y, heading, self.tx, self.ty, p)
                omega = np.where(self.has_target & ~trapped, omega, 0.0)
            x, y, heading = advance(x, y, heading, omega, wind=self.wind, **kw)
            self.x[k + 1], self.y[k + 1], self.airborne[k + 1] = x, y, live

    def __len__(self) -> int:
        return int(self.agents.size)

    def local(self, agent: int) -> int:
        """The participant index of fleet agent ``agent``; ``ValueError`` if it takes no part."""
        k = int(np.searchsorted(self.agents, agent))
        if k == self.agents.size or self.agents[k] != agent:
            raise ValueError(f"agent {agent} is not airborne after this step")
        return k

    def conflicted(self, steps: int | None = None, *, continuous: bool = False,
                   compiled: bool = False) -> np.ndarray:
        """Participants (local indices, ascending) strictly within LOS of another on a compatible
        level, both airborne, at some sample 1..``steps`` (default: all). ``continuous``: at
        some moment of steps 1..``steps``, the closest approach on the straight segments between
        samples where both were airborne at both ends (the end sample otherwise). ``compiled``:
        the same set from :func:`atnp_sumo.control.mcts_kernel.conflicted_parallel` (on one
        thread below :data:`PARALLEL_MIN_PARTICIPANTS` participants; its serial twin
        ``conflicted`` outside the main thread)."""
        steps = self.steps if steps is None else min(int(steps), self.steps)
        p = self.params
        n = len(self)
        if n < 2 or steps < 1:
            return np.empty(0, np.int64)
        # Nobody moves more than reach_step per step: pairs farther apart now cannot meet.
        reach = p.los_m + 2.0 * steps * self.reach_step + NEIGHBOUR_SLACK_M
        if compiled:
            from atnp_sumo.control import mcts_kernel

            args = (self.x, self.y, self.airborne, self.level.astype(np.int64), steps,
                    p.los_m, reach, continuous, self.reach_step)
            if not may_thread():
                hit = mcts_kernel.conflicted(*args)
            else:
                # The threaded twin even on one thread: numba compiles its prange body 1.6x
                # faster than the same scan in the serial kernel (measured, 700 to 8,000).
                threads = kernel_threads() if n >= PARALLEL_MIN_PARTICIPANTS else 1
                with numba_threads(threads):
                    hit = mcts_kernel.conflicted_parallel(*args)
            return np.flatnonzero(hit).astype(np.int64)
        tree = cKDTree(np.column_stack((self.x[0], self.y[0])), balanced_tree=False)
        pairs = tree.query_pairs(reach, output_type="ndarray")
        if not len(pairs):
            return np.empty(0, np.int64)
        i, j = pairs[:, 0], pairs[:, 1]
        keep = _compatible(self.level[i], self.level[j])
        i, j = i[keep], j[keep]
        xs, ys, up = self.x[1:steps + 1], self.y[1:steps + 1], self.airborne[1:steps + 1]
        gap = np.hypot(xs[:, j] - xs[:, i], ys[:, j] - ys[:, i])
        if continuous:
            was = self.airborne[:steps]
            across = was[:, i] & was[:, j]
            gap = np.where(across, _segment_gap(self.x[:steps], self.y[:steps], xs, ys, i, j),
                           gap)
        close = (gap < p.los_m) & up[:, i] & up[:, j]
        hit = close.any(axis=0)
        return np.unique(np.concatenate((i[hit], j[hit]))).astype(np.int64)

    def neighbours(self, li: int, steps: int) -> np.ndarray:
        """Participants (local indices) that could come within LOS of participant ``li`` within
        ``steps`` steps, whatever ``li`` does: on a compatible level, airborne after the first
        step, and closer than ``LOS + 2 * steps * step_m`` now."""
        p = self.params
        reach = p.los_m + 2.0 * steps * self.reach_step + NEIGHBOUR_SLACK_M
        d = np.hypot(self.x[0] - self.x[0, li], self.y[0] - self.y[0, li])
        near = (d < reach) & self.airborne[1] & _compatible(self.level, self.level[li])
        near[li] = False
        return np.flatnonzero(near)

    def refly(self, li: int, *, omega: float = 0.0, heading: float | None = None) -> None:
        """Replace participant ``li``'s first step (turn rate ``omega``, or takeoff ``heading``
        for a departing agent) and fly it greedily from there, as later searches will see it."""
        kernel = self._kernel
        x, y = float(self.x[0, li]), float(self.y[0, li])
        h = float(self.heading0[li]) if heading is None else float(np.angle(np.exp(1j * heading)))
        tx, ty = float(self.tx[li]), float(self.ty[li])
        has_target = bool(self.has_target[li])
        wdx, wdy = float(self.wdx[li]), float(self.wdy[li])
        live = True
        for k in range(self.steps):
            if k > 0:
                if has_target and math.hypot(tx - x, ty - y) < kernel.d_land:
                    live = False
                omega = kernel.greedy(x, y, h, tx, ty, wdx, wdy) if has_target else 0.0
            h += omega * kernel.dt
            x += kernel.step_m * math.cos(h) + wdx
            y += kernel.step_m * math.sin(h) + wdy
            self.x[k + 1, li], self.y[k + 1, li], self.airborne[k + 1, li] = x, y, live


def joint_rollout(world: AirWorld, actions: Actions, steps: int) -> JointRollout:
    """The participants of ``actions`` flown for ``steps`` steps (see :class:`JointRollout`)."""
    return JointRollout(world, actions, steps)


def _segment_gap(x0, y0, x1, y1, i, j):
    """Closest approach of pairs (i, j) on the straight segments from samples (x0, y0) to
    (x1, y1), rows over steps (as :func:`atnp_sumo.air.conflicts.swept_pairs`)."""
    rx, ry = x0[:, j] - x0[:, i], y0[:, j] - y0[:, i]
    dvx = (x1[:, j] - x0[:, j]) - (x1[:, i] - x0[:, i])
    dvy = (y1[:, j] - y0[:, j]) - (y1[:, i] - y0[:, i])
    a = dvx * dvx + dvy * dvy
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(a > 0.0, np.clip(-(rx * dvx + ry * dvy) / a, 0.0, 1.0), 1.0)
    return np.hypot(rx + s * dvx, ry + s * dvy)


def _compatible(a, b):
    # Same flight level, or either one taking off (level not chosen yet: any level).
    return (a == b) | (a < 0) | (b < 0)


class _Kernel:
    """Scalar unicycle and greedy plan (orbit escape included) for the one agent a tree flies."""

    def __init__(self, p: AirParams):
        self.dt = p.dt_s
        self.step_m = p.step_m
        self.omega_max = p.omega_max_rad_s
        self.d_land = p.landing_radius_m
        self.radius = min_turn_radius(speed=p.speed_m_s, dt=p.dt_s, omega_max=p.omega_max_rad_s)
        self.half_turn = p.omega_max_rad_s * p.dt_s / 2.0
        self.trap = self.radius - p.landing_radius_m

    def greedy(self, x: float, y: float, h: float, tx: float, ty: float, wdx: float = 0.0,
               wdy: float = 0.0) -> float:
        """:func:`~atnp_sumo.control.trajectory.greedy_omega` for one agent (floats); ``wdx,
        wdy`` [m] is the wind's drift over a step (the crab angle aims the ground track)."""
        aim = math.atan2(ty - y, tx - x)
        if wdx != 0.0 or wdy != 0.0:
            across = -wdx * math.sin(aim) + wdy * math.cos(aim)
            aim = aim + math.asin(min(max(-across / self.step_m, -1.0), 1.0))
        error = math.remainder(aim - h, _TWO_PI)
        omega = min(max(error / self.dt, -self.omega_max), self.omega_max)
        side = 1.0 if error >= 0.0 else -1.0  # the side orbit_trapped turns to
        if self.trap > 0.0 and math.isfinite(self.radius):
            centre = h + side * (math.pi / 2 + self.half_turn)
            cx = x + self.radius * math.cos(centre)
            cy = y + self.radius * math.sin(centre)
            if math.hypot(tx - cx, ty - cy) < self.trap:
                return 0.0
        return omega


class MctsTrajectory(TrajectoryPolicy):
    """The greedy plan, refined by UCT for the agents that lose separation in a greedy lookahead.

    ``stats`` counts, over the policy's life: ``steps`` (plan calls), ``conflicted`` (agents the
    trigger flagged, summed over steps), ``searches`` (UCT searches run), ``changed`` (agents
    whose final action differs from the greedy one, summed over steps), ``max_conflicted`` (most
    in one step).
    ``last_searched`` holds the fleet indices searched at the last step.
    """

    name = "mcts"

    def __init__(self, rng: np.random.Generator, *, lookahead_s: float = LOOKAHEAD_S,
                 iterations: int = ITERATIONS, depth: int = DEPTH,
                 exploration: float = EXPLORATION, r_los: float = R_LOS, r_nmac: float = R_NMAC,
                 r_land: float = R_LAND, discount: float = DISCOUNT, passes: int = 1,
                 distance_reward: str = "negative", conflict_check: str = "samples",
                 engine: str = "compiled"):
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        _check_real("lookahead_s", lookahead_s, positive=True)
        _check_int("iterations", iterations)
        _check_int("depth", depth)
        _check_int("passes", passes)
        _check_real("exploration", exploration)
        for name, value in (("r_los", r_los), ("r_nmac", r_nmac), ("r_land", r_land)):
            if not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value!r}")
        if distance_reward not in DISTANCE_REWARDS:
            raise ValueError(f"distance_reward must be one of {DISTANCE_REWARDS}, "
                             f"got {distance_reward!r}")
        self.distance_reward = distance_reward
        if conflict_check not in CONFLICT_CHECKS:
            raise ValueError(f"conflict_check must be one of {CONFLICT_CHECKS}, "
                             f"got {conflict_check!r}")
        self.continuous = conflict_check == "continuous"
        if engine not in ENGINES:
            raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
        self.engine = engine
        if not (math.isfinite(discount) and 0.0 < discount <= 1.0):
            raise ValueError(f"discount must lie in (0, 1], got {discount!r}")
        self.rng = rng
        self.lookahead_s = float(lookahead_s)
        self.iterations = int(iterations)
        self.depth = int(depth)
        self.exploration = float(exploration)
        self.r_los, self.r_nmac, self.r_land = float(r_los), float(r_nmac), float(r_land)
        self.discount = float(discount)
        self.passes = int(passes)
        # UCB1 tables: c * sqrt(ln N) and 1 / sqrt(n) for every visit count a search can reach.
        counts = np.arange(self.iterations + 2, dtype=float)
        with np.errstate(divide="ignore"):
            self._c_sqrt_log = (self.exploration * np.sqrt(np.log(np.maximum(counts, 1.0))))
            self._inv_sqrt = 1.0 / np.sqrt(counts)
        self._c_sqrt_log = self._c_sqrt_log.tolist()
        self._inv_sqrt = self._inv_sqrt.tolist()
        if engine == "compiled":
            from atnp_sumo.control import mcts_kernel

            mcts_kernel.warm_up()
        self.stats = {"steps": 0, "conflicted": 0, "searches": 0, "changed": 0,
                      "max_conflicted": 0}
        self.last_searched = np.empty(0, np.int64)

    @classmethod
    def from_settings(cls, settings: dict, rng: np.random.Generator) -> MctsTrajectory:
        """From a scenario's ``[control]`` values (``mcts_lookahead_s``, ``mcts_iterations``,
        ``mcts_depth``); the rest keep this module's constants."""
        return cls(rng, lookahead_s=settings.get("mcts_lookahead_s", LOOKAHEAD_S),
                   iterations=settings.get("mcts_iterations", ITERATIONS),
                   depth=settings.get("mcts_depth", DEPTH),
                   distance_reward=settings.get("mcts_distance_reward", "negative"),
                   conflict_check=settings.get("mcts_conflict_check", "samples"),
                   engine=settings.get("engine", "compiled"))

    def lookahead_steps(self, params: AirParams) -> int:
        """Steps of the trigger rollout: ``lookahead_s / dt``, rounded up (at least 1)."""
        return max(1, math.ceil(self.lookahead_s / params.dt_s - 1e-9))

    def plan(self, world: AirWorld) -> Actions:
        return self.plan_for(world, None)

    def plan_for(self, world: AirWorld, leaving: np.ndarray | None) -> Actions:
        """The plan when only the grounded agents in ``leaving`` take off (None: every
        departure the greedy plan makes): a departure held on the ground is neither searched
        nor traffic to the others, and keeps its greedy takeoff heading."""
        actions = greedy_actions(world)
        p = world.params
        lookahead = self.lookahead_steps(p)
        roll = JointRollout(world, actions, max(lookahead, self.depth), leaving)
        conflicted = roll.conflicted(lookahead, continuous=self.continuous,
                                     compiled=self.engine == "compiled")
        searched = conflicted[roll.has_target[conflicted]]  # no target, no reward: fly straight
        self.stats["steps"] += 1
        self.stats["conflicted"] += int(conflicted.size)
        self.stats["max_conflicted"] = max(self.stats["max_conflicted"], int(conflicted.size))
        self.last_searched = roll.agents[searched]
        if not searched.size:
            return actions
        greedy_omega = actions.omega.copy()
        greedy_heading = actions.takeoff_heading.copy()
        if self.engine == "compiled":
            self._plan_compiled(roll, searched, actions, greedy_omega, greedy_heading)
        else:
            self._plan_reference(roll, searched, actions, greedy_omega, greedy_heading)
        changed = (actions.omega != greedy_omega) | (actions.takeoff_heading != greedy_heading)
        self.stats["changed"] += int(np.count_nonzero(changed))
        return actions

    def _plan_reference(self, roll: JointRollout, searched: np.ndarray, actions: Actions,
                        greedy_omega: np.ndarray, greedy_heading: np.ndarray) -> None:
        # Alternating maximisation, one Python search at a time: the oracle of the compiled one.
        kernel = _Kernel(roll.params)
        for _ in range(self.passes):
            for li in searched.tolist():
                agent = int(roll.agents[li])
                departing = bool(roll.departing[li])
                greedy = float(greedy_heading[agent] if departing else greedy_omega[agent])
                choice = self._search(roll, kernel, li, greedy)
                self.stats["searches"] += 1
                current = actions.takeoff_heading if departing else actions.omega
                if choice == current[agent]:
                    continue  # the rollout already flies this action
                current[agent] = choice
                if departing:
                    roll.refly(li, heading=choice)
                else:
                    roll.refly(li, omega=choice)

    def _plan_compiled(self, roll: JointRollout, searched: np.ndarray, actions: Actions,
                       greedy_omega: np.ndarray, greedy_heading: np.ndarray) -> None:
        # The same alternating maximisation in one compiled call (control/mcts_kernel.py).
        from atnp_sumo.control import mcts_kernel

        p = roll.params
        kernel = _Kernel(p)
        agents = roll.agents[searched]
        departing = roll.departing[searched]
        greedy = np.where(departing, greedy_heading[agents], greedy_omega[agents])
        # Each search's root actions, in the reference's order: its greedy action, then the
        # discrete ones that differ from it.
        w = kernel.omega_max
        discrete = np.where(departing[:, None], np.array([TAKEOFF_HEADINGS]),
                            np.array([[0.0, -w, w, np.nan]]))
        distinct = np.abs(discrete - greedy[:, None]) > _SAME  # NaN compares False: dropped
        root = np.full((searched.size, mcts_kernel.MAX_CHILDREN), np.nan)
        root[:, 0] = greedy
        order = np.argsort(~distinct, axis=1, kind="stable")
        count = distinct.sum(axis=1)
        root[:, 1:] = np.take_along_axis(discrete, order, axis=1)
        root[:, 1:][np.arange(4)[None, :] >= count[:, None]] = np.nan
        root_count = 1 + count
        # refly() wraps a takeoff heading the way the simulator does.
        wrapped = np.angle(np.exp(1j * np.nan_to_num(root)))
        current = np.where(departing, actions.takeoff_heading[agents], actions.omega[agents])
        reach = p.los_m + 2.0 * self.depth * roll.reach_step + NEIGHBOUR_SLACK_M
        neighbourhoods = mcts_kernel.neighbourhoods
        if searched.size >= PARALLEL_MIN_SEARCHED and kernel_threads() > 1:
            neighbourhoods = mcts_kernel.neighbourhoods_parallel
        # Unordered rows: a search only counts its neighbours within LOS or NMAC.
        start, index = neighbourhoods(
            np.vstack((roll.x[0], roll.y[0])), roll.level.astype(np.int64),
            np.ascontiguousarray(roll.airborne[1]), searched.astype(np.int64), reach, False)
        searches = mcts_kernel.plan_searches(
            roll.x, roll.y, roll.airborne, roll.heading0, roll.departing, roll.tx, roll.ty,
            searched.astype(np.int64), current, root, wrapped, root_count.astype(np.int64),
            start, index, self.passes, self.iterations, self.depth, kernel.dt, kernel.step_m,
            kernel.omega_max, kernel.d_land, kernel.radius, kernel.half_turn, kernel.trap,
            p.los_m, NEIGHBOUR_SLACK_M, p.los_m ** 2, p.nmac_m ** 2, self.r_los, self.r_nmac,
            self.r_land, self.discount, self.distance_reward == "inverse", self.continuous,
            np.asarray(self._c_sqrt_log), np.asarray(self._inv_sqrt), roll.wdx, roll.wdy,
            roll.reach_step)
        self.stats["searches"] += int(searches)
        actions.takeoff_heading[agents[departing]] = current[departing]
        actions.omega[agents[~departing]] = current[~departing]

    # ------------------------------------------------------------------------------------------
    # One UCT search for participant li; returns its chosen omega or takeoff heading.

    def _search(self, roll: JointRollout, kernel: _Kernel, li: int, greedy: float):
        depth, gamma = self.depth, self.discount
        c_sqrt_log, inv_sqrt = self._c_sqrt_log, self._inv_sqrt
        r_los, r_nmac, r_land = self.r_los, self.r_nmac, self.r_land
        inverse = self.distance_reward == "inverse"
        p = roll.params
        los2, nmac2 = p.los_m ** 2, p.nmac_m ** 2
        dt, step_m, w, d_land = kernel.dt, kernel.step_m, kernel.omega_max, kernel.d_land
        tx, ty = float(roll.tx[li]), float(roll.ty[li])
        wdx, wdy = float(roll.wdx[li]), float(roll.wdy[li])
        greedy_turn = kernel.greedy
        reach_step = roll.reach_step
        cos, sin, hypot = math.cos, math.sin, math.hypot

        x0, y0, h0 = float(roll.x[0, li]), float(roll.y[0, li]), float(roll.heading0[li])
        # The neighbourhood's airborne positions at samples 1..depth, as Python lists. At sample
        # k agent i is within k * step_m of where it is now, so only agents closer than
        # LOS + k * step_m to that point can be within LOS of it then.
        near = roll.neighbours(li, depth)
        others = []
        continuous = self.continuous
        for k in range(1, depth + 1):
            qx, qy = roll.x[k, near], roll.y[k, near]
            reach = p.los_m + k * reach_step + NEIGHBOUR_SLACK_M
            if not continuous:
                keep = roll.airborne[k, near] & (np.hypot(qx - x0, qy - y0) < reach)
                others.append(tuple(zip(qx[keep].tolist(), qy[keep].tolist(), strict=True)))
                continue
            # Segments from sample k - 1 to k; a neighbour not airborne at k - 1 (taking off)
            # is seen at sample k only (its start is put there).
            px, py = roll.x[k - 1, near], roll.y[k - 1, near]
            across = roll.airborne[k - 1, near]
            keep = roll.airborne[k, near] & (np.minimum(np.hypot(qx - x0, qy - y0),
                                                        np.hypot(px - x0, py - y0))
                                             < reach + reach_step)
            others.append(tuple(zip(px[keep].tolist(), py[keep].tolist(), qx[keep].tolist(),
                                    qy[keep].tolist(), across[keep].tolist(), strict=True)))

        def closest_on_segments(sx, sy, x, y, near_k):
            # Squared closest approach of agent i (from (sx, sy) to (x, y)) to each neighbour's
            # segment over the same step.
            ux, uy = x - sx, y - sy
            best = math.inf
            for ax, ay, bx, by, was_up in near_k:
                if not was_up:  # a neighbour taking off: seen at the step's end only
                    best = min(best, (bx - x) * (bx - x) + (by - y) * (by - y))
                    continue
                rx, ry = ax - sx, ay - sy
                vx, vy = (bx - ax) - ux, (by - ay) - uy
                a = vx * vx + vy * vy
                s = 1.0 if a <= 0.0 else min(1.0, max(0.0, -(rx * vx + ry * vy) / a))
                gx, gy = rx + s * vx, ry + s * vy
                best = min(best, gx * gx + gy * gy)
            return best

        def fly(x, y, h, omega, k, seen_from_end=False):
            # Step k (0-based) of agent i; returns the new state and the step's reward.
            sx, sy = x, y
            h = h + omega * dt
            x = x + step_m * cos(h) + wdx
            y = y + step_m * sin(h) + wdy
            d = hypot(tx - x, ty - y)
            r = step_m / max(d, 1.0) if inverse else -d / step_m
            near_k = others[k]
            if near_k:
                if not continuous:
                    closest = min([(qx - x) * (qx - x) + (qy - y) * (qy - y)
                                   for qx, qy in near_k])
                elif seen_from_end:  # a takeoff: seen at the step's end only
                    closest = min([(bx - x) * (bx - x) + (by - y) * (by - y)
                                   for _, _, bx, by, _ in near_k])
                else:
                    closest = closest_on_segments(sx, sy, x, y, near_k)
                if closest < nmac2:
                    r += r_nmac
                elif closest < los2:
                    r += r_los
            return x, y, h, r

        def rollout(x, y, h, k):
            # Greedy continuation from the state after k steps down to the horizon.
            value, weight = 0.0, 1.0
            while k < depth:
                if hypot(tx - x, ty - y) < d_land:
                    return value + weight * r_land
                x, y, h, r = fly(x, y, h, greedy_turn(x, y, h, tx, ty, wdx, wdy), k)
                value += weight * r
                weight *= gamma
                k += 1
            return value

        departing = bool(roll.departing[li])
        discrete = TAKEOFF_HEADINGS if departing else (0.0, -w, w)
        root_actions = [greedy] + [a for a in discrete if abs(a - greedy) > _SAME]
        flying_actions = [0.0, -w, w]
        landing_actions = [_LAND, 0.0, -w, w]

        # The tree as parallel lists; node 0 is the root (agent i now). A node is the state
        # after the action that led to it; nr is that step's reward.
        nx, ny, nh, nr, nk = [x0], [y0], [h0], [0.0], [0]
        nleaf = [False]  # landed, or at the maximum depth: nothing below
        nacts, nkids = [root_actions], [[]]
        nN, nW = [0], [0.0]
        nQ, nB = [0.0], [0.0]  # mean return and 1 / sqrt(visits), kept up to date by the backup

        for _ in range(self.iterations):
            node, path = 0, [0]
            tail = 0.0  # return after the last node of the path (its rollout)
            while not nleaf[node]:
                kids = nkids[node]
                acts = nacts[node]
                if len(kids) < len(acts):
                    # Expand the next untried action, in the fixed order.
                    action = acts[len(kids)]
                    k = nk[node] + 1
                    if action is _LAND:
                        x, y, h, r, leaf = nx[node], ny[node], nh[node], r_land, True
                    else:
                        if node == 0 and departing:  # takeoff heading, then one straight step
                            x, y, h, r = fly(x0, y0, action, 0.0, 0, True)
                        else:
                            x, y, h, r = fly(nx[node], ny[node], nh[node], action, k - 1)
                        leaf = k >= depth
                    child = len(nx)
                    nx.append(x)
                    ny.append(y)
                    nh.append(h)
                    nr.append(r)
                    nk.append(k)
                    nleaf.append(leaf)
                    if leaf:
                        nacts.append(None)
                    else:
                        near_target = hypot(tx - x, ty - y) < d_land
                        nacts.append(landing_actions if near_target else flying_actions)
                        tail = rollout(x, y, h, k)
                    nkids.append([])
                    nN.append(0)
                    nW.append(0.0)
                    nQ.append(0.0)
                    nB.append(0.0)
                    kids.append(child)
                    path.append(child)
                    break
                # UCB1: Q + c sqrt(ln N / n); the first maximum wins ties.
                bonus = c_sqrt_log[nN[node]]
                ucb = [nQ[kid] + bonus * nB[kid] for kid in kids]
                node = kids[ucb.index(max(ucb))]
                path.append(node)
            # Back up: the return from each node on the path includes its own step's reward.
            value = tail
            for node in reversed(path):
                if node:
                    value = nr[node] + gamma * value
                n = nN[node] + 1
                nN[node] = n
                nW[node] += value
                nQ[node] = nW[node] / n
                nB[node] = inv_sqrt[n]

        means = [nQ[kid] for kid in nkids[0]]
        return root_actions[means.index(max(means))]


def _check_real(name: str, value, *, positive: bool = False) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    if not math.isfinite(value) or value < 0 or (positive and value == 0):
        raise ValueError(f"{name} must be finite and {'>' if positive else '>='} 0, got {value!r}")


def _check_int(name: str, value) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
