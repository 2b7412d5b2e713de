"""The multi-layer skin of the paper (3.1, after Lee, Terzopoulos and Waters): a lattice of
prismatic elements, one per skin triangle, with biphasic springs.

Node layers: 0 epidermis (the welded skin mesh itself), 1 dermis, 2 hypodermis (where muscles
attach), 3 skull (bone). Inner nodes lie on the line from each surface node towards the skin's
centre of gravity. Where that line leaves the tissue at once (the walls of the mouth cavity, the
nostrils, the eye sockets: the surface there faces inwards), the line follows the inward normal
instead. Where the tissue is thin (lips, eyelids), the layers go no deeper than a fraction of its
thickness along the line, so that they stay inside it.

The skull layer is the skin scaled about its centre of gravity (paper 3.3): each column's skull
depth is (1 - s) times its distance from the centre, with s chosen so that the median depth is
the parameter's, and clamped to half and one and a half times it (a mask of a face, whose centre
lies just behind it, would otherwise get paper-thin tissue at the nose).

Springs: the edges of each soft layer, the columns between layers, the diagonals of each prism's
side faces, and hypodermis-to-bone springs, left out where the skin is not tied to bone (lips,
cheeks, eyelids, cavities).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from afm.builder.geometry import first_hits, surface_centroid, vertex_areas
from afm.builder.params import LayerParams
from afm.topology import edges, vertex_normals

EPIDERMIS, DERMIS, HYPODERMIS, SKULL = range(4)

# Spring kinds, for pictures and tests.
LAYER_EDGE, COLUMN, DIAGONAL, BONE = range(4)


@dataclass
class NodeLayers:
    """Where the lattice's nodes are: ``positions`` (4W, 3), node ``k * W + i`` is layer k of
    column i (surface vertex i)."""

    surface: np.ndarray  # (W, 3) welded skin vertices
    triangles: np.ndarray  # (T, 3) welded, non-degenerate
    normals: np.ndarray  # (W, 3) outward
    directions: np.ndarray  # (W, 3) unit, inwards along each column
    depth: np.ndarray  # (W,) skull depth of each column
    cavity: np.ndarray  # (W,) bool: the column follows the inward normal, not the centre line
    thin: np.ndarray  # (W,) bool: depth limited by the tissue's thickness
    areas: np.ndarray  # (W,) area each column stands for
    centre: np.ndarray
    positions: np.ndarray

    @property
    def n_columns(self) -> int:
        return len(self.surface)

    def node(self, layer: int, column: np.ndarray | int) -> np.ndarray | int:
        return layer * self.n_columns + column

    def column_of(self, nodes: np.ndarray) -> np.ndarray:
        return np.asarray(nodes) % self.n_columns

    def soft_nodes_of(self, columns: np.ndarray) -> np.ndarray:
        """The epidermal, dermal and hypodermal nodes of ``columns``, layer by layer."""
        return np.concatenate([layer * self.n_columns + columns for layer in range(SKULL)])


@dataclass
class Springs:
    """(S, 2) node pairs with rest lengths, low stiffness (force per unit strain) and kinds."""

    pairs: np.ndarray
    rest: np.ndarray
    stiffness: np.ndarray
    kind: np.ndarray


def place_nodes(
    surface: np.ndarray, triangles: np.ndarray, es0: float, params: LayerParams
) -> NodeLayers:
    surface = np.asarray(surface, dtype=np.float64)
    triangles = np.asarray(triangles, dtype=np.int64)
    normals = vertex_normals(surface, triangles)
    centre = surface_centroid(surface, triangles)
    to_centre = centre - surface
    distance = np.linalg.norm(to_centre, axis=1)
    directions = to_centre / np.maximum(distance, 1e-12)[:, None]
    # Where the centre line leaves the tissue at once (the neck, seen from a centre above it;
    # cavity walls, which face inwards), the column follows the inward normal instead.
    off_line = (directions * -normals).sum(axis=1) < np.cos(np.radians(60.0))
    directions[off_line] = -normals[off_line]
    # A cavity wall faces other skin across the air of the cavity (the mouth, the nostrils, the
    # eye sockets): a ray along its outward normal meets the surface again.
    reach = float(np.linalg.norm(np.ptp(surface, axis=0)))
    facing = first_hits(surface, normals, surface, triangles, skip=1e-4 * reach)
    cavity = off_line & np.isfinite(facing)

    target = params.skull_depth * es0
    scale = 1.0 - target / max(
        float(np.median(distance[~cavity])) if (~cavity).any() else target, 1e-12
    )
    depth = np.clip((1.0 - scale) * distance, 0.5 * target, 1.5 * target)
    depth[cavity] = target
    # Thin tissue: stop the column before it reaches the surface on the other side.
    thickness = first_hits(surface, directions, surface, triangles, skip=1e-3 * target)
    limit = params.thickness_limit * thickness
    thin = limit < depth
    depth = np.minimum(depth, limit)

    fractions = np.array([0.0, params.dermis, params.hypodermis, 1.0])
    positions = (
        surface[None] + fractions[:, None, None] * depth[None, :, None] * directions[None]
    ).reshape(-1, 3)
    return NodeLayers(
        surface=surface,
        triangles=triangles,
        normals=normals,
        directions=directions,
        depth=depth,
        cavity=cavity,
        thin=thin,
        areas=vertex_areas(surface, triangles),
        centre=centre,
        positions=positions,
    )


def connect(
    layers: NodeLayers, tied_to_bone: np.ndarray, bone: np.ndarray, params: LayerParams
) -> Springs:
    """The lattice's springs. ``tied_to_bone`` (W,) says which columns have hypodermis-bone
    springs; ``bone`` (W,) which bone each column lies on (0 skull, 1 jaw): no spring ties tissue
    over one bone to the other bone."""
    w = layers.n_columns
    edge_pairs, _ = edges(layers.triangles)
    a, b = edge_pairs[:, 0], edge_pairs[:, 1]
    scale = float(np.median(layers.depth))  # tissue thickness: springs are E x thickness x length
    pairs, stiffness, kind = [], [], []

    def add(p, q, k, what):
        pairs.append(np.column_stack([p, q]))
        stiffness.append(np.broadcast_to(np.asarray(k, dtype=np.float64), (len(p),)))
        kind.append(np.full(len(p), what))

    positions = layers.positions
    length = np.linalg.norm(positions[a] - positions[b], axis=1)
    for layer, modulus in (
        (EPIDERMIS, params.epidermis_stiffness),
        (DERMIS, params.dermis_stiffness),
        (HYPODERMIS, params.hypodermis_stiffness),
    ):
        add(layer * w + a, layer * w + b, modulus * scale * length, LAYER_EDGE)
    columns = np.arange(w)
    for layer in (EPIDERMIS, DERMIS):
        # Columns stand for the tissue under each vertex's area: E x area (force per unit strain).
        add(
            layer * w + columns,
            (layer + 1) * w + columns,
            params.column_stiffness * layers.areas,
            COLUMN,
        )
        add(
            layer * w + a, (layer + 1) * w + b, params.diagonal_stiffness * scale * length, DIAGONAL
        )
        add(
            layer * w + b, (layer + 1) * w + a, params.diagonal_stiffness * scale * length, DIAGONAL
        )
    tied = np.flatnonzero(tied_to_bone)
    add(HYPODERMIS * w + tied, SKULL * w + tied, params.bone_stiffness * layers.areas[tied], BONE)
    tied_edges = tied_to_bone[a] & tied_to_bone[b] & (bone[a] == bone[b])
    ta, tb = a[tied_edges], b[tied_edges]
    tied_length = length[tied_edges]
    add(HYPODERMIS * w + ta, SKULL * w + tb, params.diagonal_stiffness * scale * tied_length, BONE)
    add(HYPODERMIS * w + tb, SKULL * w + ta, params.diagonal_stiffness * scale * tied_length, BONE)

    pairs = np.concatenate(pairs)
    rest = np.linalg.norm(positions[pairs[:, 0]] - positions[pairs[:, 1]], axis=1)
    keep = rest > 1e-9 * scale
    return Springs(
        pairs=pairs[keep],
        rest=rest[keep],
        stiffness=np.concatenate(stiffness)[keep],
        kind=np.concatenate(kind)[keep],
    )


@dataclass
class Tetrahedra:
    """Volume elements: each prism split into three tetrahedra, ``nodes`` (K, 4), with signed rest
    volumes and a bulk modulus each (see `_split_orders` for the split). Lee, Terzopoulos and Waters add such volume forces to their
    springs for the near incompressibility of tissue; here they also keep a prism from folding
    through itself, which springs alone allow."""

    nodes: np.ndarray
    rest: np.ndarray
    modulus: np.ndarray


def tetrahedra(layers: NodeLayers, tied_to_bone: np.ndarray, params: LayerParams) -> Tetrahedra:
    w = layers.n_columns
    tri, weight = _split_orders(layers.surface, layers.triangles)
    blocks, moduli = [], []
    for gap in (EPIDERMIS, DERMIS, HYPODERMIS):
        kept = slice(None) if gap < HYPODERMIS else tied_to_bone[tri].all(axis=1)
        top, bottom = gap * w + tri[kept], (gap + 1) * w + tri[kept]
        a, b, c = top.T
        d, e, f = bottom.T
        for q in ((a, b, c, d), (b, c, d, e), (c, d, e, f)):
            blocks.append(np.column_stack(q))
            moduli.append(params.bulk_modulus * weight[kept])
    nodes = np.concatenate(blocks)
    modulus = np.concatenate(moduli)
    rest = signed_volumes(layers.positions, nodes)
    typical = float(np.median(np.abs(rest)))
    keep = np.abs(rest) > 1e-6 * typical
    return Tetrahedra(nodes[keep], rest[keep], modulus[keep])


@dataclass
class Hinges:
    """Bending of the epidermis: each inner edge of the skin with its two triangles, ``nodes``
    (H, 4) = the edge's ends and the two opposite corners, with the dihedral angle at rest and a
    weight each (`assembly.hinge_terms`).

    The paper's lattice has springs only, and springs resist stretching, not bending: under a
    contraction that compresses the skin (a sphincter pursing the lips, a smile bunching the
    cheek) a spring lattice buckles at the scale of its own triangles, one row of edges up, the
    next down, which shows as a zigzag along the lips and blotches on the cheeks. Real skin is
    a thin plate whose bending rigidity sets how finely it wrinkles; the hinges give the
    epidermis that rigidity, so that it folds over several triangles instead of across one edge.
    """

    nodes: np.ndarray
    rest: np.ndarray
    weight: np.ndarray


def hinges(layers: NodeLayers, params: LayerParams) -> Hinges:
    """The hinges of the epidermis (layer 0). Each weighs D 3 |e|^2 / (A1 + A2), the discrete
    shell's bending energy (Grinspun et al. 2003), with D the plate's rigidity: the epidermis
    modulus times the tissue thickness (as the springs' E t) times ``bending_stiffness`` of its
    square."""
    triangles = layers.triangles
    directed = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    opposite = np.concatenate([triangles[:, 2], triangles[:, 0], triangles[:, 1]])
    owner = np.tile(np.arange(len(triangles)), 3)
    key = np.sort(directed, axis=1)
    order = np.lexsort((key[:, 1], key[:, 0]))
    key, directed, opposite, owner = key[order], directed[order], opposite[order], owner[order]
    same = np.all(key[1:] == key[:-1], axis=1)
    starts = np.flatnonzero(np.concatenate([[True], ~same]))
    counts = np.diff(np.concatenate([starts, [len(key)]]))
    first = starts[counts == 2]  # edges with exactly two triangles (not the boundary, no fans)
    nodes = np.column_stack(
        [directed[first, 0], directed[first, 1], opposite[first], opposite[first + 1]]
    )
    x = layers.surface
    areas = 0.5 * np.linalg.norm(
        np.cross(x[triangles[:, 1]] - x[triangles[:, 0]], x[triangles[:, 2]] - x[triangles[:, 0]]),
        axis=1,
    )
    pair_area = areas[owner[first]] + areas[owner[first + 1]]
    edge2 = ((x[nodes[:, 1]] - x[nodes[:, 0]]) ** 2).sum(axis=1)
    scale = float(np.median(layers.depth))
    rigidity = params.bending_stiffness * params.epidermis_stiffness * scale**3
    weight = rigidity * 3.0 * edge2 / np.maximum(pair_area, 1e-300)
    keep = (pair_area > 1e-12 * scale**2) & (nodes[:, 2] != nodes[:, 3])
    nodes, weight = nodes[keep], weight[keep]
    return Hinges(nodes, dihedral_angles(x, nodes), weight)


def dihedral_angles(x: np.ndarray, nodes: np.ndarray) -> np.ndarray:
    """(H,) the signed dihedral angle of each hinge (a, b, c, d), as `assembly.hinge_terms` has it."""
    a, b, c, d = (x[nodes[:, k]] for k in range(4))
    e = b - a
    n1 = np.cross(e, c - a)
    n2 = -np.cross(e, d - b)
    unit = e / np.maximum(np.linalg.norm(e, axis=1, keepdims=True), 1e-300)
    return np.arctan2(np.einsum("ij,ij->i", np.cross(n1, n2), unit), np.einsum("ij,ij->i", n1, n2))


def _split_orders(surface: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each triangle's corners in the order that splits its prism, and a weight per split.

    A prism's three tetrahedra depend on which corner comes first and which next, so the order
    comes from the geometry, not from the file: corners sorted by (|x - mid-plane|, y, z). A face
    symmetric about x = mid-plane then gets mirror-image tetrahedra on its two sides (an order
    from the file would make the left and right halves of the tissue differ in stiffness, and
    every left and right target with them). Where two corners are each other's mirror image (a
    triangle across the mid-plane) either order breaks the symmetry: such a prism gets both
    splits at half weight.
    """
    lo, hi = surface.min(axis=0), surface.max(axis=0)
    quantum = 1e-6 * max(float(np.linalg.norm(hi - lo)), 1e-30)
    keys = np.column_stack([np.abs(surface[:, 0] - (lo[0] + hi[0]) / 2), surface[:, 1:]])
    _, rank = np.unique(np.round(keys / quantum).astype(np.int64), axis=0, return_inverse=True)
    rank = rank.reshape(-1)
    order = np.argsort(rank[triangles], axis=1, kind="stable")
    ordered = np.take_along_axis(triangles, order, axis=1)
    ranks = rank[ordered]
    tied = (ranks[:, 0] == ranks[:, 1]) | (ranks[:, 1] == ranks[:, 2])
    weight = np.where(tied, 0.5, 1.0)
    swapped = ordered[tied].copy()
    first = ranks[tied, 0] == ranks[tied, 1]
    swapped[first] = swapped[first][:, [1, 0, 2]]
    swapped[~first] = swapped[~first][:, [0, 2, 1]]
    return np.concatenate([ordered, swapped]), np.concatenate([weight, weight[tied]])


def signed_volumes(x: np.ndarray, nodes: np.ndarray) -> np.ndarray:
    p0, p1, p2, p3 = (x[nodes[:, k]] for k in range(4))
    return np.einsum("ij,ij->i", np.cross(p1 - p0, p2 - p0), p3 - p0) / 6.0


def node_masses(layers: NodeLayers) -> np.ndarray:
    """Mass of each node: the tissue volume it stands for (area x a share of the column), density 1."""
    share = np.array([0.125, 0.3, 0.325, 0.25])  # halves of the gaps between layers
    return (share[:, None] * layers.areas[None, :] * layers.depth[None, :]).reshape(-1) + 1e-12
