"""Which points lie within a tolerance of each other, chained, in near-linear time.

The groups are the connected components of the graph that joins two points at most
``tolerance`` apart (and, with ``sides``, not on two different non-zero sides). Listing every
close pair (`cKDTree.query_pairs`) finds them too, but n coincident points are n^2 / 2 pairs: a
16 KB file of 10,000 copies of one vertex then needs gigabytes. Here no clump is paired up:

1. space is cut into cubic cells whose diagonal is just under the tolerance, so that all
   points of one cell and side are one group without any pair being looked at;
2. points of thinly filled cells (at most `THIN` points of a side: every cell of an ordinary
   mesh) are paired by `query_pairs`, which then lists a bounded number of pairs per point;
3. a crowded cell's points are not paired one by one: each point near the cell asks a tree of
   the cell's distinct positions for the nearest one, a query per point and crowded cell.

That gives the same components as listing all pairs, in O(n log n) time for any input. (A
tolerance that is zero or below the float spacing of the coordinates cuts no cells: each
distinct position is then a cell, and step 2 pairs the rest as `query_pairs` alone would.)
"""

from __future__ import annotations

import numpy as np

#: A cell (and side) with more points than this is crowded (step 3).
THIN = 8
#: Cells are shrunk by this factor below a diagonal of exactly the tolerance, so that rounding in
#: the cell arithmetic never puts two points farther apart than the tolerance in one cell.
_SHRINK = 0.999
#: Cell coordinates stay below this, where that rounding is below a thousandth of a cell.
_MAX_CELLS = 2.0**40


def nearby_groups(
    points: np.ndarray, tolerance: float, sides: np.ndarray | None = None
) -> np.ndarray:
    """(n,) a group label per point: points chained by distances of at most ``tolerance``.

    Two points with different non-zero ``sides`` are never joined directly (they may still
    be chained through others). Raises `ValueError` for a NaN or infinite coordinate.
    """
    xyz = np.asarray(points, dtype=np.float64) + 0.0  # + 0.0: -0.0 and 0.0 are one position
    n = len(xyz)
    if n == 0:
        return np.zeros(0, np.int64)
    if not np.all(np.isfinite(xyz)):
        raise ValueError("points to weld must be finite (a NaN or infinite coordinate)")
    side = np.zeros(n, np.int64) if sides is None else np.asarray(sides, np.int64)
    cell, low, size = _cells(xyz, tolerance)
    # 1. groups of one cell and side, each a clique; a cell's side-0 group joins all its others
    group = np.unique(cell * n + np.unique(side, return_inverse=True)[1], return_inverse=True)[1]
    first = _first_of(group)
    edges = [np.column_stack([np.arange(n), first[group]])]
    cell_of_group = np.zeros(len(first), np.int64)
    cell_of_group[group] = cell
    zero = np.full(cell.max() + 1, -1, np.int64)
    zero[cell[side == 0]] = group[side == 0]
    joined = zero[cell_of_group]
    has_zero = joined >= 0
    edges.append(np.column_stack([first[has_zero], first[joined[has_zero]]]))
    crowded = np.bincount(group)[group] > THIN
    edges.append(_thin_pairs(xyz, side, np.flatnonzero(~crowded), tolerance))
    if crowded.any():
        edges.append(_crowded_pairs(xyz, side, group, crowded, tolerance, low, size))
    return _components(n, np.concatenate(edges))


def _cells(xyz: np.ndarray, tolerance: float) -> tuple[np.ndarray, np.ndarray, float]:
    """(n,) a cell number per point, the grid's corner and its cells' size (0: no grid, each
    distinct position a cell of its own)."""
    low = xyz.min(axis=0)
    size = tolerance / np.sqrt(3.0) * _SHRINK
    span = float((xyz.max(axis=0) - low).max())
    if not size > 0 or span / size >= _MAX_CELLS:
        return _row_ids(xyz), low, 0.0
    return _row_ids(np.floor((xyz - low) / size).astype(np.int64)), low, size


def _row_ids(rows: np.ndarray) -> np.ndarray:
    """(n,) the same number for equal rows of (n, 3) ``rows``, from 0 up."""
    if rows.dtype.kind == "i":
        extent = rows.max(axis=0) + 1
        if float(np.prod(extent.astype(np.float64))) < 2.0**62:  # one integer a row, sorted fast
            key = (rows[:, 0] * extent[1] + rows[:, 1]) * extent[2] + rows[:, 2]
            return np.unique(key, return_inverse=True)[1]
    return np.unique(rows, axis=0, return_inverse=True)[1].reshape(-1)


def _first_of(labels: np.ndarray) -> np.ndarray:
    """(L,) the first index holding each label."""
    first = np.full(labels.max() + 1, len(labels), np.int64)
    np.minimum.at(first, labels, np.arange(len(labels)))
    return first


def _compatible(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return (a == 0) | (b == 0) | (a == b)


def _thin_pairs(xyz, side, rows: np.ndarray, tolerance: float) -> np.ndarray:
    from scipy.spatial import cKDTree

    if len(rows) < 2:
        return np.zeros((0, 2), np.int64)
    pairs = rows[cKDTree(xyz[rows]).query_pairs(tolerance, output_type="ndarray")]
    return pairs[_compatible(side[pairs[:, 0]], side[pairs[:, 1]])]


def _crowded_pairs(xyz, side, group, crowded, tolerance: float, low, size: float) -> np.ndarray:
    """For each crowded group, an edge to it from each group with a point within the tolerance
    of it (one edge joins two groups: each is a clique)."""
    from scipy.spatial import cKDTree

    everything = cKDTree(xyz)
    order = np.argsort(group, kind="stable")
    starts = np.searchsorted(group[order], np.arange(group.max() + 2))
    # the ball around a cell's centre that holds every point within the tolerance of the cell
    reach = tolerance + size * (np.sqrt(3.0) / 2 + 0.01)
    joined = _Joined(group.max() + 1)
    found = []
    for g in np.unique(group[crowded]):
        members = order[starts[g] : starts[g + 1]]
        centre = xyz[members[0]]
        if size > 0:
            centre = low + (np.floor((centre - low) / size) + 0.5) * size
        near = np.asarray(everything.query_ball_point(centre, reach), np.int64)
        near = near[_compatible(side[near], side[members[0]])]
        near = near[joined.root(group[near]) != joined.root(g)]
        if not len(near):
            continue
        # a tree of the distinct positions: copies of one point would make it one flat leaf
        _, distinct = np.unique(xyz[members], axis=0, return_index=True)
        tree = cKDTree(xyz[members[distinct]])
        # Each group's points nearest the cell first: one of them within reach is usually
        # found at once, and then the group's other points need not ask.
        distance = ((xyz[near] - centre) ** 2).sum(axis=1)
        ranked = near[np.lexsort((distance, group[near]))]
        ahead = _rank_in_run(group[ranked]) < THIN
        edges = _within(tree, xyz, members[distinct], ranked[ahead], tolerance)
        joined.join(g, group[edges[:, 0]])
        rest = ranked[~ahead]
        rest = rest[joined.root(group[rest]) != joined.root(g)]
        more = _within(tree, xyz, members[distinct], rest, tolerance)
        joined.join(g, group[more[:, 0]])
        found += [edges, more]
    return np.concatenate(found) if found else np.zeros((0, 2), np.int64)


def _within(tree, xyz, positions: np.ndarray, asking: np.ndarray, tolerance: float) -> np.ndarray:
    """(k, 2) edges from the ``asking`` points to their nearest of ``positions`` (in ``tree``)
    where that is at most ``tolerance`` away."""
    if not len(asking):
        return np.zeros((0, 2), np.int64)
    _, nearest = tree.query(xyz[asking], k=1, distance_upper_bound=tolerance * (1 + 1e-9) + 1e-300)
    hit = nearest < len(positions)
    asking, partner = asking[hit], positions[nearest[hit]]
    # the test query_pairs makes: the sum of squared differences against tolerance squared
    close = ((xyz[asking] - xyz[partner]) ** 2).sum(axis=1) <= tolerance * tolerance
    return np.column_stack([asking[close], partner[close]])


def _rank_in_run(labels: np.ndarray) -> np.ndarray:
    """(k,) each item's place within its run of equal ``labels`` (sorted): 0, 1, 2, 0, 1, ..."""
    if not len(labels):
        return np.zeros(0, np.int64)
    start = np.flatnonzero(np.r_[True, labels[1:] != labels[:-1]])
    return np.arange(len(labels)) - np.repeat(start, np.diff(np.r_[start, len(labels)]))


class _Joined:
    """Which groups the crowded step has joined so far (union-find), to skip asking again."""

    def __init__(self, count: int) -> None:
        self._up = np.arange(count)

    def root(self, groups):
        top = self._up[groups]
        while np.any(self._up[top] != top):
            top = self._up[top]
        self._up[groups] = top  # later look-ups go straight there
        return top

    def join(self, group: int, others: np.ndarray) -> None:
        if len(others):
            self._up[self.root(others)] = self.root(group)


def _components(n: int, edges: np.ndarray) -> np.ndarray:
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    return connected_components(graph, directed=False)[1]
