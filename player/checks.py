"""Is every frame a face? Checks of played frames against what a human face can do.

Each frame is checked on the skin, with head rotation set aside (it turns everything rigidly):

1. **fold**: no skin triangle's normal turns more than 90 degrees from its rest normal;
2. **stretch**: every skin edge stays between 0.3 and 2.5 times its rest length;
3. **lips**: no upper-lip feature point (2.2, 2.6, 2.7, 8.1) comes below its lower partner
   (2.3, 2.8, 2.9, 8.2) by more than 1% of MW0;
4. **contact**: no teeth or tongue triangle crosses a skin triangle it did not cross at rest, no
   eyeball triangle comes through the skin (the lids), and no skin triangle crosses another skin
   triangle it did not cross at rest (an inner lip coming out through the chin: the first four
   checks passed frames that showed it). Where the upper lip's edge meets the lower lip's, the
   two may touch through each other by a fraction of a millimetre as lips pressed together do;
   that is the lips check's to judge, not this one's. Where the mesh crosses itself at rest,
   pairs within a ring of triangles of that overlap are the mesh's own;
5. **crease**: the 99th percentile, over the skin's inner edges, of the change of the dihedral
   angle from rest is at most 30 degrees in a frame, and at most 25 for a single key, viseme or
   expression at its own value (`check_targets`): an artist's blend shape stays within 6-24.

>>> report = check_frames(afm.load("face.afm"), fapstream.read("speech.fap"))  # doctest: +SKIP
>>> report.failing().mean()                                                     # doctest: +SKIP

The checks run on the frames the player draws (`Rig.batch`, contact correction included), so a
pass here is a statement about what a user sees.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np

import fapstream
from afm.intersect import crossing_pairs, self_crossings
from afm.model import EYE_ROLES, AnimatableFaceModel
from afm.mouth import LOWER, UPPER, lip_sides
from fapstream.tables import MAX_BLEND, MAX_INTENSITY
from player.animator import Animator
from player.blend import Rig
from player.kernels import EXPRESSION_WIDTH, NUM_FAPS, VISEME_WIDTH

#: Upper-lip feature points and the lower ones they may not pass (inner lip, then outer).
LIP_PAIRS = (("2.2", "2.3"), ("2.6", "2.8"), ("2.7", "2.9"), ("8.1", "8.2"))
MOUTH_ROLES = ("teeth_upper", "teeth_lower", "tongue")
HEAD_ROTATION = slice(47, 50)  # FAP columns of head pitch, yaw and roll


@dataclass(frozen=True)
class Limits:
    """What a plausible frame stays within (the module docstring says why)."""

    fold_degrees: float = 90.0
    shortest_edge: float = 0.3  # of its rest length
    longest_edge: float = 2.5
    lip_overlap: float = 0.01  # of MW0
    crease_degrees: float = 30.0  # in a frame of a stream
    crease_target_degrees: float = 25.0  # a single key, viseme or expression
    crease_percentile: float = 99.0


@dataclass
class FrameChecks:
    """The figures of N frames, one entry per frame; `failing` and `reasons` judge them."""

    limits: Limits
    times: np.ndarray  # (N,) seconds
    folds: np.ndarray  # (N,) triangles turned more than the limit
    shortest_edge: np.ndarray  # (N,) smallest edge length / rest length
    longest_edge: np.ndarray  # (N,) largest
    lip_overlap: np.ndarray  # (N,) deepest upper-below-lower, in MW0 (0 when none)
    mouth_contacts: np.ndarray  # (N,) teeth / tongue triangle pairs crossing skin, new since rest
    eye_contacts: np.ndarray  # (N,) eyeball triangles crossing skin, new since rest
    self_contacts: np.ndarray  # (N,) skin triangle pairs crossing each other, new since rest
    crease: np.ndarray  # (N,) percentile of the dihedral angle change, degrees
    crease_limit: float = 30.0

    def __len__(self) -> int:
        return len(self.times)

    def failing_checks(self) -> dict[str, np.ndarray]:
        """Check name -> (N,) bool: the frames that fail it."""
        lim = self.limits
        return {
            "fold": self.folds > 0,
            "stretch": (self.shortest_edge < lim.shortest_edge)
            | (self.longest_edge > lim.longest_edge),
            "lips": self.lip_overlap > lim.lip_overlap,
            "contact": (self.mouth_contacts > 0)
            | (self.eye_contacts > 0)
            | (self.self_contacts > 0),
            "crease": self.crease > self.crease_limit,
        }

    def failing(self) -> np.ndarray:
        """(N,) bool: frames that fail at least one check."""
        return np.any(np.array(list(self.failing_checks().values())), axis=0)

    def reasons(self, frame: int) -> list[str]:
        """Why frame ``frame`` fails, one phrase per failed check (empty when it passes)."""
        failed = {name: bool(mask[frame]) for name, mask in self.failing_checks().items()}
        out = []
        if failed["fold"]:
            out.append(f"{int(self.folds[frame])} triangles folded")
        if failed["stretch"]:
            out.append(
                f"edges stretched {self.shortest_edge[frame]:.2f}..{self.longest_edge[frame]:.2f}x"
            )
        if failed["lips"]:
            out.append(f"lips crossed by {100 * self.lip_overlap[frame]:.1f}% MW0")
        if failed["contact"]:
            parts = []
            if self.mouth_contacts[frame]:
                parts.append(f"teeth/tongue through skin ({int(self.mouth_contacts[frame])})")
            if self.eye_contacts[frame]:
                parts.append(f"eyeball through lids ({int(self.eye_contacts[frame])})")
            if self.self_contacts[frame]:
                parts.append(f"skin through skin ({int(self.self_contacts[frame])})")
            out.append(", ".join(parts))
        if failed["crease"]:
            out.append(f"crease {self.crease[frame]:.0f} deg")
        return out

    def summary(self) -> dict:
        """Counts of failing frames, per check and in all, and the worst figures."""
        checks = self.failing_checks()
        n = len(self)
        return {
            "frames": n,
            "failing": int(self.failing().sum()),
            "share": float(self.failing().mean()) if n else 0.0,
            "by_check": {name: int(mask.sum()) for name, mask in checks.items()},
            "worst": {
                "folds": int(self.folds.max(initial=0)),
                "shortest_edge": float(self.shortest_edge.min(initial=np.inf)),
                "longest_edge": float(self.longest_edge.max(initial=0.0)),
                "lip_overlap": float(self.lip_overlap.max(initial=0.0)),
                "mouth_contacts": int(self.mouth_contacts.max(initial=0)),
                "eye_contacts": int(self.eye_contacts.max(initial=0)),
                "self_contacts": int(self.self_contacts.max(initial=0)),
                "crease": float(self.crease.max(initial=0.0)),
            },
        }


class FrameChecker:
    """The checks of one model, prepared once: rest normals, edges, dihedral angles, lip pairs and
    the contacts that are there at rest (a mesh may have its teeth touch the gums)."""

    def __init__(self, model: AnimatableFaceModel | Rig, limits: Limits | None = None) -> None:
        self.rig = model if isinstance(model, Rig) else Rig(model)
        self.model = self.rig.model
        self.limits = limits or Limits()
        skin = self.model.skin
        self._skin_rows = self.rig.part_slices[skin.name]
        welded = skin.welded
        self._representative = welded.representative
        self._first = welded.first
        triangles = welded.triangles
        rest = welded.vertices.astype(np.float64)
        normals = _normals(rest, triangles)
        area = np.linalg.norm(normals, axis=1)
        # Slivers of next to no area have no orientation to lose (meshes made by others have some).
        real = area > 1e-2 * np.median(area)
        self._triangles = triangles[real]
        self._rest_normals = normals[real] / area[real, None]
        edges, faces = _inner_edges(self._triangles)
        all_edges = np.unique(np.sort(_triangle_edges(self._triangles), axis=1), axis=0)
        lengths = np.linalg.norm(rest[all_edges[:, 0]] - rest[all_edges[:, 1]], axis=1)
        keep = lengths > 1e-9 * lengths.max()
        self._edges, self._rest_lengths = all_edges[keep], lengths[keep]
        self._hinges, self._hinge_faces = edges, faces
        self._rest_dihedral = _dihedrals(rest, self._triangles, edges, faces)
        mw0 = self.model.fapu.MW0
        self._mw0 = float(mw0)
        self._lip_pairs = np.array(
            [
                [self.model.fdps[u][1], self.model.fdps[d][1]]
                for u, d in LIP_PAIRS
                if u in self.model.fdps
                and d in self.model.fdps
                and self.model.fdps[u][0] == skin.name
                and self.model.fdps[d][0] == skin.name
            ],
            dtype=np.int64,
        ).reshape(-1, 2)
        self._mouth = [p for p in self.model.parts.values() if p.role in MOUTH_ROLES]
        self._eyes = [p for p in self.model.parts.values() if p.role in EYE_ROLES]
        neutral = self.rig.neutral
        self._rest_contacts = {
            part.name: _pair_set(self._contacts(neutral, part)) for part in self._mouth + self._eyes
        }
        rest_crossed = self_crossings(rest, self._triangles)
        self._rest_self = _pair_set(rest_crossed)
        # Where a mesh crosses itself at rest (CANDIDE-3's upper lids do), the overlap changes
        # partners as the skin slides: pairs of triangles within a ring of it are the mesh's
        # own, not the player's.
        self._overlapping = _ring(self._triangles, np.unique(rest_crossed))
        points = {
            n: self.model.parts[p].vertices[i].astype(np.float64)
            for n, (p, i) in self.model.fdps.items()
        }
        sides = np.zeros(len(rest), np.int64)
        sides[welded.representative] = lip_sides(skin.vertices, skin.triangles, points, mw0)
        touched = sides[self._triangles]
        self._lip_of_triangle = np.where(
            (touched == UPPER).any(axis=1) & ~(touched == LOWER).any(axis=1),
            UPPER,
            np.where((touched == LOWER).any(axis=1) & ~(touched == UPPER).any(axis=1), LOWER, 0),
        )

    # -- one block of frames ---------------------------------------------------------------------

    def check(self, stacked: np.ndarray, times: np.ndarray | None = None) -> FrameChecks:
        """The figures of frames ``stacked`` (N, V, 3), every part in the rig's layout."""
        stacked = np.asarray(stacked)
        if stacked.ndim == 2:
            stacked = stacked[None]
        n = len(stacked)
        lim = self.limits
        out = FrameChecks(
            limits=lim,
            times=np.arange(n, dtype=np.float64) if times is None else np.asarray(times, float),
            folds=np.zeros(n, np.int64),
            shortest_edge=np.ones(n),
            longest_edge=np.ones(n),
            lip_overlap=np.zeros(n),
            mouth_contacts=np.zeros(n, np.int64),
            eye_contacts=np.zeros(n, np.int64),
            self_contacts=np.zeros(n, np.int64),
            crease=np.zeros(n),
        )
        cos_fold = np.cos(np.radians(lim.fold_degrees))
        for f in range(n):
            skin = stacked[f, self._skin_rows].astype(np.float64)
            welded = skin[self._first]
            normals = _normals(welded, self._triangles)
            length = np.linalg.norm(normals, axis=1)
            cosine = np.einsum("ij,ij->i", normals, self._rest_normals) / np.maximum(length, 1e-300)
            out.folds[f] = int((cosine < cos_fold).sum())
            ratio = (
                np.linalg.norm(welded[self._edges[:, 0]] - welded[self._edges[:, 1]], axis=1)
                / self._rest_lengths
            )
            out.shortest_edge[f], out.longest_edge[f] = ratio.min(), ratio.max()
            if len(self._lip_pairs):
                below = skin[self._lip_pairs[:, 1], 1] - skin[self._lip_pairs[:, 0], 1]
                out.lip_overlap[f] = max(float(below.max()), 0.0) / self._mw0
            change = _dihedrals(welded, self._triangles, self._hinges, self._hinge_faces)
            change = np.abs(np.angle(np.exp(1j * (change - self._rest_dihedral))))
            out.crease[f] = float(np.degrees(np.percentile(change, lim.crease_percentile)))
            crossed = self_crossings(welded, self._triangles)
            lips = self._lip_of_triangle[crossed]
            crossed = crossed[~(lips[:, 0] * lips[:, 1] == UPPER * LOWER)]
            crossed = crossed[~self._overlapping[crossed].all(axis=1)]
            out.self_contacts[f] = len(_pair_set(crossed) - self._rest_self)
            for part in self._mouth + self._eyes:
                new = _pair_set(self._contacts(stacked[f], part)) - self._rest_contacts[part.name]
                if part.role in EYE_ROLES:
                    out.eye_contacts[f] += len(new)
                else:
                    out.mouth_contacts[f] += len(new)
        return out

    def _contacts(self, stacked: np.ndarray, part) -> np.ndarray:
        """(P, 2) pairs (part triangle, skin triangle) that cross."""
        points = stacked[self.rig.part_slices[part.name]]
        skin = stacked[self._skin_rows]
        return crossing_pairs(points, part.triangles, skin, self.model.skin.triangles)


def _ring(triangles: np.ndarray, chosen: np.ndarray) -> np.ndarray:
    """(T,) bool: the ``chosen`` triangles and every triangle that shares a vertex with one."""
    marked = np.zeros(len(triangles), bool)
    if len(chosen):
        touched = np.zeros(int(triangles.max()) + 1, bool)
        touched[triangles[chosen].ravel()] = True
        marked = touched[triangles].any(axis=1)
    return marked


def _pair_set(pairs: np.ndarray) -> set[tuple[int, int]]:
    return {(int(a), int(b)) for a, b in pairs}


def _normals(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """(T, 3) area-weighted triangle normals."""
    a, b, c = (vertices[triangles[:, k]] for k in range(3))
    return np.cross(b - a, c - a)


def _triangle_edges(triangles: np.ndarray) -> np.ndarray:
    return np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])


def _inner_edges(triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Edges shared by exactly two triangles: (E, 2) vertices and (E, 2) the two triangles."""
    directed = np.sort(_triangle_edges(triangles), axis=1)
    owner = np.tile(np.arange(len(triangles)), 3)
    order = np.lexsort((directed[:, 1], directed[:, 0]))
    directed, owner = directed[order], owner[order]
    same = np.all(directed[1:] == directed[:-1], axis=1)
    starts = np.flatnonzero(np.concatenate([[True], ~same]))
    counts = np.diff(np.concatenate([starts, [len(directed)]]))
    pairs = starts[counts == 2]
    return directed[pairs], np.column_stack([owner[pairs], owner[pairs + 1]])


def _dihedrals(
    vertices: np.ndarray, triangles: np.ndarray, edges: np.ndarray, faces: np.ndarray
) -> np.ndarray:
    """(E,) signed angle between the normals of each inner edge's two triangles, radians."""
    normals = _normals(vertices, triangles)
    n1, n2 = normals[faces[:, 0]], normals[faces[:, 1]]
    axis = vertices[edges[:, 1]] - vertices[edges[:, 0]]
    axis /= np.maximum(np.linalg.norm(axis, axis=1, keepdims=True), 1e-300)
    sine = np.einsum("ij,ij->i", np.cross(n1, n2), axis)
    cosine = np.einsum("ij,ij->i", n1, n2)
    return np.arctan2(sine, cosine)


# -- streams and targets -------------------------------------------------------------------------


def check_frames(
    model: AnimatableFaceModel | Rig,
    stream: fapstream.FapStream,
    *,
    fps: float | None = None,
    limits: Limits | None = None,
    checker: FrameChecker | None = None,
    chunk: int = 64,
    progress: Callable[[int], None] | None = None,
) -> FrameChecks:
    """Check every frame the player draws of ``stream`` on ``model`` (at ``fps``, the stream's
    own by default), head rotation set aside; ``progress`` is called with the frames done in
    each block of ``chunk``."""
    checker = checker or FrameChecker(model, limits)
    animator = Animator(checker.rig, stream, fps=fps)
    blocks = []
    for first in range(0, len(animator), chunk):
        times = animator.times(first, first + chunk)
        values, viseme, expression = animator.values_at(times)
        values[:, HEAD_ROTATION] = 0.0
        blocks.append(checker.check(checker.rig.batch(values, viseme, expression), times))
        if progress is not None:
            progress(len(times))
    return _concatenate(blocks, checker.limits)


@dataclass(frozen=True)
class TargetPose:
    """One key, viseme or expression at its own value, as the player would be asked for it."""

    name: str
    values: np.ndarray = field(repr=False)  # (68,)
    viseme: np.ndarray = field(repr=False)  # (4,)
    expression: np.ndarray = field(repr=False)  # (6,)


def target_poses(model: AnimatableFaceModel) -> Iterator[TargetPose]:
    """Every low-level key at its reference value, every viseme at full blend and every
    expression at full intensity, each alone."""
    for number, keys in sorted(model.fap_targets.items()):
        for key in keys:
            values = np.zeros(NUM_FAPS)
            values[number - 1] = key.reference
            name = f"{fapstream.FAPS[number].name}@{key.reference:g}"
            yield TargetPose(
                name, values, np.zeros(VISEME_WIDTH, np.int64), np.zeros(EXPRESSION_WIDTH, np.int64)
            )
    for number in sorted(model.visemes):
        viseme = np.array([number, 0, MAX_BLEND, 0], np.int64)
        yield TargetPose(
            f"viseme {fapstream.VISEMES[number].name}",
            np.zeros(NUM_FAPS),
            viseme,
            np.zeros(EXPRESSION_WIDTH, np.int64),
        )
    for number in sorted(model.expressions):
        expression = np.array([number, MAX_INTENSITY, 0, 0, 0, 0], np.int64)
        name = f"expression {fapstream.EXPRESSIONS[number].name}"
        yield TargetPose(name, np.zeros(NUM_FAPS), np.zeros(VISEME_WIDTH, np.int64), expression)


def check_targets(
    model: AnimatableFaceModel | Rig,
    *,
    limits: Limits | None = None,
    checker: FrameChecker | None = None,
) -> tuple[list[str], FrameChecks]:
    """Check each key, viseme and expression alone at its own value (the crease limit is the
    stricter one for single targets). Returns the targets' names and their figures."""
    checker = checker or FrameChecker(model, limits)
    poses = list(target_poses(checker.model))
    if not poses:
        return [], _concatenate([], checker.limits)
    values = np.array([p.values for p in poses])
    viseme = np.array([p.viseme for p in poses])
    expression = np.array([p.expression for p in poses])
    figures = checker.check(checker.rig.batch(values, viseme, expression))
    figures.crease_limit = checker.limits.crease_target_degrees
    return [p.name for p in poses], figures


def _concatenate(blocks: list[FrameChecks], limits: Limits) -> FrameChecks:
    def join(name: str, dtype) -> np.ndarray:
        return np.concatenate([getattr(b, name) for b in blocks]) if blocks else np.zeros(0, dtype)

    return FrameChecks(
        limits=limits,
        times=join("times", float),
        folds=join("folds", np.int64),
        shortest_edge=join("shortest_edge", float),
        longest_edge=join("longest_edge", float),
        lip_overlap=join("lip_overlap", float),
        mouth_contacts=join("mouth_contacts", np.int64),
        eye_contacts=join("eye_contacts", np.int64),
        self_contacts=join("self_contacts", np.int64),
        crease=join("crease", float),
        crease_limit=limits.crease_degrees,
    )
