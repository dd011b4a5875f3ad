"""A run's output folder: claimed before anything is written, and cleaned only of what a run
writes.

A run takes an exclusive lock on its folder (the empty file ``.atnp_sumo.lock``, removed when
the run ends); a second run into the same folder is refused while the first holds it. It
refuses a folder that holds a scenario (``scenario.toml``), and one that holds another run's
files unless ``overwrite`` is given: then it removes that run's ``summary.json`` first (so the
folder never looks complete on the way) and then that run's other files, by name: the files its
summary lists and the names a run writes. Nothing else in the folder is touched.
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
from atnp_sumo.files import check_output_dir

LOCK_FILE = ".atnp_sumo.lock"
SUMMARY = "summary.json"
#: every name a run may write into its folder (besides ``<scenario name>.sumocfg``)
RUN_FILES = (
    "air-tripinfo.xml", "air-fcd.xml", "air-fcd-geo.xml", "conflicts.csv", "passengers.csv",
    "vertiports.csv", "vertiports.add.xml", "ground.rou.xml", "ground-tripinfo.xml",
    "ground-fcd.xml", "ground-persons-fcd.xml", "sumo-messages.log", "comparison.png",
    "background-weights.src.xml", "background-weights.dst.xml", "background.trips.xml",
    "background.rou.xml", "background.rou.alt.xml", SUMMARY,
)
# what atomic_open leaves behind when a run is killed mid-write: ".<name>.<random>.tmp"
_TEMPORARY = re.compile(r"^\.(?P<name>[^/]+)\.[A-Za-z0-9_]+\.tmp$")


def _listed_in_summary(directory: Path) -> set[str]:
    try:
        files = json.loads((directory / SUMMARY).read_text(encoding="utf-8")).get("files", [])
    except (OSError, ValueError, AttributeError):
        return set()
    # only plain names inside this folder: a summary is data, not an instruction to delete
    return {f for f in files if isinstance(f, str) and f == Path(f).name and f not in ("", ".",
                                                                                       "..")}


def run_files(directory: Path, sumocfg: str | None = None) -> list[Path]:
    """The files of a run in ``directory``: known names, the files its summary lists, and
    the temporary files of an interrupted write of any of them. Only regular files."""
    names = set(RUN_FILES) | _listed_in_summary(directory)
    if sumocfg:
        names.add(sumocfg)
    found = []
    try:
        entries = list(os.scandir(directory))
    except OSError:
        return []
    for entry in entries:
        temporary = _TEMPORARY.match(entry.name)
        ours = entry.name in names or (temporary and temporary.group("name") in names)
        if ours and entry.is_file(follow_symlinks=False):
            found.append(Path(entry.path))
    return sorted(found)


class RunFolder:
    """``with RunFolder(path, overwrite=...) as folder:`` claims ``path`` for one run."""

    def __init__(self, path: str | Path, *, overwrite: bool = False, sumocfg: str | None = None,
                 what: str = "--output-dir"):
        self.path = Path(path)
        self.overwrite = overwrite
        self.sumocfg = sumocfg
        self.what = what
        self._lock = None

    def __enter__(self) -> RunFolder:
        if (self.path / SCENARIO_FILE).exists():
            raise InputError(f"holds a scenario ({SCENARIO_FILE}); a run writes into a folder "
                             "of its own", key=self.what, value=str(self.path))
        self._refuse_earlier_run()  # before writing anything: a refused run leaves no trace
        check_output_dir(self.path, self.what)
        lock_path = self.path / LOCK_FILE
        lock = open(lock_path, "a")  # noqa: SIM115 (held until __exit__)
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            # the file locked must still be the folder's lock file (not one a finishing run
            # just unlinked), or two runs could each hold a lock
            if os.fstat(lock.fileno()).st_ino != os.stat(lock_path).st_ino:
                raise OSError("lock file replaced")
        except OSError:
            lock.close()
            raise InputError("another run is writing into this folder", key=self.what,
                             value=str(self.path)) from None
        self._lock = lock
        try:
            self._refuse_earlier_run()  # again, now that no other run can write here
            self._clear()
        except BaseException:
            self._release()
            raise
        return self

    def _earlier_files(self) -> list[Path]:
        return [p for p in run_files(self.path, self.sumocfg) if p.name != LOCK_FILE]

    def _refuse_earlier_run(self) -> None:
        earlier = self._earlier_files()
        if earlier and not self.overwrite:
            names = ", ".join(p.name for p in earlier[:3]) + (", ..." if len(earlier) > 3 else "")
            raise InputError(f"holds the files of an earlier run ({names}); --overwrite "
                             "replaces them", key=self.what, value=str(self.path))

    def _clear(self) -> None:
        earlier = self._earlier_files()
        summary = self.path / SUMMARY
        summary.unlink(missing_ok=True)  # first: the folder must never look complete
        for path in earlier:
            path.unlink(missing_ok=True)

    def _release(self) -> None:
        if self._lock is not None:
            # unlinked while still held: a run that opened it meanwhile sees another inode
            with contextlib.suppress(OSError):
                (self.path / LOCK_FILE).unlink()
            self._lock.close()
            self._lock = None

    def __exit__(self, *exc) -> None:
        self._release()


def fresh_folder(base: Path) -> Path:
    """``base`` if it holds no run's files, else the first of ``base-2``, ``base-3``, ... that
    holds none: the command line's default folder, so that running again loses nothing."""
    candidate, n = Path(base), 1
    while run_files(candidate):
        n += 1
        candidate = Path(base).with_name(f"{Path(base).name}-{n}")
    return candidate
