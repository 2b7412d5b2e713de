"""Contact between the lips: the upper and the lower lip may meet but not pass each other.

Without it a mouth pressed shut (viseme PP, the lips' sphincter at 0.6) drove the upper lip's
inner edge 2-3 mm below the lower one's on the sample head. The contact is a penalty across the
mouth slit: each skin node of the upper lip's edge and facing surface is paired with every node of
the lower lip's within a few millimetres of it across the mouth's width and depth, and where an
upper one comes below a lower one, a stiff one-sided spring along the vertical pushes them apart,
weighted by how near the two were at rest. The pairs are fixed at rest, but each node has
several: pressed together the lips slide a little on each other, and with one partner each (the
nearest) they passed through each other between the pairs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from afm.mouth import LOWER, UPPER, lip_pairs

#: The penalty's stiffness, in units of a typical spring's stiffness per unit length: overlaps
#: come out about this many times smaller than the spring lattice alone would stretch.
CONTACT_STIFFNESS = 30.0
#: Nodes of the two lips within this distance across the mouth's width and depth (a fraction of
#: MW0: 3 mm) face each other.
PAIR_REACH = 0.06


@dataclass(frozen=True)
class LipContact:
    """(P, 2) lattice nodes facing each other across the mouth slit (upper, lower), each pair
    with its stiffness (force per unit of overlap)."""

    pairs: np.ndarray
    stiffness: np.ndarray
    up: np.ndarray  # (3,) the face's vertical, along which the lips may not pass

    def terms(
        self, x: np.ndarray, which: np.ndarray, blocks: bool
    ) -> tuple[np.ndarray, float, np.ndarray | None]:
        """Per pair ``which`` (indices into `pairs`): the (P, 3) force on its upper node (the
        lower one takes the opposite), the energy 1/2 k min(gap, 0)^2 with gap the upper node's
        height over the lower, and the (P, 3, 3) stiffness blocks if asked."""
        pairs, k = self.pairs[which], self.stiffness[which]
        gap = (x[pairs[:, 0]] - x[pairs[:, 1]]) @ self.up
        overlap = np.minimum(gap, 0.0)
        energy = float(0.5 * (k * overlap**2).sum())
        push = (-k * overlap)[:, None] * self.up  # upwards on the upper node
        if not blocks:
            return push, energy, None
        active = (gap < 0.0) * k
        return push, energy, active[:, None, None] * np.outer(self.up, self.up)[None]


def lip_contact(
    sides: np.ndarray,
    columns_of_vertices: np.ndarray,
    surface: np.ndarray,
    spring_stiffness: float,
    mw0: float,
) -> LipContact | None:
    """The contact across the slit, from the skin vertices' lip sides (`afm.mouth.lip_sides`: 1
    upper, 2 lower); None without a slit. ``surface`` holds the epidermis nodes (lattice layer 0,
    one per column), ``spring_stiffness`` a typical spring's stiffness per unit length."""
    upper = _columns(sides == UPPER, columns_of_vertices)
    lower = _columns(sides == LOWER, columns_of_vertices)
    if not len(upper) or not len(lower):
        return None
    flat = surface[:, [0, 2]]
    distance = np.linalg.norm(flat[upper][:, None] - flat[lower][None], axis=2)
    reach = PAIR_REACH * mw0
    u, v = np.nonzero(distance < reach)
    facing = surface[upper[u], 1] >= surface[lower[v], 1]
    u, v = u[facing], v[facing]
    # the nearest pair of each node always (a sparse mesh may have none within reach)
    nearest = lip_pairs(surface, upper, lower)
    pairs = np.unique(np.concatenate([np.column_stack([upper[u], lower[v]]), nearest]), axis=0)
    if not len(pairs):
        return None
    d = np.linalg.norm(flat[pairs[:, 0]] - flat[pairs[:, 1]], axis=1)
    weight = np.clip(1.0 - (d / reach) ** 2, 0.1, 1.0) ** 2
    stiffness = CONTACT_STIFFNESS * spring_stiffness * weight
    return LipContact(pairs, stiffness, np.array([0.0, 1.0, 0.0]))


def _columns(on_side: np.ndarray, columns_of_vertices: np.ndarray) -> np.ndarray:
    columns = columns_of_vertices[on_side]
    return np.unique(columns[columns >= 0])
