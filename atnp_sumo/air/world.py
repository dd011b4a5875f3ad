"""The air model's state: parameters, vertiports, the fleet and the passengers, as arrays.

Controllers read an :class:`AirWorld` and return decisions; only :mod:`atnp_sumo.air.sim` changes
it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from atnp_sumo.air.demand import Demand
from atnp_sumo.air.fleet import FleetState
from atnp_sumo.air.operations import Operations
from atnp_sumo.air.wind import Wind

# Passenger states. CANCELLED: a door-to-door passenger who will never reach the origin
# vertiport (no road to it, or stranded by SUMO on the way); the run does not wait for them.
FUTURE, WAITING, RIDING, DELIVERED, CANCELLED = 0, 1, 2, 3, 4


@dataclass(frozen=True)
class AirParams:
    dt_s: float = 10.0  # [s] decision and kinematics step
    speed_m_s: float = 90.0  # [m/s] cruise speed v
    omega_max_rad_s: float = 0.04  # [rad/s]
    landing_radius_m: float = 1700.0  # [m] d_land
    los_m: float = 926.0  # [m]
    nmac_m: float = 150.0  # [m]
    flight_levels: int = 1

    @property
    def step_m(self) -> float:
        """[m] distance flown in one step."""
        return self.speed_m_s * self.dt_s

    def min_flight_time_s(self, distance_m):
        """The shortest flight over a straight route of ``distance_m`` in this model.

        Takeoff spends one step leaving the vertiport (heading already on the target), the agent
        flies straight, and the landing step starts at the first sample strictly within d_land:
        ``(floor((D - d_land) / (v dt)) + 2) dt`` for D >= d_land. The trip ratio divides by it.
        """
        d = np.maximum(np.asarray(distance_m, float) - self.landing_radius_m, 0.0)
        return (np.floor(d / self.step_m) + 2.0) * self.dt_s


@dataclass
class Passengers:
    """The run's passengers (the demand schedule) and their progress, as parallel arrays."""

    time_s: np.ndarray  # [s] arrival at the origin vertiport
    origin: np.ndarray  # vertiport index
    destination: np.ndarray  # vertiport index
    state: np.ndarray = field(init=False)  # FUTURE / WAITING / RIDING / DELIVERED
    agent: np.ndarray = field(init=False)  # exclusive agent (assigned or carrying); -1 = none
    pickup_s: np.ndarray = field(init=False)  # [s] boarding time; nan until then
    dropoff_s: np.ndarray = field(init=False)  # [s] delivery time; nan until then
    flown_m: np.ndarray = field(init=False)  # [m] distance flown on board

    def __post_init__(self):
        p = len(self.time_s)
        self.state = np.zeros(p, dtype=np.int8)
        self.agent = np.full(p, -1, dtype=np.int64)
        self.pickup_s = np.full(p, np.nan)
        self.dropoff_s = np.full(p, np.nan)
        self.flown_m = np.zeros(p)
        self.released = 0  # passengers [0, released) have arrived (time_s is sorted)
        self.arrived = 0  # with arrivals told during the run (arrive()): slots told so far

    @classmethod
    def from_demand(cls, demand: Demand) -> Passengers:
        return cls(demand.time_s.copy(), demand.origin.copy(), demand.destination.copy())

    def arrive(self, slot: int, t: float) -> int:
        """A passenger whose arrival was not known in advance (``time_s`` inf: door to door,
        told by SUMO) is at its origin vertiport at ``t``: it moves to the next free slot, so
        that ``time_s`` stays sorted and slots ``[0, arrived)`` are those that have arrived.
        Returns the slot it now holds; the caller swaps its own slot bookkeeping the same way
        (:meth:`swap_order`)."""
        free = self.arrived
        if not (free <= slot < len(self)) or self.state[slot] != FUTURE:
            raise ValueError(f"slot {slot} is not a future passenger")
        # slots from `free` on hold only future or cancelled passengers: nothing else to swap
        if t < (self.time_s[free - 1] if free else -np.inf):
            raise ValueError(f"arrival at {t} before the last one")
        if slot != free:
            for column in (self.time_s, self.origin, self.destination, self.state):
                column[[free, slot]] = column[[slot, free]]
        self.time_s[free] = t
        self.arrived = free + 1
        return free

    def cancel(self, slot: int) -> None:
        """A future passenger who will never arrive (door to door: see CANCELLED)."""
        if self.state[slot] != FUTURE or np.isfinite(self.time_s[slot]):
            raise ValueError(f"slot {slot} is not a future passenger of unknown arrival")
        self.state[slot] = CANCELLED

    @property
    def settled(self) -> np.ndarray:
        """Delivered or cancelled: nothing more will happen to them."""
        return (self.state == DELIVERED) | (self.state == CANCELLED)

    def __len__(self) -> int:
        return len(self.time_s)

    def waiting(self) -> np.ndarray:
        """Indices of the passengers waiting at their origin now, oldest first."""
        return np.flatnonzero(self.state[: self.released] == WAITING)


@dataclass
class AirWorld:
    params: AirParams
    vertiport_x: np.ndarray  # [m]
    vertiport_y: np.ndarray  # [m]
    arrival_rate_per_h: np.ndarray
    fleet: FleetState
    passengers: Passengers
    t: float = 0.0  # [s] time of the current decision
    # Per-agent totals for the trip logs
    flown_m: np.ndarray = field(default=None)  # [m] total distance flown
    occupied_m: np.ndarray = field(default=None)  # [m] flown with a passenger on board
    occupied_s: np.ndarray = field(default=None)  # [s] airborne with a passenger on board
    grounded_s: np.ndarray = field(default=None)  # [s] on a vertiport, in whole air steps
    customers: np.ndarray = field(default=None)  # passengers delivered
    flight_start_s: np.ndarray = field(default=None)  # [s] takeoff of the current flight
    #: vertiport operations and energy (air.operations); None = the paper's model
    ops: Operations | None = None
    #: the wind (air.wind); None = calm, the paper's model
    wind: Wind | None = None

    def __post_init__(self):
        n = self.fleet.n
        for name in ("flown_m", "occupied_m", "occupied_s", "grounded_s"):
            if getattr(self, name) is None:
                setattr(self, name, np.zeros(n))
        if self.customers is None:
            self.customers = np.zeros(n, dtype=np.int64)
        if self.flight_start_s is None:
            self.flight_start_s = np.full(n, np.nan)

    @property
    def m(self) -> int:
        return len(self.vertiport_x)

    def wind_of(self, agents, levels=None):
        """``(wx, wy)`` [m/s] of the wind on ``agents`` now (their flight levels, or
        ``levels``; a grounded agent's is level 0's), or None in calm air."""
        if self.wind is None:
            return None
        f = self.fleet
        if levels is None:
            levels = np.where(f.grounded_at[agents] < 0, f.level[agents], 0)
        return self.wind.velocity(self.t, levels)
