"""Replay a finished run in SUMO's viewer: ground traffic and the air fleet together.

    python -m atnp_sumo.replay RUN_DIR [--gui | --headless] [--begin S] [--end S]
        [--output-dir DIR] [--sumo-option KEY=VALUE ...] [--sumo-interface NAME]
        [--screenshot FILE] [--window-size WxH] [--delay MS] [--incomplete] [--overwrite]
        [--quiet]

``RUN_DIR`` is the folder ``python -m atnp_sumo.run`` wrote: a complete run (its summary says
so, it simulated a step, and every file it lists is there), or with ``--incomplete`` any run
folder. SUMO simulates the ground side
again from the run's own ``<scenario>.sumocfg`` (the same network, demand, seed and end, so the
same ground traffic); the air taxis come back from ``air-fcd.xml`` and ``air-states.csv`` as
POIs of type ``airtaxi``: an arrow along the heading, coloured by state, labelled with the id
and altitude (parameters ``state`` and ``altitude`` [m] on each POI), the run's LOS and NMAC
encounters flashed for 30 s where they happened, and a legend in the map's top-left corner:

    grey        on the ground, idle          sky blue  vertiport
    purple      flying empty                 orange    vertiport's road access
    green       flying with a passenger      yellow    loss of separation (LOS)
    near-black  held on the ground           vermillion near mid-air collision (NMAC)

By default in sumo-gui (``--gui``); ``--headless`` runs plain ``sumo`` (tests, SUMO outputs).
The air fleet is drawn from ``--begin`` on (SUMO simulates the time before it unseen) to
``--end`` (default the run's end). Every output file SUMO writes, the configuration's and those
``--sumo-option`` asks for (``--sumo-option fcd-output=fcd.xml``), is named ``replay-<name>``,
in ``RUN_DIR`` or ``--output-dir`` (made if needed): the run's own files are never touched,
an earlier replay's outputs are replaced only with ``--overwrite``, and a file no replay wrote
never. ``--screenshot``
saves sumo-gui's view at ``--end`` as a PNG and ends the replay there. Bad input: one line on
stderr, exit code 2. Ctrl-C: the replay stops and closes SUMO, exit code 130.
"""

from __future__ import annotations

if __name__ == "__main__":  # before anything else: from here on a signal is a stop request
    from atnp_sumo.lifetime import StopRequest

    StopRequest.install_for_good()

import argparse
import contextlib
import os
import sys
from pathlib import Path

from atnp_sumo.errors import CommandLineParser, InputError, os_error_line
from atnp_sumo.files import check_folder_argument, claim, publish, recording


def _window(text: str) -> tuple[int, int]:
    width, sep, height = text.lower().partition("x")
    try:
        size = (int(width), int(height))
    except ValueError:
        size = (0, 0)
    if not sep or min(size) < 100 or max(size) > 10000:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT in pixels (100 to 10000), got "
                                         f"{text!r}")
    return size


def get_parser() -> argparse.ArgumentParser:
    p = CommandLineParser(prog="python -m atnp_sumo.replay", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dir", metavar="RUN_DIR", help="output folder of python -m atnp_sumo.run")
    view = p.add_mutually_exclusive_group()
    view.add_argument("--gui", action="store_true", help="in sumo-gui (the default)")
    view.add_argument("--headless", action="store_true", help="in plain sumo, no window")
    p.add_argument("--begin", type=float, default=0.0, metavar="S",
                   help="simulated time [s] the air fleet is drawn from (default 0)")
    p.add_argument("--end", type=float, metavar="S", help="where the replay ends [s] "
                   "(default: the run's end)")
    p.add_argument("--output-dir", help="where SUMO's replay-* outputs go (default RUN_DIR)")
    p.add_argument("--sumo-option", action="append", default=[], metavar="KEY=VALUE",
                   help="a sumo option for the replay (repeatable)")
    p.add_argument("--sumo-interface", choices=("auto", "libsumo", "traci"), default="auto",
                   help="how to drive plain sumo (sumo-gui is always TraCI)")
    p.add_argument("--screenshot", metavar="FILE", help="save sumo-gui's view at --end as PNG")
    p.add_argument("--window-size", type=_window, default=(1200, 900), metavar="WxH",
                   help="sumo-gui's window size in pixels (default 1200x900)")
    p.add_argument("--delay", type=float, default=0.0, metavar="MS",
                   help="sumo-gui's delay between steps [ms] (default 0: as fast as it goes)")
    p.add_argument("--incomplete", action="store_true",
                   help="replay a run that did not complete (interrupted, failed, or with no "
                        "summary): what its files hold")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the outputs of an earlier replay (only those)")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    return p


def _check_screenshot_target(shot: Path, overwrite: bool) -> None:
    """A screenshot replaces only one a replay saved, and only with ``--overwrite``."""
    if not os.path.lexists(shot):
        return
    with recording(shot.parent, kind="replay") as manifest:
        ours = shot.name in manifest and shot.is_file() and not shot.is_symlink()
    if not ours:
        raise InputError("already exists and was not written by a replay; it is left as it "
                         "is", key="--screenshot", value=str(shot))
    if not overwrite:
        raise InputError("holds an earlier replay's screenshot; --overwrite replaces it",
                         key="--screenshot", value=str(shot))


def main(argv=None) -> int:
    args = get_parser().parse_args(argv)
    from atnp_sumo.lifetime import StopRequest
    from atnp_sumo.run_command import warn_of_mixed_sumo

    warn_of_mixed_sumo()

    with StopRequest().installed() as stop:
        return _main(args, stop)


def _main(args, stop) -> int:
    from atnp_sumo.runs.progress import ReplayProgress
    from atnp_sumo.sumo.binaries import SumoError
    from atnp_sumo.sumo.config import user_sumo_options
    from atnp_sumo.sumo.replay import REPLAY_OPTIONS, replay

    shot = tmp = None
    progress = ReplayProgress(args.quiet)
    try:
        check_folder_argument(args.output_dir)
        if args.delay < 0 or args.delay != args.delay:
            raise InputError("must be >= 0 [ms]", key="--delay", value=args.delay)
        options = user_sumo_options(args.sumo_option, origin="--sumo-option", ours={},
                                    protected_files=[], fixed=REPLAY_OPTIONS,
                                    what="the replay")
        if args.screenshot:
            shot = Path(args.screenshot)
            if args.headless:
                raise InputError("a screenshot needs sumo-gui (leave out --headless)",
                                 key="--screenshot", value=str(shot))
            if shot.suffix.lower() != ".png":
                raise InputError("must be a .png file", key="--screenshot", value=str(shot))
            if not shot.parent.is_dir():
                raise InputError("its folder does not exist", key="--screenshot",
                                 value=str(shot))
            if shot.is_dir():
                raise InputError("is a folder", key="--screenshot", value=str(shot))
            _check_screenshot_target(shot, args.overwrite)
            # sumo-gui writes the picture itself: under a temporary name, renamed when whole
            tmp = shot.with_name(f".{shot.name}.{os.getpid()}.tmp.png")
        result = replay(args.run_dir, gui=not args.headless, begin_s=args.begin,
                        end_s=args.end, output_dir=args.output_dir, sumo_options=options,
                        interface=args.sumo_interface, screenshot=tmp,
                        window_size=args.window_size, delay_ms=args.delay,
                        should_stop=lambda: stop.requested, incomplete=args.incomplete,
                        overwrite=args.overwrite, on_step=progress,
                        on_message=progress.message)
        progress.close()
        if tmp is not None and not result.interrupted:
            if not tmp.is_file():
                raise SumoError("sumo-gui did not write the screenshot")
            try:
                with recording(shot.parent, kind="replay"):
                    publish(tmp, shot, claim(shot))
            except OSError as exc:
                raise InputError(f"cannot be written ({exc.strerror})", key="--screenshot",
                                 value=str(shot)) from None
    except (InputError, SumoError) as err:
        progress.clear()  # the error line in its place
        print(f"error: {err}", file=sys.stderr)
        return 2
    except OSError as err:  # the machine refused a read or a write
        progress.clear()
        print(f"error: {os_error_line(err)}", file=sys.stderr)
        return 2
    finally:
        progress.close()
        if tmp is not None:
            with contextlib.suppress(OSError):
                tmp.unlink()
    if result.interrupted:
        print("\ninterrupted: the replay stopped", file=sys.stderr)
        return 130
    if result.closed:
        print(f"sumo-gui was closed at t = {result.end_s:g} s: the replay ended there",
              file=sys.stderr)
    if not args.quiet:
        fleet = (f"{result.taxis} air taxis" if result.taxis
                 else "no air fleet (the run has no air-fcd.xml)")
        legs = (f", {result.door_legs} door-to-door legs fed as the run fed them"
                if result.door_legs else "")
        print(f"replayed {args.run_dir} to t = {result.end_s:g} s: {fleet}, "
              f"{result.steps} SUMO steps drawn{legs}")
        for path in [*result.outputs, *([shot] if shot else [])]:
            print(f"  {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
