"""Mesh connectivity that later code needs: welding seam duplicates, components, edges, normals.

Real meshes made by other tools split vertices along texture seams: two vertices at one position,
each with its own UV. A part keeps the file's vertices as they are; code that needs the surface's
true connectivity (physics, components, boundary loops) asks for the welded view here, once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from afm._nearby import nearby_groups


@dataclass(frozen=True)
class Welded:
    """A part's surface with coincident vertices merged.

    ``representative`` (V,) maps each original vertex to its welded vertex; ``vertices`` (W, 3) and
    ``triangles`` (T, 3) are the welded surface (triangles in the original order, degenerate ones
    kept so that indices still line up); ``first`` (W,) is the first original vertex of each.
    """

    representative: np.ndarray
    vertices: np.ndarray
    triangles: np.ndarray
    first: np.ndarray

    @property
    def merged(self) -> int:
        """How many original vertices were merged into others."""
        return len(self.representative) - len(self.vertices)


def weld(
    vertices: np.ndarray,
    triangles: np.ndarray,
    tolerance: float | None = None,
    sides: np.ndarray | None = None,
) -> Welded:
    """Merge vertices at most ``tolerance`` apart (default: 1e-6 of the bounding-box diagonal).

    Merging chains (a vertex close to each of two others joins them), in O(n log n) time for
    any input (`afm._nearby`: thousands of copies of one vertex cost no more than as many
    vertices apart). The first vertex in file order of each group stands for the group, so a
    welded vertex keeps the position of a real one. ``sides`` (V,) int keeps apart vertices on
    different sides of a slit: two vertices with different non-zero sides are never merged (two
    lips that meet in a row of coincident vertices must stay two lips, though each lip's own
    seam copies still weld).
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    if len(vertices) == 0:
        empty = np.zeros(0, np.int64)
        return Welded(empty, vertices.astype(np.float32), np.asarray(triangles), empty)
    if tolerance is None:
        diagonal = float(np.linalg.norm(np.ptp(vertices, axis=0)))
        tolerance = 1e-6 * diagonal if diagonal > 0 else 1e-12
    labels = nearby_groups(vertices, tolerance, sides)
    # Each group is named by its first vertex in file order.
    first_of_label = np.full(labels.max() + 1, len(vertices), dtype=np.int64)
    np.minimum.at(first_of_label, labels, np.arange(len(vertices)))
    roots, representative = np.unique(first_of_label[labels], return_inverse=True)
    return Welded(
        representative=representative.astype(np.int64),
        vertices=vertices[roots].astype(np.float32),
        triangles=representative[np.asarray(triangles, dtype=np.int64)].astype(np.int64),
        first=roots.astype(np.int64),
    )


def edges(triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique undirected edges (E, 2) (smaller index first) and how many triangles use each."""
    triangles = np.asarray(triangles, dtype=np.int64)
    all_edges = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    all_edges.sort(axis=1)
    unique, counts = np.unique(all_edges, axis=0, return_counts=True)
    return unique, counts


def components(n_vertices: int, triangles: np.ndarray | None) -> np.ndarray:
    """(V,) label of the connected component of each vertex (isolated vertices get their own)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    if triangles is None or len(triangles) == 0:
        return np.arange(n_vertices)
    triangles = np.asarray(triangles, dtype=np.int64)
    rows = np.concatenate([triangles[:, 0], triangles[:, 1], triangles[:, 2]])
    cols = np.concatenate([triangles[:, 1], triangles[:, 2], triangles[:, 0]])
    graph = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n_vertices, n_vertices))
    _, labels = connected_components(graph, directed=False)
    return labels


def boundary_loops(triangles: np.ndarray) -> list[np.ndarray]:
    """The closed loops of boundary edges (edges used by one triangle), each as vertex indices."""
    triangles = np.asarray(triangles, dtype=np.int64)
    directed = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    unique, counts = edges(triangles)
    boundary = {tuple(e) for e, c in zip(unique.tolist(), counts.tolist(), strict=True) if c == 1}
    following: dict[int, int] = {}
    for a, b in directed.tolist():
        if (min(a, b), max(a, b)) in boundary:
            following[a] = b
    loops = []
    while following:
        start, current = next(iter(following.items()))
        loop = [start]
        following.pop(start)
        while current != start and current in following:
            loop.append(current)
            current = following.pop(current)
        loops.append(np.array(loop, dtype=np.int64))
    return loops


def vertex_normals(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """(V, 3) unit normals: area-weighted sums of the normals of the triangles around each vertex."""
    vertices = np.asarray(vertices, dtype=np.float64)
    triangles = np.asarray(triangles, dtype=np.int64)
    a, b, c = (vertices[triangles[:, k]] for k in range(3))
    face = np.cross(b - a, c - a)
    normals = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(normals, triangles[:, k], face)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return normals / np.where(length > 0, length, 1.0)


def subdivide(vertices: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split every triangle in four at its edge midpoints (a smoother mesh of the same shape).

    The original vertices keep their indices, so feature points still name the same vertices;
    the midpoints follow them.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    triangles = np.asarray(triangles, dtype=np.int64)
    unique, _ = edges(triangles)
    key = {tuple(e): len(vertices) + k for k, e in enumerate(unique.tolist())}
    midpoints = 0.5 * (vertices[unique[:, 0]] + vertices[unique[:, 1]])

    def mid(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return np.array(
            [key[(min(x, y), max(x, y))] for x, y in zip(a.tolist(), b.tolist(), strict=True)]
        )

    a, b, c = triangles.T
    ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
    out = np.concatenate(
        [np.column_stack(t) for t in ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))]
    )
    return np.concatenate([vertices, midpoints]), out
