"""One ``.npy`` array read from a stream in chunks, its header checked before any data is read.

`numpy.load` allocates whatever shape a header claims and, on a zip member, first needs the
member's bytes as one buffer: a header that lies, or a member near the size limit, then costs
twice the limit or more. Here the header is read and checked (dtype, shape, bytes left in the
budget) before the array is allocated once, and the data is copied into it a chunk at a time.
"""

from __future__ import annotations

import io
import math
import struct
from typing import IO

import numpy as np

#: Bytes copied at a time: with zipfile's own buffers, a read needs about 7 times this beyond
#: the array itself.
CHUNK = 1 << 16
#: numpy's own bound on a header's length (it refuses longer ones as unsafe).
_MAX_HEADER = 10_000
_MAGIC = b"\x93NUMPY"


class NpyError(ValueError):
    """What is wrong with a member's ``.npy`` content (the caller names the member)."""


def read_npy(handle: IO[bytes], dtype: np.dtype, shape: tuple[int, ...], budget: int) -> np.ndarray:
    """The array in ``handle``: exactly ``dtype``, ``shape`` (``-1`` matches any length), C order,
    at most ``budget`` bytes, and nothing after it in the stream."""
    found_shape, fortran, found_dtype = _header(handle)
    if found_dtype != dtype:
        raise NpyError(f"has dtype {found_dtype}, expected {dtype}")
    if len(found_shape) != len(shape) or any(
        want not in (-1, got) or got < 0 for want, got in zip(shape, found_shape, strict=True)
    ):
        wanted = "(" + ", ".join("n" if s == -1 else str(s) for s in shape) + ")"
        raise NpyError(f"has shape {found_shape}, expected {wanted}")
    if fortran and len(found_shape) > 1:
        raise NpyError("is stored in Fortran order (afmplay writes and reads C order)")
    size = math.prod(found_shape) * dtype.itemsize
    if size > budget:
        raise NpyError(
            f"would unpack to {size} bytes, over the limit for the whole model "
            "(pass a larger max_bytes to load it)"
        )
    array = np.empty(found_shape, dtype)
    target = memoryview(array.reshape(-1).view(np.uint8))
    done = 0
    while done < size:
        chunk = handle.read(min(CHUNK, size - done))
        if not chunk:
            raise NpyError(f"is truncated ({done} of {size} data bytes)")
        target[done : done + len(chunk)] = chunk
        done += len(chunk)
    # Reading on to the end also makes zipfile check the member's CRC.
    if handle.read(1):
        raise NpyError("has bytes after its array")
    return array


def _header(handle: IO[bytes]) -> tuple[tuple[int, ...], bool, np.dtype]:
    magic = _exactly(handle, 8, "the magic string")
    if magic[:6] != _MAGIC:
        raise NpyError("is not a .npy array (no NUMPY magic string)")
    version = (magic[6], magic[7])
    if version not in ((1, 0), (2, 0)):
        raise NpyError(f"is .npy format version {version[0]}.{version[1]} (1.0 and 2.0 are read)")
    length_format = "<H" if version == (1, 0) else "<I"
    raw_length = _exactly(handle, struct.calcsize(length_format), "the header length")
    (length,) = struct.unpack(length_format, raw_length)
    if length > _MAX_HEADER:
        raise NpyError(f"has a {length}-byte header (implausibly long)")
    text = _exactly(handle, length, "the header")
    reader = (
        np.lib.format.read_array_header_1_0
        if version == (1, 0)
        else np.lib.format.read_array_header_2_0
    )
    try:
        return reader(io.BytesIO(raw_length + text))
    except Exception as error:  # numpy raises several kinds for a broken header
        raise NpyError(f"has a broken .npy header ({error})") from None


def _exactly(handle: IO[bytes], count: int, what: str) -> bytes:
    data = handle.read(count)
    if len(data) != count:
        raise NpyError(f"is truncated (in {what})")
    return data
