"""Decoding one input every way fapstream can, to check that the ways agree.

The ways: `read` and `iter_frames` as a user calls them, both with the compiled kernel forced on
(and `iter_frames` given pieces of a few bytes, so that every chunk boundary is crossed), and the
line decoder alone (`fapstream.io._read_by_lines`, the reference).
"""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np

import fapstream
from fapstream import FapFormatError, FapStream, _engine, _source


@contextlib.contextmanager
def kernel_forced(piece_bytes: int | None = None) -> Iterator[None]:
    """The kernel on for inputs of any size (and, if given, streaming in pieces that small)."""
    saved = _engine.KERNEL_MIN_BYTES, _source.PIECE_BYTES
    _engine.KERNEL_MIN_BYTES = 0
    if piece_bytes is not None:
        _source.PIECE_BYTES = piece_bytes
    try:
        yield
    finally:
        _engine.KERNEL_MIN_BYTES, _source.PIECE_BYTES = saved


def _outcome(decode) -> tuple:
    """What a decoding gave: the stream (as plain data), its variant and warnings; or the error."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            stream = decode()
        except FapFormatError as error:
            return ("error", str(error))
    return ("ok", *_plain(stream), tuple(str(w.message) for w in caught))


def _plain(stream: FapStream) -> tuple:
    arrays = (stream.frame_numbers, stream.mask, stream.values, stream.viseme, stream.expression)
    return (
        tuple(array.tolist() for array in arrays),
        (stream.fps, stream.name, stream.version),
        tuple(stream.variant.deviations()),
        stream.variant.high_level_layout,
    )


def _streamed(source, options) -> FapStream:
    reader = fapstream.iter_frames(**source, **options)
    frames = list(reader)
    header, variant = reader.header, reader.variant

    def column(name: str, width: int) -> np.ndarray:
        rows = [getattr(f, name) for f in frames]
        return np.array(rows).reshape(len(frames), width)

    return FapStream(
        frame_numbers=np.array([f.number for f in frames], np.int64),
        mask=column("mask", 68),
        values=column("values", 68),
        viseme=column("viseme", 4),
        expression=column("expression", 6),
        fps=header.fps if header else 25.0,
        name=header.name if header else "",
        version=header.version if header else "2.1",
        variant=variant,
    )


def outcomes(data: bytes | str, name: str = "<text>", **options) -> dict[str, tuple]:
    """Each way's outcome for ``data`` (text, or a file's bytes written to ``name``)."""
    if isinstance(data, str):
        source = {"text": data}
        text = data
    else:
        Path(name).write_bytes(data)
        source = {"source": name}
        text = None
    found = {"read": _outcome(lambda: fapstream.read(**source, **options))}
    found["iter_frames"] = _outcome(lambda: _streamed(source, options))
    # Pieces of a few frames: a chunk boundary falls somewhere new in every few frames.
    with kernel_forced(piece_bytes=max(997, len(data) // 50)):
        found["read, kernel"] = _outcome(lambda: fapstream.read(**source, **options))
        found["iter_frames, kernel"] = _outcome(lambda: _streamed(source, options))
    found["line decoder"] = _outcome(lambda: _by_lines(source, text, options))
    return found


def _by_lines(source: dict, text: str | None, options: dict) -> FapStream:
    strict, v20 = options.get("strict", False), options.get("v20_scaling", False)
    if text is not None:
        stream, problems = fapstream.io._read_by_lines(text, "<text>", strict, v20)
    else:
        opened = _source.open_pieces(source["source"], None)
        try:
            stream, problems = fapstream.io._read_opened(opened, strict, v20, kernel=False)
        finally:
            opened.close()
    for problem in problems:
        warnings.warn(str(problem), fapstream.FapFormatWarning, stacklevel=2)
    return stream


def validations(data: bytes | str, name: str = "<text>", **options) -> dict[str, list[str]]:
    """`validate`'s problems, with and without the kernel."""
    source = {"text": data} if isinstance(data, str) else {"source": name}
    if not isinstance(data, str):
        Path(name).write_bytes(data)
    found = {"default": [str(p) for p in fapstream.validate(**source, **options)]}
    with kernel_forced(piece_bytes=max(997, len(data) // 50)):
        found["kernel"] = [str(p) for p in fapstream.validate(**source, **options)]
    return found


def assert_all_agree(data: bytes | str, name: str = "<text>", **options) -> tuple:
    """Every way gives the same outcome (and validate the same problems); returns it."""
    found = outcomes(data, name, **options)
    first = next(iter(found.values()))
    for way, outcome in found.items():
        assert outcome == first, f"{way} disagrees with read:\n{outcome}\n{first}"
    checked = validations(data, name, **options)
    assert checked["kernel"] == checked["default"]
    return first
