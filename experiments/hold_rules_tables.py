"""Hold rules side by side, from a sweep's results.csv (issue 25: choose control.hold's default).

    python experiments/hold_rules_tables.py results/hold-rules [MORE_DIRS ...] [--output FILE]

Runs are grouped by every swept key but the hold rule's and ``seed`` (several folders'
rows are pooled; a metered rule is labelled by its parameters where they differ). For each group and
metric: each rule's mean ± sd over its seeds and, against the first rule of the sweep (the
reference, ``threshold``), the seed-paired difference with its paired t-test p-value and
Welch's t-test p-value (bench/compare_versions.py's test). A case gets a verdict only where both
rules ran on two seeds or more. The verdict for the default:
a rule is **no worse in waits** when its mean wait and mean max wait are at most the
reference's or the paired difference is not significant (p >= 0.05); **within noise in
LOS / NMAC** when each of the four rates is lower, or its difference is not significant.
"""

from __future__ import annotations

import argparse
import csv
import functools
import math
import subprocess
from collections import defaultdict
from pathlib import Path

import numpy as np
from scipy.stats import ttest_ind, ttest_rel

from atnp_sumo.experiments.sweep_run import BEFORE_THE_KEY
from atnp_sumo.files import atomic_write_text

WAITS = ("air.wait_mean_s", "air.wait_max_s")
SAFETY = ("air.los_per_agent_hour", "air.nmac_per_agent_hour", "air.los_per_agent_paper",
          "air.nmac_per_agent_paper")
OTHERS = ("air.hold_mean_s", "air.hold_per_takeoff_s", "air.trip_ratio_mean",
          "air.passengers_per_agent_hour", "delivered_share", "air.sim_time_s")
ALPHA = 0.05


METER_KEYS = ("control.hold_capacity", "control.hold_cell_m", "control.hold_lookahead_s",
              "control.hold_max_s", "control.hold_risk")


def load(paths: list[Path]) -> tuple[list[dict], list[str]]:
    """The ok rows of every folder's results.csv, and the settings that tell cases apart. A
    rule is labelled by ``control.hold`` and, for ``metered``, its parameters when they differ
    between the rows."""
    rows, settings = [], []
    for path in paths:
        with (path / "results.csv").open(newline="", encoding="utf-8") as f:
            table = [r for r in csv.DictReader(f) if r["status"] == "ok"]
        # results.csv: run_id .. dirty, then the run's settings, then seed, then the metrics
        header = list(table[0])
        settings += [k for k in header[header.index("dirty") + 1:header.index("seed")]
                     if k not in settings]
        rows += table
    for r in rows:
        total = float(r["air.passengers_total"] or "nan")
        r["delivered_share"] = str(float(r["air.passengers_delivered"]) / total)
    for r in rows:  # a sweep that did not pin a key ran the default of its commit's code
        for key, then in BEFORE_THE_KEY.items():
            if not r.get(key):
                r[key] = default_when_made(key, r.get("commit", ""), str(then))
    varying = [k for k in METER_KEYS if len({r.get(k, "") for r in rows
                                               if r["control.hold"] == "metered"}) > 1]
    for r in rows:
        r["rule"] = r["control.hold"]
        if r["rule"] == "metered" and varying:
            r["rule"] += " (" + ", ".join(f"{k.removeprefix('control.hold_')} "
                                          f"{_label(r.get(k))}" for k in varying) + ")"
    swept = [k for k in settings if not k.startswith("control.hold")
             and len({r.get(k, "") for r in rows}) > 1]
    return rows, swept


#: the commit that gave a key its present default; a run of an older commit ran BEFORE_THE_KEY's
INTRODUCED = {"control.hold_risk": ("e838584094fa2059052cacaabf7240f82d58c240", "4.0")}


@functools.cache  # one git call per commit, not per row
def default_when_made(key: str, commit: str, before: str) -> str:
    """The value a run made by ``commit`` that did not set ``key`` ran with: ``before`` if the
    commit is older than the key's present default, that default if not, "?" where git cannot
    tell (an unknown commit, no repository)."""
    if key not in INTRODUCED:
        return before
    introduced, now = INTRODUCED[key]
    if not commit:
        return "?"
    try:
        done = subprocess.run(["git", "merge-base", "--is-ancestor", introduced, commit],
                              cwd=Path(__file__).resolve().parent, capture_output=True,
                              timeout=30)
    except (OSError, subprocess.SubprocessError):
        return "?"
    return {0: now, 1: before}.get(done.returncode, "?")


def _label(value) -> str:
    try:
        return f"{float(value):g}"
    except (TypeError, ValueError):
        return str(value or "?")


def values(rows, metric) -> dict[str, float]:
    return {r["seed"]: float(r[metric]) if r.get(metric) not in ("", None) else math.nan
            for r in rows}


def pvalues(a: dict, b: dict) -> tuple[float, float, float]:
    """(paired mean difference b - a, paired p, Welch p) over the seeds both have."""
    seeds = sorted(set(a) & set(b))
    x = np.array([a[s] for s in seeds])
    y = np.array([b[s] for s in seeds])
    keep = np.isfinite(x) & np.isfinite(y)
    x, y = x[keep], y[keep]
    if x.size < 2:
        return math.nan, math.nan, math.nan
    diff = y - x
    # no spread: a difference the same in every seed is certain, none at all is no difference
    exact = 0.0 if diff.mean() != 0 else 1.0
    paired = ttest_rel(y, x).pvalue if diff.std() > 0 else exact
    welch = (ttest_ind(y, x, equal_var=False).pvalue if x.std() + y.std() > 0
             else 0.0 if x.mean() != y.mean() else 1.0)
    return float(diff.mean()), float(paired), float(welch)


def table(rows: list[dict], swept: list[str]) -> str:
    groups = defaultdict(lambda: defaultdict(list))
    rules = []
    for r in rows:
        groups[tuple(r[k] for k in swept)][r["rule"]].append(r)
        if r["rule"] not in rules:
            rules.append(r["rule"])
    reference = rules[0]
    out = []
    verdicts = []
    for key, by_rule in groups.items():
        out.append(f"### {', '.join(f'{k} = {v}' for k, v in zip(swept, key, strict=True))}\n")
        header = "| metric | " + " | ".join(f"{rule} (mean ± sd, n)" for rule in rules)
        others = [rule for rule in rules if rule != reference]
        header += "".join(f" | {rule} - {reference} (paired) | paired p | Welch p" for rule in
                          others)
        out += [header + " |", "|" + " --- |" * (1 + len(rules) + 3 * len(others))]
        for metric in (*WAITS, *SAFETY, *OTHERS):
            cells = []
            for rule in rules:
                v = np.array(list(values(by_rule.get(rule, []), metric).values()))
                v = v[np.isfinite(v)]
                cells.append(f"{v.mean():.4g} ± {v.std(ddof=1) if v.size > 1 else 0:.2g}, "
                             f"{v.size}" if v.size else "—")
            for rule in others:
                d, paired, welch = pvalues(values(by_rule.get(reference, []), metric),
                                           values(by_rule.get(rule, []), metric))
                cells += [f"{d:+.4g}", f"{paired:.2f}", f"{welch:.2f}"]
            out.append(f"| {metric.removeprefix('air.')} | " + " | ".join(cells) + " |")
        for rule in others:
            if len(paired_seeds(by_rule, reference, rule)) < 2:
                continue  # nothing to judge: no two seeds ran both rules in this group
            ok_wait = all(_no_worse(by_rule, reference, rule, m) for m in WAITS)
            ok_safe = all(_no_worse(by_rule, reference, rule, m) for m in SAFETY)
            verdicts.append((key, rule, ok_wait, ok_safe))
        out.append("")
    out.append("### Verdict\n")
    out.append(f"| case | rule | no worse in waits than {reference} | LOS / NMAC within noise |")
    out.append("| --- | --- | --- | --- |")
    for key, rule, ok_wait, ok_safe in verdicts:
        out.append(f"| {', '.join(key)} | {rule} | {'yes' if ok_wait else 'NO'} | "
                   f"{'yes' if ok_safe else 'NO'} |")
    every = {rule: all(v[2] and v[3] for v in verdicts if v[1] == rule) for rule in rules[1:]
             if any(v[1] == rule for v in verdicts)}
    out.append("")
    if not verdicts:
        out.append("No case has both rules on two common seeds or more: nothing to judge.")
    for rule, ok in every.items():
        out.append(f"**{rule}** {'passes' if ok else 'fails'} the test for the default in every "
                   "case." if ok else f"**{rule}** fails the test for the default in at least "
                   "one case.")
    return "\n".join(out) + "\n"


def paired_seeds(by_rule, reference, rule) -> list[str]:
    """The seeds on which both rules ran in this group (a paired test needs two)."""
    return sorted({r["seed"] for r in by_rule.get(reference, [])}
                  & {r["seed"] for r in by_rule.get(rule, [])})


def _no_worse(by_rule, reference, rule, metric) -> bool:
    d, paired, _ = pvalues(values(by_rule.get(reference, []), metric),
                           values(by_rule.get(rule, []), metric))
    return bool(d <= 0 or not paired < ALPHA)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", type=Path, nargs="+",
                        help="sweep folders (their results.csv), the reference rule's first")
    parser.add_argument("--output", type=Path, help="write the markdown here too")
    args = parser.parse_args(argv)
    rows, swept = load(args.results)
    text = table(rows, swept)
    print(text, end="")
    if args.output:
        atomic_write_text(args.output, text)


if __name__ == "__main__":
    main()
