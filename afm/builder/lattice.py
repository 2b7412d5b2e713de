"""The simulation lattice: a simplified copy of the skin, and the embedding that carries what
the simulation does on it to the full skin.

The physics costs grow with the skin's vertices (each is a column of four tissue nodes), while
the muscles act over zones of centimetres: a head of 60,000 vertices has no more to say about
them than one of 1,500. So the builder simulates on a lattice of its own resolution and carries
each target to the full mesh:

- `simplify`: half-edge collapses (a vertex removed by moving it onto a neighbour, so every
  lattice vertex is a vertex of the skin), cheapest first by the quadric error of the surface
  (Garland and Heckbert), weighted to keep detail where the face moves most (the lips, the lids),
  never removing a feature point or a boundary vertex (the mouth slit, the eyes' openings, the
  neck), never folding a triangle or breaking the surface's manifoldness;
- `Embedding`: each full-mesh vertex as barycentric coordinates in its nearest lattice triangle
  plus an offset along the lattice's interpolated normal; a displacement of the lattice moves it
  with the triangle and turns its offset with the normal. Exact at the lattice's vertices, so at
  the feature points; continuous everywhere.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np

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
#: Feature-point groups whose neighbourhood keeps detail: inner and outer lips, eyelids.
DETAILED_GROUPS = (2, 3, 8)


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


def _boundary_vertices(triangles: np.ndarray, n: int) -> np.ndarray:
    edges = np.sort(
        np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]]), axis=1
    )
    unique, counts = np.unique(edges, axis=0, return_counts=True)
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

    ``locked`` (V,) bool: vertices never removed (feature points); boundary vertices are locked
    too. ``detail`` (V,) >= 1 multiplies the cost of removing each vertex.
    """
    x = np.asarray(vertices, np.float64)
    tris = np.asarray(triangles, np.int64).copy()
    n = len(x)
    detail = np.ones(n) if detail is None else np.asarray(detail, np.float64)
    fixed = np.asarray(locked, bool) | _boundary_vertices(tris, n)
    quadric = _quadrics(x, tris)
    faces_of: list[set[int]] = [set() for _ in range(n)]
    for t, (a, b, c) in enumerate(tris):
        faces_of[a].add(t)
        faces_of[b].add(t)
        faces_of[c].add(t)
    alive_face = np.ones(len(tris), bool)
    alive = np.array([bool(f) for f in faces_of])
    version = np.zeros(n, np.int64)
    cos_turn = np.cos(np.radians(MAX_TURN))

    def neighbours(u: int) -> set[int]:
        out = set()
        for t in faces_of[u]:
            out.update(tris[t].tolist())
        out.discard(u)
        return out

    def cost(u: int, v: int) -> float:
        p = np.append(x[v], 1.0)
        return float(p @ quadric[u] @ p) * detail[u]

    def best(u: int) -> tuple[float, int] | None:
        if fixed[u] or not alive[u]:
            return None
        options = [(cost(u, v), v) for v in neighbours(u)]
        return min(options) if options else None

    def normal(a, b, c) -> np.ndarray:
        return np.cross(x[b] - x[a], x[c] - x[a])

    def quality(a, b, c) -> float:
        """4 sqrt(3) area / sum of squared edges: 1 equilateral, 0 a sliver."""
        edges = (x[b] - x[a]) @ (x[b] - x[a]) + (x[c] - x[b]) @ (x[c] - x[b])
        edges += (x[a] - x[c]) @ (x[a] - x[c])
        return 2.0 * np.sqrt(3.0) * np.linalg.norm(normal(a, b, c)) / max(edges, 1e-300)

    def can_collapse(u: int, v: int) -> bool:
        shared = faces_of[u] & faces_of[v]
        if len(shared) != 2:  # an interior edge has two triangles; anything else is a border
            return False
        opposite = {int(w) for t in shared for w in tris[t] if w != u and w != v}
        if (neighbours(u) & neighbours(v)) != opposite:  # the link condition: stays manifold
            return False
        for t in faces_of[u] - shared:
            a, b, c = tris[t]
            before = normal(a, b, c)
            moved = [v if w == u else w for w in (a, b, c)]
            after = normal(*moved)
            size = np.linalg.norm(before) * np.linalg.norm(after)
            if size <= 0 or before @ after < cos_turn * size:
                return False
            # no slivers: a lattice of thin triangles is stiff and slow to solve
            if quality(*moved) < min(MIN_QUALITY, quality(a, b, c)):
                return False
        return True

    heap = []
    for u in range(n):
        found = best(u)
        if found is not None:
            heapq.heappush(heap, (found[0], u, found[1], 0))
    count = int(alive.sum())
    while count > target and heap:
        _, u, v, stamp = heapq.heappop(heap)
        if stamp != version[u] or not alive[u] or not alive[v]:
            continue
        if not can_collapse(u, v):
            # try its next-best neighbour later: push it back with a penalty
            version[u] += 1
            others = [(cost(u, w), w) for w in neighbours(u) if w != v and can_collapse(u, w)]
            if others:
                c, w = min(others)
                heapq.heappush(heap, (c, u, w, version[u]))
            continue
        shared = faces_of[u] & faces_of[v]
        for t in shared:
            alive_face[t] = False
            for w in tris[t]:
                faces_of[w].discard(t)
        for t in list(faces_of[u]):
            tris[t][tris[t] == u] = v
            faces_of[v].add(t)
        faces_of[u] = set()
        alive[u] = False
        quadric[v] += quadric[u]
        count -= 1
        for w in neighbours(v) | {v}:
            version[w] += 1
            found = best(w)
            if found is not None:
                heapq.heappush(heap, (found[0], w, found[1], version[w]))
    kept = np.flatnonzero(alive)
    index = np.full(n, -1, np.int64)
    index[kept] = np.arange(len(kept))
    return Simplified(kept, index[tris[alive_face]])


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


def vertex_normals(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    v = np.asarray(vertices, np.float64)
    face = np.cross(
        v[triangles[:, 1]] - v[triangles[:, 0]], v[triangles[:, 2]] - v[triangles[:, 0]]
    )
    out = np.zeros_like(v)
    for k in range(3):
        np.add.at(out, triangles[:, k], face)
    return out / np.maximum(np.linalg.norm(out, axis=1, keepdims=True), 1e-30)


@dataclass(frozen=True)
class Embedding:
    """Full-mesh vertices in the lattice: triangle (V,), barycentric weights (V, 3), and the
    offset along the lattice's interpolated normal (V,)."""

    triangle: np.ndarray
    weights: np.ndarray
    offset: np.ndarray
    lattice_triangles: np.ndarray

    @classmethod
    def build(
        cls,
        points: np.ndarray,
        triangles: np.ndarray,
        simplified: Simplified,
    ) -> Embedding:
        """Embed the full mesh (``points`` (V, 3), ``triangles``) in its `Simplified` lattice.

        Each vertex goes into the nearest of the lattice triangles around the lattice vertex
        nearest to it *along the surface*: across the mouth slit or between the palate and the
        floor of the mouth the nearest triangle in space can be the other side's.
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
        return cls(triangle, weights, offset, lattice_triangles)

    def carry(self, rest: np.ndarray, displacement: np.ndarray) -> np.ndarray:
        """(V, 3) displacements of the full mesh for lattice ``displacement`` (n, 3) from
        ``rest`` (n, 3): moved with its triangle, its normal offset turned with the normal."""
        corners = self.lattice_triangles[self.triangle]
        moved = np.einsum("vk,vkd->vd", self.weights, displacement[corners])
        if not np.any(self.offset):
            return moved
        before = vertex_normals(rest, self.lattice_triangles)
        after = vertex_normals(rest + displacement, self.lattice_triangles)
        n0 = np.einsum("vk,vkd->vd", self.weights, before[corners])
        n1 = np.einsum("vk,vkd->vd", self.weights, after[corners])
        n0 /= np.maximum(np.linalg.norm(n0, axis=1, keepdims=True), 1e-30)
        n1 /= np.maximum(np.linalg.norm(n1, axis=1, keepdims=True), 1e-30)
        return moved + self.offset[:, None] * (n1 - n0)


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
        nonlocal done
        mask = mask & ~done
        w[mask] = weights[mask] if weights.ndim == 2 else weights
        done |= mask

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


#: The lattice's default size, in skin vertices, and the smallest skin worth simplifying (below
#: `DEFAULT_SIZE` x `WORTH_IT` the skin is simulated as it is).
DEFAULT_SIZE = 1200
WORTH_IT = 1.25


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
        from dataclasses import replace

        from afm.model import Displacement

        displacements = dict(target.displacements)
        on_lattice = displacements.get(self.skin_name)
        if on_lattice is not None:
            dense = on_lattice.dense(len(self.kept)).astype(np.float64)
            full = self.embedding.carry(self.rest, dense)
            displacements[self.skin_name] = Displacement.from_dense(full, threshold)
        return replace(target, displacements=displacements)


def simplify_inputs(inputs, size: int):
    """(inputs with the skin replaced by its lattice, `Lattice`) or (inputs, None) where the
    skin is no bigger than about ``size`` already."""
    import time

    from afm.builder.inputs import BuildInputs, skin_problems
    from afm.model import Part

    skin = inputs.skin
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
        material=skin.material,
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
