"""The Python API: a run from a script or a notebook, made the way the command line makes it.

::

    from atnp_sumo import load_scenario, run

    result = run(load_scenario("scenarios/nyc"), overrides={"air.agents": 5}, sumo=False)
    result.summary["air"]["passengers_delivered"]   # the dict of summary.json
    result.passengers                               # one row per passenger
    result.files["air-tripinfo.xml"]                # the written files, by name

``python -m atnp_sumo.run`` calls :func:`run` too, so there is one way a run happens. Bad input
raises :class:`~atnp_sumo.errors.InputError` (whose text is the command line's one-line error),
a SUMO failure :class:`~atnp_sumo.sumo.binaries.SumoError`. See ``docs/api.md``.
"""

from __future__ import annotations

import contextlib
import tempfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from atnp_sumo.config import Scenario
from atnp_sumo.config import load_scenario as _load_scenario
from atnp_sumo.errors import InputError, RunStopped
from atnp_sumo.maps.vertiport_map import VertiportTable

__all__ = ["RunResult", "RunStopped", "load_scenario", "run"]


def load_scenario(directory: str | Path) -> Scenario:
    """The scenario in ``directory`` (a folder holding ``scenario.toml``), checked against the
    schema of ``docs/scenario.md``."""
    return _load_scenario(directory)


@dataclass
class RunResult:
    """What a run left: its summary, its per-passenger table and the paths of its files."""

    summary: dict
    output_dir: Path
    files: dict[str, Path]
    passenger_arrays: dict[str, np.ndarray] = field(repr=False)
    #: the run's vertiport map (ids, network x/y, lon/lat, arrival rates)
    vertiports: VertiportTable = field(repr=False)
    #: the warnings the command line prints (disconnected roads, SUMO's warnings)
    notes: list[str] = field(default_factory=list)
    #: the run wrote into a temporary folder of its own (``output_dir=None``)
    temporary: bool = False

    def __enter__(self) -> RunResult:
        return self

    def __exit__(self, *exc) -> None:
        if self.temporary:
            self.cleanup()

    def cleanup(self) -> bool:
        """Remove the files the run wrote and its folder, if the run made the folder itself
        (``output_dir=None``); True when the folder is gone. Anything else found there is left
        where it is, with the folder. ``with run(scenario) as result:`` calls it on the way
        out."""
        if not self.temporary:
            return False
        from atnp_sumo.files import manifests

        # the run's files, then its record of them (the manifests: the program's own too)
        for name in [*self.summary.get("files", []), *manifests(self.output_dir)]:
            path = self.output_dir / name
            if path.is_file() and not path.is_symlink():
                path.unlink()
        for folder in sorted((p for p in self.output_dir.rglob("*") if p.is_dir()),
                             key=lambda p: len(p.parts), reverse=True):
            with contextlib.suppress(OSError):
                folder.rmdir()  # only when empty
        try:
            self.output_dir.rmdir()
        except OSError:
            return False
        return True

    @property
    def interrupted(self) -> bool:
        return bool(self.summary["interrupted"])

    @property
    def passengers(self):
        """One row per passenger of the schedule (the columns of ``passengers.csv``): a pandas
        DataFrame when pandas is installed, else :attr:`passenger_arrays`."""
        try:
            import pandas
        except ImportError:
            return self.passenger_arrays
        return pandas.DataFrame(self.passenger_arrays)

    def table(self) -> str:
        """The results table the command line prints."""
        from atnp_sumo.runs.summary import results_table

        return results_table(self.summary)


def check_controllers(scenario: Scenario, flags: Mapping[str, bool] | None = None) -> None:
    """Every phase names a known controller; ``flags[phase]`` says the name came from the
    command line (the error then names the flag, not the file)."""
    from atnp_sumo.control.registry import PHASES

    for phase, table in PHASES.items():
        name = scenario[f"control.{phase}"]
        if name not in table:
            from_cli = bool((flags or {}).get(phase))
            raise InputError(
                f"unknown {phase.replace('_', ' ')} controller (expected one of "
                f"{', '.join(table)})", file=None if from_cli else scenario.source,
                key="--" + phase.replace("_", "-") if from_cli else f"control.{phase}",
                value=name)


def run(scenario: Scenario | str | Path, overrides: Mapping[str, Any] | None = None,
        sumo: bool = True, output_dir: str | Path | None = None, *, gui: bool = False,
        quiet: bool = True, notify: Callable[[str], None] | None = None,
        overwrite: bool = False, output_flag: str = "output_dir",
        hide_sumo_warnings: bool = False) -> RunResult:
    """Run ``scenario`` (a :class:`Scenario` or its folder) and return what it left.

    ``overrides`` sets scenario keys by their dotted names (``{"air.agents": 5}``), checked
    like the file. ``sumo=True`` co-simulates with SUMO (ground taxis included, as the
    scenario's ``mode`` says); ``sumo=False`` steps the air model alone, without SUMO, in mode
    ``air``. ``output_dir=None`` writes into a new temporary folder (``result.output_dir``, also
    in ``result.notes``): use the result as a context manager (``with run(s) as result:``), or
    call ``result.cleanup()``, to remove it when done.
    ``quiet=False`` draws the progress line on stderr; ``notify`` receives each warning as it
    happens (they are in ``result.notes`` too). ``hide_sumo_warnings=True`` (what the command
    line's ``--quiet`` sets) keeps SUMO's own warnings off stderr and in the run folder's
    ``sumo-console.log`` instead (kept when SUMO wrote anything; libsumo only: sumo-gui's or a
    TraCI SUMO's console is its own); SUMO's errors still print. Ctrl-C stops the run after
    the current step: the result then says ``interrupted`` (before the first step,
    :class:`RunStopped` is raised and no summary written). ``output_flag`` is what errors call
    the output folder (the command line says ``--output-dir``).
    """
    from atnp_sumo.lifetime import StopRequest
    from atnp_sumo.runs.folder import RunFolder
    from atnp_sumo.runs.pipeline import execute, prepare
    from atnp_sumo.runs.recorder import passenger_columns
    from atnp_sumo.runs.resources import check_memory

    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    if overrides:
        scenario = scenario.with_overrides(dict(overrides), origin="overrides")
    check_controllers(scenario)
    if not scenario["sumo.enabled"]:
        if scenario["mode"] != "air":
            raise InputError(f"needs mode = \"air\" (mode is {scenario['mode']!r}): the "
                             "ground side is SUMO's", file=scenario.source, key="sumo.enabled",
                             value=False)
        sumo = False
    check_memory(scenario, sumo=sumo)
    notes: list[str] = []

    def note(line: str) -> None:
        notes.append(line)
        if notify is not None:
            notify(line)

    from atnp_sumo.numpy_pin import numpy_dispatch_warning

    dispatch = numpy_dispatch_warning()
    if dispatch:
        note(dispatch)

    with StopRequest().installed() as stop:
        prepared = prepare(scenario, sumo=sumo, gui=gui)  # bad input stops here: no files
        temporary = output_dir is None
        if temporary:
            output_dir = tempfile.mkdtemp(prefix=f"atnp_sumo-{scenario.name}-")
            note(f"writing to the temporary folder {output_dir} (result.cleanup() or "
                 f"'with run(...) as result:' removes it)")
        out = Path(output_dir)
        with RunFolder(out, overwrite=overwrite, sumocfg=f"{scenario.name}.sumocfg",
                       what=output_flag) as folder:
            done = execute(prepared, folder, quiet=quiet, notify=note, stop=stop,
                           hide_sumo_warnings=hide_sumo_warnings)
    files = {name: out / name for name in done.summary["files"] if (out / name).is_file()}
    return RunResult(done.summary, out, files, passenger_columns(done.air_run), done.table,
                     notes, temporary)
