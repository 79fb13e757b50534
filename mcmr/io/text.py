"""The text of motion files, streamed: decoded, split into numbered lines, bounded.

Every reader of a text motion format (BVH, ASF, AMC) takes its lines from :class:`TextLines`, so
a file is never held in memory whole, or split into all its lines, before it is checked: a
parser rejects a file at its first bad line, having read at most a chunk beyond it, and holds
only what it has parsed (docs/robustness.md, "Hostile files").

Conventions, written once here:

- Encoding: UTF-8 (a byte-order mark dropped); UTF-16 when the file starts with its byte-order
  mark; a byte that is not UTF-8 is read as Latin-1 (so a Latin-1 file reads as Latin-1); NUL
  bytes in the first 4 KiB without a UTF-16 mark are an error that says so.
- Lines: split as :meth:`str.splitlines` splits (CRLF, LF, CR and the other Unicode line
  boundaries), numbered from 1; blank lines (and, with ``comment``, comments) are skipped but
  counted. A line longer than :data:`MAX_LINE_CHARS` is an error naming it.
- Quoting: parsers quote a bad line through :meth:`TextLines.show`: at most
  :data:`QUOTE_CHARS` characters, or nothing when the reader was told not to (a file outside
  the data directory, e.g. reached through a symlink: its content does not belong in messages,
  ``status.json`` or reports).
"""

from __future__ import annotations

import codecs
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import BinaryIO

from mcmr.core.errors import FileFormatError

CHUNK_BYTES = 1 << 18
"""Bytes read (and characters split) at a time: the most a parser reads past a bad line."""
MAX_LINE_CHARS = 1 << 22
"""Longest line, characters (4 Mi: a BVH frame row of 1000 joints x 6 channels is about 100 K)."""
MAX_NAME_CHARS = 100
"""Longest joint or bone name a file may give (names are quoted in messages)."""
QUOTE_CHARS = 40
"""Most characters of a file's line an error message quotes."""
_SNIFF = 4096
# Characters str.splitlines breaks at; a whitespace-only chunk is counted, not split.
_BREAKS = ("\n", "\r", "\x0b", "\x0c", "\x1c", "\x1d", "\x1e", "\x85", "\u2028", "\u2029")


def _latin1_fallback(err: UnicodeError) -> tuple[str, int]:
    if not isinstance(err, UnicodeDecodeError):
        raise err
    return err.object[err.start : err.end].decode("latin-1"), err.end


codecs.register_error("mcmr-latin1", _latin1_fallback)


def _decoded_chunks(
    f: BinaryIO, where: str, cap: int, error: type[FileFormatError], too_big
) -> Iterator[str]:
    """Decoded text of the binary file ``f``, chunk by chunk; ``too_big(n)`` is raised once more
    than ``cap`` bytes have been read (a file that grew after its size was checked)."""
    head = f.read(_SNIFF)
    if head.startswith((b"\xff\xfe", b"\xfe\xff")):
        dec = codecs.getincrementaldecoder("utf-16")(errors="strict")
    elif b"\x00" in head:
        raise error(
            where, None,
            "holds NUL bytes: not a text file, or UTF-16/UTF-32 text without a byte-order mark "
            "(save it as UTF-8)",
        )  # fmt: skip
    else:
        dec = codecs.getincrementaldecoder("utf-8-sig")(errors="mcmr-latin1")
    n, raw = 0, head
    while True:
        n += len(raw)
        if n > cap:
            raise too_big(n)
        final = len(raw) == 0
        try:
            text = dec.decode(raw, final=final)
        except UnicodeDecodeError:
            raise error(
                where, None, "starts with a UTF-16 byte-order mark but is not UTF-16 text"
            ) from None
        if text:
            yield text
        if final:
            return
        raw = f.read(CHUNK_BYTES)


class TextLines:
    """The non-blank lines of a text, read lazily: ``peek()``/``next()`` give ``(line number,
    stripped line)``. Build one with :func:`open_text` (a file) or :meth:`from_string`.

    Args:
        chunks: the text in pieces (any split; a line may span pieces).
        where: the file, for messages.
        error: the FileFormatError type raised (BvhError, AsfAmcError).
        comment: text after this marker is dropped from every line (ASF/AMC ``#``).
        quote: whether :meth:`show` may quote the file's lines.
    """

    def __init__(
        self,
        chunks: Iterable[str],
        where: str,
        error: type[FileFormatError],
        comment: str | None = None,
        quote: bool = True,
    ) -> None:
        self.path = where
        self.error = error
        self.quote = quote
        self._comment = comment
        self._items = self._lines(iter(chunks))
        self._ahead: tuple[int, str] | None = None
        self._done = False
        self.last: int | None = None
        """Number of the last line returned by :meth:`next` (at the end: the file's last
        non-blank line)."""

    @classmethod
    def from_string(
        cls, text: str, where: str, error: type[FileFormatError], comment: str | None = None
    ) -> TextLines:
        return cls(
            (text[i : i + CHUNK_BYTES] for i in range(0, len(text), CHUNK_BYTES)),
            where,
            error,
            comment,
        )

    def _clean(self, line: str) -> str:
        if self._comment is not None:
            line = line.split(self._comment, 1)[0]
        return line.strip()

    def _lines(self, chunks: Iterator[str]) -> Iterator[tuple[int, str]]:
        no, carry = 0, ""
        for chunk in chunks:
            text = carry + chunk
            if text.endswith("\r"):  # maybe the first half of CRLF: keep it for the next piece
                text, carry = text[:-1], "\r"
            else:
                carry = ""
            if not text.strip():  # blank lines, counted without splitting them
                no += sum(text.count(b) for b in _BREAKS) - text.count("\r\n")
                # the trailing partial line (whitespace) is carried, so it is not counted twice
                # (kept as one space: a blank line without end is blank however long)
                if max(text.rfind(b) for b in _BREAKS) < len(text) - 1:
                    carry = " " + carry
                continue
            parts = text.splitlines(keepends=True)
            if parts[-1][-1] not in _BREAKS:  # an unfinished line: completed by the next piece
                carry = parts.pop() + carry
                if len(carry) > MAX_LINE_CHARS:
                    raise self.error(
                        self.path,
                        no + len(parts) + 1,
                        f"line longer than {MAX_LINE_CHARS} characters: not a motion file",
                    )
            for ln in parts:
                no += 1
                s = self._clean(ln)
                if s:
                    yield no, s
        if carry and (s := self._clean(carry)):
            yield no + 1, s

    def peek(self) -> tuple[int, str] | None:
        if self._ahead is None and not self._done:
            self._ahead = next(self._items, None)
            self._done = self._ahead is None
        return self._ahead

    def next(self) -> tuple[int, str] | None:
        """The next line, or None at the end."""
        item = self.peek()
        self._ahead = None
        if item is not None:
            self.last = item[0]
        return item

    def show(self, text: str | list[str]) -> str:
        """``text`` (from the file; tokens are joined by spaces) as a message may quote it:
        ``repr`` of at most :data:`QUOTE_CHARS` characters, or a note that it is not shown."""
        if not isinstance(text, str):
            text = " ".join(text)
        if not self.quote:
            return "(a line not shown: the file is outside the data directory)"
        if len(text) > QUOTE_CHARS:
            return repr(text[:QUOTE_CHARS]) + "..."
        return repr(text)

    def fail(self, line: int | None, msg: str) -> FileFormatError:
        return self.error(self.path, line, msg)


@contextmanager
def open_text(
    path: Path,
    max_bytes: int,
    error: type[FileFormatError],
    comment: str | None = None,
    quote: bool = True,
    limit_name: str = "limits.max_file_mb",
) -> Iterator[TextLines]:
    """``with open_text(path, max_bytes, error) as lines``: the :class:`TextLines` of ``path``.

    ``error`` (naming the file) when it is missing, unreadable, or larger than ``max_bytes``
    (checked from ``stat`` before reading, and while reading, for a file that grows or
    misreports its size; ``limit_name`` is the config key that message names).
    """
    p = Path(path)

    def too_big(size: float) -> FileFormatError:
        return error(
            str(p),
            None,
            f"{size / 2**20:.1f} MiB is larger than {limit_name} = {max_bytes / 2**20:g} "
            "(raise it if this really is a motion file)",
        )

    try:
        if p.stat().st_size > max_bytes:
            raise too_big(p.stat().st_size)
        f = open(p, "rb")
    except FileNotFoundError:
        raise error(str(p), None, "file not found") from None
    except OSError as e:
        raise error(str(p), None, f"cannot read: {e.strerror}") from None

    def chunks() -> Iterator[str]:
        try:
            yield from _decoded_chunks(f, str(p), max_bytes, error, too_big)
        except OSError as e:
            raise error(str(p), None, f"cannot read: {e.strerror}") from None

    with f:
        yield TextLines(chunks(), str(p), error, comment, quote)
