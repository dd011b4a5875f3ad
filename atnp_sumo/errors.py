"""The one error type that user-facing commands turn into a one-line message and exit code 2."""

from __future__ import annotations

import argparse
import re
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


def os_error_line(exc: OSError, path: str | Path | None = None) -> str:
    """The one line for an error of the machine (disk full, file too large, I/O error,
    permission) that reached a command: the file and the system's words, no traceback."""
    if isinstance(exc, InputError):
        return str(exc)
    where = exc.filename or path
    what = exc.strerror or str(exc) or type(exc).__name__
    return f"{where}: {what}" if where else what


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


#: the largest TOML file read (scenarios and sweeps are a few kB)
MAX_TOML_BYTES = 16 * 2**20


def read_toml(path: str | Path) -> dict:
    """The TOML file at ``path`` as a dict; a file that is not valid UTF-8 TOML is an
    :class:`InputError` naming it (callers check that the file exists, with their own words)."""
    import tomllib

    path = Path(path)
    try:
        if not path.is_file():  # never open a FIFO (it would block) or a device
            raise InputError("not a regular file", file=path)
        if path.stat().st_size > MAX_TOML_BYTES:  # before it is read into memory
            raise InputError(f"larger than {MAX_TOML_BYTES // 2**20} MB: not a settings file",
                             file=path)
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

    def format_help(self) -> str:
        # The descriptions are the modules' docstrings, written for Sphinx: show them as text.
        return plain_text(super().format_help())


_ROLE = re.compile(r":(?:mod|func|class|meth|attr|data|obj|exc|ref):`~?([^`<]*?)(?:\s*<[^>]*>)?`")


def plain_text(text: str) -> str:
    """reST markup as plain text: ``:mod:`a.b``` -> ``a.b``, double backticks -> nothing."""
    text = _ROLE.sub(lambda m: m.group(1), text)
    return text.replace("``", "")
