"""Whether an output file is complete, for ``--resume``: a check of its structure, not its age.

Every writer in the project publishes a file only when it is whole (by renaming a temporary
file), so a file at an output's path is normally complete; these checks also catch files cut
short by other means (a full disk under another program, a copy interrupted).
"""

from __future__ import annotations

import os
import struct
import zipfile
from pathlib import Path


def is_complete(path: str | os.PathLike) -> bool:
    """True when ``path`` exists and looks whole for its kind (by suffix): an MP4 whose boxes
    tile the file and include the movie header, a GIF ending in its trailer, a zip (.afm, .glb
    is checked as glTF) whose central directory reads, a JSON file that parses, a folder of
    ``frame_*.png`` with no gap; any other file when it is not empty."""
    path = Path(path)
    try:
        if path.is_dir():
            return _complete_frames(path)
        if not path.is_file() or path.stat().st_size == 0:
            return False
        check = _CHECKS.get(path.suffix.lower())
        return True if check is None else check(path)
    except OSError:
        return False


def _complete_mp4(path: Path) -> bool:
    size = path.stat().st_size
    seen = set()
    with open(path, "rb") as handle:
        offset = 0
        while offset < size:
            handle.seek(offset)
            header = handle.read(16)
            if len(header) < 8:
                return False
            length, kind = struct.unpack(">I4s", header[:8])
            if length == 1:  # a 64-bit size follows
                if len(header) < 16:
                    return False
                length = struct.unpack(">Q", header[8:16])[0]
            elif length == 0:  # the box runs to the end of the file
                length = size - offset
            if length < 8 or offset + length > size:
                return False
            seen.add(kind)
            offset += length
    return {b"ftyp", b"moov", b"mdat"} <= seen


def _complete_gif(path: Path) -> bool:
    with open(path, "rb") as handle:
        start = handle.read(6)
        handle.seek(-1, os.SEEK_END)
        return start in (b"GIF87a", b"GIF89a") and handle.read(1) == b";"


def _complete_zip(path: Path) -> bool:
    try:
        with zipfile.ZipFile(path) as archive:
            return len(archive.infolist()) > 0
    except (zipfile.BadZipFile, EOFError, ValueError):
        return False


def _complete_json(path: Path) -> bool:
    import json

    try:
        json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, RecursionError):
        return False
    return True


def _complete_glb(path: Path) -> bool:
    with open(path, "rb") as handle:
        header = handle.read(12)
    if len(header) < 12 or header[:4] != b"glTF":
        return False
    return struct.unpack("<I", header[8:12])[0] == path.stat().st_size


def _complete_frames(folder: Path) -> bool:
    names = [entry.name for entry in folder.iterdir()]
    numbers = sorted(
        int(n[6:-4])
        for n in names
        if n.startswith("frame_") and n.endswith(".png") and n[6:-4].isdigit()
    )
    return bool(numbers) and len(numbers) == len(names) and numbers == list(range(len(numbers)))


_CHECKS = {
    ".mp4": _complete_mp4,
    ".gif": _complete_gif,
    ".afm": _complete_zip,
    ".zip": _complete_zip,
    ".json": _complete_json,
    ".glb": _complete_glb,
}
