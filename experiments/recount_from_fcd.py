"""Recount a run's paper-rule events from its FCD log, with the authors' rule on a dense matrix.

    python experiments/recount_from_fcd.py RUN_DIR

An independent check of ``los_events_cooldown`` / ``nmac_events_cooldown``: reads
``air-fcd.xml`` (every airborne aircraft at every step end, its level as its altitude) and
applies the authors' rule literally on an n x n cooldown matrix: decrement by the step, reset a
grounded aircraft's row and column to 20 s, count ordered pairs on one level below the
threshold with cooldown 0, set a LOS pair's cooldown to 60 s, halve. Prints the summary's counts
beside the recount, and the row-only variant (this project's rule before version 0.2.0).
"""

from __future__ import annotations

import json
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

LOS_M, NMAC_M, COOLDOWN_S, RESET_S = 926.0, 150.0, 60.0, 20.0


def steps_of(run: Path, n: int):
    index = {}
    for timestep in ET.parse(run / "air-fcd.xml").getroot():
        rows = [(e.get("id"), float(e.get("x")), float(e.get("y")), float(e.get("z")))
                for e in timestep]
        for name, *_ in rows:
            index.setdefault(name, len(index))
        yield float(timestep.get("time")), [(index[name], x, y, z) for name, x, y, z in rows]


def recount(run: Path, n: int, *, columns: bool = True) -> tuple[float, float]:
    cooldown = np.full((n, n), RESET_S)  # the fleet starts on the ground
    los = nmac = 0
    previous = 0.0
    for t, rows in steps_of(run, n):
        x, y, z = np.zeros(n), np.zeros(n), np.full(n, -1.0)
        airborne = np.zeros(n, bool)
        for k, xk, yk, zk in rows:
            x[k], y[k], z[k], airborne[k] = xk, yk, zk, True
        cooldown = np.maximum(cooldown - (t - previous), 0.0)
        previous = t
        cooldown[~airborne, :] = RESET_S
        if columns:
            cooldown[:, ~airborne] = RESET_S
        distance = np.hypot(x[:, None] - x[None], y[:, None] - y[None])
        pairs = (z[:, None] == z[None]) & airborne[:, None] & airborne[None]
        np.fill_diagonal(pairs, False)
        ready = pairs & (cooldown <= 1e-9)
        hits = ready & (distance < LOS_M)
        los += int(hits.sum())
        nmac += int((ready & (distance < NMAC_M)).sum())
        cooldown[hits] = COOLDOWN_S
    return los / 2.0, nmac / 2.0


def main(argv=None) -> int:
    run = Path((argv or sys.argv[1:])[0])
    summary = json.loads((run / "summary.json").read_text())
    n = summary["config"]["air.agents"]
    air = summary["air"]
    print(f"summary:            LOS {air['los_events_cooldown']}, NMAC "
          f"{air['nmac_events_cooldown']}")
    print("authors' rule:      LOS {}, NMAC {}".format(*recount(run, n)))
    print("row-only (< 0.2.0): LOS {}, NMAC {}".format(*recount(run, n, columns=False)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
