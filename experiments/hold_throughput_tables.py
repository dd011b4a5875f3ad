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
    """(metered rows, baseline rows), each by seed."""
    with (folder / "results.csv").open(newline="", encoding="utf-8") as f:
        rows = [r for r in csv.DictReader(f) if r["status"] == "ok"]
    metered = {int(r["seed"]): r for r in rows if r["control.hold"] == "metered"}
    baseline = {int(r["seed"]): r for r in rows if r["control.assignment"] == "greedy"}
    return metered, baseline


def number(row: dict, key: str) -> float:
    return float(row[key])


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
                   f"{wait[-1] / base_wait[-1]:.2f} | {nmac[-1]:.2f} / {base_nmac[-1]:.2f} |")
    w, bw = float(np.mean(wait)), float(np.mean(base_wait))
    n, bn = float(np.mean(nmac)), float(np.mean(base_nmac))
    out.append(f"| mean | {np.mean(share):.1%} | {w:.1f} / {bw:.1f} | {w / bw:.2f} | "
               f"{n:.2f} / {bn:.2f} |")
    verdicts = [
        (f"at least {DELIVERED_SHARE:.0%} delivered in every seed",
         min(share) >= DELIVERED_SHARE, f"least {min(share):.1%}"),
        (f"mean wait at most {WAIT_FACTOR:g}x greedy / MCTS's", w <= WAIT_FACTOR * bw,
         f"{w:.1f} s against {WAIT_FACTOR * bw:.1f} s"),
        ("NMAC per agent-hour no higher than greedy / MCTS's", n <= bn,
         f"{n:.2f} against {bn:.2f}"),
    ]
    out += ["", "| target | met | measured |", "| --- | --- | --- |"]
    out += [f"| {what} | {'yes' if ok else 'NO'} | {measured} |"
            for what, ok, measured in verdicts]
    met = all(ok for _, ok, _ in verdicts)
    out += ["", f"**The metered rule {'meets' if met else 'misses'} "
                f"{'every' if met else 'at least one'} target** ({len(seeds)} seeds)."]
    return "\n".join(out) + "\n"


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
