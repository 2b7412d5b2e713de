"""Bone under the skin (paper 3.3): the skull the tissue may slide on but not enter, the movable
jaw estimated from feature points, and eyeballs the eyelids may not enter."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from afm.builder.geometry import ray_triangle_distances
from afm.errors import AFMError
from afm.model import JawJoint
from afm.transforms import rotation_matrices


@dataclass(frozen=True)
class JawPose:
    """A jaw position: ``open`` (radians about the axis through both joints, positive opens: the
    chin goes down), ``thrust`` (model units forward, as FAP 14) and ``shift`` (model units to the
    face's right, as FAP 15)."""

    open: float = 0.0
    thrust: float = 0.0
    shift: float = 0.0

    @property
    def is_rest(self) -> bool:
        return self.open == 0.0 and self.thrust == 0.0 and self.shift == 0.0


@dataclass
class Jaw:
    """The jaw bone: a mesh through feature points at the skull depth, and the skin over it.

    ``joints`` (2, 3) are the left and right jaw joints; ``columns`` (W,) flags the skin columns
    whose inward ray hits the jaw mesh (their skull nodes move with the jaw).
    """

    vertices: np.ndarray
    triangles: np.ndarray
    joints: np.ndarray
    columns: np.ndarray
    glide: float = 0.0  # forward glide of the joints per radian of opening, per unit jaw length
    length: float = 1.0  # joint axis to chin

    @property
    def pivot(self) -> np.ndarray:
        return self.joints.mean(axis=0)

    @property
    def axis(self) -> np.ndarray:
        """Unit axis through the joints, from the right joint to the left (about +x)."""
        axis = self.joints[0] - self.joints[1]
        return axis / np.linalg.norm(axis)

    def transform(self, pose: JawPose) -> tuple[np.ndarray, np.ndarray]:
        """(R, t) with moved = R @ p + t for points on the jaw."""
        rotation = rotation_matrices(self.axis, np.array([pose.open]))[0]
        sideways = -self.axis  # FAP 15 is positive towards the face's right
        forward = self.forward
        # Opening is a hinge and a glide: the condyles slide forward on the joint as the jaw turns,
        # which is why the chin drops rather than swinging back into the throat.
        thrust = pose.thrust + self.glide * pose.open * self.length
        translation = self.pivot - rotation @ self.pivot + thrust * forward + pose.shift * sideways
        return rotation, translation

    @property
    def forward(self) -> np.ndarray:
        """Unit vector of thrust: across the joint axis, level, out of the face."""
        forward = np.cross(self.axis, np.array([0.0, 1.0, 0.0]))
        forward /= np.linalg.norm(forward)
        return forward if forward[2] >= 0 else -forward

    def amounts(self, pose: JawPose) -> tuple[float, float, float]:
        """The pose as the player's jaw moves it (`afm.JawJoint`): the opening, and the slides
        forward (thrust and the condyles' glide) and sideways, in model units."""
        forward = pose.thrust + self.glide * pose.open * self.length
        return (float(pose.open), float(forward), float(pose.shift))

    def joint(self, parts: tuple[str, ...]) -> JawJoint:
        """The jaw for the player, carrying ``parts``."""
        return JawJoint(
            pivot=tuple(self.pivot),
            axis=tuple(self.axis),
            forward=tuple(self.forward),
            sideways=tuple(-self.axis),
            parts=parts,
        )


_JAW_POINTS = ("2.1", "2.11", "2.12", "2.13", "2.14", "8.3", "8.4", "2.3", "8.2")


def jaw_missing_points(points: Mapping[str, np.ndarray]) -> list[str]:
    return [p for p in _JAW_POINTS if p not in points]


def build_jaw(
    points: Mapping[str, np.ndarray],
    surface: np.ndarray,
    normals: np.ndarray,
    directions: np.ndarray,
    depth: float,
    from_ear: float,
    glide: float = 0.0,
) -> Jaw:
    """The jaw mesh through chin, chin corners, jaw corners, lip corners and the joints.

    The joints lie between the lower and upper ear-face contacts (10.7/10.9 left, 10.8/10.10
    right), moved ``from_ear`` of the way to the jaw corners, or, without ear points, above each
    jaw corner at the height of the nose base (9.15). Every point is pushed in by the skull depth
    along the nearest skin column, so that the mesh lies at the bone; skin vertices whose ray along
    the inward normal hits it are the jaw's (paper 3.4).
    """
    missing = jaw_missing_points(points)
    if missing:
        raise AFMError(f"the jaw needs feature points {', '.join(missing)}")
    joints = []
    for lower, upper, corner in (("10.7", "10.9", "2.13"), ("10.8", "10.10", "2.14")):
        if lower in points and upper in points:
            ear = 0.5 * (points[lower] + points[upper])
            joints.append(ear + from_ear * (points[corner] - ear))
        elif "9.15" in points:
            joints.append(np.array([points[corner][0], points["9.15"][1], points[corner][2]]))
        else:
            raise AFMError(f"the jaw joints need {lower} and {upper}, or 9.15")
    lip_line = 0.5 * (points["2.3"] + points["8.2"])
    # Front view, right to left: a band from the chin's lower edge up to the lower lip, closed at
    # each end by the ramus up to the joint.
    named = [
        joints[1],  # 0 right joint
        points["2.14"],  # 1
        points["2.12"],  # 2
        points["2.1"],  # 3
        points["2.11"],  # 4
        points["2.13"],  # 5
        joints[0],  # 6 left joint
        points["8.4"],  # 7
        lip_line,  # 8
        points["8.3"],  # 9
    ]
    vertices = np.array(named, dtype=np.float64)
    nearest = np.argmin(np.linalg.norm(surface[None] - vertices[:, None], axis=2), axis=1)
    vertices = vertices + depth * directions[nearest]
    triangles = np.array(
        [[0, 1, 7], [1, 2, 7], [2, 8, 7], [2, 3, 8], [3, 4, 8], [4, 9, 8], [4, 5, 9], [5, 6, 9]]
    )
    distances = ray_triangle_distances(surface, -normals, vertices, triangles)
    columns = np.isfinite(distances) & (distances < 4.0 * depth)
    joints = np.array(joints)
    length = float(np.linalg.norm(points["2.1"] - joints.mean(axis=0)))
    return Jaw(vertices, triangles, joints, columns, glide, length)


def below_the_bite(
    points: Mapping[str, np.ndarray], joints: np.ndarray, surface: np.ndarray, margin: float
) -> np.ndarray:
    """(W,) surface vertices below the bite, between the jaw joints and in front of them: inside
    the mouth, the floor, the lower gums and the inner
    lower lip ride on the jaw too, though no ray from the outer skin reaches them."""
    height, between, in_front = _bite(points, joints, surface)
    above_chin = surface[:, 1] > points["2.1"][1] - margin
    return (height < -margin) & between & in_front & above_chin


def above_the_bite(
    points: Mapping[str, np.ndarray], joints: np.ndarray, surface: np.ndarray, margin: float
) -> np.ndarray:
    """(W,) surface vertices above the bite plane, between the jaw joints, in front of them and
    below the nose's base (9.15): inside the mouth, the palate and the upper gums, which lie on
    the maxilla (a jaw opening pulled the free palate down into the upper teeth)."""
    height, between, in_front = _bite(points, joints, surface)
    below_nose = surface[:, 1] < points["9.15"][1] if "9.15" in points else True
    return (height > margin) & between & in_front & below_nose


def _bite(points, joints, surface) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each vertex's height over the bite (the occlusal plane: level, through the mouth slit, or
    between the incisors' edges 9.10 and 9.11 where the teeth have them), and whether it lies
    between the joints and in front of them. (A plane through the joints, which sit well above
    the teeth, put the back of the palate below the bite.)"""
    incisors = [points[n] for n in ("9.10", "9.11") if n in points]
    lips = [points[n] for n in ("2.2", "2.3") if n in points]
    bite = np.mean(incisors if len(incisors) == 2 else lips, axis=0)
    between = np.abs(surface[:, 0]) < np.abs(joints[:, 0]).max()
    in_front = surface[:, 2] > joints[:, 2].max()
    return surface[:, 1] - bite[1], between, in_front


@dataclass(frozen=True)
class BoneAnchors:
    """Deep tissue bound to a bone that moves: each node held to the point of the bone where it
    sits at rest by a zero-length spring (``stiffness`` per node, force per unit of distance).

    The lattice's hypodermis-to-bone springs resist only a change of their length, and their
    diagonals a little shear, which lets the bone slide under the tissue: opened or thrust
    forward, the jaw left the chin's skin behind (on the sample head the chin followed 70% of the
    bone's opening and 30% of its thrust) and the lower teeth, which move with the bone, came
    through the skin of the lower lip. The soft tissue of the chin and the jaw line is bound to
    the mandible (its periosteum, the insertions of mentalis and the depressors), so those nodes
    are anchored to it; so is the mucosa of the mouth's floor and gums, and that of the palate
    to the maxilla (dragged by the opening jaw, it came down into the upper teeth).
    """

    nodes: np.ndarray  # (n,)
    rest: np.ndarray  # (n, 3)
    stiffness: np.ndarray  # (n,)
    on_jaw: np.ndarray  # (n,) bool: anchored to the mandible (else to the maxilla, which stays)

    def moved(self, rotation: np.ndarray, translation: np.ndarray) -> AnchorPull:
        """The pull of the anchors with the jaw moved by ``rotation`` and ``translation``."""
        targets = self.rest.copy()
        targets[self.on_jaw] = self.rest[self.on_jaw] @ rotation.T + translation
        return AnchorPull(self.nodes, targets, self.stiffness)

    def at_rest(self) -> AnchorPull:
        return AnchorPull(self.nodes, self.rest, self.stiffness)


@dataclass(frozen=True)
class AnchorPull:
    """Zero-length springs from ``nodes`` to ``targets``: forces, energy and (constant) stiffness,
    as a `muscles.MuscleLoad` has them."""

    nodes: np.ndarray
    targets: np.ndarray
    stiffness: np.ndarray

    def forces(self, positions: np.ndarray) -> np.ndarray:
        out = np.zeros_like(positions)
        out[self.nodes] = self.stiffness[:, None] * (self.targets - positions[self.nodes])
        return out

    def energy(self, positions: np.ndarray) -> float:
        offset = positions[self.nodes] - self.targets
        return float(0.5 * (self.stiffness * (offset**2).sum(axis=1)).sum())

    def blocks(self) -> tuple[np.ndarray, np.ndarray]:
        """(nodes, (n, 3, 3) blocks k I of -d force / d position)."""
        return self.nodes, self.stiffness[:, None, None] * np.eye(3)[None]


@dataclass(frozen=True)
class EyeTether:
    """Nodes that may slide over an eyeball but not leave it: past its rest distance ``radii``
    from the eye's centre a node is pulled back by a spring of stiffness ``spring`` (force per
    unit length). It has a muscle's interface (`muscles.MuscleLoad` takes it among the active pulls;
    the contraction is ignored: a constraint is not scaled with the load)."""

    nodes: np.ndarray
    centres: np.ndarray  # (n, 3)
    radii: np.ndarray
    spring: float

    def _beyond(self, positions: np.ndarray):
        offset = positions[self.nodes] - self.centres
        distance = np.linalg.norm(offset, axis=1)
        over = distance - self.radii
        out = over > 0.0
        unit = offset[out] / distance[out, None]
        return out, over[out], distance[out], unit

    def forces(self, positions: np.ndarray, contraction: float) -> tuple[np.ndarray, np.ndarray]:
        out, over, _, unit = self._beyond(positions)
        return self.nodes[out], -self.spring * over[:, None] * unit

    def energy(self, positions: np.ndarray, contraction: float) -> float:
        _, over, _, _ = self._beyond(positions)
        return float(0.5 * self.spring * (over**2).sum())

    def stiffness(self, positions: np.ndarray, contraction: float) -> tuple[np.ndarray, np.ndarray]:
        """-d force / d position: k (u u^T + (1 - r / d)(I - u u^T)) at the nodes beyond."""
        out, over, distance, unit = self._beyond(positions)
        radial = unit[:, :, None] * unit[:, None, :]
        sideways = (over / distance)[:, None, None] * (np.eye(3)[None] - radial)
        return self.nodes[out], self.spring * (radial + sideways)


@dataclass
class Eyeball:
    """An eyeball as a sphere that eyelid nodes may not enter."""

    centre: np.ndarray
    radius: float
