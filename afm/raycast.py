"""Rays against triangles (Moller-Trumbore), vectorised: the one routine every caster shares.

The builder casts rays to find the jaw under the skin, the head checks test segments against
triangles for self-intersections, and the tests count crossings to prove pockets closed; all go
through `ray_triangle`.
"""

from __future__ import annotations

import numpy as np


def ray_triangle(
    origins: np.ndarray,
    directions: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    c: np.ndarray,
    parallel: float = 1e-12,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Where rays ``origins + t directions`` meet the planes of triangles ``abc``.

    All inputs are (..., 3) and broadcast against each other (rays (R, 1, 3) against triangles
    (T, 3) give (R, T) answers). Returns ``(ok, u, v, t)``: ``ok`` is False where a ray is parallel
    to its triangle's plane (``|det| <= parallel * |e1| |e2| |d|``, a scale-free test); ``u, v``
    are the barycentric coordinates of the meeting point (inside when u, v >= 0 and u + v <= 1)
    and ``t`` its parameter along the ray (0 where not ok).
    """
    e1, e2 = b - a, c - a
    h = np.cross(directions, e2)
    det = _dot(e1, h)
    scale = np.linalg.norm(e1, axis=-1) * np.linalg.norm(e2, axis=-1)
    scale = scale * np.linalg.norm(directions, axis=-1)
    ok = np.abs(det) > parallel * scale
    inverse = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = origins - a
    u = _dot(s, h) * inverse
    q = np.cross(s, e1)
    v = _dot(directions, q) * inverse
    t = _dot(e2, q) * inverse
    return ok, u, v, t


def _dot(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return np.einsum("...k,...k->...", x, y)
