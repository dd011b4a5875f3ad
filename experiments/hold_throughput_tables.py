"""Issue 25's throughput targets, from a sweep's results.csv (results/hold-throughput).

    python experiments/hold_throughput_tables.py results/hold-throughput [--output FILE]

The sweep has two controllers on the same seeds: the full controller under the metered hold
rule, and the baseline, greedy assignment with MCTS (its row's ``control.assignment`` is
``greedy``). The targets, each judged on the means over the seeds (and shown per seed):

- at least 99 % of the passengers delivered (every seed);
- a mean wait at most twice the baseline's;
- NMAC per agent-hour no higher than the baseline's.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

from atnp_sumo.files import atomic_write_text

DELIVERED_SHARE = 0.99
WAIT_FACTOR = 2.0


def load(folder: Path) -> tuple[dict[int, dict], dict[int, dict]]:
    """(metered rows, baseline rows), each by seed. Every seed of the sweep must have one
    finished run of each: a failed or missing run is the one that could miss a target, so it
    is refused, not left out."""
    with (folder / "results.csv").open(newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    sides: dict[str, dict[int, dict]] = {"metered": {}, "greedy": {}}
    for r in rows:
        side = ("metered" if r["control.hold"] == "metered"
                else "greedy" if r["control.assignment"] == "greedy" else None)
        if side is None:
            continue
        seed = int(r["seed"])
        if seed in sides[side]:
            raise ValueError(f"seed {seed}: two {side} runs ({sides[side][seed]['run_id']}, "
                             f"{r['run_id']})")
        sides[side][seed] = r
    seeds = sorted(set(sides["metered"]) | set(sides["greedy"]))
    for seed in seeds:
        for side, runs in sides.items():
            if seed not in runs:
                raise ValueError(f"seed {seed}: no {side} run")
            if runs[seed]["status"] != "ok":
                raise ValueError(f"seed {seed}: the {side} run {runs[seed]['run_id']} is "
                                 f"{runs[seed]['status']!r}, not ok")
    return sides["metered"], sides["greedy"]


def number(row: dict, key: str) -> float:
    try:
        return float(row[key])
    except (KeyError, ValueError):
        raise ValueError(f"run {row.get('run_id', '?')} (seed {row.get('seed', '?')}): {key} = "
                         f"{row.get(key)!r} is not a number") from None


def table(metered: dict[int, dict], baseline: dict[int, dict]) -> str:
    seeds = sorted(set(metered) & set(baseline))
    if not seeds:
        raise ValueError("no seed has both a metered run and a greedy baseline run")
    out = ["| seed | delivered (metered) | mean wait metered / greedy [s] | ratio | "
           "NMAC / agent-h metered / greedy |", "| --- | --- | --- | --- | --- |"]
    share, wait, base_wait, nmac, base_nmac = [], [], [], [], []
    for s in seeds:
        m, b = metered[s], baseline[s]
        share.append(number(m, "air.passengers_delivered") / number(m, "air.passengers_total"))
        wait.append(number(m, "air.wait_mean_s"))
        base_wait.append(number(b, "air.wait_mean_s"))
        nmac.append(number(m, "air.nmac_per_agent_hour"))
        base_nmac.append(number(b, "air.nmac_per_agent_hour"))
        out.append(f"| {s} | {share[-1]:.1%} | {wait[-1]:.1f} / {base_wait[-1]:.1f} | "
                   f"{ratio(wait[-1], base_wait[-1])} | {nmac[-1]:.2f} / {base_nmac[-1]:.2f} |")
    w, bw = float(np.mean(wait)), float(np.mean(base_wait))
    n, bn = float(np.mean(nmac)), float(np.mean(base_nmac))
    out.append(f"| mean | {np.mean(share):.1%} | {w:.1f} / {bw:.1f} | {ratio(w, bw)} | "
               f"{n:.2f} / {bn:.2f} |")
    wait_seeds = sum(a <= WAIT_FACTOR * b for a, b in zip(wait, base_wait, strict=True))
    nmac_seeds = sum(a <= b for a, b in zip(nmac, base_nmac, strict=True))
    verdicts = [
        (f"at least {DELIVERED_SHARE:.0%} delivered in every seed",
         min(share) >= DELIVERED_SHARE, f"least {min(share):.1%}"),
        (f"mean wait at most {WAIT_FACTOR:g}x greedy / MCTS's", w <= WAIT_FACTOR * bw,
         f"{w:.1f} s against {WAIT_FACTOR * bw:.1f} s; {wait_seeds} of {len(seeds)} seeds"),
        ("NMAC per agent-hour no higher than greedy / MCTS's", n <= bn,
         f"{n:.2f} against {bn:.2f}; {nmac_seeds} of {len(seeds)} seeds"),
    ]
    out += ["", "| target (on the means) | met | measured |", "| --- | --- | --- |"]
    out += [f"| {what} | {'yes' if ok else 'NO'} | {measured} |"
            for what, ok, measured in verdicts]
    met = all(ok for _, ok, _ in verdicts)
    out += ["", f"**The metered rule {'meets' if met else 'misses'} "
                f"{'every' if met else 'at least one'} target** ({len(seeds)} seeds)."]
    return "\n".join(out) + "\n"


def ratio(a: float, b: float) -> str:
    return f"{a / b:.2f}" if b > 0 else "-"


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", type=Path, help="the sweep folder (its results.csv)")
    parser.add_argument("--output", type=Path, help="write the markdown here too")
    args = parser.parse_args(argv)
    try:
        text = table(*load(args.results))
    except (OSError, KeyError, ValueError) as error:
        sys.exit(f"hold_throughput_tables: {args.results}: {error}")
    print(text, end="")
    if args.output:
        atomic_write_text(args.output, text)


if __name__ == "__main__":
    main()
