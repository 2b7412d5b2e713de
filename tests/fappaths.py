"""Decoding one input every way fapstream can, to check that the ways agree.

The ways: `read` and `iter_frames` as a user calls them, both with the compiled kernel forced on
(and `iter_frames` given pieces of a few frames, so that chunk boundaries fall everywhere), and the
line decoder alone (the reference): `fapstream._ways`.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import fapstream
from fapstream import FapFormatError, FapStream
from fapstream._ways import by_lines, kernel_forced, streamed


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


def _source(data: bytes | str, name: str) -> dict:
    """The keyword that gives ``data`` to a reader: the text, or a file it is written to."""
    if isinstance(data, str):
        return {"text": data}
    Path(name).write_bytes(data)
    return {"source": name}


def outcomes(data: bytes | str, name: str = "<text>", **options) -> dict[str, tuple]:
    """Each way's outcome for ``data`` (text, or a file's bytes written to ``name``)."""
    source = _source(data, name)
    found = {"read": _outcome(lambda: fapstream.read(**source, **options))}
    found["iter_frames"] = _outcome(lambda: streamed(**source, **options))
    # Pieces of a few frames: a chunk boundary falls somewhere new in every few frames.
    with kernel_forced(piece_bytes=max(997, len(data) // 50)):
        found["read, kernel"] = _outcome(lambda: fapstream.read(**source, **options))
        found["iter_frames, kernel"] = _outcome(lambda: streamed(**source, **options))
    found["line decoder"] = _outcome(lambda: by_lines(**source, **options))
    return found


def validations(data: bytes | str, name: str = "<text>", **options) -> dict[str, list[str]]:
    """`validate`'s problems, with and without the kernel."""
    source = _source(data, name)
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
