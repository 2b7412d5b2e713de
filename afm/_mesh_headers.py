"""OFF and PLY headers checked against the file before meshio reads it.

meshio skips blank and comment lines with ``while True: readline()``: a header cut short (no
counts line in an OFF file, no ``end_header`` in a PLY file) loops for ever. It also believes the
counts: a PLY file that claims a billion faces loops a billion times. Here a header must be
complete, and its counts must fit in the file's bytes (a vertex or face takes at least one).
"""

from __future__ import annotations

import re

from afm.errors import MeshError

_PLY_ELEMENT = re.compile(rb"element\s+(\S+)\s+(\S+)")
#: A line that is ``end_header`` and nothing else (meshio strips the lines it reads).
_PLY_END = re.compile(rb"(?m)^[ \t\r\f\v]*end_header[ \t\r\f\v]*$")


def check_header(data: bytes, suffix: str, filename: str) -> None:
    """Raise `MeshError` for an OFF or PLY ``data`` whose header meshio could not get through."""
    if suffix == ".off":
        _check_off(data, filename)
    elif suffix == ".ply":
        _check_ply(data, filename)


def _check_off(data: bytes, filename: str) -> None:
    # as meshio reads it: text lines (universal newlines), stripped, "#" a comment
    text = data.decode("utf-8", "replace").replace("\r\n", "\n").replace("\r", "\n")
    first, *rest = text.split("\n")
    if first.strip() != "OFF":
        return  # meshio says what is wrong
    lines = (line.strip() for line in rest)
    counts = next((line for line in lines if line and line[0] != "#"), None)
    if counts is None:
        raise MeshError("the OFF header is cut short (no vertex and face counts)", filename)
    numbers = counts.split()[:2]
    if len(numbers) == 2 and all(_small_count(n) for n in numbers):
        _fits([int(n) for n in numbers], len(data), filename)


def _check_ply(data: bytes, filename: str) -> None:
    if data.split(b"\n", 1)[0].strip() != b"ply":
        return  # meshio says what is wrong
    end = _PLY_END.search(data)
    if end is None:
        raise MeshError("the PLY header is cut short (no end_header line)", filename)
    counts = []
    for line in data[: end.start()].split(b"\n"):
        match = _PLY_ELEMENT.match(line.strip())
        if match and _small_count(match.group(2).decode("latin-1")):
            counts.append(int(match.group(2)))
    _fits(counts, len(data), filename)


def _small_count(token: str) -> bool:
    # ASCII digits only (int() reads other scripts' digits), and short enough for int()
    return token.isascii() and token.isdigit() and len(token) <= 18


def _fits(counts: list[int], size: int, filename: str) -> None:
    if sum(counts) > size:
        raise MeshError(
            f"the header claims {' + '.join(map(str, counts))} elements, more than a file of "
            f"{size} bytes can hold",
            filename,
        )
