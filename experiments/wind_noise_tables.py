"""Tables of the wind and noise sweeps (issue #30) for docs/results.md, from a sweep's folder.

    python experiments/wind_noise_tables.py results/wind [--places networks/nyc/places.csv]
        [--output FILE]

Groups the runs of the sweep folder by every swept key but the seed and prints, per group, the
mean and the range over the seeds of the waits, energy, conflicts and (noise runs) the summary's
``noise`` block; with noise, the five cells with the most people at 55 dB Lden or more over all
runs of the first group, named by the nearest GeoNames place of the region (``--places``, by
default the region's ``places.csv``) with their mean Lden over the seeds. What it prints is also
written, atomically, to ``--output`` (default ``FOLDER/tables.md``: the sweep's ``report.md`` is
``python -m atnp_sumo.report``'s).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

PROJECT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(PROJECT))

from atnp_sumo.files import atomic_write_text  # noqa: E402

#: the file written beside the sweep's report.md unless --output says otherwise
TABLES = "tables.md"
AIR = ("wait_mean_s", "wait_max_s", "energy_kwh", "los_per_agent_hour", "nmac_per_agent_hour",
       "los_events", "nmac_events", "trip_ratio_mean", "distance_flown_m")
NOISE = ("people_lden_above_55_db", "people_lmax_above_65_db", "population_weighted_lden_db",
         "overflights_per_person_mean", "max_lden_db")


def runs_of(folder: Path):
    for summary_path in sorted(folder.glob("*/summary.json")):
        summary = json.loads(summary_path.read_text())
        if summary.get("status") != "complete":
            continue
        yield summary_path.parent, summary


def swept_keys(folder: Path) -> list[str]:
    sweep = folder / "sweep.toml"
    keys = []
    if sweep.is_file():
        import tomllib

        data = tomllib.loads(sweep.read_text())
        for block in data.get("block", []):
            for key, value in block.items():
                if isinstance(value, list) and value and isinstance(value[0], dict):
                    keys += [k for k in value[0] if k not in keys]
                elif isinstance(value, list) and key not in keys:
                    keys.append(key)
    return keys


def fmt(values) -> str:
    values = [v for v in values if v is not None]
    if not values:
        return "-"
    mean = float(np.mean(values))
    if len(values) == 1:
        return f"{mean:,.3g}" if abs(mean) < 100 else f"{mean:,.0f}"
    lo, hi = min(values), max(values)
    if abs(mean) < 100:
        return f"{mean:,.3g} ({lo:,.3g}-{hi:,.3g})"
    return f"{mean:,.0f} ({lo:,.0f}-{hi:,.0f})"


def nearest_places(places_path: Path, x, y) -> list[str]:
    with open(places_path, newline="") as handle:
        places = [row for row in csv.DictReader(handle)]
    px = np.array([float(p["x"]) for p in places])
    py = np.array([float(p["y"]) for p in places])
    names = [p["name"] for p in places]
    out = []
    for cx, cy in zip(x, y, strict=True):
        k = int(np.argmin(np.hypot(px - cx, py - cy)))
        out.append(f"{names[k]} ({np.hypot(px[k] - cx, py[k] - cy) / 1e3:.1f} km)")
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path)
    parser.add_argument("--places", type=Path)
    parser.add_argument("--output", type=Path, help=f"default FOLDER/{TABLES}")
    args = parser.parse_args(argv)
    lines: list[str] = []
    keys = swept_keys(args.folder)
    groups = defaultdict(list)
    for path, summary in runs_of(args.folder):
        config = summary["config"]
        groups[tuple(config.get(k) for k in keys)].append((path, summary))
    if not groups:
        raise SystemExit(f"no complete run in {args.folder}")
    noise = any("noise" in s for runs in groups.values() for _, s in runs)
    metrics = [("air", m) for m in AIR] + ([("noise", m) for m in NOISE] if noise else [])
    header = [*keys, "seeds", *[m for _, m in metrics]]
    lines.append("| " + " | ".join(header) + " |")
    lines.append("|" + " --- |" * len(header))
    for key in sorted(groups, key=lambda k: tuple(-1 if v is None else v for v in k)):
        runs = groups[key]
        cells = [str(v) for v in key] + [str(len(runs))]
        for block, metric in metrics:
            cells.append(fmt([(s.get(block) or {}).get(metric) for _, s in runs]))
        lines.append("| " + " | ".join(cells) + " |")
    if noise:
        for key in sorted(groups):
            runs = groups[key]
            region = runs[0][1]["config"]["region"]
            places = args.places or PROJECT / "networks" / region / "places.csv"
            tables = [np.genfromtxt(p / "noise-exposure.csv", delimiter=",", names=True)
                      for p, _ in runs]
            lden = np.mean([10 ** (t["lden_db"] / 10) for t in tables], axis=0)
            with np.errstate(divide="ignore", invalid="ignore"):
                lden = 10 * np.log10(lden)
            t = tables[0]
            loud = np.nan_to_num(lden, nan=-np.inf) >= 55.0
            order = np.argsort(-np.where(loud, t["people"], -1))[:5]
            order = order[loud[order]]
            group = ", ".join(f"{k} = {v}" for k, v in zip(keys, key, strict=True))
            if not order.size:
                lines.append(f"\n{group}: no cell at 55 dB Lden or more (energy mean over "
                             f"{len(runs)} seeds)")
                continue
            lines.append(f"\n{group}: the cells with the most people at 55 dB Lden or more "
                         f"(energy mean over {len(runs)} seeds)")
            names = nearest_places(places, t["cell_x"][order], t["cell_y"][order])
            for k, name in zip(order, names, strict=True):
                lines.append(f"- {name}: {t['people'][k]:,.0f} people, Lden {lden[k]:.1f} dB, "
                             f"lon {t['lon'][k]:.4f} lat {t['lat'][k]:.4f}")
    text = "\n".join(lines) + "\n"
    print(text, end="")
    atomic_write_text(args.output or args.folder / TABLES, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
