"""The Animatable Face Model: geometry in parts, feature points, FAPU, morph targets, rigid channels.

An `AnimatableFaceModel` is plain data: everything the player needs to turn FAP values into vertex
positions, and nothing it would have to compute. The rules that give the data meaning:

* Low-level FAP ``n`` has one or more `MorphKey` s, each a reference value (in FAP units) and the
  displacement of the vertices at that value. One key: weight = value / reference (the paper's
  rule). Several: a piecewise-linear curve through 0 (``player.blend`` has the details).
* Visemes 1..14 and expressions 1..6 have one `MorphTarget` each, weighted blend/63 and
  intensity/63 by FAP 1 and FAP 2.
* A `RigidChannel` moves a whole part: rotates it about a pivot or translates it, by an amount per
  unit of a FAP's value (eyeballs, lower teeth and tongue following the jaw).
* Head rotation (FAPs 48-50) turns every part about ``head_pivot``.
* ``unsupported`` lists the FAPs the model cannot perform, with the reason (the paper's -1).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

import fapstream
from afm.fapu import Fapu
from afm.topology import Welded, weld

ROLES = ("skin", "eye_l", "eye_r", "teeth_upper", "teeth_lower", "tongue", "other")
EYE_ROLES = ("eye_l", "eye_r")

# Default look of each role: diffuse colour (RGB 0..1), specular strength and power.
DEFAULT_MATERIALS = {
    "skin": ((0.86, 0.67, 0.56), 0.15, 12.0),
    "eye_l": ((0.95, 0.95, 0.93), 0.6, 60.0),
    "eye_r": ((0.95, 0.95, 0.93), 0.6, 60.0),
    "teeth_upper": ((0.93, 0.91, 0.84), 0.4, 30.0),
    "teeth_lower": ((0.93, 0.91, 0.84), 0.4, 30.0),
    "tongue": ((0.72, 0.33, 0.36), 0.3, 20.0),
    "other": ((0.6, 0.6, 0.6), 0.2, 15.0),
}


@dataclass
class Material:
    """How a part looks: diffuse colour (RGB, 0..1), specular strength and power, optional texture."""

    color: tuple[float, float, float] = (0.6, 0.6, 0.6)
    specular: float = 0.2
    specular_power: float = 15.0
    texture: np.ndarray | None = None  # (H, W, 3 or 4) uint8, used with the part's UVs

    @classmethod
    def for_role(cls, role: str) -> Material:
        color, specular, power = DEFAULT_MATERIALS.get(role, DEFAULT_MATERIALS["other"])
        return cls(color=color, specular=specular, specular_power=power)


class Part:
    """One mesh of the face: the skin, an eyeball, the teeth, the tongue...

    ``vertices`` (V, 3) float32 and ``triangles`` (T, 3) int32 are kept exactly as given (the file's
    order); ``uvs`` (V, 2) float32 and ``colors`` (V, 3) uint8 are optional. The welded view, which
    merges seam duplicates, is computed on first use and cached.
    """

    def __init__(
        self,
        name: str,
        vertices: np.ndarray,
        triangles: np.ndarray,
        role: str = "other",
        uvs: np.ndarray | None = None,
        colors: np.ndarray | None = None,
        material: Material | None = None,
    ) -> None:
        self.name = str(name)
        # A material given (here or later) is kept; otherwise the part looks as its role does,
        # and a change of role (the builder finds the eyes and teeth after a mesh is read)
        # brings the new role's look.
        self._material = material
        self._material_given = material is not None
        self.role = role
        self.vertices = np.ascontiguousarray(vertices, dtype=np.float32)
        self.triangles = np.ascontiguousarray(triangles, dtype=np.int32)
        if self.vertices.ndim != 2 or self.vertices.shape[1] != 3:
            raise ValueError(f"part {name!r}: vertices must be (V, 3), got {self.vertices.shape}")
        if self.triangles.ndim != 2 or self.triangles.shape[1] != 3:
            raise ValueError(f"part {name!r}: triangles must be (T, 3), got {self.triangles.shape}")
        n = len(self.vertices)
        if self.triangles.size and (self.triangles.min() < 0 or self.triangles.max() >= n):
            raise ValueError(
                f"part {name!r}: a triangle names vertex {int(self.triangles.max())}, "
                f"but the part has {n} vertices"
            )
        self.uvs = None if uvs is None else np.ascontiguousarray(uvs, dtype=np.float32)
        if self.uvs is not None and self.uvs.shape != (n, 2):
            raise ValueError(f"part {name!r}: uvs must be ({n}, 2), got {self.uvs.shape}")
        self.colors = None if colors is None else np.ascontiguousarray(colors, dtype=np.uint8)
        if self.colors is not None and self.colors.shape != (n, 3):
            raise ValueError(f"part {name!r}: colors must be ({n}, 3), got {self.colors.shape}")

    @property
    def role(self) -> str:
        """What the part is: one of `ROLES` (skin, eye_l, eye_r, teeth_upper, ...)."""
        return self._role

    @role.setter
    def role(self, role: str) -> None:
        if role not in ROLES:
            raise ValueError(
                f"part {self.name!r}: role must be one of {', '.join(ROLES)}, got {role!r}"
            )
        self._role = role
        if not self._material_given:
            self._material = Material.for_role(role)

    @property
    def material(self) -> Material:
        """How the part looks: the one given, else its role's default."""
        return self._material

    @material.setter
    def material(self, material: Material) -> None:
        self._material = material
        self._material_given = True

    @property
    def given_material(self) -> Material | None:
        """The material given to the part, or None when it looks as its role does (for code
        that makes a new part out of this one and wants it to follow its own role)."""
        return self._material if self._material_given else None

    def __len__(self) -> int:
        return len(self.vertices)

    @cached_property
    def welded(self) -> Welded:
        """The surface with coincident (seam) vertices merged; see `afm.topology.weld`."""
        return weld(self.vertices, self.triangles)

    def copy(self, **changes) -> Part:
        fields = {
            "name": self.name,
            "vertices": self.vertices.copy(),
            "triangles": self.triangles.copy(),
            "role": self.role,
            "uvs": None if self.uvs is None else self.uvs.copy(),
            "colors": None if self.colors is None else self.colors.copy(),
            "material": self.given_material,
        }
        fields.update(changes)
        return Part(**fields)

    def __repr__(self) -> str:
        return f"<Part {self.name!r} ({self.role}): {len(self)} vertices, {len(self.triangles)} triangles>"


@dataclass
class Displacement:
    """Sparse displacements of one part: vertex ``indices`` (n,) int32 moved by ``deltas`` (n, 3)."""

    indices: np.ndarray
    deltas: np.ndarray

    def __post_init__(self) -> None:
        self.indices = np.ascontiguousarray(self.indices, dtype=np.int32)
        self.deltas = np.ascontiguousarray(self.deltas, dtype=np.float32)
        if self.indices.ndim != 1 or self.deltas.shape != (len(self.indices), 3):
            raise ValueError(
                f"displacement: indices (n,) and deltas (n, 3) must agree, got "
                f"{self.indices.shape} and {self.deltas.shape}"
            )

    @classmethod
    def from_dense(cls, deltas: np.ndarray, threshold: float = 0.0) -> Displacement:
        """Keep the vertices that move by more than ``threshold``."""
        deltas = np.asarray(deltas, dtype=np.float32)
        moved = np.flatnonzero(np.linalg.norm(deltas, axis=1) > threshold)
        return cls(moved, deltas[moved])

    def dense(self, n_vertices: int) -> np.ndarray:
        out = np.zeros((n_vertices, 3), np.float32)
        out[self.indices] = self.deltas
        return out


#: A target's jaw: (opening in radians, slide forward, slide sideways) in model units.
JawAmounts = tuple[float, float, float]
NO_JAW: JawAmounts = (0.0, 0.0, 0.0)


@dataclass
class MorphTarget:
    """A deformation of the face: per part name, a sparse `Displacement`, and where the target
    puts the jaw (`JawJoint`): the parts that ride on it move with the skin that was simulated
    over it, at every weight."""

    displacements: dict[str, Displacement] = field(default_factory=dict)
    jaw: JawAmounts = NO_JAW

    def __post_init__(self) -> None:
        jaw = tuple(float(x) for x in self.jaw)
        if len(jaw) != 3 or not all(np.isfinite(jaw)):
            raise ValueError(f"a target's jaw must be three finite numbers, got {self.jaw}")
        self.jaw = jaw


@dataclass
class MorphKey(MorphTarget):
    """A low-level FAP's morph target at ``reference`` FAP units (the value at which it applies)."""

    reference: float = 1.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if not np.isfinite(self.reference) or self.reference == 0:
            raise ValueError(f"a morph key needs a non-zero reference value, got {self.reference}")


@dataclass
class RigidChannel:
    """A FAP that moves a whole part rigidly.

    ``kind`` is ``"rotate"`` (about ``pivot``, around ``axis``, by ``per_unit`` radians per FAP
    unit) or ``"translate"`` (along ``axis`` by ``per_unit`` model units per FAP unit). A part's
    channels apply in the order the model lists them, after its morph targets.
    """

    fap: int
    part: str
    kind: str
    axis: tuple[float, float, float]
    per_unit: float
    pivot: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if self.kind not in ("rotate", "translate"):
            raise ValueError(
                f"rigid channel kind must be 'rotate' or 'translate', got {self.kind!r}"
            )
        axis = np.asarray(self.axis, dtype=np.float64)
        length = float(np.linalg.norm(axis))
        if not np.isfinite(length) or length == 0:
            raise ValueError(f"rigid channel for FAP {self.fap}: axis must be non-zero")
        self.axis = tuple(float(x) for x in axis / length)
        self.pivot = tuple(float(x) for x in self.pivot)
        self.per_unit = float(self.per_unit)


@dataclass(frozen=True)
class JawJoint:
    """The mandible as the player moves it: the ``parts`` that ride on it (lower teeth, tongue)
    turn by a frame's jaw opening about ``axis`` through ``pivot`` (positive: the chin goes
    down), then slide along ``forward`` and ``sideways`` (unit vectors; sideways is towards the
    face's right, as FAP 15). A frame's jaw amounts are the weighted sum of its targets' (each
    target records the jaw it was simulated with), so the teeth stay with the tissue over them.
    """

    pivot: tuple[float, float, float]
    axis: tuple[float, float, float]
    forward: tuple[float, float, float]
    sideways: tuple[float, float, float]
    parts: tuple[str, ...]

    def __post_init__(self) -> None:
        for name in ("pivot", "axis", "forward", "sideways"):
            value = np.asarray(getattr(self, name), dtype=np.float64)
            if value.shape != (3,) or not np.all(np.isfinite(value)):
                raise ValueError(f"jaw {name} must be three finite numbers")
            if name != "pivot":
                length = float(np.linalg.norm(value))
                if not length > 0:
                    raise ValueError(f"jaw {name} must be non-zero")
                value = value / length
            object.__setattr__(self, name, tuple(float(x) for x in value))
        object.__setattr__(self, "parts", tuple(str(p) for p in self.parts))


class AnimatableFaceModel:
    """A face that plays FAP streams: parts, feature points, FAPU, morph targets, rigid channels.

    Parameters
    ----------
    parts : list of Part
        The meshes; exactly one should have the role ``"skin"`` (the surface that holds FDP 2.1).
    fdps : mapping
        Feature point name (``"2.1"``) -> (part name, vertex index).
    fapu : Fapu
        The FAPU0 lengths in model units.
    fap_targets : mapping
        Low-level FAP number -> list of `MorphKey`.
    visemes, expressions : mapping
        Viseme number 1..14 / expression number 1..6 -> `MorphTarget`.
    rigid : list of RigidChannel
    jaw : JawJoint or None
        The mandible and the parts that ride on it, moved by the targets' jaw amounts.
    head_pivot : (3,) or None
        Centre of head rotation (FAPs 48-50); ``None`` if the model cannot turn its head.
    unsupported : mapping
        FAP number -> why the model cannot perform it.
    provenance : mapping
        Free-form metadata (source mesh hash, tool and version, build parameters).
    """

    def __init__(
        self,
        parts: list[Part],
        fdps: Mapping[str, tuple[str, int]],
        fapu: Fapu,
        fap_targets: Mapping[int, list[MorphKey]] | None = None,
        visemes: Mapping[int, MorphTarget] | None = None,
        expressions: Mapping[int, MorphTarget] | None = None,
        rigid: list[RigidChannel] | None = None,
        jaw: JawJoint | None = None,
        head_pivot: np.ndarray | None = None,
        unsupported: Mapping[int, str] | None = None,
        provenance: Mapping | None = None,
    ) -> None:
        self.parts: dict[str, Part] = {}
        for part in parts:
            if part.name in self.parts:
                raise ValueError(f"two parts are named {part.name!r}")
            self.parts[part.name] = part
        self.fdps = {str(k): (str(p), int(i)) for k, (p, i) in dict(fdps).items()}
        self.fapu = fapu
        self.fap_targets = {
            int(n): sorted(keys, key=lambda k: k.reference)
            for n, keys in (fap_targets or {}).items()
        }
        self.visemes = {int(n): t for n, t in (visemes or {}).items()}
        self.expressions = {int(n): t for n, t in (expressions or {}).items()}
        self.rigid = list(rigid or [])
        self.jaw = jaw
        self.head_pivot = None if head_pivot is None else np.asarray(head_pivot, np.float64)
        self.unsupported = {int(n): str(why) for n, why in (unsupported or {}).items()}
        self.provenance = dict(provenance or {})
        self.validate()

    # -- checks ----------------------------------------------------------------------------------

    def validate(self) -> None:
        """Check that every index, name and number refers to something that exists."""
        for point, (part, index) in self.fdps.items():
            if point not in fapstream.FDPS:
                raise ValueError(f"feature point {point!r} is not an MPEG-4 feature point")
            self._check_index(f"feature point {point}", part, np.array([index]))
        for number, keys in self.fap_targets.items():
            fap = fapstream.FAPS[number] if 1 <= number <= 68 else None
            if fap is None or fap.is_high_level:
                raise ValueError(f"morph keys are for low-level FAPs 3..68, got FAP {number}")
            if not keys:
                raise ValueError(f"FAP {number} has an empty list of morph keys")
            references = [k.reference for k in keys]
            if len(set(references)) != len(references):
                raise ValueError(f"FAP {number}: two morph keys share a reference value")
            for key in keys:
                self._check_target(f"FAP {number} key {key.reference:g}", key)
        for table, top, what in ((self.visemes, 14, "viseme"), (self.expressions, 6, "expression")):
            for number, target in table.items():
                if not 1 <= number <= top:
                    raise ValueError(f"{what} numbers run 1..{top}, got {number}")
                self._check_target(f"{what} {number}", target)
        for channel in self.rigid:
            if channel.part not in self.parts:
                raise ValueError(
                    f"rigid channel for FAP {channel.fap} names no part {channel.part!r}"
                )
            if not 3 <= channel.fap <= 68:
                raise ValueError(f"rigid channels are for low-level FAPs, got FAP {channel.fap}")
        if self.jaw is not None:
            for part in self.jaw.parts:
                if part not in self.parts:
                    raise ValueError(f"the jaw names no part {part!r}")
        if self.head_pivot is not None and self.head_pivot.shape != (3,):
            raise ValueError(f"head_pivot must be (3,), got {self.head_pivot.shape}")
        for number in self.unsupported:
            if not 1 <= number <= 68:
                raise ValueError(f"unsupported FAP {number} is not a FAP")

    def _check_index(self, what: str, part: str, indices: np.ndarray) -> None:
        if part not in self.parts:
            raise ValueError(f"{what} names no part {part!r}")
        n = len(self.parts[part])
        if indices.size and (indices.min() < 0 or indices.max() >= n):
            raise ValueError(
                f"{what}: vertex {int(indices.max())} is out of range for part {part!r} ({n} vertices)"
            )

    def _check_target(self, what: str, target: MorphTarget) -> None:
        for part, displacement in target.displacements.items():
            self._check_index(what, part, displacement.indices)
            if len(np.unique(displacement.indices)) != len(displacement.indices):
                raise ValueError(f"{what}: a vertex of part {part!r} is listed twice")

    # -- views -----------------------------------------------------------------------------------

    @property
    def skin(self) -> Part:
        """The skin part (the one with role ``"skin"``, or else the part that holds FDP 2.1)."""
        for part in self.parts.values():
            if part.role == "skin":
                return part
        if "2.1" in self.fdps:
            return self.parts[self.fdps["2.1"][0]]
        raise ValueError("the model has no skin part")

    def fdp_position(self, point: str) -> np.ndarray:
        part, index = self.fdps[point]
        return self.parts[part].vertices[index].astype(np.float64)

    def targets(self) -> list[MorphTarget]:
        """Every morph target: the low-level keys (by FAP, then reference), the visemes, the
        expressions."""
        keys = [k for n in sorted(self.fap_targets) for k in self.fap_targets[n]]
        high = [self.visemes[n] for n in sorted(self.visemes)]
        return keys + high + [self.expressions[n] for n in sorted(self.expressions)]

    def supported_faps(self) -> list[int]:
        """Low-level FAPs that move something: by morph keys, rigid channels or head rotation."""
        numbers = set(self.fap_targets) | {c.fap for c in self.rigid}
        if self.head_pivot is not None:
            numbers |= {48, 49, 50}
        return sorted(numbers)

    @property
    def n_vertices(self) -> int:
        return sum(len(p) for p in self.parts.values())

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, AnimatableFaceModel):
            return NotImplemented
        return _models_equal(self, other)

    __hash__ = None

    def __repr__(self) -> str:
        return (
            f"<AnimatableFaceModel: {len(self.parts)} parts, {self.n_vertices} vertices, "
            f"{len(self.fap_targets)} FAP targets, {len(self.visemes)} visemes, "
            f"{len(self.expressions)} expressions, {len(self.rigid)} rigid channels>"
        )


def _targets_equal(a: MorphTarget, b: MorphTarget) -> bool:
    if set(a.displacements) != set(b.displacements) or a.jaw != b.jaw:
        return False
    return all(
        np.array_equal(a.displacements[p].indices, b.displacements[p].indices)
        and np.array_equal(a.displacements[p].deltas, b.displacements[p].deltas)
        for p in a.displacements
    )


def _parts_equal(a: Part, b: Part) -> bool:
    def same(x, y):
        return (x is None and y is None) or (
            x is not None and y is not None and np.array_equal(x, y)
        )

    return (
        (a.name, a.role) == (b.name, b.role)
        and np.array_equal(a.vertices, b.vertices)
        and np.array_equal(a.triangles, b.triangles)
        and same(a.uvs, b.uvs)
        and same(a.colors, b.colors)
        and (a.material.color, a.material.specular, a.material.specular_power)
        == (b.material.color, b.material.specular, b.material.specular_power)
        and same(a.material.texture, b.material.texture)
    )


def _models_equal(a: AnimatableFaceModel, b: AnimatableFaceModel) -> bool:
    return (
        list(a.parts) == list(b.parts)
        and all(_parts_equal(a.parts[n], b.parts[n]) for n in a.parts)
        and a.fdps == b.fdps
        and a.fapu == b.fapu
        and set(a.fap_targets) == set(b.fap_targets)
        and all(
            len(a.fap_targets[n]) == len(b.fap_targets[n])
            and all(
                ka.reference == kb.reference and _targets_equal(ka, kb)
                for ka, kb in zip(a.fap_targets[n], b.fap_targets[n], strict=True)
            )
            for n in a.fap_targets
        )
        and set(a.visemes) == set(b.visemes)
        and all(_targets_equal(a.visemes[n], b.visemes[n]) for n in a.visemes)
        and set(a.expressions) == set(b.expressions)
        and all(_targets_equal(a.expressions[n], b.expressions[n]) for n in a.expressions)
        and a.rigid == b.rigid
        and a.jaw == b.jaw
        and (
            (a.head_pivot is None and b.head_pivot is None)
            or (
                a.head_pivot is not None
                and b.head_pivot is not None
                and np.array_equal(a.head_pivot, b.head_pivot)
            )
        )
        and a.unsupported == b.unsupported
        and a.provenance == b.provenance
    )
