"""From FAP values to vertex positions: morph-target blending, rigid parts and head rotation.

`Rig.compile(model)` turns a model into arrays once, so that a frame is one matrix-vector product
and a batch of frames one matrix-matrix product. A frame is composed as the DESIGN says:

    positions = neutral + sum_k w_k * D_k               (low-level keys, visemes, expressions)
    each rigid part: its channels, in the model's order (rotate about a pivot / translate)
    every part: head rotation about the head pivot, p' = pivot + Ry(yaw) Rx(pitch) Rz(roll) (p - pivot)

High- and low-level FAPs add up (the standard leaves their mixing open; adding lets a viseme
stream carry blinks and head motion on top, and a low-level FAP that refines a viseme simply adds
its displacement).

Weights of low-level keys: each FAP's keys and 0 form a sorted list of nodes; the displacement is
the piecewise-linear curve through (0, 0) and (reference_i, D_i), continued linearly past the
outermost keys. With one key this is the paper's rule, weight = value / reference, for values of
either sign. Viseme weights: blend/63 for select1 and 1 - blend/63 for select2; expression
weights: intensity/63 for each of the two selects (select 0 is the neutral face and adds nothing).
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import numpy as np

import fapstream
from afm.model import AnimatableFaceModel
from afm.transforms import head_rotation, rotation_matrices

NUM_VISEMES = 14
NUM_EXPRESSIONS = 6


# Each key's weight curve lives on its own stretch of one long axis, so that the weights of every
# key come out of one `np.interp` call. FAP values are 32-bit integers, so a half-width of 2**32
# holds any value, and stretches 2**34 apart never overlap.
_REACH = 2.0**32
_STRETCH = 2.0**34


@dataclass(frozen=True)
class KeyCurves:
    """The weight curves of all low-level keys, as one piecewise-linear table.

    A key's weight is a hat over its neighbouring nodes (the FAP's other keys and 0): 0 at the
    neighbours, 1 at its own reference. Past the outermost node the curve continues its last
    segment, so there the keys at both ends of that segment keep their slopes (one above 1, the
    other below 0). When the outermost node is 0, that is the paper's value / reference for the
    sign that has no keys of its own.
    """

    column: np.ndarray  # (K,) FAP column of each key
    offset: np.ndarray  # (K,) where each key's stretch starts on the long axis
    xp: np.ndarray  # breakpoints of all keys, increasing
    fp: np.ndarray  # weights at the breakpoints

    def weights(self, values: np.ndarray) -> np.ndarray:
        """(..., K) weights from (..., 68) FAP values (held)."""
        v = values[..., self.column].astype(np.float64)
        return np.interp(v + self.offset, self.xp, self.fp)


def _hat(nodes: list[float], j: int) -> list[tuple[float, float]]:
    """Breakpoints (x, weight) of the key at ``nodes[j]``, reaching from -_REACH to _REACH."""
    points = [(nodes[j], 1.0)]
    if j > 0:
        points.insert(0, (nodes[j - 1], 0.0))
    if j + 1 < len(nodes):
        points.append((nodes[j + 1], 0.0))
    (x0, y0), (x1, y1) = points[0], points[1] if len(points) > 1 else points[0]
    left = y0 + (y1 - y0) * (-_REACH - x0) / (x1 - x0) if j <= 1 else 0.0
    (x0, y0), (x1, y1) = points[-2], points[-1]
    right = y1 + (y1 - y0) * (_REACH - x1) / (x1 - x0) if j >= len(nodes) - 2 else 0.0
    return [(-_REACH, left), *points, (_REACH, right)]


def key_curves(model: AnimatableFaceModel) -> tuple[KeyCurves, list[tuple[int, float]]]:
    """The weight curves of every low-level key, and (FAP, reference) naming each key in order."""
    columns, offsets, xs, ys, names = [], [], [], [], []
    for number in sorted(model.fap_targets):
        refs = sorted(k.reference for k in model.fap_targets[number])
        nodes = sorted([0.0, *refs])
        for r in refs:
            offset = len(names) * _STRETCH
            for x, y in _hat(nodes, nodes.index(r)):
                xs.append(x + offset)
                ys.append(y)
            columns.append(number - 1)
            offsets.append(offset)
            names.append((number, r))
    curves = KeyCurves(
        column=np.array(columns, dtype=np.int64),
        offset=np.array(offsets, dtype=np.float64),
        xp=np.array(xs, dtype=np.float64),
        fp=np.array(ys, dtype=np.float64),
    )
    return curves, names


def high_level_weights(viseme: np.ndarray, expression: np.ndarray) -> np.ndarray:
    """(..., 20) weights of visemes 1..14 then expressions 1..6 from held FAP 1 and FAP 2 records."""
    shape = viseme.shape[:-1]
    out = np.zeros((*shape, NUM_VISEMES + NUM_EXPRESSIONS))
    flat = out.reshape(-1, NUM_VISEMES + NUM_EXPRESSIONS)
    vis = viseme.reshape(-1, 4)
    expr = expression.reshape(-1, 6)
    rows = np.arange(len(flat))
    blend = vis[:, 2] / 63.0
    for select, weight in (
        (vis[:, 0].astype(np.int64), blend),
        (vis[:, 1].astype(np.int64), 1.0 - blend),
    ):
        used = select > 0
        np.add.at(flat, (rows[used], select[used] - 1), weight[used])
    for select, intensity in (
        (expr[:, 0].astype(np.int64), expr[:, 1]),
        (expr[:, 2].astype(np.int64), expr[:, 3]),
    ):
        used = select > 0
        np.add.at(flat, (rows[used], NUM_VISEMES + select[used] - 1), intensity[used] / 63.0)
    return out


@dataclass(frozen=True)
class RigidStep:
    """One rigid channel, resolved to vertex rows of the stacked positions."""

    column: int  # FAP column
    start: int
    stop: int
    rotate: bool
    axis: np.ndarray  # (3,)
    pivot: np.ndarray  # (3,)
    per_unit: float

    def affine(self, amount: float) -> np.ndarray:
        """(3, 4) float32 [R | t] of this channel for one frame's ``amount`` (radians or units)."""
        if self.rotate:
            return _affine(_axis_rotation(self.axis.tolist(), amount), self.pivot.tolist())
        x, y, z = (amount * self.axis).tolist()
        return np.array([[1, 0, 0, x], [0, 1, 0, y], [0, 0, 1, z]], np.float32)


class Rig:
    """A model compiled for playback: everything a frame needs, as arrays.

    ``part_slices`` gives each part's rows in the stacked (V, 3) positions (parts in model order).
    Inside, positions are coordinate-major (3, V): the x of every vertex, then the y's, then the
    z's. The morph product is the same either way, but rotating a (3, V) block is one efficient
    matrix product, where a (V, 3) block makes numpy loop over rows of three.
    """

    def __init__(self, model: AnimatableFaceModel) -> None:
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
        self.high_level_present = np.array([t is not None for t in high])
        # Where visemes 1..14 then expressions 1..6 sit among the weights (-1: not in the model).
        row = len(targets) - 1 + np.cumsum(self.high_level_present)
        self._high_level_row = np.where(self.high_level_present, row, -1).tolist()
        rows = targets + [t for t in high if t is not None]
        # One dense float32 row per target (3V columns, coordinate-major), and the neutral face as
        # one more row whose weight is always 1. Dense beats sparse here: a face's targets
        # overlap, and BLAS does a batch of frames on every core.
        self._rows = np.zeros((len(rows) + 1, 3 * n), np.float32)
        self._rows[-1] = self.neutral.T.reshape(-1)
        self.basis = self._rows[:-1]  # the targets alone (a view)
        for r, target in enumerate(rows):
            view = self.basis[r].reshape(3, n)
            for part, displacement in target.displacements.items():
                columns = self.part_slices[part].start + displacement.indices
                view[:, columns] += displacement.deltas.T
        self._scratch = threading.local()
        self.rigid = [
            RigidStep(
                column=c.fap - 1,
                start=self.part_slices[c.part].start,
                stop=self.part_slices[c.part].stop,
                rotate=c.kind == "rotate",
                axis=np.asarray(c.axis, np.float64),
                pivot=np.asarray(c.pivot, np.float64),
                per_unit=c.per_unit,
            )
            for c in model.rigid
        ]
        self.head_pivot = model.head_pivot
        if self.head_pivot is not None:
            self._head_pivot_list = np.asarray(self.head_pivot, np.float64).tolist()

    # -- weights ---------------------------------------------------------------------------------

    def weights(self, values: np.ndarray, viseme: np.ndarray, expression: np.ndarray) -> np.ndarray:
        """(..., targets) weights for held FAP values (..., 68) and records (..., 4), (..., 6)."""
        low = self.curves.weights(values)
        high = high_level_weights(viseme, expression)[..., self.high_level_present]
        return np.concatenate([low, high], axis=-1).astype(np.float32)

    # -- positions -------------------------------------------------------------------------------

    def positions(
        self, values: np.ndarray, viseme: np.ndarray, expression: np.ndarray
    ) -> np.ndarray:
        """(V, 3) float32 positions of all parts for one frame of held values.

        One frame is hot, so this avoids numpy's per-call overhead where it can: the morphs and
        the neutral face (a row of weight 1) go into rows 0-2 of a kept (4, V) block whose row 3
        is ones, rigid parts turn in place, and head rotation, its translation and the transpose
        to (V, 3) are one product with [R | t].
        """
        weights = self._frame_weights(values, viseme, expression)
        block = self._block()
        np.dot(weights, self._rows, out=block[:3].reshape(-1))
        for step in self.rigid:
            amount = float(values[step.column]) * step.per_unit
            if amount:
                part = block[:, step.start : step.stop]
                part[:3] = np.dot(step.affine(amount), part)
        return np.dot(block.T, self._head_affine(values).T)

    def _frame_weights(
        self, values: np.ndarray, viseme: np.ndarray, expression: np.ndarray
    ) -> np.ndarray:
        """One frame's weights, the neutral face's 1 last. The high-level records are a handful
        of numbers, done in plain floats: numpy's per-call cost would outweigh them."""
        k = len(self.key_names)
        weights = np.zeros(len(self._rows), np.float32)
        weights[:k] = np.interp(
            values[self.curves.column] + self.curves.offset, self.curves.xp, self.curves.fp
        )
        weights[-1] = 1.0
        row = self._high_level_row
        select1, select2, blend = viseme[:3].tolist()
        select_e1, intensity1, select_e2, intensity2 = expression[:4].tolist()
        for index, weight in (
            (select1, blend / 63.0),
            (select2, 1.0 - blend / 63.0),
            (select_e1 and NUM_VISEMES + select_e1, intensity1 / 63.0),
            (select_e2 and NUM_VISEMES + select_e2, intensity2 / 63.0),
        ):
            if index and row[int(index) - 1] >= 0:
                weights[row[int(index) - 1]] += weight
        return weights

    def _block(self) -> np.ndarray:
        """This thread's (4, V) float32 scratch block, row 3 ones (kept between frames)."""
        block = getattr(self._scratch, "block", None)
        if block is None:
            block = self._scratch.block = np.empty((4, self.n_vertices), np.float32)
            block[3] = 1.0
        return block

    def _head_affine(self, values: np.ndarray) -> np.ndarray:
        """(3, 4) float32 [R | t] of head rotation for one frame (identity without a pivot)."""
        pitch, yaw, roll = values[47:50].tolist()
        if self.head_pivot is None or not (pitch or yaw or roll):
            return _IDENTITY_AFFINE
        unit = fapstream.ANGLE_UNIT
        rows = _head_rotation_rows(pitch * unit, yaw * unit, roll * unit)
        return _affine(rows, self._head_pivot_list)

    def batch(self, values: np.ndarray, viseme: np.ndarray, expression: np.ndarray) -> np.ndarray:
        """(N, V, 3) float32 positions for N frames: one matrix product for the morphs."""
        weights = self.weights(values, viseme, expression)
        flat = weights @ self.basis
        flat += self._rows[-1]
        out = flat.reshape(len(values), 3, self.n_vertices)
        self._rigid(out, values)
        return np.ascontiguousarray(out.transpose(0, 2, 1))

    def _rigid(self, out: np.ndarray, values: np.ndarray) -> None:
        """Apply rigid channels and head rotation in place to (N, 3, V) positions."""
        for step in self.rigid:
            amount = values[:, step.column] * step.per_unit
            if not np.any(amount):
                continue
            block = out[:, :, step.start : step.stop]
            if step.rotate:
                _rotate_in_place(block, rotation_matrices(step.axis, amount), step.pivot)
            else:
                block += (amount[:, None] * step.axis[None, :]).astype(np.float32)[:, :, None]
        if self.head_pivot is None:
            return
        angles = values[:, 47:50] * fapstream.ANGLE_UNIT  # pitch, yaw, roll
        if np.any(angles):
            matrices = head_rotation(angles[:, 0], angles[:, 1], angles[:, 2])
            _rotate_in_place(out, matrices, self.head_pivot)


_IDENTITY_AFFINE = np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]], np.float32)


def _affine(rows: list[list[float]], pivot: list[float]) -> np.ndarray:
    """[R | pivot - R pivot] as (3, 4) float32, from R as nested lists (plain floats: one frame)."""
    return np.array(
        [
            [*row, p - (row[0] * pivot[0] + row[1] * pivot[1] + row[2] * pivot[2])]
            for row, p in zip(rows, pivot, strict=True)
        ],
        np.float32,
    )


def _axis_rotation(axis: list[float], angle: float) -> list[list[float]]:
    """Rotation by ``angle`` about the unit ``axis`` (Rodrigues), as nested lists of floats."""
    x, y, z = axis
    c, s = math.cos(angle), math.sin(angle)
    t = 1.0 - c
    return [
        [t * x * x + c, t * x * y - s * z, t * x * z + s * y],
        [t * x * y + s * z, t * y * y + c, t * y * z - s * x],
        [t * x * z - s * y, t * y * z + s * x, t * z * z + c],
    ]


def _head_rotation_rows(pitch: float, yaw: float, roll: float) -> list[list[float]]:
    """Ry(yaw) @ Rx(pitch) @ Rz(roll) written out, as nested lists of floats."""
    ct, st = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    cr, sr = math.cos(roll), math.sin(roll)
    return [
        [cy * cr + sy * st * sr, -cy * sr + sy * st * cr, sy * ct],
        [ct * sr, ct * cr, -st],
        [-sy * cr + cy * st * sr, sy * sr + cy * st * cr, cy * ct],
    ]


def _rotate_in_place(block: np.ndarray, matrices: np.ndarray, pivot: np.ndarray) -> None:
    """block[n] <- R_n @ block[n] + (pivot - R_n @ pivot), for (N, 3, V) float32 blocks."""
    shift = (pivot - matrices @ pivot).astype(np.float32)[:, :, None]
    block[:] = np.matmul(matrices.astype(np.float32), block)
    block += shift
