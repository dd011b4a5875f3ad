"""Files this package writes: atomically, so that a reader never sees half of one.

Core module: imports nothing from the rest of the package.
"""

from __future__ import annotations

import contextlib
import gzip
import io
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import TextIO

from atnp_sumo.errors import InputError


@contextlib.contextmanager
def atomic_open(path: str | Path) -> Iterator[TextIO]:
    """Open ``path`` for writing text (UTF-8) so it appears complete or not at all.

    Writes to a temporary file in the same folder and renames it over ``path`` when the block
    ends without an exception; on an exception the temporary file is removed and ``path`` is left
    as it was. A name ending in ``.gz`` is gzip-compressed, with no time stamp in the gzip header
    so that the bytes depend on the content only.
    """
    path = Path(path)
    if path.is_dir():
        raise InputError("is a folder, not a file", file=path)
    try:
        fd, tmp_name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:
        raise InputError(f"cannot write ({exc.strerror})", file=path) from None
    tmp = Path(tmp_name)
    try:
        with os.fdopen(fd, "wb") as raw:
            if path.name.endswith(".gz"):
                with gzip.GzipFile(filename="", mode="wb", fileobj=raw, mtime=0) as packed, \
                        io.TextIOWrapper(packed, encoding="utf-8", newline="\n") as text:
                    yield text
            else:
                with io.TextIOWrapper(raw, encoding="utf-8", newline="\n") as text:
                    yield text
        # mkstemp makes the file readable by its owner only; give it the usual permissions.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (see :func:`atomic_open`)."""
    with atomic_open(path) as out:
        out.write(text)


def check_output_dir(path: str | Path, what: str = "--output-dir") -> Path:
    """Create the folder ``path`` if needed and check that it is writable (``what`` names the
    flag or key it came from, for the error line)."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create ({exc.strerror})", key=what, value=str(path)) from None
    if not os.access(path, os.W_OK):
        raise InputError("not writable", key=what, value=str(path))
    return path
