"""Wavefront OBJ, read and written by the project (objects and groups as parts, per-corner UVs).

meshio reads OBJ too, but merges every object and group into one point set and assumes one UV per
vertex; a face mesh needs its objects apart (skin, eyes, teeth) and its seams intact. Parsing returns
plain data; `afm.mesh` builds parts from it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import IO

import numpy as np

from afm.errors import MeshError


@dataclass
class ObjGroup:
    """The faces of one ``o``/``g`` section: polygons as lists of (vertex, uv) file indices."""

    name: str
    faces: list[list[tuple[int, int | None]]] = field(default_factory=list)
    first_line: int = 0


@dataclass
class ObjData:
    vertices: np.ndarray  # (V, 3) float64, file order
    colors: np.ndarray | None  # (V, 3) float64 0..1 (NaN where a vertex line had no r g b)
    uvs: np.ndarray  # (U, 2)
    groups: list[ObjGroup]


def read_obj(handle: IO[str], filename: str) -> ObjData:
    vertices: list[list[float]] = []
    colors: list[list[float] | None] = []
    uvs: list[list[float]] = []
    groups: list[ObjGroup] = []
    current: ObjGroup | None = None
    for number, raw in enumerate(handle, start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        keyword, _, rest = line.partition(" ")
        fields = rest.split()
        try:
            if keyword == "v":
                numbers = [float(x) for x in fields]
                if len(numbers) not in (3, 4, 6, 7):
                    raise MeshError(
                        f"a vertex needs x y z, found {len(numbers)} numbers", filename, number
                    )
                vertices.append(numbers[:3])
                colors.append(numbers[-3:] if len(numbers) >= 6 else None)
            elif keyword == "vt":
                numbers = [float(x) for x in fields]
                if len(numbers) < 2:
                    raise MeshError("a texture coordinate needs u v", filename, number)
                uvs.append(numbers[:2])
            elif keyword in ("o", "g"):
                name = " ".join(fields) or f"group{len(groups)}"
                if current is not None and not current.faces:
                    groups.remove(current)  # an "o" followed by a "g" names one section
                current = ObjGroup(name, first_line=number)
                groups.append(current)
            elif keyword == "f":
                if current is None:
                    current = ObjGroup("mesh", first_line=number)
                    groups.append(current)
                current.faces.append(_face(fields, len(vertices), len(uvs), filename, number))
        except ValueError as error:
            if isinstance(error, MeshError):
                raise
            raise MeshError(f"{keyword}: {error}", filename, number) from None
    vertex_array = np.array(vertices, dtype=np.float64).reshape(-1, 3)
    color_array = None
    if any(c is not None for c in colors):
        # NaN marks a vertex without colour; a part gets colours only if all its vertices have them.
        color_array = np.array([c if c is not None else [np.nan] * 3 for c in colors], np.float64)
        color_array = np.clip(color_array, 0.0, 1.0)
    return ObjData(vertex_array, color_array, np.array(uvs, np.float64).reshape(-1, 2), groups)


def _face(fields, n_vertices, n_uvs, filename, number) -> list[tuple[int, int | None]]:
    if len(fields) < 3:
        raise MeshError(f"a face needs at least 3 vertices, found {len(fields)}", filename, number)
    corners = []
    for item in fields:
        parts = item.split("/")
        vertex = _index(parts[0], n_vertices, "vertex", filename, number)
        uv = None
        if len(parts) > 1 and parts[1]:
            uv = _index(parts[1], n_uvs, "texture coordinate", filename, number)
        corners.append((vertex, uv))
    return corners


def _index(token: str, count: int, what: str, filename: str, number: int) -> int:
    value = int(token)
    index = value - 1 if value > 0 else count + value  # negative: relative to the end so far
    if value == 0 or not 0 <= index < count:
        raise MeshError(
            f"a face names {what} {value}, but only {count} are defined before it", filename, number
        )
    return index


def write_obj(handle: IO[str], parts: list, header: str = "") -> None:
    """Write parts as one OBJ with an ``o`` section each (vertex colours as ``v x y z r g b``)."""
    for line in header.splitlines():
        handle.write(f"# {line}\n")
    offset = 0
    uv_offset = 0
    for part in parts:
        handle.write(f"o {part.name}\n")
        if part.colors is not None:
            rows = np.column_stack([part.vertices, part.colors / 255.0])
            handle.writelines(
                f"v {x:.9g} {y:.9g} {z:.9g} {r:.4g} {g:.4g} {b:.4g}\n" for x, y, z, r, g, b in rows
            )
        else:
            handle.writelines(f"v {x:.9g} {y:.9g} {z:.9g}\n" for x, y, z in part.vertices)
        if part.uvs is not None:
            handle.writelines(f"vt {u:.9g} {v:.9g}\n" for u, v in part.uvs)
            handle.writelines(
                f"f {a}/{a + uv_offset - offset} {b}/{b + uv_offset - offset} {c}/{c + uv_offset - offset}\n"
                for a, b, c in (part.triangles + offset + 1).tolist()
            )
            uv_offset += len(part.uvs)
        else:
            handle.writelines(
                f"f {a} {b} {c}\n" for a, b, c in (part.triangles + offset + 1).tolist()
            )
        offset += len(part.vertices)
