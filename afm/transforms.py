"""Rotations shared by the builder (the jaw) and the player (rigid parts, head rotation)."""

from __future__ import annotations

import numpy as np


def rotation_matrices(axis: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations by ``angles`` (N,) radians about the unit ``axis`` (right-hand rule)."""
    angles = np.asarray(angles, dtype=np.float64)
    x, y, z = (float(a) for a in axis)
    cross = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    c, s = np.cos(angles)[:, None, None], np.sin(angles)[:, None, None]
    return c * np.eye(3) + s * cross + (1.0 - c) * np.outer(axis, axis)


def head_rotation(pitch: np.ndarray, yaw: np.ndarray, roll: np.ndarray) -> np.ndarray:
    """(N, 3, 3) = Ry(yaw) @ Rx(pitch) @ Rz(roll): roll first, then pitch, then yaw.

    Axes and signs follow `fapstream.FAPS`: pitch about +x (positive looks down), yaw about +y
    (positive turns to the face's left), roll about +z (positive tips the head to its right).
    """
    ct, st = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    cr, sr = np.cos(roll), np.sin(roll)
    return np.stack(
        [
            np.stack([cy * cr + sy * st * sr, -cy * sr + sy * st * cr, sy * ct], axis=-1),
            np.stack([ct * sr, ct * cr, -st], axis=-1),
            np.stack([-sy * cr + cy * st * sr, sy * sr + cy * st * cr, cy * ct], axis=-1),
        ],
        axis=-2,
    )
