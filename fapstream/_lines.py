"""The line-by-line decoder of the text .fap format: one frame at a time, in constant memory.

This is the reference decoder. It reads every real-world variant (see `Variant`), decides the
file's layout from what it sees, and reports every problem with its line. `_kernel` decodes runs of
clean frames much faster and must give the same result; `_engine` hands it every run it can take
and this decoder everything else.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from fapstream.errors import FapFormatError, Problem
from fapstream.stream import Variant
from fapstream.tables import MAX_BLEND, MAX_EXPRESSION, MAX_INTENSITY, MAX_VISEME, NUM_FAPS

#: Frame rate assumed for a file without a header (every real file seen uses 25 or less).
DEFAULT_FPS = 25.0
STANDARD_VERSION = "2.1"

_INTEGER = re.compile(r"[+-]?[0-9]+", re.ASCII)
# A value line of nothing but whole numbers short enough to convert, blank-separated: every token
# can go straight to int() (which alone would also take "1_000" and non-ASCII digits).
_PLAIN_NUMBERS = re.compile(r"[ \t]*(?:[+-]?[0-9]{1,19}[ \t]+)*[+-]?[0-9]{1,19}[ \t]*", re.ASCII)
_DECIMAL = re.compile(r"[+-]?(?:[0-9]+\.[0-9]*|\.[0-9]+)", re.ASCII)
_FLAGS = frozenset(("0", "1"))

# Token counts of FAP 1 and FAP 2 in each layout of the value line.
HIGH_LEVEL_COUNTS = {"standard": (4, 6), "compact": (1, 1)}

_INT32 = np.iinfo(np.int32)
_MASK_CACHE_SIZE = 64
_DIGITS = frozenset("0123456789")

#: Frame numbers and the header's frame count are whole numbers from 0 to this (int64).
MAX_FRAME_NUMBER = 2**63 - 1
# Python refuses to convert integer strings of more than 4,300 digits; nothing here needs more than
# 19, so a longer number is refused before it is converted.
_MAX_DIGITS = 19


def significant_digits(token: str) -> int:
    """How many digits a whole-number token has, without its sign and leading zeros."""
    return len(token.lstrip("+-").lstrip("0"))


def whole_number(token: str) -> int:
    """A token of `significant_digits` <= 19 as an int (Python's digit limit counts leading zeros
    too, so they are dropped first)."""
    sign = "-" if token.startswith("-") else ""
    return int(sign + (token.lstrip("+-").lstrip("0") or "0"))


def shown(token: str) -> str:
    """A token as an error message quotes it: a 5,000-digit number is not printed whole."""
    if len(token) <= 24:
        return repr(token)
    return f"{token[:12]!r}... ({len(token)} characters)"


def scale_v20(value: int) -> int:
    """``value / 20`` rounded half to even, exactly (VREng's version 2.0 convention)."""
    quotient, remainder = divmod(value, 20)
    if remainder > 10 or (remainder == 10 and quotient % 2):
        quotient += 1
    return quotient


@dataclass(frozen=True)
class MaskInfo:
    """A parsed mask line: the flags (read-only) and what a value line after it must hold."""

    mask: np.ndarray  # (68,) bool
    columns: np.ndarray  # low-level columns transmitted
    has_viseme: bool
    has_expression: bool

    def value_count(self, layout: str) -> int:
        width_v, width_e = HIGH_LEVEL_COUNTS[layout]
        return 1 + len(self.columns) + width_v * self.has_viseme + width_e * self.has_expression


@dataclass(frozen=True)
class Header:
    version: str
    name: str
    fps: float
    frame_count: int | None
    line: int | None  # None when the file has no header line


@dataclass
class Frame:
    """One decoded frame: what it transmits, as in one row of a `FapStream`."""

    number: int
    mask: np.ndarray  # (68,) bool
    values: np.ndarray  # (68,) int32, 0 where not transmitted
    viseme: np.ndarray  # (4,) int32
    expression: np.ndarray  # (6,) int32
    line: int  # line of the value line, for messages


Report = Callable[[Problem], None]


def content_of(raw: str) -> tuple[str, bool]:
    """A line without its comment (``#`` to the end of the line), and whether it had one."""
    cut = raw.find("#")
    if cut < 0:
        return raw, False
    return raw[:cut], True


def is_mask_line(tokens: list[str]) -> bool:
    return len(tokens) in (NUM_FAPS, NUM_FAPS + 1) and all(t in _FLAGS for t in tokens)


def parse_header(tokens: list[str], line: int, filename: str | None) -> tuple[Header, list[str]]:
    """``<version> <name ...> <fps> <frames>``: version first, the two numbers last, the name between.

    Real files put spaces and Windows paths in the name, so only the ends are fixed. Returns the
    header and the ways it departs from the standard form.
    """
    if len(tokens) < 3:
        raise FapFormatError(
            f"expected a header '<version> <name> <fps> <frames>' or a line of 68 mask flags, "
            f"found {len(tokens)} token(s)",
            filename,
            line,
        )
    version, *name_words, fps_token, frames_token = tokens
    try:
        float(version)
    except ValueError:
        raise FapFormatError(
            f"header: version must be a number such as 2.1, found {shown(version)}", filename, line
        ) from None
    try:
        fps = float(fps_token)
    except ValueError:
        fps = float("nan")
    if not np.isfinite(fps) or fps <= 0:
        raise FapFormatError(
            f"header: frame rate must be a positive number, found {shown(fps_token)}",
            filename,
            line,
        )
    if (
        not _INTEGER.fullmatch(frames_token)
        or significant_digits(frames_token) > _MAX_DIGITS
        or not 0 <= whole_number(frames_token) <= MAX_FRAME_NUMBER
    ):
        raise FapFormatError(
            f"header: number of frames must be a whole number from 0 to {MAX_FRAME_NUMBER}, "
            f"found {shown(frames_token)}",
            filename,
            line,
        )
    deviations = []
    if version != STANDARD_VERSION:
        deviations.append(f"header: version {version} (the standard form is {STANDARD_VERSION})")
    if len(name_words) != 1:
        deviations.append(f"header: a sequence name of {len(name_words)} words (standard: one)")
    frames = whole_number(frames_token)
    return Header(version, " ".join(name_words), fps, frames, line), deviations


class LineDecoder:
    """Decodes the lines of a .fap file one at a time.

    Feed it each line with its number and its line end with `feed`; it returns a `Frame` when a
    value line completes one. Call `finish` at the end. An error raises `FapFormatError` at once,
    unless ``collect_errors`` is set: then it goes to ``report`` like every other problem, the
    broken frame is skipped and decoding carries on (that is what `validate` does).
    """

    def __init__(
        self,
        filename: str | None,
        *,
        strict: bool = False,
        v20_scaling: bool = False,
        report: Report | None = None,
        collect_errors: bool = False,
    ) -> None:
        self.filename = filename
        self.strict = strict
        self.v20_scaling = v20_scaling
        self.report = report
        self.collect_errors = collect_errors
        self.variant = Variant()
        self.header: Header | None = None
        self.layout: str | None = None  # decided at the first frame that transmits FAP 1 or 2
        self._layout_line: int | None = None
        self._pending: tuple[MaskInfo, int] | None = None  # the mask line and its line number
        self._masks: dict[str, MaskInfo] = {}  # real files repeat one mask line: parse it once
        self._skip_value_line = False
        self.previous_number: int | None = None  # of the last frame decoded
        self.frames = 0  # decoded so far
        self.seen_content = False

    # -- problems --------------------------------------------------------------------------------

    def _report(self, problem: Problem) -> None:
        if problem.severity == "error" and not self.collect_errors:
            raise FapFormatError(problem.message, problem.filename, problem.line)
        if self.report is not None:
            self.report(problem)

    def _error(self, message: str, line: int) -> None:
        self._report(Problem("error", message, self.filename, line))

    def _deviation(self, message: str, line: int) -> None:
        self._report(Problem("error" if self.strict else "deviation", message, self.filename, line))

    # -- lines -----------------------------------------------------------------------------------

    @property
    def at_frame_boundary(self) -> bool:
        """Whether the next line starts a frame: after the header, and no mask line is waiting."""
        return self.seen_content and self._pending is None and not self._skip_value_line

    @property
    def scales_v20(self) -> bool:
        """Whether low-level values are divided by 20 (asked for, and the header says 2.0)."""
        return self.v20_scaling and self.header is not None and float(self.header.version) == 2.0

    def feed(self, number: int, raw: str, end: str = "\n") -> Frame | None:
        """Decode line ``number``; ``end`` is its line end (``""`` for a last line without one)."""
        if end == "\r\n" and not self.variant.crlf:
            self.variant.crlf = True
            self._deviation("CRLF line ends", number)
        elif end == "\r" and not self.variant.cr:
            self.variant.cr = True
            self._deviation("CR line ends (old Mac)", number)
        frame = self._line(number, raw)
        if end == "" and raw[-1:] in _DIGITS and "#" not in raw:
            # A last line with no line end, stopping on a digit: the file may have been cut inside
            # its last number, which then reads as a shorter one.
            self._report(
                Problem(
                    "error" if self.strict else "warning",
                    "the file ends inside a number, with no line end: is it cut short?",
                    self.filename,
                    number,
                )
            )
        return frame

    def _line(self, number: int, raw: str) -> Frame | None:
        if number == 1 and raw.startswith("\ufeff"):
            raw = raw[1:]
            self.variant.bom = True
            self._deviation("byte-order mark at the start of the file", number)
        text, commented = content_of(raw)
        if commented:
            self.variant.comment_lines += 1
            self._deviation("a comment (the standard form has none)", number)
        if not text or text.isspace():
            if not commented:
                self.variant.blank_lines += 1
                self._deviation("a blank line", number)
            return None
        if "\t" in text and not self.variant.tabs:
            self.variant.tabs = True
            self._deviation("tab separators", number)
        if not self.seen_content:
            self.seen_content = True
            tokens = text.split()
            if not is_mask_line(tokens):
                self.header, deviations = parse_header(tokens, number, self.filename)
                self.variant.header_frame_count = self.header.frame_count
                self.variant.notes.extend(deviations)
                for message in deviations:
                    self._deviation(message, number)
                return None
            self.variant.header = False
            self._deviation("no header line: the file starts with a mask line", number)
        if self._skip_value_line:  # the mask line before it was broken (collect mode only)
            self._skip_value_line = False
            return None
        if self._pending is None:
            self._mask_line(text, number)
            return None
        return self._value_line(text, number)

    def _mask_line(self, text: str, number: int) -> None:
        info = self._masks.get(text)
        if info is None:
            info = self._parse_mask(text.split(), number)
            if info is None:
                self._skip_value_line = True
                return
            if len(self._masks) >= _MASK_CACHE_SIZE:
                self._masks.clear()  # constant memory, whatever the file
            self._masks[text] = info
        self._pending = (info, number)

    def _parse_mask(self, tokens: list[str], number: int) -> MaskInfo | None:
        if len(tokens) not in (NUM_FAPS, NUM_FAPS + 1):
            self._error(
                f"expected a mask line of 68 flags (0 or 1), found {len(tokens)} tokens", number
            )
            return None
        bad = next((t for t in tokens if t not in _FLAGS), None)
        if bad is not None:
            self._error(f"mask flags must be 0 or 1, found {shown(bad)}", number)
            return None
        if len(tokens) == NUM_FAPS + 1:
            if self.variant.mask_flags != NUM_FAPS + 1:
                self.variant.mask_flags = NUM_FAPS + 1
                self._deviation("69 mask flags (the 69th, which names no FAP, is ignored)", number)
            if tokens[-1] == "1":
                self._report(
                    Problem(
                        "warning", "flag 69 is set but names no FAP; ignored", self.filename, number
                    )
                )
        mask = np.array([t == "1" for t in tokens[:NUM_FAPS]], dtype=bool)
        mask.setflags(write=False)
        columns = np.flatnonzero(mask[2:]) + 2
        return MaskInfo(mask, columns, bool(mask[0]), bool(mask[1]))

    def _value_line(self, text: str, number: int) -> Frame | None:
        info, _ = self._pending
        self._pending = None
        tokens = text.split()
        if not self._count_fits(info, len(tokens), number):
            return None
        if _PLAIN_NUMBERS.fullmatch(text):
            numbers = list(map(int, tokens))
        else:
            numbers = self._numbers(tokens, number)
            if numbers is None:
                return None
        frame_number = numbers[0]
        if not 0 <= frame_number <= MAX_FRAME_NUMBER:
            self._error(
                f"frame number must be a whole number from 0 to {MAX_FRAME_NUMBER}, "
                f"found {shown(tokens[0])}",
                number,
            )
            return None
        if self.previous_number is not None and frame_number <= self.previous_number:
            self._error(
                f"frame number {frame_number} does not follow frame {self.previous_number}", number
            )
            return None
        if self.previous_number is None:
            self.variant.first_frame_number = frame_number
            if frame_number != 0:
                self._deviation(f"frame numbers start at {frame_number}, not 0", number)
        elif frame_number != self.previous_number + 1:
            self.variant.skipped_frames += 1
            self._deviation(
                f"frame {frame_number} follows frame {self.previous_number}: frames skipped",
                number,
            )
        viseme = expression = None
        at = 1
        if info.has_viseme or info.has_expression:
            width_v, width_e = HIGH_LEVEL_COUNTS[self.layout]
            if info.has_viseme:
                viseme = viseme_record(numbers[at : at + width_v])
                at += width_v
            if info.has_expression:
                expression = expression_record(numbers[at : at + width_e])
                at += width_e
            # Checked as Python integers, before they go into int32 arrays.
            if not self._high_level_valid(viseme, expression, number):
                return None
        low = numbers[at:]
        if self.scales_v20:
            # VREng's convention for version 2.0 files: every low-level value is 20 times too big.
            low = [scale_v20(value) for value in low]
            self.variant.version_scaled = True
        if low and (min(low) < _INT32.min or max(low) > _INT32.max):
            self._error("a FAP value does not fit in 32 bits", number)
            return None
        values = np.zeros(NUM_FAPS, np.int32)
        values[info.columns] = low
        self.previous_number = frame_number
        self.frames += 1
        return Frame(
            frame_number,
            info.mask,
            values,
            np.array(viseme or (0, 0, 0, 0), np.int32),
            np.array(expression or (0, 0, 0, 0, 0, 0), np.int32),
            number,
        )

    def _count_fits(self, info: MaskInfo, found: int, number: int) -> bool:
        """Whether a value line of ``found`` numbers fits the mask; decides the FAP 1/2 layout.

        The layout (4/6 values or 1/1) is decided at the first frame that transmits FAP 1 or FAP 2,
        by which of the two counts the line has; every later frame must follow it.
        """
        if self.layout is not None or not (info.has_viseme or info.has_expression):
            expected = info.value_count(self.layout or "standard")
            if found == expected:
                return True
            note = ""
            if self.layout and (info.has_viseme or info.has_expression):
                note = f" (FAP 1/2 {self.layout} layout, decided at line {self._layout_line})"
            self._error(
                f"expected {expected} values (frame number + masked FAPs{note}), found {found}",
                number,
            )
            return False
        for layout in ("standard", "compact"):
            if found == info.value_count(layout):
                self.layout, self._layout_line = layout, number
                self.variant.high_level_layout = layout
                if layout == "compact":
                    self._deviation("FAP 1/FAP 2 written as one value each", number)
                return True
        self._error(
            f"expected {info.value_count('standard')} or {info.value_count('compact')} values "
            f"(frame number + masked FAPs, FAP 1/2 as 4/6 or 1/1 values), found {found}",
            number,
        )
        return False

    def _numbers(self, tokens: list[str], number: int) -> list[int] | None:
        """The tokens as numbers; decimals (which Xface would accept) are rounded, with a deviation.

        A number too long for any field (a frame number fits in 64 bits, a value in 32) is refused
        here, before Python is asked to convert it.
        """
        numbers = []
        for position, token in enumerate(tokens):
            what = "frame number" if position == 0 else f"value {position}"
            if _INTEGER.fullmatch(token):
                if significant_digits(token) > _MAX_DIGITS:
                    bits = 64 if position == 0 else 32
                    self._error(f"{what}: {shown(token)} does not fit in {bits} bits", number)
                    return None
                numbers.append(whole_number(token))
                continue
            if position > 0 and _DECIMAL.fullmatch(token):
                if not self.variant.decimal_values:
                    self.variant.decimal_values = True
                    self._deviation("decimal FAP values (rounded to whole FAP units)", number)
                value = float(token)
                if not abs(value) < 2**63:  # also refuses inf, from more than 308 digits
                    self._error(f"{what}: {shown(token)} does not fit in 32 bits", number)
                    return None
                numbers.append(round(value))
                continue
            self._error(f"{what}: expected a whole number, found {shown(token)}", number)
            return None
        return numbers

    def _high_level_valid(
        self, viseme: list[int] | None, expression: list[int] | None, number: int
    ) -> bool:
        checks = []
        if viseme is not None:
            checks += zip(viseme, _VISEME_TOPS, _VISEME_NAMES, strict=True)
        if expression is not None:
            checks += zip(expression, _EXPRESSION_TOPS, _EXPRESSION_NAMES, strict=True)
        for value, top, name in checks:
            if not 0 <= value <= top:
                self._error(f"{name} must be in 0..{top}, found {value}", number)
                return False
        return True

    def finish(self) -> None:
        if not self.seen_content:
            self._report(Problem("error", "empty file: no header and no frames", self.filename))
            return
        if self._pending is not None:
            self._error(
                "mask line without its value line (is the file truncated?)", self._pending[1]
            )
            self._pending = None
        declared = self.variant.header_frame_count
        if declared is not None and declared != self.frames:
            span = (
                None
                if self.previous_number is None
                else self.previous_number - self.variant.first_frame_number + 1
            )
            if declared != span:
                self._report(
                    Problem(
                        "error" if self.strict else "warning",
                        f"header says {declared} frames, the file has {self.frames}",
                        self.filename,
                        self.header.line if self.header else None,
                    )
                )


_VISEME_TOPS = (MAX_VISEME, MAX_VISEME, MAX_BLEND, 1)
_VISEME_NAMES = ("viseme_select1", "viseme_select2", "viseme_blend", "viseme_def")
_EXPRESSION_TOPS = (MAX_EXPRESSION, MAX_INTENSITY, MAX_EXPRESSION, MAX_INTENSITY, 1, 1)
_EXPRESSION_NAMES = (
    "expression_select1",
    "expression_intensity1",
    "expression_select2",
    "expression_intensity2",
    "init_face",
    "expression_def",
)


def viseme_record(numbers: list[int]) -> list[int]:
    """FAP 1 as (select1, select2, blend, def), from 4 values or from the 1-value variants."""
    if len(numbers) == 4:
        return list(numbers)
    (code,) = numbers
    if code >= 100000:
        # Xface's disabled pre-encoding: (s1*10000 + 100000) + (s2*100 + 1000) + (blend + 10).
        rest = code - 101010
        return [rest // 10000, (rest % 10000) // 100, rest % 100, 0]
    # One value (Greta's writer, VREng): the viseme itself, at full weight.
    return [code, 0, MAX_BLEND, 0]


def expression_record(numbers: list[int]) -> list[int]:
    """FAP 2 as (select1, intensity1, select2, intensity2, init_face, def)."""
    if len(numbers) == 6:
        return list(numbers)
    (code,) = numbers
    # One value (Greta's writer, VREng): the expression itself, at full intensity.
    return [code, MAX_INTENSITY if code else 0, 0, 0, 0, 0]
