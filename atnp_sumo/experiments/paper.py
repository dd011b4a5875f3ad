"""The paper's published results, as data, keyed by our scenario keys.

Source: /work/shared/reference/air-taxi-networks-paper.tex, three tables:

- ``bayarea``: "Simulation results for the Bay Area map" (label ``fig:results_sf``);
- ``nyc``: "Simulation results for the New York City map" (label ``fig:results_nyc``);
- ``flight-levels``: "NMAC and LOS rates for various numbers of flight levels in a map of 100
  agents and 16 vertiports across NYC" (label ``fig:flight_levels``).

Every value is a ``(mean, std)`` pair over the paper's seeds, transcribed digit for digit (the
paper prints some with fewer decimals, e.g. ``1.628 ± 0.28``; the pair holds what it prints).
tests/test_report.py parses the .tex tables and compares every pair with them.

The paper's names become ours: assignments Greedy / First-dispatch / Proposed are ``greedy`` /
``first-dispatch`` / ``proposed`` (``control.assignment``), trajectory types MCTS / Greedy are
``mcts`` / ``greedy`` (``control.trajectory``), flight-level selection Random / Proposed is
``random`` / ``density`` (``control.flight_level``), and the fleet columns are ``air.agents`` and
``map.vertiports``. Metrics are named as the sweep's results.csv names them (``air.<name>`` of
a run's summary.json).

A cell is found with :func:`paper_value` from the settings of one group of runs::

    paper_value("nyc", "air.los_per_agent_hour", {"control.assignment": "proposed",
                "control.trajectory": "mcts", "air.agents": 40, "map.vertiports": 12})
    # -> (0.182, 0.053)

The paper's rows count by the authors' rules, not by ours: :data:`PAPER_RULE_METRICS` names
the results.csv columns counted the same way and the row of the paper each one reproduces
(``air.los_per_agent_paper`` -> ``air.los_per_agent_hour``'s row); :func:`paper_value` accepts
either name.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

Stat = tuple[float, float]  # (mean, std)

#: The paper's six metrics in the order of its table rows, with its row labels.
PAPER_METRICS: dict[str, str] = {
    "air.nmac_per_agent_hour": "NMACs / (hr agent)",
    "air.los_per_agent_hour": "LOSs / (hr agent)",
    "air.passengers_per_agent_hour": "Passengers / (hr agent)",
    "air.wait_mean_s": "Avg wait time (s)",
    "air.wait_max_s": "Max wait time (s)",
    "air.trip_ratio_mean": "Trip ratio",
}

NMAC, LOS, PASSENGERS, WAIT_MEAN, WAIT_MAX, TRIP_RATIO = PAPER_METRICS


@dataclass(frozen=True)
class PaperRuleMetric:
    """A metric counted by the paper's own rules: its row label and the key of
    :data:`PAPER_METRICS` whose published values it reproduces."""

    label: str
    published: str


NMAC_PAPER, LOS_PAPER = "air.nmac_per_agent_paper", "air.los_per_agent_paper"
TRIP_RATIO_PAPER = "air.trip_ratio_paper"

#: The metrics that follow the paper's counting rules (facts of the authors' public code, see
#: atnp_sumo.air.metrics), in the order of its table rows. The paper's "NMACs / (hr agent)" row
#: holds cooldown-counted events per agent per run (not per hour), its "Trip ratio" a distance
#: ratio; passengers and waits are counted the same way under both rules, so they map to themselves.
PAPER_RULE_METRICS: dict[str, PaperRuleMetric] = {
    NMAC_PAPER: PaperRuleMetric(PAPER_METRICS[NMAC], NMAC),
    LOS_PAPER: PaperRuleMetric(PAPER_METRICS[LOS], LOS),
    PASSENGERS: PaperRuleMetric(PAPER_METRICS[PASSENGERS], PASSENGERS),
    WAIT_MEAN: PaperRuleMetric(PAPER_METRICS[WAIT_MEAN], WAIT_MEAN),
    WAIT_MAX: PaperRuleMetric(PAPER_METRICS[WAIT_MAX], WAIT_MAX),
    TRIP_RATIO_PAPER: PaperRuleMetric(PAPER_METRICS[TRIP_RATIO], TRIP_RATIO),
}


def published_metric(metric: str) -> str:
    """The key the paper's cells are stored under for ``metric``: a paper-rule metric's
    :attr:`PaperRuleMetric.published`, any other metric itself."""
    rule = PAPER_RULE_METRICS.get(metric)
    return metric if rule is None else rule.published


@dataclass(frozen=True)
class PaperTable:
    """One table of the paper.

    ``keys`` are the scenario keys whose values pick a cell (the table's row and column
    headings); ``context`` holds what every cell of the table shares according to the paper
    (region, fleet size, ...), checked only against settings that name those keys, since a sweep
    that does not vary a key does not list it. ``cells`` maps ``(metric, values of keys)`` to the
    published ``(mean, std)``.
    """

    name: str
    label: str
    caption: str
    keys: tuple[str, ...]
    context: Mapping[str, object]
    cells: Mapping[tuple[str, tuple], Stat]

    def value(self, metric: str, settings: Mapping[str, object]) -> Stat | None:
        """The published ``(mean, std)`` for ``metric`` in the setting ``settings`` (scenario key
        -> value), or None when the paper has no such cell or ``settings`` lacks one of the
        table's keys."""
        if any(key not in settings for key in self.keys):
            return None
        if any(key in settings and settings[key] != value for key, value in self.context.items()):
            return None
        return self.cells.get((metric, tuple(settings[key] for key in self.keys)))


# ---------------------------------------------------------------------------------------------
# The two results tables: per metric, per assignment, one (mean, std) per fleet column.

RESULTS_KEYS = ("control.assignment", "control.trajectory", "air.agents", "map.vertiports")

# Columns: (trajectory, agents, vertiports).
BAYAREA_COLUMNS = (("mcts", 10, 5), ("mcts", 40, 12), ("mcts", 80, 16),
                   ("greedy", 100, 20), ("greedy", 200, 20), ("greedy", 300, 20))

BAYAREA_VALUES: dict[str, dict[str, tuple[Stat, ...]]] = {
    NMAC: {
        "greedy": ((0.000, 0.000), (0.008, 0.011), (0.025, 0.014),
                   (214.0, 185.7), (232.3, 164.2), (213.0, 41.5)),
        "first-dispatch": ((0.020, 0.040), (0.008, 0.016), (0.004, 0.009),
                           (1.858, 1.199), (3.410, 0.608), (3.479, 0.870)),
        "proposed": ((0.040, 0.066), (0.008, 0.011), (0.003, 0.007),
                     (0.446, 0.079), (0.989, 0.123), (1.628, 0.28)),
    },
    LOS: {
        "greedy": ((0.160, 0.102), (0.538, 0.223), (1.425, 0.275),
                   (340.8, 239.7), (404.0, 220.5), (425.9, 47.9)),
        "first-dispatch": ((0.220, 0.108), (0.170, 0.071), (0.152, 0.040),
                           (19.086, 1.927), (35.649, 3.754), (36.949, 10.309)),
        "proposed": ((0.180, 0.160), (0.092, 0.030), (0.134, 0.032),
                     (13.492, 0.941), (28.943, 1.840), (30.423, 8.423)),
    },
    PASSENGERS: {
        "greedy": ((3.1, 0.5), (3.1, 0.1), (3.0, 0.4), (3.0, 0.1), (3.0, 0.1), (2.9, 0.1)),
        "first-dispatch": ((3.2, 0.4), (3.2, 0.2), (3.0, 0.7),
                           (3.4, 0.1), (3.1, 0.7), (2.2, 1.0)),
        "proposed": ((3.2, 0.3), (2.7, 0.5), (2.7, 0.5), (2.8, 0.3), (2.0, 0.2), (1.8, 0.1)),
    },
    WAIT_MEAN: {
        "greedy": ((626, 344), (479, 266), (667, 41), (865, 182), (971, 290), (921, 218)),
        "first-dispatch": ((708, 300), (505, 468), (804, 1174),
                           (279, 78), (489, 541), (1778, 1478)),
        # 4848 is as printed (likely a typo in the paper for 484.8; its std is 292).
        "proposed": ((4848, 292), (203, 78), (379, 306), (245, 33), (424, 195), (511, 214)),
    },
    WAIT_MAX: {
        "greedy": ((2283, 990), (2469, 1022), (4400, 6234),
                   (5218, 838), (4850, 843), (5714, 679)),
        "first-dispatch": ((2355, 1029), (2389, 1303), (3962, 5525),
                           (1590, 433), (3678, 4992), (9276, 6775)),
        "proposed": ((1625, 846), (912, 298), (2188, 1924),
                     (1258, 368), (2710, 1523), (3433, 1410)),
    },
    TRIP_RATIO: {
        "greedy": ((1.054, 0.062), (1.089, 0.130), (1.122, 0.208),
                   (1.064, 0.104), (1.069, 0.122), (1.068, 0.119)),
        "first-dispatch": ((1.052, 0.062), (1.071, 0.100), (1.087, 0.126),
                           (1.066, 0.108), (1.069, 0.122), (1.064, 0.102)),
        "proposed": ((1.074, 0.204), (1.139, 0.301), (1.182, 0.373),
                     (1.183, 0.449), (1.276, 1.018), (1.367, 1.596)),
    },
}

NYC_COLUMNS = (("mcts", 10, 5), ("mcts", 20, 8), ("mcts", 40, 12),
               ("greedy", 100, 16), ("greedy", 200, 16))

NYC_VALUES: dict[str, dict[str, tuple[Stat, ...]]] = {
    NMAC: {
        "greedy": ((0.000, 0.000), (0.005, 0.015), (0.005, 0.010), (12.73, 1.971),
                   (24.16, 3.910)),
        "first-dispatch": ((0.000, 0.000), (0.005, 0.015), (0.012, 0.017), (1.055, 0.354),
                           (1.906, 0.190)),
        "proposed": ((0.000, 0.000), (0.005, 0.015), (0.012, 0.023), (0.506, 0.089),
                     (1.096, 0.091)),
    },
    LOS: {
        "greedy": ((0.110, 0.070), (0.120, 0.117), (0.370, 0.175), (49.57, 5.927),
                   (90.71, 6.944)),
        "first-dispatch": ((0.090, 0.070), (0.090, 0.089), (0.220, 0.094), (23.59, 1.03),
                           (42.07, 1.90)),
        "proposed": ((0.040, 0.049), (0.065, 0.032), (0.182, 0.053), (20.00, 0.908),
                     (37.97, 1.041)),
    },
    PASSENGERS: {
        "greedy": ((9.6, 1.1), (9.6, 0.8), (9.6, 0.4), (10.3, 0.5), (10.1, 0.3)),
        "first-dispatch": ((9.8, 0.8), (9.2, 0.5), (9.5, 0.4), (10.5, 0.4), (10.1, 0.3)),
        "proposed": ((9.2, 2.6), (9.9, 0.7), (8.7, 2.3), (7.9, 2.2), (7.8, 0.3)),
    },
    WAIT_MEAN: {
        "greedy": ((302, 120), (259, 97), (188, 43), (106, 22), (77, 36)),
        "first-dispatch": ((340, 106), (352, 122), (285, 70), (111, 33), (66, 9)),
        "proposed": ((251, 88), (195, 91), (165, 51), (107, 15), (242, 18)),
    },
    WAIT_MAX: {
        "greedy": ((1004, 302), (1025, 430), (875, 251), (616, 139), (474, 181)),
        "first-dispatch": ((955, 251), (1274, 404), (1167, 248), (561, 184), (308, 68)),
        "proposed": ((781, 173), (638, 332), (643, 300), (404, 74), (936, 84)),
    },
    TRIP_RATIO: {
        "greedy": ((1.170, 0.160), (1.259, 0.450), (1.369, 0.543), (1.205, 0.271),
                   (1.204, 0.273)),
        "first-dispatch": ((1.164, 0.184), (1.226, 0.314), (1.355, 0.637), (1.204, 0.251),
                           (1.203, 0.269)),
        "proposed": ((1.156, 0.161), (1.226, 0.265), (1.391, 0.542), (1.495, 1.273),
                     (1.898, 2.422)),
    },
}


def _results_cells(columns, values) -> dict[tuple[str, tuple], Stat]:
    cells = {}
    for metric, by_assignment in values.items():
        for assignment, stats in by_assignment.items():
            if len(stats) != len(columns):
                raise ValueError(f"{metric} {assignment}: {len(stats)} values for "
                                 f"{len(columns)} columns")
            for column, stat in zip(columns, stats, strict=True):
                cells[(metric, (assignment, *column))] = (float(stat[0]), float(stat[1]))
    return cells


# ---------------------------------------------------------------------------------------------
# The flight-level table: NMAC and LOS rates per number of levels and selection method.

FLIGHT_LEVEL_KEYS = ("control.flight_level", "air.flight_levels")

FLIGHT_LEVEL_VALUES: dict[str, dict[tuple[str, int], Stat]] = {
    NMAC: {
        ("random", 2): (0.391, 0.076), ("density", 2): (0.209, 0.040),
        ("random", 3): (0.259, 0.070), ("density", 3): (0.132, 0.024),
        ("random", 4): (0.190, 0.058), ("density", 4): (0.095, 0.045),
    },
    LOS: {
        ("random", 2): (9.609, 0.600), ("density", 2): (8.362, 0.454),
        ("random", 3): (6.417, 0.555), ("density", 3): (5.053, 0.255),
        ("random", 4): (4.824, 0.357), ("density", 4): (3.467, 0.206),
    },
}


TABLES: dict[str, PaperTable] = {
    "bayarea": PaperTable(
        name="bayarea", label="fig:results_sf",
        caption="Simulation results for the Bay Area map",
        keys=RESULTS_KEYS,
        # "Each of these sets of experiments only allowed for a single flight level."
        context={"region": "bayarea", "air.flight_levels": 1},
        cells=_results_cells(BAYAREA_COLUMNS, BAYAREA_VALUES)),
    "nyc": PaperTable(
        name="nyc", label="fig:results_nyc",
        caption="Simulation results for the New York City map",
        keys=RESULTS_KEYS,
        context={"region": "nyc", "air.flight_levels": 1},
        cells=_results_cells(NYC_COLUMNS, NYC_VALUES)),
    "flight-levels": PaperTable(
        name="flight-levels", label="fig:flight_levels",
        caption="NMAC and LOS rates for various numbers of flight levels "
                "(NYC, 100 agents, 16 vertiports)",
        keys=FLIGHT_LEVEL_KEYS,
        context={"region": "nyc", "air.agents": 100, "map.vertiports": 16},
        cells={(metric, key): (float(stat[0]), float(stat[1]))
               for metric, by_key in FLIGHT_LEVEL_VALUES.items()
               for key, stat in by_key.items()}),
}


def paper_value(table: str, metric: str, settings: Mapping[str, object]) -> Stat | None:
    """The paper's ``(mean, std)`` for ``metric`` (a results.csv column such as
    ``air.los_per_agent_hour``, or a paper-rule metric such as ``air.los_per_agent_paper``,
    which looks up the same row) in table ``table`` (a key of :data:`TABLES`) for the runs with
    ``settings`` (scenario key -> value, e.g. the row and column values of a report cell), or
    None when the paper has no such cell.

    Raises KeyError for an unknown table.
    """
    return TABLES[table].value(published_metric(metric), settings)
