"""Where a .fap stream's bytes come from: a path, a file object or a string, in pieces.

The decoder works on bytes (the compiled kernel reads them directly) and turns a line into text only
where the line decoder needs it. A file that is not text at all, or text in UTF-16, is named for
what it is before any of it is decoded.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import IO

from fapstream.errors import FapFormatError

Source = str | os.PathLike | IO[str] | IO[bytes]

#: How much a streaming read takes from the file at a time.
PIECE_BYTES = 256 * 1024

# The first bytes of compressed files (which every text editor would show as garbage).
_COMPRESSED = (
    (b"\x1f\x8b", "gzip"),
    (b"BZh", "bzip2"),
    (b"\xfd7zXZ\x00", "xz"),
    (b"\x28\xb5\x2f\xfd", "zstd"),
    (b"PK\x03\x04", "zip"),
)


@dataclass
class Input:
    """An opened source: its name, its bytes in pieces, how a line becomes text, how to close it."""

    filename: str | None
    pieces: Iterator[bytes]
    decode_line: Callable[[bytes], str]
    close: Callable[[], None]


def decode_line(raw: bytes) -> str:
    """A line of a file as text: UTF-8, else Latin-1 (old Windows names); a BOM is kept for the
    decoder to report."""
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        return raw.decode("latin-1")


def _decode_own(raw: bytes) -> str:
    # Bytes that `_encode` made from a string: back to exactly that string.
    return raw.decode("utf-8", "surrogatepass")


def _encode(text: str) -> bytes:
    return text.encode("utf-8", "surrogatepass")


def check_text(head: bytes, filename: str | None) -> None:
    """Refuse, naming it, a file that is compressed or UTF-16/UTF-32 text (from its first bytes)."""
    for magic, kind in _COMPRESSED:
        if head.startswith(magic):
            raise FapFormatError(f"compressed ({kind}) file: decompress it first", filename)
    if head.startswith((b"\xff\xfe\x00\x00", b"\x00\x00\xfe\xff")):
        raise FapFormatError("UTF-32 text: save it as UTF-8", filename)
    if head.startswith((b"\xff\xfe", b"\xfe\xff")) or _looks_utf16(head):
        raise FapFormatError("UTF-16 text: save it as UTF-8", filename)


def _looks_utf16(head: bytes) -> bool:
    """UTF-16 without a byte-order mark: ASCII text with a zero byte beside every character."""
    head = head[: len(head) // 2 * 2][:64]
    if len(head) < 4:
        return False
    even, odd = head[0::2], head[1::2]
    return (odd.count(0) == len(odd) and 0 not in even) or (
        even.count(0) == len(even) and 0 not in odd
    )


def _name_of(source) -> str | None:
    if isinstance(source, (str, os.PathLike)):
        return os.fspath(source)
    name = getattr(source, "name", None)
    return name if isinstance(name, str) else None


def open_pieces(source: Source | None, text: str | None) -> Input:
    """The source opened for streaming, `PIECE_BYTES` at a time."""
    if (source is None) == (text is None):
        raise TypeError("give a path or file object, or text=...")
    if text is not None:
        return Input("<text>", iter((_encode(text),)), _decode_own, lambda: None)
    filename = _name_of(source)
    if isinstance(source, (str, os.PathLike)):
        try:
            handle = open(source, "rb")  # noqa: SIM115 (closed through Input.close)
        except OSError as error:
            raise FapFormatError(f"cannot read: {error.strerror}", filename) from None
        return Input(filename, _binary_pieces(handle, filename), decode_line, handle.close)
    if isinstance(source.read(0), str):
        return Input(filename, _text_pieces(source), _decode_own, lambda: None)
    return Input(filename, _binary_pieces(source, filename), decode_line, lambda: None)


def _binary_pieces(handle: IO[bytes], filename: str | None) -> Iterator[bytes]:
    first = handle.read(PIECE_BYTES)
    check_text(first[:64], filename)
    if first:
        yield first
    while piece := handle.read(PIECE_BYTES):
        yield piece


def _text_pieces(handle: IO[str]) -> Iterator[bytes]:
    while piece := handle.read(PIECE_BYTES):
        yield _encode(piece)


def whole_lines(pieces: Iterator[bytes]) -> Iterator[bytes]:
    """The pieces regrouped so that each ends at a line end (but the last, which may not).

    A CR at the very end of a piece is kept for the next, which may start with its LF. A line longer
    than a piece is gathered whole (each piece is searched once, so this stays linear).
    """
    pending = bytearray()
    for piece in pieces:
        searched = max(len(pending) - 1, 0)
        pending += piece
        cut = max(pending.rfind(b"\n", searched), pending.rfind(b"\r", searched, len(pending) - 1))
        if cut >= 0:
            with memoryview(pending) as view:
                whole = bytes(view[: cut + 1])  # one copy (a bytearray slice would be two)
            del pending[: cut + 1]
            yield whole
    if pending:
        yield bytes(pending)
