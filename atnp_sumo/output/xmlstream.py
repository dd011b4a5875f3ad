"""An XML file written as the run goes, well-formed after every flush.

:class:`XmlStreamWriter` starts a file the way sumolib's ``writeHeader`` does (XML declaration,
a comment naming the generator, the root element pointing at SUMO's schema on
``http://sumo.dlr.de/xsd/``), but the comment holds no date or command line, so the same calls
always give the same bytes.

How the file stays well-formed: the closing root tag is on disk from the start. The writer
remembers the byte offset where that tag begins; each flush writes the buffered elements *and* a
fresh closing tag at that offset (one ``write`` system call, overwriting the old tag) and moves
the offset past the new elements. Between flushes the file on disk is therefore always a complete
document, so a run stopped by Ctrl-C, SIGTERM, SIGKILL or a crash leaves a file that parses
and loses at most the elements buffered since the last flush. The file only ever grows, so no
truncation is needed.

Limits, stated plainly. (1) A flush is one ``write`` system call, and a process that dies
*during* that call can leave part of it on disk and the file unterminated. Ctrl-C cannot do
this (Python runs its SIGINT handler after the call returns), nor can SIGTERM once the program
installs a handler for it. A signal whose default action kills the process (SIGKILL, and SIGTERM
without a handler) can: Linux stops a write that spans several memory pages between pages. The
window is the time the kernel spends copying one flush (tens of microseconds for an FCD step of
1,000 taxis); outside it the file is always complete. (2) Without ``fsync=True`` the data is in
the operating system's cache, which survives the death of the process but not of the machine.
(3) A full disk raises ``OSError`` from the flush and can leave a partial write.

Attribute values are escaped (``& < > "``, and tab, newline and carriage return as character
references, which XML would otherwise turn into blanks); the other control characters cannot be
written in XML 1.0 at all and raise ``ValueError``. Floats are written with a fixed number of
decimals (``%.2f`` unless the caller formats them), with ``-0.00`` written as ``0.00``.
"""

from __future__ import annotations

import contextlib
import functools
import os
import re
from collections.abc import Iterable, Mapping
from pathlib import Path

from atnp_sumo.files import open_new_stream, write_error
from atnp_sumo.output.xmlutil import GENERATOR, SCHEMA_URL, XSI, fixed  # noqa: F401 - fixed is ours too

# Characters that XML 1.0 cannot hold, not even as a character reference.
_FORBIDDEN = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\ud800-\udfff\ufffe\uffff]")
_SPECIAL = re.compile('[&<>"\t\n\r]')
_REPLACEMENT = {
    "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;",
    "\t": "&#9;", "\n": "&#10;", "\r": "&#13;",
}
# XML names, restricted to ASCII: every tag and attribute name in SUMO's schemas fits.
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_.:-]*")

_INDENT = "    "


def escape_attr(value: str) -> str:
    """``value`` escaped for use between double quotes in an XML attribute.

    Raises ValueError for characters XML 1.0 cannot represent (NUL and the other C0 controls
    except tab, newline and carriage return; lone surrogates; U+FFFE, U+FFFF).
    """
    bad = _FORBIDDEN.search(value)
    if bad:
        raise ValueError(f"XML cannot hold the character {bad.group()!r} (in {value!r})")
    if _SPECIAL.search(value) is None:
        return value
    return _SPECIAL.sub(lambda m: _REPLACEMENT[m.group()], value)



def format_value(value: object) -> str:
    """The text of an attribute value, before escaping.

    ``str`` is used as given (format numbers yourself when two decimals are not right), ``bool``
    becomes ``true``/``false``, integers (also numpy's) their decimal digits, floats (also
    numpy's) :func:`fixed` with two decimals. Anything else raises TypeError.
    """
    if isinstance(value, str):
        return value
    kind = getattr(getattr(value, "dtype", None), "kind", "")  # numpy scalars, without numpy
    if isinstance(value, bool) or kind == "b":
        return "true" if value else "false"
    if isinstance(value, int) or kind in ("i", "u"):
        return str(int(value))
    if isinstance(value, float) or kind == "f":
        return fixed(value)
    raise TypeError(f"cannot write a {type(value).__name__} as an XML attribute: {value!r}")


@functools.lru_cache(maxsize=256)
def check_name(name: str) -> str:
    """``name`` if it is a valid (ASCII) XML tag or attribute name, else ValueError."""
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise ValueError(f"not a valid XML name: {name!r}")
    return name


def attrs_text(attrs: Mapping[str, object] | None) -> str:
    """``' name="value"'`` for each attribute, in the mapping's order, escaped."""
    if not attrs:
        return ""
    return "".join(
        f' {check_name(k)}="{escape_attr(format_value(v))}"' for k, v in attrs.items()
    )


def element_text(tag: str, attrs: Mapping[str, object] | None = None,
                 children: Iterable = (), depth: int = 1) -> str:
    """One element as SUMO indents it (4 blanks per level), ending in a newline.

    ``children`` holds ``(tag, attrs)`` or ``(tag, attrs, children)`` tuples, nested as deep as
    needed; an element without children is written as an empty tag (``<taxi .../>``).
    """
    pad = _INDENT * depth
    head = f"{pad}<{check_name(tag)}{attrs_text(attrs)}"
    inner = "".join(element_text(*child, depth=depth + 1) if len(child) == 3
                    else element_text(child[0], child[1], depth=depth + 1)
                    for child in children)
    if not inner:
        return head + "/>\n"
    return f"{head}>\n{inner}{pad}</{tag}>\n"


class XmlStreamWriter:
    """A SUMO-style XML file that is a complete document after every flush.

    ``schema`` is the XSD's file name on SUMO's schema site (``"tripinfo_file.xsd"``,
    ``"fcd_file.xsd"``); ``root_attrs`` further attributes of the root element;
    ``header_comment`` the text of the comment after the XML declaration (default
    ``generated by atnp_sumo <version>``). ``flush_every`` flushes after that many appended
    elements (``0``: only when :meth:`flush` is called); ``fsync`` also forces each flush to the
    disk. Use as a context manager, or call :meth:`close` (safe to call twice).
    """

    def __init__(
        self,
        path: str | Path,
        root_tag: str,
        *,
        schema: str,
        root_attrs: Mapping[str, object] | None = None,
        header_comment: str | None = None,
        flush_every: int = 1,
        fsync: bool = False,
    ):
        if flush_every < 0:
            raise ValueError(f"flush_every must be >= 0, got {flush_every}")
        comment = f"generated by {GENERATOR}" if header_comment is None else header_comment
        if "--" in comment or comment.endswith("-") or _FORBIDDEN.search(comment):
            raise ValueError(f"cannot write this text into an XML comment: {comment!r}")
        self.path = Path(path)
        self.root_tag = check_name(root_tag)
        self.flush_every = int(flush_every)
        self.fsync = bool(fsync)
        self._closing = f"</{root_tag}>\n".encode()
        self._pending: list[str] = []
        self._unsynced = False
        head = (
            '<?xml version="1.0" encoding="UTF-8"?>\n\n'
            f"<!-- {comment} -->\n\n"
            f"<{root_tag}{attrs_text(root_attrs)} xmlns:xsi=\"{XSI}\" "
            f'xsi:noNamespaceSchemaLocation="{SCHEMA_URL}{escape_attr(schema)}">\n'
        ).encode()
        self._fd: int | None = open_new_stream(self.path)
        self._offset = 0  # where the closing root tag starts
        try:
            self._write_at_tail(head)
            self._sync()
        except BaseException:
            self._close_fd()
            raise

    # -- appending -------------------------------------------------------------------------------

    def write_element(self, tag: str, attrs: Mapping[str, object] | None = None,
                      children: Iterable = ()) -> None:
        """Append one child of the root (see :func:`element_text` for ``children``)."""
        self.write_raw(element_text(tag, attrs, children))

    def write_raw(self, text: str) -> None:
        """Append text that is already well-formed, escaped and indented (one or more elements,
        ending in a newline) and count it as one element for ``flush_every``. For writers that
        format many elements at once (FCD time steps)."""
        self._check_open()
        self._pending.append(text)
        if self.flush_every and len(self._pending) >= self.flush_every:
            self.flush()

    # -- flushing and closing ------------------------------------------------------------------

    def flush(self) -> None:
        """Write the buffered elements and a new closing tag over the old one (one system call)."""
        self._check_open()
        if self._pending:
            self._write_at_tail("".join(self._pending).encode(), clear_pending=True)
        self._sync()

    def close(self) -> None:
        """Flush and close; calling it again does nothing."""
        if self._fd is None:
            return
        try:
            self.flush()
        finally:
            self._close_fd()

    @property
    def closed(self) -> bool:
        return self._fd is None

    def __enter__(self) -> XmlStreamWriter:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    # -- internals -------------------------------------------------------------------------------

    def _write_at_tail(self, data: bytes, clear_pending: bool = False) -> None:
        """Write ``data`` and the closing tag where the closing tag begins, then move past data.

        The offset (and the buffer, with ``clear_pending``) change only after the write, in
        consecutive assignments with no call between them: an exception out of the write (e.g.
        KeyboardInterrupt) leaves both as they were, so a later flush writes the same bytes to
        the same place, and never writes an element twice.
        """
        blob = memoryview(data + self._closing)
        fd = self._fd
        try:
            os.lseek(fd, self._offset, os.SEEK_SET)
            while blob:
                written = os.write(fd, blob)
                blob = blob[written:]
        except OSError as exc:  # disk full, file too large: back to the last whole document
            with contextlib.suppress(OSError):
                os.ftruncate(fd, self._offset)
                os.pwrite(fd, self._closing, self._offset)
            raise write_error(self.path, exc) from None
        self._offset += len(data)
        if clear_pending:
            self._pending = []
        self._unsynced = True

    def _sync(self) -> None:
        if self.fsync and self._unsynced:
            try:
                os.fsync(self._fd)
            except OSError as exc:
                raise write_error(self.path, exc) from None
        self._unsynced = False

    def _check_open(self) -> None:
        if self._fd is None:
            raise ValueError(f"{self.path}: the writer is closed")

    def _close_fd(self) -> None:
        fd, self._fd = self._fd, None
        if fd is not None:
            os.close(fd)


class StreamingFile:
    """Base of the typed writers (tripinfo, FCD): they own one :class:`XmlStreamWriter` as
    ``self._xml`` and share its path, flushing, closing and context-manager behaviour."""

    _xml: XmlStreamWriter

    @property
    def path(self) -> Path:
        return self._xml.path

    def flush(self) -> None:
        self._xml.flush()

    def close(self) -> None:
        self._xml.close()

    @property
    def closed(self) -> bool:
        return self._xml.closed

    def __enter__(self):
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()
