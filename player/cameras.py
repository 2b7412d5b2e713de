"""Cameras: the named views of a face, framed from its feature points, and explicit cameras.

MPEG-4 axes: +x is the face's own left, +y up, +z out of the face. A named camera sits on a
direction from the face's centre: "front" on +z; "profile_left" on +x (it sees the face's own
left side, looking along -x); "three_quarter_left" half-way between the two; the "right" views
mirror these on -x. Pure numpy: no VTK here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

_S = math.sqrt(0.5)

#: Camera name -> unit direction from the face's centre to the camera.
DIRECTIONS: dict[str, tuple[float, float, float]] = {
    "front": (0.0, 0.0, 1.0),
    "three_quarter_left": (_S, 0.0, _S),
    "three_quarter_right": (-_S, 0.0, _S),
    "profile_left": (1.0, 0.0, 0.0),
    "profile_right": (-1.0, 0.0, 0.0),
}
CAMERA_NAMES = tuple(DIRECTIONS)

DEFAULT_VIEW_ANGLE = 30.0  # degrees, vertical: a portrait lens, little perspective distortion
MARGIN = 0.12  # of the framed region's size, added on every side


@dataclass(frozen=True)
class Camera:
    """An explicit camera: where it is, what it looks at, which way is up, vertical view angle."""

    position: tuple[float, float, float]
    focal_point: tuple[float, float, float]
    view_up: tuple[float, float, float] = (0.0, 1.0, 0.0)
    view_angle: float = DEFAULT_VIEW_ANGLE

    def __post_init__(self) -> None:
        for name in ("position", "focal_point", "view_up"):
            value = tuple(float(x) for x in getattr(self, name))
            if len(value) != 3 or not all(math.isfinite(x) for x in value):
                raise ValueError(f"camera {name} must be 3 finite numbers, got {value}")
            object.__setattr__(self, name, value)
        if not 0.0 < float(self.view_angle) < 180.0:
            raise ValueError(
                f"camera view angle must be in (0, 180) degrees, got {self.view_angle}"
            )
        object.__setattr__(self, "view_angle", float(self.view_angle))
        direction = np.subtract(self.focal_point, self.position)
        if not np.linalg.norm(direction) > 0:
            raise ValueError("camera position and focal point must differ")
        if np.linalg.norm(np.cross(direction, self.view_up)) == 0:
            raise ValueError("camera view up must not be parallel to the view direction")


def framing_region(points: np.ndarray, feature_points: np.ndarray | None) -> np.ndarray:
    """(2, 3) box to frame: the feature points' box grown by `MARGIN`, within the mesh's bounds.

    The feature points span the face (chin to hairline, ear to ear), so a head with a neck or
    shoulders is framed on its face. With fewer than 3 points, or points all in a plane, the
    whole mesh is framed.
    """
    points = np.asarray(points, dtype=np.float64)
    lo, hi = points.min(axis=0), points.max(axis=0)
    if feature_points is not None and len(feature_points) >= 3:
        fp = np.asarray(feature_points, dtype=np.float64)
        flo, fhi = fp.min(axis=0), fp.max(axis=0)
        size = fhi - flo
        if np.count_nonzero(size > 1e-9 * max(float(np.max(hi - lo)), 1e-30)) >= 2:
            pad = MARGIN * float(np.max(size))
            return np.stack([np.maximum(flo - pad, lo), np.minimum(fhi + pad, hi)])
    pad = MARGIN * float(np.max(hi - lo))
    return np.stack([lo - pad, hi + pad])


def frame_camera(
    name: str,
    points: np.ndarray,
    feature_points: np.ndarray | None = None,
    aspect: float = 4 / 3,
    view_angle: float = DEFAULT_VIEW_ANGLE,
) -> Camera:
    """The named camera, at the distance where `framing_region` just fills the picture.

    ``points`` (N, 3) are the model's neutral vertices, ``feature_points`` (K, 3) its FDPs,
    ``aspect`` the picture's width / height.
    """
    if name not in DIRECTIONS:
        raise ValueError(f"unknown camera {name!r}; choose one of {', '.join(CAMERA_NAMES)}")
    region = framing_region(points, feature_points)
    centre = region.mean(axis=0)
    back = np.array(DIRECTIONS[name])
    up = np.array([0.0, 1.0, 0.0])
    right = np.cross(up, back)  # the picture's +x, seen from the camera
    corners = np.array(
        [[region[i, 0], region[j, 1], region[k, 2]] for i in (0, 1) for j in (0, 1) for k in (0, 1)]
    )
    offsets = corners - centre
    half_width = float(np.max(np.abs(offsets @ right)))
    half_height = float(np.max(np.abs(offsets @ up)))
    nearest = float(np.max(offsets @ back))  # the box's face nearest the camera
    tan_half = math.tan(math.radians(view_angle) / 2)
    distance = nearest + max(half_height / tan_half, half_width / (tan_half * aspect), 1e-9)
    return Camera(tuple(centre + distance * back), tuple(centre), tuple(up), view_angle)


def clipping_range(camera: Camera, points: np.ndarray) -> tuple[float, float]:
    """Near and far planes that keep every vertex in view even as the head turns about its centre.

    Fixed for a whole video (no per-frame reset): the sphere about the focal point that holds the
    neutral mesh, grown by half, holds it in any pose a face can take.
    """
    focal = np.asarray(camera.focal_point)
    radius = 1.5 * float(np.max(np.linalg.norm(np.asarray(points) - focal, axis=1)))
    distance = float(np.linalg.norm(np.asarray(camera.position) - focal))
    far = distance + radius
    return max(distance - radius, far * 1e-4), far


def parse_camera(text: str) -> str | Camera:
    """A camera from the command line: a name, or ``X,Y,Z:FX,FY,FZ[:UX,UY,UZ[:ANGLE]]``.

    Raises ValueError with the accepted forms.
    """
    text = text.strip()
    if text in DIRECTIONS:
        return text
    forms = (
        f"a name ({', '.join(CAMERA_NAMES)}) or POSITION:FOCAL[:VIEWUP[:ANGLE]] "
        "with comma-separated coordinates, e.g. 0,0,500:0,0,0:0,1,0:30"
    )
    fields = text.split(":")
    try:
        if not 2 <= len(fields) <= 4:
            raise ValueError
        vectors = [tuple(float(x) for x in field.split(",")) for field in fields[:3]]
        if any(len(v) != 3 for v in vectors):
            raise ValueError
        angle = float(fields[3]) if len(fields) == 4 else DEFAULT_VIEW_ANGLE
    except ValueError:
        raise ValueError(f"cannot read camera {text!r}: give {forms}") from None
    up = vectors[2] if len(vectors) == 3 else (0.0, 1.0, 0.0)
    return Camera(vectors[0], vectors[1], up, angle)
