"""Small triangulation helpers used to build the coarse base mesh."""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull, cKDTree


def fibonacci_sphere(n: int) -> np.ndarray:
    """n nearly uniform unit vectors (deterministic golden-angle spiral)."""
    i = np.arange(n) + 0.5
    y = 1.0 - 2.0 * i / n
    r = np.sqrt(np.maximum(1.0 - y * y, 0.0))
    th = np.pi * (3.0 - np.sqrt(5.0)) * i
    return np.stack([r * np.cos(th), y, r * np.sin(th)], axis=1)


def sphere_triangulation(dirs: np.ndarray, midline: np.ndarray | None = None) -> np.ndarray:
    """Delaunay triangulation on the unit sphere of the directions ``dirs`` (convex hull), outward oriented.

    With ``midline`` (bool mask of directions with x == 0, all others having x > 0) the input is one half of a
    symmetric set: the hull then has a flat face in the plane x = 0, whose triangles are dropped, and the
    remaining triangles are the spherical Delaunay triangulation of the half (its boundary runs along x = 0).
    """
    d = dirs / np.linalg.norm(dirs, axis=1)[:, None]
    hull = ConvexHull(d)
    tri = hull.simplices.copy()
    if midline is not None:
        tri = tri[~midline[tri].all(axis=1)]
    a, b, c = d[tri[:, 0]], d[tri[:, 1]], d[tri[:, 2]]
    flip = np.einsum("ij,ij->i", np.cross(b - a, c - a), a + b + c) < 0
    tri[flip] = tri[flip][:, [0, 2, 1]]
    return tri


def tangent_frame(centre: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    c = centre / np.linalg.norm(centre)
    ref = np.array([0.0, 1.0, 0.0]) if abs(c[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = np.cross(ref, c)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(c, e1)


def gnomonic(dirs: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """Central projection of unit vectors onto the tangent plane at ``centre`` (great circles -> lines)."""
    c = centre / np.linalg.norm(centre)
    e1, e2 = tangent_frame(c)
    w = dirs @ c
    w = np.where(w > 1e-6, w, np.nan)
    return np.stack([(dirs @ e1) / w, (dirs @ e2) / w], axis=1)


def points_in_polygon(pts: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd rule test of 2-D points against a closed polygon (n, 2)."""
    x, y = pts[:, 0][:, None], pts[:, 1][:, None]
    x0, y0 = poly[:, 0][None, :], poly[:, 1][None, :]
    x1, y1 = np.roll(poly[:, 0], -1)[None, :], np.roll(poly[:, 1], -1)[None, :]
    cond = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xc = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    cross = cond & (x < xc)
    inside = np.count_nonzero(cross, axis=1) % 2 == 1
    return inside & np.isfinite(pts).all(axis=1)


def loft(a: np.ndarray, b: np.ndarray, pos: np.ndarray, closed: bool = False) -> np.ndarray:
    """Triangulate the strip between two vertex chains ``a`` and ``b`` (index arrays) running the same way.

    Open chains are joined end to end (a[0]-b[0], a[-1]-b[-1]); closed ones are closed back to their start
    (a[0] should face b[0]). The strip advances on whichever side gives the shorter new diagonal.
    """
    if closed:
        a = np.concatenate([a, a[:1]])
        b = np.concatenate([b, b[:1]])
    i = j = 0
    tris = []
    na, nb = len(a) - 1, len(b) - 1
    while i < na or j < nb:
        if i == na:
            adv_a = False
        elif j == nb:
            adv_a = True
        else:
            da = np.linalg.norm(pos[a[i + 1]] - pos[b[j]])
            db = np.linalg.norm(pos[a[i]] - pos[b[j + 1]])
            adv_a = da <= db
        if adv_a:
            tris.append((a[i], a[i + 1], b[j]))
            i += 1
        else:
            tris.append((a[i], b[j + 1], b[j]))
            j += 1
    return np.array(tris, dtype=np.int64)


def poisson_select(
    cands: np.ndarray, radius: np.ndarray, blockers: np.ndarray, blocker_radius: np.ndarray
):
    """Greedy Poisson-disk subset of ``cands`` (in their given order): no two closer than their radius.

    ``blockers`` (already chosen points) keep candidates within their radius away.
    Returns the indices of the selected candidates.
    """
    tree = cKDTree(cands)
    free = np.ones(len(cands), dtype=bool)
    for p, r in zip(blockers, blocker_radius, strict=True):
        free[tree.query_ball_point(p, r)] = False
    chosen = []
    for i in range(len(cands)):
        if not free[i]:
            continue
        chosen.append(i)
        free[tree.query_ball_point(cands[i], radius[i])] = False
    return np.array(chosen, dtype=np.int64)


def edges_of(tri: np.ndarray) -> np.ndarray:
    """Directed edges (3m, 2) of the triangles in order (t, k): (v_k, v_{k+1})."""
    return np.stack([tri, np.roll(tri, -1, axis=1)], axis=2).reshape(-1, 2)


def check_half_edges(tri: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(boundary directed edges, duplicated directed edges, over-used undirected edges) for validation."""
    e = edges_of(tri)
    key = np.sort(e, axis=1)
    u, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    over = u[cnt > 2]
    de, dcnt = np.unique(e, axis=0, return_counts=True)
    dup = de[dcnt > 1]
    boundary = e[cnt[inv.ravel()] == 1]
    return boundary, dup, over


def orient_consistently(tri: np.ndarray, pos: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Make the winding consistent across shared edges (breadth-first), then choose each connected
    component's overall sign by a vote of the expected outward ``normals`` (per triangle).

    Raises if the surface is not orientable (a conflict that propagation cannot resolve).
    """
    from collections import deque

    tri = tri.copy()
    m = len(tri)
    e = edges_of(tri)
    key = np.sort(e, axis=1)
    _, inv = np.unique(key, axis=0, return_inverse=True)
    inv = inv.ravel()
    owners: dict[int, list[int]] = {}
    for h, k in enumerate(inv.tolist()):
        owners.setdefault(k, []).append(h // 3)
    edge_id = {
        (int(x), int(y)): int(k) for (x, y), k in zip(key.tolist(), inv.tolist(), strict=True)
    }
    seen = np.zeros(m, dtype=bool)
    comp = np.full(m, -1)
    nc = 0
    for seed in range(m):
        if seen[seed]:
            continue
        seen[seed] = True
        comp[seed] = nc
        q = deque([seed])
        while q:
            t = q.popleft()
            rt = tri[t].tolist()
            for k in range(3):
                a, b = rt[k], rt[(k + 1) % 3]
                for u in owners[edge_id[(min(a, b), max(a, b))]]:
                    if u == t:
                        continue
                    # neighbour must contain the edge as (b, a)
                    row = tri[u].tolist()
                    ia = row.index(a)
                    same = row[(ia + 1) % 3] == b
                    if not seen[u]:
                        if same:
                            tri[u] = tri[u][[0, 2, 1]]
                        seen[u] = True
                        comp[u] = nc
                        q.append(u)
                    elif same:
                        raise RuntimeError("surface is not orientable (winding conflict)")
        nc += 1
    a, b, c = pos[tri[:, 0]], pos[tri[:, 1]], pos[tri[:, 2]]
    vote = np.einsum("ij,ij->i", np.cross(b - a, c - a), normals)
    for ci in range(nc):
        sel = comp == ci
        if vote[sel].sum() < 0:
            tri[sel] = tri[sel][:, [0, 2, 1]]
    return tri
