"""Run an air-taxi scenario co-simulated with SUMO.

    python -m atnp_sumo.run SCENARIO_DIR [--output-dir DIR] [--seed N] [--agents N]
        [--vertiports M] [--passengers P] [--assignment NAME] [--flight-level NAME]
        [--trajectory NAME] [--levels F] [--mode air|ground|both] [--ground-taxis N|auto]
        [--trips vertiport|door-to-door]
        [--dispatch NAME] [--set KEY=VALUE ...] [--sumo-option KEY=VALUE ...] [--gui] [--quiet]
        [--sumo-warnings print|log]

Command-line values override ``scenario.toml``; ``--set KEY=VALUE`` overrides any of its keys
(dotted, as in ``docs/scenario.md``; VALUE is read as a TOML value, bare words as strings).
Outputs go to ``--output-dir`` (default ``output/<scenario name>`` under the current folder, or
``output/<scenario name>-2``, ... when that holds an earlier run); a folder that holds a
scenario, or another run's files without ``--overwrite``, is refused;
see :mod:`atnp_sumo.runs.airrun`. The run itself is :func:`atnp_sumo.api.run`. Bad input: one line
on stderr, exit code 2. Interrupted (Ctrl-C, SIGTERM): files stay well-formed, the summary says
``"interrupted": true``, exit code 130.
"""

# The command line of ``python -m atnp_sumo.run``, whose module (atnp_sumo/run.py) is only its
# entry point: a program importing the module atnp_sumo.run would bind it over the package's
# name ``run``, the API's function, so the command's code lives here.

from __future__ import annotations

import argparse
import sys
import tomllib
from pathlib import Path

from atnp_sumo.api import check_controllers
from atnp_sumo.config import Scenario, load_scenario
from atnp_sumo.control.registry import PHASES
from atnp_sumo.errors import CommandLineParser, InputError, RunStopped, os_error_line
from atnp_sumo.runs.summary import results_table

# flag -> scenario key
OVERRIDES = {
    "seed": "seed", "agents": "air.agents", "vertiports": "map.vertiports",
    "passengers": "demand.passengers", "assignment": "control.assignment",
    "flight_level": "control.flight_level", "trajectory": "control.trajectory",
    "levels": "air.flight_levels", "ground_taxis": "ground.taxis", "dispatch": "ground.dispatch",
    "mode": "mode", "trips": "demand.trips", "sumo_interface": "sumo.interface",
}


def get_parser() -> argparse.ArgumentParser:
    p = CommandLineParser(prog="python -m atnp_sumo.run", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scenario", help="scenario folder (holding scenario.toml)")
    p.add_argument("--output-dir", help="where the run's files go (default output/<name>)")
    p.add_argument("--seed", type=int, help="seed of the run's random generator")
    p.add_argument("--agents", type=int, help="air fleet size")
    p.add_argument("--vertiports", type=int, help="number of vertiports")
    p.add_argument("--passengers", type=int, help="passengers in the run (default 10 x agents)")
    p.add_argument("--assignment", help=f"one of {', '.join(PHASES['assignment'])}")
    p.add_argument("--flight-level", help=f"one of {', '.join(PHASES['flight_level'])}")
    p.add_argument("--trajectory", help=f"one of {', '.join(PHASES['trajectory'])}")
    p.add_argument("--levels", type=int, help="number of flight levels")
    p.add_argument("--mode", choices=("air", "ground", "both"),
                   help="air taxis, SUMO ground taxis serving the same passengers, or both in "
                        "one run (default: the scenario's mode, both unless it says otherwise)")
    p.add_argument("--ground-taxis", type=_taxis,
                   help="ground fleet size (default: the air fleet's), or 'auto' (door to "
                        "door: the smallest fleet as fast to board as the air taxis)")
    p.add_argument("--trips", choices=("vertiport", "door-to-door"),
                   help="passengers appear at vertiports (the paper), or travel door to door "
                        "with their ground legs in SUMO (default: the scenario's)")
    p.add_argument("--dispatch",
                   help="SUMO's taxi dispatch algorithm: greedy, greedyClosest, greedyShared, "
                        "routeExtension (default: greedy)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="settings",
                   help="override any scenario.toml key, e.g. --set control.k_best=5 "
                        "--set output.fcd=false (repeatable)")
    p.add_argument("--sumo-interface", choices=("auto", "libsumo", "traci"),
                   help="drive SUMO in process (libsumo, the default 'auto') or over TraCI "
                        "(needs sumo-rl's LIBSUMO_AS_TRACI unset)")
    p.add_argument("--sumo-option", action="append", default=[], metavar="KEY=VALUE",
                   dest="sumo_options",
                   help="pass an option to SUMO, e.g. --sumo-option summary-output=summary.xml "
                        "(repeatable; added to the scenario's [sumo] options; the "
                        "co-simulation's own options and our output files are refused)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the files of an earlier run in the output folder (only those)")
    p.add_argument("--gui", action="store_true", help="watch in sumo-gui (through TraCI)")
    p.add_argument("--quiet", action="store_true",
                   help="no progress bar or results table; SUMO's warnings go to the run "
                        "folder's sumo-console.log instead of the terminal (its errors still "
                        "print). Under libsumo only: with --gui or sumo.interface = \"traci\" "
                        "SUMO's own output reaches the terminal")
    p.add_argument("--sumo-warnings", choices=("print", "log"), default=None,
                   help="where SUMO's warnings go: 'print' (stderr) or 'log' (sumo-console.log "
                        "alone, libsumo only); default 'log' with --quiet, else 'print'")
    return p


def _taxis(text: str):
    if text == "auto":
        return text
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number or 'auto', got {text!r}") from None


def parse_setting(text: str) -> tuple[str, object]:
    """``"air.agents=10"`` -> ``("air.agents", 10)``: the value as TOML, else a bare string."""
    key, sep, raw = text.partition("=")
    if not sep or not key.strip():
        raise InputError("expected KEY=VALUE", key="--set", value=text)
    try:
        value = tomllib.loads(f"value = {raw}")["value"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key.strip(), value


def apply_overrides(scenario: Scenario, args) -> Scenario:
    for text in getattr(args, "settings", []):
        key, value = parse_setting(text)
        try:
            scenario = scenario.with_overrides({key: value}, origin="--set")
        except InputError as err:
            raise InputError(err.message, key=f"--set {key}", value=value) from None
    more = list(getattr(args, "sumo_options", []) or [])
    if more:
        scenario = scenario.with_overrides(
            {"sumo.options": [*scenario["sumo.options"], *more]}, origin="--sumo-option")
    for attr, key in OVERRIDES.items():
        value = getattr(args, attr)
        if value is None:
            continue
        flag = "--" + attr.replace("_", "-")
        try:
            scenario = scenario.with_overrides({key: value})
        except InputError as err:
            raise InputError(err.message, key=flag, value=value) from None
    check_controllers(scenario, {phase: getattr(args, phase) is not None for phase in PHASES})
    return scenario


def main(argv=None) -> int:
    from atnp_sumo.lifetime import die_with_parent

    die_with_parent()  # started by a sweep: go when it goes
    args = get_parser().parse_args(argv)
    warn_of_mixed_sumo()
    from atnp_sumo.lifetime import StopRequest

    # Signals are caught from here (as a command: from its first line to its exit): before
    # the run, which then stops before its first step, and during it.
    with StopRequest().installed():
        return _main(args)


def warn_of_mixed_sumo() -> None:
    """One line on stderr, once per process, when the SUMO packages are of different releases."""
    from atnp_sumo.sumo.release import release_warning

    line = release_warning()
    if line:
        print(line, file=sys.stderr)


def _main(args) -> int:
    from atnp_sumo.sumo.binaries import SumoError

    try:
        scenario = apply_overrides(load_scenario(args.scenario), args)
        return run(scenario, args)
    except (InputError, SumoError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except OSError as err:  # the machine refused a read or a write: the run failed cleanly
        print(f"error: {os_error_line(err)}", file=sys.stderr)
        return 2
    except RunStopped as stopped:
        print(f"\n{stopped}", file=sys.stderr)
        return 130


def run(scenario: Scenario, args) -> int:
    """The run the command line asked for, through the Python API (:func:`atnp_sumo.api.run`);
    prints the results table unless ``--quiet``. Returns the exit code."""
    from atnp_sumo.api import run as api_run

    if args.output_dir:
        from atnp_sumo.files import check_folder_argument

        check_folder_argument(args.output_dir)
        out_dir = Path(args.output_dir)
    else:  # our own default: a run already there stays, this one goes beside it
        from atnp_sumo.runs.folder import fresh_folder

        out_dir = fresh_folder(Path("output") / scenario.name)
    warnings_to = args.sumo_warnings or ("log" if args.quiet else "print")
    result = api_run(scenario, output_dir=out_dir, gui=args.gui, quiet=args.quiet,
                     hide_sumo_warnings=warnings_to == "log",
                     notify=None if args.quiet else lambda line: print(line, file=sys.stderr),
                     overwrite=args.overwrite, output_flag="--output-dir")
    if not args.quiet:
        summary = result.summary
        print(f"{scenario.name} ({summary['mode']}): {scenario['control.assignment']} / "
              f"{scenario['control.flight_level']} / {scenario['control.trajectory']}, "
              f"{scenario['air.agents']} agents, {len(result.vertiports)} vertiports"
              f", seed {scenario['seed']}")
        print(results_table(summary))
        print(f"  files in {out_dir}")
    return 130 if result.interrupted else 0
