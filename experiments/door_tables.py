"""The door-to-door tables of docs/results.md, from a finished sweep of experiments/door.toml.

    python experiments/door_tables.py results/door [--output results/door/report.md]

Two tables, in markdown:

1. per setting (ride beyond the walk, vertiports), mean and standard deviation over the seeds of
   the run's ``door_to_door`` figures (from ``results.csv``);
2. who gains: every traveller of every seed pooled per setting and straight-distance band, the
   share faster than by car and the median time saved (from each run's ``door-trips.csv``).
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

PROJECT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(PROJECT))

from atnp_sumo.files import atomic_write_text  # noqa: E402
from atnp_sumo.runs.door import read_door_trips  # noqa: E402

BANDS_KM = (0, 5, 10, 15, 20, 30, 200)
FIGURES = (  # column in results.csv, header, scale, decimals
    ("door_to_door.air_total_mean_s", "air door to door [min]", 1 / 60, 1),
    ("door_to_door.car_total_mean_s", "car [min]", 1 / 60, 1),
    ("door_to_door.taxi_total_mean_s", "ground taxi [min]", 1 / 60, 1),
    ("door_to_door.time_saved_vs_car_mean_s", "saved vs car [min]", 1 / 60, 1),
    ("door_to_door.share_faster_than_car", "faster than car", 100, 0),
    ("door_to_door.break_even_straight_m", "break-even [km]", 1 / 1000, 1),
    ("door_to_door.access_mean_s", "access [min]", 1 / 60, 1),
    ("door_to_door.vertiport_wait_mean_s", "vertiport wait [min]", 1 / 60, 1),
    ("door_to_door.flight_mean_s", "flight [min]", 1 / 60, 1),
    ("door_to_door.egress_mean_s", "egress [min]", 1 / 60, 1),
    ("door_to_door.taxi_wait_mean_s", "taxi wait [min]", 1 / 60, 1),
)


def read_results(directory: Path) -> list[dict]:
    with open(directory / "results.csv", newline="", encoding="utf-8") as f:
        return [r for r in csv.DictReader(f) if r["status"] == "ok"]


def setting_of(row: dict) -> tuple[str, int]:
    return row["door.ride"], int(float(row["map.vertiports"]))


def cell(values: list[float], scale: float, decimals: int) -> str:
    values = [v * scale for v in values if np.isfinite(v)]
    if not values:
        return "-"
    if len(values) == 1:
        return f"{values[0]:.{decimals}f}"
    return f"{np.mean(values):.{decimals}f} ± {np.std(values, ddof=1):.{decimals}f}"


def settings_table(rows: list[dict]) -> list[str]:
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault(setting_of(r), []).append(r)
    out = ["| ride beyond 1 km | vertiports | seeds | "
           + " | ".join(h for _, h, _, _ in FIGURES) + " |",
           "| --- " * (3 + len(FIGURES)) + "|"]
    for (ride, m), group in sorted(groups.items()):
        cells = []
        for column, _, scale, decimals in FIGURES:
            values = [float(r[column]) if r.get(column) not in ("", None) else np.nan
                      for r in group]
            cells.append(cell(values, scale, decimals))
        out.append(f"| {ride} | {m} | {len(group)} | " + " | ".join(cells) + " |")
    return out


def bands_table(directory: Path, rows: list[dict]) -> list[str]:
    pooled: dict[tuple, list[tuple]] = {}
    for r in rows:
        path = directory / r["run_id"] / "door-trips.csv"
        if not path.is_file():
            continue
        trips = read_door_trips(path)
        saved = trips["car_total_s"] - trips["total_s"]
        ok = np.isfinite(saved)
        pooled.setdefault(setting_of(r), []).append((trips["straight_m"][ok] / 1000, saved[ok]))
    header = [f"{a}–{b} km" if b < 200 else f"> {a} km" for a, b in zip(BANDS_KM, BANDS_KM[1:],
                                                                         strict=False)]
    out = ["| ride beyond 1 km | vertiports | " + " | ".join(header) + " |",
           "| --- " * (2 + len(header)) + "|"]
    for (ride, m), parts in sorted(pooled.items()):
        d = np.concatenate([p[0] for p in parts])
        s = np.concatenate([p[1] for p in parts])
        cells = []
        for a, b in zip(BANDS_KM, BANDS_KM[1:], strict=False):
            pick = (d >= a) & (d < b)
            if not pick.any():
                cells.append("-")
                continue
            cells.append(f"{np.mean(s[pick] > 0):.0%} faster, median {np.median(s[pick]) / 60:+.1f}"
                         f" min (n = {pick.sum()})")
        out.append(f"| {ride} | {m} | " + " | ".join(cells) + " |")
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("directory", type=Path)
    parser.add_argument("--output", type=Path)
    args = parser.parse_args(argv)
    rows = read_results(args.directory)
    lines = ["# Door to door: air taxi against car and ground taxi", "",
             f"From `{args.directory}` ({len(rows)} runs); `python experiments/door_tables.py "
             f"{args.directory}` rebuilds this page.", "",
             "## Per setting: mean ± standard deviation over the seeds", "",
             *settings_table(rows), "",
             "## Who gains: every traveller of every seed, by straight distance door to door",
             "", "Share of travellers faster by air than by car, and the median time saved "
             "(car - air; > 0: air faster).", "", *bands_table(args.directory, rows), ""]
    text = "\n".join(lines)
    print(text)
    atomic_write_text(args.output or args.directory / "report.md", text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
