"""Bone under the skin (paper 3.3): the skull the tissue may slide on but not enter, the movable
jaw estimated from feature points, and eyeballs the eyelids may not enter."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from afm.builder.geometry import ray_triangle_distances
from afm.errors import AFMError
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
        forward = np.cross(self.axis, np.array([0.0, 1.0, 0.0]))
        forward /= np.linalg.norm(forward)
        if forward[2] < 0:
            forward = -forward
        # Opening is a hinge and a glide: the condyles slide forward on the joint as the jaw turns,
        # which is why the chin drops rather than swinging back into the throat.
        thrust = pose.thrust + self.glide * pose.open * self.length
        translation = self.pivot - rotation @ self.pivot + thrust * forward + pose.shift * sideways
        return rotation, translation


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
    """(W,) surface vertices below the plane through the jaw joints and the mouth slit, between
    the joints and in front of them: inside the mouth, the floor, the lower gums and the inner
    lower lip ride on the jaw too, though no ray from the outer skin reaches them."""
    slit = np.mean([points[n] for n in ("2.2", "2.3") if n in points], axis=0)
    axis = joints[0] - joints[1]
    normal = np.cross(axis, slit - joints.mean(axis=0))
    normal /= np.linalg.norm(normal)
    if normal[1] < 0:
        normal = -normal  # pointing up, away from the jaw
    below = (surface - slit) @ normal < -margin
    between = np.abs(surface[:, 0]) < np.abs(joints[:, 0]).max()
    in_front = surface[:, 2] > joints[:, 2].max()
    above_chin = surface[:, 1] > points["2.1"][1] - margin
    return below & between & in_front & above_chin


@dataclass
class Eyeball:
    """An eyeball as a sphere that eyelid nodes may not enter."""

    centre: np.ndarray
    radius: float
