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

from fapstream import _fast
from fapstream._atomic import atomic_output
from fapstream._lines import DEFAULT_FPS, Frame, Header, LineDecoder, decode_lines
from fapstream.errors import FapFormatError, FapFormatWarning, Problem
from fapstream.stream import FapStream, Variant
from fapstream.tables import FAPS, NUM_FAPS

Source = str | os.PathLike | IO[str] | IO[bytes]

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
        Reject every departure from the standard form (comments, blank lines, CRLF, a BOM, tabs,
        69 mask flags, one-value FAP 1/FAP 2, no header, a version other than 2.1, frame numbers
        not 0, 1, 2, ..., a header frame count that disagrees) instead of reading it.
    v20_scaling : bool
        For files whose header says version 2.0, divide low-level values by 20, as VREng does.

    Every variant of the format seen in real files is read without being told which it is; the
    returned stream's ``variant`` says what was found. A header whose frame count disagrees with
    the frames present gives a `FapFormatWarning`.

    Raises
    ------
    FapFormatError
        With the file name, the line and what was expected.
    """
    filename, content = _read_all(source, text)
    fast = _fast.read_text(content, filename, strict=strict, v20_scaling=v20_scaling)
    if fast is not None:
        stream, problems = fast
    else:
        stream, problems = _read_by_lines(content, filename, strict, v20_scaling)
    for problem in problems:
        if problem.severity == "warning":
            warnings.warn(str(problem), FapFormatWarning, stacklevel=2)
    return stream


def _read_by_lines(
    content: str, filename: str | None, strict: bool, v20_scaling: bool
) -> tuple[FapStream, list[Problem]]:
    problems: list[Problem] = []
    reader = FrameReader(filename, _split_lines(content), strict, v20_scaling, problems.append)
    frames = list(reader)
    return _stack(frames, reader.header, reader.variant), problems


def _stack(frames: list[Frame], header: Header | None, variant: Variant) -> FapStream:
    n = len(frames)

    def column(attribute: str, width: int, dtype) -> np.ndarray:
        if n == 0:
            return np.zeros((0, width), dtype)
        return np.stack([getattr(f, attribute) for f in frames])

    return FapStream(
        frame_numbers=np.array([f.number for f in frames], dtype=np.int64),
        mask=column("mask", NUM_FAPS, bool),
        values=column("values", NUM_FAPS, np.int32),
        viseme=column("viseme", 4, np.int32),
        expression=column("expression", 6, np.int32),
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
        filename: str | None,
        lines,
        strict: bool = False,
        v20_scaling: bool = False,
        report=None,
        collect_errors: bool = False,
        close=None,
    ) -> None:
        self.filename = filename
        self.header: Header | None = None
        self.variant = Variant()
        self._close = close

        def on_header(decoder: LineDecoder) -> None:
            self.header = decoder.header
            self.variant = decoder.variant

        self._frames = decode_lines(
            lines,
            filename,
            strict=strict,
            v20_scaling=v20_scaling,
            report=report if report is not None else _warn,
            collect_errors=collect_errors,
            on_header=on_header,
        )
        # Decode up to the first frame now, so that the header is known (and a broken header
        # raises) as soon as the reader exists.
        try:
            self._first = list(itertools.islice(self._frames, 1))
        except BaseException:
            self.close()
            raise

    @property
    def fps(self) -> float:
        return self.header.fps if self.header else DEFAULT_FPS

    def __iter__(self) -> Iterator[Frame]:
        try:
            first, self._first = self._first, []
            yield from first
            yield from self._frames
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
    filename, lines, close = _open_lines(source, text)
    return FrameReader(filename, lines, strict, v20_scaling, close=close)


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
    try:
        filename, lines, close = _open_lines(source, text)
    except FapFormatError as error:
        return [Problem("error", error.message, error.filename, error.line)]
    try:
        reader = FrameReader(filename, lines, strict, v20_scaling, problems.append, True)
        for frame in reader:
            _range_notes(frame, filename, problems)
    except FapFormatError as error:  # a header that cannot be read ends the file
        problems.append(Problem("error", error.message, error.filename, error.line))
    finally:
        close()
    return [p for p in problems if p.severity != "deviation"]


def _range_notes(frame: Frame, filename: str | None, problems: list[Problem]) -> None:
    for column in np.flatnonzero(frame.mask[2:]) + 2:
        fap = FAPS[int(column) + 1]
        value = int(frame.values[column])
        if fap.range is not None and not fap.range[0] <= value <= fap.range[1]:
            problems.append(
                Problem(
                    "note",
                    f"{fap.name} (FAP {fap.number}) = {value} is outside its usual range "
                    f"{fap.range[0]}..{fap.range[1]}",
                    filename,
                    frame.line,
                )
            )


# -- writing ---------------------------------------------------------------------------------------


def format_stream(stream: FapStream) -> str:
    """The stream in the standard text form: header, 68 flags, 4/6 values for FAP 1/FAP 2."""
    out = io.StringIO()
    _write_to(stream, out)
    return out.getvalue()


def write(stream: FapStream, target: str | os.PathLike | IO[str]) -> None:
    """Write ``stream`` in the standard text form (version 2.1, 68 flags, 4/6 high-level values).

    A path is written atomically: to a temporary file beside it, then renamed, so that a failure
    leaves no half-written file. ``read(write(s))`` gives back ``s``.
    """
    if hasattr(target, "write"):
        _write_to(stream, target)
        return
    with atomic_output(target) as handle:
        _write_to(stream, handle)


def _write_to(stream: FapStream, out: IO[str]) -> None:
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


# -- sources ---------------------------------------------------------------------------------------


def _name_of(source) -> str | None:
    if isinstance(source, (str, os.PathLike)):
        return os.fspath(source)
    name = getattr(source, "name", None)
    return name if isinstance(name, str) else None


def _split_lines(text: str) -> list[str]:
    """Lines as a file iterator gives them: the line end of the last line makes no extra line."""
    lines = text.split("\n")
    if lines[-1] == "":
        lines.pop()
    return lines


def _decode(data: bytes) -> str:
    # utf-8 first (a BOM is kept for the decoder to report); Latin-1 for old Windows names.
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return data.decode("latin-1")


def _read_all(source: Source | None, text: str | None) -> tuple[str | None, str]:
    if (source is None) == (text is None):
        raise TypeError("give a path or file object, or text=...")
    if text is not None:
        return "<text>", text
    filename = _name_of(source)
    if isinstance(source, (str, os.PathLike)):
        try:
            with open(source, "rb") as handle:
                return filename, _decode(handle.read())
        except OSError as error:
            raise FapFormatError(f"cannot read: {error.strerror}", filename) from None
    data = source.read()
    return filename, _decode(data) if isinstance(data, bytes) else data


def _open_lines(source: Source | None, text: str | None):
    """(filename, iterable of lines, close function) for streaming."""
    if (source is None) == (text is None):
        raise TypeError("give a path or file object, or text=...")
    if text is not None:
        return "<text>", iter(_split_lines(text)), lambda: None
    filename = _name_of(source)
    if isinstance(source, (str, os.PathLike)):
        try:
            handle = open(source, "rb")  # noqa: SIM115 (closed by the reader)
        except OSError as error:
            raise FapFormatError(f"cannot read: {error.strerror}", filename) from None
        return filename, (_decode(line) for line in handle), handle.close
    first = source.read(0)
    if isinstance(first, bytes):
        return filename, (_decode(line) for line in source), lambda: None
    return filename, source, lambda: None
