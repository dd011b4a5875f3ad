"""The conflict log: one CSV line per conflict event, appended and flushed as the run goes.

``conflicts.csv`` has the header ``time_s,kind,agent_a,agent_b,distance_m,level,x_m,y_m,lon,lat``
and one line per event: the time [s] and kind (``los``, ``nmac``) of the event, the two agents'
ids, their separation [m], the flight level (index), where it happened in network coordinates
[m] and in longitude/latitude [deg]. Numbers have fixed decimals (two; six for lon/lat) so the
same events give the same bytes; a position or distance that is unknown (NaN) is an empty field.
Text fields are quoted as RFC 4180 says when they hold a comma, a quote or a line break.

Each :meth:`ConflictLog.write_events` call writes whole lines with one ``write`` system call,
so the file is a valid CSV after every call, however the run ends.
"""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from atnp_sumo.files import open_new_stream, write_error
from atnp_sumo.output.xmlstream import fixed

FILE_NAME = "conflicts.csv"
HEADER = ("time_s", "kind", "agent_a", "agent_b", "distance_m", "level", "x_m", "y_m", "lon",
          "lat")


class LineLog:
    """A CSV file written in whole lines: truncated and given ``header`` when opened, then
    appended with one ``write`` system call per :meth:`_write`, so it is a valid CSV after
    every call however the run ends. ``fsync=True`` forces every call's lines to the disk.
    Use as a context manager or call :meth:`close` (safe to call twice)."""

    def __init__(self, path: str | Path, header: Sequence[str], *, fsync: bool = False):
        self.path = Path(path)
        self.fsync = bool(fsync)
        self._fd: int | None = open_new_stream(self.path, append=True)
        self._size = 0  # the bytes of whole lines written
        try:
            self._write(",".join(header) + "\n")
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        fd, self._fd = self._fd, None
        if fd is not None:
            os.close(fd)

    @property
    def closed(self) -> bool:
        return self._fd is None

    def __enter__(self):
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def _write(self, text: str) -> None:
        if self._fd is None:
            raise ValueError(f"{self.path}: the log is closed")
        data = text.encode()
        blob = memoryview(data)
        try:
            while blob:
                blob = blob[os.write(self._fd, blob):]
            if self.fsync:
                os.fsync(self._fd)
        except OSError as exc:  # disk full, file too large: whole lines only
            with contextlib.suppress(OSError):
                os.ftruncate(self._fd, self._size)
            raise write_error(self.path, exc) from None
        self._size += len(data)


class ConflictLog(LineLog):
    """``conflicts.csv`` (or any ``path``), truncated and given its header when opened.

    ``fsync=True`` forces every call's lines to the disk. Use as a context manager or call
    :meth:`close` (safe to call twice).
    """

    def __init__(self, path: str | Path, *, fsync: bool = False):
        super().__init__(path, HEADER, fsync=fsync)

    def write_events(
        self,
        kind: str | Sequence[str],
        time,
        a_ids: Sequence,
        b_ids: Sequence,
        dist,
        level,
        x,
        y,
        lon=None,
        lat=None,
    ) -> int:
        """Append one line per event and return how many were written.

        ``a_ids, b_ids, dist`` [m], ``x, y`` [m] and ``lon, lat`` [deg] are arrays over the
        events; ``kind``, ``time`` [s] and ``level`` (int) are one value for all events or one
        per event. ``lon``/``lat`` may be None (empty fields). Nothing is written for zero events.
        """
        a_ids, b_ids = list(a_ids), list(b_ids)
        n = len(a_ids)
        if len(b_ids) != n:
            raise ValueError(f"b_ids has {len(b_ids)} entries, expected {n} like a_ids")
        if n == 0:
            return 0
        kinds = _per_event(kind, n, "kind")
        times = _floats(time, n, "time")
        levels = np.broadcast_to(np.asarray(level), (n,))
        if not np.issubdtype(levels.dtype, np.integer):
            raise ValueError(f"level must hold integers, got dtype {levels.dtype}")
        # Whole columns at a time: this log can take 10^5 events in a dense run.
        columns = [
            _fixed_column(times, 2),
            _text_column(kinds),
            _text_column(a_ids),
            _text_column(b_ids),
            _fixed_column(_floats(dist, n, "dist"), 2),
            [str(v) for v in levels.tolist()],
            _fixed_column(_floats(x, n, "x"), 2),
            _fixed_column(_floats(y, n, "y"), 2),
            _fixed_column(_floats(lon, n, "lon"), 6),
            _fixed_column(_floats(lat, n, "lat"), 6),
        ]
        if any(t == "" for t in columns[0]):
            raise ValueError("time must be finite")
        self._write("".join(",".join(row) + "\n" for row in zip(*columns, strict=True)))
        return n


def _per_event(value, n: int, name: str) -> list:
    if isinstance(value, str):
        return [value] * n
    values = list(value)
    if len(values) != n:
        raise ValueError(f"{name} has {len(values)} entries, expected 1 or {n}")
    return values


def _floats(value, n: int, name: str) -> list[float]:
    if value is None:
        return [math.nan] * n
    a = np.asarray(value, dtype=np.float64)
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,):
        raise ValueError(f"{name} has shape {a.shape}, expected ({n},)")
    return a.tolist()


def _fixed_column(values: list[float], digits: int) -> list[str]:
    """``_fixed`` over a column, the same text, with one %-format per value (fast)."""
    a = np.asarray(values, dtype=np.float64)
    finite = np.isfinite(a)
    template = f"%.{digits}f"
    out = [template % v for v in np.where(finite, a, 0.0).tolist()]
    # Only values in (-10^-digits, 0] can print as "-0.00..": give them fixed()'s "0.00".
    for i in np.flatnonzero(~finite | ((a <= 0.0) & (a > -(10.0 ** -digits)))).tolist():
        out[i] = _fixed(float(a[i]), digits)
    return out


def _text_column(values) -> list[str]:
    cache: dict = {}
    out = []
    for v in values:
        text = cache.get(v)
        if text is None:
            text = cache[v] = _text(v)
        out.append(text)
    return out


def _fixed(value: float, digits: int) -> str:
    return fixed(value, digits) if math.isfinite(value) else ""


def _text(value) -> str:
    text = str(value)
    if any(c in text for c in ',"\n\r'):
        return '"' + text.replace('"', '""') + '"'
    return text


def read_conflict_log(path: str | Path) -> dict[str, np.ndarray]:
    """The events of a ``conflicts.csv``: arrays ``time_s``, ``kind``, ``x_m``, ``y_m`` in the
    file's order (a missing position is NaN). Raises ValueError naming the line that is not
    one of ours."""
    import csv

    path = Path(path)
    with open(path, newline="", encoding="utf-8") as handle:
        rows = list(csv.reader(handle))
    if not rows or tuple(rows[0]) != HEADER:
        raise ValueError(f"{path}: not a conflict log (its header is not {','.join(HEADER)})")
    time, kind, x, y = [], [], [], []
    for line, row in enumerate(rows[1:], start=2):
        try:
            time.append(float(row[0]))
            kind.append(row[1])
            x.append(float(row[6]) if row[6] else math.nan)
            y.append(float(row[7]) if row[7] else math.nan)
        except (ValueError, IndexError):
            raise ValueError(f"{path}: line {line} is not an event: {','.join(row)[:80]!r}"
                             ) from None
    return {"time_s": np.asarray(time, dtype=np.float64), "kind": np.asarray(kind, dtype=object),
            "x_m": np.asarray(x, dtype=np.float64), "y_m": np.asarray(y, dtype=np.float64)}
