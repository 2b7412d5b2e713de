"""A vectorised reader for whole .fap files.

Real files repeat the same mask line frame after frame, so the masks are parsed once per distinct
line, and all value lines are converted to integers by one call into numpy. Anything unusual
(a character that is not a digit, sign or blank, a count that does not fit, a decreasing frame
number, a strict-mode deviation) makes it give up and return ``None``; the caller then runs the
line decoder, which is the reference and reports the problem with its line.
"""

from __future__ import annotations

import numpy as np

from fapstream._lines import (
    HIGH_LEVEL_COUNTS,
    Header,
    content_of,
    expression_record,
    is_mask_line,
    parse_header,
    parse_integers,
    viseme_record,
)
from fapstream.errors import Problem
from fapstream.stream import FapStream, Variant
from fapstream.tables import MAX_BLEND, MAX_EXPRESSION, MAX_INTENSITY, MAX_VISEME, NUM_FAPS

_SENTINEL = 9_999_999_999  # outside int32, so never a valid FAP value
_LINE_END = f" {_SENTINEL}\n"


def read_text(
    text: str, filename: str | None, *, strict: bool, v20_scaling: bool
) -> tuple[FapStream, list[Problem]] | None:
    """Decode a whole file's text, or return ``None`` where the line decoder must do it."""
    variant = Variant()
    if text.startswith("\ufeff"):
        text = text[1:]
        variant.bom = True
    lines = text.split("\n")
    if lines[-1] == "":
        lines.pop()  # the line end of the last line
    if "#" in text:
        stripped = []
        for raw in lines:
            body, commented = content_of(raw)
            variant.comment_lines += commented
            stripped.append(body)
        lines = stripped
    variant.crlf = "\r" in text and ("\r\n" in text or text.endswith("\r"))
    content = [line for line in lines if line and not line.isspace()]
    variant.tabs = "\t" in text and any("\t" in line for line in content)
    if len(content) < len(lines):
        variant.blank_lines = sum(1 for raw in text.split("\n")[: len(lines)] if not raw.strip())
    if not content:
        return None

    problems: list[Problem] = []
    first_tokens = content[0].split()
    header: Header | None = None
    if is_mask_line(first_tokens):
        variant.header = False
    else:
        line_of_header = next(i for i, line in enumerate(lines, 1) if line.strip())
        try:
            header, deviations = parse_header(first_tokens, line_of_header, filename)
        except ValueError:
            return None
        variant.notes.extend(deviations)
        content = content[1:]
        variant.header_frame_count = header.frame_count
    if len(content) % 2:
        return None  # a mask line without its value line: let the line decoder say where
    mask_lines, value_lines = content[0::2], content[1::2]
    n = len(value_lines)

    masks = _masks(mask_lines, variant)
    if masks is None:
        return None
    mask_of_frame, distinct = masks

    # One parse for all value lines; a number too big for any FAP value ends each line, so the
    # tokens per line come out of the same pass.
    flat = parse_integers(_LINE_END.join(value_lines) + _LINE_END) if n else np.zeros(0, np.int64)
    if flat is None:
        return None
    ends = np.flatnonzero(flat == _SENTINEL)
    if len(ends) != n:
        return None
    info = np.iinfo(np.int32)
    if n and (flat.min() < info.min or np.count_nonzero(flat > info.max) != n):
        return None  # a value that does not fit in 32 bits: the line decoder names it
    counts = np.diff(ends, prepend=-1) - 1

    n_low = distinct[:, 2:].sum(axis=1)
    has_viseme, has_expression = distinct[:, 0], distinct[:, 1]
    layout = _layout(counts, mask_of_frame, n_low, has_viseme, has_expression)
    if layout is None:
        return None
    variant.high_level_layout = layout if (has_viseme.any() or has_expression.any()) else "none"
    width_v, width_e = HIGH_LEVEL_COUNTS[layout]

    starts = ends - counts
    frame_numbers = flat[starts] if n else np.zeros(0, np.int64)
    if n > 1 and np.any(np.diff(frame_numbers) <= 0):
        return None
    mask = distinct[mask_of_frame] if n else np.zeros((0, NUM_FAPS), bool)
    values = np.zeros((n, NUM_FAPS), np.int32)
    viseme = np.zeros((n, 4), np.int64)
    expression = np.zeros((n, 6), np.int64)
    for m in range(len(distinct)):
        rows = np.flatnonzero(mask_of_frame == m)
        if rows.size == 0:
            continue
        at = starts[rows] + 1
        if has_viseme[m]:
            viseme[rows] = _records(flat, at, width_v, viseme_record)
            at = at + width_v
        if has_expression[m]:
            expression[rows] = _records(flat, at, width_e, expression_record)
            at = at + width_e
        columns = np.flatnonzero(distinct[m, 2:]) + 2
        if rows.size == n:  # one mask for the whole file: the numbers form a plain table
            table = flat.reshape(n, -1)
            first = int(at[0] - starts[0])
            values[:, columns] = table[:, first : first + columns.size]
        else:
            values[rows[:, None], columns[None, :]] = flat[at[:, None] + np.arange(columns.size)]

    if not _high_level_in_range(viseme, expression):
        return None
    if v20_scaling and header is not None and float(header.version) == 2.0:
        values = np.round(values / 20.0).astype(np.int32)
        variant.version_scaled = True

    if n:
        variant.first_frame_number = int(frame_numbers[0])
        variant.skipped_frames = int(np.count_nonzero(np.diff(frame_numbers) != 1))
    if strict and variant.deviations():
        return None
    declared = variant.header_frame_count
    if declared is not None and declared != n:
        span = int(frame_numbers[-1] - frame_numbers[0] + 1) if n else 0
        if declared != span:
            if strict:
                return None
            problems.append(
                Problem(
                    "warning",
                    f"header says {declared} frames, the file has {n}",
                    filename,
                    header.line,
                )
            )
    stream = FapStream(
        frame_numbers=frame_numbers,
        mask=mask,
        values=values,
        viseme=viseme,
        expression=expression,
        fps=header.fps if header else 25.0,
        name=header.name if header else "",
        version=header.version if header else "2.1",
        variant=variant,
    )
    return stream, problems


def _masks(mask_lines: list[str], variant: Variant) -> tuple[np.ndarray, np.ndarray] | None:
    """Parse each distinct mask line once: (frame -> distinct index, distinct masks (M, 68))."""
    index: dict[str, int] = {}
    if mask_lines and mask_lines.count(mask_lines[0]) == len(mask_lines):
        index[mask_lines[0]] = 0  # the common case: one mask line for the whole file
        of_frame = np.zeros(len(mask_lines), np.int64)
    else:
        of_frame = np.fromiter(
            (index.setdefault(line, len(index)) for line in mask_lines), np.int64, len(mask_lines)
        )
    distinct = np.zeros((len(index), NUM_FAPS), bool)
    for line, m in index.items():
        tokens = line.split()
        if not is_mask_line(tokens):
            return None
        if len(tokens) == NUM_FAPS + 1:
            if tokens[-1] == "1":
                return None  # the line decoder warns about it
            variant.mask_flags = NUM_FAPS + 1
        distinct[m] = [t == "1" for t in tokens[:NUM_FAPS]]
    return of_frame, distinct


def _layout(counts, mask_of_frame, n_low, has_viseme, has_expression) -> str | None:
    """The FAP 1/FAP 2 layout that explains every line's token count, preferring the standard one."""
    for layout in ("standard", "compact"):
        width_v, width_e = HIGH_LEVEL_COUNTS[layout]
        expected = 1 + n_low + width_v * has_viseme + width_e * has_expression
        if np.array_equal(counts, expected[mask_of_frame]):
            return layout
    return None


def _records(flat: np.ndarray, at: np.ndarray, width: int, from_one) -> np.ndarray:
    block = flat[at[:, None] + np.arange(width)]
    if width > 1:
        return block
    return np.array([from_one([int(code)]) for code in block[:, 0]], dtype=np.int64).reshape(
        len(at), -1
    )


def _high_level_in_range(viseme: np.ndarray, expression: np.ndarray) -> bool:
    top_v = np.array([MAX_VISEME, MAX_VISEME, MAX_BLEND, 1])
    top_e = np.array([MAX_EXPRESSION, MAX_INTENSITY, MAX_EXPRESSION, MAX_INTENSITY, 1, 1])
    return bool(
        (viseme >= 0).all()
        and (viseme <= top_v).all()
        and (expression >= 0).all()
        and (expression <= top_e).all()
    )
