"""Give every piece of an artist's mesh a role: skin, eyes, upper and lower teeth, tongue, other.

Artists' heads come as OBJ groups with names of their own ("helper-upper-teeth", "Teeth_Low",
"EyeL") or as one group whose disconnected pieces are the face, the eyeballs and each tooth.
The role of a part, in order of trust:

1. a feature point it holds (3.5 on the left eye, 9.11 on the lower teeth, 6.x on the tongue);
2. its name (eye / teeth or tooth with upper or lower / tongue, in any case and separator);
3. where it is, for each connected piece of what is left: an eyeball is a round piece round the
   lids' middle, a tooth or a row of them lies inside the mouth (between the jaw's corners and
   behind the lips, between the chin and the nose) above or below the bite, and a tongue is a
   solid piece in the middle of it, below the bite, as deep as it is wide. Pieces of one role
   become one part.

What each piece became, and why, goes into the build's notes.
"""

from __future__ import annotations

import re

import numpy as np

from afm.errors import MeshError
from afm.model import ROLES, Part
from afm.topology import components

# Feature points that say what a part is.
ROLE_POINTS = (
    ("3.5", "eye_l"),
    ("3.6", "eye_r"),
    ("9.11", "teeth_lower"),
    ("9.10", "teeth_upper"),
    ("9.9", "teeth_upper"),
    ("6.1", "tongue"),
    ("6.2", "tongue"),
)


def role_from_name(name: str) -> str | None:
    """The role a part's name says it has, or None: 'helper-upper-teeth' -> teeth_upper."""
    words = set(re.split(r"[^a-z]+", re.sub(r"([a-z])([A-Z])", r"\1 \2", name).lower()))
    words.discard("")
    if name in ROLES:
        return name
    if words & {"eyelash", "eyelashes", "lash", "lashes", "eyebrow", "eyebrows", "brow", "lid"}:
        return None
    if words & {"tongue"}:
        return "tongue"
    if words & {"teeth", "tooth", "teeths", "dentition"}:
        if words & {"upper", "up", "top", "maxilla", "maxillary", "u"}:
            return "teeth_upper"
        if words & {"lower", "low", "bottom", "bot", "mandible", "mandibular", "down", "d"}:
            return "teeth_lower"
        return "teeth"  # which row: from where it is
    if words & {"eye", "eyeball", "eyeballs", "eyes"}:
        if words & {"l", "left", "lt"}:
            return "eye_l"
        if words & {"r", "right", "rt"}:
            return "eye_r"
        return "eye"  # which side: from where it is
    return None


def assign_roles(
    parts: dict[str, Part], fdps: dict[str, tuple[str, int]]
) -> tuple[dict[str, Part], dict[str, tuple[str, int]], list[str]]:
    """Roles for every part (see the module's docstring); returns the parts (pieces of one role
    merged), the feature points on them, and notes saying what each piece became."""
    taken = {p.role for p in parts.values()} - {"other"}
    for point, role in ROLE_POINTS:
        if point in fdps and role not in taken:
            name = fdps[point][0]
            if parts[name].role == "other":
                parts[name].role = role
                taken.add(role)
    if sum(p.role == "skin" for p in parts.values()) != 1:
        raise MeshError("exactly one part must be the skin (the one holding 2.1)")
    skin = next(p for p in parts.values() if p.role == "skin")
    places = _Landmarks(skin, fdps, parts)
    # (label, piece, where its vertices were: (part, vertex indices), role, why)
    found: list[tuple[str, Part, tuple[str, np.ndarray], str, str]] = []
    for name, part in list(parts.items()):
        if part.role != "other":
            continue
        named = role_from_name(name)
        if named in ROLES and named not in taken:
            part.role = named
            taken.add(named)
            continue
        split = connected_pieces(part)
        for k, (piece, keep) in enumerate(split):
            label = name if len(split) == 1 else f"{name} piece {k + 1}"
            role, reason = places.role(piece, named)
            if named is not None:
                reason = f"named {name!r}, {reason}"
            if role in taken or (role in ("eye_l", "eye_r") and role in (f[3] for f in found)):
                role, reason = "other", f"{reason}, but another part is the {role} already"
            found.append((label, piece, (name, keep), role, reason))
        del parts[name]

    moves: dict[tuple[str, int], tuple[str, int]] = {}
    notes = []
    for role in dict.fromkeys(f[3] for f in found):
        group = [f for f in found if f[3] == role]
        outputs = [(role, group)] if role != "other" else [(f[0], [f]) for f in group]
        for name, members in outputs:
            name = re.sub(r"\s+", "_", name)
            while name in parts:
                name += "_"
            offset = 0
            for _, piece, (origin, keep), _, _ in members:
                for local, vertex in enumerate(keep.tolist()):
                    moves[(origin, vertex)] = (name, offset + local)
                offset += len(piece)
            parts[name] = _merge(name, role, [m[1] for m in members])
        listed = "; ".join(f"{f[0]} ({len(f[1])} vertices): {f[4]}" for f in group)
        notes.append(f"{role if role != 'other' else 'static parts'}: {listed}")
    return parts, {n: moves.get(at, at) for n, at in fdps.items()}, notes


def connected_pieces(part: Part) -> list[tuple[Part, np.ndarray]]:
    """The connected pieces of a part (seam duplicates welded), each a part of its own, with
    the part's vertex indices it holds."""
    welded = part.welded
    labels = components(len(welded.vertices), welded.triangles)[welded.representative]
    out = []
    for label in np.unique(labels[np.unique(part.triangles)]):
        keep = np.flatnonzero(labels == label)
        local = np.full(len(part), -1, dtype=np.int64)
        local[keep] = np.arange(len(keep))
        triangles = part.triangles[(labels[part.triangles] == label).all(axis=1)]
        piece = Part(
            part.name,
            part.vertices[keep],
            local[triangles],
            uvs=None if part.uvs is None else part.uvs[keep],
            colors=None if part.colors is None else part.colors[keep],
            material=part.given_material,
        )
        out.append((piece, keep))
    return out


def _merge(name: str, role: str, pieces: list[Part]) -> Part:
    offsets = np.cumsum([0] + [len(p) for p in pieces])[:-1]
    same = lambda values: None if any(v is None for v in values) else np.concatenate(values)  # noqa: E731
    return Part(
        name,
        np.concatenate([p.vertices for p in pieces]),
        np.concatenate([p.triangles + o for p, o in zip(pieces, offsets, strict=True)]),
        role=role,
        uvs=same([p.uvs for p in pieces]),
        colors=same([p.colors for p in pieces]),
        material=pieces[0].given_material,
    )


class _Landmarks:
    """Where the mouth and the eyes are, from the skin's feature points."""

    def __init__(self, skin: Part, fdps, parts) -> None:
        def point(name):
            if name not in fdps:
                return None
            part, index = fdps[name]
            return parts[part].vertices[index].astype(np.float64)

        self.point = point
        corners = [point(n) for n in ("8.3", "8.4", "2.4", "2.5") if point(n) is not None]
        inner = [point(n) for n in ("2.2", "2.3", "8.1", "8.2") if point(n) is not None]
        self.mouth = None
        if len(corners) >= 2 and inner:
            xs = [c[0] for c in corners]
            self.mw = max(xs) - min(xs)
            self.mid_x = float(np.mean(xs))
            self.bite = float(np.mean([p[1] for p in inner]))
            self.front = max(p[2] for p in inner)
            chin, nose = point("2.1"), point("9.15") if point("9.15") is not None else point("9.3")
            low = chin[1] if chin is not None else self.bite - self.mw
            high = nose[1] if nose is not None else self.bite + 0.8 * self.mw
            back = [point(n) for n in ("2.13", "2.14") if point(n) is not None]
            self.back = min(p[2] for p in back) if back else self.front - 2.0 * self.mw
            self.mouth = (low, high)
        self.lids = {}
        for side, points in (("eye_l", ("3.1", "3.3", "3.5")), ("eye_r", ("3.2", "3.4", "3.6"))):
            found = [point(n) for n in points[:2] if point(n) is not None]
            if len(found) == 2:
                self.lids[side] = (found[0] + found[1]) / 2

    def role(self, piece: Part, named: str | None) -> tuple[str, str]:
        points = piece.vertices.astype(np.float64)
        centre = (points.min(axis=0) + points.max(axis=0)) / 2
        extent = float(np.ptp(points, axis=0).max())
        if named in (None, "eye"):
            for side, lids in self.lids.items():
                radius = np.linalg.norm(points - centre, axis=1)
                round_ = np.ptp(radius) < 0.3 * radius.mean()
                if round_ and np.linalg.norm(centre - lids) < 1.5 * radius.mean():
                    return side, "a round piece under the lids"
        if self.mouth is not None and named in (None, "teeth", "tongue"):
            low, high = self.mouth
            inside = (
                abs(centre[0] - self.mid_x) < 0.75 * self.mw
                and low <= centre[1] <= high
                and self.back <= centre[2] <= self.front
            )
            if inside:
                size = np.ptp(points, axis=0)
                tongue_like = (
                    _nearest(points, centre) < 0.2 * extent  # solid, not an arch round a hole
                    and abs(centre[0] - self.mid_x) < 0.15 * self.mw
                    and min(size[0], size[2]) > 0.35 * self.mw  # as deep as it is wide
                    and centre[1] < self.bite
                )
                if named == "tongue" or (named is None and tongue_like):
                    return "tongue", "a solid piece in the middle of the mouth"
                row = "teeth_upper" if centre[1] >= self.bite else "teeth_lower"
                return (
                    row,
                    f"inside the mouth, {'above' if row == 'teeth_upper' else 'below'} the bite",
                )
        return "other", "not an eye, tooth or tongue by where it is"


def _nearest(points: np.ndarray, centre: np.ndarray) -> float:
    return float(np.linalg.norm(points - centre, axis=1).min())
