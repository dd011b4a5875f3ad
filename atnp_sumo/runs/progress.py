"""The status line a run or a replay draws on stderr, and the messages printed around it.

One line, redrawn in place (``\\r``) at most twice a second. Anything else that must reach the
terminal meanwhile (SUMO's warnings, which libsumo writes to this process's stderr) goes
through :meth:`StatusLine.message`: the line is cleared, the message printed on lines of its
own, and the line drawn again below it.
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np

from atnp_sumo.air.world import CANCELLED, DELIVERED

BAR_WIDTH = 20
REDRAW_S = 0.5


def clock(seconds: float) -> str:
    """``H:MM:SS``."""
    seconds = max(float(seconds), 0.0)
    return f"{int(seconds // 3600):d}:{int(seconds % 3600 // 60):02d}:{int(seconds % 60):02d}"


def eta_text(wall_s: float, sim_s: float, cap_s: float, done_share: float) -> str:
    """`` | ETA 0:01:23`` (wall time left), from the share of the demand delivered once a
    twentieth of it is, and never later than the time cap at the pace so far; before either
    says anything useful, the cap's bound alone (``ETA <= 0:12:00``)."""
    if wall_s <= 0 or sim_s <= 0:
        return ""
    pace = sim_s / wall_s  # simulated seconds per wall second
    by_cap = max(cap_s - sim_s, 0.0) / pace if math.isfinite(cap_s) else math.inf
    if done_share >= 1.0:
        return ""
    if done_share >= 0.05:
        by_demand = wall_s * (1.0 - done_share) / done_share
        return f" | ETA {clock(min(by_demand, by_cap))}"
    return f" | ETA <= {clock(by_cap)}" if math.isfinite(by_cap) else ""


def bar(share: float) -> str:
    filled = int(BAR_WIDTH * min(max(share, 0.0), 1.0))
    return f"[{'#' * filled}{'.' * (BAR_WIDTH - filled)}]"


class StatusLine:
    """One line on ``stream`` (default stderr) redrawn in place; nothing at all when
    ``quiet``, but messages still printed."""

    def __init__(self, quiet: bool, stream=None):
        self.quiet = quiet
        self.stream = stream
        self.text = ""  # the line as last drawn ("" = none is on screen)
        self._origin = None  # (wall, simulated) time of the first drawing

    @property
    def _out(self):
        return self.stream if self.stream is not None else sys.stderr

    def pace_text(self, now: float, t: float, end_s: float, share: float) -> str:
        """`` | 95x real time | ETA 0:01:23``, timed from the first drawing (SUMO loading its
        network before the first step is no part of the pace); nothing on the first."""
        if self._origin is None:
            self._origin = (now, t)
            return ""
        wall, sim = now - self._origin[0], t - self._origin[1]
        if wall <= 0 or sim <= 0:
            return ""
        left = eta_text(wall, sim, end_s - self._origin[1], share)
        return f" | {sim / wall:,.0f}x real time" + left

    def draw(self, text: str) -> None:
        if self.quiet:
            return
        pad = " " * max(len(self.text) - len(text), 0)  # a shorter line wipes the longer one
        self._out.write(f"\r{text}{pad}")
        self._out.flush()
        self.text = text

    def message(self, text: str) -> None:
        """``text`` (one or more lines) on lines of its own, the status line drawn again
        after it."""
        if not text:
            return
        out = self._out
        if self.text:
            out.write("\r" + " " * len(self.text) + "\r")
        out.write(text if text.endswith("\n") else text + "\n")
        if self.text:
            out.write(self.text)
        out.flush()

    def clear(self) -> None:
        """The line wiped, the cursor at its start (an error line takes its place)."""
        if self.text:
            self._out.write("\r" + " " * len(self.text) + "\r")
            self._out.flush()
            self.text = ""

    def close(self) -> None:
        """The cursor on a fresh line after the last drawing."""
        if self.text:
            self._out.write("\n")
            self._out.flush()
            self.text = ""


class Progress(StatusLine):
    """A run's status line: deliveries, the simulated clock, the pace and the time left.

    ``ground``: what counts SUMO's deliveries (a GroundWatch). ``door``: a door-to-door
    run's DoorSide; then the line counts the travellers at their destination door and the car
    and taxi alternatives SUMO is done with, and the bar fills only when SUMO is done with
    every one of them (the air legs end long before the last ground ride)."""

    def __init__(self, total: int, quiet: bool, *, air: bool = True, ground=None, door=None,
                 stream=None):
        super().__init__(quiet, stream)
        self.total = total
        self.air = air
        self.ground = ground
        self.door = door
        self.last = -math.inf
        self.drew_done = False
        self._run = None  # the run last seen: drawn once more as it ends

    def close(self) -> None:
        """The line as the run ended (the last step may have come between two drawings),
        then a fresh line."""
        if self._run is not None and self.text:
            self.last = -math.inf
            self(self._run)
        super().close()

    def __call__(self, run) -> None:
        if self.quiet:
            return
        self._run = run
        now = time.perf_counter()
        # a finished air run is drawn at once, then again only twice a second: door-to-door
        # runs go on stepping SUMO one second at a time for the travellers still on the ground
        final = run.done and not self.drew_done
        if now - self.last < REDRAW_S and not final:
            return
        self.drew_done = self.drew_done or run.done
        self.last = now
        counts, share = self.counts(run)
        watch = self.door if self.door is not None else self.ground
        t = run.t if watch is None else max(run.t, watch.now)
        self.draw(f"{bar(share)} " + ", ".join(counts) + f" | sim {clock(t)}"
                  + self.pace_text(now, t, run.cap_s, share) + " ")

    def counts(self, run) -> tuple[list[str], float]:
        """The line's counts and the share of the work done (the bar)."""
        state = run.world.passengers.state
        delivered_air = int(np.count_nonzero(state == DELIVERED))
        if self.door is not None:
            door = self.door
            ended = door.egress_done + int(np.count_nonzero(state == CANCELLED))
            alternatives_done = door.alternatives_total - door.alternatives_left
            share = ((ended + alternatives_done)
                     / max(self.total + door.alternatives_total, 1))
            return ([f"air legs {delivered_air}/{self.total}",
                     f"door to door {door.delivered}/{self.total}",
                     f"car and taxi {alternatives_done}/{door.alternatives_total}"], share)
        counts = []
        if self.air:
            counts.append(("air", delivered_air))
        if self.ground is not None:
            counts.append(("ground", self.ground.delivered))
        least = min(n for _, n in counts)
        return ([f"delivered {mode} {n}/{self.total}" if i == 0 else f"{mode} {n}/{self.total}"
                 for i, (mode, n) in enumerate(counts)], least / max(self.total, 1))


class ReplayProgress(StatusLine):
    """A replay's status line: the simulated clock against the replay's end, the pace and
    the time left (SUMO's clock is all a replay has to go by). Called ``(t, end_s)`` after
    every step, and with ``t = 0`` before SUMO loads the run (which can take a while)."""

    def __init__(self, quiet: bool, stream=None):
        super().__init__(quiet, stream)
        self.last = -math.inf

    def __call__(self, t: float, end_s: float) -> None:
        if self.quiet:
            return
        now = time.perf_counter()
        if t <= 0:
            # on a terminal only, where an error line wipes it (clear); in a file or a pipe it
            # would stay, and a refusal by SUMO would no longer be one line
            if self._out.isatty():
                self.draw(f"{bar(0.0)} loading the run into SUMO ...")
            return
        if now - self.last < REDRAW_S and t < end_s:
            return
        self.last = now
        share = t / end_s if end_s > 0 else 1.0
        self.draw(f"{bar(share)} replayed {clock(t)} of {clock(end_s)}"
                  + self.pace_text(now, t, end_s, share) + " ")
