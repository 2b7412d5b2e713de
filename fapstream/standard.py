"""The standard form of a stream: what `fapstream convert` writes and `validate --strict` passes.

`write` keeps a stream as it is (``read(write(s)) == s``), with its frame numbers and its name;
`standard_form` first makes those what the standard form has, without changing how it plays.
"""

from __future__ import annotations

import numpy as np

from fapstream.stream import FapStream

#: The most frames `standard_form` adds in place of skipped frame numbers (11 hours at 25 fps).
MAX_FILLED_FRAMES = 1_000_000


def standard_form(stream: FapStream) -> FapStream:
    """``stream`` with frame numbers 0, 1, 2, ..., a one-word name and version 2.1.

    Skipped frame numbers are filled with frames that transmit nothing, so that every FAP holds its
    value there, as it did in the gap: the stream plays exactly as before. Blanks in the name become
    ``_`` (so do ``#``, which would start a comment). Raises ValueError if the gaps add up to more
    than `MAX_FILLED_FRAMES` frames.
    """
    numbers = stream.frame_numbers
    span = int(numbers[-1]) - int(numbers[0]) + 1 if len(numbers) else 0
    missing = span - len(numbers)
    if missing > MAX_FILLED_FRAMES:
        raise ValueError(
            f"the frame numbers skip {missing} frames in all: too many to fill with empty frames "
            f"(at most {MAX_FILLED_FRAMES:,})"
        )
    rows = numbers - numbers[0] if len(numbers) else numbers

    def spread(array: np.ndarray) -> np.ndarray:
        out = np.zeros((span, array.shape[1]), array.dtype)
        out[rows] = array
        return out

    return FapStream(
        frame_numbers=np.arange(span, dtype=np.int64),
        mask=spread(stream.mask),
        values=spread(stream.values),
        viseme=spread(stream.viseme),
        expression=spread(stream.expression),
        fps=stream.fps,
        name=one_word(stream.name),
        version="2.1",
    )


def one_word(name: str) -> str:
    """A sequence name as one word: blanks and ``#`` become ``_``."""
    return "_".join(name.replace("#", " ").split()) or "untitled"
