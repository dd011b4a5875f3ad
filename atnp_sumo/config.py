"""Scenario files: ``scenarios/<name>/scenario.toml``, every key typed, checked and documented.

The schema below is the single source of truth: loading rejects unknown keys, wrong types and
impossible values with an :class:`~atnp_sumo.errors.InputError` naming the file, the key and the
value; ``docs/scenario.md`` documents the same keys (a test keeps the two in step). Defaults are
the paper's Experiment Parameters. Units are SI and spelled in the key names.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from atnp_sumo.errors import CommandLineParser, InputError, read_toml

SCENARIO_FILE = "scenario.toml"


@dataclass(frozen=True)
class Key:
    kind: type
    default: Any
    doc: str
    minimum: float | None = None  # inclusive
    maximum: float | None = None  # inclusive
    above: float | None = None  # exclusive lower bound
    choices: tuple[str, ...] | None = None
    allow_inf: bool = False
    #: a string key's values must match this (names used as file and folder names)
    pattern: str | None = None
    #: words a number key also takes (``ground.taxis = "auto"``)
    words: tuple[str, ...] = ()
    #: what a list key holds: strings, or numbers (each within minimum and maximum)
    item: type = str


#: a single file or folder name: letters, digits, ``. _ + -``, not starting with a dot or a dash
SAFE_NAME = r"[A-Za-z0-9_+][A-Za-z0-9._+-]{0,99}"

# Controller names are checked against the registry when the simulation is built; here a name
# only needs to be a string, so this module stays free of the controllers.
SCHEMA: dict[str, dict[str, Key]] = {
    "": {
        "region": Key(str, None, "region folder under networks/ (nyc, bayarea)",
                      pattern=SAFE_NAME),
        "name": Key(str, None, "scenario name; the .sumocfg is <name>.sumocfg (default: folder)",
                    pattern=SAFE_NAME),
        "seed": Key(int, 1, "seed of the run's one random generator (map, demand, controllers)",
                    minimum=0, maximum=2**31 - 1),
        "networks_dir": Key(str, "../../networks",
                            "folder holding the region folders, relative to the scenario"),
        "mode": Key(str, "both", "air taxis only, SUMO ground taxis only, or both serving the "
                    "same passengers in one run (--mode)", choices=("air", "ground", "both")),
    },
    "map": {
        "vertiports": Key(int, 12, "number of vertiports m (Algorithm GenerateVertiports)",
                          minimum=2, maximum=5000),
        "population": Key(str, "embedded",
                          "'embedded' (GeoNames default) or a GeoTIFF / ESRI ASCII grid "
                          "population-count raster, relative to the scenario"),
        "min_separation_m": Key(float, 1700.0,
                                "no two vertiports closer than this (the landing radius)",
                                minimum=0.0, maximum=1e6),
        "max_radius_m": Key(float, 0.0,
                            "cap on a vertiport's served-circle radius; 0 = a quarter of the side",
                            minimum=0.0, maximum=1e7),
        "rate_smoothing_m": Key(float, 2000.0,
                                "Gaussian sigma of the density that sets arrival rates",
                                above=0.0, maximum=1e6),
    },
    "air": {
        "agents": Key(int, 40, "fleet size n", minimum=1, maximum=1_000_000),
        "flight_levels": Key(int, 1, "number of flight levels F", minimum=1, maximum=100),
        "dt_s": Key(float, 10.0, "decision and kinematics step", minimum=0.01, maximum=600.0),
        "speed_m_s": Key(float, 90.0, "cruise speed v", above=0.0, maximum=1000.0),
        "omega_max_rad_s": Key(float, 0.04, "maximum turn rate", above=0.0, maximum=10.0),
        "landing_radius_m": Key(float, 1700.0, "d_land: landing allowed within this distance",
                                above=0.0, maximum=100_000.0),
        "los_m": Key(float, 926.0, "loss of separation distance (0.5 nmi)", above=0.0,
                     maximum=100_000.0),
        "nmac_m": Key(float, 150.0, "near mid-air collision distance (500 ft)", above=0.0,
                      maximum=100_000.0),
        "lowest_level_m": Key(float, 300.0, "altitude of flight level 0 (FCD z)", minimum=0.0,
                              maximum=20_000.0),
        "level_spacing_m": Key(float, 150.0, "vertical distance between flight levels",
                               above=0.0, maximum=1000.0),
        "battery_kwh": Key(float, 0.0, "usable battery of each aircraft; 0 = no battery model "
                           "(the paper). Published figure: 144 kWh (Leeham News, Fehrm 2022; "
                           "docs/operations.md)", minimum=0.0, maximum=100_000.0),
        "reserve_fraction": Key(float, 0.2, "battery: no trip is given that would leave less "
                                "than this share of the battery", minimum=0.0, maximum=0.99),
        "charge_limit_fraction": Key(float, 0.9, "battery: aircraft start with and charge up "
                                     "to this share (Fehrm 2022: a full charge is 90 %)",
                                     above=0.0, maximum=1.0),
        "takeoff_kwh": Key(float, 10.0, "battery: energy of one takeoff (vertical climb and "
                           "transition, docs/operations.md)", minimum=0.0, maximum=10_000.0),
        "landing_kwh": Key(float, 10.0, "battery: energy of one landing (transition and "
                           "vertical descent)", minimum=0.0, maximum=10_000.0),
        "cruise_kwh_per_km": Key(float, 0.6, "battery: energy per km flown, holding included",
                                 minimum=0.0, maximum=1000.0),
        "energy_margin": Key(float, 1.25, "battery: factor on the cruise energy of straight "
                             "lines when a trip is checked against the reserve", minimum=1.0,
                             maximum=10.0),
        "holding_allowance_s": Key(float, 300.0, "battery: cruise time per landing added to a "
                                   "trip's planned energy, for holding", minimum=0.0,
                                   maximum=36_000.0),
    },
    "vertiports": {
        "pads": Key(int, 0, "take-off/landing pads per vertiport; 0 = unlimited (the paper). "
                    "An aircraft finding none free holds, first come first served",
                    minimum=0, maximum=10_000),
        "stands": Key(int, 0, "parking stands per vertiport; 0 = unlimited. With none free an "
                      "aircraft stays on its pad", minimum=0, maximum=100_000),
        "chargers": Key(int, 0, "battery: chargers per vertiport; 0 = every parked aircraft "
                        "can charge", minimum=0, maximum=100_000),
        "charger_kw": Key(float, 300.0, "battery: power of one charger (DC fast charging, "
                          "docs/operations.md)", above=0.0, maximum=100_000.0),
        "landing_s": Key(float, 0.0, "a landing holds its pad this long (approach, touchdown, "
                         "taxi off); 0 = the paper's instant landing", minimum=0.0,
                         maximum=3600.0),
        "takeoff_s": Key(float, 0.0, "a takeoff holds its pad this long", minimum=0.0,
                         maximum=3600.0),
        "board_s": Key(float, 0.0, "boarding time; 0 = the paper's instant boarding",
                       minimum=0.0, maximum=3600.0),
        "alight_s": Key(float, 0.0, "alighting time; the passenger is delivered when it ends",
                        minimum=0.0, maximum=3600.0),
    },
    "demand": {
        "passengers_per_agent": Key(int, 10, "passengers per run = this x agents (paper: 10n)",
                                    minimum=1, maximum=10_000),
        "passengers": Key(int, 0, "passengers per run; 0 = passengers_per_agent x agents",
                          minimum=0, maximum=10_000_000),
        "arrival_rate_scale": Key(float, 1.0, "factor on the paper's nominal network rate",
                                  minimum=1e-3, maximum=1e6),
        "time_cap_s": Key(float, 0.0, "stop the run here even if passengers remain; 0 = "
                          "auto (2 x the last arrival + 2 h, airrun.time_cap_s)", minimum=0.0,
                          maximum=1e7),
        "trips": Key(str, "vertiport", "'vertiport': passengers appear at vertiports (the "
                     "paper); 'door-to-door': travellers between population-weighted doors, "
                     "with access and egress legs in SUMO and the car and ground-taxi "
                     "alternatives (--trips, [door], docs/door-to-door.md)",
                     choices=("vertiport", "door-to-door")),
        "profile": Key(str, "constant", "arrival rates over the day: 'constant' (the paper), "
                       "'diurnal' (hourly multipliers with morning and evening peaks, "
                       "docs/operations.md) or a CSV of 24 hourly multipliers, relative to the "
                       "scenario"),
        "start_hour": Key(int, 0, "the hour of the day the run starts at (for the profile)",
                          minimum=0, maximum=23),
        "duration_h": Key(float, 0.0, "draw every arrival of this many hours instead of a "
                          "passenger count; 0 = demand.passengers", minimum=0.0,
                          maximum=24.0 * 366),
        "destinations": Key(str, "uniform", "'uniform' over the other vertiports (the paper) "
                            "or 'gravity': the destination's arrival rate (its population) "
                            "times distance ** -gravity_exponent",
                            choices=("uniform", "gravity")),
        "gravity_exponent": Key(float, 1.0, "gravity destinations: the distance decay exponent "
                                "(1 = Zipf's P1 P2 / D)", minimum=0.0, maximum=10.0),
    },
    "door": {
        "walk_limit_m": Key(float, 1000.0, "door to door: a ground leg up to this road distance "
                            "is walked, a longer one ridden (door.ride)", minimum=0.0,
                            maximum=100_000.0),
        "ride": Key(str, "car", "door to door: how a leg beyond the walking limit is ridden: "
                    "the traveller's own car (dropped off, picked up), or a SUMO ground taxi "
                    "of the door fleet (door.taxis)", choices=("car", "taxi")),
        "taxis": Key(int, 0, "door to door: SUMO ground taxis serving the access and egress "
                     "legs (door.ride = taxi); 0 = the air fleet's size", minimum=0,
                     maximum=100_000),
    },
    "control": {
        "assignment": Key(str, "proposed", "agent-passenger assignment (greedy, first-dispatch, "
                          "proposed)"),
        "flight_level": Key(str, "density", "flight level selection (single, random, density)"),
        "trajectory": Key(str, "mcts", "trajectory planner (greedy, mcts)"),
        "k_best": Key(int, 10, "Murty candidate matchings k", minimum=1, maximum=1000),
        "candidates": Key(str, "grouped", "proposed: 'grouped' = k candidates of distinct "
                          "cost (the authors' code's set), searched over groups of agents that "
                          "differ by a constant; 'distinct' = the same set searched over agents "
                          "with identical costs only, cut short by ties at scale (the default "
                          "before 2026-12-24); 'all' = the k best matchings, relabelled twins "
                          "included", choices=("grouped", "distinct", "all")),
        "idle": Key(str, "rebalance", "proposed: agents the matching leaves free fly toward "
                    "slots of the desired distribution ('rebalance', the authors' code) or stay "
                    "where they landed ('stay')", choices=("rebalance", "stay")),
        "cheapest_after_demand": Key(bool, False, "proposed: once every passenger has arrived, "
                                     "take the cheapest candidate instead of the best-"
                                     "distributed one (the authors' code; not in the paper)"),
        "level_lookahead_s": Key(float, 200.0, "flight-level selection lookahead", above=0.0,
                                 maximum=3600.0),
        "level_sigma0_m": Key(float, 463.0, "density: spread of a predicted position at step 0 "
                              "(LOS / 2)", above=0.0, maximum=1e5),
        "level_sigma_growth_m_s": Key(float, 7.5, "density: growth of that spread per second "
                                      "of lookahead", minimum=0.0, maximum=1000.0),
        "hold": Key(str, "threshold", "ground-hold rule (docs/controllers.md): 'threshold' "
                    "(density selection only: its best level's risk above "
                    "control.hold_threshold; the default, by measurement), 'authors' (the "
                    "authors' code's rule), 'metered' (bounded holds, first held first served, a "
                    "capacity per cell and level and, with density levels, the threshold's "
                    "risk; for 1,000 aircraft and more, where 'threshold' becomes a ground "
                    "stop), 'off' (never hold)",
                    choices=("threshold", "authors", "metered", "off")),
        "hold_threshold": Key(float, 4.0, "hold = 'threshold': hold an agent on the ground "
                              "when its best level's risk (expected LOS agent-steps over the "
                              "lookahead) exceeds this; inf = never hold. Given without "
                              "control.hold beside it (file or overrides), it selects hold = "
                              "'threshold'", minimum=0.0,
                              allow_inf=True),
        "level_hold_threshold": Key(float, 4.0, "the older name of control.hold_threshold, "
                                    "kept: either may be given (both only with one value)",
                                    minimum=0.0, allow_inf=True),
        "hold_risk": Key(float, 4.0, "hold = 'metered' with density levels: a departure "
                         "whose best level's risk (expected LOS agent-steps, as "
                         "control.hold_threshold) exceeds this is held too, within "
                         "control.hold_max_s; inf = the cells' capacity alone", minimum=0.0,
                         allow_inf=True),
        "hold_max_s": Key(float, 60.0, "hold = 'metered': the longest an aircraft is held on "
                          "the ground for the meter; then it leaves whatever the traffic; inf "
                          "= no bound", minimum=0.0, allow_inf=True),
        "hold_lookahead_s": Key(float, 60.0, "hold = 'metered': how far ahead the meter "
                                "counts each track (the departure's first minute by default; "
                                "conflicts later are the trajectory planner's)", above=0.0,
                                maximum=3600.0),
        "hold_cell_m": Key(float, 2000.0, "hold = 'metered': side of the square cells the "
                           "capacity applies to", minimum=100.0, maximum=1e6),
        "hold_capacity": Key(int, 6, "hold = 'metered': the most aircraft the meter lets be "
                             "predicted in one cell on one flight level at one lookahead step",
                             minimum=1, maximum=10_000),
        "mcts_lookahead_s": Key(float, 60.0, "greedy rollout that decides who runs MCTS",
                                above=0.0, maximum=3600.0),
        "mcts_iterations": Key(int, 50, "UCT iterations per search", minimum=1,
                               maximum=100_000),
        "mcts_depth": Key(int, 4, "UCT maximum depth", minimum=1, maximum=100),
        "mcts_distance_reward": Key(str, "negative", "MCTS step reward for the distance d to "
                                    "the target: 'negative' = -d / (v dt), 'inverse' = "
                                    "(v dt) / d (the paper's 'inversely proportional')",
                                    choices=("negative", "inverse")),
        "mcts_conflict_check": Key(str, "samples", "MCTS and its trigger see conflicts at the "
                                   "step ends ('samples', as the authors' planner) or at any "
                                   "moment of a step ('continuous', the closest approach)",
                                   choices=("samples", "continuous")),
        "engine": Key(str, "compiled", "how MCTS, its trigger and the density risks run: "
                      "'compiled' (numba; MCTS bit-identical to the reference, density risks "
                      "equal to rounding) or 'reference' (the numpy / pure-Python oracles, many "
                      "times slower)", choices=("compiled", "reference")),
    },
    "ground": {
        "taxis": Key(int, 0, "ground taxi fleet (--mode ground/both); 0 = the air fleet's size; "
                     "'auto' (door to door): the smallest fleet whose mean wait is no worse "
                     "than the air side's, found by re-running SUMO (docs/door-to-door.md)",
                     minimum=0, maximum=100_000, words=("auto",)),
        "dispatch": Key(str, "greedy", "SUMO's taxi dispatch algorithm", choices=(
            "greedy", "greedyClosest", "greedyShared", "routeExtension")),
        "background_vehicles_per_hour": Key(float, 0.0, "ordinary cars between population-"
                                            "weighted random edges (randomTrips.py + duarouter);"
                                            " modes `ground` and `both` (mode `air`, also "
                                            "the API's sumo=False, ignores it and says so in "
                                            "one warning line at start-up)",
                                            minimum=0.0, maximum=100_000.0),
        "pickup_duration_s": Key(float, 0.0, "a ground taxi's stop to pick a passenger up (SUMO's "
                                 "device.taxi.pickUpDuration); 0 = instant boarding, as by air",
                                 minimum=0.0, maximum=3600.0),
        "dropoff_duration_s": Key(float, 0.0, "a ground taxi's stop to drop a passenger off, "
                                  "counted in the ride (device.taxi.dropOffDuration; SUMO's own "
                                  "default is 60); 0 = instant, as by air", minimum=0.0,
                                  maximum=3600.0),
    },
    "sumo": {
        "step_length_s": Key(float, 1.0, "SUMO's step; the air model acts every air.dt_s of it",
                             minimum=0.001, maximum=600.0),
        "mirror_pois": Key(bool, True, "mirror the air taxis as SUMO POIs (seen in sumo-gui)"),
        "enabled": Key(bool, True, "co-simulate with SUMO; false: the air model alone (mode "
                       "air only; the same air files byte for byte, without SUMO's start-up, "
                       "for air-only sweeps)"),
        "interface": Key(str, "auto", "how SUMO is driven: 'libsumo' (in process, fast) or "
                         "'traci' (a sumo process over a socket); 'auto' = libsumo, set or not "
                         "sumo-rl's LIBSUMO_AS_TRACI, which makes TraCI impossible while it "
                         "is set (--gui is always TraCI; --sumo-interface)",
                         choices=("auto", "libsumo", "traci")),
        "sumocfg": Key(str, "", "a user's own SUMO configuration, relative to the scenario "
                       "(python -m atnp_sumo.scenario new --sumocfg): runs load its network, "
                       "routes, additional files and options beneath the run's own, their "
                       "outputs moved into the run folder as user-<name> "
                       "(docs/your-scenario.md); '' = none"),
        "options": Key(list, [], "further SUMO options for the ground side, as \"KEY=VALUE\" "
                       "strings (e.g. \"summary-output=sumo-summary.xml\"; --sumo-option adds "
                       "more); output paths are relative to the run folder. Refused: the "
                       "co-simulation's own (step-length, begin, end, net, routes, additional "
                       "files, seed, remote port) and our outputs (docs/ground.md)"),
    },
    "wind": {
        "speed_m_s": Key(float, 0.0, "wind speed at every flight level; 0 = calm (the paper). "
                         "Ground velocity = air velocity + wind; guidance crabs into it "
                         "(docs/wind-noise.md)", minimum=0.0, maximum=1000.0),
        "from_deg": Key(float, 270.0, "the direction the wind blows from, clockwise from north "
                        "(meteorological: 270 = a westerly, blowing toward the east)",
                        minimum=0.0, maximum=360.0),
        "level_speeds_m_s": Key(list, [], "one wind speed per flight level (level 0 first), "
                                "replacing wind.speed_m_s; empty = the same at every level",
                                minimum=0.0, maximum=1000.0, item=float),
        "hourly_csv": Key(str, "", "a CSV 'hour,speed_m_s,from_deg' with a row for each hour "
                          "0..23 of the run's clock (demand.start_hour at t = 0), relative to "
                          "the scenario; replaces speed_m_s and from_deg; '' = steady"),
    },
    "noise": {
        "enabled": Key(bool, False, "compute the noise exposure of every population cell: "
                       "noise-exposure.csv, the summary's noise block, noise-map.png "
                       "(docs/wind-noise.md)"),
        "cruise_db": Key(float, 45.2, "A-weighted source level in flight at the reference "
                         "distance (Joby / NASA AAM National Campaign 2022: 45.2 dBA at 500 m)",
                         minimum=0.0, maximum=200.0),
        "cruise_reference_m": Key(float, 500.0, "the distance cruise_db is given at",
                                  above=0.0, maximum=100_000.0),
        "terminal_db": Key(float, 65.0, "A-weighted source level of a take-off or landing "
                           "(hover and transition) at its reference distance (Joby / NASA "
                           "2022: below 65 dBA at 100 m)", minimum=0.0, maximum=200.0),
        "terminal_reference_m": Key(float, 100.0, "the distance terminal_db is given at",
                                    above=0.0, maximum=100_000.0),
        "terminal_s": Key(float, 48.0, "how long a take-off or a landing emits terminal_db "
                          "(Fehrm 2022: about 48 s of hover power each)", minimum=0.0,
                          maximum=3600.0),
        "terminal_height_m": Key(float, 50.0, "height above its vertiport of the take-off or "
                                 "landing source", minimum=0.0, maximum=10_000.0),
        "absorption_db_per_km": Key(float, 5.0, "atmospheric absorption (ISO 9613-1 at 1 kHz, "
                                    "20 C, 70 % humidity: 4.98 dB/km)", minimum=0.0,
                                    maximum=1000.0),
        "cutoff_m": Key(float, 3000.0, "an aircraft farther than this (horizontally) from a "
                        "cell adds nothing to it (at 3 km a cruising aircraft is below 20 dBA, "
                        "a take-off below 22 dBA)",
                        above=0.0, maximum=1e6),
        "overflight_db": Key(float, 50.0, "an overflight of a cell: a pass (or a take-off or "
                             "landing) whose maximum level there reaches this", minimum=0.0,
                             maximum=200.0),
        "level_weight_per_db": Key(float, 0.0, "noise-aware flight levels (density "
                                   "selection): a level costs its risk plus this many risk "
                                   "units per dB its cruise is louder on the ground than the "
                                   "top level's; 0 = the paper's choice", minimum=0.0,
                                   maximum=1e6),
    },
    "output": {
        "fcd": Key(bool, True, "write air-fcd.xml, air-fcd-geo.xml (lon/lat) and air-states.csv"),
        "conflict_log": Key(bool, True, "write every LOS/NMAC encounter to conflicts.csv "
                            "(counts are kept either way)"),
        "ground_fcd": Key(bool, False, "write ground-fcd.xml and ground-persons-fcd.xml: SUMO's "
                          "own FCD of the ground taxis and cars and of the persons, every "
                          "air.dt_s (--mode ground/both)"),
        "battery": Key(bool, False, "write air-battery.xml (SUMO's battery output format): "
                       "every aircraft's charge every air.dt_s (needs air.battery_kwh > 0)"),
    },
}


@dataclass(frozen=True)
class Scenario:
    """A loaded scenario: its folder, the file it came from and the checked values."""

    directory: Path
    source: Path
    values: dict[str, dict[str, Any]] = field(repr=False)
    #: the ``[control]`` keys the file or any overrides gave (the others are defaults)
    given_control: frozenset = field(default=frozenset(), repr=False, compare=False)

    def __getitem__(self, dotted: str) -> Any:
        section, _, key = dotted.rpartition(".")
        return self.values[section][key]

    @property
    def name(self) -> str:
        # the folder's own name, also when it was given as "." or "sub/.." (its resolved name)
        return self["name"] or self.directory.name or Path(os.path.abspath(
            self.directory)).resolve().name

    @property
    def region(self) -> str:
        return self["region"]

    @property
    def networks_dir(self) -> Path:
        return (self.directory / self["networks_dir"]).resolve()

    def with_overrides(self, overrides: dict[str, Any], *, origin: str = "command line"
                       ) -> Scenario:
        """A copy with ``{"air.agents": 10, ...}`` applied and checked like the file."""
        values = {section: dict(keys) for section, keys in self.values.items()}
        given = set()
        for dotted, value in overrides.items():
            if value is None:
                continue
            section, _, key = dotted.rpartition(".")
            if section not in SCHEMA or key not in SCHEMA[section]:
                raise InputError("unknown setting" + _did_you_mean(dotted), file=origin,
                                 key=dotted, value=value)
            values[section][key] = _check(SCHEMA[section][key], value, origin, dotted)
            if section == "control":
                given.add(key)
        _resolve_aliases(values, given, origin, before=self.given_control)
        return Scenario(self.directory, self.source, values, self.given_control | given)

    def flat(self) -> dict[str, Any]:
        """``{"air.agents": 40, ...}``: every resolved setting, for summaries and sweeps."""
        return {(f"{s}.{k}" if s else k): v for s, keys in self.values.items()
                for k, v in keys.items()}


#: ``[control]`` keys kept under an older name: ``{older: newer}``. Either name may be given;
#: given both, they must agree. The two then always hold the same value.
ALIASES = {"level_hold_threshold": "hold_threshold"}


THRESHOLDS = ("hold_threshold", "level_hold_threshold")


def _resolve_aliases(values: dict, given: set, source, before: frozenset = frozenset()
                     ) -> None:
    """Copies each alias pair's given value to the other name (``given``: the ``[control]``
    keys set by this file or these overrides, ``before``: those the file and earlier
    overrides set); both given with two values is an error. A hold threshold given without
    control.hold ever given selects hold = 'threshold'; beside an explicit rule given with it
    the rule wins (a run's whole resolved settings, re-applied, give both); onto a rule given
    before that is not 'threshold' it is an error naming both keys (no other rule reads it,
    and switching the rule silently would change what the file asked for)."""
    control = values["control"]
    for older, newer in ALIASES.items():
        if older in given and newer in given:
            if control[older] != control[newer]:
                raise InputError(f"is the older name of control.{newer}, given here as "
                                 f"{control[newer]!r}: give one of the two, or both with one "
                                 "value", file=source, key=f"control.{older}",
                                 value=control[older])
        elif older in given:
            control[newer] = control[older]
        elif newer in given:
            control[older] = control[newer]
    # A threshold given without a rule asks for the rule that reads it (a scenario written
    # before control.hold existed keeps its meaning); an explicit rule is never switched.
    threshold = next((key for key in THRESHOLDS if key in given), None)
    if threshold is None:
        return
    if "hold" in given:
        return
    if "hold" not in before:
        control["hold"] = "threshold"
    elif control["hold"] != "threshold":
        raise InputError(f"is read only by control.hold = 'threshold', but control.hold is "
                         f"given as {control['hold']!r}: give the one that applies",
                         file=source, key=f"control.{threshold}", value=control[threshold])


def _did_you_mean(dotted: str) -> str:
    """`` (did you mean air.agents?)`` for the closest known dotted key, or nothing."""
    import difflib

    known = [f"{s}.{k}" if s else k for s, keys in SCHEMA.items() for k in keys]
    close = difflib.get_close_matches(dotted, known, n=1, cutoff=0.75)
    return f" (did you mean {close[0]}?)" if close else ""


def _check(spec: Key, value: Any, source: str | Path, dotted: str) -> Any:
    if spec.words and isinstance(value, str):
        if value not in spec.words:
            raise InputError(f"must be {'an' if spec.kind is int else 'a'} "
                             f"{spec.kind.__name__} or {' or '.join(spec.words)}", file=source,
                             key=dotted, value=value)
        return value
    if spec.kind is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if spec.kind is bool:
        if not isinstance(value, bool):
            raise InputError("must be true or false", file=source, key=dotted, value=value)
        return value
    if spec.kind is list and spec.item is float:
        return _check_numbers(spec, value, source, dotted)
    if spec.kind is list:
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise InputError("must be a list of strings", file=source, key=dotted, value=value)
        if len(value) > 1000:
            raise InputError("must have at most 1,000 entries", file=source, key=dotted,
                             value=len(value))
        return list(value)
    if isinstance(value, bool) or not isinstance(value, spec.kind):
        raise InputError(f"must be {'an' if spec.kind is int else 'a'} {spec.kind.__name__}",
                         file=source, key=dotted, value=value)
    if spec.kind is float and (math.isnan(value) or (math.isinf(value) and not spec.allow_inf)):
        raise InputError("must be finite", file=source, key=dotted, value=value)
    if spec.minimum is not None and value < spec.minimum:
        raise InputError(f"must be >= {spec.minimum:g}", file=source, key=dotted, value=value)
    if spec.maximum is not None and value > spec.maximum:
        raise InputError(f"must be <= {_number(spec.maximum)}", file=source, key=dotted,
                         value=value)
    if spec.above is not None and not value > spec.above:
        raise InputError(f"must be > {spec.above:g}", file=source, key=dotted, value=value)
    if spec.pattern is not None and not re.fullmatch(spec.pattern, value):
        raise InputError("must be a plain name: letters, digits and . _ + - (not starting with "
                         "a dot or a dash, at most 100 characters)", file=source, key=dotted,
                         value=value)
    if spec.choices is not None and value not in spec.choices:
        import difflib

        close = difflib.get_close_matches(value, spec.choices, n=1, cutoff=0.6)
        hint = f" (did you mean {close[0]}?)" if close else ""
        raise InputError(f"must be one of {', '.join(spec.choices)}{hint}", file=source,
                         key=dotted, value=value)
    return value


def _check_numbers(spec: Key, value: Any, source: str | Path, dotted: str) -> list[float]:
    numbers = (int, float)
    if not isinstance(value, list) or not all(isinstance(v, numbers) and not isinstance(v, bool)
                                              for v in value):
        raise InputError("must be a list of numbers", file=source, key=dotted, value=value)
    if len(value) > 1000:
        raise InputError("must have at most 1,000 entries", file=source, key=dotted,
                         value=len(value))
    for v in value:
        if not math.isfinite(v) or (spec.minimum is not None and v < spec.minimum) or (
                spec.maximum is not None and v > spec.maximum):
            raise InputError(f"every entry must be finite and within "
                             f"{_number(spec.minimum)}..{_number(spec.maximum)}",
                             file=source, key=dotted, value=value)
    return [float(v) for v in value]


def parse_scenario(data: dict, *, source: Path, directory: Path) -> Scenario:
    values: dict[str, dict[str, Any]] = {s: {} for s in SCHEMA}
    for name, entry in data.items():
        if isinstance(entry, dict):
            if name not in SCHEMA or name == "":
                raise InputError(f"unknown section (expected one of "
                                 f"{', '.join(s for s in SCHEMA if s)})", file=source,
                                 key=f"[{name}]", value=None)
            for key, value in entry.items():
                if key not in SCHEMA[name]:
                    raise InputError(f"unknown key in [{name}]{_did_you_mean(f'{name}.{key}')}"
                                     f" (expected one of {', '.join(SCHEMA[name])})",
                                     file=source, key=f"{name}.{key}", value=value)
                values[name][key] = _check(SCHEMA[name][key], value, source, f"{name}.{key}")
        elif name in SCHEMA[""]:
            values[""][name] = _check(SCHEMA[""][name], entry, source, name)
        else:
            raise InputError(f"unknown key (expected one of {', '.join(SCHEMA[''])} or a "
                             "section)", file=source, key=name, value=entry)
    if "region" not in values[""]:
        raise InputError("missing key", file=source, key="region", value=None)
    given = frozenset(values["control"])
    _resolve_aliases(values, set(given), source)
    for section, keys in SCHEMA.items():
        for key, spec in keys.items():
            values[section].setdefault(key, spec.default)
    scenario = Scenario(directory, source, values, given)
    return scenario


def load_scenario(directory: str | Path) -> Scenario:
    """Load ``<directory>/scenario.toml`` (or a path to the .toml itself)."""
    path = Path(directory)
    if path.is_dir():
        path = path / SCENARIO_FILE
    if path.exists() and not path.is_file():  # a FIFO would block, a device never end
        raise InputError("not a regular file (a FIFO, a device or a socket); a scenario is a "
                         "TOML file", file=path)
    if not path.is_file():
        raise InputError("scenario file not found", file=path)
    return parse_scenario(read_toml(path), source=path, directory=path.parent)



DOCS_INTRO = """\
# scenario.toml reference

A scenario folder holds `scenario.toml` and `<name>.sumocfg`. Unknown keys, wrong types and
impossible values are rejected with one line naming the file, key and value (exit code 2).
Keys in a section are written under `[section]`; the table names them `section.key`.
Command-line options of `python -m atnp_sumo.run` override them. Defaults are the paper's
Experiment Parameters; units are SI and spelled in the key names.

This page is generated from the schema in `atnp_sumo/config.py`:
`python -m atnp_sumo.config --docs docs/scenario.md` rewrites it.
"""


DOCS_GROUND = """
## Ground taxis: what SUMO is told

With `mode = "ground"` or `"both"` the run's passengers are also SUMO persons riding SUMO taxis
(`lines="taxi"`), between the road positions of their vertiports. Fixed settings, beside the
`ground.*` keys above: dispatch every 10 s (the air model's step), idle taxis stop where they
are (`device.taxi.idle-algorithm stop`), one seat per taxi like an air taxi, taxis start at the
vertiports in proportion to their arrival rates like the air fleet, and SUMO's warnings go to
`sumo-messages.log` (after 10 of one kind SUMO prints a total line instead; the summary counts
all of them). Pick-up and drop-off are instant by default, as by air; SUMO's own defaults would
be 0 s to pick up and 60 s to drop off. Both modes stop at the same time cap
(`demand.time_cap_s`); a mode still serving then reports `end_reason = "time cap"`.
"""


DOCS_ENERGY = """
## Energy and demand figures: where the defaults come from

The battery keys are off by default (`air.battery_kwh = 0`, the paper's model); switched on,
their defaults are published figures for a lift+cruise eVTOL of the 2025 class, from B. Fehrm,
"Bjorn's Corner: Sustainable air transport. Part 42. eVTOL range", Leeham News, 21 October 2022:
a 144 kWh pack (700 kg of modules at 206 Wh/kg), a full charge of 90 % (`charge_limit_fraction`),
and about 750 kW of hover power, so 10 kWh for a takeoff or a landing (about 48 s of it).
`cruise_kwh_per_km = 0.6` is our derivation for the paper's 90 m/s (m g v / (L/D x efficiency)
with 2,200 kg, L/D 12, efficiency 0.8: 198 kW); `reserve_fraction = 0.2` is the article's 10 %
minimum plus 10 % for holding and diversion; `charger_kw = 300` is the DC fast-charging class
(CCS, up to 350 kW). The `diurnal` profile has the shape of the US National Household Travel
Survey 2017's trips by start hour (FHWA, Summary of Travel Trends: 2017 NHTS); `gravity`
destinations use Zipf's P1 P2 / D (1946) with exponent 1 by default. The model and every rule:
[operations.md](operations.md).
"""


def _number(value: float) -> str:
    return f"{int(value):,}" if float(value).is_integer() and abs(value) < 1e12 else f"{value:g}"


def _allowed(spec: Key) -> str:
    """The limits of a key, as docs/scenario.md shows them."""
    if spec.kind is bool:
        return "true, false"
    if spec.kind is list and spec.item is float:
        return f"a list of numbers {_number(spec.minimum)}..{_number(spec.maximum)}"
    if spec.kind is list:
        return "a list of strings"
    if spec.choices:
        return ", ".join(spec.choices)
    if spec.pattern is not None:
        return "a plain name"
    if spec.kind is str:
        return "any"
    low = (f">= {_number(spec.minimum)}" if spec.minimum is not None
           else f"> {_number(spec.above)}" if spec.above is not None else "")
    high = f"<= {_number(spec.maximum)}" if spec.maximum is not None else ""
    if spec.allow_inf:
        high = "inf allowed"
    words = [repr(w) for w in spec.words]
    return ", ".join(part for part in (low, high, *words) if part) or "any"


def reference_markdown() -> str:
    """``docs/scenario.md``: every key of :data:`SCHEMA` with its type, default and meaning."""
    lines = [DOCS_INTRO, "| key | type | default | allowed | meaning |",
             "| --- | --- | --- | --- | --- |"]
    for section, keys in SCHEMA.items():
        for key, spec in keys.items():
            dotted = f"{section}.{key}" if section else key
            default = {"region": "required", "name": "folder name"}.get(dotted, repr(spec.default))
            meaning = spec.doc
            lines.append(f"| `{dotted}` | {spec.kind.__name__} | {default} | {_allowed(spec)} "
                         f"| {meaning} |")
    return "\n".join(lines) + "\n" + DOCS_GROUND + DOCS_ENERGY


def main(argv=None) -> int:

    from atnp_sumo.files import atomic_write_text

    parser = CommandLineParser(prog="python -m atnp_sumo.config",
                               description="Print or write the scenario.toml reference.")
    parser.add_argument("--docs", metavar="PATH", help="write the markdown reference to PATH")
    args = parser.parse_args(argv)
    text = reference_markdown()
    if args.docs:
        atomic_write_text(Path(args.docs), text)
    else:
        print(text, end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
