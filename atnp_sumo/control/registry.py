"""Controller names (as in ``scenario.toml`` and on the command line) -> implementations."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from atnp_sumo.air.policy import AssignmentPolicy, FlightLevelPolicy, TrajectoryPolicy

# Each factory takes (settings: dict of the scenario's [control] values, rng). A controller's
# module is imported when a run builds it: a run is a process of its own (a sweep starts one
# per run), and the baselines' runs need neither the proposed method's scipy.optimize nor the
# tree search's modules.
Factory = Callable[[dict, np.random.Generator], object]


def _greedy_assignment(settings: dict, rng: np.random.Generator):
    from atnp_sumo.control.assignment import GreedyAssignment

    return GreedyAssignment()


def _first_dispatch(settings: dict, rng: np.random.Generator):
    from atnp_sumo.control.assignment import FirstDispatch

    return FirstDispatch()


def _proposed_assignment(settings: dict, rng: np.random.Generator):
    from atnp_sumo.control.proposed import ProposedAssignment

    return ProposedAssignment(
        k=settings["k_best"], candidates=settings.get("candidates", "grouped"),
        idle=settings.get("idle", "rebalance"),
        cheapest_after_demand=settings.get("cheapest_after_demand", False),
        engine=settings.get("engine", "compiled"))


def _single_level(settings: dict, rng: np.random.Generator):
    from atnp_sumo.control.flightlevels import SingleLevel

    return SingleLevel()


def _random_level(settings: dict, rng: np.random.Generator):
    from atnp_sumo.control.flightlevels import RandomLevel

    return RandomLevel(rng)


def _density_level(settings: dict, rng: np.random.Generator):
    from atnp_sumo.control.density import DensityLevel

    return DensityLevel(
        lookahead_s=settings["level_lookahead_s"], sigma0_m=settings["level_sigma0_m"],
        sigma_growth_m_per_s=settings["level_sigma_growth_m_s"],
        hold_threshold=_density_threshold(settings),
        engine=settings.get("engine", "compiled"))


def _greedy_trajectory(settings: dict, rng: np.random.Generator):
    from atnp_sumo.control.trajectory import GreedyTrajectory

    return GreedyTrajectory()


def _mcts_trajectory(settings: dict, rng: np.random.Generator):
    from atnp_sumo.control.mcts import MctsTrajectory

    return MctsTrajectory.from_settings(settings, rng)


ASSIGNMENT: dict[str, Factory] = {
    "greedy": _greedy_assignment,
    "first-dispatch": _first_dispatch,
    "proposed": _proposed_assignment,
}
FLIGHT_LEVEL: dict[str, Factory] = {
    "single": _single_level,
    "random": _random_level,
    "density": _density_level,
}
TRAJECTORY: dict[str, Factory] = {
    "greedy": _greedy_trajectory,
    "mcts": _mcts_trajectory,
}


def _density_threshold(settings: dict) -> float:
    """The density selection's own hold threshold: ``control.hold_threshold`` under the
    ``threshold`` rule (``level_hold_threshold`` is its older name, resolved to the same value
    by config.py), ``control.hold_risk`` under ``metered`` (which bounds those holds), never
    under another rule (that one holds after the selection)."""
    rule = settings.get("hold", "threshold")
    if rule == "metered":
        from atnp_sumo.control.holding import METER_RISK

        return settings.get("hold_risk", METER_RISK)
    if rule != "threshold":
        return math.inf
    return settings.get("hold_threshold", settings["level_hold_threshold"])


PHASES = {"assignment": ASSIGNMENT, "flight_level": FLIGHT_LEVEL, "trajectory": TRAJECTORY}


def build_controllers(settings: dict, rng: np.random.Generator
                      ) -> tuple[AssignmentPolicy, FlightLevelPolicy, TrajectoryPolicy]:
    """The three phases named in ``settings`` (``assignment``, ``flight_level``, ``trajectory``).

    Raises ``KeyError`` naming the phase for an unknown name; the caller turns it into an
    InputError with the file or flag it came from.
    """
    built = []
    for phase, table in PHASES.items():
        name = settings[phase]
        if name not in table:
            raise KeyError(phase)
        built.append(table[name](settings, rng))
    from atnp_sumo.control.holding import HoldingLevel, build_hold_rule

    rule = build_hold_rule(settings)
    if rule is not None:
        built[1] = HoldingLevel(built[1], rule)
    return tuple(built)
