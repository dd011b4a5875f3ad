"""report.md: labels and decimals, the cells (ours beside the paper's), the tables in the
paper's layout, the lines on how each metric is counted, and the provenance lines (which code
made the runs).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from atnp_sumo.experiments import paper
from atnp_sumo.experiments.report_results import ReportSettings, Results, Run
from atnp_sumo.experiments.report_stats import (
    METRIC_DECIMALS,
    SEED,
    TRIP_SPREAD,
    Group,
    Layout,
    MetricTable,
    table_metrics,
)
from atnp_sumo.experiments.sweep import RESULTS, SWEEP_COPY  # the files the sweep writes

#: How scenario keys are named in table headings and plot labels.
KEY_LABELS = {
    "control.assignment": "Assignment",
    "control.trajectory": "Trajectory",
    "control.flight_level": "Flight-level selection",
    "air.agents": "Agents",
    "air.flight_levels": "Flight levels",
    "map.vertiports": "Vertiports",
    "region": "Region",
    "mode": "Mode",
}

PAPER_RULE, OUR_RULE, BOTH_RULES = "paper's rule", "our rule", "both rules"

#: How each tabulated metric is counted, one line each in the report: (rule, description).
#: The paper-rule counts are facts of the authors' public code (see atnp_sumo.air.metrics).
RULES: dict[str, tuple[str, str]] = {
    paper.NMAC_PAPER: (PAPER_RULE, "NMAC events counted at step ends over ordered pairs with "
                                   "the authors' 60 s pair cooldown, halved, divided by the "
                                   "number of agents (per agent per run, not per hour)"),
    paper.LOS_PAPER: (PAPER_RULE, "LOS events counted the same way: at step ends over ordered "
                                  "pairs with the 60 s pair cooldown, halved, divided by the "
                                  "number of agents (not by hours)"),
    paper.PASSENGERS: (BOTH_RULES, "passengers delivered per agent per simulated hour"),
    paper.WAIT_MEAN: (BOTH_RULES, "mean wait from a passenger's arrival at its vertiport to its "
                                  "pickup (one still waiting at the end counts with its wait "
                                  "so far)"),
    paper.WAIT_MAX: (BOTH_RULES, "the longest of those waits"),
    paper.TRIP_RATIO_PAPER: (PAPER_RULE, "cruise speed × time with the passenger on board "
                                         "(holding included, as the authors count it) over "
                                         "(straight distance between the vertiports − 2 × "
                                         "landing radius)"),
    paper.NMAC: (OUR_RULE, "NMAC encounters in continuous time (closest approach inside each "
                           "step; a pair counts once until it separates again), per agent per "
                           "simulated hour"),
    paper.LOS: (OUR_RULE, "LOS encounters in continuous time, counted the same way, per agent "
                          "per simulated hour"),
    paper.TRIP_RATIO: (OUR_RULE, "time on board over the shortest possible flight time in this "
                                 "model"),
}


def key_label(key: str) -> str:
    return KEY_LABELS.get(key, key)


def metric_label(metric: str) -> str:
    """A metric's row label: the paper's row label for its metrics under either rule."""
    rule = paper.PAPER_RULE_METRICS.get(metric)
    return rule.label if rule is not None else paper.PAPER_METRICS.get(metric, metric)


def metric_title(metric: str) -> str:
    """The row label plus the rule when the two rules count the metric differently, so that
    plots and notes outside a table's heading tell them apart."""
    rule = RULES.get(metric, (BOTH_RULES, ""))[0]
    return metric_label(metric) + ("" if rule == BOTH_RULES else f", {rule}")


def metric_decimals(metric: str) -> int:
    if metric in METRIC_DECIMALS:
        return METRIC_DECIMALS[metric]
    return 0 if metric.endswith("_s") else 3


def format_value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return "" if value is None else str(value)


def format_stat(mean: float, std: float, decimals: int) -> str:
    # + 0.0 turns a rounded -0.0 into 0.0.
    return f"{round(mean, decimals) + 0.0:.{decimals}f} ± {round(std, decimals) + 0.0:.{decimals}f}"


def _escape(text: str) -> str:
    return text.replace("\\", "\\\\").replace("|", "\\|").replace("\n", " ")


def _markdown_row(cells: Sequence[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def _describe(keys: Sequence[str], values: Sequence[object]) -> str:
    return ", ".join(f"{key_label(k).lower()} {format_value(v)}"
                     for k, v in zip(keys, values, strict=True))


def _seed_list(seeds: object) -> str:
    """``1–10`` for a run of consecutive seeds, else the seeds (or the value) as given."""
    if isinstance(seeds, list) and seeds and all(isinstance(s, int) for s in seeds):
        if seeds == list(range(seeds[0], seeds[0] + len(seeds))) and len(seeds) > 2:
            return f"{seeds[0]}–{seeds[-1]}"
        return ", ".join(str(s) for s in seeds)
    return "" if seeds is None else str(seeds)


def cell_text(group: Group | None, metric: str, paper_table: str | None, full_n: int,
              cell_settings: Mapping[str, object]) -> str:
    """``mean ± std`` of our runs (``—`` for none), ``[n=k]`` when fewer than ``full_n`` seeds
    contribute, then ``(paper mean ± std)`` when the paper has the cell. The paper's cell is
    looked up with the group's settings, or ``cell_settings`` (the row and column values) when
    no run of the cell finished."""
    decimals = metric_decimals(metric)
    stats = None if group is None else group.stats.get(metric)
    parts = ["—" if stats is None else format_stat(stats.mean, stats.std, decimals)]
    if stats is not None and stats.n < full_n:
        parts.append(f"[n={stats.n}]")
    if paper_table is not None:
        published = paper.paper_value(paper_table, metric,
                                      cell_settings if group is None else group.settings)
        if published is not None:
            parts.append(f"(paper {format_stat(*published, decimals)})")
    return " ".join(parts)


def _sweep_line(settings: ReportSettings, results: Results, counts: Mapping[str, int]) -> str:
    """The line under the title: the scenario, the seeds run, the runs per status."""
    where = [f"scenario `{settings.scenario}`"] if settings.scenario else []
    # The seeds that were run (``--seeds N`` may have run fewer than the file lists).
    run_seeds = sorted({run.settings[SEED] for run in results.runs
                        if isinstance(run.settings.get(SEED), int)})
    listed = _seed_list(settings.seeds)
    if run_seeds:
        seeds_text = f"seeds {_seed_list(run_seeds)}"
        if listed and run_seeds != settings.seeds:
            seeds_text += f" (the file lists {listed})"
        where.append(seeds_text)
    elif listed:
        where.append(f"seeds {listed}")
    ok_first = sorted(counts.items(), key=lambda item: (item[0] != "ok", item[0]))
    status_text = ", ".join(f"{n} {status}" for status, n in ok_first)
    return (f"Sweep `{SWEEP_COPY}`" + (f": {', '.join(where)}" if where else "")
            + f". {len(results.runs)} runs in `{RESULTS}`: {status_text or 'none'}.")


def _explanation(tables: Sequence[MetricTable], shown_metrics: Sequence[str], results: Results,
                 full_n: int) -> str:
    """What a cell holds: ours over seeds, the paper's beside, the pooled trip ratio."""
    explain = (f"Each cell is our mean ± std over seeds (population standard deviation, "
               f"ddof = 0, as the paper's tables appear to use) of the runs with status ok; "
               f"{full_n} seeds per cell unless marked [n=k].")
    lone_paper = tables[0].paper if len(tables) == 1 else None
    if lone_paper is not None:
        table = paper.TABLES[lone_paper]
        explain += (f" \"(paper m ± s)\" is the published value for the same setting in "
                    f"the paper's table \"{table.caption}\" ({table.label}); cells the "
                    f"paper did not run have none.")
    if paper.TRIP_RATIO_PAPER in shown_metrics and TRIP_SPREAD in results.metric_columns:
        explain += (f" The {metric_label(paper.TRIP_RATIO_PAPER).lower()} under the "
                    f"paper's rule is instead the mean ± std of every trip of every seed "
                    f"pooled, as the authors' np.std(trip_ratios) computes it.")
    explain += (" Decimals as in the paper: 3 for rates and the trip ratio, 1 for "
                "passengers per hour, 0 for seconds.")
    return explain


def _unfinished_lines(results: Results, counts: Mapping[str, int]) -> list[str]:
    """The section on the runs that did not finish; pending runs (a sweep still going, or
    stopped) are only counted: they have no error."""
    unfinished = [run for run in results.runs if run.status not in ("ok", "pending")]
    pending = counts.get("pending", 0)
    lines = ["## Runs that did not finish", ""]
    if pending:
        runs_are = "1 run is" if pending == 1 else f"{pending} runs are"
        lines += [f"{runs_are} pending (not run yet) and left out.", ""]
    if not unfinished and not pending:
        lines += ["None.", ""]
    elif unfinished:
        lines += [_markdown_row(["run_id", "status", "error"]), "|:--|:--|:--|"]
        lines += [_markdown_row([f"`{run.run_id}`", run.status, _escape(run.error) or "—"])
                  for run in unfinished]
        lines.append("")
    return lines


def render_markdown(settings: ReportSettings, results: Results, groups: Sequence[Group],
                    layout: Layout | None, tables: Sequence[MetricTable],
                    plot_links: Mapping[str, str], notes: Sequence[str]) -> str:
    """The whole report.md text."""
    counts: dict[str, int] = {}
    for run in results.runs:
        counts[run.status] = counts.get(run.status, 0) + 1
    shown_metrics = table_metrics(tables)
    full_n = max((len(group.runs) for group in groups), default=0)
    lines = [f"# {settings.title}", "", _sweep_line(settings, results, counts), ""]
    if layout is None:
        lines += ["No run finished with status ok: there is nothing to tabulate.", ""]
    else:
        lines += [_explanation(tables, shown_metrics, results, full_n), ""]
        lines += _rule_lines(tables, shown_metrics)
        for metric_table in tables:
            if metric_table.heading is not None:
                lines += [f"## {metric_table.heading}", ""]
            if metric_table.intro is not None:
                lines += [metric_table.intro, ""]
            lines += _table_lines(layout, metric_table.metrics, metric_table.paper, full_n)
            lines += ["", *code_lines([run for group in groups for run in group.runs]), ""]
    lines += [f"- {note}" for note in notes]
    if notes:
        lines.append("")
    if plot_links:
        lines += ["## Plots", ""]
        for metric, link in plot_links.items():
            lines += [f"![{metric_title(metric)}]({link})", ""]
    if layout is not None:
        lines += ["## Cells with fewer seeds", ""]
        short = _short_cells(layout, shown_metrics, full_n,
                             [run for run in results.runs if run.status != "ok"])
        lines += short or [f"None: every cell has {full_n} seeds for every metric."]
        lines.append("")
    lines += _unfinished_lines(results, counts)
    return "\n".join(lines)


def code_lines(runs: Sequence[Run]) -> list[str]:
    """Which code made ``runs`` (a table's): one commit from a clean tree is named plainly;
    several commits, a dirty tree or runs of unknown code are flagged loudly."""
    commits: dict[str, int] = {}
    for run in runs:
        if run.commit:
            commits[run.commit] = commits.get(run.commit, 0) + 1
    unknown = sum(1 for run in runs if not run.commit)
    dirty = sum(1 for run in runs if run.dirty)
    if not runs:
        return []
    if len(commits) == 1 and not unknown and not dirty:
        return [f"Made by commit `{next(iter(commits))[:12]}` (a clean tree), all "
                f"{len(runs)} runs."]
    lines = []
    if len(commits) > 1:
        named = ", ".join(f"`{commit[:12]}` ({n} runs)" for commit, n in
                          sorted(commits.items(), key=lambda item: -item[1]))
        lines.append(f"**Warning: this table mixes runs made by {len(commits)} commits: "
                     f"{named}. Rerun it from one commit before comparing its cells.**")
    elif commits:
        lines.append(f"Made by commit `{next(iter(commits))[:12]}`.")
    if dirty:
        lines.append(f"**Warning: {dirty} of its {len(runs)} runs were made from a dirty tree "
                     f"(code that differs from its commit): they may not reproduce.**")
    if unknown:
        lines.append(f"**Warning: {unknown} of its {len(runs)} runs name no commit (made "
                     f"outside a git checkout, or before summaries had provenance): the code "
                     f"behind them is unknown.**")
    return lines


def _short_cells(layout: Layout, metrics: Sequence[str], full_n: int,
                 unfinished: Sequence[Run]) -> list[str]:
    """One list item per cell with fewer than ``full_n`` ok seeds, or with seeds that left a
    metric empty, in table order. A cell no run of the sweep belongs to is not listed."""
    items = []
    for row in layout.rows:
        for column in layout.columns:
            group = layout.cells.get((row, column))
            where = (f"{_describe(layout.row_keys, row)}; "
                     f"{_describe(layout.column_keys, column)}")
            if group is None:
                tried = [run for run in unfinished
                         if tuple(run.settings[k] for k in layout.row_keys) == row
                         and tuple(run.settings[k] for k in layout.column_keys) == column]
                if tried:
                    items.append(f"- {where}: 0 of {full_n} seeds ok")
                continue
            if len(group.runs) < full_n:
                seeds = ", ".join(format_value(s) for s in group.seeds)
                items.append(f"- {where}: {len(group.runs)} of {full_n} seeds ok "
                             f"(seeds {seeds})")
            gaps = [f"{metric_title(m)} from {group.count(m)}" for m in metrics
                    if group.count(m) < len(group.runs)]
            if gaps:
                # "; " since a title may hold a comma ("Trip ratio, our rule").
                items.append(f"- {where}: {'; '.join(gaps)} of its {len(group.runs)} seeds "
                             f"(the others left the value empty)")
    return items


def _rule_lines(tables: Sequence[MetricTable], metrics: Sequence[str]) -> list[str]:
    """One line per tabulated metric with a known rule, saying how it is counted; with two
    tables, a sentence first on why there are two."""
    known = [m for m in metrics if m in RULES]
    if not known:
        return []
    if len(tables) > 1:
        intro = ("The paper's rows count by its authors' rules (their public code), which differ "
                 "from ours for the NMAC and LOS rates and the trip ratio, so the runs are "
                 "tabulated twice: under the paper's rules beside its published values, then "
                 "under our rules on their own. How each row counts:")
    else:
        intro = "How each row counts:"
    lines = [intro, ""]
    for metric in known:
        rule, description = RULES[metric]
        lines.append(f"- **{metric_label(metric)}**, {rule}: {description}")
    return [*lines, ""]


def _table_lines(layout: Layout, metrics: Sequence[str], paper_table: str | None,
                 full_n: int) -> list[str]:
    width = len(layout.columns)
    lines = []
    for depth, key in enumerate(layout.column_keys):
        values = [format_value(column[depth]) for column in layout.columns]
        lines.append(_markdown_row([f"**{key_label(key)}**", "", *values]))
        if depth == 0:
            lines.append("|:--|:--|" + "--:|" * width)
    rows_label = " / ".join(key_label(key) for key in layout.row_keys)
    lines.append(_markdown_row(["*Metric*", f"*{rows_label}*", *[""] * width]))
    for metric in metrics:
        for i, row in enumerate(layout.rows):
            cells = [cell_text(layout.cells.get((row, column)), metric, paper_table, full_n,
                               {**dict(zip(layout.row_keys, row, strict=True)),
                                **dict(zip(layout.column_keys, column, strict=True))})
                     for column in layout.columns]
            label = f"**{metric_label(metric)}**" if i == 0 else ""
            lines.append(_markdown_row([label, " / ".join(format_value(v) for v in row),
                                        *cells]))
    return lines


