"""From FAP values to vertex positions: morph-target blending, rigid parts and head rotation.

`Rig(model)` turns a model into arrays once, so that a frame is one matrix-vector product
and a batch of frames one matrix-matrix product; the little work around the product (weights,
regions, jaw, contact, rigid parts, head rotation) is compiled (`player.kernels`). A frame is
a weighted sum of the model's simulated targets; the jaw, the contact correction, the rigid
parts and the head rotation then act on that sum, in this order (docs/player.md, "How a frame is
composed", says why):

    positions = neutral + sum_k w_k D_k                 (low-level keys)
                + fade(region) * sum_t w_t D_t          (visemes and expressions, `regions`)
    the jaw: the parts on it turn and slide by sum_k w_k jaw_k over every target
    contact: lips that cross are parted, skin is pushed out of teeth and eyes (`contact`)
    each rigid part: its channels, in the model's order (rotate about a pivot / translate)
    every part: head rotation about the head pivot, p' = pivot + Ry(yaw) Rx(pitch) Rz(roll) (p - pivot)

Weights of low-level keys: each FAP's keys and 0 form a sorted list of nodes; the displacement is
the piecewise-linear curve through (0, 0) and (reference_i, D_i), held at the outermost key past
it: the player never goes beyond what was simulated. A direction with no key of its own does not
move (a model that cannot perform a FAP that way is not made to). The values the curves read are
the frame's own after `player.decouple` (each FAP moves its own feature point; a FAP alone keeps
its value). With one key this is the paper's rule, weight = value / reference, up to the
reference. Viseme weights: blend/63 for select1 and 1 - blend/63 for select2; expression weights:
intensity/63 for each of the two selects (select 0 is the neutral face and adds nothing). Where a
frame carries low-level FAPs too, they have priority in the region of the face they move
(`player.regions`).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

import fapstream
from afm.model import AnimatableFaceModel
from afm.transforms import head_rotation, rotation_matrices
from player import kernels
from player.contact import contact_tables
from player.decouple import coupling
from player.kernels import NUM_EXPRESSIONS, NUM_VISEMES
from player.regions import region_tables

__all__ = ["KeyCurves", "Rig", "head_rotation", "key_curves", "rotation_matrices"]


# Each key's curve has breakpoints from -2**32 to 2**32 (FAP values are 32-bit integers), so that
# holding past the outermost key is plain interpolation between its own breakpoints.
_REACH = 2.0**32


@dataclass(frozen=True)
class KeyCurves:
    """The weight curves of all low-level keys, as one piecewise-linear table.

    A key's weight is a hat over its neighbouring nodes (the FAP's other keys and 0): 0 at the
    neighbours, 1 at its own reference. Past the outermost node the curve holds: the outermost
    key keeps weight 1, every other key 0. On the side of 0 where a FAP has no key, every weight
    is 0.
    """

    column: np.ndarray  # (K,) FAP column of each key
    first: np.ndarray  # (K + 1,) key k's breakpoints are xp[first[k]:first[k + 1]]
    xp: np.ndarray  # breakpoints, increasing within each key
    fp: np.ndarray  # weights at the breakpoints


def _hat(nodes: list[float], j: int) -> list[tuple[float, float]]:
    """Breakpoints (x, weight) of the key at ``nodes[j]``, reaching from -_REACH to _REACH."""
    points = [(nodes[j], 1.0)]
    if j > 0:
        points.insert(0, (nodes[j - 1], 0.0))
    if j + 1 < len(nodes):
        points.append((nodes[j + 1], 0.0))
    left = 1.0 if j == 0 else 0.0
    right = 1.0 if j == len(nodes) - 1 else 0.0
    return [(-_REACH, left), *points, (_REACH, right)]


def key_curves(model: AnimatableFaceModel) -> tuple[KeyCurves, list[tuple[int, float]]]:
    """The weight curves of every low-level key, and (FAP, reference) naming each key in order."""
    columns, first, xs, ys, names = [], [0], [], [], []
    for number in sorted(model.fap_targets):
        refs = sorted(k.reference for k in model.fap_targets[number])
        nodes = sorted([0.0, *refs])
        for r in refs:
            for x, y in _hat(nodes, nodes.index(r)):
                xs.append(x)
                ys.append(y)
            columns.append(number - 1)
            first.append(len(xs))
            names.append((number, r))
    curves = KeyCurves(
        column=np.array(columns, dtype=np.int64),
        first=np.array(first, dtype=np.int64),
        xp=np.array(xs, dtype=np.float64),
        fp=np.array(ys, dtype=np.float64),
    )
    return curves, names


class Rig:
    """A model compiled for playback: everything a frame needs, as arrays.

    ``part_slices`` gives each part's rows in the stacked (V, 3) positions (parts in model order).
    Inside, morph rows are coordinate-major (3V: the x of every vertex, then the y's, then the
    z's), so that the posing kernel reads each coordinate as one contiguous run. ``key_names``
    names the low-level keys, (FAP, reference), in the order of `weights`' first columns.
    """

    def __init__(self, model: AnimatableFaceModel, *, contact: bool = True) -> None:
        self.model = model
        self.part_names = list(model.parts)
        offsets = np.cumsum([0] + [len(p) for p in model.parts.values()])
        self.part_slices = {
            name: slice(int(offsets[i]), int(offsets[i + 1]))
            for i, name in enumerate(self.part_names)
        }
        self.n_vertices = n = int(offsets[-1])
        self.neutral = np.concatenate([p.vertices for p in model.parts.values()]).astype(np.float32)
        self.curves, self.key_names = key_curves(model)
        targets = [k for number in sorted(model.fap_targets) for k in model.fap_targets[number]]
        high = [model.visemes.get(v) for v in range(1, NUM_VISEMES + 1)]
        high += [model.expressions.get(e) for e in range(1, NUM_EXPRESSIONS + 1)]
        present = np.array([t is not None for t in high])
        # Where visemes 1..14 then expressions 1..6 sit among the weights (-1: not in the model).
        high_level_row = np.where(present, len(targets) + np.cumsum(present), -1).astype(np.int64)
        rows = targets + [t for t in high if t is not None]
        # One dense float32 row per target (3V columns, coordinate-major): the neutral face first
        # (its weight is always 1), the low-level keys, then visemes and expressions. Dense beats
        # sparse here: a face's targets overlap, and BLAS does a batch of frames on every core.
        # The visemes and expressions come after the product (`_first_high`): they fade where
        # low-level FAPs drive their region, and one frame has at most 4 of them at work.
        self._rows = np.zeros((len(rows) + 1, 3 * n), np.float32)
        self._rows[0] = self.neutral.T.reshape(-1)
        self.basis = self._rows[1:]  # the targets alone (a view)
        self._first_high = len(targets) + 1
        self._low_rows = self._rows[: self._first_high]
        self._high_rows = self._rows[self._first_high :]
        for r, target in enumerate(rows):
            view = self.basis[r].reshape(3, n)
            for part, displacement in target.displacements.items():
                columns = self.part_slices[part].start + displacement.indices
                view[:, columns] += displacement.deltas.T
        # Each row's jaw (the neutral face's none): what the jaw-riding parts do at its weight.
        self._jaw_rows = np.zeros((len(self._rows), 3))
        self._jaw_rows[1:] = [t.jaw for t in rows] if rows else np.zeros((0, 3))
        self._scratch = threading.local()
        c = self.curves
        self.coupling = coupling(model)
        self._weight_tables = (
            c.column,
            c.first,
            c.xp,
            c.fp,
            high_level_row,
            self.coupling.arrays(),
        )
        # The tables of `kernels.pose`: parts' rows, rigid channels, head pivot, jaw, regions,
        # contact.
        part_rows = np.array([[sl.start, sl.stop] for sl in self.part_slices.values()], np.int64)
        part_number = {name: i for i, name in enumerate(self.part_names)}
        channel_index = np.array(
            [[c.fap - 1, part_number[c.part], c.kind == "rotate"] for c in model.rigid], np.int64
        ).reshape(-1, 3)
        channel_float = np.array(
            [[*c.axis, *c.pivot, c.per_unit] for c in model.rigid], np.float64
        ).reshape(-1, 7)
        self.head_pivot = model.head_pivot
        turns = self.head_pivot is not None
        pivot = np.asarray(self.head_pivot, np.float64) if turns else np.zeros(3)
        head = np.array([*pivot, float(turns), fapstream.ANGLE_UNIT])
        joint = model.jaw
        jaw = np.zeros(12)
        jaw_parts = np.zeros(len(self.part_names), np.bool_)
        if joint is not None:
            jaw[:] = [*joint.pivot, *joint.axis, *joint.forward, *joint.sideways]
            jaw_parts[[part_number[p] for p in joint.parts]] = True
        self.regions = regions = region_tables(model, self.part_slices, n)
        self.contact = contact_tables(model, self.part_slices, enabled=contact)
        self._pose_tables = (
            self._jaw_rows,
            part_rows,
            channel_index,
            channel_float,
            head,
            jaw,
            jaw_parts,
            regions.masks,
            regions.fap_region,
            regions.scale,
            self.contact.arrays(),
        )
        self._no_high = np.zeros((0, 3 * n), np.float32)

    def weights(self, values: np.ndarray, viseme: np.ndarray, expression: np.ndarray) -> np.ndarray:
        """(N, targets) float32 weights for N frames of held FAP values (N, 68) and records (N, 4),
        (N, 6)."""
        return self._weights(*_frames(values, viseme, expression))[:, 1:]

    def _weights(
        self,
        values: np.ndarray,
        viseme: np.ndarray,
        expression: np.ndarray,
        out: np.ndarray | None = None,
    ) -> np.ndarray:
        """(N, rows) float32 weights of every morph row, the neutral face's 1 first (into ``out``
        when given)."""
        if out is None:
            out = np.empty((len(values), len(self._rows)), np.float32)
        try:
            kernels.frame_weights(values, viseme, expression, *self._weight_tables, out)
        except ValueError as error:
            shapes = f"{values.shape}, {viseme.shape}, {expression.shape}"
            raise ValueError(f"{error}; got {shapes}") from None
        return out

    def positions(
        self, values: np.ndarray, viseme: np.ndarray, expression: np.ndarray
    ) -> np.ndarray:
        """(V, 3) float32 positions of all parts for one frame of held values (68,), (4,), (6,).

        One frame is hot: its weights and its pose are compiled kernels around the product (the
        neutral face is a row of weight 1), with this thread's kept rows for both, and the
        kernels check the shapes.
        """
        values = np.ascontiguousarray(values, np.float64)
        viseme = np.ascontiguousarray(viseme, np.int64)
        expression = np.ascontiguousarray(expression, np.int64)
        weights, weights_low, flat = self._frame_rows()
        self._weights(values, viseme, expression, weights)
        # (np.dot with out= costs 2.5 us more than matmul here)
        np.matmul(weights_low, self._low_rows, out=flat)
        out = np.empty((self.n_vertices, 3), np.float32)
        kernels.pose(
            flat,
            self._no_high,
            values,
            weights,
            self._rows,
            self._first_high,
            *self._pose_tables,
            out,
        )
        return out

    def batch(self, values: np.ndarray, viseme: np.ndarray, expression: np.ndarray) -> np.ndarray:
        """(N, V, 3) float32 positions for N frames: one matrix product for the morphs."""
        values, viseme, expression = _frames(values, viseme, expression)
        weights = self._weights(values, viseme, expression)
        flat = weights[:, : self._first_high] @ self._low_rows
        high_weights = weights[:, self._first_high :]
        # a stream without visemes and expressions skips their product
        high = high_weights @ self._high_rows if high_weights.any() else self._no_high
        out = np.empty((len(values), self.n_vertices, 3), np.float32)
        kernels.pose(
            flat, high, values, weights, self._rows, self._first_high, *self._pose_tables, out
        )
        return out

    def _frame_rows(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """This thread's (1, targets + 1) weights, their low-level part (a view) and (1, 3V)
        product rows, float32, kept between frames (each host thread has its own)."""
        rows = getattr(self._scratch, "rows", None)
        if rows is None:
            weights = np.empty((1, len(self._rows)), np.float32)
            flat = np.empty((1, 3 * self.n_vertices), np.float32)
            rows = self._scratch.rows = (weights, weights[:, : self._first_high], flat)
        return rows


def _frames(values, viseme, expression) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """N frames as the kernels take them: (N, 68) float64, (N, 4) and (N, 6) int64 (the kernel
    checks the widths and that N agrees)."""
    arrays = (
        np.ascontiguousarray(values, np.float64),
        np.ascontiguousarray(viseme, np.int64),
        np.ascontiguousarray(expression, np.int64),
    )
    if any(a.ndim != 2 for a in arrays):
        shapes = ", ".join(str(a.shape) for a in arrays)
        raise ValueError(f"frames: expected (N, 68), (N, 4), (N, 6) arrays, got {shapes}")
    return arrays
