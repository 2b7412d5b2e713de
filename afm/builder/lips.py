"""Contact between the lips: the upper and the lower lip may meet but not pass each other.

Without it a mouth pressed shut (viseme PP, the lips' sphincter at 0.6) drove the upper lip's
inner edge 2-3 mm below the lower one's on the sample head. The contact is a penalty across the
mouth slit: each skin node along the upper lip's edge is paired with the nearest (across the
mouth's width) node along the lower lip's edge, and where the upper one comes below the lower
one, a stiff one-sided spring along the vertical pushes them apart. The pairs are fixed at rest:
the lips slide little along each other in a target, and a fixed pair keeps the force smooth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: The penalty's stiffness, in units of a typical spring's stiffness per unit length: overlaps
#: come out about this many times smaller than the spring lattice alone would stretch.
CONTACT_STIFFNESS = 30.0


@dataclass(frozen=True)
class LipContact:
    """(P, 2) lattice nodes facing each other across the mouth slit (upper, lower)."""

    pairs: np.ndarray
    stiffness: float  # force per unit of overlap
    up: np.ndarray  # (3,) the face's vertical, along which the lips may not pass

    def terms(
        self, x: np.ndarray, pairs: np.ndarray, blocks: bool
    ) -> tuple[np.ndarray, float, np.ndarray | None]:
        """Per pair of ``pairs`` (some of `self.pairs`): the (P, 3) force on its upper node (the
        lower one takes the opposite), the energy 1/2 k min(gap, 0)^2 with gap the upper node's
        height over the lower, and the (P, 3, 3) stiffness blocks if asked."""
        gap = (x[pairs[:, 0]] - x[pairs[:, 1]]) @ self.up
        overlap = np.minimum(gap, 0.0)
        energy = float(0.5 * self.stiffness * (overlap**2).sum())
        push = (-self.stiffness * overlap)[:, None] * self.up  # upwards on the upper node
        if not blocks:
            return push, energy, None
        active = (gap < 0.0) * self.stiffness
        return push, energy, active[:, None, None] * np.outer(self.up, self.up)[None]


def lip_contact(
    sides: np.ndarray,
    columns_of_vertices: np.ndarray,
    surface: np.ndarray,
    spring_stiffness: float,
) -> LipContact | None:
    """The contact across the slit, from the skin vertices' lip sides (`anatomy.lip_sides`: 1
    upper, 2 lower); None without a slit. ``surface`` holds the epidermis nodes (lattice layer 0,
    one per column), ``spring_stiffness`` a typical spring's stiffness per unit length."""
    upper = _columns(sides == 1, columns_of_vertices)
    lower = _columns(sides == 2, columns_of_vertices)
    if not len(upper) or not len(lower):
        return None
    across = np.abs(surface[upper, 0][:, None] - surface[lower, 0][None, :])
    pairs = {(int(u), int(lower[j])) for u, j in zip(upper, across.argmin(axis=1), strict=True)}
    pairs |= {(int(upper[i]), int(w)) for w, i in zip(lower, across.argmin(axis=0), strict=True)}
    pairs = np.array(sorted(pairs), dtype=np.int64).reshape(-1, 2)
    up = np.array([0.0, 1.0, 0.0])
    # Only pairs whose upper node is not below its lower one at rest: those are the lips' edges.
    pairs = pairs[(surface[pairs[:, 0]] - surface[pairs[:, 1]]) @ up >= 0.0]
    if not len(pairs):
        return None
    return LipContact(pairs, CONTACT_STIFFNESS * spring_stiffness, up)


def _columns(on_side: np.ndarray, columns_of_vertices: np.ndarray) -> np.ndarray:
    columns = columns_of_vertices[on_side]
    return np.unique(columns[columns >= 0])
