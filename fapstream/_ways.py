"""Every way fapstream can decode one input, for the tests and the fuzzer that check they agree.

`read` as a user calls it; `read` and `iter_frames` with the compiled kernel on whatever the size
(`kernel_forced`), streaming in pieces of a chosen size; and the line decoder alone (`by_lines`),
the reference.
"""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Iterator

from fapstream import _engine, _source
from fapstream.errors import FapFormatWarning
from fapstream.io import _read, _stack, iter_frames
from fapstream.stream import FapStream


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


def streamed(source: _source.Source | None = None, *, text: str | None = None, **options):
    """`iter_frames`' frames, with its header and variant, as a stream to compare with `read`'s."""
    reader = iter_frames(source, text=text, **options)
    frames = list(reader)
    return _stack(frames, reader.header, reader.variant)


def by_lines(
    source: _source.Source | None = None,
    *,
    text: str | None = None,
    strict: bool = False,
    v20_scaling: bool = False,
) -> FapStream:
    """`read` by the line decoder alone (warning as `read` does)."""
    stream, problems = _read(source, text, strict, v20_scaling, kernel=False)
    for problem in problems:
        warnings.warn(str(problem), FapFormatWarning, stacklevel=2)
    return stream
