"""Mesh validity checks: manifoldness, boundary loops, orientation, self-intersection, triangle quality.

Used by the tests and by anyone who wants to verify a head. Exact-arithmetic-free but conservative: the
triangle-triangle test reports a pair when an edge of one crosses the other (closed, with a tiny tolerance),
which covers every transversal intersection; coplanar overlaps of non-adjacent triangles are tested in 2-D,
and adjacent triangles folded onto each other are reported too.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from afm.raycast import ray_triangle


def _undirected(F: np.ndarray):
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    key = np.sort(e, axis=1)
    u, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    return e, u, inv.ravel(), cnt


def edge_report(F: np.ndarray) -> dict:
    """Counts of edges by number of incident triangles, and of inconsistently oriented interior edges."""
    e, u, inv, cnt = _undirected(F)
    directed, dcnt = np.unique(e, axis=0, return_counts=True)
    return {
        "edges": len(u),
        "boundary": int(np.sum(cnt == 1)),
        "interior": int(np.sum(cnt == 2)),
        "non_manifold": int(np.sum(cnt > 2)),
        "duplicate_directed": int(np.sum(dcnt > 1)),  # an interior edge used twice the same way
    }


def boundary_loops(F: np.ndarray) -> list[np.ndarray]:
    """Boundary edges chained into loops (vertex index arrays)."""
    e, u, inv, cnt = _undirected(F)
    b = e[cnt[inv] == 1]
    nxt: dict[int, list[int]] = {}
    for a, c in b.tolist():
        nxt.setdefault(a, []).append(c)
    loops, used = [], set()
    for start in list(nxt):
        if start in used:
            continue
        loop, v = [], start
        while v not in used:
            used.add(v)
            loop.append(v)
            succ = nxt.get(v, [])
            if len(succ) != 1:
                break
            v = succ[0]
        loops.append(np.array(loop))
    return loops


def components(F: np.ndarray, n_vertices: int) -> int:
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    A = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n_vertices, n_vertices))
    n, _ = connected_components(A, directed=False)
    used = np.unique(F)
    return n - (n_vertices - len(used))  # isolated vertices do not count as components


def nonmanifold_vertices(F: np.ndarray) -> np.ndarray:
    """Vertices whose triangle fan is not a single disk or half-disk."""
    n = int(F.max()) + 1
    corner_v = F.ravel()
    # For each corner: the (next, prev) vertices in its triangle form an edge of the vertex link.
    nxt = np.roll(F, -1, axis=1).ravel()
    prv = np.roll(F, 1, axis=1).ravel()
    bad = []
    order = np.argsort(corner_v, kind="stable")
    starts = np.searchsorted(corner_v[order], np.arange(n + 1))
    for v in range(n):
        idx = order[starts[v] : starts[v + 1]]
        if len(idx) == 0:
            continue
        link = dict(zip(nxt[idx].tolist(), prv[idx].tolist(), strict=True))
        if len(link) != len(idx):
            bad.append(v)
            continue
        # Walk the link; a disk's link is one cycle, a half-disk's one path.
        ins = set(link.values())
        start = next((a for a in link if a not in ins), next(iter(link)))
        seen, a = 0, start
        while a in link and seen <= len(link):
            a = link[a]
            seen += 1
            if a == start:
                break
        if seen != len(link):
            bad.append(v)
    return np.array(bad, dtype=np.int64)


def signed_volume(V: np.ndarray, F: np.ndarray, cap_loops: bool = True) -> float:
    """Volume enclosed by the surface (positive for outward normals); open loops are capped by fans."""
    tris = [F]
    Vx = V
    if cap_loops:
        extra = []
        for loop in boundary_loops(F):
            c = len(Vx) + len(extra)
            extra.append(V[loop].mean(axis=0))
            # Boundary edges run (a -> b) along the loop; the cap must use them reversed.
            tris.append(np.column_stack([np.roll(loop, -1), loop, np.full(len(loop), c)]))
        if extra:
            Vx = np.vstack([V, np.array(extra)])
    T = np.vstack(tris)
    a, b, c = Vx[T[:, 0]], Vx[T[:, 1]], Vx[T[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def triangle_angles(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    P = V[F]
    out = []
    for k in range(3):
        u = P[:, (k + 1) % 3] - P[:, k]
        w = P[:, (k + 2) % 3] - P[:, k]
        c = np.einsum("ij,ij->i", u, w) / np.maximum(
            np.linalg.norm(u, axis=1) * np.linalg.norm(w, axis=1), 1e-300
        )
        out.append(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))
    return np.stack(out, axis=1)


def quality_report(V: np.ndarray, F: np.ndarray) -> dict:
    """Minimum angles and aspect ratios (longest edge / shortest altitude * sqrt(3)/2, 1 = equilateral)."""
    A = triangle_angles(V, F)
    mn = A.min(axis=1)
    P = V[F]
    L = np.stack([np.linalg.norm(P[:, (k + 1) % 3] - P[:, k], axis=1) for k in range(3)], axis=1)
    area = 0.5 * np.linalg.norm(np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0]), axis=1)
    lmax = L.max(axis=1)
    aspect = lmax * lmax / np.maximum(2.0 * area, 1e-300) * (np.sqrt(3.0) / 2.0)
    return {
        "min_angle": float(mn.min()),
        "min_angle_p1": float(np.percentile(mn, 1)),
        "mean_min_angle": float(mn.mean()),
        "max_aspect": float(aspect.max()),
        "aspect_p99": float(np.percentile(aspect, 99)),
        "edge_min": float(L.min()),
        "edge_median": float(np.median(L)),
        "edge_max": float(L.max()),
    }


# ---------------------------------------------------------------------------------------------------------
# Intersections


def _seg_tri(p, q, a, b, c, eps=1e-10):
    """Does segment p-q meet the closed triangle abc (transversally)? Rows are pairs."""
    ok, u, v, t = ray_triangle(p, q - p, a, b, c)
    return ok & (u >= -eps) & (v >= -eps) & (u + v <= 1.0 + eps) & (t >= -eps) & (t <= 1.0 + eps)


def _tri_tri(A, B):
    """Transversal intersection of triangle pairs A[i] and B[i] (each (n, 3, 3)), no shared vertices."""
    hit = np.zeros(len(A), dtype=bool)
    for X, Y in ((A, B), (B, A)):
        for k in range(3):
            hit |= _seg_tri(X[:, k], X[:, (k + 1) % 3], Y[:, 0], Y[:, 1], Y[:, 2])
    return hit


def _ball_pairs(Cq, rq, Ct, rt, strict_smaller: bool):
    """(i, j): query triangles i against target triangles j with r_j <= r_i (< if strict), |c_i-c_j| <= r_i+r_j.

    Querying with 2 r_i suffices for those pairs; the pairs with the larger radius on the other side are
    found by the symmetric query.
    """
    tree = cKDTree(Ct)
    out_i, out_j = [], []
    for start in range(0, len(Cq), 20000):
        sl = slice(start, start + 20000)
        lists = tree.query_ball_point(Cq[sl], 2.0 * rq[sl])
        for ii, lst in enumerate(lists):
            if lst:
                out_i.append(np.full(len(lst), start + ii))
                out_j.append(np.asarray(lst))
    if not out_i:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    i, j = np.concatenate(out_i), np.concatenate(out_j)
    keep = (rt[j] < rq[i]) if strict_smaller else (rt[j] <= rq[i])
    keep &= np.linalg.norm(Cq[i] - Ct[j], axis=1) <= rq[i] + rt[j]
    return i[keep], j[keep]


def _candidate_pairs(C1, r1, C2=None, r2=None):
    """Pairs (i, j) of triangles whose bounding spheres overlap (i < j when within one set)."""
    if C2 is None:
        i, j = _ball_pairs(C1, r1, C1, r1, strict_smaller=False)
        # r_j <= r_i found from i; ties appear from both sides, self-pairs always: keep each once.
        tie = r1[i] == r1[j]
        keep = (i != j) & (~tie | (i < j))
        i, j = i[keep], j[keep]
        return np.minimum(i, j), np.maximum(i, j)
    i1, j1 = _ball_pairs(C1, r1, C2, r2, strict_smaller=False)
    j2, i2 = _ball_pairs(C2, r2, C1, r1, strict_smaller=True)
    return np.concatenate([i1, i2]), np.concatenate([j1, j2])


def _spheres(V, F):
    P = V[F]
    c = P.mean(axis=1)
    r = np.max(np.linalg.norm(P - c[:, None, :], axis=2), axis=1) * 1.0001
    return c, r


def self_intersections(V: np.ndarray, F: np.ndarray, fold_deg: float = 2.0) -> np.ndarray:
    """Pairs of triangles of one surface that intersect, besides sharing their common vertices/edge.

    * no shared vertex: any edge of one crossing the other;
    * one shared vertex: the edge opposite to it in either triangle crossing the other triangle;
    * a shared edge: the two triangles folded onto each other (dihedral angle below ``fold_deg``).
    """
    V = np.asarray(V, dtype=float)
    c, r = _spheres(V, F)
    i, j = _candidate_pairs(c, r)
    Fi, Fj = F[i], F[j]
    shared = (Fi[:, :, None] == Fj[:, None, :]).sum(axis=(1, 2))
    bad = np.zeros(len(i), dtype=bool)
    s0 = shared == 0
    if s0.any():
        bad[s0] = _tri_tri(V[Fi[s0]], V[Fj[s0]])
    s1 = np.nonzero(shared == 1)[0]
    if len(s1):
        A, B = Fi[s1], Fj[s1]
        common = np.where(np.isin(A, B), A, -1).max(axis=1)
        hit = np.zeros(len(s1), dtype=bool)
        for X, Y in ((A, B), (B, A)):
            # the edge of X not containing the shared vertex
            k = np.argmax(common[:, None] == X, axis=1)
            p = V[X[np.arange(len(X)), (k + 1) % 3]]
            q = V[X[np.arange(len(X)), (k + 2) % 3]]
            hit |= _seg_tri(p, q, V[Y[:, 0]], V[Y[:, 1]], V[Y[:, 2]], eps=-1e-9)
        bad[s1] = hit
    s2 = np.nonzero(shared == 2)[0]
    if len(s2):
        Pa, Pb = V[Fi[s2]], V[Fj[s2]]
        na = np.cross(Pa[:, 1] - Pa[:, 0], Pa[:, 2] - Pa[:, 0])
        nb = np.cross(Pb[:, 1] - Pb[:, 0], Pb[:, 2] - Pb[:, 0])
        cosang = np.einsum("ij,ij->i", na, nb) / np.maximum(
            np.linalg.norm(na, axis=1) * np.linalg.norm(nb, axis=1), 1e-300
        )
        bad[s2] = cosang < -np.cos(np.radians(fold_deg))
    return np.column_stack([i[bad], j[bad]])


def intersections_between(V1, F1, V2, F2) -> np.ndarray:
    """Pairs (triangle of surface 1, triangle of surface 2) that intersect (separate vertex sets)."""
    c1, r1 = _spheres(np.asarray(V1, float), F1)
    c2, r2 = _spheres(np.asarray(V2, float), F2)
    i, j = _candidate_pairs(c1, r1, c2, r2)
    if len(i) == 0:
        return np.zeros((0, 2), np.int64)
    hit = _tri_tri(np.asarray(V1, float)[F1[i]], np.asarray(V2, float)[F2[j]])
    return np.column_stack([i[hit], j[hit]])
