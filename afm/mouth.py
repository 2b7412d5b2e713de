"""The mouth slit of a face mesh: which skin vertices lie on the upper lip's edge and which on the
lower's.

The builder keeps the lips apart in its lattice and presses them together without letting them
pass; the player keeps them from crossing when targets add up. Both need to know the two edges,
even where the lips meet in a row of coincident vertices (a closed mouth), which welding would
sew into one.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

#: The inner lip contour from the right corner to the left, each step the mean of the points.
INNER_LIP_CHAIN = (("2.5",), ("2.7", "2.9"), ("2.2", "2.3"), ("2.6", "2.8"), ("2.4",))
UPPER, LOWER = 1, 2


def lip_sides(
    vertices: np.ndarray, triangles: np.ndarray, points: Mapping[str, np.ndarray], mw0: float
) -> np.ndarray:
    """(V,) 1 for vertices of the upper lip along the mouth slit, 2 for the lower lip's, 0
    elsewhere: the vertices along the slit and those of the lips' facing inner surfaces.

    When the lips meet in a row of coincident vertices (a closed mouth), welding them would sew the
    upper lip to the lower one; the side of a slit vertex is where its triangles lie.
    """
    chain = []
    for names in INNER_LIP_CHAIN:
        present = [points[n] for n in names if n in points]
        if present:
            chain.append(np.mean(present, axis=0))
    sides = np.zeros(len(vertices), np.int64)
    if len(chain) < 3:
        return sides
    chain = np.array(chain)
    tolerance = 0.04 * mw0
    near = np.zeros(len(vertices), bool)
    height = np.zeros(len(vertices))  # of the slit line under each vertex
    for a, b in zip(chain[:-1], chain[1:], strict=True):
        ab = b - a
        if not ab @ ab > 0:  # two points of the chain at one place: no segment between them
            continue
        t = np.clip((vertices - a) @ ab / (ab @ ab), 0.0, 1.0)
        foot = a + t[:, None] * ab
        close = np.linalg.norm(vertices - foot, axis=1) < tolerance
        height[close] = foot[close, 1]
        near |= close
    # The corners themselves join the lips: those may weld.
    for corner in chain[[0, -1]]:
        near &= np.linalg.norm(vertices - corner, axis=1) > tolerance
    centroids = vertices[triangles].mean(axis=1)[:, 1]
    above = np.zeros(len(vertices))
    count = np.zeros(len(vertices))
    for k in range(3):
        np.add.at(above, triangles[:, k], centroids)
        np.add.at(count, triangles[:, k], 1.0)
    mean = above / np.maximum(count, 1)
    sides[near & (mean >= height)] = UPPER
    sides[near & (mean < height)] = LOWER
    upper, lower = _facing_surfaces(vertices, triangles, points, chain, mw0)
    sides[upper & (sides == 0)] = UPPER
    sides[lower & (sides == 0)] = LOWER
    return sides


def _facing_surfaces(vertices, triangles, points, chain, mw0) -> tuple[np.ndarray, np.ndarray]:
    """The lips' inner surfaces that face each other across the mouth, behind their edges: the
    upper lip's facing down, above the slit, the lower's facing up, below it, between the
    corners, within 0.15 MW0 of the slit in height and 0.3 MW0 behind it. (The edges alone kept
    only a few vertices apart; pressed together, the lips passed through each other between
    them.)"""
    from afm.topology import vertex_normals

    x = np.asarray(vertices, np.float64)
    normals = vertex_normals(x, triangles)
    slit = chain[len(chain) // 2]
    corners = chain[[0, -1], 0]
    inside = (
        (x[:, 0] > corners.min())
        & (x[:, 0] < corners.max())
        & (np.abs(x[:, 1] - slit[1]) < 0.15 * mw0)
        & (x[:, 2] > slit[2] - 0.3 * mw0)
        & (x[:, 2] < slit[2] + 0.05 * mw0)
    )
    upper = inside & (x[:, 1] > slit[1]) & (normals[:, 1] < -0.5)
    lower = inside & (x[:, 1] < slit[1]) & (normals[:, 1] > 0.5)
    return upper, lower


def lip_pairs(x: np.ndarray, upper: np.ndarray, lower: np.ndarray) -> np.ndarray:
    """(P, 2) pairs (upper, lower) of the indices ``upper`` and ``lower`` into positions ``x``
    that face each other across the mouth: each upper one with the lower one nearest to it across
    the mouth's width and depth (x and z), and each lower one with its nearest upper one. A pair
    whose upper member lies below its lower one at rest is no pair."""
    upper, lower = np.asarray(upper, np.int64), np.asarray(lower, np.int64)
    if not len(upper) or not len(lower):
        return np.zeros((0, 2), np.int64)
    flat = x[:, [0, 2]]
    across = np.linalg.norm(flat[upper][:, None, :] - flat[lower][None, :, :], axis=2)
    pairs = {(int(u), int(lower[j])) for u, j in zip(upper, across.argmin(axis=1), strict=True)}
    pairs |= {(int(upper[i]), int(w)) for w, i in zip(lower, across.argmin(axis=0), strict=True)}
    pairs = np.array(sorted(pairs), np.int64).reshape(-1, 2)
    return pairs[x[pairs[:, 0], 1] >= x[pairs[:, 1], 1]]
