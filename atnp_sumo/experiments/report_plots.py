"""The report's plots: one PNG per tabulated metric, one line per series with ± std error bars,
the paper's values beside ours, axes logarithmic where the values span decades.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from atnp_sumo.experiments import paper
from atnp_sumo.experiments.report_markdown import format_value, key_label, metric_title
from atnp_sumo.experiments.report_results import ReportSettings
from atnp_sumo.experiments.report_stats import Group, Stats, _ordered_values
from atnp_sumo.output.plots import _pyplot, _save_atomic

# A y axis goes logarithmic when its positive values span more than this ratio (two decades).
LOG_SPAN = 100.0


def plot_file_name(metric: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", metric) + ".png"


@dataclass(frozen=True)
class Line:
    """One plotted line: x values, our stats and the paper's, in x order."""

    label: str
    x: list[object]
    ours: list[Stats]
    published: list[paper.Stat | None]


def plot_lines(groups: Sequence[Group], settings: ReportSettings, metric: str,
               panel_value: object, paper_table: str | None) -> list[Line]:
    """The lines of one panel: one per ``plot_series`` value, split further by any other swept
    key that varies at a fixed x (keys such as vertiports that follow the x value do not). The
    paper's values come from ``paper_table`` (None: none)."""
    x_key, series_key, panel_key = settings.plot_x, settings.plot_series, settings.plot_panels
    members = [g for g in groups if panel_key is None or g.settings[panel_key] == panel_value]
    if not members:
        return []
    series_keys = [] if series_key is None else [series_key]
    splitting = []
    for key in members[0].settings:
        if key in (x_key, series_key, panel_key):
            continue
        seen: dict[tuple, set] = {}
        for g in members:
            at = tuple(g.settings[k] for k in (*series_keys, x_key))
            seen.setdefault(at, set()).add(g.settings[key])
        if any(len(values) > 1 for values in seen.values()):
            splitting.append(key)
    line_keys = [*series_keys, *splitting]
    rank = {key: {v: i for i, v in enumerate(_ordered_values(members, key))}
            for key in (*line_keys, x_key)}
    by_line: dict[tuple, list[Group]] = {}
    for g in sorted(members, key=lambda g: [rank[k][g.settings[k]] for k in line_keys]):
        if g.stats.get(metric) is not None:
            by_line.setdefault(tuple(g.settings[k] for k in line_keys), []).append(g)
    lines = []
    for ident, line_groups in by_line.items():
        line_groups.sort(key=lambda g: rank[x_key][g.settings[x_key]])
        words = [format_value(v) if k == series_key else f"{key_label(k).lower()} "
                 f"{format_value(v)}" for k, v in zip(line_keys, ident, strict=True)]
        published = [None if paper_table is None
                     else paper.paper_value(paper_table, metric, g.settings)
                     for g in line_groups]
        lines.append(Line(", ".join(words) or "ours", [g.settings[x_key] for g in line_groups],
                          [g.stats[metric] for g in line_groups], published))
    return lines


def _error_bars(stats: Sequence[tuple[float, float]]) -> np.ndarray:
    """Asymmetric error bars of ± std, the lower one stopping at zero for a non-negative mean
    (a rate or a time below zero means nothing)."""
    means = np.array([m for m, _ in stats], float)
    stds = np.array([s for _, s in stats], float)
    lower = np.where(means >= 0, np.minimum(stds, means), stds)
    return np.vstack([lower, stds])


def _y_bottom(lines: Sequence[Line], scale: str) -> float | None:
    """Zero for a symmetric-log axis; on a log axis half the smallest positive value drawn, so
    that bars reaching zero end at the bottom edge instead of stretching the axis."""
    if scale == "symlog":
        return 0.0
    if scale != "log":
        return None
    pairs = [(s.mean, s.std) for line in lines for s in line.ours]
    pairs += [p for line in lines for p in line.published if p is not None]
    drawn = [v for m, s in pairs for v in (m, m - s) if v > 0]
    return 0.5 * min(drawn) if drawn else None


def _y_scale(lines: Sequence[Line]) -> tuple[str, dict]:
    """Linear, or logarithmic when the values span more than two decades (symmetric-log when
    some are zero, so zero rates stay on the chart)."""
    values = [s.mean for line in lines for s in line.ours]
    values += [p[0] for line in lines for p in line.published if p is not None]
    positive = [v for v in values if v > 0]
    if not positive or max(positive) / min(positive) <= LOG_SPAN:
        return "linear", {}
    if any(v <= 0 for v in values):
        return "symlog", {"linthresh": 10.0 ** math.floor(math.log10(min(positive)))}
    return "log", {}


def _x_positions(groups: Sequence[Group], x_key: str) -> tuple[list, bool, bool, dict]:
    """``(x values, numeric, log axis, value -> position on the axis)``."""
    x_values = _ordered_values(groups, x_key)
    numeric_x = all(isinstance(v, int | float) and not isinstance(v, bool) for v in x_values)
    # Fleet sizes from 10 to 300 crowd a linear axis: a log axis once x spans a decade.
    log_x = numeric_x and min(x_values) > 0 and max(x_values) / min(x_values) >= 10
    if log_x:
        position = {v: math.log10(v) for v in x_values}
    elif numeric_x:
        position = {v: float(v) for v in x_values}
    else:
        position = {v: float(i) for i, v in enumerate(x_values)}
    return x_values, numeric_x, log_x, position


def _draw_series(ax, lines: Sequence[Line], position: dict, spread: float,
                 series_colour: dict[str, str], colours: Sequence[str]) -> bool:
    """Our lines with error bars, and the paper's as hollow squares on dashed lines, each in a
    slot a little apart (error bars at one x do not cover each other); whether the paper had
    any point."""
    slots = 2 * len(lines)
    any_published = False
    for k, line in enumerate(lines):
        colour = series_colour.setdefault(line.label,
                                          colours[len(series_colour) % len(colours)])
        xs = np.array([position[x] for x in line.x])
        ours_nudge, paper_nudge = (0.015 * spread * (slot - (slots - 1) / 2)
                                   for slot in (2 * k, 2 * k + 1))
        ax.errorbar(xs + ours_nudge, [s.mean for s in line.ours],
                    yerr=_error_bars([(s.mean, s.std) for s in line.ours]), color=colour,
                    marker="o", markersize=5, capsize=3, linewidth=1.6, label=line.label)
        paper_points = [(x, p) for x, p in zip(xs, line.published, strict=True)
                        if p is not None]
        if paper_points:
            any_published = True
            ax.errorbar([x + paper_nudge for x, _ in paper_points],
                        [p[0] for _, p in paper_points],
                        yerr=_error_bars([p for _, p in paper_points]), color=colour,
                        marker="s", markersize=6, markerfacecolor="white", capsize=3,
                        linewidth=1.0, linestyle="--", alpha=0.8, label="_nolegend_")
    return any_published


def _legend(ax, settings: ReportSettings, any_published: bool) -> None:
    handles, labels = ax.get_legend_handles_labels()
    if any_published:
        from matplotlib.lines import Line2D

        handles.append(Line2D([], [], color="0.4", marker="s", markerfacecolor="white",
                              linestyle="--", linewidth=1.0))
        labels.append("paper (same colour)")
    ax.legend(handles, labels, fontsize=8, title_fontsize=8, framealpha=0.9,
              title=None if settings.plot_series is None
              else key_label(settings.plot_series))


def draw_metric_plot(path: Path, groups: Sequence[Group], settings: ReportSettings,
                     metric: str, paper_table: str | None) -> None:
    """One PNG: ``metric`` against ``plot_x``, a line with std error bars per series, one panel
    per ``plot_panels`` value; the values of ``paper_table`` (None: none) as hollow markers on
    dashed lines."""
    plt = _pyplot()
    panels = [None] if settings.plot_panels is None else _ordered_values(
        groups, settings.plot_panels)
    x_values, numeric_x, log_x, position = _x_positions(groups, settings.plot_x)
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels) + 0.8, 4.4), dpi=120,
                             squeeze=False)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    series_colour: dict[str, str] = {}
    for ax, panel in zip(axes[0], panels, strict=True):
        lines = plot_lines(groups, settings, metric, panel, paper_table)
        xs_here = sorted({position[x] for line in lines for x in line.x})
        # A lone x value gets a unit-wide axis (a decade's third on a log axis).
        spread = xs_here[-1] - xs_here[0] if len(xs_here) > 1 else (0.6 if log_x else 1.0)
        if xs_here:
            middle = (xs_here[0] + xs_here[-1]) / 2
            ax.set_xlim(middle - 0.58 * spread, middle + 0.58 * spread)
        any_published = _draw_series(ax, lines, position, spread, series_colour, colours)
        scale, options = _y_scale(lines)
        ax.set_yscale(scale, **options)
        bottom = _y_bottom(lines, scale)
        if bottom is not None:
            ax.set_ylim(bottom=bottom)
        if not numeric_x:
            ax.set_xticks(list(position.values()), [format_value(v) for v in x_values])
        elif xs_here:
            ax.set_xticks(xs_here, [format_value(v) for v in x_values if position[v] in xs_here])
        ax.set_xlabel(key_label(settings.plot_x) + (" (log scale)" if log_x else ""))
        ax.set_ylabel(metric_title(metric) + ("" if scale == "linear" else f" ({scale} scale)"))
        if panel is not None:
            ax.set_title(f"{key_label(settings.plot_panels)}: {format_value(panel)}")
        ax.grid(True, which="major", alpha=0.35)
        if scale != "linear":
            ax.grid(True, which="minor", alpha=0.12)
        if lines:
            _legend(ax, settings, any_published)
        else:
            ax.text(0.5, 0.5, "no data", transform=ax.transAxes, ha="center", va="center")
    fig.suptitle(f"{settings.title}: {metric_title(metric)} (mean ± std over seeds)")
    fig.tight_layout()
    _save_atomic(fig, path, format="png")


