"""Files this package writes: atomically, so that a reader never sees half of one, and only
where it owns them.

Core module: imports nothing from the rest of the package.

**One way to write a file.** :func:`atomic_file` gives a fresh temporary path beside the target
(``mkstemp``: never through a link planted there) to whoever writes it (our own text, a figure,
an encoder), then renames it over the target with the usual permissions (``0o666`` less the
umask); on an error the temporary file goes and the target stays as it was.
:func:`atomic_open` and :func:`atomic_write_text` are that for text, :func:`open_new_stream`
the same rules for the files a run appends to as it goes.

**Ownership.** A folder a command writes into may keep a manifest (:data:`MANIFEST`): one name
per line, appended *before* the file of that name is created. While a command records into a
folder (:func:`recording`), a writer may replace a file there only if the manifest names it;
any other existing file, of whatever type and whoever put it there (before or during the
command), is refused with one line, and a new file is created exclusively. The manifest is
what ``--overwrite`` and the clean-up of a stopped run remove, and nothing else.
"""

from __future__ import annotations

import contextlib
import errno
import gzip
import io
import os
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TextIO

from atnp_sumo.errors import InputError

#: the hidden file in a folder naming the files the program wrote there, one a line
MANIFEST = ".atnp_sumo.manifest"
#: the most of a manifest read (a run writes a few dozen names)
MAX_MANIFEST_BYTES = 1 << 20


class WriteError(InputError, OSError):
    """The machine refused a write (disk full, file too large, I/O error, permission): one line
    naming the file, like bad input."""


def write_error(path: str | Path, exc: OSError) -> WriteError:
    return WriteError(f"cannot write ({exc.strerror or exc})", file=exc.filename or path)


def manifest_name(kind: str = "run") -> str:
    """The manifest file of one kind of writer: a run's, or a replay's, plot's or report's
    (each command keeps its own record, so that one never changes another's)."""
    return MANIFEST if kind == "run" else f".atnp_sumo.{kind}.manifest"


class Manifest:
    """The names the program (one ``kind`` of command) wrote in ``directory``, appended as
    each is created (so a command killed at any moment leaves the record of what it made)."""

    def __init__(self, directory: str | Path, *, fresh: bool = False, kind: str = "run"):
        self.directory = Path(directory)
        self.fresh = fresh
        self.file = manifest_name(kind)
        self.names: set[str] = set() if fresh else (
            _read_names(self.directory / self.file) or set())
        self._fd: int | None = None  # opened at the first name: a folder left empty stays so
        self._closed = False

    def __contains__(self, name: str) -> bool:
        return name in self.names

    def _open(self) -> int:
        path = self.directory / self.file
        flags = os.O_WRONLY | os.O_CREAT | os.O_APPEND | os.O_NOFOLLOW | os.O_CLOEXEC
        try:
            return os.open(path, flags | (os.O_TRUNC if self.fresh else 0), 0o666)
        except OSError as exc:
            raise InputError(f"cannot keep the record of its files ({exc.strerror})",
                             file=path) from None

    def record(self, name: str) -> None:
        if name in self.names:
            return
        if self._closed:
            raise ValueError(f"{self.directory}: the manifest is closed")
        if self._fd is None:
            self._fd = self._open()
        line = memoryview((name + "\n").encode())
        try:
            while line:
                line = line[os.write(self._fd, line):]
        except OSError as exc:
            raise write_error(self.directory / self.file, exc) from None
        self.names.add(name)

    def close(self) -> None:
        self._closed = True
        fd, self._fd = self._fd, None
        if fd is not None:
            os.close(fd)


def _read_names(path: Path) -> set[str] | None:
    try:  # never through a link planted under the manifest's name
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
        with os.fdopen(fd, "rb") as handle:
            text = handle.read(MAX_MANIFEST_BYTES).decode("utf-8", errors="replace")
    except FileNotFoundError:
        return None
    except OSError:
        return set()
    return {n for n in text.split("\n")
            if n and n == os.path.basename(n) and n not in (".", "..")
            and not is_manifest(n)}


def is_manifest(name: str) -> bool:
    return name.startswith(".atnp_sumo") and name.endswith(".manifest")


def manifests(directory: str | Path) -> list[str]:
    """The manifest files in ``directory`` (a run's, a replay's, ...)."""
    try:
        return sorted(e.name for e in os.scandir(directory) if is_manifest(e.name))
    except OSError:
        return []


def read_manifest(directory: str | Path) -> set[str] | None:
    """The plain names the folder's manifests record (every command's), or None when it has
    none (a folder from before manifests, or never written by this program). A manifest is
    data: only names of files directly inside the folder count."""
    found = None
    for name in manifests(directory):
        names = _read_names(Path(directory) / name)
        if names is not None:
            found = (found or set()) | names
    return found


#: the folders being recorded into now, by their real path
_ACTIVE: dict[str, Manifest] = {}


@contextlib.contextmanager
def recording(directory: str | Path, *, fresh: bool = False, adopt: Sequence[str] = (),
              kind: str = "run") -> Iterator[Manifest]:
    """While the block runs, every file this package creates in ``directory`` is recorded in
    its manifest first, and no file it did not record there is replaced. ``fresh`` starts a
    new record (the folder's earlier files are gone: ``--overwrite``). ``adopt``: in a folder
    that has no manifest yet (written before manifests), the files under these names, the ones
    the program writes there, count as its own. Nested blocks on one folder share the outer
    one's manifest. ``kind`` names the command (:func:`manifest_name`)."""
    key = os.path.realpath(directory)
    if key in _ACTIVE:
        yield _ACTIVE[key]
        return
    legacy = not fresh and read_manifest(directory) is None
    manifest = Manifest(directory, fresh=fresh, kind=kind)
    if legacy:
        for name in adopt:
            if os.path.isfile(Path(directory) / name) and not os.path.islink(
                    Path(directory) / name):
                manifest.record(name)
    _ACTIVE[key] = manifest
    try:
        yield manifest
    finally:
        _ACTIVE.pop(key, None)
        manifest.close()


def manifest_for(path: str | Path) -> Manifest | None:
    """The manifest recording the folder of ``path`` now, if any."""
    return _ACTIVE.get(os.path.realpath(Path(path).parent))


def claim(path: str | Path) -> bool:
    """Call before creating ``path``. Returns whether an existing file there may be replaced
    (the program wrote it, or its folder keeps no record: a user's own target); else the file
    must be created exclusively, and its name is now recorded. Raises InputError when a file
    the program did not write is in the way."""
    path = Path(path)
    manifest = manifest_for(path)
    if manifest is None:
        return True
    if path.name in manifest:
        return True
    if os.path.lexists(path):
        raise InputError("already exists and was not written by this program; it is left as "
                         "it is: move it or choose another name", file=path)
    manifest.record(path.name)
    return False


def _file_mode() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def publish(tmp: Path, path: Path, replace: bool) -> None:
    """Rename the finished ``tmp`` to ``path``: over it if ``replace`` (:func:`claim`), else
    only if nothing appeared there meanwhile."""
    os.chmod(tmp, _file_mode())  # mkstemp makes it readable by its owner only
    if replace:
        os.replace(tmp, path)
        return
    try:
        os.link(tmp, path)  # never over a file that appeared meanwhile
    except FileExistsError:
        raise InputError("appeared while it was being written and was not written by this "
                         "program; it is left as it is", file=path) from None
    except OSError as exc:
        if exc.errno not in (errno.EPERM, errno.EOPNOTSUPP, errno.EXDEV, errno.EMLINK):
            raise
        if os.path.lexists(path):  # a file system without hard links: check, then rename
            raise InputError("appeared while it was being written and was not written by "
                             "this program; it is left as it is", file=path) from None
        os.replace(tmp, path)
        return
    tmp.unlink()


@contextlib.contextmanager
def atomic_file(path: str | Path) -> Iterator[Path]:
    """A fresh temporary path beside ``path`` for the block to write (by any means); renamed
    to ``path`` when the block ends without an exception (see the module docstring). The
    machine refusing a write raises :class:`WriteError`."""
    path = Path(path)
    if path.is_dir():
        raise InputError("is a folder, not a file", file=path)
    replace = claim(path)
    try:
        fd, tmp_name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:
        raise InputError(f"cannot write ({exc.strerror})", file=path) from None
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        publish(tmp, path, replace)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise write_error(path, exc) from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


@contextlib.contextmanager
def atomic_open(path: str | Path) -> Iterator[TextIO]:
    """Open ``path`` for writing text (UTF-8) so it appears complete or not at all
    (:func:`atomic_file`). A name ending in ``.gz`` is gzip-compressed, with no time stamp in
    the gzip header so that the bytes depend on the content only."""
    path = Path(path)
    with atomic_file(path) as tmp, open(tmp, "wb") as raw:
        if path.name.endswith(".gz"):
            with gzip.GzipFile(filename="", mode="wb", fileobj=raw, mtime=0) as packed, \
                    io.TextIOWrapper(packed, encoding="utf-8", newline="\n") as text:
                yield text
        else:
            with io.TextIOWrapper(raw, encoding="utf-8", newline="\n") as text:
                yield text


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (see :func:`atomic_open`)."""
    with atomic_open(path) as out:
        out.write(text)


def open_new_stream(path: str | Path, *, append: bool = False) -> int:
    """A file descriptor to write ``path`` from its start, under the ownership rules: an
    existing file is truncated only if the program wrote it, never followed through a link;
    a new one is created exclusively."""
    path = Path(path)
    replace = claim(path)
    flags = os.O_WRONLY | os.O_CREAT | os.O_NOFOLLOW
    flags |= getattr(os, "O_BINARY", 0) | getattr(os, "O_CLOEXEC", 0)
    flags |= os.O_APPEND if append else 0
    flags |= os.O_TRUNC if replace else os.O_EXCL
    try:
        return os.open(path, flags, 0o666)
    except FileExistsError:
        raise InputError("appeared before it was written and was not written by this "
                         "program; it is left as it is", file=path) from None
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise InputError("is a symbolic link; it is not written through", file=path) from None
        raise write_error(path, exc) from None


def check_folder_argument(text: str | None, what: str = "--output-dir") -> None:
    """A folder named on a command line: ``~`` the shell did not expand (it was quoted), or
    a name starting with ``-`` (it reads as an option to the next program), is refused with
    one line; ``./~`` and ``./-name`` say the literal name is meant."""
    if text is None:
        return
    if text.startswith("~"):
        raise InputError("starts with '~', which the shell did not expand (was it quoted?): "
                         "give the home folder's path, or ./~ for a folder named '~'",
                         key=what, value=text)
    if text.startswith("-"):
        raise InputError("starts with '-', which other programs would read as an option: "
                         "write ./" + text + " for a folder of that name", key=what,
                         value=text)


def check_output_dir(path: str | Path, what: str = "--output-dir") -> Path:
    """Create the folder ``path`` if needed and check that it is writable (``what`` names the
    flag or key it came from, for the error line). A dangling symbolic link is refused by
    name (creating the folder it points to would write somewhere the user did not say)."""
    path = Path(path)
    if path.is_symlink() and not path.exists():
        raise InputError("is a symbolic link to nothing (a folder it names does not exist)",
                         key=what, value=str(path))
    if path.exists() and not path.is_dir():
        raise InputError("is not a folder", key=what, value=str(path))
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create ({exc.strerror})", key=what, value=str(path)) from None
    if not os.access(path, os.W_OK):
        raise InputError("not writable", key=what, value=str(path))
    return path
