"""How a frame that carries FAP 1 or 2 and low-level FAPs together is played: low-level FAPs have
priority in the region of the face they move.

The standard advises it (an encoder should not send low-level FAPs that fight the viseme or
expression; where it does, the low-level ones win); Xface lets the high-level FAPs win and
visage averages. Adding both, as the first player did, moved a mouth that a stream drove with a
viseme and its own lip FAPs by both, twice as far as either meant.

The face has three regions, each the skin nearest the feature points of some FAP groups:

* the lower face: jaw, lips, cheeks, tongue, nose, ears (FAP groups 2, 5, 6, 8, 9, 10);
* the eyelids (FAPs 19-22; the eyeballs turn rigidly and overlap nothing);
* the eyebrows and forehead (group 4).

In each frame a region's low-level activity is its most driven FAP's value over that FAP's first
key in the value's direction, at most 1; the visemes and expressions are played in that region at
(1 - activity) of their weights. So a blink during a smile closes the lids as the blink says and
keeps the smile's cheeks, and a stream of visemes alone, or of low-level FAPs alone, plays as it
always did. The regions overlap over a few rings of triangles (their masks are smoothed), so no
seam shows where one fades and the other does not. The jaw of a viseme or expression fades with
the lower face.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import fapstream
from afm.model import AnimatableFaceModel
from fapstream.tables import FIRST_LOW_LEVEL_FAP

#: (name, FAP groups, feature-point groups) of each region.
REGIONS = (
    ("lower face", (2, 5, 6, 8, 9, 10), (2, 5, 6, 8, 9, 10)),
    ("eyelids", (), (3,)),
    ("eyebrows", (4,), (4, 11)),
)
EYELID_FAPS = (19, 20, 21, 22)
LOWER_FACE = 0
#: Smoothing of the region masks: rounds of averaging each vertex with its neighbours.
SMOOTHING_ROUNDS = 4


@dataclass(frozen=True)
class RegionTables:
    """What the posing kernel needs to fade the high-level targets region by region.

    ``masks`` (G, V) float32: each skin vertex's share of each region (columns sum to 1), over
    the stacked vertices (0 outside the skin, where high-level targets move nothing);
    ``fap_region`` (68,) int64: the region of each FAP column, -1 for none; ``scale`` (68, 2):
    the first key's |reference| of each FAP for negative and positive values (0 where the FAP
    has no key that way, so that it drives nothing).
    """

    masks: np.ndarray
    fap_region: np.ndarray
    scale: np.ndarray


def region_of_fap(number: int) -> int:
    if number in EYELID_FAPS:
        return 1
    group = fapstream.FAPS[number].group
    for index, (_, groups, _) in enumerate(REGIONS):
        if group in groups:
            return index
    return -1


def region_tables(
    model: AnimatableFaceModel, part_slices: dict[str, slice], n_vertices: int
) -> RegionTables:
    """The regions of ``model``'s skin and the scales of its FAPs (see the module docstring)."""
    fap_region = np.full(fapstream.NUM_FAPS, -1, np.int64)
    scale = np.zeros((fapstream.NUM_FAPS, 2))
    for number in range(FIRST_LOW_LEVEL_FAP, fapstream.NUM_FAPS + 1):
        fap_region[number - 1] = region_of_fap(number)
        keys = model.fap_targets.get(number, [])
        below = [-k.reference for k in keys if k.reference < 0]
        above = [k.reference for k in keys if k.reference > 0]
        scale[number - 1] = (min(below, default=0.0), min(above, default=0.0))
    masks = np.zeros((len(REGIONS), n_vertices), np.float32)
    masks[LOWER_FACE] = 1.0  # parts other than the skin: high-level targets do not move them
    skin = model.skin
    rows = part_slices[skin.name]
    points = {
        name: index
        for name, (part, index) in model.fdps.items()
        if part == skin.name and int(name.split(".")[0]) in _all_point_groups()
    }
    if points:
        masks[:, rows] = _skin_masks(model, points)
    return RegionTables(masks, fap_region, scale)


def _all_point_groups() -> set[int]:
    return {g for _, _, groups in REGIONS for g in groups}


def _skin_masks(model: AnimatableFaceModel, points: dict[str, int]) -> np.ndarray:
    """(G, V_skin): each vertex in the region of its nearest feature point, then smoothed over
    the surface so that regions blend over a few rings."""
    skin = model.skin
    welded = skin.welded
    x = welded.vertices.astype(np.float64)
    names = list(points)
    where = x[welded.representative[[points[n] for n in names]]]
    group_region = {g: r for r, (_, _, groups) in enumerate(REGIONS) for g in groups}
    region = np.array([group_region[int(n.split(".")[0])] for n in names])
    nearest = np.argmin(((x[:, None, :] - where[None]) ** 2).sum(axis=2), axis=1)
    masks = np.zeros((len(REGIONS), len(x)))
    masks[region[nearest], np.arange(len(x))] = 1.0
    neighbours = _adjacency(welded.triangles, len(x))
    degree = np.asarray(neighbours.sum(axis=1)).ravel() + 1.0
    for _ in range(SMOOTHING_ROUNDS):
        masks = (masks + (neighbours @ masks.T).T) / degree
    masks /= np.maximum(masks.sum(axis=0, keepdims=True), 1e-12)
    return masks[:, welded.representative].astype(np.float32)


def _adjacency(triangles: np.ndarray, n: int):
    from scipy.sparse import coo_matrix

    t = np.asarray(triangles, np.int64)
    rows = np.concatenate([t[:, 0], t[:, 1], t[:, 2], t[:, 1], t[:, 2], t[:, 0]])
    cols = np.concatenate([t[:, 1], t[:, 2], t[:, 0], t[:, 0], t[:, 1], t[:, 2]])
    graph = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n)).tocsr()
    graph.data[:] = 1.0
    return graph
