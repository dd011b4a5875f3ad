"""The run summary as JSON, written atomically and byte-for-byte reproducibly.

:func:`write_summary_json` converts the data first (so an unserialisable value fails before
anything is written), then writes a temporary file in the target folder and renames it over the
target (:func:`atnp_sumo.files.atomic_open`): readers see the old file or the new one, never
half of either, and a failure leaves the old file as it was.

Determinism: keys sorted, two-blank indent, a final newline; floats rounded to ``digits``
decimals (default 6) and written by Python's shortest round-trip ``repr``; ``-0.0`` written as
``0.0``; NaN and infinities as ``null`` (JSON has neither). numpy scalars and arrays become plain
numbers and lists, tuples lists; ``Path`` becomes its string. Keys must be strings or integers
(integers become strings, as JSON requires).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path, PurePath

from atnp_sumo.files import atomic_open

DEFAULT_DIGITS = 6


def write_summary_json(path: str | Path, data: Mapping, *, digits: int = DEFAULT_DIGITS) -> dict:
    """Write ``data`` to ``path`` as JSON, atomically (see the module docstring); returns what
    was written, as plain JSON values.

    Raises TypeError for values JSON cannot hold (and leaves ``path`` untouched).
    """
    clean = to_json_value(data, digits)
    text = json.dumps(clean, sort_keys=True, indent=2, allow_nan=False, ensure_ascii=False)
    with atomic_open(path) as out:
        out.write(text + "\n")
    return clean


def to_json_value(value, digits: int = DEFAULT_DIGITS):
    """``value`` as plain JSON types, floats rounded (see the module docstring)."""
    if value is None or isinstance(value, bool | str):
        return value
    kind = getattr(getattr(value, "dtype", None), "kind", "")
    if hasattr(value, "tolist") and kind:  # numpy scalar or array
        return to_json_value(value.tolist(), digits)
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            return None
        return round(value, digits) + 0.0
    if isinstance(value, Mapping):
        out = {}
        for key, item in value.items():
            if isinstance(key, bool) or not isinstance(key, str | int):
                raise TypeError(f"JSON keys must be strings or integers, got {key!r}")
            name = str(key)
            if name in out:
                raise ValueError(f"key {key!r} is given twice (as an integer and as a string)")
            out[name] = to_json_value(item, digits)
        return out
    if isinstance(value, list | tuple):
        return [to_json_value(item, digits) for item in value]
    if isinstance(value, PurePath):
        return str(value)
    raise TypeError(f"cannot write a {type(value).__name__} to JSON: {value!r}")
