"""The simulation lattice: a simplified copy of the skin, and the embedding that carries what
the simulation does on it to the full skin.

The physics costs grow with the skin's vertices (each is a column of four tissue nodes), while
the muscles act over zones of centimetres: a head of 60,000 vertices has no more to say about
them than one of 1,500. So the builder simulates on a lattice of its own resolution and carries
each target to the full mesh:

- `simplify`: half-edge collapses (a vertex removed by moving it onto a neighbour, so every
  lattice vertex is a vertex of the skin), cheapest first by the quadric error of the surface
  (Garland and Heckbert) plus a term in the edge's length, weighted to keep detail where the
  face moves most (the lips, the lids, the tissue over the teeth),
  never removing a feature point or a boundary vertex (the mouth slit, the eyes' openings, the
  neck), never folding a triangle or breaking the surface's manifoldness;
- `Embedding`: each full-mesh vertex as barycentric coordinates in its nearest lattice triangle
  plus an offset along the lattice's interpolated normal; a displacement of the lattice moves it
  with the triangle and turns its offset with the normal. Exact at the lattice's vertices, so at
  the feature points; continuous everywhere.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass, replace

import numpy as np
from numba import njit

from afm.model import Displacement
from afm.topology import edges, vertex_normals, weld

#: Vertices near the lips and the lids are this many times dearer to remove (at the feature
#: point, fading over `DETAIL_REACH` x MW0).
DETAIL_WEIGHT = 30.0
DETAIL_REACH = 0.25
MOUTH_REACH = 0.1
#: A collapse may not turn any triangle's normal by more than this (degrees).
MAX_TURN = 45.0
#: ... nor make a triangle thinner than this (4 sqrt(3) area / sum of squared edges; 1 for an
#: equilateral triangle, about 0.5 for one with a 30-degree angle), unless it already was.
MIN_QUALITY = 0.4
#: How firmly a boundary vertex is held to its boundary's curve, against the surface's planes.
BOUNDARY_WEIGHT = 10.0
#: A collapse costs its quadric error plus this x its edge length^4 (the same units: area x
#: distance^2): short edges go first whatever the surface, so the lattice's spacing follows
#: the detail weights, not the input's resolution (the lips end up about DETAIL_WEIGHT^(1/4),
#: 2.4 times, finer than the scalp on any mesh).
LENGTH_WEIGHT = 0.1
#: Feature-point groups whose neighbourhood keeps detail: inner and outer lips, eyelids.
DETAILED_GROUPS = (2, 3, 8)
#: How firmly a carried displacement keeps what its lattice triangle says against the evening
#: out between the lattice's vertices (`Smoothing`), per unit of the vertex's edge weights.
SMOOTHING = 0.5
#: A subset's evening out is done over this many rings of triangles around it.
SUBSET_RINGS = 6


@dataclass(frozen=True)
class Simplified:
    """The lattice: ``kept`` (n,) indices of the skin vertices it keeps, in order, and its
    ``triangles`` (t, 3) over those (indices into ``kept``)."""

    kept: np.ndarray
    triangles: np.ndarray


def _quadrics(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """(V, 4, 4) the sum of each vertex's triangles' plane quadrics, area-weighted."""
    v = vertices[triangles]
    normal = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    area = np.linalg.norm(normal, axis=1)
    unit = normal / np.maximum(area, 1e-30)[:, None]
    plane = np.column_stack([unit, -(unit * v[:, 0]).sum(axis=1)])
    q = area[:, None, None] * plane[:, :, None] * plane[:, None, :]
    out = np.zeros((len(vertices), 4, 4))
    for k in range(3):
        np.add.at(out, triangles[:, k], q)
    return out


def _boundary_quadrics(vertices: np.ndarray, triangles: np.ndarray, quadric: np.ndarray) -> None:
    """Add to ``quadric`` the planes that hold each boundary edge and stand across its
    triangle: a boundary vertex may then slide along the boundary but not off its curve."""
    edges = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    owner = np.tile(np.arange(len(triangles)), 3)
    key = np.sort(edges, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    lone = counts[inverse.ravel()] == 1
    a, b = vertices[edges[lone, 0]], vertices[edges[lone, 1]]
    t = triangles[owner[lone]]
    face = np.cross(vertices[t[:, 1]] - vertices[t[:, 0]], vertices[t[:, 2]] - vertices[t[:, 0]])
    across = np.cross(b - a, face)
    across /= np.maximum(np.linalg.norm(across, axis=1, keepdims=True), 1e-30)
    plane = np.column_stack([across, -(across * a).sum(axis=1)])
    weight = BOUNDARY_WEIGHT * ((b - a) ** 2).sum(axis=1)
    q = weight[:, None, None] * plane[:, :, None] * plane[:, None, :]
    np.add.at(quadric, edges[lone, 0], q)
    np.add.at(quadric, edges[lone, 1], q)


def _twins(x: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """(V,) vertices that share their position with another (a seam, or lips that meet)."""
    group = weld(x, triangles).representative
    return np.bincount(group, minlength=len(x))[group] > 1


def mirror_vertices(x: np.ndarray, tolerance: float = 1e-5) -> np.ndarray:
    """(V,) each vertex's mirror image about x = 0 (itself on the plane), or all -1 when fewer
    than 99% of the vertices have one (the mesh is not symmetric)."""
    from scipy.spatial import cKDTree

    scale = float(np.linalg.norm(np.ptp(x, axis=0))) or 1.0
    flipped = x * np.array([-1.0, 1.0, 1.0])
    distance, index = cKDTree(x).query(flipped)
    found = distance <= tolerance * scale
    if found.mean() < 0.99:
        return np.full(len(x), -1, np.int64)
    return np.where(found, index, -1).astype(np.int64)


def _boundary_vertices(triangles: np.ndarray, n: int) -> np.ndarray:
    unique, counts = edges(triangles)
    out = np.zeros(n, bool)
    out[unique[counts != 2].ravel()] = True  # boundary (1) and non-manifold (>2) edges
    return out


def simplify(
    vertices: np.ndarray,
    triangles: np.ndarray,
    target: int,
    locked: np.ndarray,
    detail: np.ndarray | None = None,
) -> Simplified:
    """Collapse ``vertices`` (V, 3) / ``triangles`` (T, 3) down to about ``target`` vertices.

    ``locked`` (V,) bool: vertices never removed (feature points); boundary vertices are kept
    too, except that they may slide along their boundary (held to its curve by the planes
    across each boundary edge). ``detail`` (V,) >= 1 multiplies the cost of removing each
    vertex. A mesh symmetric
    about the plane x = 0 (as a face modelled so is) is simplified symmetrically: each collapse
    is made with its mirror image, and vertices on the plane slide only along it, so the
    left and right targets of a symmetric face stay each other's mirror.
    """
    x = np.ascontiguousarray(vertices, np.float64)
    tris = np.ascontiguousarray(triangles, np.int64).copy()
    n = len(x)
    detail = np.ones(n) if detail is None else np.ascontiguousarray(detail, np.float64)
    boundary = _boundary_vertices(tris, n)
    # A boundary vertex slides along its boundary, unless it has a twin (a seam, or the other
    # lip of a closed mouth), whose copy must stay where it is.
    fixed = np.asarray(locked, bool) | (boundary & _twins(x, tris))
    quadric = _quadrics(x, tris)
    _boundary_quadrics(x, tris, quadric)
    mirror = mirror_vertices(x)
    alive, alive_face = _collapse(
        x,
        tris,
        fixed,
        boundary,
        detail,
        quadric,
        mirror,
        int(target),
        np.cos(np.radians(MAX_TURN)),
        MIN_QUALITY,
    )
    kept = np.flatnonzero(alive)
    index = np.full(n, -1, np.int64)
    index[kept] = np.arange(len(kept))
    return Simplified(kept, index[tris[alive_face]])


# Most triangles a vertex may gather while the lattice is simplified (a collapse that would
# give a vertex more is not made).
_RING = 40


@njit(cache=True)
def _collapse(x, tris, fixed, boundary, detail, quadric, mirror, target, cos_turn, min_quality):
    """The collapses of `simplify`, in place on ``tris``; returns (alive vertices, alive faces)."""
    n, m = x.shape[0], tris.shape[0]
    ring = np.full((n, _RING), -1, np.int64)
    ring_n = np.zeros(n, np.int64)
    alive_face = np.ones(m, np.bool_)
    for t in range(m):
        for k in range(3):
            w = tris[t, k]
            if ring_n[w] < _RING:
                ring[w, ring_n[w]] = t
                ring_n[w] += 1
            else:
                fixed[w] = True  # too crowded to reason about: keep it
    alive = ring_n > 0
    version = np.zeros(n, np.int64)
    heap = [(0.0, -1, -1, -1)]
    heap.pop()
    for u in range(n):
        c, v = _best(
            u, x, tris, ring, ring_n, fixed, boundary, alive, quadric, detail, mirror, -1, 2.0, 0.0
        )
        if v >= 0:
            heapq.heappush(heap, (c, u, v, 0))
    count = alive.sum()
    while count > target and len(heap) > 0:
        _, u, v, stamp = heapq.heappop(heap)
        if stamp != version[u] or not alive[u] or not alive[v]:
            continue
        mu, mv = mirror[u], mirror[v]
        paired = mu >= 0 and mv >= 0 and mu != u
        ok = _can_collapse(u, v, x, tris, ring, ring_n, boundary, cos_turn, min_quality)
        if ok and paired:
            ok = alive[mu] and alive[mv] and mu != v and not fixed[mu]
            ok = ok and _can_collapse(
                mu, mv, x, tris, ring, ring_n, boundary, cos_turn, min_quality
            )
        if not ok:
            version[u] += 1  # its best move is barred: offer its next best one
            c, w = _best(
                u, x, tris, ring, ring_n, fixed, boundary, alive, quadric, detail, mirror, v,
                cos_turn, min_quality,
            )  # fmt: skip
            if w >= 0:
                heapq.heappush(heap, (c, u, w, version[u]))
            continue
        count -= _apply(u, v, tris, ring, ring_n, alive, alive_face, quadric)
        moved = np.array([v, -1], np.int64)
        if paired:
            count -= _apply(mu, mv, tris, ring, ring_n, alive, alive_face, quadric)
            moved[1] = mv
        for a in moved:
            if a < 0:
                continue
            around = _neighbours(a, tris, ring, ring_n)
            for w in np.append(around, a):
                version[w] += 1
                c, z = _best(
                    w, x, tris, ring, ring_n, fixed, boundary, alive, quadric, detail, mirror, -1,
                    2.0, 0.0,
                )  # fmt: skip
                if z >= 0:
                    heapq.heappush(heap, (c, w, z, version[w]))
    return alive, alive_face


@njit(cache=True)
def _apply(u, v, tris, ring, ring_n, alive, alive_face, quadric) -> int:
    """Collapse ``u`` onto ``v``: their two triangles go, ``u``'s others take ``v``."""
    shared = np.empty(2, np.int64)
    count = 0
    for j in range(ring_n[u]):
        t = ring[u, j]
        if count < 2 and (tris[t, 0] == v or tris[t, 1] == v or tris[t, 2] == v):
            shared[count] = t
            count += 1
    for i in range(count):
        t = shared[i]
        alive_face[t] = False
        for k in range(3):
            _drop(ring, ring_n, tris[t, k], t)
    for j in range(ring_n[u]):
        t = ring[u, j]
        for k in range(3):
            if tris[t, k] == u:
                tris[t, k] = v
        ring[v, ring_n[v]] = t
        ring_n[v] += 1
    ring_n[u] = 0
    alive[u] = False
    quadric[v] += quadric[u]
    return 1


@njit(cache=True)
def _drop(ring, ring_n, w, t) -> None:
    for j in range(ring_n[w]):
        if ring[w, j] == t:
            ring[w, j] = ring[w, ring_n[w] - 1]
            ring_n[w] -= 1
            return


@njit(cache=True)
def _neighbours(u, tris, ring, ring_n) -> np.ndarray:
    out = np.empty(3 * ring_n[u], np.int64)
    count = 0
    for j in range(ring_n[u]):
        t = ring[u, j]
        for k in range(3):
            w = tris[t, k]
            if w == u:
                continue
            seen = False
            for i in range(count):
                if out[i] == w:
                    seen = True
                    break
            if not seen:
                out[count] = w
                count += 1
    return out[:count]


@njit(cache=True)
def _best(
    u, x, tris, ring, ring_n, fixed, boundary, alive, quadric, detail, mirror, barred, cos_turn,
    quality,
):  # fmt: skip
    """(cost, neighbour) of ``u``'s cheapest collapse (-1: none); with ``barred`` (>= 0), the
    cheapest other one that `_can_collapse` allows. A vertex on the mirror plane moves only
    along it, one on a boundary only along the boundary."""
    if fixed[u] or not alive[u]:
        return 0.0, -1
    best_cost, best_v = np.inf, -1
    on_plane = mirror[u] == u
    for v in _neighbours(u, tris, ring, ring_n):
        if v == barred or (on_plane and mirror[v] != v) or (boundary[u] and not boundary[v]):
            continue
        d = x[u] - x[v]
        length = d @ d
        c = (_quadric_cost(quadric[u], x[v]) + LENGTH_WEIGHT * length * length) * detail[u]
        if c < best_cost:
            if barred >= 0 and not _can_collapse(
                u, v, x, tris, ring, ring_n, boundary, cos_turn, quality
            ):
                continue
            best_cost, best_v = c, v
    return best_cost, best_v


@njit(cache=True)
def _can_collapse(u, v, x, tris, ring, ring_n, boundary, cos_turn, min_quality) -> bool:
    """An edge whose collapse keeps the surface manifold (the link condition), turns no
    triangle past the limit and makes no sliver: an interior edge (two triangles), or a
    boundary vertex sliding along its boundary edge (one)."""
    shared = 0
    opposite = np.full(2, -1, np.int64)
    others = np.empty(ring_n[u], np.int64)
    n_others = 0
    for j in range(ring_n[u]):
        t = ring[u, j]
        if tris[t, 0] == v or tris[t, 1] == v or tris[t, 2] == v:
            if shared == 2:
                return False
            for k in range(3):
                w = tris[t, k]
                if w != u and w != v:
                    opposite[shared] = w
            shared += 1
        else:
            others[n_others] = t
            n_others += 1
    along = boundary[u]
    if shared != (1 if along else 2) or ring_n[u] + ring_n[v] - 2 * shared > _RING:
        return False
    near_u = _neighbours(u, tris, ring, ring_n)
    near_v = _neighbours(v, tris, ring, ring_n)
    common = 0
    for a in near_u:
        for b in near_v:
            if a == b:
                if a != opposite[0] and a != opposite[1]:
                    return False
                common += 1
    if common != shared:
        return False
    return _shapes_hold(x, tris, others[:n_others], u, v, cos_turn, min_quality)


@njit(cache=True)
def _quadric_cost(q: np.ndarray, p: np.ndarray) -> float:
    """p^T Q p for the homogeneous point (p, 1)."""
    h = (p[0], p[1], p[2], 1.0)
    total = 0.0
    for i in range(4):
        for j in range(4):
            total += h[i] * q[i, j] * h[j]
    return total


@njit(cache=True)
def _shapes_hold(x, tris, faces, u, v, cos_turn, min_quality) -> bool:
    """Whether moving ``u`` onto ``v`` leaves each of ``faces`` (``u``'s triangles that do not
    also hold ``v``) turned by less than the turn limit and no thinner than ``min_quality``
    (4 sqrt(3) area / sum of squared edges) unless it already was."""
    for f in faces:
        before = np.empty((3, 3))
        after = np.empty((3, 3))
        for k in range(3):
            w = tris[f, k]
            before[k] = x[w]
            after[k] = x[v] if w == u else x[w]
        n0 = np.cross(before[1] - before[0], before[2] - before[0])
        n1 = np.cross(after[1] - after[0], after[2] - after[0])
        size = np.sqrt((n0 @ n0) * (n1 @ n1))
        if size <= 0.0 or n0 @ n1 < cos_turn * size:
            return False
        q0 = _quality(before, n0)
        q1 = _quality(after, n1)
        if q1 < min(min_quality, q0):  # no slivers: a lattice of thin triangles is slow to solve
            return False
    return True


@njit(cache=True)
def _quality(corners, normal) -> float:
    edges = 0.0
    for k in range(3):
        d = corners[(k + 1) % 3] - corners[k]
        edges += d @ d
    return 2.0 * np.sqrt(3.0) * np.sqrt(normal @ normal) / max(edges, 1e-300)


def detail_weights(
    vertices: np.ndarray,
    points: dict[str, np.ndarray],
    mw0: float,
    mouth: list[np.ndarray] = (),
) -> np.ndarray:
    """(V,) how much dearer each vertex is to remove: `DETAIL_WEIGHT` at the lips' and lids'
    feature points, fading over `DETAIL_REACH` x MW0, and as much again where the skin lies on
    the teeth or the tongue (``mouth``: their vertices), fading over `MOUTH_REACH` x MW0, so
    that a coarser skin does not cut through them."""
    from scipy.spatial import cKDTree

    weight = np.ones(len(vertices))
    centres = [p for name, p in points.items() if int(name.split(".")[0]) in DETAILED_GROUPS]
    if centres:
        distance, _ = cKDTree(np.asarray(centres)).query(vertices)
        weight += DETAIL_WEIGHT * np.exp(-((distance / (DETAIL_REACH * mw0)) ** 2))
    if len(mouth):
        distance, _ = cKDTree(np.concatenate(mouth)).query(vertices)
        weight += DETAIL_WEIGHT * np.exp(-((distance / (MOUTH_REACH * mw0)) ** 2))
    return weight


@dataclass(frozen=True)
class Embedding:
    """Full-mesh vertices in the lattice: triangle (V,), barycentric weights (V, 3), and the
    offset along the lattice's interpolated normal (V,); and the `Smoothing` that evens out
    what the triangles carry (None: carried as they are)."""

    triangle: np.ndarray
    weights: np.ndarray
    offset: np.ndarray
    lattice_triangles: np.ndarray
    smoothing: Smoothing | None = None
    rows: np.ndarray | None = None  # of a `subset`: which of its vertices it returns

    @classmethod
    def build(
        cls,
        points: np.ndarray,
        triangles: np.ndarray,
        simplified: Simplified,
        smoothing: float = SMOOTHING,
    ) -> Embedding:
        """Embed the full mesh (``points`` (V, 3), ``triangles``) in its `Simplified` lattice.

        Each vertex goes into the nearest of the lattice triangles around the lattice vertex
        nearest to it *along the surface*: across the mouth slit or between the palate and the
        floor of the mouth the nearest triangle in space can be the other side's. ``smoothing``
        is the `Smoothing`'s pull towards the triangles' own answer (0: carried as they are).
        """
        points = np.asarray(points, np.float64)
        lattice = points[simplified.kept]
        lattice_triangles = simplified.triangles
        nearest = _nearest_along_surface(points, triangles, simplified.kept)
        candidates = _triangles_around(lattice_triangles, len(lattice))[nearest]
        triangle, weights = _closest_triangles(points, lattice, lattice_triangles, candidates)
        normals = vertex_normals(lattice, lattice_triangles)
        corners = lattice_triangles[triangle]
        foot = np.einsum("vk,vkd->vd", weights, lattice[corners])
        n = np.einsum("vk,vkd->vd", weights, normals[corners])
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
        offset = ((points - foot) * n).sum(axis=1)
        even = (
            Smoothing.build(points, triangles, simplified.kept, smoothing)
            if smoothing > 0
            else None
        )
        return cls(triangle, weights, offset, lattice_triangles, even)

    def subset(self, vertices: np.ndarray) -> Embedding:
        """The embedding of some of the full mesh's ``vertices`` only (carries just those).
        The evening out is done over them and `SUBSET_RINGS` rings of triangles around them,
        whose outer edge keeps what its triangles carried (the evening out reaches about two
        edges: this is the full mesh's answer within a few percent of the correction)."""
        vertices = np.asarray(vertices, np.int64)
        if self.smoothing is None:
            return Embedding(
                self.triangle[vertices], self.weights[vertices], self.offset[vertices],
                self.lattice_triangles,
            )  # fmt: skip
        grown, smoothing = self.smoothing.around(vertices, SUBSET_RINGS)
        rows = np.searchsorted(grown, vertices)
        return Embedding(
            self.triangle[grown], self.weights[grown], self.offset[grown],
            self.lattice_triangles, smoothing, rows,
        )  # fmt: skip

    def carry(self, rest: np.ndarray, displacement: np.ndarray) -> np.ndarray:
        """(V, 3) displacements of the full mesh for lattice ``displacement`` (n, 3) from
        ``rest`` (n, 3): moved with its triangle, its normal offset turned with the normal,
        then evened out by the `Smoothing`."""
        corners = self.lattice_triangles[self.triangle]
        moved = np.einsum("vk,vkd->vd", self.weights, displacement[corners])
        if np.any(self.offset):
            before = vertex_normals(rest, self.lattice_triangles)
            after = vertex_normals(rest + displacement, self.lattice_triangles)
            n0 = np.einsum("vk,vkd->vd", self.weights, before[corners])
            n1 = np.einsum("vk,vkd->vd", self.weights, after[corners])
            n0 /= np.maximum(np.linalg.norm(n0, axis=1, keepdims=True), 1e-30)
            n1 /= np.maximum(np.linalg.norm(n1, axis=1, keepdims=True), 1e-30)
            moved += self.offset[:, None] * (n1 - n0)
        if self.smoothing is None:
            return moved
        turns = triangle_turns(rest, rest + displacement, self.lattice_triangles)
        even = self.smoothing.apply(moved, turns[self.triangle])
        return even if self.rows is None else even[self.rows]


class Smoothing:
    """Evens out a carried displacement between the lattice's vertices.

    Carried triangle by triangle, the displacement is only continuous: its gradient jumps at the
    lattice's edges, and where the lattice's triangles turn (the corners of the eyes and the
    mouth, where the skin folds into the socket or the mouth) a small full-mesh triangle that
    straddles two of them can turn over while neither lattice triangle turns 25 degrees (on the
    MakeHuman head the upper lid's key folded the inner corner of the eye so, and a smile's key
    squeezed edges at the mouth's corners to a fifth; simulated at full resolution, neither
    does). So the carried displacement ``b`` becomes the ``d`` that minimises

        sum_edges w_ij |d_i - d_j - (R_ij - I)(x_i - x_j)|^2 + sum_i e_i |d_i - b_i|^2

    with d fixed to the simulation at the lattice's vertices, x the rest positions, R_ij the
    mean of the turns of the lattice triangles that hold i and j (so that a turned piece of skin
    is not straightened: a rigid motion is kept exactly, as is a constant displacement),
    w_ij = 1 / length_ij^2 and e_i = `SMOOTHING` x sum_j w_ij, which draws each vertex towards
    the triangles' own answer and lets it decide alone on pieces with no lattice vertex. One
    sparse factorisation a lattice (made when first used, not pickled), one solve a target."""

    def __init__(self, points, triangles, strength, free, kept, pairs, weights, system, coupling,
                 pull) -> None:  # fmt: skip
        self.points, self.triangles, self.strength = points, triangles, strength
        self.free, self.kept = free, kept  # the vertices solved for, and those held
        self.pairs, self.weights = pairs, weights
        self.system, self.coupling, self.pull = system, coupling, pull
        self._factor = None

    @classmethod
    def build(
        cls, points: np.ndarray, triangles: np.ndarray, kept: np.ndarray, strength: float
    ) -> Smoothing:
        """``kept``: the vertices held to what they carry (the lattice's own)."""
        from scipy.sparse import coo_matrix, diags

        points = np.asarray(points, np.float64)
        triangles = np.asarray(triangles, np.int64)
        n = len(points)
        pairs, _ = edges(triangles) if len(triangles) else (np.zeros((0, 2), np.int64), None)
        length = np.linalg.norm(points[pairs[:, 0]] - points[pairs[:, 1]], axis=1)
        pairs, length = pairs[length > 0], length[length > 0]
        w = 1.0 / length**2
        adjacency = coo_matrix(
            (np.r_[w, w], (np.r_[pairs[:, 0], pairs[:, 1]], np.r_[pairs[:, 1], pairs[:, 0]])),
            shape=(n, n),
        ).tocsr()
        degree = np.asarray(adjacency.sum(axis=1)).ravel()
        # a vertex on no edge keeps what its triangle carried
        pull = strength * np.where(degree > 0, degree, 1.0)
        laplacian = (diags(degree + pull) - adjacency).tocsr()
        is_free = np.ones(n, bool)
        is_free[kept] = False
        free, held = np.flatnonzero(is_free), np.flatnonzero(~is_free)
        system = laplacian[free][:, free].tocsc()
        coupling = laplacian[free][:, held].tocsr()
        return cls(points, triangles, strength, free, held, pairs, w, system, coupling, pull[free])

    def around(self, vertices: np.ndarray, rings: int) -> tuple[np.ndarray, Smoothing]:
        """(grown, smoothing): ``vertices`` and ``rings`` rings of triangles around them (sorted
        indices into the full mesh), and the evening out over those alone, their outer edge
        held as the lattice's vertices are."""
        inside = np.zeros(len(self.points), bool)
        inside[vertices] = True
        for _ in range(rings):
            inside[self.triangles[inside[self.triangles].any(axis=1)]] = True
        grown = np.flatnonzero(inside)
        number = np.full(len(self.points), -1, np.int64)
        number[grown] = np.arange(len(grown))
        whole = inside[self.triangles].all(axis=1)
        # held: the lattice's vertices, and the outer edge (on a triangle that leaves the set)
        held = np.zeros(len(self.points), bool)
        held[self.kept] = True
        held[self.triangles[inside[self.triangles].any(axis=1) & ~whole]] = True
        held &= inside
        return grown, Smoothing.build(
            self.points[grown], number[self.triangles[whole]], np.flatnonzero(held[grown]),
            self.strength,
        )  # fmt: skip

    def apply(self, carried: np.ndarray, turns: np.ndarray) -> np.ndarray:
        """``carried`` (V, 3) evened out (a new array); ``turns`` (V, 3, 3) the turn of each
        vertex's lattice triangle."""
        if not len(self.free):  # every vertex held: nothing to even out
            return np.array(carried, np.float64)
        if self._factor is None:
            from scipy.sparse.linalg import splu

            self._factor = splu(self.system)
        out = np.array(carried, np.float64)
        i, j = self.pairs[:, 0], self.pairs[:, 1]
        rest = self.points[i] - self.points[j]
        bent = np.einsum("eab,eb->ea", 0.5 * (turns[i] + turns[j]), rest) - rest
        flow = self.weights[:, None] * bent  # what edge ij asks of d_i - d_j
        divergence = np.zeros_like(out)
        np.add.at(divergence, i, flow)
        np.add.at(divergence, j, -flow)
        rhs = (
            self.pull[:, None] * out[self.free]
            + divergence[self.free]
            - self.coupling @ out[self.kept]
        )
        out[self.free] = self._factor.solve(rhs)
        return out

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_factor": None}  # a SuperLU object does not pickle


def triangle_turns(rest: np.ndarray, moved: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """(T, 3, 3) the rotation of each triangle from ``rest`` to ``moved``: the one that takes
    its first edge and its normal at rest to those moved."""

    def frames(x: np.ndarray) -> np.ndarray:
        a = x[triangles[:, 1]] - x[triangles[:, 0]]
        n = np.cross(a, x[triangles[:, 2]] - x[triangles[:, 0]])
        a /= np.maximum(np.linalg.norm(a, axis=1, keepdims=True), 1e-300)
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
        return np.stack([a, np.cross(n, a), n], axis=2)  # columns

    return np.einsum("tij,tkj->tik", frames(moved), frames(rest))


def _nearest_along_surface(
    points: np.ndarray, triangles: np.ndarray, kept: np.ndarray
) -> np.ndarray:
    """(V,) for each vertex, the index (into ``kept``) of the kept vertex nearest to it along
    the mesh's edges."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    edges = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    length = np.linalg.norm(points[edges[:, 0]] - points[edges[:, 1]], axis=1)
    n = len(points)
    graph = coo_matrix((length, (edges[:, 0], edges[:, 1])), shape=(n, n)).tocsr()
    _, _, sources = dijkstra(
        graph, directed=False, indices=kept, min_only=True, return_predecessors=True
    )
    index = np.full(n, -1, np.int64)
    index[kept] = np.arange(len(kept))
    found = np.where(sources >= 0, index[np.maximum(sources, 0)], -1)
    if (found < 0).any():  # vertices on no edge to a kept one (loose pieces): nearest in space
        from scipy.spatial import cKDTree

        lonely = np.flatnonzero(found < 0)
        found[lonely] = cKDTree(points[kept]).query(points[lonely])[1]
    return found


def _triangles_around(triangles: np.ndarray, n: int) -> np.ndarray:
    """(n, K) for each lattice vertex, the triangles of its ring and of its neighbours' rings
    (-1 padding)."""
    around: list[set[int]] = [set() for _ in range(n)]
    for t, corners in enumerate(triangles):
        for c in corners:
            around[c].add(t)
    ring = []
    for v in range(n):
        near = set(around[v])
        for t in around[v]:
            for w in triangles[t]:
                near |= around[w]
        ring.append(sorted(near))
    width = max(len(r) for r in ring)
    out = np.full((n, width), -1, np.int64)
    for v, r in enumerate(ring):
        out[v, : len(r)] = r
    return out


def _closest_triangles(
    points: np.ndarray, vertices: np.ndarray, triangles: np.ndarray, candidates: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """For each point, the nearest of its ``candidates`` (V, K) triangles (-1: none) and the
    barycentric weights of the closest point on it."""
    corners = vertices[triangles]
    best_distance = np.full(len(points), np.inf)
    best_triangle = np.zeros(len(points), np.int64)
    best_weights = np.zeros((len(points), 3))
    for j in range(candidates.shape[1]):
        t = candidates[:, j]
        real = t >= 0
        t = np.maximum(t, 0)
        weights = _closest_on_triangle(points, corners[t])
        foot = np.einsum("vk,vkd->vd", weights, corners[t])
        distance = np.where(real, np.linalg.norm(points - foot, axis=1), np.inf)
        better = distance < best_distance
        best_distance[better] = distance[better]
        best_triangle[better] = t[better]
        best_weights[better] = weights[better]
    return best_triangle, best_weights


def _closest_on_triangle(p: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """(N, 3) barycentric weights of the point of each triangle (N, 3, 3) closest to p (N, 3)
    (Ericson's region tests, vectorised)."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = (ab * ap).sum(1), (ac * ap).sum(1)
    bp = p - b
    d3, d4 = (ab * bp).sum(1), (ac * bp).sum(1)
    cp = p - c
    d5, d6 = (ab * cp).sum(1), (ac * cp).sum(1)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    w = np.zeros((len(p), 3))
    denominator = va + vb + vc
    safe = np.where(np.abs(denominator) > 1e-30, denominator, 1.0)
    w[:, 1] = vb / safe
    w[:, 2] = vc / safe
    w[:, 0] = 1 - w[:, 1] - w[:, 2]
    done = np.zeros(len(p), bool)

    def settle(mask, weights):
        """The first region test a point passes decides its weights."""
        mask = mask & ~done
        w[mask] = weights[mask]
        done[mask] = True

    one = np.ones(len(p))
    zero = np.zeros(len(p))
    settle((d1 <= 0) & (d2 <= 0), np.stack([one, zero, zero], 1))
    settle((d3 >= 0) & (d4 <= d3), np.stack([zero, one, zero], 1))
    settle((d6 >= 0) & (d5 <= d6), np.stack([zero, zero, one], 1))
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.clip(d1 / (d1 - d3), 0, 1)
        settle((vc <= 0) & (d1 >= 0) & (d3 <= 0), np.stack([1 - t, t, zero], 1))
        t = np.clip(d2 / (d2 - d6), 0, 1)
        settle((vb <= 0) & (d2 >= 0) & (d6 <= 0), np.stack([1 - t, zero, t], 1))
        t = np.clip((d4 - d3) / ((d4 - d3) + (d5 - d6)), 0, 1)
        settle((va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0), np.stack([zero, 1 - t, t], 1))
    return w


#: The lattice's size: this many vertices per MW0^2 of skin, an even spacing of a quarter of
#: MW0 (13 mm on the sample head, whose muscles' zones span 2-5 cm); the collapses leave the
#: lips, the lids and the tissue over the teeth finer than that, the scalp and neck coarser.
DENSITY = 18.0
SIZE_RANGE = (600, 4000)
#: A skin at most this many times the lattice's size is simulated as it is.
WORTH_IT = 1.25


def default_size(skin, mw0: float) -> int:
    """The lattice's size for ``skin`` (a `Part`): `DENSITY` vertices per MW0^2 of its area."""
    v = skin.vertices.astype(np.float64)
    t = skin.triangles
    area = (
        0.5
        * np.linalg.norm(np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]]), axis=1).sum()
    )
    return int(np.clip(round(DENSITY * area / mw0**2), *SIZE_RANGE))


@dataclass(frozen=True)
class Lattice:
    """The simplified skin the simulation runs on, and how its targets reach the full skin."""

    skin_name: str
    full_vertices: int
    kept: np.ndarray  # full-skin indices of the lattice's vertices
    rest: np.ndarray  # (n, 3) float64
    embedding: Embedding
    seconds: float  # to simplify and embed

    @property
    def size(self) -> int:
        return len(self.kept)

    def carry(self, target, threshold: float):
        """``target`` (a `MorphTarget` or `MorphKey` of the lattice model) on the full skin."""
        displacements = dict(target.displacements)
        on_lattice = displacements.get(self.skin_name)
        if on_lattice is not None:
            dense = on_lattice.dense(len(self.kept)).astype(np.float64)
            full = self.embedding.carry(self.rest, dense)
            displacements[self.skin_name] = Displacement.from_dense(full, threshold)
        return replace(target, displacements=displacements)


def simplify_inputs(inputs, size: int | None = None):
    """(inputs with the skin replaced by its lattice, `Lattice`) or (inputs, None) where the
    skin is no bigger than about ``size`` already (`default_size` if None; 0: never)."""
    import time

    from afm.builder.inputs import BuildInputs, skin_problems
    from afm.model import Part

    skin = inputs.skin
    if size is None:
        size = default_size(skin, inputs.fapu.MW0)
    if size <= 0 or len(skin) <= WORTH_IT * size:
        return inputs, None
    start = time.perf_counter()
    on_skin = {n: i for n, (p, i) in inputs.fdps.items() if p == skin.name}
    locked = np.zeros(len(skin), bool)
    locked[list(on_skin.values())] = True
    x = skin.vertices.astype(np.float64)
    mouth = [p.vertices.astype(np.float64) for p in inputs.mouth()]
    detail = detail_weights(x, inputs.points, inputs.fapu.MW0, mouth)
    simplified = simplify(x, skin.triangles, size, locked, detail)
    kept = simplified.kept
    index = np.full(len(skin), -1, np.int64)
    index[kept] = np.arange(len(kept))
    lattice_skin = Part(
        skin.name,
        x[kept],
        simplified.triangles,
        role=skin.role,
        uvs=None if skin.uvs is None else skin.uvs[kept],
        colors=None if skin.colors is None else skin.colors[kept],
        material=skin.given_material,
    )
    parts = {
        name: (lattice_skin if name == skin.name else part) for name, part in inputs.parts.items()
    }
    fdps = {
        n: ((p, int(index[i])) if p == skin.name else (p, i)) for n, (p, i) in inputs.fdps.items()
    }
    problems = skin_problems(lattice_skin, {n: int(index[i]) for n, i in on_skin.items()})
    embedding = Embedding.build(x, skin.triangles, simplified)
    lattice = Lattice(skin.name, len(skin), kept, x[kept], embedding, time.perf_counter() - start)
    simplified_inputs = BuildInputs(
        parts,
        fdps,
        inputs.fapu,
        inputs.source,
        inputs.sha256,
        list(inputs.notes),
        problems.triangles,
    )
    return simplified_inputs, lattice
