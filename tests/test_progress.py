"""The progress line: its time-left estimate, its counts and bar, messages beside it."""

from __future__ import annotations

import io
import math
from types import SimpleNamespace

import numpy as np

from atnp_sumo.air.world import CANCELLED, DELIVERED
from atnp_sumo.runs.progress import Progress, ReplayProgress, StatusLine, eta_text


def test_early_on_only_the_time_cap_bounds_the_wait():
    # 10 s of wall time for 600 s simulated (60x), cap 2 h: at most 6,600 / 60 = 110 s left
    assert eta_text(10.0, 600.0, 7200.0, 0.01) == " | ETA <= 0:01:50"
    assert eta_text(10.0, 600.0, math.inf, 0.01) == ""  # no cap, no deliveries: nothing to say


def test_the_demand_estimates_once_a_twentieth_is_delivered():
    # a quarter delivered in 30 s: 90 s to go, sooner than the cap allows
    assert eta_text(30.0, 1800.0, 7200.0, 0.25) == " | ETA 0:01:30"
    # the cap comes first: 300 s simulated at 10x, cap 600 s: 30 s whatever the demand says
    assert eta_text(30.0, 300.0, 600.0, 0.05) == " | ETA 0:00:30"


def test_nothing_before_the_first_step_or_after_the_last_delivery():
    assert eta_text(0.0, 0.0, 7200.0, 0.0) == ""
    assert eta_text(5.0, 100.0, 7200.0, 1.0) == ""


class _FakeRun:
    """What the progress line reads of an air run."""

    def __init__(self, states, t=600.0, done=False, cap_s=7200.0):
        self.world = SimpleNamespace(passengers=SimpleNamespace(state=np.array(states)))
        self.t, self.done, self.cap_s = t, done, cap_s


def _door(delivered, egress_done, alternatives_total, alternatives_left, now=600.0):
    return SimpleNamespace(delivered=delivered, egress_done=egress_done, now=now,
                           alternatives_total=alternatives_total,
                           alternatives_left=alternatives_left)


def test_a_door_run_is_full_only_when_sumo_is_done_with_every_traveller_and_alternative():
    # four travellers: all flown and at their doors, but one car and two taxi rides still on
    run = _FakeRun([DELIVERED] * 4, done=True)
    progress = Progress(4, quiet=False, door=_door(4, 4, 8, 3), stream=io.StringIO())
    counts, share = progress.counts(run)
    assert counts == ["air legs 4/4", "door to door 4/4", "car and taxi 5/8"]
    assert share == (4 + 5) / 12 < 1
    progress(run)
    assert "[###############.....]" in progress.stream.getvalue()
    # a cancelled traveller (no road to a vertiport) is ended too; all alternatives done
    run = _FakeRun([DELIVERED, DELIVERED, DELIVERED, CANCELLED], done=True)
    progress.door = _door(3, 3, 6, 0)
    assert progress.counts(run)[1] == 1.0


def test_a_vertiport_run_fills_with_the_slower_mode():
    run = _FakeRun([DELIVERED, DELIVERED, 1, 0])
    ground = SimpleNamespace(delivered=1, now=610.0)
    counts, share = Progress(4, quiet=False, ground=ground).counts(run)
    assert counts == ["delivered air 2/4", "ground 1/4"] and share == 0.25


def test_a_message_is_printed_on_lines_of_its_own_and_the_line_drawn_again():
    out = io.StringIO()
    line = StatusLine(quiet=False, stream=out)
    line.draw("[....] sim 0:01:00")
    line.message("Warning: Teleporting vehicle 'v1'\n")
    line.draw("[##..] sim 0:02")  # shorter: the rest of the old line is wiped
    line.close()
    screen = [part.split("\r")[-1] for part in out.getvalue().split("\n")]
    assert screen == ["Warning: Teleporting vehicle 'v1'", "[##..] sim 0:02   ", ""]
    quiet = StatusLine(quiet=True, stream=io.StringIO())
    quiet.draw("[....]")
    quiet.message("Warning: x")
    quiet.close()
    assert quiet.stream.getvalue() == "Warning: x\n"  # warnings still reach a quiet run's user


def test_replay_progress_counts_against_the_replay_end():
    out = io.StringIO()
    progress = ReplayProgress(quiet=False, stream=out)
    progress(900.0, 3600.0)
    progress(3600.0, 3600.0)  # the last step is always drawn
    last = out.getvalue().split("\r")[-1]
    assert last.startswith("[####################] replayed 1:00:00 of 1:00:00 |")
    assert "[#####...............] replayed 0:15:00 of 1:00:00" in out.getvalue()


def test_replay_progress_says_it_is_loading_and_an_error_takes_the_lines_place():
    class Terminal(io.StringIO):
        def isatty(self):
            return True

    piped = io.StringIO()
    ReplayProgress(quiet=False, stream=piped)(0.0, 3600.0)
    assert piped.getvalue() == ""  # where an error could not wipe it, it is not drawn
    out = Terminal()
    progress = ReplayProgress(quiet=False, stream=out)
    progress(0.0, 3600.0)  # before SUMO loads the run
    assert out.getvalue() == "\r[....................] loading the run into SUMO ..."
    progress.clear()
    out.write("error: x\n")
    progress.close()  # nothing drawn since: no empty line
    assert out.getvalue().split("\r")[-1] == "error: x\n"  # what the terminal shows


def test_the_line_shows_the_last_step_when_the_run_ends():
    out = io.StringIO()
    progress = Progress(4, quiet=False, stream=out)
    run = _FakeRun([DELIVERED, 0, 0, 0])
    progress(run)
    run.world.passengers.state[:] = DELIVERED  # the last steps, between two drawings
    run.t = 900.0
    progress(run)  # within half a second of the last drawing: not drawn
    assert "delivered air 1/4" in out.getvalue().split("\r")[-1]
    progress.close()
    assert out.getvalue().split("\r")[-1].startswith("[####################] delivered air "
                                                     "4/4 | sim 0:15:00")
    assert out.getvalue().endswith("\n")
