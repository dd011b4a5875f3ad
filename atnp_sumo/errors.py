"""The one error type that user-facing commands turn into a one-line message and exit code 2."""

from __future__ import annotations

import argparse
from pathlib import Path


class InputError(Exception):
    """Bad input from the user: a file, a key in it, and the offending value.

    ``str(error)`` is the single line the command line prints, e.g.
    ``scenarios/nyc/scenario.toml: [air] agents = 0: must be >= 1``.
    """

    def __init__(
        self,
        message: str,
        *,
        file: str | Path | None = None,
        key: str | None = None,
        value: object = None,
    ):
        self.message = message
        self.file = None if file is None else str(file)
        self.key = key
        self.value = value
        super().__init__(self.__str__())

    def __str__(self) -> str:
        parts = []
        if self.file is not None:
            parts.append(self.file)
        if self.key is not None:
            parts.append(f"{self.key} = {self.value!r}")
        parts.append(self.message)
        return ": ".join(parts)


class FieldError(ValueError):
    """A field of a record read from a file (a CSV column, an XML attribute) is missing or is
    not a number; ``str(error)`` names the field and value, and the reader adds the file."""


def number_field(record, name: str, *, blank: float | None = None,
                 missing: float | None = None) -> float:
    """``record[name]`` as a float (``record``: a CSV row or an XML element's attributes, or
    the element); an empty field is ``blank`` and an absent one ``missing``, when given.
    Anything else is a :class:`FieldError`, so a reader can tell a bad file from a bug of its
    own."""
    value = record.get(name)
    if value is None and missing is not None:
        return missing
    if value is None:
        raise FieldError(f"missing the {name!r} field or attribute")
    if value == "" and blank is not None:
        return blank
    try:
        return float(value)
    except ValueError:
        raise FieldError(f"{name} = {value!r} is not a number") from None


def text_field(record, name: str) -> str:
    """``record[name]``, which must be there (see :func:`number_field`)."""
    value = record.get(name)
    if value is None:
        raise FieldError(f"missing the {name!r} field or attribute")
    return value


STOPPED_BEFORE_START = "stopped by a signal before the first step: no summary written"


class RunStopped(Exception):  # noqa: N818 - a stop, not an error
    """A signal stopped a run before its first step: no valid summary is possible, so none is
    written (the command line prints this and exits with 130)."""


def read_toml(path: str | Path) -> dict:
    """The TOML file at ``path`` as a dict; a file that is not valid UTF-8 TOML is an
    :class:`InputError` naming it (callers check that the file exists, with their own words)."""
    import tomllib

    path = Path(path)
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"not valid TOML ({exc})", file=path) from None
    except UnicodeDecodeError:
        raise InputError("not a UTF-8 text file", file=path) from None
    except OSError as exc:
        raise InputError(f"cannot read ({exc.strerror})", file=path) from None


class CommandLineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one ``error:`` line and exit 2, like every other bad
    input.

    argparse's own ``error`` prints the whole usage block before the message; a user's script
    that reads the last line of stderr, or a log that greps ``error:``, then sees many lines.
    The usage stays one ``--help`` away.
    """

    def error(self, message: str):
        self.exit(2, f"error: {message} (see {self.prog} --help)\n")
