"""Contact at play time: after the targets add up, the lips do not pass each other, and the skin
stays out of the teeth, the tongue and the eyeballs.

Each target was simulated with its contacts (the lips meet, the teeth and eyes push the tissue
away), but a frame is a weighted sum of targets, and sums do not keep contacts: two lip FAPs that
each close the mouth overlap the lips when played together, a brow lowered onto a closing lid
pushes the lid into the eye. A production rig solves that with corrective shapes for the
combinations it knows of; a player of any stream cannot know them, so the correction is
geometric and local, done every frame inside the compiled posing kernel:

1. **Tests** on the few skin vertices that can touch (prepared when the rig is compiled): each
   upper-lip vertex against the lower-lip vertex nearest it across the mouth's width and depth
   in this frame (it may not come below it); each skin vertex, and sample points inside the
   larger skin triangles, near a tooth, tongue or eyeball part against that part's surface (the
   tangent plane of its nearest vertex, looked up in a grid that moves with the part: the lower
   teeth with the jaw, the eyes with their turn); each vertex of the mouth's tissue against the
   triangle behind it (the lips may thin to a quarter of their rest thickness, not through).
2. **Pushes**: a crossing lip pair moves half-way each, along the face's vertical, to meet; a
   point in a tooth or the tongue goes back, in the part's frame, along the way it came from its
   place at rest, until it is out by a small margin; one in an eyeball goes out across the
   eyeball and back together (a lid slides over the eye); tissue thinner than its least moves
   apart along the triangle's normal, half the shortfall each side.
3. **Spreading**: each push spreads over the surface around its vertex (a Gaussian of the
   distance along the skin, about two edges wide, never across the mouth slit), so that the
   correction bends the lips rather than kinking one vertex; where pushes overlap they average.
   Four rounds of test-push-spread settle what the spreading of one push did to its neighbours,
   and a last one moves what still needs it by its whole push.

A frame that needs nothing is not touched: every vertex keeps its bits. The cost is a few hundred
vertex tests a frame (`bench/bench_blend.py` measures it).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numba
import numpy as np

from afm.model import EYE_ROLES, AnimatableFaceModel
from afm.mouth import LOWER, UPPER, lip_sides
from afm.topology import vertex_normals, weld

#: Clearance kept from teeth and eyeballs, as a fraction of MW0 (0.5 mm on an adult face).
MARGIN = 0.01
#: Skin within this distance of a tooth, tongue or eye part at rest (fraction of MW0) is tested.
REACH = 0.5
#: An upper-lip vertex faces the lower-lip vertex nearest to it across the mouth's width and depth
#: in each frame, if it is within this (fraction of MW0).
LIP_REACH = 0.06
#: The tissue of the mouth may thin to this share of its rest thickness, within this reach of
#: its surface (fraction of MW0), and no further.
THINNEST = 0.25
ACROSS_REACH = 0.3
#: Points inside skin triangles are tested about this far apart (fraction of MW0: 2 mm).
SAMPLE_SPACING = 0.04
#: The proxy grid: cells along the longest side of a part's box, padded by this share of MW0.
GRID_CELLS = 64
GRID_PAD = 0.05
#: A coarse grid over the same box says where the part is surely farther than any clearance, so
#: that most test points never reach the fine test (on the sample face it halved the parts'
#: share of a frame).
COARSE_CELLS = 32
#: Width of the spreading, as a fraction of MW0, and at least this many edges.
SPREAD = 0.03
SPREAD_EDGES = 1.0
ROUNDS = 4
#: Halvings of the way back to rest in search of the nearest point out of a part: 1/4096 of it.
BISECTIONS = 12
#: Lip vertices cast their inward rays this many at a time (bounds the (rays, triangles) arrays).
RAY_CHUNK = 256
RIGID_ROLES = ("teeth_upper", "teeth_lower", "tongue", "eye_l", "eye_r")

_compiled = numba.njit(cache=True, nogil=True)
# The small helpers of the inner loops are inlined into them.
_inlined = numba.njit(cache=True, nogil=True, inline="always")


@dataclass(frozen=True)
class ContactTables:
    """Everything the correction reads, as arrays (see the module docstring).

    The skin vertices that may move form a region, numbered 0..R-1: ``first`` (R,) the stacked
    row read for each, ``members`` / ``member_start`` (CSR) every stacked row written for it
    (its seam copies too). ``spread_*`` is the (R x R) spreading kernel in CSR (source rows).
    ``lip_upper`` and ``lip_lower`` the region vertices of the lips' edges and facing surfaces,
    with their rest positions, and ``up`` (3,). One proxy per tooth, tongue or
    eye part: its part number, the test points it tests with the clearance each keeps, and a
    grid of the part's vertex nearest to each cell, in the part's rest frame. A test point is a
    skin vertex, or a point inside a skin triangle (a tooth can poke through the middle of a large
    triangle whose corners all stay outside it): three region vertices and their weights.
    """

    first: np.ndarray
    member_start: np.ndarray
    members: np.ndarray
    spread_start: np.ndarray  # (R + 1,) each source's receivers, in CSR
    spread_receiver: np.ndarray
    spread_weight: np.ndarray
    lip_upper: np.ndarray  # (U,)
    lip_lower: np.ndarray  # (L,)
    lip_upper_rest: np.ndarray  # (U, 3)
    lip_lower_rest: np.ndarray  # (L, 3)
    lip_reach: float  # across the mouth's width and depth, lips farther apart do not face
    up: np.ndarray
    proxy_part: np.ndarray  # (K,)
    proxy_outward: np.ndarray  # (K,) bool: pushes out across the part, not back (an eyeball)
    # Each proxy's test points: its skin vertices (proxy_start[k] to proxy_vertex_stop[k]),
    # then its triangles' inner points, one group a triangle.
    proxy_start: np.ndarray  # (K,) into the test points
    proxy_vertex_stop: np.ndarray  # (K,)
    proxy_groups: np.ndarray  # (K + 1,) into the groups
    group_start: np.ndarray  # (G,) into the test points
    group_stop: np.ndarray  # (G,)
    group_corners: np.ndarray  # (G, 3) region vertices of the triangle
    group_allowance: np.ndarray  # (G,) least allowance of its points
    region_rest: np.ndarray  # (R, 3) the region's vertices at rest
    clearance: np.ndarray  # (T,)
    allowance: np.ndarray  # (T,) how far it may move before it can come within its clearance
    test_vertices: np.ndarray  # (T, 3) region vertices of each test point
    test_weights: np.ndarray  # (T, 3) its barycentric weights (a vertex: 1, 0, 0)
    test_rest: np.ndarray  # (T, 3) where it is at rest
    grid_origin: np.ndarray  # (K, 3)
    grid_cell: np.ndarray  # (K,)
    grid_shape: np.ndarray  # (K, 3)
    grid_start: np.ndarray  # (K + 1,) into grid_nearest
    grid_nearest: np.ndarray  # flattened grids of vertex numbers (into proxy_points)
    coarse_cell: np.ndarray  # (K,)
    coarse_shape: np.ndarray  # (K, 3)
    coarse_start: np.ndarray  # (K + 1,) into coarse_safe
    coarse_safe: np.ndarray  # flattened: how far any point of the cell surely is from the part
    proxy_points: np.ndarray  # (Q, 3) the parts' rest vertices
    proxy_normals: np.ndarray  # (Q, 3) their outward normals
    # the mouth's tissue across its thickness: a vertex and the triangle opposite it
    across_vertex: np.ndarray  # (A,) region vertex
    across_triangle: np.ndarray  # (A, 3) region vertices of the triangle behind it
    across_weights: np.ndarray  # (A, 3) where the vertex's inward ray met it
    across_least: np.ndarray  # (A,) the thinnest the tissue between them may get
    # Each proxy's triangle corners, once each (a vertex is a corner of about six triangles):
    # how far each moved is worked out once a round, not once a triangle.
    corner_start: np.ndarray  # (K + 1,) into corner_vertex
    corner_vertex: np.ndarray  # (C,) region vertex
    group_local: np.ndarray  # (G, 3) the group's corners, as indices into corner_vertex

    def arrays(self) -> tuple:
        """The fields in order, as the compiled `correct` takes them."""
        return tuple(getattr(self, f.name) for f in fields(self))


def contact_tables(
    model: AnimatableFaceModel, part_slices: dict[str, slice], *, enabled: bool = True
) -> ContactTables:
    """Prepare the correction of ``model`` (its parts stacked in the rows of ``part_slices``);
    not ``enabled``, tables that correct nothing."""
    skin = model.skin
    mw0 = float(model.fapu.MW0)
    offset = part_slices[skin.name].start
    points = {n: model.parts[p].vertices[i].astype(np.float64) for n, (p, i) in model.fdps.items()}
    sides = lip_sides(skin.vertices, skin.triangles, points, mw0)
    welded = weld(skin.vertices, skin.triangles, sides=sides)
    x = welded.vertices.astype(np.float64)
    welded_side = np.zeros(len(x), np.int64)
    welded_side[welded.representative] = sides

    # Who is tested: the lips' edges, skin near the teeth, the tongue and the eyeballs.
    upper, lower = np.flatnonzero(welded_side == UPPER), np.flatnonzero(welded_side == LOWER)
    rigid = [(name, p) for name, p in model.parts.items() if p.role in RIGID_ROLES]
    if not enabled:
        upper, lower, rigid = upper[:0], lower[:0], []
    edges = _edges(welded.triangles)
    lengths = np.linalg.norm(x[edges[:, 0]] - x[edges[:, 1]], axis=1)
    typical = float(np.median(lengths)) if len(lengths) else 0.0
    samples = _triangle_samples(x, welded.triangles, SAMPLE_SPACING * mw0)
    proxies = [_proxy(part, x, samples, mw0) for _, part in rigid]
    across = _across(x, welded.triangles, points, mw0) if enabled else _Across.none()
    tested = np.unique(
        np.concatenate(
            [
                upper,
                lower,
                *[p.vertices.ravel() for p in proxies],
                across.vertex,
                across.triangle.ravel(),
            ]
        )
    )

    # The region: the tested vertices and those their pushes spread to, along the surface.
    sigma = max(SPREAD * mw0, SPREAD_EDGES * typical)
    sources, receivers, weights = _spreading(x, edges, lengths, tested, 3.0 * sigma, sigma)
    region = np.union1d(tested, receivers)
    number = np.full(len(x), -1, np.int64)
    number[region] = np.arange(len(region))
    receivers, sources = number[receivers], number[sources]
    order = np.lexsort((receivers, sources))
    receivers, sources, weights = receivers[order], sources[order], weights[order]

    copies = np.flatnonzero(number[welded.representative] >= 0)
    owner = number[welded.representative[copies]]
    by_owner = np.argsort(owner, kind="stable")
    part_number = {name: i for i, name in enumerate(part_slices)}
    grids = [p.grid.reshape(-1) for p in proxies]
    corners = [np.unique(p.group_corners, return_inverse=True) for p in proxies]
    corner_base = np.cumsum([0] + [len(unique) for unique, _ in corners])
    test_start = np.cumsum([0] + [len(p.clearance) for p in proxies])
    base = np.cumsum([0] + [len(p.points) for p in proxies])
    return ContactTables(
        first=(offset + welded.first[region]).astype(np.int64),
        member_start=np.searchsorted(owner[by_owner], np.arange(len(region) + 1)).astype(np.int64),
        members=(offset + copies[by_owner]).astype(np.int64),
        spread_start=np.searchsorted(sources, np.arange(len(region) + 1)).astype(np.int64),
        spread_receiver=receivers.astype(np.int64),
        spread_weight=weights.astype(np.float64),
        lip_upper=number[upper],
        lip_lower=number[lower],
        lip_upper_rest=x[upper].reshape(-1, 3),
        lip_lower_rest=x[lower].reshape(-1, 3),
        lip_reach=LIP_REACH * mw0,
        up=np.array([0.0, 1.0, 0.0]),
        proxy_part=np.array([part_number[name] for name, _ in rigid], np.int64),
        proxy_outward=np.array([p.role in EYE_ROLES for _, p in rigid], np.bool_),
        proxy_start=test_start[:-1].astype(np.int64),
        proxy_vertex_stop=np.array(
            [p.group_start[0] + b for p, b in zip(proxies, test_start, strict=False)], np.int64
        ),
        proxy_groups=np.cumsum([0] + [len(p.group_corners) for p in proxies]).astype(np.int64),
        group_start=_concat(
            [p.group_start[:-1] + b for p, b in zip(proxies, test_start, strict=False)], np.int64
        ),
        group_stop=_concat(
            [p.group_start[1:] + b for p, b in zip(proxies, test_start, strict=False)], np.int64
        ),
        group_corners=_concat([number[p.group_corners] for p in proxies], np.int64).reshape(-1, 3),
        group_allowance=_concat([p.group_allowance for p in proxies], np.float64),
        region_rest=x[region].reshape(-1, 3),
        clearance=_concat([p.clearance for p in proxies], np.float64),
        allowance=_concat([p.allowance for p in proxies], np.float64),
        test_vertices=_concat([number[p.vertices] for p in proxies], np.int64).reshape(-1, 3),
        test_weights=_concat([p.weights for p in proxies], np.float64).reshape(-1, 3),
        test_rest=_concat([p.rest for p in proxies], np.float64).reshape(-1, 3),
        grid_origin=np.array([p.origin for p in proxies], np.float64).reshape(-1, 3),
        grid_cell=np.array([p.cell for p in proxies], np.float64),
        grid_shape=np.array([p.grid.shape for p in proxies], np.int64).reshape(-1, 3),
        grid_start=np.cumsum([0] + [len(g) for g in grids]).astype(np.int64),
        grid_nearest=_concat([g + b for g, b in zip(grids, base, strict=False)], np.int32),
        coarse_cell=np.array([p.coarse_cell for p in proxies], np.float64),
        coarse_shape=np.array([p.coarse.shape for p in proxies], np.int64).reshape(-1, 3),
        coarse_start=np.cumsum([0] + [p.coarse.size for p in proxies]).astype(np.int64),
        coarse_safe=_concat([p.coarse.reshape(-1) for p in proxies], np.float64),
        proxy_points=_concat([p.points for p in proxies], np.float64).reshape(-1, 3),
        proxy_normals=_concat([p.normals for p in proxies], np.float64).reshape(-1, 3),
        across_vertex=number[across.vertex],
        across_triangle=number[across.triangle].reshape(-1, 3),
        across_weights=across.weights,
        across_least=across.least,
        corner_start=corner_base.astype(np.int64),
        corner_vertex=_concat([number[unique] for unique, _ in corners], np.int64),
        group_local=_concat(
            [inverse.ravel() + b for (_, inverse), b in zip(corners, corner_base, strict=False)],
            np.int64,
        ).reshape(-1, 3),
    )


def _concat(arrays: list[np.ndarray], dtype) -> np.ndarray:
    return np.concatenate(arrays).astype(dtype) if arrays else np.zeros(0, dtype)


def _edges(triangles: np.ndarray) -> np.ndarray:
    t = np.asarray(triangles, np.int64)
    t = t[(t[:, 0] != t[:, 1]) & (t[:, 1] != t[:, 2]) & (t[:, 0] != t[:, 2])]
    e = np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1)
    return np.unique(e, axis=0)


def _spreading(
    x: np.ndarray,
    edges: np.ndarray,
    lengths: np.ndarray,
    sources: np.ndarray,
    limit: float,
    sigma: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(source, receiver, weight) of the spreading kernel: exp(-d^2 / 2 sigma^2) for the distance
    d along the surface's edges up to ``limit`` (which never crosses the mouth slit, an opening
    of the surface). Only the surface near the sources is searched."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra
    from scipy.spatial import cKDTree

    empty = np.zeros(0, np.int64)
    if not len(sources):
        return empty, empty, np.zeros(0)
    near = np.unique(np.concatenate(cKDTree(x).query_ball_point(x[sources], limit)).astype(int))
    local = np.full(len(x), -1, np.int64)
    local[near] = np.arange(len(near))
    inside = (local[edges[:, 0]] >= 0) & (local[edges[:, 1]] >= 0)
    a, b, w = local[edges[inside, 0]], local[edges[inside, 1]], lengths[inside]
    graph = coo_matrix((np.r_[w, w], (np.r_[a, b], np.r_[b, a])), shape=(len(near),) * 2)
    distances = dijkstra(graph.tocsr(), indices=local[sources], limit=limit)
    rows, cols = np.nonzero(np.isfinite(distances))
    weights = np.exp(-0.5 * (distances[rows, cols] / sigma) ** 2)
    return sources[rows], near[cols], weights


@dataclass(frozen=True)
class _Across:
    vertex: np.ndarray
    triangle: np.ndarray
    weights: np.ndarray
    least: np.ndarray

    @classmethod
    def none(cls) -> _Across:
        return cls(np.zeros(0, np.int64), np.zeros((0, 3), np.int64), np.zeros((0, 3)), np.zeros(0))


def _across(x: np.ndarray, triangles: np.ndarray, points, mw0: float) -> _Across:
    """Pairs across the mouth's tissue (the lips, the chin under them): each vertex of that
    region and the skin triangle its inward ray meets first on the far side of the tissue (whose
    normal faces the other way), with where it met it. The tissue may thin to `THINNEST` of its
    rest thickness there, not invert: stretched at its corners, a lip folded its inner surface out
    through its outer one."""
    from afm.raycast import ray_triangle

    if not all(n in points for n in ("2.2", "2.3", "2.4", "2.5")):
        return _Across.none()
    t = np.asarray(triangles, np.int64)
    t = t[(t[:, 0] != t[:, 1]) & (t[:, 1] != t[:, 2]) & (t[:, 0] != t[:, 2])]
    slit = 0.5 * (points["2.2"] + points["2.3"])
    half_width = 0.5 * abs(points["2.4"][0] - points["2.5"][0]) + 0.1 * mw0
    region = np.flatnonzero(
        (np.abs(x[:, 0] - slit[0]) < half_width)
        & (x[:, 1] < slit[1] + 0.35 * mw0)
        & (x[:, 1] > slit[1] - 0.6 * mw0)
        & (x[:, 2] > slit[2] - 0.5 * mw0)
    )
    normals = vertex_normals(x, t)
    a, b, c = x[t[:, 0]], x[t[:, 1]], x[t[:, 2]]
    faces = np.cross(b - a, c - a)
    faces /= np.maximum(np.linalg.norm(faces, axis=1, keepdims=True), 1e-300)
    near = np.flatnonzero(np.isin(t, region).all(axis=1))
    if not len(near):  # feature points that frame no tissue (a damaged model): nothing across
        return _Across.none()
    vertex, triangle, weights, least = [], [], [], []
    for start in range(0, len(region), RAY_CHUNK):
        chunk = region[start : start + RAY_CHUNK]
        ok, u, v, depth = ray_triangle(
            x[chunk][:, None], -normals[chunk][:, None], a[near], b[near], c[near]
        )
        inside = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (depth > 1e-3 * mw0)
        inside &= depth < ACROSS_REACH * mw0
        inside &= (faces[near] @ normals[chunk].T).T < -0.3  # the far side of the tissue
        inside &= ~(t[near][None] == chunk[:, None, None]).any(axis=2)  # not its own triangles
        depth = np.where(inside, depth, np.inf)
        first = depth.argmin(axis=1)
        for i in np.flatnonzero(np.isfinite(depth[np.arange(len(chunk)), first])):
            j = first[i]
            vertex.append(chunk[i])
            triangle.append(t[near[j]])
            weights.append((1.0 - u[i, j] - v[i, j], u[i, j], v[i, j]))
            least.append(THINNEST * depth[i, j])
    if not vertex:
        return _Across.none()
    return _Across(
        np.array(vertex, np.int64), np.array(triangle, np.int64), np.array(weights), np.array(least)
    )


@dataclass(frozen=True)
class _Samples:
    """Points inside the larger triangles: (S, 3) welded vertices and (S, 3) weights, (S,) the
    triangle of each, and ``spacing``: no point of a sampled triangle is farther than it from
    its nearest sample or corner."""

    vertices: np.ndarray
    weights: np.ndarray
    triangles: np.ndarray
    spacing: float


def _triangle_samples(
    x: np.ndarray, triangles: np.ndarray, spacing: float, most: int = 8
) -> _Samples:
    """Points on a barycentric grid inside every triangle with an edge longer than ``spacing``,
    about ``spacing`` apart, at most ``most`` divisions of an edge (the corners left out: they
    are vertices)."""
    t = np.asarray(triangles, np.int64)
    kept = np.flatnonzero((t[:, 0] != t[:, 1]) & (t[:, 1] != t[:, 2]) & (t[:, 0] != t[:, 2]))
    t = t[kept]
    longest = np.max(
        [np.linalg.norm(x[t[:, a]] - x[t[:, b]], axis=1) for a, b in ((0, 1), (1, 2), (2, 0))],
        axis=0,
    )
    divisions = np.clip(np.ceil(longest / max(spacing, 1e-12)).astype(np.int64), 1, most)
    reached = float((longest / divisions).max()) if len(t) else 0.0
    vertices, weights, which = [], [], []
    for d in np.unique(divisions[divisions >= 2]):
        i, j = np.meshgrid(np.arange(d + 1), np.arange(d + 1), indexing="ij")
        keep = (i + j <= d) & ~(
            ((i == 0) & (j == 0)) | ((i == d) & (j == 0)) | ((i == 0) & (j == d))
        )
        u, v = i[keep] / d, j[keep] / d
        w = np.column_stack([1.0 - u - v, u, v])
        chosen = divisions == d
        vertices.append(np.repeat(t[chosen], len(w), axis=0))
        weights.append(np.tile(w, (int(chosen.sum()), 1)))
        which.append(np.repeat(kept[chosen], len(w)))
    if not vertices:
        return _Samples(
            np.zeros((0, 3), np.int64), np.zeros((0, 3)), np.zeros(0, np.int64), reached
        )
    return _Samples(
        np.concatenate(vertices), np.concatenate(weights), np.concatenate(which), reached
    )


@dataclass(frozen=True)
class _Proxy:
    vertices: np.ndarray  # (T, 3) welded skin vertices of each test point: vertices, then groups
    weights: np.ndarray  # (T, 3)
    rest: np.ndarray  # (T, 3) the test points at rest
    clearance: np.ndarray  # the gap each test point keeps from the part
    allowance: np.ndarray  # how far it moves, relative to the part, before it may be nearer
    group_start: np.ndarray  # (G + 1,) the inner points of one triangle each, from the first
    group_corners: np.ndarray  # (G, 3) welded skin vertices
    group_allowance: np.ndarray  # (G,)
    points: np.ndarray
    normals: np.ndarray
    origin: np.ndarray
    cell: float
    grid: np.ndarray  # (nx, ny, nz): the nearest part vertex of each cell's centre
    coarse_cell: float
    coarse: np.ndarray  # (cx, cy, cz): a distance from the part that no point of the cell is under


def _proxy(part, x: np.ndarray, samples: _Samples, mw0: float) -> _Proxy:
    """A rigid part as the tangent plane of its nearest vertex, looked up in a grid of cells
    (1/40 of the part's box and a little around it). The skin's vertices and triangle samples
    within ``REACH`` of the part at rest are tested; each keeps the margin, or half its own gap
    where it rests nearer, and skin inside the part at rest is left as it was made."""
    from scipy.spatial import cKDTree

    points = part.vertices.astype(np.float64)
    normals = vertex_normals(points, part.triangles)
    tree = cKDTree(points)
    reach = REACH * mw0
    n = len(x)
    test_vertices = np.concatenate([np.repeat(np.arange(n), 3).reshape(-1, 3), samples.vertices])
    test_weights = np.concatenate([np.tile([1.0, 0.0, 0.0], (n, 1)), samples.weights])
    where = np.einsum("tk,tkd->td", test_weights, x[test_vertices])
    distance, nearest = tree.query(where, distance_upper_bound=reach)
    near = np.flatnonzero(np.isfinite(distance))
    near = np.concatenate([near[near < n], _distinct(test_vertices, test_weights, near[near >= n])])
    gap = np.einsum("ij,ij->i", where[near] - points[nearest[near]], normals[nearest[near]])
    outside = gap > 0
    near, gap = near[outside], gap[outside]
    # vertices first, then the triangles' inner points grouped by triangle
    inner = near >= n
    corners = test_vertices[near]
    order = np.lexsort((corners[:, 2], corners[:, 1], corners[:, 0], inner))
    near, gap, corners, inner = near[order], gap[order], corners[order], inner[order]
    first_inner = int(np.searchsorted(inner, True))
    _, group_first, group_of = np.unique(
        corners[first_inner:], axis=0, return_index=True, return_inverse=True
    )
    group_of = group_of.ravel()
    # The grid need only cover where skin could be inside the part or within its clearance.
    pad = GRID_PAD * mw0
    low, high = points.min(axis=0) - pad, points.max(axis=0) + pad
    cell = max(float((high - low).max()) / GRID_CELLS, 0.01 * mw0)
    shape = np.maximum(np.ceil((high - low) / cell).astype(np.int64), 1)
    axes = [low[k] + (np.arange(shape[k]) + 0.5) * cell for k in range(3)]
    centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    _, grid = tree.query(centres, workers=-1)
    grid = grid.reshape(tuple(shape))
    coarse_cell, coarse = _coarse_grid(points, part.triangles, low, high, (grid, cell, normals))
    clearance = np.minimum(MARGIN * mw0, 0.5 * gap)
    # The gap is about a distance: a point that moved less than this relative to the part is
    # still outside its clearance (one cell less, for the grid's nearest vertex).
    allowance = gap - clearance - cell
    groups = len(group_first)
    least = np.full(groups, np.inf)
    np.minimum.at(least, group_of, allowance[first_inner:])
    starts = first_inner + np.searchsorted(group_of, np.arange(groups + 1))
    return _Proxy(
        vertices=corners,
        weights=test_weights[near],
        rest=where[near],
        clearance=clearance,
        allowance=allowance,
        group_start=starts.astype(np.int64),
        group_corners=corners[first_inner:][group_first].reshape(-1, 3),
        group_allowance=least,
        points=points,
        normals=normals,
        origin=low,
        cell=cell,
        grid=grid,
        coarse_cell=coarse_cell,
        coarse=coarse,
    )


def _distinct(vertices: np.ndarray, weights: np.ndarray, chosen: np.ndarray) -> np.ndarray:
    """``chosen`` (indices of triangle samples) without repeats: a sample on an edge is a sample
    of both triangles that share the edge, the same point, and is tested once (by the first)."""
    if len(chosen) == 0:
        return chosen
    w = weights[chosen]
    corner = np.where(w > 0, vertices[chosen], -1)
    share = np.where(w > 0, np.round(w * 2**20), 0).astype(np.int64)  # weights are i / d, d <= 16
    order = np.argsort(corner, axis=1, kind="stable")
    key = np.concatenate(
        [np.take_along_axis(corner, order, 1), np.take_along_axis(share, order, 1)], axis=1
    )
    _, first = np.unique(key, axis=0, return_index=True)
    return chosen[np.sort(first)]


def _coarse_grid(points, triangles, low, high, fine) -> tuple[float, np.ndarray]:
    """Cells of 1/COARSE_CELLS of the box, each with a distance that every point in it is at
    least as far outside the part: the centre's distance to the nearest of points sampled over
    the part's triangles, less the samples' spacing and half the cell's diagonal. A cell that
    may reach into the part is -1: its points are always looked at. Only distances up to a few
    cells are looked for (a cell farther off is as good as any far one, and the search for
    the nearest sample from inside a hollow eyeball was slow); whether such a cell is inside
    the part, the fine grid's nearest vertex says (``fine``: its (nx, ny, nz) vertices, cell
    size and the part's vertex normals)."""
    from scipy.spatial import cKDTree

    cell = float((high - low).max()) / COARSE_CELLS
    shape = np.maximum(np.ceil((high - low) / cell).astype(np.int64), 1)
    axes = [low[k] + (np.arange(shape[k]) + 0.5) * cell for k in range(3)]
    centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    samples = _triangle_samples(points, triangles, 0.5 * cell, most=16)
    spacing = samples.spacing
    t = np.asarray(triangles, np.int64)
    corners = points[t]
    face_normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    face_normals /= np.maximum(np.linalg.norm(face_normals, axis=1, keepdims=True), 1e-300)
    # the corners themselves, and points inside the larger triangles, with their normals
    on = np.concatenate([corners.reshape(-1, 3), np.einsum("sk,skd->sd", samples.weights,
                                                           points[samples.vertices])])  # fmt: skip
    normal_of = np.concatenate([np.repeat(face_normals, 3, axis=0),
                                face_normals[samples.triangles]])  # fmt: skip
    lost = spacing + 0.5 * np.sqrt(3.0) * cell
    far = lost + 4.0 * cell
    distance, nearest = cKDTree(on).query(centres, distance_upper_bound=far, workers=-1)
    found = np.isfinite(distance)
    safe = np.where(found, distance, far) - lost
    side = np.zeros(len(centres))
    hit = np.flatnonzero(found)
    side[hit] = np.einsum("ij,ij->i", centres[hit] - on[nearest[hit]], normal_of[nearest[hit]])
    grid, fine_cell, normals = fine
    index = np.clip(((centres - low) / fine_cell).astype(np.int64), 0, np.array(grid.shape) - 1)
    vertex = grid[index[:, 0], index[:, 1], index[:, 2]]
    away = np.flatnonzero(~found)
    side[away] = np.einsum("ij,ij->i", centres[away] - points[vertex[away]], normals[vertex[away]])
    safe[(side <= 0.0) | (safe <= 0.0)] = -1.0
    return cell, safe.reshape(tuple(shape))


# -- the per-frame correction -------------------------------------------------------------------


@_compiled
def correct(flat, n, maps, t) -> bool:
    """Correct one frame's coordinate-major positions ``flat`` (3n,) in place; ``maps`` (P, 3, 4)
    are the parts' affine maps this frame (rest -> now, before head rotation); ``t`` the
    `ContactTables` arrays. Returns whether anything moved."""
    (first, member_start, members, spread_start, spread_receiver, spread_weight, lip_upper,
     lip_lower, lip_upper_rest, lip_lower_rest, lip_reach, up,
     proxy_part, proxy_outward, proxy_start, proxy_vertex_stop, proxy_groups, group_start,
     group_stop, group_corners, group_allowance, region_rest, clearance, allowance, test_vertices,
     test_weights, test_rest, grid_origin, grid_cell, grid_shape, grid_start, grid_nearest,
     coarse_cell, coarse_shape, coarse_start, coarse_safe, proxy_points, proxy_normals,
     across_vertex, across_triangle, across_weights, across_least,
     corner_start, corner_vertex, group_local) = t  # fmt: skip
    r = first.shape[0]
    if r == 0:
        return False
    p = np.empty((r, 3))
    for i in range(r):
        for k in range(3):
            p[i, k] = flat[k * n + first[i]]
    push = np.zeros((r, 3))
    hit = np.zeros(r, np.bool_)
    moved = False
    # Only what the last round's spreading moved can have come into a part since it was tested.
    dirty = np.ones(r, np.bool_)
    near = np.empty(test_vertices.shape[0], np.int64)  # scratch of `_part_pushes`
    corner_moved = np.empty(corner_vertex.shape[0])  # kept between rounds for corners not dirty
    for round_ in range(ROUNDS + 1):
        push[:] = 0.0
        hit[:] = False
        found = _part_pushes(p, push, hit, dirty, near, corner_moved, maps, proxy_part,
                             proxy_outward, proxy_start, proxy_vertex_stop, proxy_groups,
                             group_start, group_stop, group_corners, group_allowance,
                             region_rest, clearance, allowance, test_vertices, test_weights,
                             test_rest, grid_origin, grid_cell, grid_shape, grid_start,
                             grid_nearest, coarse_cell, coarse_shape, coarse_start, coarse_safe,
                             proxy_points, proxy_normals, corner_start, corner_vertex,
                             group_local)  # fmt: skip
        found |= _lip_pushes(p, push, hit, lip_upper, lip_lower, lip_upper_rest,
                             lip_lower_rest, lip_reach, up)  # fmt: skip
        found |= _across_pushes(p, push, hit, across_vertex, across_triangle, across_weights,
                                across_least)  # fmt: skip
        if not found:
            break
        moved = True
        if round_ < ROUNDS:
            _spread(p, push, hit, dirty, spread_start, spread_receiver, spread_weight)
        else:  # what the spread rounds left: each push where it is, whole
            for i in range(r):
                if hit[i]:
                    for k in range(3):
                        p[i, k] += push[i, k]
    if not moved:
        return False
    for i in range(r):
        for m in range(member_start[i], member_start[i + 1]):
            for k in range(3):
                flat[k * n + members[m]] = p[i, k]
    return True


@_inlined
def _keep_larger(push, hit, i, dx, dy, dz) -> None:
    """Take the push (dx, dy, dz) at vertex ``i`` unless one at least as large is there."""
    if not hit[i] or dx * dx + dy * dy + dz * dz > (
        push[i, 0] ** 2 + push[i, 1] ** 2 + push[i, 2] ** 2
    ):
        push[i, 0], push[i, 1], push[i, 2] = dx, dy, dz
        hit[i] = True


@_inlined
def _nearest(x, y, z, k, origin, cell, shape, grid_start, nearest) -> int:
    """The part ``k``'s vertex nearest to (x, y, z), in its rest frame, from the grid; -1 off
    the grid."""
    a = int(np.floor((x - origin[k, 0]) / cell[k]))
    b = int(np.floor((y - origin[k, 1]) / cell[k]))
    e = int(np.floor((z - origin[k, 2]) / cell[k]))
    if a < 0 or b < 0 or e < 0 or a >= shape[k, 0] or b >= shape[k, 1] or e >= shape[k, 2]:
        return -1
    return nearest[grid_start[k] + (a * shape[k, 1] + b) * shape[k, 2] + e]


@_inlined
def _gap(x, y, z, k, origin, cell, shape, grid_start, nearest, points, normals) -> float:
    """How far (x, y, z), in part ``k``'s rest frame, lies outside the part: along the normal of
    the part's vertex nearest to it (from the grid); a large number off the grid."""
    v = _nearest(x, y, z, k, origin, cell, shape, grid_start, nearest)
    return 1e300 if v < 0 else _above(x, y, z, v, points, normals)


@_inlined
def _above(x, y, z, v, points, normals) -> float:
    """How far (x, y, z) lies above the tangent plane of the part's vertex ``v``."""
    return (
        (x - points[v, 0]) * normals[v, 0]
        + (y - points[v, 1]) * normals[v, 1]
        + (z - points[v, 2]) * normals[v, 2]
    )


@_compiled
def _part_pushes(p, push, hit, dirty, near, corner_moved, maps, part, outward, start,
                 vertex_stop, groups,
                 group_start, group_stop, group_corners, group_allowance, region_rest,
                 clearance, allowance, test_vertices, test_weights, test_rest, origin, cell,
                 shape, grid_start, nearest, coarse_cell, coarse_shape, coarse_start,
                 coarse_safe, points, normals, corner_start, corner_vertex,
                 group_local) -> bool:  # fmt: skip
    """Push skin out of each rigid part. Most test points are far from their part in most
    frames, and are passed over in two cheap steps: one that moved, relative to the part, less
    than its allowance (a triangle's inner points, when none of its corners did: a point inside
    a triangle moves no further than its corners), then one in a cell of the coarse grid that
    is surely clear of the part. Only the rest read the fine grid (`_push_out`). Points none of
    whose vertices are ``dirty`` (moved since they were last tested) are not tested again."""
    found = False
    for k in range(part.shape[0]):
        m = maps[part[k]]
        count = 0
        for c in range(start[k], vertex_stop[k]):
            i = test_vertices[c, 0]
            if dirty[i] and _moved(p, m, i, test_rest[c]) >= allowance[c]:
                near[count] = c
                count += 1
        # a corner not dirty has not moved since its distance was worked out (the first round
        # finds every vertex dirty)
        for c in range(corner_start[k], corner_start[k + 1]):
            i = corner_vertex[c]
            if dirty[i]:
                corner_moved[c] = _moved(p, m, i, region_rest[i])
        for g in range(groups[k], groups[k + 1]):
            a, b, e = group_corners[g, 0], group_corners[g, 1], group_corners[g, 2]
            if not (dirty[a] or dirty[b] or dirty[e]):
                continue
            most = max(
                corner_moved[group_local[g, 0]],
                corner_moved[group_local[g, 1]],
                corner_moved[group_local[g, 2]],
            )
            if most >= group_allowance[g]:
                for c in range(group_start[g], group_stop[g]):
                    near[count] = c
                    count += 1
        ox, oy, oz, size = origin[k, 0], origin[k, 1], origin[k, 2], coarse_cell[k]
        sx, sy, sz = coarse_shape[k, 0], coarse_shape[k, 1], coarse_shape[k, 2]
        base = coarse_start[k]
        for j in range(count):
            t = near[j]
            w0, w1, w2 = test_weights[t, 0], test_weights[t, 1], test_weights[t, 2]
            i0, i1, i2 = test_vertices[t, 0], test_vertices[t, 1], test_vertices[t, 2]
            # into the part's rest frame: q = R^T (p - t) (the map is rigid)
            q0 = w0 * p[i0, 0] + w1 * p[i1, 0] + w2 * p[i2, 0] - m[0, 3]
            q1 = w0 * p[i0, 1] + w1 * p[i1, 1] + w2 * p[i2, 1] - m[1, 3]
            q2 = w0 * p[i0, 2] + w1 * p[i1, 2] + w2 * p[i2, 2] - m[2, 3]
            x = m[0, 0] * q0 + m[1, 0] * q1 + m[2, 0] * q2
            y = m[0, 1] * q0 + m[1, 1] * q1 + m[2, 1] * q2
            z = m[0, 2] * q0 + m[1, 2] * q1 + m[2, 2] * q2
            a = int(np.floor((x - ox) / size))
            b = int(np.floor((y - oy) / size))
            e = int(np.floor((z - oz) / size))
            if a < 0 or b < 0 or e < 0 or a >= sx or b >= sy or e >= sz:
                continue  # off the box: far from the part
            if coarse_safe[base + (a * sy + b) * sz + e] >= clearance[t]:
                continue
            found |= _push_out(push, hit, m, k, outward[k], t, x, y, z, clearance,
                               test_vertices, test_weights, test_rest, origin, cell, shape,
                               grid_start, nearest, points, normals)  # fmt: skip
    return found


@_inlined
def _moved(p, m, i, rest) -> float:
    """How far region vertex ``i`` is from ``rest``, in the rest frame of the part whose rigid
    map is ``m``."""
    q0, q1, q2 = p[i, 0] - m[0, 3], p[i, 1] - m[1, 3], p[i, 2] - m[2, 3]
    x = m[0, 0] * q0 + m[1, 0] * q1 + m[2, 0] * q2 - rest[0]
    y = m[0, 1] * q0 + m[1, 1] * q1 + m[2, 1] * q2 - rest[1]
    z = m[0, 2] * q0 + m[1, 2] * q1 + m[2, 2] * q2 - rest[2]
    return np.sqrt(x * x + y * y + z * z)


@_compiled
def _push_out(push, hit, m, k, outward, t, x, y, z, clearance, test_vertices, test_weights,
              test_rest, origin, cell, shape, grid_start, nearest, points,
              normals) -> bool:  # fmt: skip
    """Test point ``t``, at (x, y, z) in part ``k``'s rest frame: inside (nearer than its
    clearance), it goes back, in the part's frame, along the way it came from its place at rest
    (outside, by construction) until it is out: the direction a nearest-surface normal gives is
    wrong for a lip drawn back over a tooth's edge, which it would push up along the tooth
    instead of out in front of it. Off an ``outward`` part (an eyeball, round and smooth), it
    goes out across the surface and back together (the normal plus the unit way back), as far
    as it takes to clear it and never further than the way back: a lid lifted onto the cornea
    slides over it, where sent straight back down it bunched up into folds, and a lid pressed
    down by a frown does not come forward through the brow, as pushed along the normal alone.
    A point inside a triangle shares its push among the corners in proportion to its weights,
    so that the point itself moves by the push. Returns whether it pushed."""
    keep = clearance[t]
    v = _nearest(x, y, z, k, origin, cell, shape, grid_start, nearest)
    if v < 0:
        return False
    gap = _above(x, y, z, v, points, normals)
    # Pushed when within half its clearance, out to all of it: a point that settles at the
    # edge of its clearance is not pushed again in every frame by the grid's rounding.
    if gap >= 0.5 * keep:
        return False
    if outward:
        # out across the surface, and along the way back as much as across it (less where the
        # way back turns into the part, so that the push always rises out of it: by at least
        # 3/4 of its length along the normal)
        nx, ny, nz = normals[v, 0], normals[v, 1], normals[v, 2]
        bx, by, bz = test_rest[t, 0] - x, test_rest[t, 1] - y, test_rest[t, 2] - z
        back = np.sqrt(bx * bx + by * by + bz * bz)
        if back <= 0.0:
            return False
        bx, by, bz = bx / back, by / back, bz / back
        along = nx * bx + ny * by + nz * bz
        of_back = min(max(1.0 + along, 0.0), 1.0)
        nx, ny, nz = nx + of_back * bx, ny + of_back * by, nz + of_back * bz
        rise = 1.0 + of_back * along
        out = (keep - gap) / rise
        # never further than the way back: a point that was inside at rest stays (a mesh may
        # have its lids touch the eyes)
        length = out * np.sqrt(nx * nx + ny * ny + nz * nz)
        if length > back:
            out *= back / length
        if out <= 0.0:
            return False
        _share_push(push, hit, m, t, out, nx, ny, nz, test_vertices, test_weights)
        return True
    # bisect the way back to rest for the nearest point that is out
    dx, dy, dz = test_rest[t, 0] - x, test_rest[t, 1] - y, test_rest[t, 2] - z
    inside, outside = 0.0, 1.0
    for _ in range(BISECTIONS):
        middle = 0.5 * (inside + outside)
        if (
            _gap(x + middle * dx, y + middle * dy, z + middle * dz, k, origin, cell, shape,
                 grid_start, nearest, points, normals) >= keep
        ):  # fmt: skip
            outside = middle
        else:
            inside = middle
    _share_push(push, hit, m, t, outside, dx, dy, dz, test_vertices, test_weights)
    return True


@_inlined
def _share_push(push, hit, m, t, share, dx, dy, dz, test_vertices, test_weights) -> None:
    """Push test point ``t`` by ``share`` x (dx, dy, dz) (in its part's rest frame), shared
    among its triangle's corners so that the point itself moves by it."""
    w0, w1, w2 = test_weights[t, 0], test_weights[t, 1], test_weights[t, 2]
    i0, i1, i2 = test_vertices[t, 0], test_vertices[t, 1], test_vertices[t, 2]
    scale = share / (w0 * w0 + w1 * w1 + w2 * w2)
    ex, ey, ez = scale * dx, scale * dy, scale * dz
    # the push back in the frame of now
    wx = m[0, 0] * ex + m[0, 1] * ey + m[0, 2] * ez
    wy = m[1, 0] * ex + m[1, 1] * ey + m[1, 2] * ez
    wz = m[2, 0] * ex + m[2, 1] * ey + m[2, 2] * ez
    if w0 > 0.0:
        _keep_larger(push, hit, i0, w0 * wx, w0 * wy, w0 * wz)
    if w1 > 0.0:
        _keep_larger(push, hit, i1, w1 * wx, w1 * wy, w1 * wz)
    if w2 > 0.0:
        _keep_larger(push, hit, i2, w2 * wx, w2 * wy, w2 * wz)


@_compiled
def _lip_pushes(p, push, hit, upper, lower, upper_rest, lower_rest, reach, up) -> bool:
    """Each lip vertex faces the other lip's vertex nearest to it across the mouth's width and
    depth in this frame (the lips slide on each other as they press: pairs fixed at rest let
    them pass between the pairs); where an upper one is below its lower one (and was not at
    rest), both move half-way along the vertical, to meet."""
    found = False
    for side in range(2):
        mine, other = (upper, lower) if side == 0 else (lower, upper)
        mine_rest, other_rest = (upper_rest, lower_rest) if side == 0 else (lower_rest, upper_rest)
        for a in range(mine.shape[0]):
            i = mine[a]
            best, nearest = reach * reach, -1
            for b in range(other.shape[0]):
                j = other[b]
                d = (p[i, 0] - p[j, 0]) ** 2 + (p[i, 2] - p[j, 2]) ** 2
                if d < best:
                    best, nearest = d, b
            if nearest < 0:
                continue
            j = other[nearest]
            u, w = (i, j) if side == 0 else (j, i)
            ru = mine_rest[a] if side == 0 else other_rest[nearest]
            rw = other_rest[nearest] if side == 0 else mine_rest[a]
            if (ru[0] - rw[0]) * up[0] + (ru[1] - rw[1]) * up[1] + (ru[2] - rw[2]) * up[2] < 0.0:
                continue  # these two did not face each other at rest
            gap = (p[u, 0] - p[w, 0]) * up[0] + (p[u, 1] - p[w, 1]) * up[1]
            gap += (p[u, 2] - p[w, 2]) * up[2]
            if gap >= 0.0:
                continue
            half = -0.5 * gap
            _keep_larger(push, hit, u, half * up[0], half * up[1], half * up[2])
            _keep_larger(push, hit, w, -half * up[0], -half * up[1], -half * up[2])
            found = True
    return found


@_compiled
def _across_pushes(p, push, hit, vertex, triangle, weights, least) -> bool:
    """Where the mouth's tissue got thinner than it may (a vertex closer to the plane of the
    triangle across from it than its least thickness, or past it), the vertex and the triangle
    move apart along the triangle's normal, half the shortfall each."""
    found = False
    for j in range(vertex.shape[0]):
        i = vertex[j]
        a, b, c = triangle[j, 0], triangle[j, 1], triangle[j, 2]
        e1x, e1y, e1z = p[b, 0] - p[a, 0], p[b, 1] - p[a, 1], p[b, 2] - p[a, 2]
        e2x, e2y, e2z = p[c, 0] - p[a, 0], p[c, 1] - p[a, 1], p[c, 2] - p[a, 2]
        nx, ny, nz = e1y * e2z - e1z * e2y, e1z * e2x - e1x * e2z, e1x * e2y - e1y * e2x
        size = np.sqrt(nx * nx + ny * ny + nz * nz)
        if size == 0.0:
            continue
        nx, ny, nz = nx / size, ny / size, nz / size
        # the vertex lies behind the triangle (inside the tissue): its signed distance is < 0
        depth = (p[i, 0] - p[a, 0]) * nx + (p[i, 1] - p[a, 1]) * ny + (p[i, 2] - p[a, 2]) * nz
        short = depth + least[j]
        if short <= 0.0:
            continue
        half = 0.5 * short
        _keep_larger(push, hit, i, -half * nx, -half * ny, -half * nz)
        w0, w1, w2 = weights[j, 0], weights[j, 1], weights[j, 2]
        share = half / (w0 * w0 + w1 * w1 + w2 * w2)
        for corner, w in ((a, w0), (b, w1), (c, w2)):
            if w > 0.0:
                _keep_larger(push, hit, corner, w * share * nx, w * share * ny, w * share * nz)
        found = True
    return found


@_compiled
def _spread(p, push, hit, dirty, start, receiver, weight) -> None:
    """Move every region vertex by the weighted mean of the pushes near it (a pushed vertex's
    own weight is 1, so alone it moves by its whole push); ``dirty`` says which moved. The
    kernel is read from each pushed vertex out (``start``, ``receiver``, ``weight``: source-major
    CSR), so a round costs the few pushes it has, not the whole region."""
    r = p.shape[0]
    moves = np.zeros((r, 3))
    total = np.zeros(r)
    dirty[:] = False
    for s in range(r):
        if not hit[s]:
            continue
        for j in range(start[s], start[s + 1]):
            i = receiver[j]
            w = weight[j]
            total[i] += w
            for k in range(3):
                moves[i, k] += w * push[s, k]
            dirty[i] = True
    for i in range(r):
        if not dirty[i]:
            continue
        scale = 1.0 / total[i] if total[i] > 1.0 else 1.0
        for k in range(3):
            p[i, k] += scale * moves[i, k]
        dirty[i] = moves[i, 0] != 0.0 or moves[i, 1] != 0.0 or moves[i, 2] != 0.0
