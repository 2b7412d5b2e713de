"""The line-by-line decoder of the text .fap format: one frame at a time, in constant memory.

This is the reference decoder. It reads every real-world variant (see `Variant`), decides the
file's layout from what it sees, and reports every problem with its line. `_fast` is a vectorised
reader for whole files that must give the same result, and falls back on this one whenever a file
is anything but clean.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass

import numpy as np

from fapstream.errors import FapFormatError, Problem
from fapstream.stream import Variant
from fapstream.tables import MAX_BLEND, MAX_EXPRESSION, MAX_INTENSITY, MAX_VISEME, NUM_FAPS

#: Frame rate assumed for a file without a header (every real file seen uses 25 or less).
DEFAULT_FPS = 25.0
STANDARD_VERSION = "2.1"

_INTEGER = re.compile(r"[+-]?[0-9]+", re.ASCII)
_DECIMAL = re.compile(r"[+-]?(?:[0-9]+\.[0-9]*|\.[0-9]+)", re.ASCII)
_FLAGS = frozenset(("0", "1"))

# Token counts of FAP 1 and FAP 2 in each layout of the value line.
HIGH_LEVEL_COUNTS = {"standard": (4, 6), "compact": (1, 1)}

_NUMERIC_BYTES = b"0123456789+- \t\r\n"
_LONE_SIGNS = tuple(bytes((sign, after)) for sign in b"+-" for after in b" \t\r\n+-")
_INT32 = np.iinfo(np.int32)
_MASK_CACHE_SIZE = 64


def _has_lone_sign(raw: bytes) -> bool:
    """Whether a ``+`` or ``-`` is not directly followed by a digit."""
    if raw.endswith((b"+", b"-")):
        return True
    if len(raw) < 4096:
        return any(pair in raw for pair in _LONE_SIGNS)
    codes = np.frombuffer(raw, np.uint8)
    sign = codes[:-1] == ord("-")
    if b"+" in raw:
        sign |= codes[:-1] == ord("+")
    not_digit = (codes[1:] - ord("0")) > 9  # uint8: anything below '0' wraps round to > 9
    return bool((sign & not_digit).any())


def parse_integers(text: str) -> np.ndarray | None:
    """The blank-separated whole numbers in ``text`` as int64, or ``None`` if anything else is there.

    Only ASCII digits, a sign directly before a digit, and blanks are accepted: numpy's own parser
    is lenient in ways a decoder must not be (it reads a lone ``-`` as 0).
    """
    try:
        raw = text.encode("ascii")
    except UnicodeEncodeError:
        return None
    if raw.translate(None, _NUMERIC_BYTES) or _has_lone_sign(raw):
        return None
    try:
        return np.fromstring(text, dtype=np.int64, sep=" ")
    except ValueError:
        return None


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
            f"header: version must be a number such as 2.1, found {version!r}", filename, line
        ) from None
    try:
        fps = float(fps_token)
    except ValueError:
        fps = float("nan")
    if not np.isfinite(fps) or fps <= 0:
        raise FapFormatError(
            f"header: frame rate must be a positive number, found {fps_token!r}", filename, line
        )
    if not _INTEGER.fullmatch(frames_token) or int(frames_token) < 0:
        raise FapFormatError(
            f"header: number of frames must be a whole number >= 0, found {frames_token!r}",
            filename,
            line,
        )
    deviations = []
    if version != STANDARD_VERSION:
        deviations.append(f"header: version {version} (the standard form is {STANDARD_VERSION})")
    if len(name_words) != 1:
        deviations.append(f"header: a sequence name of {len(name_words)} words (standard: one)")
    return Header(version, " ".join(name_words), fps, int(frames_token), line), deviations


class LineDecoder:
    """Decodes the lines of a .fap file one at a time.

    Feed it ``(line number, raw line)`` pairs with `feed`; it returns a `Frame` when a value line
    completes one. Call `finish` at the end. An error raises `FapFormatError` at once, unless
    ``collect_errors`` is set: then it goes to ``report`` like every other problem, the broken frame
    is skipped and decoding carries on (that is what `validate` does).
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
        self._previous_number: int | None = None
        self._frames = 0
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

    def feed(self, number: int, raw: str) -> Frame | None:
        if raw.endswith("\r"):
            raw = raw[:-1]
            if not self.variant.crlf:
                self.variant.crlf = True
                self._deviation("CRLF line ends", number)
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
            self._error(f"mask flags must be 0 or 1, found {bad!r}", number)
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
        numbers = parse_integers(text)
        if numbers is None or not self._count_fits(info, len(numbers), number):
            # Slow path, only for lines that are not plain integers: say exactly what is wrong.
            tokens = text.split()
            if not self._count_fits(info, len(tokens), number):
                return None
            numbers = self._numbers(tokens, number)
            if numbers is None:
                return None
        frame_number = int(numbers[0])
        if self._previous_number is not None and frame_number <= self._previous_number:
            self._error(
                f"frame number {frame_number} does not follow frame {self._previous_number}", number
            )
            return None
        if self._previous_number is None:
            self.variant.first_frame_number = frame_number
            if frame_number != 0:
                self._deviation(f"frame numbers start at {frame_number}, not 0", number)
        elif frame_number != self._previous_number + 1:
            self.variant.skipped_frames += 1
            self._deviation(
                f"frame {frame_number} follows frame {self._previous_number}: frames skipped",
                number,
            )
        viseme = np.zeros(4, np.int32)
        expression = np.zeros(6, np.int32)
        at = 1
        if info.has_viseme or info.has_expression:
            width_v, width_e = HIGH_LEVEL_COUNTS[self.layout]
            if info.has_viseme:
                viseme[:] = viseme_record([int(x) for x in numbers[at : at + width_v]])
                at += width_v
            if info.has_expression:
                expression[:] = expression_record([int(x) for x in numbers[at : at + width_e]])
                at += width_e
            if not self._high_level_valid(viseme, expression, number):
                return None
        low = numbers[at:]
        if self.v20_scaling and self.header is not None and float(self.header.version) == 2.0:
            # VREng's convention for version 2.0 files: every low-level value is 20 times too big.
            low = np.round(np.asarray(low, np.float64) / 20.0)
            self.variant.version_scaled = True
        if len(low) and (min(low) < _INT32.min or max(low) > _INT32.max):
            self._error("a FAP value does not fit in 32 bits", number)
            return None
        values = np.zeros(NUM_FAPS, np.int32)
        values[info.columns] = low
        self._previous_number = frame_number
        self._frames += 1
        return Frame(frame_number, info.mask, values, viseme, expression, number)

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
        """The tokens as numbers; decimals (which Xface would accept) are rounded, with a deviation."""
        numbers = []
        for position, token in enumerate(tokens):
            if _INTEGER.fullmatch(token):
                numbers.append(int(token))
                continue
            if position > 0 and _DECIMAL.fullmatch(token):
                if not self.variant.decimal_values:
                    self.variant.decimal_values = True
                    self._deviation("decimal FAP values (rounded to whole FAP units)", number)
                numbers.append(round(float(token)))
                continue
            what = "frame number" if position == 0 else f"value {position}"
            self._error(f"{what}: expected a whole number, found {token!r}", number)
            return None
        return numbers

    def _high_level_valid(self, viseme: np.ndarray, expression: np.ndarray, number: int) -> bool:
        checks = (
            (viseme[0], MAX_VISEME, "viseme_select1"),
            (viseme[1], MAX_VISEME, "viseme_select2"),
            (viseme[2], MAX_BLEND, "viseme_blend"),
            (viseme[3], 1, "viseme_def"),
            (expression[0], MAX_EXPRESSION, "expression_select1"),
            (expression[1], MAX_INTENSITY, "expression_intensity1"),
            (expression[2], MAX_EXPRESSION, "expression_select2"),
            (expression[3], MAX_INTENSITY, "expression_intensity2"),
            (expression[4], 1, "init_face"),
            (expression[5], 1, "expression_def"),
        )
        for value, top, name in checks:
            if not 0 <= value <= top:
                self._error(f"{name} must be in 0..{top}, found {value}", number)
                return False
        return True

    def finish(self, last_line: int) -> None:
        if not self.seen_content:
            self._report(Problem("error", "empty file: no header and no frames", self.filename))
            return
        if self._pending is not None:
            self._error(
                "mask line without its value line (is the file truncated?)", self._pending[1]
            )
            self._pending = None
        declared = self.variant.header_frame_count
        if declared is not None and declared != self._frames:
            span = (
                None
                if self._previous_number is None
                else self._previous_number - self.variant.first_frame_number + 1
            )
            if declared != span:
                self._report(
                    Problem(
                        "error" if self.strict else "warning",
                        f"header says {declared} frames, the file has {self._frames}",
                        self.filename,
                        self.header.line if self.header else None,
                    )
                )


def viseme_record(numbers: list[int]) -> list[int]:
    """FAP 1 as (select1, select2, blend, def), from 4 values or from the 1-value variants."""
    if len(numbers) == 4:
        return numbers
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
        return numbers
    (code,) = numbers
    # One value (Greta's writer, VREng): the expression itself, at full intensity.
    return [code, MAX_INTENSITY if code else 0, 0, 0, 0, 0]


def decode_lines(
    lines: Iterable[str],
    filename: str | None,
    *,
    strict: bool = False,
    v20_scaling: bool = False,
    report: Report | None = None,
    collect_errors: bool = False,
    on_header: Callable[[LineDecoder], None] | None = None,
) -> Iterator[Frame]:
    """Yield the frames of a .fap file given as an iterable of lines (with or without line ends).

    ``on_header`` is called once, as soon as the header (or its absence) is known.
    """
    decoder = LineDecoder(
        filename,
        strict=strict,
        v20_scaling=v20_scaling,
        report=report,
        collect_errors=collect_errors,
    )
    number = 0
    told = on_header is None
    for number, raw in enumerate(lines, start=1):
        frame = decoder.feed(number, raw[:-1] if raw.endswith("\n") else raw)
        if not told and decoder.seen_content:
            told = True
            on_header(decoder)
        if frame is not None:
            yield frame
    decoder.finish(number)
    if not told:
        on_header(decoder)
