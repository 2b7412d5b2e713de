"""Reading, streaming, validating and writing FAP streams.

>>> import fapstream
>>> stream = fapstream.read(text="2.1 demo 25 1\\n" + "0 0 1" + " 0" * 65 + "\\n0 512\\n")
>>> stream.values[0, 2]   # FAP 3, open_jaw
512
"""

from __future__ import annotations

import io
import itertools
import os
import warnings
from collections.abc import Iterator
from typing import IO

import numpy as np

from fapstream._engine import Block, block_of, decode
from fapstream._lines import DEFAULT_FPS, Frame, Header, LineDecoder
from fapstream._source import Source, open_pieces, whole_lines
from fapstream.atomic import atomic_output
from fapstream.errors import FapFormatError, FapFormatWarning, Problem
from fapstream.stream import FapStream, Variant
from fapstream.tables import FAPS, NUM_FAPS

__all__ = ["read", "iter_frames", "FrameReader", "validate", "write", "format_stream"]


def read(
    source: Source | None = None,
    *,
    text: str | None = None,
    strict: bool = False,
    v20_scaling: bool = False,
) -> FapStream:
    """Decode a whole .fap stream.

    Parameters
    ----------
    source : path or file object
        A path, or a text or binary file object opened for reading.
    text : str, keyword only
        The file's content as a string, instead of ``source``.
    strict : bool
        Reject every departure from the standard form (comments, blank lines, CRLF or CR line
        ends, a BOM, tabs, 69 mask flags, one-value FAP 1/FAP 2, no header, a version other than
        2.1, a sequence name of more than one word, frame numbers not 0, 1, 2, ..., a header frame
        count that disagrees, a last line cut inside a number) instead of reading it.
    v20_scaling : bool
        For files whose header says version 2.0, divide low-level values by 20, as VREng does.

    Every variant of the format seen in real files is read without being told which it is; the
    returned stream's ``variant`` says what was found. A header whose frame count disagrees with
    the frames present, or a file that ends inside a number with no line end, gives a
    `FapFormatWarning`.

    Raises
    ------
    FapFormatError
        With the file name, the line and what was expected; also for a compressed or UTF-16 file.
    """
    stream, problems = _read(source, text, strict, v20_scaling, kernel=True)
    for problem in problems:
        warnings.warn(str(problem), FapFormatWarning, stacklevel=2)
    return stream


def _read(
    source: Source | None, text: str | None, strict: bool, v20_scaling: bool, kernel: bool
) -> tuple[FapStream, list[Problem]]:
    """The stream and the warnings to give; ``kernel=False`` for the line decoder alone."""
    opened = open_pieces(source, text)
    warned: list[Problem] = []
    decoder = LineDecoder(
        opened.filename, strict=strict, v20_scaling=v20_scaling, report=_warnings_into(warned)
    )
    # Read in pieces, like iter_frames: the file's text is never in memory whole, only the arrays.
    try:
        parts = list(decode(whole_lines(opened.pieces), decoder, opened.decode_line, kernel=kernel))
    finally:
        opened.close()
    return _stack(parts, decoder.header, decoder.variant), warned


def _warnings_into(found: list[Problem]):
    def keep(problem: Problem) -> None:
        if problem.severity == "warning":
            found.append(problem)

    return keep


def _stack(parts: list[Frame | Block], header: Header | None, variant: Variant) -> FapStream:
    blocks: list[Block] = []
    singles: list[Frame] = []
    for part in parts:
        if isinstance(part, Frame):
            singles.append(part)
            continue
        if singles:
            blocks.append(block_of(singles))
            singles = []
        blocks.append(part)
    if singles or not blocks:
        blocks.append(block_of(singles))
    whole = Block(*(np.concatenate(column) for column in zip(*blocks, strict=True)))
    return FapStream(
        frame_numbers=whole.numbers,
        mask=whole.mask,
        values=whole.values,
        viseme=whole.viseme,
        expression=whole.expression,
        fps=header.fps if header else DEFAULT_FPS,
        name=header.name if header else "",
        version=header.version if header else "2.1",
        variant=variant,
    )


class FrameReader:
    """Frames of a .fap stream, one at a time, in constant memory (see `iter_frames`).

    ``header`` is known as soon as the reader exists (``None`` for a headerless file); ``variant`` is
    complete once the frames have been read to the end. Reading to the end, or leaving a ``with``
    block, closes the file.
    """

    def __init__(
        self,
        source: Source | None = None,
        *,
        text: str | None = None,
        strict: bool = False,
        v20_scaling: bool = False,
    ) -> None:
        opened = open_pieces(source, text)
        self.filename = opened.filename
        self._close = opened.close
        self._decoder = LineDecoder(
            opened.filename, strict=strict, v20_scaling=v20_scaling, report=_warn
        )
        self._parts = decode(whole_lines(opened.pieces), self._decoder, opened.decode_line)
        # Decode up to the first frame now, so that the header is known (and a broken header
        # raises) as soon as the reader exists.
        try:
            self._first = next(self._parts, None)
        except BaseException:
            self.close()
            raise

    @property
    def header(self) -> Header | None:
        return self._decoder.header

    @property
    def variant(self) -> Variant:
        return self._decoder.variant

    @property
    def fps(self) -> float:
        return self.header.fps if self.header else DEFAULT_FPS

    def __iter__(self) -> Iterator[Frame]:
        try:
            first, self._first = self._first, None
            parts = self._parts if first is None else itertools.chain((first,), self._parts)
            for part in parts:
                if isinstance(part, Frame):
                    yield part
                else:
                    yield from part.frames()
        finally:
            self.close()

    def close(self) -> None:
        if self._close is not None:
            self._close()
            self._close = None

    def __enter__(self) -> FrameReader:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _warn(problem: Problem) -> None:
    if problem.severity == "warning":
        warnings.warn(str(problem), FapFormatWarning, stacklevel=4)


def iter_frames(
    source: Source | None = None,
    *,
    text: str | None = None,
    strict: bool = False,
    v20_scaling: bool = False,
) -> FrameReader:
    """Stream the frames of a .fap file one at a time, in memory that does not grow with the file.

    Reads the same variants as `read` and raises the same `FapFormatError` (when the bad line is
    reached). Each item is a `Frame` with ``number``, ``mask`` (68,), ``values`` (68,), ``viseme``
    (4,) and ``expression`` (6,): what that frame transmits. To apply the hold rule on the fly, keep
    the last transmitted value of each FAP (`fapstream.Holder` does exactly that).
    """
    return FrameReader(source, text=text, strict=strict, v20_scaling=v20_scaling)


class Holder:
    """Applies the hold rule to frames as they arrive: untransmitted FAPs keep their last value."""

    def __init__(self) -> None:
        self.values = np.zeros(NUM_FAPS, np.int32)
        self.viseme = np.zeros(4, np.int32)
        self.expression = np.zeros(6, np.int32)

    def update(self, frame: Frame) -> Holder:
        self.values[frame.mask] = frame.values[frame.mask]
        if frame.mask[0]:
            self.viseme[:] = frame.viseme
        if frame.mask[1]:
            self.expression[:] = frame.expression
        return self


def validate(
    source: Source | None = None,
    *,
    text: str | None = None,
    strict: bool = False,
    v20_scaling: bool = False,
) -> list[Problem]:
    """Every problem in a .fap stream, each with its line, without stopping at the first.

    Errors (the file cannot be decoded as written) and warnings (it disagrees with itself) are
    always listed; departures from the standard form are listed as errors under ``strict`` and
    left out otherwise; values outside a FAP's usual range (`fapstream.FAP.range`) are notes.
    """
    problems: list[Problem] = []

    def report(problem: Problem) -> None:
        if problem.severity != "deviation":
            problems.append(problem)

    try:
        opened = open_pieces(source, text)
    except FapFormatError as error:
        return [Problem("error", error.message, error.filename, error.line)]
    decoder = LineDecoder(
        opened.filename,
        strict=strict,
        v20_scaling=v20_scaling,
        report=report,
        collect_errors=True,
    )
    try:
        for part in decode(whole_lines(opened.pieces), decoder, opened.decode_line):
            if isinstance(part, Frame):
                _range_notes(
                    part.mask[None], part.values[None], [part.line], opened.filename, problems
                )
            else:
                _range_notes(part.mask, part.values, part.lines, opened.filename, problems)
    except FapFormatError as error:  # a header that cannot be read, or a file that is not text
        problems.append(Problem("error", error.message, error.filename, error.line))
    finally:
        opened.close()
    return problems


def _usual_ranges() -> tuple[np.ndarray, np.ndarray]:
    low = np.full(NUM_FAPS, np.iinfo(np.int64).min)
    high = np.full(NUM_FAPS, np.iinfo(np.int64).max)
    for column in range(2, NUM_FAPS):
        limits = FAPS[column + 1].range
        if limits is not None:
            low[column], high[column] = limits
    return low, high


_USUAL_LOW, _USUAL_HIGH = _usual_ranges()


def _range_notes(mask, values, lines, filename: str | None, problems: list[Problem]) -> None:
    """Notes for the values outside their FAP's usual range in frames (``mask``, ``values``)."""
    outside = mask & ((values < _USUAL_LOW) | (values > _USUAL_HIGH))
    if not outside.any():
        return
    for row, column in zip(*np.nonzero(outside), strict=True):
        fap = FAPS[int(column) + 1]
        problems.append(
            Problem(
                "note",
                f"{fap.name} (FAP {fap.number}) = {int(values[row, column])} is outside "
                f"its usual range {fap.range[0]}..{fap.range[1]}",
                filename,
                int(lines[row]),
            )
        )


# -- writing ---------------------------------------------------------------------------------------


def format_stream(stream: FapStream) -> str:
    """The stream in the standard text form: header, 68 flags, 4/6 values for FAP 1/FAP 2."""
    out = io.StringIO()
    _write_to(stream, out)
    return out.getvalue()


def write(stream: FapStream, target: str | os.PathLike | IO[str]) -> None:
    """Write ``stream`` in the standard layout (version 2.1, 68 flags, 4/6 high-level values).

    A path is written atomically: to a temporary file beside it, then renamed, so that a failure
    leaves no half-written file. ``read(write(s))`` gives back ``s``, so the name and the frame
    numbers are kept as they are; write `fapstream.standard_form(s)` for a file that passes
    ``validate(strict=True)``. A name with ``#`` (which would start a comment) is a ValueError.
    """
    if hasattr(target, "write"):
        _write_to(stream, target)
        return
    with atomic_output(target) as handle:
        _write_to(stream, handle)


def _write_to(stream: FapStream, out: IO[str]) -> None:
    if "#" in stream.name:
        raise ValueError(f"sequence name {stream.name!r}: '#' would start a comment in the file")
    fps = int(stream.fps) if float(stream.fps).is_integer() else repr(stream.fps)
    out.write(f"2.1 {stream.name} {fps} {len(stream)}\n")
    if not len(stream):
        return
    # One block of rows per distinct mask, so that formatting is vectorised per block.
    distinct, of_frame = np.unique(stream.mask, axis=0, return_inverse=True)
    of_frame = of_frame.reshape(-1)
    lines = [""] * (2 * len(stream))
    for m, mask in enumerate(distinct):
        rows = np.flatnonzero(of_frame == m)
        mask_line = " ".join("1" if flag else "0" for flag in mask)
        parts = [stream.frame_numbers[rows, None]]
        if mask[0]:
            parts.append(stream.viseme[rows])
        if mask[1]:
            parts.append(stream.expression[rows])
        parts.append(stream.values[rows][:, np.flatnonzero(mask[2:]) + 2])
        block = np.concatenate([p.astype(np.int64) for p in parts], axis=1)
        for row, numbers in zip(rows, block.tolist(), strict=True):
            lines[2 * row] = mask_line
            lines[2 * row + 1] = " ".join(map(str, numbers))
    out.write("\n".join(lines))
    out.write("\n")
