"""Mesh import and export: OBJ (objects and groups become parts), glTF (mesh nodes become parts)
and every format meshio reads.

>>> mesh = afm.read_mesh("head.obj")            # doctest: +SKIP
>>> mesh.parts["skin"], mesh.components          # doctest: +SKIP

Polygons are triangulated, UVs kept where the format has them (a vertex with two UVs, as at a
texture seam in an OBJ, is split: the copy goes at the end of the part, so the file's own vertex
indices still name the same vertices), and each connected component is reported.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from afm._mesh_headers import check_header
from afm._obj import ObjData, read_obj, write_obj
from afm.errors import MeshError
from afm.model import Part
from afm.topology import components, weld
from fapstream.atomic import atomic_output


@dataclass(frozen=True)
class Component:
    """One connected piece of a part (after welding seam duplicates)."""

    part: str
    vertices: int
    triangles: int
    bounds: tuple[tuple[float, float, float], tuple[float, float, float]]


@dataclass
class ImportedMesh:
    """What `read_mesh` found: the parts, their components, and how the file's indices map."""

    path: str
    parts: dict[str, Part]
    components: list[Component]
    #: file vertex index -> (part name, index in the part), for FDP files that use file indices
    file_index: list[tuple[str, int]] = field(default_factory=list)
    sha256: str = ""
    notes: list[str] = field(default_factory=list)

    def vertex(self, index: int) -> tuple[str, int]:
        if not 0 <= index < len(self.file_index):
            raise IndexError(index)
        return self.file_index[index]


def read_mesh(path: str | os.PathLike, *, tolerance: float | None = None) -> ImportedMesh:
    """Read a mesh file into parts.

    OBJ is read by the project (each ``o``/``g`` section is a part), glTF too (.glb, .gltf: each
    mesh node is a part, node transforms applied; `afm.gltf_read`); other formats go through
    meshio (PLY, STL, OFF, VTK, VTU, ...) and give one part named after the file (what meshio
    prints goes into the error or the notes, not onto the screen).

    Raises `MeshError` (a `ValueError`), naming the file and, for OBJ, the line, for a file that
    cannot be read, an empty mesh, a NaN or infinite coordinate or one beyond float32's range
    (vertices and texture coordinates), a face of fewer than three corners or one that names a
    vertex that does not exist, and an OFF or PLY header cut short or claiming more elements than
    the file can hold. Welding the parts' seams takes near-linear time in any input.
    """
    path = Path(path)
    name = str(path)
    try:
        data = path.read_bytes()
    except OSError as error:
        raise MeshError(f"cannot read: {error.strerror}", name) from None
    if path.suffix.lower() == ".obj":
        parts, file_index, notes = _parts_from_obj(_read_obj_bytes(data, name), name)
    elif path.suffix.lower() in (".glb", ".gltf"):
        from afm.gltf_read import read_gltf_parts

        parts, file_index, notes = read_gltf_parts(path, name)
    else:
        check_header(data, path.suffix.lower(), name)
        parts, file_index, notes = _parts_from_meshio(path, name)
    if not parts or all(len(p.triangles) == 0 for p in parts):
        raise MeshError("the mesh has no triangles", name)
    for part in parts:
        if not np.all(np.isfinite(part.vertices)):
            row = int(np.flatnonzero(~np.isfinite(part.vertices).all(axis=1))[0])
            raise MeshError(
                f"part {part.name!r}: vertex {row} has a NaN or infinite coordinate", name
            )
    found = []
    for part in parts:
        welded = (
            part.welded if tolerance is None else weld(part.vertices, part.triangles, tolerance)
        )
        labels = components(len(welded.vertices), welded.triangles)
        used = np.unique(welded.triangles)
        for label in np.unique(labels[used]):
            members = np.flatnonzero(labels == label)
            in_component = np.isin(welded.triangles[:, 0], members)
            points = welded.vertices[members]
            found.append(
                Component(
                    part=part.name,
                    vertices=int(np.isin(welded.representative, members).sum()),
                    triangles=int(in_component.sum()),
                    bounds=(tuple(points.min(axis=0).tolist()), tuple(points.max(axis=0).tolist())),
                )
            )
    return ImportedMesh(
        path=name,
        parts={p.name: p for p in parts},
        components=found,
        file_index=file_index,
        sha256=hashlib.sha256(data).hexdigest(),
        notes=notes,
    )


def _read_obj_bytes(data: bytes, name: str) -> ObjData:
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        text = data.decode("latin-1")
    return read_obj(io.StringIO(text), name)


def _check_coordinates(points: np.ndarray, name: str, first: int = 0, what: str = "vertex") -> None:
    """Refuse NaN, infinities and numbers beyond float32's range (a part keeps float32) before
    they become parts, where numpy would warn of the overflow on the user's screen."""
    bad = ~(np.abs(points) <= np.finfo(np.float32).max).all(axis=1)
    if bad.any():
        raise MeshError(
            f"{what} {int(np.flatnonzero(bad)[0]) + first} has a NaN or infinite coordinate, "
            "or one beyond float32's range",
            name,
        )


def _parts_from_obj(obj: ObjData, name: str):
    _check_coordinates(obj.vertices, name, first=1)
    _check_coordinates(obj.uvs, name, first=1, what="texture coordinate")
    notes = []
    groups = [g for g in obj.groups if g.faces]
    if not groups:
        raise MeshError("the mesh has no faces", name)
    single = len(groups) == 1
    names = _unique_names([g.name for g in groups])
    file_index: list[tuple[str, int] | None] = [None] * len(obj.vertices)
    parts = []
    for group, part_name in zip(groups, names, strict=True):
        triangles_file, uv_corners = _triangulate(group.faces)
        if single:
            # One section: keep every vertex, used or not, so that file indices are part indices.
            keep = np.arange(len(obj.vertices))
        else:
            keep = np.unique(triangles_file)
        local = np.full(len(obj.vertices), -1, dtype=np.int64)
        local[keep] = np.arange(len(keep))
        vertices = obj.vertices[keep]
        colors = None if obj.colors is None else obj.colors[keep]
        if colors is not None and np.isnan(colors).any():
            colors = None
        triangles = local[triangles_file]
        uvs = None
        if len(obj.uvs) and uv_corners is not None:
            vertices, triangles, uvs, colors, split = _split_seams(
                vertices, triangles, uv_corners, obj.uvs, colors
            )
            if split:
                notes.append(
                    f"part {part_name!r}: {split} vertices with two UVs were split (seam copies "
                    "appended at the end of the part)"
                )
        for file_vertex, local_vertex in zip(keep.tolist(), range(len(keep)), strict=True):
            if file_index[file_vertex] is None:
                file_index[file_vertex] = (part_name, local_vertex)
        parts.append(
            Part(
                part_name,
                vertices,
                triangles,
                uvs=uvs,
                colors=None if colors is None else np.round(colors * 255).astype(np.uint8),
            )
        )
    unused = sum(entry is None for entry in file_index)
    if unused:
        notes.append(f"{unused} vertices are used by no face and belong to no part")
    return parts, [entry if entry is not None else ("", -1) for entry in file_index], notes


def _triangulate(faces):
    """Fan-triangulate polygons; returns (T, 3) file vertex indices and (T, 3) UV indices or None."""
    triangles, uv_triangles = [], []
    has_uvs = all(uv is not None for face in faces for _, uv in face)
    for face in faces:
        for k in range(1, len(face) - 1):
            corners = (face[0], face[k], face[k + 1])
            triangles.append([c[0] for c in corners])
            if has_uvs:
                uv_triangles.append([c[1] for c in corners])
    return (
        np.array(triangles, dtype=np.int64).reshape(-1, 3),
        np.array(uv_triangles, dtype=np.int64).reshape(-1, 3) if has_uvs else None,
    )


def _split_seams(vertices, triangles, uv_corners, uv_table, colors):
    """One UV per vertex: a vertex whose corners carry different UVs gets a copy per extra UV."""
    pairs = np.stack([triangles.ravel(), uv_corners.ravel()], axis=1)
    unique_pairs, inverse = np.unique(pairs, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    first_of_vertex: dict[int, int] = {}
    new_index = np.empty(len(unique_pairs), dtype=np.int64)
    extra_vertices, extra_uvs = [], []
    uvs = np.zeros((len(vertices), 2))
    for row, (vertex, uv) in enumerate(unique_pairs.tolist()):
        if vertex not in first_of_vertex:
            first_of_vertex[vertex] = uv
            new_index[row] = vertex
            uvs[vertex] = uv_table[uv]
        else:
            new_index[row] = len(vertices) + len(extra_vertices)
            extra_vertices.append(vertex)
            extra_uvs.append(uv_table[uv])
    split = len(extra_vertices)
    if split:
        source = np.array(extra_vertices)
        vertices = np.concatenate([vertices, vertices[source]])
        uvs = np.concatenate([uvs, np.array(extra_uvs)])
        if colors is not None:
            colors = np.concatenate([colors, colors[source]])
    return vertices, new_index[inverse].reshape(-1, 3), uvs, colors, split


def _unique_names(names: list[str]) -> list[str]:
    seen: dict[str, int] = {}
    out = []
    for name in names:
        count = seen.get(name, 0)
        seen[name] = count + 1
        out.append(name if count == 0 else f"{name}.{count}")
    return out


def _parts_from_meshio(path: Path, name: str):
    import meshio

    # meshio prints why each reader failed, and its warnings, to the user's screen, then exits:
    # what it says goes into the error (or the notes) instead. (numpy's warnings from inside
    # meshio, such as an ASCII STL's header read as a count, say nothing to the user.)
    said = io.StringIO()
    try:
        with (
            contextlib.redirect_stdout(said),
            contextlib.redirect_stderr(said),
            warnings.catch_warnings(),
        ):
            warnings.simplefilter("ignore")
            mesh = meshio.read(path)
    except (Exception, SystemExit) as error:  # meshio raises many kinds, and even exits
        said_text = " ".join(said.getvalue().split())
        # some of meshio's checks are bare asserts, which say nothing
        reason = said_text or (
            str(error)
            if str(error) and not isinstance(error, SystemExit)
            else f"meshio failed ({type(error).__name__})"
        )
        raise MeshError(f"cannot read this mesh file: {reason}", name) from None
    notes = [f"meshio: {line}" for line in said.getvalue().splitlines() if line.strip()]
    points = np.asarray(mesh.points, dtype=np.float64)
    if points.ndim != 2 or points.shape[0] == 0:
        raise MeshError("the mesh has no vertices", name)
    if points.shape[1] == 2:
        points = np.column_stack([points, np.zeros(len(points))])
    if points.shape[1] != 3:
        raise MeshError(f"the mesh's points have {points.shape[1]} coordinates", name)
    _check_coordinates(points, name)
    triangles = []
    for block in mesh.cells:
        if not (block.type in ("triangle", "quad") or block.type.startswith("polygon")):
            continue
        data = np.asarray(block.data)
        # meshio gives a PLY face of two corners as a "triangle" of two columns
        if data.ndim != 2 or data.shape[1] < 3 or data.dtype.kind not in "iu":
            raise MeshError(
                f"a face ({block.type}) lists {data.shape[-1] if data.ndim else 0} vertex "
                "indices: a face needs at least 3 (whole numbers)",
                name,
            )
        for k in range(1, data.shape[1] - 1):  # a fan (a triangle is its own)
            triangles.append(data[:, [0, k, k + 1]])
    triangles = np.concatenate(triangles).astype(np.int64) if triangles else np.zeros((0, 3))
    if not len(triangles):  # an OFF file can give a triangle block with no rows
        raise MeshError("the mesh has no triangles or polygons", name)
    if triangles.min() < 0 or triangles.max() >= len(points):
        raise MeshError(
            f"a face names vertex {int(triangles.max())}, but the mesh has {len(points)} vertices",
            name,
        )
    uvs = _point_data(mesh, (("s", "t"), ("u", "v"), ("texture_u", "texture_v")))
    if uvs is not None:
        _check_coordinates(uvs, name, what="texture coordinate")
    colors = _point_data(mesh, (("red", "green", "blue"),))
    if colors is not None and not np.all(np.isfinite(colors)):
        notes.append("vertex colours ignored: some are NaN or infinite")
        colors = None
    if colors is not None and colors.max() <= 1.0:
        colors = colors * 255
    part = Part(
        path.stem,
        points,
        triangles,
        uvs=uvs,
        colors=None if colors is None else np.clip(np.round(colors), 0, 255).astype(np.uint8),
    )
    return [part], [(part.name, i) for i in range(len(points))], notes


def _point_data(mesh, choices) -> np.ndarray | None:
    for keys in choices:
        if all(k in mesh.point_data for k in keys):
            return np.column_stack([np.asarray(mesh.point_data[k], np.float64) for k in keys])
    return None


def write_mesh(parts: list[Part], path: str | os.PathLike, header: str = "") -> None:
    """Write parts to an OBJ file (one ``o`` section each), atomically."""
    path = Path(path)
    if path.suffix.lower() != ".obj":
        raise MeshError("only .obj is written (it keeps parts, UVs and vertex colours)", str(path))
    with atomic_output(path) as handle:
        write_obj(handle, parts, header)
