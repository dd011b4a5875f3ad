"""Writing ``.sumocfg`` files that SUMO's own schema accepts.

A SUMO configuration groups its options into sections (``input``, ``time``, ``output``, ...).
Which option belongs to which section is read from SUMO's ``sumoConfiguration`` schema, so any
option SUMO knows can be given, and a misspelt one is refused before SUMO runs.
"""

from __future__ import annotations

import functools
import math
import numbers
import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path

from atnp_sumo.errors import InputError
from atnp_sumo.files import atomic_write_text, claim
from atnp_sumo.output.xmlutil import attr, header
from atnp_sumo.sumo.binaries import xsd_dir

_XSD = "{http://www.w3.org/2001/XMLSchema}"
_OWN_ARGUMENTS = {"net-file", "additional-files", "begin", "end", "step-length"}


@functools.cache
def option_sections() -> dict[str, str]:
    """Every option of ``sumo`` that a configuration file may set, mapped to its section."""
    tree = ET.parse(xsd_dir() / "types" / "sumoConfigurationType.xsd")
    types = {t.get("name"): t for t in tree.getroot().iter(f"{_XSD}complexType")}
    sections = {}
    for section in types["sumoConfigurationType"].iter(f"{_XSD}element"):
        for option in types[section.get("type")].iter(f"{_XSD}element"):
            sections[option.get("name")] = section.get("name")
    return sections


#: file options sumo reads, not writes
_INPUT_FILES = frozenset({
    "net-file", "route-files", "additional-files", "weight-files", "load-state",
    "fcd-output.filter-edges.input-file", "device.ssm.filter-edges.input-file",
    "pedestrian.jupedsim.wkt", "pedestrian.jupedsim.py", "astar.all-distances",
    "astar.landmark-distances", "phemlight-path", "device.fcd-replay.files",
    "gui-settings-file", "edgedata-files", "alternative-net-file", "selection-file",
    "configuration-file",
})


@functools.cache
def output_file_options() -> frozenset[str]:
    """Every option of ``sumo`` naming a file (or, ``save-state.prefix``, the start of the
    names of files) that sumo writes: the schema's file options but the inputs, and the
    devices' output files its schema types as plain strings (``device.ssm.file``, ...)."""
    tree = ET.parse(xsd_dir() / "types" / "sumoConfigurationType.xsd")
    names = set()
    for option in tree.getroot().iter(f"{_XSD}element"):
        name, kind = option.get("name") or "", option.get("type") or ""
        if (kind == "fileOptionType" and name not in _INPUT_FILES) or (
                name.startswith("device.") and name.endswith(".file")):
            names.add(name)
    return frozenset(names)


def _relative(file: str | Path, folder: Path) -> str:
    """``file`` as SUMO reads it from a configuration in ``folder`` (relative, '/'-separated)."""
    file = Path(file)
    if not file.is_absolute():
        file = Path.cwd() / file
    return Path(os.path.relpath(file, folder.resolve())).as_posix()


def _value(option: str, value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        if not math.isfinite(value):
            raise InputError("must be finite", key=option, value=value)
        return repr(float(value))
    if isinstance(value, str | os.PathLike):
        return str(value)
    if isinstance(value, Sequence):
        return ",".join(_value(option, v) for v in value)
    raise InputError("not a value a SUMO option takes", key=option, value=value)


def write_sumocfg(path: str | Path, *, net_file: str | Path,
                  additional_files: Sequence[str | Path] = (), begin: float = 0,
                  end: float | None = None, step_length: float = 1.0,
                  extra: Mapping[str, object] | None = None,
                  absolute_net: bool = False) -> None:
    """Write a SUMO configuration to ``path`` atomically.

    File paths are written relative to the configuration's folder, the way SUMO resolves them;
    ``absolute_net`` writes the network's absolute path instead, and so the path of every
    additional file outside the folder (a run's folder: the same bytes wherever the folder is,
    and it still loads when moved).
    ``begin``, ``end`` and ``step_length`` are seconds (``end=None``: run until no traffic is
    left). ``extra`` maps further option names (as on SUMO's command line, without ``--``) to
    values: booleans, numbers, strings, or sequences (written comma-separated). Paths in
    ``extra`` are written as given. Raises InputError for an option SUMO does not know.
    """
    path = Path(path)
    folder = path.parent
    if not (math.isfinite(step_length) and step_length > 0):
        raise InputError("must be > 0", key="step-length", value=step_length)
    options: dict[str, str] = {
        "net-file": (Path(net_file).resolve().as_posix() if absolute_net
                     else _relative(net_file, folder)),
        "begin": _value("begin", float(begin)),
        "step-length": _value("step-length", float(step_length)),
    }
    if additional_files:
        # with absolute_net, a file outside the folder (a user's own) by its absolute path too
        def named(f) -> str:
            relative = _relative(f, folder)
            outside = relative.startswith("../")
            return Path(f).resolve().as_posix() if absolute_net and outside else relative

        options["additional-files"] = ",".join(named(f) for f in additional_files)
    if end is not None:
        if end < begin:
            raise InputError(f"must be >= begin ({begin})", key="end", value=end)
        options["end"] = _value("end", float(end))
    sections = option_sections()
    for option, value in (extra or {}).items():
        if option not in sections:
            raise InputError("not an option of sumo", key=option, value=value)
        if option in _OWN_ARGUMENTS:
            raise InputError("set by its own argument of write_sumocfg", key=option, value=value)
        options[option] = _value(option, value)

    grouped: dict[str, list[str]] = {}
    for option, value in options.items():
        grouped.setdefault(sections[option], []).append(
            f"        <{option} value={attr(value)}/>\n")
    parts = [header("sumoConfiguration", "sumoConfiguration.xsd")]
    for section, lines in grouped.items():
        parts += [f"    <{section}>\n", *lines, f"    </{section}>\n"]
    parts.append("</sumoConfiguration>\n")
    atomic_write_text(path, "".join(parts))


#: options the co-simulation sets itself: a user's value would break it (its clock, its
#: network and demand, its connection, the seconds our readers expect in SUMO's outputs) or
#: silently replace one of our outputs (the run writes without a prefix, its .sumocfg with
#: ``replay-``)
COSIM_OPTIONS = frozenset({
    "human-readable-time", "output-prefix",
    "configuration-file", "net-file", "route-files", "additional-files", "begin", "end",
    "step-length", "seed", "random", "remote-port", "num-clients", "save-configuration",
    "tripinfo-output", "tripinfo-output.write-unfinished", "fcd-output", "person-fcd-output",
    "statistic-output", "log", "message-log", "error-log", "no-warnings", "quit-on-end",
    "start", "device.taxi.dispatch-algorithm", "device.taxi.dispatch-period",
    "device.taxi.idle-algorithm",
})
_SHORT = {"c": "configuration-file", "n": "net-file", "r": "route-files",
          "a": "additional-files", "b": "begin", "e": "end", "l": "log", "s": "route-steps"}


def user_sumo_options(entries: Sequence[str], *, origin: str | Path, ours: Mapping[str, str],
                      protected_files: Sequence[str], fixed: frozenset[str] = COSIM_OPTIONS,
                      what: str = "the co-simulation") -> dict[str, str]:
    """``["summary-output=sumo-summary.xml", ...]`` (``[sumo] options``, ``--sumo-option``)
    as SUMO options for the run's configuration, after the checks: ``KEY=VALUE`` with a
    leading ``--`` allowed, an option SUMO knows, not one the co-simulation sets itself
    (``fixed``, by default :data:`COSIM_OPTIONS`, or any it has set for this run: ``ours``),
    and no value naming one of the run's own files (``protected_files``). Raises InputError
    naming the entry; ``what`` names who sets the fixed options, in that message."""
    known = option_sections()
    protected = set(protected_files)
    out: dict[str, str] = {}
    for entry in entries:
        key, sep, value = entry.partition("=")
        key = _SHORT.get(key.lstrip("-"), key.lstrip("-"))
        if not sep or not key:
            raise InputError("expected KEY=VALUE (a SUMO option and its value)", file=origin,
                             key="sumo.options", value=entry)
        if key not in known:
            raise InputError("not an option of sumo (see sumo --help)", file=origin,
                             key=f"sumo.options {key}", value=value)
        if key in fixed or key in ours:
            raise InputError(f"set by {what} itself; it cannot be changed",
                             file=origin, key=f"sumo.options {key}", value=value)
        parts = [v.strip() for v in value.split(",") if v.strip()]
        named = {Path(v).name for v in parts}
        if named & protected:
            raise InputError(f"would overwrite the run's own {sorted(named & protected)[0]}",
                             file=origin, key=f"sumo.options {key}", value=value)
        if key in output_file_options() and fixed is COSIM_OPTIONS:
            outside = [v for v in parts if v != Path(v).name or v in (".", "..")
                       or v.startswith(".")]
            if outside:  # SUMO writes it relative to the run folder: it must stay inside
                raise InputError("an output of the run must be a plain file name in the run "
                                 f"folder, not {outside[0]!r}", file=origin,
                                 key=f"sumo.options {key}", value=value)
        if key in out:
            raise InputError("given twice", file=origin, key=f"sumo.options {key}",
                             value=value)
        out[key] = value
    return out


def claim_sumo_outputs(options: Mapping[str, object], folder: Path) -> None:
    """Record in ``folder``'s manifest, before SUMO starts, every file the SUMO ``options``
    make it write there (:func:`atnp_sumo.files.claim`): a file the program did not write
    under such a name is refused, never replaced."""
    outputs = output_file_options()
    for key, value in options.items():
        if key not in outputs or key == "save-state.prefix":
            continue
        for part in (p.strip() for p in str(value).split(",")):
            if part:
                claim(folder / part if not Path(part).is_absolute() else Path(part))
