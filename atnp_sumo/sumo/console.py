"""What SUMO prints while libsumo steps it, handed to the caller instead of the terminal.

libsumo runs SUMO inside this process, and SUMO writes its warnings straight to the process's
stderr (file descriptor 2), wherever the cursor is: in the middle of a progress line drawn
with ``\\r``. No SUMO option sends them elsewhere and keeps them (``--log`` copies them to a
file and still prints them; ``--no-warnings`` drops them from the log too). So while SUMO
runs, descriptor 2 points at a capture file, and what SUMO wrote there is passed, whole lines
at a time, to a ``sink`` (the status line's ``message``), which prints it on lines of its own.
Python's own ``sys.stderr`` is flushed first, so nothing of ours is caught.

The capture file is a named one in the run folder when a ``path`` is given
(:data:`CAPTURE_FILE`), removed by :meth:`ConsoleCapture.release` only once all of it was
handed to the sink: when the process dies in the middle of a step (libsumo aborts, a
segfault, an ``exit()``), SUMO's last words stay on disk there, since SUMO writes to it
unbuffered. Without a path it is an unlinked temporary file (nothing is left behind).

Under the command line's ``--quiet`` (``hide_sumo_warnings``) the sink is
:func:`without_warnings` of the terminal and the capture file is kept (``keep``): SUMO's
warnings stay in ``sumo-console.log`` alone, its errors still print. That is libsumo only: with
``--gui`` or ``sumo.interface = "traci"`` SUMO is a process of its own, nothing is captured,
and SUMO's own output reaches the terminal.

The sink is the terminal, so a failure to write there (stderr a closed pipe) must not end a
run: an ``OSError`` (or a closed file's ``ValueError``) from it stops the forwarding, and the
capture file is then kept.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

from atnp_sumo.files import claim

STDERR_FD = 2
#: the capture file's name in a run folder: there while SUMO runs, after a crash, and after a
#: run that hid SUMO's warnings (``keep``) when SUMO wrote anything
CAPTURE_FILE = "sumo-console.log"


class ConsoleCapture:
    """Descriptor 2 redirected between :meth:`begin` and :meth:`end`; :meth:`release` puts
    everything back (safe to call twice) and hands over what is left."""

    def __init__(self, sink: Callable[[str], None], path: Path | None = None, *,
                 keep: bool = False):
        self.sink = sink
        self.path = Path(path) if path is not None else None
        self.keep = keep  # the named file stays after release when SUMO wrote anything to it
        if self.path is not None:  # open until release
            # recorded in the folder's manifest first: never over a file of someone else's
            replaceable = claim(self.path)
            flags = (os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC
                     | (os.O_TRUNC if replaceable else os.O_EXCL))
            self._file = os.fdopen(os.open(self.path, flags, 0o666), "r+b")
        else:
            self._file = tempfile.TemporaryFile()  # noqa: SIM115
        self._saved = os.dup(STDERR_FD)  # the terminal (or whatever stderr was)
        self._read = 0  # bytes of the file handed over
        self._partial = b""  # a line not ended yet
        self._active = False
        self.sink_failed = False  # the sink raised OSError: the rest stays in the file

    def begin(self) -> None:
        sys.stderr.flush()
        # first: an interruption right after the dup2 still finds the redirection to undo
        self._active = True
        os.dup2(self._file.fileno(), STDERR_FD)

    def _restore(self) -> None:
        if self._saved >= 0:
            os.dup2(self._saved, STDERR_FD)
        self._active = False

    def end(self) -> None:
        """Descriptor 2 restored (always, first), then the whole lines handed over."""
        if self._active:
            self._restore()
        self._hand_over(whole_lines=True)

    def _hand_over(self, *, whole_lines: bool) -> None:
        size = os.fstat(self._file.fileno()).st_size
        if size > self._read:
            data = os.pread(self._file.fileno(), size - self._read, self._read)
            self._read = size
            self._partial += data
        if not self._partial or self.sink_failed:
            return
        cut = self._partial.rfind(b"\n") + 1 if whole_lines else len(self._partial)
        if cut:
            text, self._partial = self._partial[:cut], self._partial[cut:]
            try:
                self.sink(text.decode("utf-8", errors="replace"))
            except (OSError, ValueError):  # the terminal gone (a closed pipe), not SUMO: go on
                self.sink_failed = True

    def release(self) -> None:
        """fd 2 back, what is left handed over, the capture file closed (and removed once
        all it holds reached the sink). Each step runs whatever the one before raised."""
        if self._saved < 0:
            return
        try:
            self._restore()
            self._hand_over(whole_lines=False)
        finally:
            os.close(self._saved)
            self._saved = -1
            self._file.close()
        kept = self.keep and self._read > 0
        if self.path is not None and not self.sink_failed and not self._partial and not kept:
            with contextlib.suppress(OSError):
                self.path.unlink()


def without_warnings(sink: Callable[[str], None]) -> Callable[[str], None]:
    """``sink`` handed SUMO's text without its warnings (the lines starting ``Warning:``);
    errors and anything else still reach it."""

    def forward(text: str) -> None:
        rest = "".join(line for line in text.splitlines(keepends=True)
                       if not line.startswith("Warning:"))
        if rest:
            sink(rest)

    return forward
