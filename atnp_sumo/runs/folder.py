"""A run's output folder: claimed before anything is written, and cleaned only of what a run
wrote.

A run takes an exclusive lock on its folder (the empty file ``.atnp_sumo.lock``, removed when
the run ends); a second run into the same folder is refused while the first holds it. It
refuses a folder that holds a scenario (``scenario.toml``), and one that holds another run's
files unless ``overwrite`` is given: then it removes that run's ``summary.json`` first (so the
folder never looks complete on the way) and then that run's other files.

Which files are a run's is a record, not a listing: the folder's manifest
(:data:`atnp_sumo.files.MANIFEST`), to which every writer appends a name before it creates the
file (:func:`atnp_sumo.files.recording`), SUMO's outputs included. A file that appears in the
folder by any other hand, before or during the run, is never listed in the summary, never
removed and never replaced. A folder from before manifests is read the old way: the files its
summary lists, the names a run writes and their ``replay-`` twins.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import re
from pathlib import Path

from atnp_sumo.config import SCENARIO_FILE
from atnp_sumo.errors import InputError
from atnp_sumo.files import (
    MANIFEST,
    check_output_dir,
    is_manifest,
    manifests,
    read_manifest,
    recording,
)
from atnp_sumo.runs.airrun import SUMMARY
from atnp_sumo.runs.door import DOOR_FILES
from atnp_sumo.sumo.console import CAPTURE_FILE
from atnp_sumo.sumo.names import REPLAY_PREFIX

LOCK_FILE = ".atnp_sumo.lock"
#: every name a run may write into its folder (besides ``<scenario name>.sumocfg``)
RUN_FILES = (
    "air-tripinfo.xml", "air-fcd.xml", "air-fcd-geo.xml", "air-states.csv", "conflicts.csv",
    "passengers.csv", "vertiports.csv", "vertiports.add.xml", "ground.rou.xml",
    "ground-tripinfo.xml",
    "ground-fcd.xml", "ground-persons-fcd.xml", "sumo-messages.log", "comparison.png",
    "background-weights.src.xml", "background-weights.dst.xml", "background.trips.xml",
    "background.rou.xml", "background.rou.alt.xml", "vertiport-events.csv", "air-battery.xml",
    "ground-statistics.xml", CAPTURE_FILE,
    SUMMARY, *DOOR_FILES,
)
# what atomic_open leaves behind when a run is killed mid-write: ".<name>.<random>.tmp"
_TEMPORARY = re.compile(r"^\.(?P<name>[^/]+)\.[A-Za-z0-9_]+\.tmp$")


def _entries_named(directory, names) -> list:
    """The folder's entries under ``names``, and the temporary files of a write to one of
    them (an unreadable folder: none)."""
    try:
        entries = list(os.scandir(directory))
    except OSError:
        return []
    found = []
    for entry in entries:
        temporary = _TEMPORARY.match(entry.name)
        if entry.name in names or (temporary and temporary.group("name") in names):
            found.append(entry)
    return found


def _listed_in_summary(directory: Path) -> set[str]:
    try:
        files = json.loads((directory / SUMMARY).read_text(encoding="utf-8")).get("files", [])
    except (OSError, ValueError, AttributeError):
        return set()
    # only plain names inside this folder: a summary is data, not an instruction to delete
    return {f for f in files if isinstance(f, str) and f == Path(f).name and f not in ("", ".",
                                                                                       "..")}


def _recorded_or_legacy(directory: Path, sumocfg: str | None) -> set[str]:
    """The names of a run's files in ``directory``: its manifest's, or (a folder from before
    manifests) the names a run writes, those its summary lists and their ``replay-`` twins."""
    recorded = read_manifest(directory)
    if recorded is not None:
        return recorded
    names = set(RUN_FILES) | _listed_in_summary(directory)
    if sumocfg:
        names.add(sumocfg)
    # what a replay of the run (or SUMO on the run's .sumocfg) wrote beside it: stale once
    # the run is replaced, and named after the run's own files, never a user's
    return names | {REPLAY_PREFIX + name for name in names}


def run_entries(directory: Path, sumocfg: str | None = None) -> list[os.DirEntry]:
    """The entries of ``directory`` that are a run's files (:func:`_recorded_or_legacy`) and
    the temporary files of an interrupted write of any of them; of any type (a symbolic link
    or a folder under such a name is refused or unlinked, never followed)."""
    names = _recorded_or_legacy(Path(directory), sumocfg)
    return sorted(_entries_named(directory, names), key=lambda e: e.name)


def run_files(directory: Path, sumocfg: str | None = None) -> list[Path]:
    """The regular files among :func:`run_entries`."""
    return [Path(e.path) for e in run_entries(directory, sumocfg)
            if e.is_file(follow_symlinks=False)]


class RunFolder:
    """``with RunFolder(path, overwrite=...) as folder:`` claims ``path`` for one run.

    Inside the block every file the package creates in the folder is recorded in its manifest
    first (:func:`atnp_sumo.files.recording`); :meth:`written` is what the run recorded and
    wrote, :meth:`discard` removes exactly that again (a run that never stepped has nothing
    worth keeping)."""

    def __init__(self, path: str | Path, *, overwrite: bool = False, sumocfg: str | None = None,
                 what: str = "--output-dir"):
        self.path = Path(path)
        self.overwrite = overwrite
        self.sumocfg = sumocfg
        self.what = what
        self.created = False
        self.manifest = None
        self._lock = None
        self._recording = None

    def __enter__(self) -> RunFolder:
        if (self.path / SCENARIO_FILE).exists():
            raise InputError(f"holds a scenario ({SCENARIO_FILE}); a run writes into a folder "
                             "of its own", key=self.what, value=str(self.path))
        self._refuse_earlier_run()  # before writing anything: a refused run leaves no trace
        self.created = not self.path.exists() and not self.path.is_symlink()
        check_output_dir(self.path, self.what)
        lock_path = self.path / LOCK_FILE
        try:
            # never through a link planted under the lock's name
            fd = os.open(lock_path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o644)
        except OSError as exc:
            raise InputError(f"cannot create its lock file ({exc.strerror})", key=self.what,
                             value=str(self.path)) from None
        lock = os.fdopen(fd, "r+")
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            # the file locked must still be the folder's lock file (not one a finishing run
            # just unlinked), or two runs could each hold a lock
            if os.fstat(lock.fileno()).st_ino != os.stat(lock_path).st_ino:
                raise BlockingIOError("lock file replaced")
        except BlockingIOError:
            lock.close()
            raise InputError("another run is writing into this folder", key=self.what,
                             value=str(self.path)) from None
        except OSError as exc:
            lock.close()
            raise InputError(f"cannot lock it ({exc.strerror})", key=self.what,
                             value=str(self.path)) from None
        self._lock = lock
        try:
            self._refuse_earlier_run()  # again, now that no other run can write here
            self._clear()
            self._recording = recording(self.path, fresh=True)
            self.manifest = self._recording.__enter__()
        except BaseException:
            self._release()
            raise
        return self

    def _earlier(self) -> list[os.DirEntry]:
        return [e for e in run_entries(self.path, self.sumocfg)
                if e.name != LOCK_FILE and not is_manifest(e.name)]

    def _refuse_earlier_run(self) -> None:
        earlier = self._earlier()
        folders = [e.name for e in earlier if e.is_dir(follow_symlinks=False)]
        if folders:
            raise InputError(f"holds a folder named like a run's file ({folders[0]}); move it",
                             key=self.what, value=str(self.path))
        if earlier and not self.overwrite:
            names = ", ".join(e.name for e in earlier[:3]) + (", ..." if len(earlier) > 3 else "")
            raise InputError(f"holds the files of an earlier run ({names}); --overwrite "
                             "replaces them", key=self.what, value=str(self.path))
        if read_manifest(self.path) is None:
            return
        # a recorded folder: a file under a run's name that no run recorded is someone else's,
        # and the run would have to replace it
        mine = {e.name for e in earlier}
        names = [*RUN_FILES, *([self.sumocfg] if self.sumocfg else [])]
        strangers = [n for n in names if n not in mine and os.path.lexists(self.path / n)]
        if strangers:
            raise InputError(f"holds {strangers[0]}, which this program did not write there "
                             "and a run would replace; move it", key=self.what,
                             value=str(self.path))

    def _clear(self) -> None:
        earlier = self._earlier()
        (self.path / SUMMARY).unlink(missing_ok=True)  # first: never looks complete meanwhile
        for entry in earlier:
            Path(entry.path).unlink(missing_ok=True)  # a link goes, not what it points to
        for name in manifests(self.path):  # the records of what just went
            (self.path / name).unlink(missing_ok=True)

    def _mine(self) -> list[os.DirEntry]:
        names = self.manifest.names if self.manifest is not None else set()
        return _entries_named(self.path, names)

    def written(self) -> list[str]:
        """The plain files this run recorded and wrote so far (names, sorted; hidden ones
        left out)."""
        return sorted(e.name for e in self._mine()
                      if not e.name.startswith(".") and e.is_file(follow_symlinks=False))

    def remove_unfinished_xml(self) -> None:
        """Remove every XML file of this run that is not one whole document (what a full disk
        or a file-size limit cut short in SUMO's hands: ours close valid on their own)."""
        from atnp_sumo.output.xmlutil import is_well_formed

        for entry in self._mine():
            if (entry.name.endswith(".xml") and entry.is_file(follow_symlinks=False)
                    and not is_well_formed(entry.path)):
                Path(entry.path).unlink(missing_ok=True)

    def discard(self) -> None:
        """Remove what this run wrote (and the folder, if the run made it and it is empty)."""
        for entry in self._mine():
            if not entry.is_dir(follow_symlinks=False):
                Path(entry.path).unlink(missing_ok=True)
        if self._recording is not None:
            self._recording.__exit__(None, None, None)
            self._recording = self.manifest = None
        (self.path / MANIFEST).unlink(missing_ok=True)  # nothing left to record

    def _release(self) -> None:
        if self._recording is not None:
            self._recording.__exit__(None, None, None)
            self._recording = None
        if self._lock is not None:
            # unlinked while still held: a run that opened it meanwhile sees another inode
            with contextlib.suppress(OSError):
                (self.path / LOCK_FILE).unlink()
            self._lock.close()
            self._lock = None
            if self.created:
                with contextlib.suppress(OSError):
                    self.path.rmdir()  # only if empty: the run discarded everything

    def __exit__(self, *exc) -> None:
        self._release()


def fresh_folder(base: Path) -> Path:
    """``base`` if it holds no run's files, else the first of ``base-2``, ``base-3``, ... that
    holds none: the command line's default folder, so that running again loses nothing."""
    candidate, n = Path(base), 1
    while run_entries(candidate):
        n += 1
        candidate = Path(base).with_name(f"{Path(base).name}-{n}")
    return candidate
