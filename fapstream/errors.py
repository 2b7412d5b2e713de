"""Errors, warnings and the problem records that the decoder and `validate` report."""

from __future__ import annotations

from dataclasses import dataclass


class FapFormatError(ValueError):
    """A FAP stream that cannot be decoded, with the file and line where it went wrong."""

    def __init__(self, message: str, filename: str | None = None, line: int | None = None) -> None:
        self.message = message
        self.filename = filename
        self.line = line
        super().__init__(_located(message, filename, line))


class FapFormatWarning(UserWarning):
    """A stream that decodes but disagrees with itself (e.g. the header's frame count)."""


@dataclass(frozen=True)
class Problem:
    """One thing that `validate` reports.

    ``severity`` is ``"error"`` (the file cannot be decoded as written), ``"deviation"`` (readable,
    but not the standard form: an error only under ``strict``), ``"warning"`` (decodes, but disagrees
    with itself: an error under ``strict``) or ``"note"`` (a value outside the FAP's usual range).
    """

    severity: str
    message: str
    filename: str | None = None
    line: int | None = None

    def __str__(self) -> str:
        return f"{_located(self.message, self.filename, self.line)} [{self.severity}]"


def _located(message: str, filename: str | None, line: int | None) -> str:
    where = filename or "<stream>"
    if line is not None:
        where += f":{line}"
    return f"{where}: {message}"
