"""Noise exposure of the people under the network: Lden, Lmax and overflights per population cell.

Source model (A-weighted, one band; the figures and their sources are in docs/wind-noise.md)
-------------------------------------------------------------------------------------------
An aircraft in flight is a point source whose level at slant distance ``r`` is::

    L(r) = L_ref - 20 lg(r / r_ref) - alpha (r - r_ref)

(spherical spreading and atmospheric absorption ``alpha`` [dB/m]), with ``L_ref`` the level at
the reference distance ``r_ref``: 45.2 dBA at 500 m in cruise. A take-off or a landing (hover and
transition, louder) is a point source ``terminal_height_m`` above its vertiport emitting
``terminal_db`` at ``terminal_reference_m`` (65 dBA at 100 m) for ``terminal_s`` seconds. A
cruising aircraft flies at its flight level's altitude (``air.lowest_level_m + level x
air.level_spacing_m``) and the receivers are the population cells' centres on the ground.

Exposure of a straight segment (exact for the spreading)
--------------------------------------------------------
Over a step an aircraft moves on a straight segment at a constant ground speed ``V``. A receiver
at slant distance ``b`` from the segment's line (``b^2 = h^2 + d_perp^2``) sees ``r(s) =
sqrt(b^2 + s^2)`` at along-track position ``s``; with ``s = b tan(phi)`` the sound exposure is::

    E = int 10^(L(r)/10) dt = 10^(L_ref/10) r_ref^2 / (V b) int_phi0^phi1
        10^(-alpha (b sec(phi) - r_ref) / 10) dphi

exact in closed form (``atan`` of the ends) without absorption; the absorption factor is smooth
in ``phi`` and is integrated by 3-point Gauss-Legendre (checked against adaptive quadrature in the
tests). A receiver farther than one segment length from the segment sees it as a point source
at its midpoint for the step (the midpoint rule: a relative error below (1/2)^2 / 3 = 8 % of a
contribution at least 12 dB below the flyover's; the tests bound the effect on a pass). The
segment's Lmax at the receiver is ``L`` at its closest point. A whole flyover of an infinite
line without absorption gives the classic ``E = 10^(L_ref/10) r_ref^2 pi / (V b)``.

Per cell
--------
* ``Lden = 10 lg( (1 / (86,400 s x days)) sum w(t) E )`` with the EU's weights (Directive
  2002/49/EC, Annex I): 1 by day (07-19 h), 10^(5/10) in the evening (19-23 h), 10 at night
  (23-07 h), on the run's clock (``demand.start_hour`` at t = 0); ``days`` is the run's length
  in days to the nearest whole day, at least 1 (a shorter run is that day's only traffic);
* ``Lmax``: the highest level of any segment or take-off / landing;
* overflights: the passes whose maximum level there reaches ``noise.overflight_db`` (an "N-above"
  count): consecutive steps of one aircraft above it at a cell are one pass; each take-off or
  landing above it counts once.

Aircraft horizontally farther than ``cutoff_m`` from a cell add nothing to it (the vectorised
accumulation visits only the grid cells within the cut-off of each segment).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

DAY_S = 86_400.0
#: EU Lden weights (Directive 2002/49/EC): +5 dB evening 19-23 h, +10 dB night 23-07 h
EVENING_WEIGHT = 10.0 ** 0.5
NIGHT_WEIGHT = 10.0
_GAUSS_NODES, _GAUSS_WEIGHTS = np.polynomial.legendre.leggauss(3)
#: a cell within this many segment lengths of a segment gets its exact integral (see
#: :func:`segment_exposure`); beyond, the segment is a point source at its midpoint
EXACT_LENGTHS = 1.0


@dataclass(frozen=True)
class NoiseParams:
    cruise_db: float = 45.2
    cruise_reference_m: float = 500.0
    terminal_db: float = 65.0
    terminal_reference_m: float = 100.0
    terminal_s: float = 48.0
    terminal_height_m: float = 50.0
    absorption_db_per_km: float = 5.0
    cutoff_m: float = 3000.0
    overflight_db: float = 50.0
    start_hour: int = 0

    @property
    def alpha_db_per_m(self) -> float:
        return self.absorption_db_per_km / 1000.0

    def level_at(self, r_m, *, terminal: bool = False):
        """The source's level [dBA] at slant distance ``r_m`` (cruise or take-off / landing)."""
        l_ref, r_ref = ((self.terminal_db, self.terminal_reference_m) if terminal
                        else (self.cruise_db, self.cruise_reference_m))
        r = np.asarray(r_m, dtype=np.float64)
        return l_ref - 20.0 * np.log10(r / r_ref) - self.alpha_db_per_m * (r - r_ref)


def lden_weight(t_s, start_hour: int = 0):
    """The Lden weight of the moments ``t_s`` [s] on the run's clock."""
    hour = np.mod(start_hour + np.floor(np.asarray(t_s, dtype=np.float64) / 3600.0), 24)
    return np.where((hour >= 7) & (hour < 19), 1.0,
                    np.where((hour >= 19) & (hour < 23), EVENING_WEIGHT, NIGHT_WEIGHT))


class NoiseExposure:
    """Accumulates the exposure of a regular grid of receivers (the population grid's cells).

    ``energy`` (``rows x cols``) holds ``sum w(t) E`` [s, in units of 10^(L/10)], ``peak`` the
    highest intensity ``10^(Lmax/10)`` (``lmax`` in dBA, -inf: never reached), ``overflights``
    the count of passes.
    """

    def __init__(self, params: NoiseParams, *, rows: int, cols: int, cell_m: float,
                 x0: float = 0.0, y0: float = 0.0, exact_lengths: float = EXACT_LENGTHS):
        self.params = params
        self.exact_lengths = float(exact_lengths)
        self.rows, self.cols, self.cell_m, self.x0, self.y0 = rows, cols, cell_m, x0, y0
        self.energy = np.zeros((rows, cols))
        self.peak = np.zeros((rows, cols))  # 10^(Lmax/10)
        self.overflights = np.zeros((rows, cols), dtype=np.int64)
        self._above = np.empty(0, np.int64)  # keys agent * cells + cell above at the last step
        self.end_s = 0.0

    def add_segments(self, t0: float, t1: float, agents, x0, y0, x1, y1, altitude_m) -> None:
        """Aircraft ``agents`` flew straight from ``(x0, y0)`` to ``(x1, y1)`` [m] at
        ``altitude_m`` between ``t0`` and ``t1`` [s] (one step)."""
        p = self.params
        arrays = [np.ascontiguousarray(a, dtype=np.float64) for a in (x0, y0, x1, y1,
                                                                      altitude_m)]
        weight = float(lden_weight(0.5 * (t0 + t1), p.start_hour))
        above = segment_exposure(
            np.ascontiguousarray(agents, dtype=np.int64), *arrays, float(t1 - t0), weight,
            p.cruise_db, p.cruise_reference_m, p.alpha_db_per_m, p.cutoff_m,
            10.0 ** (p.overflight_db / 10.0), self.x0, self.y0, self.cell_m, self.energy,
            self.peak, self.overflights,
            self._above, _GAUSS_NODES, _GAUSS_WEIGHTS, self.exact_lengths)
        self._above = np.sort(above)
        self.end_s = max(self.end_s, t1)

    def add_terminal(self, t: float, x, y) -> None:
        """Take-offs or landings at ``(x, y)`` [m] starting at ``t`` [s]."""
        p = self.params
        x = np.ascontiguousarray(x, dtype=np.float64)
        if not x.size or p.terminal_s <= 0:
            return
        weight = float(lden_weight(t + 0.5 * p.terminal_s, p.start_hour))
        terminal_exposure(x, np.ascontiguousarray(y, dtype=np.float64), p.terminal_height_m,
                          p.terminal_s, weight, p.terminal_db, p.terminal_reference_m,
                          p.alpha_db_per_m, p.cutoff_m, 10.0 ** (p.overflight_db / 10.0),
                          self.x0, self.y0, self.cell_m, self.energy, self.peak,
                          self.overflights)
        self.end_s = max(self.end_s, t + p.terminal_s)

    def days(self) -> int:
        """The days Lden averages over: every day the run's traffic reaches into, at least 1,
        with an hour's grace (a day of demand whose last landings run a few minutes past
        midnight is one day, not two; a run of a day and a half is two, not one, which would
        put 1.7 dB on every cell)."""
        return max(1, math.ceil((self.end_s - 3600.0) / DAY_S))

    @property
    def lmax(self) -> np.ndarray:
        """Lmax [dB] of every cell (-inf where nothing was heard)."""
        with np.errstate(divide="ignore"):
            return 10.0 * np.log10(self.peak)

    def lden_db(self) -> np.ndarray:
        """Lden [dB] of every cell (-inf where nothing was heard)."""
        with np.errstate(divide="ignore"):
            return 10.0 * np.log10(self.energy / (DAY_S * self.days()))


@njit(cache=True)
def _segment_energy(b, s0, s1, speed, decay, r_ref, nodes, weights):
    # int (r_ref / r)^2 exp(-decay (r - r_ref)) ds / speed over s0..s1 at distance b.
    phi0 = math.atan2(s0, b)
    phi1 = math.atan2(s1, b)
    if decay == 0.0:
        integral = phi1 - phi0
    else:
        half = 0.5 * (phi1 - phi0)
        mid = 0.5 * (phi1 + phi0)
        integral = 0.0
        for q in range(nodes.size):
            integral += weights[q] * math.exp(-decay * (b / math.cos(mid + half * nodes[q])
                                                        - r_ref))
        integral *= half
    return r_ref * r_ref / (speed * b) * integral


@njit(cache=True)
def segment_exposure(agents, x0, y0, x1, y1, alt, duration, weight, l_ref, r_ref, alpha, cutoff,
                     threshold, gx0, gy0, cell, energy, peak_intensity, overflights, above_before,
                     nodes, weights, exact_lengths):
    """Adds each segment's weighted exposure and peak intensity (``10^(Lmax/10)``) to the grid
    cells within ``cutoff`` of it; counts a new overflight where a segment reaches the intensity
    ``threshold`` at a cell it did not reach at the last call (``above_before``: sorted keys).
    Returns this call's keys.

    A cell closer to the segment than ``exact_lengths`` times its length gets the exact
    segment integral; a farther one sees the segment as a point source at its midpoint for the
    step (relative error (L / 2r)^2 / 3: below 5 % of an already faint contribution at 1.3
    lengths)."""
    rows, cols = energy.shape
    cells = rows * cols
    source = 10.0 ** (l_ref / 10.0)
    lmax = peak_intensity
    decay = alpha * math.log(10.0) / 10.0  # [1/m]: 10^(-alpha r / 10) = exp(-decay r)
    cutoff2 = cutoff * cutoff
    above = np.empty(64, np.int64)
    count = 0
    for a in range(x0.size):
        ax, ay, bx, by, h = x0[a], y0[a], x1[a], y1[a], alt[a]
        h2 = h * h
        dx, dy = bx - ax, by - ay
        length = math.hypot(dx, dy)
        ux, uy = (dx / length, dy / length) if length > 0.0 else (1.0, 0.0)
        mx, my = 0.5 * (ax + bx), 0.5 * (ay + by)
        exact2 = (exact_lengths * length) ** 2
        moving = length > 1e-6 * (h + 1.0)
        c_lo = max(0, int(math.floor((min(ax, bx) - cutoff - gx0) / cell)))
        c_hi = min(cols - 1, int(math.floor((max(ax, bx) + cutoff - gx0) / cell)))
        r_lo = max(0, int(math.floor((min(ay, by) - cutoff - gy0) / cell)))
        r_hi = min(rows - 1, int(math.floor((max(ay, by) + cutoff - gy0) / cell)))
        for i in range(r_lo, r_hi + 1):
            cy = gy0 + (i + 0.5) * cell
            for j in range(c_lo, c_hi + 1):
                cx = gx0 + (j + 0.5) * cell
                # along-track coordinate of the receiver's foot point from the segment's start
                px, py = cx - ax, cy - ay
                along = px * ux + py * uy
                nearest = along if along > 0.0 else 0.0
                nearest = nearest if nearest < length else length
                ex, ey = px - nearest * ux, py - nearest * uy
                gap2 = ex * ex + ey * ey
                if gap2 > cutoff2:
                    continue
                # (1 m at least: a source at ground level right on a cell centre)
                r_min = max(math.sqrt(h2 + gap2), 1.0)
                ratio = r_ref / r_min
                peak = source * ratio * ratio * math.exp(-decay * (r_min - r_ref))
                if moving and gap2 < exact2:
                    perp2 = px * px + py * py - along * along
                    b = max(math.sqrt(h2 + (perp2 if perp2 > 0.0 else 0.0)), 1.0)
                    e = source * _segment_energy(b, -along, length - along, length / duration,
                                                 decay, r_ref, nodes, weights)
                else:  # far (or standing still): a point source at the midpoint for the step
                    qx, qy = cx - mx, cy - my
                    r_mid = max(math.sqrt(h2 + qx * qx + qy * qy), 1.0)
                    ratio = r_ref / r_mid
                    e = source * duration * ratio * ratio * math.exp(-decay * (r_mid - r_ref))
                energy[i, j] += weight * e
                if peak > lmax[i, j]:
                    lmax[i, j] = peak
                if peak >= threshold:
                    key = agents[a] * cells + i * cols + j
                    k = np.searchsorted(above_before, key)
                    if k == above_before.size or above_before[k] != key:
                        overflights[i, j] += 1
                    if count == above.size:
                        grown = np.empty(2 * above.size, np.int64)
                        grown[:count] = above[:count]
                        above = grown
                    above[count] = key
                    count += 1
    return above[:count]


@njit(cache=True)
def terminal_exposure(x, y, height, duration, weight, l_ref, r_ref, alpha, cutoff, threshold,
                      gx0, gy0, cell, energy, peak_intensity, overflights):
    """Adds take-offs or landings (point sources ``height`` above ``(x, y)`` for ``duration``);
    ``threshold`` and ``peak_intensity`` as in :func:`segment_exposure`."""
    rows, cols = energy.shape
    source = 10.0 ** (l_ref / 10.0)
    decay = alpha * math.log(10.0) / 10.0
    for a in range(x.size):
        c_lo = max(0, int(math.floor((x[a] - cutoff - gx0) / cell)))
        c_hi = min(cols - 1, int(math.floor((x[a] + cutoff - gx0) / cell)))
        r_lo = max(0, int(math.floor((y[a] - cutoff - gy0) / cell)))
        r_hi = min(rows - 1, int(math.floor((y[a] + cutoff - gy0) / cell)))
        for i in range(r_lo, r_hi + 1):
            cy = gy0 + (i + 0.5) * cell
            for j in range(c_lo, c_hi + 1):
                cx = gx0 + (j + 0.5) * cell
                gap = math.hypot(cx - x[a], cy - y[a])
                if gap > cutoff:
                    continue
                r = math.sqrt(height * height + gap * gap)
                r = r if r > 1.0 else 1.0
                ratio = r_ref / r
                peak = source * ratio * ratio * math.exp(-decay * (r - r_ref))
                energy[i, j] += weight * duration * peak
                if peak > peak_intensity[i, j]:
                    peak_intensity[i, j] = peak
                if peak >= threshold:
                    overflights[i, j] += 1
