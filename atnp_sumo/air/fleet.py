"""The air fleet's state: one numpy array per field over the ``n`` agents (eVTOLs).

This is the paper's agent configuration ``g_i = (x_i, y_i, theta_i, k_i, p_i, f_i)`` stored
column-wise, plus the controller's bookkeeping (``target``, ``assigned``). Element ``a`` of every
array describes agent ``a``. Indices are 0-based and ``-1`` means "none", where the paper uses
1-based indices and 0 for "none": the paper's ``k_i = 0`` (flying) is ``grounded_at == -1`` here.

A step of the air model is array arithmetic over these fields (see :mod:`atnp_sumo.air.kinematics`);
nothing in this package keeps a per-agent Python object.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_FLOAT_FIELDS = ("x", "y", "heading")
_INT_FIELDS = ("level", "grounded_at", "passenger", "target", "assigned")
_FIELDS = _FLOAT_FIELDS + _INT_FIELDS


@dataclass(eq=False)
class FleetState:
    """Parallel arrays over the fleet; mutable in place (``fleet.x[mask] = ...``).

    The constructor validates and normalises its arguments (float64 / int64, 1-D, equal lengths,
    finite positions, indices >= -1, heading already wrapped to (-pi, pi], e.g. by
    ``kinematics.wrap_angle``); arrays that already have the right dtype are used as given.
    Code that later assigns to the arrays is trusted; :meth:`check` re-validates on demand.
    """

    x: np.ndarray  # [m] region-frame easting of each agent
    y: np.ndarray  # [m] region-frame northing of each agent
    heading: np.ndarray  # [rad] from +x, counter-clockwise, wrapped to (-pi, pi]
    level: np.ndarray  # int, flight level index 0..F-1 (meaningful while flying)
    grounded_at: np.ndarray  # int, vertiport index the agent stands at; -1 = flying
    passenger: np.ndarray  # int, passenger index on board; -1 = none
    target: np.ndarray  # int, vertiport index the agent is heading for; -1 = none
    assigned: np.ndarray  # int, passenger assigned but not yet picked up; -1 = none

    def __post_init__(self):
        for name in _FLOAT_FIELDS:
            setattr(self, name, _as_1d(getattr(self, name), np.float64, name))
        for name in _INT_FIELDS:
            value = np.asarray(getattr(self, name))
            if value.size and not np.issubdtype(value.dtype, np.integer):
                raise ValueError(f"{name} must hold integers, got dtype {value.dtype}")
            setattr(self, name, _as_1d(value, np.int64, name))
        self.check()

    @classmethod
    def grounded(
        cls,
        vertiport_of_agent,
        vertiport_x,
        vertiport_y,
    ) -> FleetState:
        """A fleet standing at vertiports: agent ``a`` at vertiport ``vertiport_of_agent[a]``.

        Position is the vertiport's, heading 0, flight level 0, no passenger, target or assignment.
        """
        vp = np.asarray(vertiport_of_agent)
        if vp.size and not np.issubdtype(vp.dtype, np.integer):
            raise ValueError(f"vertiport_of_agent must hold integers, got dtype {vp.dtype}")
        vp = _as_1d(vp, np.int64, "vertiport_of_agent")
        vx = _as_1d(vertiport_x, np.float64, "vertiport_x")
        vy = _as_1d(vertiport_y, np.float64, "vertiport_y")
        if vx.shape != vy.shape:
            raise ValueError(f"vertiport_x and vertiport_y differ: {vx.size} != {vy.size} entries")
        if vp.size and (vp.min() < 0 or vp.max() >= vx.size):
            raise ValueError(f"vertiport_of_agent must lie in 0..{vx.size - 1}")
        n = vp.size
        none = np.full(n, -1, dtype=np.int64)
        return cls(
            x=vx[vp],
            y=vy[vp],
            heading=np.zeros(n),
            level=np.zeros(n, dtype=np.int64),
            grounded_at=vp.copy(),
            passenger=none.copy(),
            target=none.copy(),
            assigned=none.copy(),
        )

    @property
    def n(self) -> int:
        """Number of agents."""
        return int(self.x.size)

    def __len__(self) -> int:
        return self.n

    @property
    def flying(self) -> np.ndarray:
        """Boolean mask of agents in the air (``grounded_at == -1``); a new array each call."""
        return self.grounded_at < 0

    def copy(self) -> FleetState:
        """An independent copy (fresh arrays, no re-validation)."""
        return self._unchecked({name: getattr(self, name).copy() for name in _FIELDS})

    def subset(self, indices) -> FleetState:
        """The agents at ``indices`` (integer indices or a boolean mask), as fresh arrays.

        Agent ``k`` of the result is agent ``indices[k]`` of this fleet; passenger, vertiport and
        target indices are kept as they are (they do not index agents).
        """
        idx = np.asarray(indices)
        if idx.dtype == bool:
            if idx.shape != (self.n,):
                raise ValueError(f"a boolean mask must have shape ({self.n},), got {idx.shape}")
        elif idx.size and not np.issubdtype(idx.dtype, np.integer):
            raise ValueError(f"indices must be integers or a boolean mask, got dtype {idx.dtype}")
        else:
            idx = idx.astype(np.int64, copy=False).reshape(-1)
            if idx.size and (idx.min() < -self.n or idx.max() >= self.n):
                raise ValueError(f"indices must lie in 0..{self.n - 1}")
        # Fancy indexing always returns a copy.
        return self._unchecked({name: getattr(self, name)[idx] for name in _FIELDS})

    def check(self) -> None:
        """Raise ``ValueError`` if the arrays are inconsistent (shapes, dtypes, ranges)."""
        n = self.x.size
        for name in _FIELDS:
            value = getattr(self, name)
            if not isinstance(value, np.ndarray) or value.shape != (n,):
                shape = getattr(value, "shape", None)
                raise ValueError(f"{name} must be an array of shape ({n},), got {shape}")
            want = np.float64 if name in _FLOAT_FIELDS else np.int64
            if value.dtype != want:
                raise ValueError(f"{name} must have dtype {np.dtype(want)}, got {value.dtype}")
        for name in _FLOAT_FIELDS:
            if not np.all(np.isfinite(getattr(self, name))):
                raise ValueError(f"{name} must be finite")
        if n and not np.all((self.heading > -np.pi) & (self.heading <= np.pi)):
            raise ValueError("heading must be wrapped to (-pi, pi] (see kinematics.wrap_angle)")
        if n and self.level.min() < 0:
            raise ValueError("level must be >= 0")
        for name in ("grounded_at", "passenger", "target", "assigned"):
            value = getattr(self, name)
            if n and value.min() < -1:
                raise ValueError(f"{name} must be >= -1 (-1 = none)")

    @classmethod
    def _unchecked(cls, arrays: dict[str, np.ndarray]) -> FleetState:
        # Build without __post_init__: for copies of an already valid state (planner rollouts).
        fleet = object.__new__(cls)
        fleet.__dict__.update(arrays)
        return fleet


def _as_1d(value, dtype, name: str) -> np.ndarray:
    array = np.asarray(value, dtype=dtype)
    if array.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got shape {array.shape}")
    return array
