"""What SUMO prints while libsumo steps it, handed to the caller instead of the terminal.

libsumo runs SUMO inside this process, and SUMO writes its warnings straight to the process's
stderr (file descriptor 2), wherever the cursor is: in the middle of a progress line drawn
with ``\\r``. No SUMO option sends them elsewhere and keeps them (``--log`` copies them to a
file and still prints them; ``--no-warnings`` drops them from the log too). So while SUMO
steps, descriptor 2 points at an unlinked temporary file (nothing is left behind), and what
SUMO wrote there is passed, whole lines at a time, to a ``sink`` (the status line's
``message``), which prints it on lines of its own. Python's own ``sys.stderr`` is flushed
first, so nothing of ours is caught.
"""

from __future__ import annotations

import os
import sys
import tempfile
from collections.abc import Callable

STDERR_FD = 2


class ConsoleCapture:
    """Descriptor 2 redirected between :meth:`begin` and :meth:`end`; :meth:`release` puts
    everything back (safe to call twice) and hands over what is left."""

    def __init__(self, sink: Callable[[str], None]):
        self.sink = sink
        self._file = tempfile.TemporaryFile()  # noqa: SIM115 (open until release)
        self._saved = os.dup(STDERR_FD)  # the terminal (or whatever stderr was)
        self._read = 0  # bytes of the file handed over
        self._partial = b""  # a line not ended yet
        self._active = False

    def begin(self) -> None:
        sys.stderr.flush()
        os.dup2(self._file.fileno(), STDERR_FD)
        self._active = True

    def end(self) -> None:
        if self._active:
            os.dup2(self._saved, STDERR_FD)
            self._active = False
        self._hand_over(whole_lines=True)

    def _hand_over(self, *, whole_lines: bool) -> None:
        size = os.fstat(self._file.fileno()).st_size
        if size > self._read:
            data = os.pread(self._file.fileno(), size - self._read, self._read)
            self._read = size
            self._partial += data
        if not self._partial:
            return
        cut = self._partial.rfind(b"\n") + 1 if whole_lines else len(self._partial)
        if cut:
            text, self._partial = self._partial[:cut], self._partial[cut:]
            self.sink(text.decode("utf-8", errors="replace"))

    def release(self) -> None:
        if self._saved < 0:
            return
        self.end()
        self._hand_over(whole_lines=False)
        os.close(self._saved)
        self._saved = -1
        self._file.close()
