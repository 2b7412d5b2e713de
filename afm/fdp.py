"""Feature-point (FDP) files: the project's text format, and Xface's XML .fdp.

The text format, one point a line, ``#`` starting a comment::

    2.1 1234               # vertex 1234 of the mesh file (its own vertex order, 0-based)
    3.5 2210 part=eye_l    # vertex 2210 of part eye_l
    3.6 -31.5 38.2 60.1    # a position: snapped to the nearest vertex (of all parts)
    9.3 0.0 -2.0 98.0 part=skin

Reading gives plain `FdpEntry` records; `resolve_fdps` maps them onto a mesh's parts, snapping
positions to vertices and refusing a snap that lands too far away (a pupil belongs on the eyeball,
not on the eyelid).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from xml.parsers import expat

import numpy as np

import fapstream
from afm.errors import FDPError
from fapstream.atomic import atomic_output

_NAME = re.compile(r"\d+\.\d+")
_INDEX = re.compile(r"[0-9]{1,10}")
_MAX_INDEX = 2**31 - 1


@dataclass(frozen=True)
class FdpEntry:
    """One line of an FDP file: a point given by vertex index or by position, maybe on a part."""

    name: str
    index: int | None = None
    position: tuple[float, float, float] | None = None
    part: str | None = None
    line: int | None = None


@dataclass
class FdpFile:
    """What an FDP file holds: its entries, and FAPU values if the file stores them (Xface)."""

    path: str
    entries: list[FdpEntry]
    fapu: dict[str, float] | None = None


@dataclass
class Resolved:
    """Feature points on a mesh: name -> (part, vertex index), and how far each snap went."""

    fdps: dict[str, tuple[str, int]]
    snapped: dict[str, float] = field(default_factory=dict)


def read_fdp(path: str | os.PathLike) -> FdpFile:
    """Read an FDP file: the project's text format, or Xface's XML (``<xfdp>``).

    Raises `FDPError` (a `ValueError`), naming the file and, where there is one, the line, for
    anything it cannot use: an unreadable file or XML, a name that is not an MPEG-4 feature
    point, a point given twice, a vertex index that is not a whole number from 0 to 2**31 - 1 in
    ASCII digits, a position or FAPU value that is not a finite number, a line of the wrong
    shape. Whether an index or position lands on the mesh is `resolve_fdps`' check.
    """
    path = Path(path)
    name = str(path)
    try:
        data = path.read_bytes()
    except OSError as error:
        raise FDPError(f"cannot read: {error.strerror}", name) from None
    # UTF-16 would otherwise read as a first "point" of garbled bytes
    if data[:2] in (b"\xff\xfe", b"\xfe\xff") or b"\x00" in data[:4096]:
        raise FDPError("UTF-16 text or a binary file, not UTF-8 text: save it as UTF-8", name)
    text = data.decode("utf-8-sig", errors="replace")
    if text.lstrip().startswith("<"):
        return _read_xface(text, name)
    return FdpFile(name, parse_fdp_text(text, name))


def parse_fdp_text(text: str, filename: str = "<text>") -> list[FdpEntry]:
    entries: list[FdpEntry] = []
    seen: dict[str, int] = {}
    for number, raw in enumerate(text.splitlines(), start=1):
        fields = raw.split("#", 1)[0].split()
        if not fields:
            continue
        point, *rest = fields
        part = None
        if rest and rest[-1].startswith("part="):
            part = rest.pop()[len("part=") :]
            if not part:
                raise FDPError("part= needs a part name", filename, number)
        _check_name(point, filename, number)
        if point in seen:
            raise FDPError(
                f"feature point {point} is given twice (first at line {seen[point]})",
                filename,
                number,
            )
        seen[point] = number
        if len(rest) == 1:
            index = _vertex_index(point, rest[0], filename, number)
            entries.append(FdpEntry(point, index=index, part=part, line=number))
        elif len(rest) == 3:
            try:
                position = tuple(float(x) for x in rest)
            except ValueError:
                raise FDPError(
                    f"{point}: expected x y z, found {' '.join(rest)!r}", filename, number
                ) from None
            if not all(np.isfinite(position)):
                raise FDPError(f"{point}: the position must be finite", filename, number)
            entries.append(FdpEntry(point, position=position, part=part, line=number))
        else:
            raise FDPError(
                f"{point}: expected '<vertex index>' or '<x> <y> <z>' (and optionally part=<name>), "
                f"found {len(rest)} value(s)",
                filename,
                number,
            )
    return entries


def _vertex_index(point: str, token: str, filename: str, line: int) -> int:
    # ASCII only: str.isdigit and \d accept "²" and other scripts' digits, which int() refuses or
    # reads; a Part's indices are int32, and a longer token would hit int()'s digit limit.
    if not _INDEX.fullmatch(token) or int(token) > _MAX_INDEX:
        raise FDPError(
            f"{point}: expected a vertex index (a whole number from 0 to {_MAX_INDEX}), "
            f"found {token!r:.40}",
            filename,
            line,
        )
    return int(token)


def _check_name(point: str, filename: str, line: int | None) -> None:
    if not _NAME.fullmatch(point) or point not in fapstream.FDPS:
        raise FDPError(f"{point!r} is not an MPEG-4 feature point (2.1 .. 11.6)", filename, line)


def _read_xface(text: str, filename: str) -> FdpFile:
    """Xface's ``.fdp`` (XML, version 0.2): ``<fdp name= index= affects=>`` and ``<fapu .../>``.

    Read with expat itself rather than ElementTree, which keeps no line numbers for errors.
    """
    found: list[tuple[str, dict[str, str], int]] = []
    parser = expat.ParserCreate()

    def start(tag: str, attributes: dict[str, str]) -> None:
        if tag in ("fdp", "fapu"):
            found.append((tag, attributes, parser.CurrentLineNumber))

    parser.StartElementHandler = start
    try:
        parser.Parse(text, True)
    except expat.ExpatError as error:
        raise FDPError(f"not a readable XML file: {error}", filename, error.lineno) from None
    entries = []
    seen: dict[str, int] = {}
    fapu = None
    for tag, attributes, line in found:
        if tag == "fapu":
            if fapu is None:
                fapu = _xface_fapu(attributes, filename, line)
            continue
        point = attributes.get("name", "")
        _check_name(point, filename, line)
        if point in seen:
            raise FDPError(
                f"feature point {point} is given twice (first at line {seen[point]})",
                filename,
                line,
            )
        seen[point] = line
        index = _vertex_index(point, attributes.get("index", ""), filename, line)
        entries.append(
            FdpEntry(point, index=index, part=attributes.get("affects") or None, line=line)
        )
    return FdpFile(filename, entries, fapu)


def _xface_fapu(attributes: dict[str, str], filename: str, line: int) -> dict[str, float]:
    try:
        fapu = {key: float(value) for key, value in attributes.items()}
    except ValueError:
        fapu = {}
    if len(fapu) != len(attributes) or not all(np.isfinite(list(fapu.values()))):
        raise FDPError(
            f"<fapu> values must be finite numbers, found {attributes!r:.80}", filename, line
        )
    return fapu


def resolve_fdps(
    fdp_file: FdpFile,
    parts: dict,
    file_index: list[tuple[str, int]] | None = None,
    max_distance: float | None = None,
) -> Resolved:
    """Map FDP entries onto parts.

    A vertex index without ``part=`` counts in the mesh file's own vertex order (``file_index``
    maps it to a part); with ``part=`` it counts within that part. A position snaps to the nearest
    vertex of the named part, or of every part; the snap is refused if the point is farther from
    that vertex than ``max_distance`` (default: the longest edge at the vertex, i.e. the point
    must lie within the vertex's own ring of triangles).
    """
    fdps: dict[str, tuple[str, int]] = {}
    snapped: dict[str, float] = {}
    name = fdp_file.path
    for entry in fdp_file.entries:
        if entry.part is not None and entry.part not in parts:
            raise FDPError(
                f"{entry.name}: no part named {entry.part!r} (parts: {', '.join(parts)})",
                name,
                entry.line,
            )
        if entry.index is not None:
            fdps[entry.name] = _by_index(entry, parts, file_index, name)
            continue
        candidates = [entry.part] if entry.part else list(parts)
        best = None
        for part_name in candidates:
            vertices = parts[part_name].vertices.astype(np.float64)
            if not len(vertices):
                continue
            distances = np.linalg.norm(vertices - np.asarray(entry.position), axis=1)
            index = int(np.argmin(distances))
            if best is None or distances[index] < best[2]:
                best = (part_name, index, float(distances[index]))
        if best is None:
            raise FDPError(f"{entry.name}: no vertices to snap to", name, entry.line)
        part_name, index, distance = best
        limit = max_distance if max_distance is not None else _ring_size(parts[part_name], index)
        if distance > limit:
            raise FDPError(
                f"{entry.name}: the nearest vertex (part {part_name!r}, vertex {index}) is {distance:.4g} "
                f"away, farther than {limit:.4g}: is the point on the right part? "
                "(name one with part=<name>)",
                name,
                entry.line,
            )
        fdps[entry.name] = (part_name, index)
        snapped[entry.name] = distance
    return Resolved(fdps, snapped)


def _by_index(entry: FdpEntry, parts: dict, file_index, name: str) -> tuple[str, int]:
    if entry.part is not None:
        count = len(parts[entry.part])
        if entry.index >= count:
            raise FDPError(
                f"{entry.name}: vertex {entry.index} is out of range (part {entry.part!r} has {count})",
                name,
                entry.line,
            )
        return entry.part, entry.index
    if file_index is None:
        if len(parts) != 1:
            raise FDPError(
                f"{entry.name}: several parts; name one with part=<name>", name, entry.line
            )
        only = next(iter(parts))
        file_index = [(only, i) for i in range(len(parts[only]))]
    if entry.index >= len(file_index) or file_index[entry.index][1] < 0:
        raise FDPError(
            f"{entry.name}: vertex {entry.index} is out of range "
            f"(the mesh has {len(file_index)} vertices)"
            if entry.index >= len(file_index)
            else f"{entry.name}: vertex {entry.index} belongs to no face of the mesh",
            name,
            entry.line,
        )
    return file_index[entry.index]


def _ring_size(part, index: int) -> float:
    triangles = part.triangles[(part.triangles == index).any(axis=1)]
    if not len(triangles):
        return 0.0
    corners = part.vertices[triangles].astype(np.float64)
    return float(np.linalg.norm(corners - part.vertices[index], axis=2).max())


def write_fdp(
    fdps: dict[str, tuple[str, int]],
    path: str | os.PathLike,
    positions: dict[str, np.ndarray] | None = None,
    header: str = "",
) -> None:
    """Write feature points as ``<name> <vertex> part=<part>`` lines (atomically), in FDP order."""
    order = {name: i for i, name in enumerate(fapstream.FDPS)}
    with atomic_output(path) as handle:
        for line in header.splitlines():
            handle.write(f"# {line}\n")
        for point in sorted(fdps, key=order.__getitem__):
            part, index = fdps[point]
            comment = ""
            if positions is not None and point in positions:
                x, y, z = positions[point]
                comment = f"  # {x:.4f} {y:.4f} {z:.4f}"
            handle.write(f"{point} {index} part={part}{comment}\n")
