"""Decoding a .fap stream's bytes: the compiled kernel for runs of clean frames, the line decoder
for everything else.

`read`, `iter_frames` and `validate` all decode through `decode`. At each frame boundary the kernel
(`_kernel.decode_run`) is given the bytes; it decodes frames until one is not plainly clean, and
the line decoder (`_lines.LineDecoder`, the reference) takes that frame's lines, reporting whatever
is unusual, before the kernel is tried again. Frames come out as `Block`s (the kernel's, many rows
of arrays) and single `Frame`s (the line decoder's), in file order.

Small inputs are decoded by the line decoder alone: loading numba costs more than they take.
Which frames the kernel takes depends only on the bytes and how they come in chunks, never on
timing, so a run can be repeated exactly.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable, Iterator
from typing import NamedTuple

import numpy as np

from fapstream._lines import Frame, LineDecoder
from fapstream.tables import NUM_FAPS

#: Until this much of an input has been seen, it is decoded line by line (tests set it to 0).
KERNEL_MIN_BYTES = 64 * 1024
#: Rows of the kernel's output arrays: a streaming read holds about this many frames at a time.
BLOCK_ROWS = 2048

_LINE_END = re.compile(rb"\r\n|\r|\n")
_LAYOUTS = {None: -1, "standard": 0, "compact": 1}
_MAX_PAUSE = 64


class Block(NamedTuple):
    """Frames decoded by the kernel, as arrays of ``k`` rows (the fields of `Frame`)."""

    numbers: np.ndarray  # (k,) int64
    lines: np.ndarray  # (k,) int64, the line of each frame's value line
    mask: np.ndarray  # (k, 68) bool, read-only
    values: np.ndarray  # (k, 68) int32
    viseme: np.ndarray  # (k, 4) int32
    expression: np.ndarray  # (k, 6) int32

    def frames(self) -> Iterator[Frame]:
        """The rows as frames, each with arrays of its own (so that keeping a few frames does not
        keep their block); as the line decoder does, frames with one mask share it, read-only."""
        masks: dict[bytes, np.ndarray] = {}
        rows = zip(self.mask, self.values, self.viseme, self.expression, strict=True)
        for number, line, (mask, values, viseme, expression) in zip(
            self.numbers.tolist(), self.lines.tolist(), rows, strict=True
        ):
            key = mask.tobytes()
            shared = masks.get(key)
            if shared is None:
                shared = masks[key] = mask.copy()
                shared.setflags(write=False)
            yield Frame(number, shared, values.copy(), viseme.copy(), expression.copy(), line)


def block_of(frames: list[Frame]) -> Block:
    """Single frames as one block (for putting the line decoder's frames beside the kernel's)."""
    return Block(
        np.array([f.number for f in frames], np.int64),
        np.array([f.line for f in frames], np.int64),
        np.array([f.mask for f in frames], bool).reshape(-1, NUM_FAPS),
        np.array([f.values for f in frames], np.int32).reshape(-1, NUM_FAPS),
        np.array([f.viseme for f in frames], np.int32).reshape(-1, 4),
        np.array([f.expression for f in frames], np.int32).reshape(-1, 6),
    )


def decode(
    chunks: Iterable[bytes],
    decoder: LineDecoder,
    decode_line: Callable[[bytes], str],
    *,
    kernel: bool = True,
) -> Iterator[Frame | Block]:
    """The frames of a stream given in chunks that each end at a line end (but the last).

    ``kernel=False`` decodes every line with the line decoder (the reference path).
    """
    engine = _Engine(decoder, decode_line)
    seen = 0
    chunks = iter(chunks)
    data = next(chunks, None)
    while data is not None:
        following = next(chunks, None)
        seen += len(data)
        yield from engine.feed(data, kernel and seen >= KERNEL_MIN_BYTES, following is None)
        if following is not None and engine.carry:
            following = engine.carry + following
        data = following
    decoder.finish()


class _Engine:
    def __init__(self, decoder: LineDecoder, decode_line: Callable[[bytes], str]) -> None:
        self.decoder = decoder
        self.decode_line = decode_line
        self.line = 0  # the number of the last line decoded
        self.carry = b""  # the start of a frame that the next chunk completes
        self._kernel = None
        self._state: np.ndarray | None = None
        self._out: tuple[np.ndarray, ...] | None = None
        self._filled = 0
        # After the kernel stops at once, the line decoder takes a few lines before it is tried
        # again (doubling up to _MAX_PAUSE), so that a file that is all comments costs no more.
        self._pause = 0
        self._next_pause = 1

    def feed(self, data: bytes, use_kernel: bool, last: bool) -> Iterator[Frame | Block]:
        """Decode ``data``: whole lines, and (in the last chunk) a last line without its end.

        Where the kernel stops at the chunk's last line (a frame cut in two by the chunk's end),
        that line is left in ``carry`` for the next chunk, rather than given to the line decoder.
        """
        self.carry = b""
        if use_kernel and self._kernel is None:
            from fapstream import _kernel

            self._kernel = _kernel
            self._state = np.zeros(_kernel.STATE_SIZE, np.int64)
        buf = np.frombuffer(data, np.uint8) if use_kernel else None
        pos, end = 0, len(data)
        # The kernel takes whole lines only: not a last line without its end.
        lines_end = max(data.rfind(b"\n"), data.rfind(b"\r")) + 1
        while pos < end:
            if (
                use_kernel
                and pos < lines_end
                and not self._pause
                and self.decoder.at_frame_boundary
            ):
                block, pos, stopped = self._run(buf, pos, lines_end)
                if block is not None:
                    yield block
                if not stopped:
                    continue
                found = _LINE_END.search(data, pos)
                if not last and found is not None and found.end() == end:
                    self.carry, self._pause = data[pos:], 0
                    return
            found = _LINE_END.search(data, pos)
            if found is None:
                raw, ending, pos = data[pos:], "", end
            else:
                raw, ending, pos = data[pos : found.start()], found.group().decode(), found.end()
            self.line += 1
            self._pause = max(self._pause - 1, 0)
            frame = self.decoder.feed(self.line, self.decode_line(raw), ending)
            if frame is not None:
                yield frame

    def _run(self, buf: np.ndarray, pos: int, end: int) -> tuple[Block | None, int, bool]:
        """Let the kernel decode from ``pos``: (its block or None, where it got to, stopped?)."""
        kernel, state, decoder = self._kernel, self._state, self.decoder
        variant = decoder.variant
        state[kernel.LINE] = self.line
        state[kernel.LAYOUT] = _LAYOUTS[decoder.layout]
        state[kernel.HAS_PREVIOUS] = decoder.previous_number is not None
        state[kernel.PREVIOUS] = decoder.previous_number or 0
        state[kernel.OPTIONS] = (
            kernel.CRLF_SEEN * variant.crlf
            | kernel.CR_SEEN * variant.cr
            | kernel.TABS_SEEN * variant.tabs
            | kernel.FLAGS_69_SEEN * (variant.mask_flags == NUM_FAPS + 1)
            | kernel.SCALE_V20 * decoder.scales_v20
        )
        if self._out is None or self._filled == BLOCK_ROWS:
            self._out = _output_arrays(BLOCK_ROWS)
            self._filled = 0
        start = self._filled
        filled, pos, why = kernel.decode_run(buf, pos, end, state, start, *self._out)
        self._filled = filled
        stopped = why == kernel.STOPPED
        if filled == start:
            self._pause, self._next_pause = self._next_pause, min(2 * self._next_pause, _MAX_PAUSE)
            return None, pos, stopped
        self._next_pause = 1
        self.line = int(state[kernel.LINE])
        decoder.previous_number = int(state[kernel.PREVIOUS])
        decoder.frames += filled - start
        if decoder.scales_v20:
            variant.version_scaled = True
        block = Block(*(array[start:filled] for array in self._out))
        block.mask.setflags(write=False)
        return block, pos, stopped


def _output_arrays(rows: int) -> tuple[np.ndarray, ...]:
    # Fresh arrays each time: the blocks handed out are views of them and stay valid. The kernel
    # writes every field of each row it hands out.
    return (
        np.empty(rows, np.int64),
        np.empty(rows, np.int64),
        np.empty((rows, NUM_FAPS), bool),
        np.empty((rows, NUM_FAPS), np.int32),
        np.empty((rows, 4), np.int32),
        np.empty((rows, 6), np.int32),
    )
