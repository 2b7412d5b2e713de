"""Job files: one job a row, as CSV (a header line naming the columns) or JSON lines.

Reading a job file gives raw rows (column -> value, with the row's line number); what the columns
mean is the business of the kind of job (`player.batch`, `afm.builder.batch`), which turns rows
into jobs and collects every bad row before anything runs.
"""

from __future__ import annotations

import csv
import io
import json
import os
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

from afm.errors import AFMError

Job = TypeVar("Job")

#: A job file larger than this is refused before it is read (a million short rows fit).
MAX_BYTES = 256 * 2**20


class JobFileError(AFMError):
    """A job file that cannot be run: every problem found, one a line, each naming its row."""

    def __init__(self, path: str | os.PathLike, problems: Sequence[str]) -> None:
        self.path = Path(path)
        self.problems = list(problems)
        shown = self.problems[:50]
        more = len(self.problems) - len(shown)
        lines = [f"{self.path}: {p}" for p in shown]
        if more:
            lines.append(f"{self.path}: ... and {more} more")
        super().__init__("\n".join(lines))


@dataclass(frozen=True)
class Row:
    """One job's values as written (strings from CSV; JSON's own types from JSON lines)."""

    line: int
    values: dict[str, Any]


def read_rows(path: str | os.PathLike) -> list[Row]:
    """The rows of a CSV or JSON-lines job file (by its first character that is not blank: ``{``
    starts JSON lines). Blank lines and lines starting with ``#`` are skipped. Raises
    `JobFileError` naming the line of each row that cannot be read."""
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_BYTES:
            raise JobFileError(path, [f"{size} bytes: a job file may hold at most {MAX_BYTES}"])
        text = path.read_bytes().decode("utf-8-sig")
    except FileNotFoundError:
        raise JobFileError(path, ["no such job file"]) from None
    except IsADirectoryError:
        raise JobFileError(path, ["a folder, not a job file"]) from None
    except UnicodeDecodeError as error:
        raise JobFileError(path, [f"not UTF-8 text (byte {error.start})"]) from None
    except OSError as error:
        raise JobFileError(path, [error.strerror or str(error)]) from None
    first = text.lstrip()[:1]
    rows = _json_rows(path, text) if first == "{" else _csv_rows(path, text)
    if not rows:
        raise JobFileError(path, ["no jobs in the file"])
    return rows


def _json_rows(path: Path, text: str) -> list[Row]:
    rows, problems = [], []
    for number, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        try:
            values = json.loads(stripped)
        except (json.JSONDecodeError, RecursionError, ValueError) as error:
            problems.append(f"line {number}: not JSON: {getattr(error, 'msg', error)}")
            continue
        if not isinstance(values, dict):
            problems.append(f"line {number}: a job is a JSON object, got {type(values).__name__}")
            continue
        rows.append(Row(number, values))
    if problems:
        raise JobFileError(path, problems)
    return rows


def _csv_rows(path: Path, text: str) -> list[Row]:
    lines = [
        (number, line)
        for number, line in enumerate(text.splitlines(), start=1)
        if line.strip() and not line.lstrip().startswith("#")
    ]
    if not lines:
        return []
    header_line, header = lines[0]
    try:
        columns = [c.strip() for c in next(csv.reader([header]))]
    except csv.Error as error:
        raise JobFileError(path, [f"line {header_line}: the header: {error}"]) from None
    problems = []
    if any(not c for c in columns):
        problems.append(f"line {header_line}: the header names an empty column")
    doubled = sorted({c for c in columns if columns.count(c) > 1 and c})
    if doubled:
        problems.append(f"line {header_line}: column {', '.join(doubled)} named twice")
    rows = []
    for number, line in lines[1:]:
        try:
            cells = next(csv.reader(io.StringIO(line)))
        except csv.Error as error:
            problems.append(f"line {number}: {error}")
            continue
        if len(cells) > len(columns):
            problems.append(
                f"line {number}: {len(cells)} values for {len(columns)} columns "
                f"({', '.join(columns)})"
            )
            continue
        values = {c: v.strip() for c, v in zip(columns, cells, strict=False) if v.strip()}
        rows.append(Row(number, values))
    if problems:
        raise JobFileError(path, problems)
    return rows


def jobs_from_rows(
    path: str | os.PathLike, rows: Iterable[Row], make: Callable[[Row], Job]
) -> list[Job]:
    """``make(row)`` for every row (a job with ``line`` and ``outputs``). Every row's
    `ValueError`, and every output that two jobs would write, is collected; then all are raised
    together as one `JobFileError`, in line order: no job is returned unless all rows are good."""
    jobs, problems = [], []
    for row in rows:
        try:
            jobs.append(make(row))
        except ValueError as error:
            problems.append((row.line, f"line {row.line}: {error}"))
    writer: dict[str, int] = {}
    for job in jobs:
        for output in job.outputs:
            key = os.path.abspath(output)
            if key in writer:
                problems.append(
                    (job.line, f"line {job.line}: {output} is also written by line {writer[key]}")
                )
            else:
                writer[key] = job.line
    if problems:
        raise JobFileError(path, [text for _, text in sorted(problems, key=lambda p: p[0])])
    return jobs


def require_file(name: str, file: Path) -> None:
    """A `ValueError` naming the column unless ``file`` is a file that is there."""
    try:
        there = file.is_file()
    except (OSError, ValueError) as error:  # a name too long, a NUL byte
        reason = getattr(error, "strerror", None) or str(error)
        raise ValueError(f"{name}: {str(file)[:200]}: {reason}") from None
    if not there:
        raise ValueError(f"{name}: {str(file)[:200]}: no such file")


_TRUE = {"1", "true", "yes", "on", "y"}
_FALSE = {"0", "false", "no", "off", "n"}


class Fields:
    """A row's values, typed: each getter raises `ValueError` naming the column.

    ``known`` lists the columns a kind of job reads (``aliases`` maps other names to them); a row
    with any other column is refused by `check_columns`, so that a misspelt option does not
    silently fall back to its default.
    """

    def __init__(self, row: Row, known: Iterable[str], aliases: dict[str, str] | None = None):
        self.row = row
        self.known = tuple(known)
        self.values: dict[str, Any] = {}
        aliases = aliases or {}
        for column, value in row.values.items():
            name = aliases.get(column, column)
            if name in self.values:
                raise ValueError(f"{column} and {name} are the same column: give one")
            self.values[name] = value

    def check_columns(self) -> None:
        unknown = sorted(set(self.values) - set(self.known))
        if unknown:
            raise ValueError(
                f"unknown column {', '.join(unknown)} (a job has: {', '.join(self.known)})"
            )

    def get(self, name: str) -> Any:
        value = self.values.get(name)
        return None if value is None or value == "" else value

    def text(self, name: str, default: str | None = None) -> str | None:
        value = self.get(name)
        if value is None:
            return default
        if not isinstance(value, str):
            raise ValueError(f"{name}: expected text, got {value!r}")
        return value

    def path(self, name: str, base: Path, default: Path | None = None) -> Path | None:
        """A path; a relative one is taken from ``base``."""
        value = self.text(name)
        if value is None:
            return default
        return Path(os.path.normpath(base / Path(value).expanduser()))

    def integer(self, name: str, default: int | None, low: int | None = None,
                high: int | None = None) -> int | None:  # fmt: skip
        value = self.get(name)
        if value is None:
            return default
        try:
            if isinstance(value, bool) or (isinstance(value, float) and not value.is_integer()):
                raise ValueError
            number = int(value) if not isinstance(value, str) else int(value.strip(), 10)
        except (TypeError, ValueError):
            raise ValueError(f"{name}: {value!r} is not a whole number") from None
        _within(name, number, low, high)
        return number

    def number(self, name: str, default: float | None, low: float | None = None,
               high: float | None = None) -> float | None:  # fmt: skip
        value = self.get(name)
        if value is None:
            return default
        try:
            if isinstance(value, bool):
                raise ValueError
            number = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"{name}: {value!r} is not a number") from None
        if number != number or number in (float("inf"), float("-inf")):
            raise ValueError(f"{name}: {value!r} is not a finite number")
        _within(name, number, low, high)
        return number

    def flag(self, name: str, default: bool = False) -> bool:
        value = self.get(name)
        if value is None:
            return default
        if isinstance(value, bool):
            return value
        text = str(value).strip().lower()
        if text in _TRUE:
            return True
        if text in _FALSE:
            return False
        raise ValueError(f"{name}: {value!r} is not true or false")


def _within(name: str, number: float, low: float | None, high: float | None) -> None:
    if low is not None and number < low:
        raise ValueError(f"{name}: {number:g} is below {low:g}")
    if high is not None and number > high:
        raise ValueError(f"{name}: {number:g} is above {high:g}")
