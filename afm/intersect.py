"""Which triangles of one surface cross which of another (or of itself), compiled: for checks that
run on every frame of a stream (the teeth, the tongue and the eyes against the skin, the skin
against itself) or every target of a build.

The test is `afm.head.checks.intersections_between`'s (a pair crosses when an edge of either
triangle passes through the other, closed, with a tiny tolerance), with a box test first: for a
few hundred triangles against a few thousand it is some thirty times faster than building a
k-d tree of bounding spheres for each frame.
"""

from __future__ import annotations

import numba
import numpy as np

_EPS = 1e-10


def crossing_pairs(
    vertices_a: np.ndarray, triangles_a: np.ndarray, vertices_b: np.ndarray, triangles_b: np.ndarray
) -> np.ndarray:
    """(P, 2) pairs (triangle of a, triangle of b) that cross, in increasing order."""
    va = np.ascontiguousarray(vertices_a, np.float64)
    vb = np.ascontiguousarray(vertices_b, np.float64)
    ta = np.ascontiguousarray(triangles_a, np.int64)
    tb = np.ascontiguousarray(triangles_b, np.int64)
    if not len(ta) or not len(tb):
        return np.zeros((0, 2), np.int64)
    return _crossing_pairs(va, ta, vb, tb)


@numba.njit(cache=True, nogil=True)
def _crossing_pairs(va, ta, vb, tb):
    low_a, high_a = _boxes(va, ta)
    low_b, high_b = _boxes(vb, tb)
    # only the triangles of b that meet a's box at all
    lo = np.empty(3)
    hi = np.empty(3)
    for k in range(3):
        lo[k] = low_a[:, k].min()
        hi[k] = high_a[:, k].max()
    near = []
    for j in range(tb.shape[0]):
        if (
            high_b[j, 0] >= lo[0]
            and low_b[j, 0] <= hi[0]
            and high_b[j, 1] >= lo[1]
            and low_b[j, 1] <= hi[1]
            and high_b[j, 2] >= lo[2]
            and low_b[j, 2] <= hi[2]
        ):
            near.append(j)
    out = []
    for i in range(ta.shape[0]):
        for j in near:
            if (
                high_b[j, 0] < low_a[i, 0]
                or low_b[j, 0] > high_a[i, 0]
                or high_b[j, 1] < low_a[i, 1]
                or low_b[j, 1] > high_a[i, 1]
                or high_b[j, 2] < low_a[i, 2]
                or low_b[j, 2] > high_a[i, 2]
            ):
                continue
            if _cross(va, ta[i], vb, tb[j]):
                out.append((i, j))
    result = np.empty((len(out), 2), np.int64)
    for k in range(len(out)):
        result[k, 0], result[k, 1] = out[k]
    return result


@numba.njit(cache=True, nogil=True)
def _boxes(v, t):
    low = np.empty((t.shape[0], 3))
    high = np.empty((t.shape[0], 3))
    for i in range(t.shape[0]):
        for k in range(3):
            a, b, c = v[t[i, 0], k], v[t[i, 1], k], v[t[i, 2], k]
            low[i, k] = min(a, b, c)
            high[i, k] = max(a, b, c)
    return low, high


@numba.njit(cache=True, nogil=True)
def _cross(va, a, vb, b) -> bool:
    """Does an edge of triangle ``a`` (of ``va``) pass through triangle ``b`` (of ``vb``), or an
    edge of ``b`` through ``a``?"""
    for k in range(3):
        if _segment_meets(va[a[k]], va[a[(k + 1) % 3]], vb[b[0]], vb[b[1]], vb[b[2]]):
            return True
        if _segment_meets(vb[b[k]], vb[b[(k + 1) % 3]], va[a[0]], va[a[1]], va[a[2]]):
            return True
    return False


@numba.njit(cache=True, nogil=True)
def _segment_meets(p, q, a, b, c) -> bool:
    """Moller-Trumbore: does the segment p-q meet the closed triangle abc (not lying in it)?"""
    e1 = b - a
    e2 = c - a
    d = q - p
    h0 = d[1] * e2[2] - d[2] * e2[1]
    h1 = d[2] * e2[0] - d[0] * e2[2]
    h2 = d[0] * e2[1] - d[1] * e2[0]
    det = e1[0] * h0 + e1[1] * h1 + e1[2] * h2
    scale = np.sqrt((e1 @ e1) * (e2 @ e2) * (d @ d))
    if abs(det) <= 1e-12 * scale:
        return False
    inverse = 1.0 / det
    s = p - a
    u = (s[0] * h0 + s[1] * h1 + s[2] * h2) * inverse
    if u < -_EPS or u > 1.0 + _EPS:
        return False
    q0 = s[1] * e1[2] - s[2] * e1[1]
    q1 = s[2] * e1[0] - s[0] * e1[2]
    q2 = s[0] * e1[1] - s[1] * e1[0]
    v = (d[0] * q0 + d[1] * q1 + d[2] * q2) * inverse
    if v < -_EPS or u + v > 1.0 + _EPS:
        return False
    t = (e2[0] * q0 + e2[1] * q1 + e2[2] * q2) * inverse
    return -_EPS <= t <= 1.0 + _EPS


def self_crossings(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """(P, 2) pairs (i < j) of triangles of one surface that cross and share no vertex (a
    surface folding through itself: an inner lip coming out through the chin)."""
    v = np.ascontiguousarray(vertices, np.float64)
    t = np.ascontiguousarray(triangles, np.int64)
    if len(t) < 2:
        return np.zeros((0, 2), np.int64)
    return _self_crossings(v, t)


@numba.njit(cache=True, nogil=True)
def _self_crossings(v, t):
    low, high = _boxes(v, t)
    # sweep along x: each triangle against those that start before it ends
    order = np.argsort(low[:, 0])
    out = []
    for a in range(order.shape[0]):
        i = order[a]
        for b in range(a + 1, order.shape[0]):
            j = order[b]
            if low[j, 0] > high[i, 0]:
                break
            if (
                high[j, 1] < low[i, 1]
                or low[j, 1] > high[i, 1]
                or high[j, 2] < low[i, 2]
                or low[j, 2] > high[i, 2]
            ):
                continue
            shared = False
            for p in range(3):
                for q in range(3):
                    if t[i, p] == t[j, q]:
                        shared = True
            if shared:
                continue
            if _cross(v, t[i], v, t[j]):
                out.append((min(i, j), max(i, j)))
    result = np.empty((len(out), 2), np.int64)
    for k in range(len(out)):
        result[k, 0], result[k, 1] = out[k]
    return result
