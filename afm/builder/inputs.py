"""What the builder starts from: a mesh file, its feature points, extra part files, checked.

The skin is the connected surface that holds FDP 2.1 (paper 3.1). Other pieces (eyes, teeth, a
tongue, in the same file or given with ``--part``) become parts of their own, with a role from
the feature points they hold (3.5 -> left eye, 9.11 -> lower teeth, 6.x -> tongue), their name or
where they are (`afm.builder.pieces`). A skin part that holds several connected pieces is split,
so that an eyeball or the teeth modelled in the same object as the face still move as such.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from afm.builder.pieces import assign_roles, connected_pieces
from afm.errors import FDPError, MeshError
from afm.fapu import Fapu, measure_fapu
from afm.fdp import read_fdp, resolve_fdps
from afm.mesh import ImportedMesh, read_mesh
from afm.model import Part


@dataclass
class BuildInputs:
    """Parts (the skin first), feature points on them, positions, FAPU and the source's hash."""

    parts: dict[str, Part]
    fdps: dict[str, tuple[str, int]]
    fapu: Fapu
    source: str
    sha256: str
    notes: list[str] = field(default_factory=list)
    #: Skin triangles degenerate or intersecting others at rest (see `skin_problems`).
    broken_triangles: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))

    @property
    def skin(self) -> Part:
        return next(p for p in self.parts.values() if p.role == "skin")

    @property
    def points(self) -> dict[str, np.ndarray]:
        return {n: self.parts[p].vertices[i].astype(np.float64) for n, (p, i) in self.fdps.items()}

    def eyes(self) -> list[Part]:
        return [p for p in self.parts.values() if p.role in ("eye_l", "eye_r")]

    def mouth(self) -> list[Part]:
        """The teeth and the tongue: what the lips rest on."""
        return [
            p for p in self.parts.values() if p.role in ("teeth_upper", "teeth_lower", "tongue")
        ]

    def anatomy(self, params=None, allow_missing: bool = False):
        from afm.builder.anatomy import build_anatomy

        return build_anatomy(
            self.skin,
            self.points,
            params,
            fapu=self.fapu,
            eyes=self.eyes(),
            mouth=self.mouth(),
            allow_missing=allow_missing,
        )


def load_inputs(
    mesh_path: str | os.PathLike,
    fdp_path: str | os.PathLike,
    extra_parts: tuple[str | os.PathLike, ...] = (),
    fapu: Fapu | None = None,
) -> BuildInputs:
    """Read the mesh, any extra part files and the FDP file; find the skin; assign roles."""
    mesh = read_mesh(mesh_path)
    parts = dict(mesh.parts)
    file_index = list(mesh.file_index)
    for extra in extra_parts:
        more = read_mesh(extra)
        for name, part in more.parts.items():
            unique = name
            while unique in parts:
                unique += "_"
            parts[unique] = part.copy(name=unique)
    fdp_file = read_fdp(fdp_path)
    resolved = resolve_fdps(fdp_file, parts, file_index)
    if "2.1" not in resolved.fdps:
        raise FDPError("feature point 2.1 (the chin) is needed: it marks the skin", str(fdp_path))
    parts, fdps, notes = _split_skin(parts, resolved.fdps)
    parts, fdps, found = assign_roles(parts, fdps)
    notes += found
    skin = next(p for p in parts.values() if p.role == "skin")
    problems = skin_problems(
        skin, {n: i for n, (p, i) in fdps.items() if p == skin.name}, mesh_path
    )
    notes += problems.notes
    if fapu is None:
        if fdp_file.fapu:
            fapu = Fapu.from_dict(fdp_file.fapu)
            notes.append("FAPU taken from the FDP file")
        else:
            positions = {n: parts[p].vertices[i].astype(np.float64) for n, (p, i) in fdps.items()}
            fapu = measure_fapu(positions)
    return BuildInputs(
        parts,
        fdps,
        fapu,
        str(mesh_path),
        _hash(mesh, extra_parts),
        notes + mesh.notes,
        problems.triangles,
    )


def procedural_inputs(vertices: int = 2000) -> BuildInputs:
    """The project's procedural head (`afm.head.generate_head`) at ``vertices`` skin vertices,
    as build inputs (each part's role is its name): for benchmarks and tests."""
    from afm.fapu import measure_fapu
    from afm.head import generate_head

    head = generate_head(vertices=vertices)
    parts = {
        n: Part(n, p.vertices, p.triangles, role=n, colors=p.colors) for n, p in head.parts.items()
    }
    points = {n: parts[p].vertices[i].astype(np.float64) for n, (p, i) in head.fdps.items()}
    return BuildInputs(parts, dict(head.fdps), measure_fapu(points), f"afm head {vertices}", "")


# More than this share of the skin's triangles in trouble is not a mesh to simulate.
_TOO_BROKEN = 0.2


@dataclass
class SkinProblems:
    """What is wrong with a skin at rest: notes that say where, and the triangles concerned."""

    notes: list[str]
    triangles: np.ndarray


def skin_problems(
    skin: Part, fdp_vertices: dict[str, int], path: str | os.PathLike = ""
) -> SkinProblems:
    """Degenerate and self-intersecting triangles of the skin, with notes that say where they are.

    Real meshes have a few (CANDIDE-3 folds at the eye corners): the simulation runs on them as
    they are, the notes go into the build report, and the targets' check for triangles turned
    inside out passes over them (a folded triangle has no orientation to lose). A skin with more than a fifth of its
    triangles degenerate or intersecting (a tangle, not a face) is refused with a MeshError.
    """
    from afm.head.checks import self_intersections

    welded = skin.welded
    vertices, triangles = welded.vertices.astype(np.float64), welded.triangles
    a, b, c = (vertices[triangles[:, k]] for k in range(3))
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    degenerate = np.flatnonzero(area <= 1e-9 * max(float(np.median(area)), 1e-300))
    crossing = self_intersections(vertices, triangles)
    on_welded = {n: int(welded.representative[i]) for n, i in fdp_vertices.items()}
    where = _near_feature_points(vertices, triangles, on_welded)
    notes = []
    if len(degenerate):
        notes.append(
            f"skin: {len(degenerate)} degenerate (zero-area) triangles, e.g. "
            f"{_listing(degenerate[:, None], where)}; they carry no springs"
        )
    if len(crossing):
        notes.append(
            f"skin: {len(crossing)} pairs of triangles intersect, e.g. {_listing(crossing, where)}; "
            "the simulation takes them as they are"
        )
    involved = np.union1d(degenerate, crossing.ravel()).astype(np.int64)
    if len(involved) > _TOO_BROKEN * len(triangles):
        raise MeshError(
            f"the skin is too broken to simulate: {len(involved)} of its {len(triangles)} "
            f"triangles are degenerate or intersect others ({'; '.join(notes)})",
            str(path),
        )
    return SkinProblems(notes, involved)


def _near_feature_points(vertices, triangles, fdp_vertices: dict[str, int]):
    """For each triangle, the name of the nearest feature point (to say where a problem is)."""
    if not fdp_vertices:
        return lambda t: ""
    names = list(fdp_vertices)
    points = vertices[[fdp_vertices[n] for n in names]]
    centres = vertices[triangles].mean(axis=1)

    def near(t: int) -> str:
        return names[int(np.argmin(np.linalg.norm(points - centres[t], axis=1)))]

    return near


def _listing(rows: np.ndarray, near, shown: int = 3) -> str:
    """'triangles 120/158 near FDP 5.1, ...' for the first few rows of triangle indices."""
    items = [
        "triangle"
        + ("s " if len(r) > 1 else " ")
        + "/".join(str(int(t)) for t in r)
        + f" near FDP {near(int(r[0]))}"
        for r in rows[:shown]
    ]
    return ", ".join(items) + (", ..." if len(rows) > shown else "")


def _hash(mesh: ImportedMesh, extra_parts) -> str:
    import hashlib

    digest = hashlib.sha256(mesh.sha256.encode())
    for extra in extra_parts:
        digest.update(Path(extra).read_bytes())
    return digest.hexdigest()


def _split_skin(parts: dict[str, Part], fdps: dict[str, tuple[str, int]]):
    """The skin is the connected piece that holds 2.1; other pieces of its part become parts."""
    skin_name, chin = fdps["2.1"]
    split = connected_pieces(parts[skin_name])
    if len(split) == 1:
        parts[skin_name] = parts[skin_name].copy(role="skin")
        return parts, fdps, []
    split.sort(key=lambda piece: chin not in piece[1])  # the chin's piece first
    out: dict[str, Part] = {}
    remap: dict[int, tuple[str, int]] = {}
    for k, (piece, keep) in enumerate(split):
        name = skin_name if k == 0 else f"{skin_name}.{k}"
        role = "skin" if k == 0 else "other"
        out[name] = piece.copy(name=name, role=role)
        remap.update({old: (name, new) for new, old in enumerate(keep.tolist())})
    out.update({name: other for name, other in parts.items() if name != skin_name})
    fdps = {n: (remap[i] if p == skin_name else (p, i)) for n, (p, i) in fdps.items()}
    notes = [f"part {skin_name!r} holds {len(split)} pieces: the one with 2.1 is the skin"]
    return out, fdps, notes
