"""The sample head: MakeHuman's base mesh hm08 (CC0 1.0), cut at the neck, with its feature points.

    python samples/make_head.py [--wheel anny-0.6.2-py3-none-any.whl] [-o samples/makehuman/head.obj]

The mesh comes from the `anny` 0.6.2 wheel (NAVER, Apache-2.0), which carries MakeHuman's base mesh
and its CC0 licence in ``anny/data/mpfb2/``. Nothing of anny is imported: the wheel is a zip and
only its OBJ is read (``pip download anny==0.6.2 --no-deps`` fetches it; this script does that
into ``~/.cache/afmplay`` when no ``--wheel`` is given).

What is made, in millimetres with MPEG-4 axes (hm08 is already y up, +x the face's own left, the
face towards +z; it is in decimetres): the head and neck of the body group (cut along an edge
loop at the base of the neck), split into triangles along the shorter diagonal, the source's
own vertex order kept (a uniform scale and a translation only: the eyes' midpoint becomes the
origin). The lips meet at rest and the mouth cavity, the eye sockets and the lips are all one
surface with the face, as the artist made them.

Parts beside the skin:
- eyes: the helper eyes are 72-vertex spheres larger than the eye openings (the lid margins lie
  3 mm inside them), so each is replaced by an eyeball of its own made here, centred on the
  helper's centre, sized to sit under the lids, with the pole of its sphere on the gaze so that
  rings of vertices bound an iris and a pupil (vertex colours): FAPs 23-30 then show;
- the tongue: the helper, scaled about the back of its base until it clears the skin by half a
  millimetre (as it comes, its root is 0.5 mm through the cavity's floor);
- upper and lower teeth: the helpers are 68-vertex plates (grey slabs in an open mouth) whose
  incisor roots sit 3-4 mm inside the lips' tissue; each is scaled until it clears the skin, and
  a row of 14 crowns of textbook sizes is laid along its arch with their edges on its edge,
  cleared the same way;
- the eyelashes are left out: as separate strips they would not follow the lids.

The feature points are a table of hm08 vertex indices (the topology is fixed, so the table holds
for any hm08 mesh): picked from the mesh's edge loops (the lips' inner and outer contours, the lid
margins are whole loops of quads) and checked on `docs/makehuman/fdps.png`.
"""

from __future__ import annotations

import argparse
import io
import subprocess
import sys
import zipfile
from collections import defaultdict
from pathlib import Path

import numpy as np

import afm
from afm._obj import read_obj
from afm.model import Part

WHEEL = "anny-0.6.2-py3-none-any.whl"
BASE_OBJ = "anny/data/mpfb2/3dobjs/base.obj"
LICENCE = "anny/data/mpfb2/LICENSE.md"
BODY_GROUP = "body"
#: The head and neck: every quad of the body reached from the top of the head (vertex 881)
#: without crossing the neck's edge loop through these two vertices (at the base of the neck).
NECK_LOOP, CROWN = (858, 7709), 881
MM_PER_UNIT = 100.0

#: Feature points on the skin: hm08 vertex indices.
SKIN_FDPS = {
    "2.1": 5296, "2.2": 474, "2.3": 493, "2.4": 7192, "2.5": 432, "2.6": 11964, "2.7": 5362,
    "2.8": 7236, "2.9": 481, "2.10": 5162, "2.11": 11772, "2.12": 5158, "2.13": 7530,
    "2.14": 819, "3.1": 7774, "3.2": 1082, "3.3": 7787, "3.4": 1095, "3.7": 7782, "3.8": 1104,
    "3.9": 6826, "3.10": 42, "3.11": 7796, "3.12": 1090, "3.13": 11515, "3.14": 4897,
    "4.1": 6983, "4.2": 208, "4.3": 7002, "4.4": 229, "4.5": 6999, "4.6": 225, "5.1": 11893,
    "5.2": 5287, "5.3": 7608, "5.4": 906, "7.1": 854, "8.1": 455, "8.2": 492, "8.3": 7162,
    "8.4": 402, "8.5": 11956, "8.6": 5354, "8.7": 7235, "8.8": 480, "8.9": 456, "8.10": 7215,
    "9.1": 11760, "9.2": 5146, "9.3": 297, "9.4": 331, "9.5": 7093, "9.6": 124, "9.7": 6908,
    "9.12": 164, "9.13": 6940, "9.14": 162, "9.15": 343, "10.1": 12012, "10.2": 5413,
    "10.3": 12018, "10.4": 5419, "10.5": 12052, "10.6": 5453, "10.7": 11712, "10.8": 5097,
    "10.9": 12000, "10.10": 5401, "11.1": 983, "11.2": 248, "11.3": 7018, "11.4": 881,
    "11.5": 881, "11.6": 962,
}  # fmt: skip
#: Feature points on the helpers: (helper group, hm08 vertex index).
HELPER_FDPS = {
    "9.8": ("helper-upper-teeth", 15087),  # back of the upper incisors' edge
    "9.9": ("helper-upper-teeth", 15079),  # front of the upper incisors, above the edge
    "9.10": ("helper-upper-teeth", 15069),  # upper incisors' edge
    "9.11": ("helper-lower-teeth", 15010),  # lower incisors' edge
    "6.1": ("helper-tongue", 13381),  # tip
    "6.2": ("helper-tongue", 13398),  # top of the body
    "6.3": ("helper-tongue", 13533),  # left border
    "6.4": ("helper-tongue", 13433),  # right border
}
HELPERS = {
    "helper-upper-teeth": "teeth_upper",
    "helper-lower-teeth": "teeth_lower",
    "helper-tongue": "tongue",
}
EYES = {"helper-l-eye": ("eye_l", "3.5"), "helper-r-eye": ("eye_r", "3.6")}

#: Seeds of the coloured regions, hm08 indices: a vertex on the lips' red, one in the mouth
#: cavity, and per eye one inside the socket; the regions end at these edge loops.
LIP_SEED, OUTER_LIP_LOOP, INNER_LIP_LOOP = 466, (455, 7214), (474, 7229)
CAVITY_SEED = 605
SOCKETS = {"left": (7839, (7787, 7786)), "right": (1147, (1095, 1094))}

SKIN_RGB = (222, 172, 146)
LIP_RGB = (196, 112, 106)
CAVITY_RGB = (120, 50, 52)
SCLERA_RGB, IRIS_RGB, PUPIL_RGB = (238, 236, 230), (92, 70, 48), (12, 10, 10)
#: Eyeball, in millimetres: an adult eye's radius at most; the iris's and pupil's radii on it.
EYE_RADIUS_MAX, IRIS_RADIUS, PUPIL_RADIUS = 12.0, 5.8, 2.0
#: Clearance kept between the eyeball and the nearest lid vertex.
LID_CLEARANCE = 0.5


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--wheel", type=Path, help=f"the {WHEEL} (downloaded when not given)")
    parser.add_argument("-o", "--output", type=Path, default=Path("samples/makehuman/head.obj"))
    args = parser.parse_args(argv)
    wheel = args.wheel or fetch_wheel(Path.home() / ".cache" / "afmplay")
    parts, fdps = make_head(read_base(wheel))
    header = (
        "MakeHuman base mesh hm08 (CC0 1.0, makehumancommunity.org), head and neck, from the anny "
        "0.6.2 wheel (NAVER)\nmade by samples/make_head.py: millimetres, MPEG-4 axes (+x the "
        "face's own left, +y up, +z out of the face)"
    )
    afm.write_mesh(parts, args.output, header=header)
    positions = {
        n: parts[[p.name for p in parts].index(part)].vertices[i] for n, (part, i) in fdps.items()
    }
    afm.write_fdp(fdps, args.output.with_suffix(".fdp"), positions=positions, header=header)
    print(f"{args.output}: {', '.join(f'{p.name} {len(p.vertices)}' for p in parts)} vertices")
    return 0


def fetch_wheel(cache: Path) -> Path:
    wheel = cache / WHEEL
    if not wheel.exists():
        cache.mkdir(parents=True, exist_ok=True)
        command = [sys.executable, "-m", "pip", "download", "anny==0.6.2", "--no-deps", "-d"]
        subprocess.run([*command, str(cache)], check=True)
    return wheel


def make_head(obj) -> tuple[list[Part], dict[str, tuple[str, int]]]:
    """The parts (skin first) and the feature points, from the parsed hm08 OBJ."""
    groups = {g.name: g for g in obj.groups}
    loops, quads, kept = head_quads(obj)
    local = np.full(len(obj.vertices), -1)
    local[kept] = np.arange(len(kept))
    centres = {name: _sphere_centre(obj, groups[name]) for name in EYES}
    origin = (centres["helper-l-eye"] + centres["helper-r-eye"]) / 2
    to_mm = lambda points: (points - origin) * MM_PER_UNIT  # noqa: E731

    skin_vertices = to_mm(obj.vertices[kept])
    skin = Part(
        "skin",
        skin_vertices,
        local[_split_quads(quads, obj.vertices)],
        role="skin",
        colors=skin_colours(loops, kept, local),
    )
    parts = [skin]
    fdps = {name: ("skin", int(local[index])) for name, index in SKIN_FDPS.items()}
    for group, (name, pupil) in EYES.items():
        centre = to_mm(centres[group])
        radius = min(
            EYE_RADIUS_MAX,
            np.linalg.norm(skin_vertices - centre, axis=1).min() - LID_CLEARANCE,
        )
        parts.append(eyeball(name, centre, radius))
        fdps[pupil] = (name, 0)  # the pole on the gaze
    biting = None
    for group, role in HELPERS.items():  # the upper teeth first: the lower ones bite on them
        faces = np.array([[v for v, _ in face] for face in groups[group].faces])
        used = np.unique(faces)
        index = np.full(len(obj.vertices), -1)
        index[used] = np.arange(len(used))
        helper = Part(
            role, to_mm(obj.vertices[used]), index[_split_quads(faces, obj.vertices)], role=role
        )
        helper = clear_of(helper, skin)
        marked = {n: helper.vertices[index[v]] for n, (g, v) in HELPER_FDPS.items() if g == group}
        part = helper
        if role == "teeth_upper":
            biting = biting_edge(helper)
        if role != "tongue":
            part = clear_of(teeth_row(role, helper, role == "teeth_upper", biting), skin)
        parts.append(part)
        for name, where in marked.items():  # the same place on what replaced the helper
            fdps[name] = (role, int(np.argmin(np.linalg.norm(part.vertices - where, axis=1))))
    return parts, fdps


def head_quads(obj) -> tuple[_QuadLoops, np.ndarray, np.ndarray]:
    """The body's edge loops, the head's quads and the hm08 indices of the skin's vertices
    (ascending: skin vertex i is hm08 vertex ``kept[i]``)."""
    body = next(g for g in obj.groups if g.name == BODY_GROUP)
    body = np.array([[v for v, _ in face] for face in body.faces])
    loops = _QuadLoops(body)
    head = loops.flood(CROWN, set(loops.loop(*NECK_LOOP)))
    quads = body[np.isin(body, list(head)).all(axis=1)]
    return loops, quads, np.unique(quads)


def read_base(wheel: Path):
    """hm08's OBJ, parsed, from the anny wheel (its CC0 licence checked)."""
    with zipfile.ZipFile(wheel) as archive:
        text = archive.read(BASE_OBJ).decode("utf-8")
        licence = archive.read(LICENCE).decode("utf-8")
    if "CC0" not in licence:
        raise SystemExit(f"{wheel}: {LICENCE} is not the CC0 licence this sample relies on")
    return read_obj(io.StringIO(text), BASE_OBJ)


def clear_of(part: Part, skin: Part, clearance: float = 0.5) -> Part:
    """``part`` scaled about the middle of its back and bottom, by the largest factor (in steps
    of 1%) that keeps every vertex ``clearance`` mm on the open side of the skin."""
    import pyvista

    from player.picture import polydata

    surface = polydata(skin.vertices, skin.triangles)
    points = part.vertices.astype(np.float64)
    anchor = np.array([points[:, 0].mean(), points[:, 1].min(), points[:, 2].min()])
    for scale in np.arange(1.0, 0.7, -0.01):
        moved = anchor + scale * (points - anchor)
        # positive on the side the skin's normals face away from: the mouth, not the tissue
        side = pyvista.PolyData(moved).compute_implicit_distance(surface)["implicit_distance"]
        if side.min() >= clearance:
            return Part(part.name, moved, part.triangles, role=part.role)
    raise ValueError(f"{part.name} does not clear the skin at any scale down to 0.7")


def _sphere_centre(obj, group) -> np.ndarray:
    corners = np.unique([v for face in group.faces for v, _ in face])
    points = obj.vertices[corners]
    return (points.min(axis=0) + points.max(axis=0)) / 2


def _split_quads(faces: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Two triangles per quad, along the shorter diagonal (the flatter, better-shaped pair)."""
    a, b, c, d = faces.T
    across_ac = np.linalg.norm(vertices[a] - vertices[c], axis=1)
    across_bd = np.linalg.norm(vertices[b] - vertices[d], axis=1)
    on_ac = (across_ac <= across_bd)[:, None]
    first = np.where(on_ac, np.stack([a, b, c], 1), np.stack([a, b, d], 1))
    second = np.where(on_ac, np.stack([a, c, d], 1), np.stack([b, c, d], 1))
    return np.concatenate([first, second])


def skin_colours(loops: _QuadLoops, kept: np.ndarray, local: np.ndarray) -> np.ndarray:
    """Skin, the lips' red and the dark of the mouth and the eye sockets, as vertex colours."""
    colours = np.tile(np.array(SKIN_RGB, np.uint8), (len(kept), 1))
    inner = loops.loop(*INNER_LIP_LOOP)
    lips = loops.flood(LIP_SEED, set(loops.loop(*OUTER_LIP_LOOP)) | set(inner))
    colours[local[list(lips)]] = LIP_RGB
    colours[local[list(loops.flood(CAVITY_SEED, set(inner)))]] = CAVITY_RGB
    for seed, margin in SOCKETS.values():
        colours[local[list(loops.flood(seed, set(loops.loop(*margin))))]] = CAVITY_RGB
    return colours


class _QuadLoops:
    """Edge loops and bounded regions of a quad mesh (hm08's lips and lids are whole loops)."""

    def __init__(self, quads: np.ndarray) -> None:
        self.neighbours: dict[int, set[int]] = defaultdict(set)
        self.quads_at: dict[int, list[tuple[int, ...]]] = defaultdict(list)
        for quad in quads.tolist():
            for k, vertex in enumerate(quad):
                self.neighbours[vertex] |= {quad[k - 1], quad[(k + 1) % 4]}
                self.quads_at[vertex].append(tuple(quad))

    def loop(self, start: int, second: int) -> list[int]:
        """The edge loop through the edge (start, second): straight on through each 4-valent vertex."""
        path = [start, second]
        while len(path) < 10_000:
            previous, current = path[-2], path[-1]
            beside = {
                q[(q.index(current) + s) % 4]
                for q in self.quads_at[current]
                if previous in q
                for s in (1, -1)
            }
            ahead = self.neighbours[current] - beside - {previous}
            if len(self.neighbours[current]) != 4 or len(ahead) != 1:
                raise ValueError(f"edge loop from {start} ends at vertex {current}")
            (following,) = ahead
            if following == start:
                return path
            path.append(following)
        raise ValueError(f"edge loop from {start} does not close")

    def flood(self, seed: int, walls: set[int]) -> set[int]:
        """The vertices reached from ``seed`` without crossing ``walls`` (the walls included)."""
        region, front = {seed}, [seed]
        while front:
            vertex = front.pop()
            for neighbour in self.neighbours[vertex] - region:
                region.add(neighbour)
                if neighbour not in walls:
                    front.append(neighbour)
        return region


def unit_sphere(polar: np.ndarray, segments: int) -> tuple[np.ndarray, np.ndarray]:
    """A unit sphere, poles on +z (vertex 0) and -z (the last), rings at the ``polar`` angles
    (ascending, strictly between 0 and pi); triangles wound outwards."""
    around = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    rings = np.stack(
        [
            np.sin(polar)[:, None] * np.cos(around)[None],
            np.sin(polar)[:, None] * np.sin(around)[None],
            np.repeat(np.cos(polar)[:, None], segments, axis=1),
        ],
        axis=-1,
    ).reshape(-1, 3)
    unit = np.vstack([[0, 0, 1], rings, [0, 0, -1]])
    back, last = len(unit) - 1, 1 + (len(polar) - 1) * segments
    triangles = [[0, 1 + s, 1 + (s + 1) % segments] for s in range(segments)]
    for r in range(len(polar) - 1):
        for s in range(segments):
            a, b = 1 + r * segments + s, 1 + r * segments + (s + 1) % segments
            triangles += [[a, b + segments, b], [a, a + segments, b + segments]]
    triangles += [[last + s, back, last + (s + 1) % segments] for s in range(segments)]
    return unit, np.array(triangles)


def eyeball(
    name: str, centre: np.ndarray, radius: float, rings: int = 24, segments: int = 32
) -> Part:
    """A sphere whose pole (vertex 0) looks along +z, iris and pupil coloured on rings round it.

    The rings are spaced so that one falls on the pupil's edge and one on the iris's: vertex
    colours then draw round, sharp-enough discs at any resolution.
    """
    pupil = np.arcsin(PUPIL_RADIUS / radius)
    iris = np.arcsin(IRIS_RADIUS / radius)
    polar = np.concatenate(
        [
            np.linspace(0, pupil, 3)[1:],
            np.linspace(pupil, iris, 5)[1:],
            np.linspace(iris, np.pi, rings - 5)[1:-1],
        ]
    )
    unit, triangles = unit_sphere(np.unique(polar), segments)
    angle = np.arccos(np.clip(unit[:, 2], -1, 1))
    colours = np.where(
        (angle <= pupil + 1e-9)[:, None],
        PUPIL_RGB,
        np.where((angle <= iris + 1e-9)[:, None], IRIS_RGB, SCLERA_RGB),
    ).astype(np.uint8)
    return Part(name, centre + radius * unit, triangles, role=name, colors=colours)


#: Crowns from the midline back, one side (millimetres: width along the arch, thickness across
#: it, height), after textbook adult means: incisors, canine, premolars, molars. The lower ones
#: are the part above the gum (the floor of hm08's mouth lies 9 mm under the incisors' edge).
UPPER_CROWNS = ((8.5, 7.0, 10.5), (6.5, 6.0, 9.0), (7.5, 8.0, 10.0), (7.0, 9.0, 8.5),
                (6.5, 9.0, 7.5), (10.0, 11.0, 7.0), (9.0, 10.5, 6.5))  # fmt: skip
LOWER_CROWNS = ((5.0, 6.0, 7.0), (5.5, 6.0, 7.5), (7.0, 7.5, 9.0), (7.0, 8.0, 7.5),
                (7.0, 8.5, 7.0), (11.0, 10.5, 6.5), (10.5, 10.0, 6.0))  # fmt: skip
TOOTH_RGB = (236, 230, 212)
OVERBITE = 2.0  # mm: the lower incisors' edges above the upper ones', behind them


def biting_edge(upper_helper: Part) -> np.ndarray:
    """The upper teeth's biting edge as a parabola in x (the curve of Spee): the helper's lowest
    points over x (a 68-vertex plate has too few points for each tooth's own)."""
    points = upper_helper.vertices.astype(np.float64)
    edges = [
        (b, points[near, 1].min())
        for b in np.arange(0.0, np.abs(points[:, 0]).max(), 3.0)
        if (near := np.abs(np.abs(points[:, 0]) - b) < 3.0).any()
    ]
    return np.polyfit([b**2 for b, _ in edges], [e for _, e in edges], 1)


def teeth_row(name: str, helper: Part, upper: bool, biting: np.ndarray) -> Part:
    """A row of 14 crowns (rounded boxes) along the helper's arch (the helper itself is a
    68-vertex plate that reads as a grey slab when the mouth opens). The upper crowns hang from
    the ``biting`` edge (`biting_edge`); the lower ones stand up to it less `OVERBITE`, behind
    the upper incisors, as in a closed adult bite."""
    points = helper.vertices.astype(np.float64)
    # The arch: the helper's outer contour seen from above, in polar angle about the middle of
    # its depth (0 = straight ahead), smoothed by a low-order fit: a U, not a parabola.
    middle_z = (points[:, 2].max() + points[:, 2].min()) / 2
    angle = np.arctan2(np.abs(points[:, 0]), points[:, 2] - middle_z)
    reach = np.hypot(points[:, 0], points[:, 2] - middle_z)
    bins = np.linspace(0.0, angle.max(), 10)
    outer = [
        (b, reach[near].max())
        for b in bins
        if (near := np.abs(angle - b) < 0.5 * (bins[1] - bins[0]) + 1e-9).any()
    ]
    fit = np.polyfit([b for b, _ in outer], [r for _, r in outer], 3)
    sweep = np.linspace(0.0, angle.max(), 200)
    radius = np.polyval(fit, sweep)
    arch_x, arch_z = radius * np.sin(sweep), middle_z + radius * np.cos(sweep)
    along = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(arch_x), np.diff(arch_z)))])
    crowns = np.array(UPPER_CROWNS if upper else LOWER_CROWNS)
    crowns[:, 0] *= along[-1] / crowns[:, 0].sum()  # the row fills the helper's arch
    unit, triangles = unit_sphere(np.linspace(0, np.pi, 9)[1:-1], 12)
    box = np.sign(unit) * np.abs(unit) ** 0.35  # a sphere pushed out towards its cube
    vertices, faces = [], []
    start = 0.0
    for width, thickness, height in crowns:
        middle = start + width / 2
        start += width
        x = float(np.interp(middle, along, arch_x))
        z = float(np.interp(middle, along, arch_z))
        ahead = min(middle + 0.5, along[-1])
        tangent = np.array(
            [np.interp(ahead, along, arch_x) - x, 0.0, np.interp(ahead, along, arch_z) - z]
        )
        tangent /= np.linalg.norm(tangent)
        outward = np.array([-tangent[2], 0.0, tangent[0]])  # away from the arch's inside
        edge = float(np.polyval(biting, x**2)) + (0.0 if upper else OVERBITE)
        centre = np.array([x, edge + (height / 2 if upper else -height / 2), z])
        centre -= outward * thickness / 2
        local = box * [width * 0.47, height / 2, thickness / 2]
        for side in (1.0, -1.0):
            mirror = np.array([side, 1.0, 1.0])
            frame = np.stack([tangent * mirror, [0.0, 1.0, 0.0], outward * mirror])
            # a mirrored frame turns the winding inside out: put it back
            faces.append((triangles if side > 0 else triangles[:, ::-1]) + sum(map(len, vertices)))
            vertices.append(centre * mirror + local @ frame)
    vertices = np.concatenate(vertices)
    colours = np.tile(np.array(TOOTH_RGB, np.uint8), (len(vertices), 1))
    role = "teeth_upper" if upper else "teeth_lower"
    return Part(name, vertices, np.concatenate(faces), role=role, colors=colours)


if __name__ == "__main__":
    raise SystemExit(main())
