"""Closed surfaces made of stacked rings between two poles (eyeballs, teeth, tongue)."""

from __future__ import annotations

import numpy as np

from .meshtools import loft


def ring_surface(first_pole: np.ndarray, rings: list[np.ndarray], last_pole: np.ndarray):
    """Vertices and outward triangles of a closed surface: pole, rings (closed loops, same sense), pole.

    Consecutive rings are joined by lofted strips (any vertex counts), the poles by fans. The winding is
    made outward by checking the signed volume.
    """
    verts = [np.asarray(first_pole, dtype=float)[None]]
    idx = []
    n = 1
    for r in rings:
        verts.append(np.asarray(r, dtype=float))
        idx.append(np.arange(n, n + len(r)))
        n += len(r)
    verts.append(np.asarray(last_pole, dtype=float)[None])
    V = np.vstack(verts)
    last = n
    tris = []
    r0 = idx[0]
    tris.append(np.column_stack([np.zeros(len(r0), np.int64), np.roll(r0, -1), r0]))
    for a, b in zip(idx[:-1], idx[1:], strict=True):
        tris.append(loft(a, b, V, closed=True))
    r1 = idx[-1]
    tris.append(np.column_stack([np.full(len(r1), last), r1, np.roll(r1, -1)]))
    F = np.vstack(tris).astype(np.int64)
    # Strips and fans are consistently wound by construction; make the whole surface face outward.
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    if np.einsum("ij,ij->i", a, np.cross(b, c)).sum() < 0:
        F = F[:, [0, 2, 1]]
    return V, F
