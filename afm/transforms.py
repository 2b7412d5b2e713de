"""Rotations shared by the builder (the jaw) and the player (rigid parts, head rotation).

The one-rotation functions are compiled (numba), so that the player's per-frame kernels call the
same definitions that Python code calls through the N-rotation wrappers.
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """(3, 3) rotation by ``angle`` radians about the unit ``axis`` (right-hand rule; Rodrigues)."""
    x, y, z = axis[0], axis[1], axis[2]
    c, s = math.cos(angle), math.sin(angle)
    t = 1.0 - c
    r = np.empty((3, 3))
    r[0, 0], r[0, 1], r[0, 2] = t * x * x + c, t * x * y - s * z, t * x * z + s * y
    r[1, 0], r[1, 1], r[1, 2] = t * x * y + s * z, t * y * y + c, t * y * z - s * x
    r[2, 0], r[2, 1], r[2, 2] = t * x * z - s * y, t * y * z + s * x, t * z * z + c
    return r


@numba.njit(cache=True, nogil=True)
def head_rotation_matrix(pitch: float, yaw: float, roll: float) -> np.ndarray:
    """(3, 3) = Ry(yaw) @ Rx(pitch) @ Rz(roll), written out: roll first, then pitch, then yaw."""
    ct, st = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    cr, sr = math.cos(roll), math.sin(roll)
    r = np.empty((3, 3))
    r[0, 0], r[0, 1], r[0, 2] = cy * cr + sy * st * sr, -cy * sr + sy * st * cr, sy * ct
    r[1, 0], r[1, 1], r[1, 2] = ct * sr, ct * cr, -st
    r[2, 0], r[2, 1], r[2, 2] = -sy * cr + cy * st * sr, sy * sr + cy * st * cr, cy * ct
    return r


def rotation_matrices(axis: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations by ``angles`` (N,) radians about the unit ``axis`` (right-hand rule)."""
    axis = np.asarray(axis, dtype=np.float64)
    angles = np.asarray(angles, dtype=np.float64).reshape(-1)
    return np.array([axis_rotation(axis, a) for a in angles]).reshape(-1, 3, 3)


def head_rotation(pitch: np.ndarray, yaw: np.ndarray, roll: np.ndarray) -> np.ndarray:
    """(N, 3, 3) = Ry(yaw) @ Rx(pitch) @ Rz(roll): roll first, then pitch, then yaw.

    Axes and signs follow `fapstream.FAPS`: pitch about +x (positive looks down), yaw about +y
    (positive turns to the face's left), roll about +z (positive tips the head to its right).
    """
    angles = np.broadcast_arrays(
        *(np.asarray(a, np.float64).reshape(-1) for a in (pitch, yaw, roll))
    )
    return np.array([head_rotation_matrix(*frame) for frame in zip(*angles, strict=True)]).reshape(
        -1, 3, 3
    )
