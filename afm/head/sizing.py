"""Relative target edge length over the skin: fine at the eyes, lips and nose, coarse at the back of the head.

The absolute scale is chosen by the mesher so that the vertex count matches the request; only ratios matter
here. Values are dimensionless (1 = finest).
"""

from __future__ import annotations

import numpy as np

from .proportions import HeadProportions

HEAD, MOUTH, EYE = (
    0,
    1,
    2,
)  # patch ids: outer skin, mouth cavity, eye socket (left; right by mirror)

COARSE = 2.0  # back of the head, neck
FACE = 1.5


def _ramp(d: np.ndarray, d0: float, slope: float) -> np.ndarray:
    return slope * np.maximum(d - d0, 0.0)


class Sizing:
    def __init__(self, prop: HeadProportions, eye_centre: np.ndarray, mouth_z: float):
        self.prop = prop
        self.eye = np.asarray(eye_centre, dtype=float)
        self.mouth = np.array([0.0, prop.stomion_y, mouth_z])

    def outer(self, x: np.ndarray) -> np.ndarray:
        P = self.prop
        ax = np.abs(x[:, 0])
        # Face mask: front of the head between chin and hairline.
        front = (
            np.clip((x[:, 2] - 10.0) / 40.0, 0.0, 1.0)
            * (x[:, 1] < P.hairline_y + 10.0)
            * (x[:, 1] > -125.0)
        )
        s = COARSE - (COARSE - FACE) * front
        q = np.stack([ax, x[:, 1], x[:, 2]], axis=1)
        d_eye = np.linalg.norm(q - self.eye, axis=1)
        s = np.minimum(s, 1.0 + _ramp(d_eye, 19.0, 0.035))
        dm = (q - self.mouth) * np.array([0.8, 1.2, 1.0])
        s = np.minimum(s, 1.0 + _ramp(np.linalg.norm(dm, axis=1), 22.0, 0.035))
        d_nose = np.linalg.norm(
            (q - np.array([0.0, P.nose_tip_y + 8.0, P.nose_tip_z - 12.0])) * [1.0, 0.6, 1.0], axis=1
        )
        s = np.minimum(s, 1.15 + _ramp(d_nose, 12.0, 0.035))
        d_ear = np.linalg.norm((q - np.array([72.0, -12.0, -12.0])) * [1.0, 0.6, 1.0], axis=1)
        s = np.minimum(s, 1.7 + _ramp(d_ear, 20.0, 0.04))
        return s

    def mouth_pocket(self, x: np.ndarray) -> np.ndarray:
        depth = np.maximum(self.prop.stomion_z - x[:, 2], 0.0)
        return 1.1 + np.clip((depth - 6.0) / 30.0, 0.0, 1.0) * (COARSE - 1.1)

    def eye_pocket(self, outside: np.ndarray) -> np.ndarray:
        """``outside``: angular distance (rad) from the eye opening."""
        return 1.1 + np.clip(outside / 1.6, 0.0, 1.0) * 1.1
