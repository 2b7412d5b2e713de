"""The small per-frame work of blending, compiled: key weights, and posing (rigid parts, head
rotation and the (3, V) -> (V, 3) transposition).

The morph product is numpy's (BLAS). Around it a frame has a few hundred numbers to work out and
one pass over the vertices; in numpy that is a dozen calls on tiny arrays, whose fixed cost was
twice the product's time at 2,000 vertices, and the transposition of coordinate-major blocks into
(V, 3) rows ran at a fraction of memory speed. numba compiles these loops (cached on disk after
the first run; ``nogil``, so host threads pose frames in parallel).

Every function takes N frames, so one frame and a batch share the same code. One frame's product
stops before the visemes and expressions (FAPs 1 and 2 put at most 4 of the 20 to work), and
`pose` adds those with a weight: a BLAS call over rows without weight costs more than that. Callers
pass the dtypes named below; indices inside come from tables `Rig` built, and selects outside their range
add nothing (the decoder has already rejected them in a stream).
"""

from __future__ import annotations

import numba
import numpy as np

import fapstream
from afm.transforms import axis_rotation, head_rotation_matrix
from fapstream.tables import MAX_BLEND, MAX_EXPRESSION, MAX_INTENSITY, MAX_VISEME
from player.contact import correct
from player.decouple import effective_values

_compiled = numba.njit(cache=True, nogil=True)
# The two loops over every vertex may fuse a multiply and an add (one rounding instead of two).
_compiled_loop = numba.njit(cache=True, nogil=True, fastmath={"contract"})

NUM_VISEMES = MAX_VISEME  # visemes 1..14 and expressions 1..6 (0: none)
NUM_EXPRESSIONS = MAX_EXPRESSION
# A frame's records: its 68 FAP values (FAP n at n - 1), the viseme's 4 fields and the
# expression's 6 (`fapstream.VISEME_FIELDS`, `fapstream.EXPRESSION_FIELDS`).
NUM_FAPS = fapstream.NUM_FAPS
VISEME_WIDTH = len(fapstream.VISEME_FIELDS)
EXPRESSION_WIDTH = len(fapstream.EXPRESSION_FIELDS)
# A viseme's blend and an expression's intensity are out of 63: weight = field / 63.
_BLEND_TOP = float(MAX_BLEND)
_INTENSITY_TOP = float(MAX_INTENSITY)


@_compiled
def frame_weights(
    values: np.ndarray,
    viseme: np.ndarray,
    expression: np.ndarray,
    column: np.ndarray,
    first: np.ndarray,
    xp: np.ndarray,
    fp: np.ndarray,
    high_row: np.ndarray,
    coupling: tuple,
    out: np.ndarray,
) -> None:
    """Fill ``out`` (N, rows) float32 with the weight of every morph row: the neutral face's 1,
    the low-level keys', then the visemes' and expressions'.

    values (N, 68) float64; viseme (N, 4) and expression (N, 6) int64 records (for one frame, 1-D
    arrays will do); column, first, xp, fp: `KeyCurves`; high_row (20,) int64: the row of visemes
    1..14 then expressions 1..6, -1 where the model has none; coupling: the arrays of
    `decouple.Coupling` (the keys' weights come from each frame's effective values).
    """
    n = out.shape[0]
    if (
        values.size != NUM_FAPS * n
        or viseme.size != VISEME_WIDTH * n
        or expression.size != EXPRESSION_WIDTH * n
    ):
        raise ValueError("frames: values, viseme and expression must be (N, 68), (N, 4), (N, 6)")
    if out.shape[1] < max(column.shape[0], high_row.max()) + 1:
        raise ValueError("frame_weights: out has too few columns")
    values = values.reshape(n, NUM_FAPS)
    viseme = viseme.reshape(n, VISEME_WIDTH)
    expression = expression.reshape(n, EXPRESSION_WIDTH)
    n_keys = column.shape[0]
    columns, positive, negative, first_keys, last_keys = coupling
    effective = np.empty(NUM_FAPS)
    for f in range(n):
        effective_values(values[f], columns, positive, negative, first_keys, last_keys, effective)
        for k in range(n_keys):
            out[f, 1 + k] = _interpolate(effective[column[k]], xp, fp, first[k], first[k + 1])
        out[f, 0] = 1.0
        out[f, 1 + n_keys :] = 0.0
        blend = viseme[f, 2] / _BLEND_TOP
        _add(out, f, high_row, viseme[f, 0], NUM_VISEMES, 0, blend)
        _add(out, f, high_row, viseme[f, 1], NUM_VISEMES, 0, 1.0 - blend)
        for select in (0, 2):  # the two expressions, each with its intensity after it
            weight = expression[f, select + 1] / _INTENSITY_TOP
            _add(out, f, high_row, expression[f, select], NUM_EXPRESSIONS, NUM_VISEMES, weight)


@_compiled
def _interpolate(x, xp, fp, start, stop) -> float:
    """The piecewise-linear curve through (xp, fp)[start:stop] at ``x``, held past its ends.
    A key has 3 to 5 breakpoints, so a linear search beats bisection."""
    j = start
    while j < stop - 2 and x > xp[j + 1]:
        j += 1
    t = min(max((x - xp[j]) / (xp[j + 1] - xp[j]), 0.0), 1.0)
    return fp[j] + t * (fp[j + 1] - fp[j])


@_compiled
def _add(out, f, high_row, select, count, first, weight) -> None:
    """Add ``weight`` to the row of high-level target ``select`` (1..count; 0 is neutral)."""
    if 1 <= select <= count:
        row = high_row[first + select - 1]
        if row >= 0:
            out[f, row] += weight


@_compiled
def pose(
    flat: np.ndarray,
    high: np.ndarray,
    values: np.ndarray,
    weights: np.ndarray,
    rows: np.ndarray,
    first_high: int,
    jaw_rows: np.ndarray,
    part_rows: np.ndarray,
    channel_index: np.ndarray,
    channel_float: np.ndarray,
    head: np.ndarray,
    jaw: np.ndarray,
    jaw_parts: np.ndarray,
    masks: np.ndarray,
    fap_region: np.ndarray,
    scale: np.ndarray,
    contact: tuple,
    out: np.ndarray,
) -> None:
    """Write (N, V, 3) float32 ``out`` from (N, 3V) float32 coordinate-major morphed positions.

    ``flat`` holds the neutral face and the low-level keys at their weights (N, R) ``weights``;
    the visemes and expressions (rows ``first_high`` onwards of (R, 3V) ``rows``) come from
    ``high`` (N, 3V), or, when ``high`` has no rows (one frame, or a batch without any), from
    their rows with a weight other than 0, and are faded region by region where low-level FAPs drive the region (`player.regions`:
    ``masks`` (G, V), ``fap_region`` (68,), ``scale`` (68, 2)). Then the jaw: its opening and
    slides are the weighted sum of the targets' ``jaw_rows`` (R, 3) (the high-level ones faded
    with the lower face), and ``jaw`` (12,) = pivot, axis, forward, sideways moves the parts
    flagged in ``jaw_parts`` (P,). part_rows (P, 2) int64: each part's first and end vertex.
    channel_index (C, 3) int64: FAP column, part, 1 to rotate / 0 to translate, in the model's
    order. channel_float (C, 7) float64: axis, pivot, amount per FAP unit. Then the contact
    correction (`player.contact`, ``contact`` its arrays) and head (5,) float64: pivot, 1 if the
    model turns its head, the radians of one angle unit. Each part's jaw, channels (in order)
    and the head rotation compose into one affine map, so every vertex is written once.
    """
    out = out.reshape(flat.shape[0], -1, 3)  # one frame may come as (V, 3)
    values = values.reshape(flat.shape[0], NUM_FAPS)
    n = out.shape[1]
    n_parts = part_rows.shape[0]
    activity = np.zeros(masks.shape[0])
    maps = np.empty((n_parts, 3, 4))
    for f in range(flat.shape[0]):
        any_high = False
        for r in range(first_high, rows.shape[0]):
            if weights[f, r] != 0.0:
                any_high = True
        fade = 1.0
        if any_high:
            _region_activity(values[f], fap_region, scale, activity)
            fade = 1.0 - activity[0]
            # where low-level FAPs drive every region fully, no high-level move is kept
            kept = False
            for g in range(activity.shape[0]):
                if activity[g] < 1.0:
                    kept = True
            if kept and high.shape[0] == 0:  # one frame: its few visemes and expressions
                scratch = np.zeros(flat.shape[1], np.float32)
                _add_rows(scratch, weights[f], rows, first_high)
                _add_faded(flat[f], scratch, masks, activity, n)
            elif kept:
                _add_faded(flat[f], high[f], masks, activity, n)
        amounts = np.zeros(3)
        for r in range(rows.shape[0]):
            w = weights[f, r]
            if w != 0.0:
                share = w * fade if r >= first_high else w
                for k in range(3):
                    amounts[k] += share * jaw_rows[r, k]
        head_map = _identity()
        pitch, yaw, roll = values[f, 47], values[f, 48], values[f, 49]
        if head[3] != 0.0 and (pitch != 0.0 or yaw != 0.0 or roll != 0.0):
            unit = head[4]
            turn = head_rotation_matrix(pitch * unit, yaw * unit, roll * unit)
            head_map = _about(turn, head[:3])
        jaw_map = _jaw_map(jaw, amounts)
        for p in range(n_parts):
            part_map = jaw_map if jaw_parts[p] else _identity()
            for c in range(channel_index.shape[0]):
                if channel_index[c, 1] != p:
                    continue
                amount = values[f, channel_index[c, 0]] * channel_float[c, 6]
                if amount != 0.0:
                    part_map = _then(
                        part_map, _channel_map(channel_index[c, 2], channel_float[c], amount)
                    )
            maps[p] = part_map
        correct(flat[f], n, maps, contact)
        for p in range(n_parts):
            _transform(
                flat[f], n, part_rows[p, 0], part_rows[p, 1], _then(maps[p], head_map), out[f]
            )


@_compiled
def _region_activity(values, fap_region, scale, activity) -> None:
    """Each region's low-level drive: its most driven FAP's value over the first key that way."""
    activity[:] = 0.0
    for j in range(NUM_FAPS):
        g = fap_region[j]
        v = values[j]
        if g < 0 or v == 0.0:
            continue
        s = scale[j, 1] if v > 0.0 else scale[j, 0]
        if s > 0.0:
            activity[g] = max(activity[g], min(abs(v) / s, 1.0))


@_compiled_loop
def _add_faded(flat, high, masks, activity, n) -> None:
    """flat += high, each vertex's share of the high-level move kept by the regions' activity."""
    quiet = True
    for g in range(activity.shape[0]):
        if activity[g] != 0.0:
            quiet = False
    if quiet:
        for j in range(flat.shape[0]):
            flat[j] += high[j]
        return
    for v in range(n):
        keep = 0.0
        for g in range(activity.shape[0]):
            keep += masks[g, v] * (1.0 - activity[g])
        keep32 = np.float32(keep)
        for k in range(3):
            flat[k * n + v] += keep32 * high[k * n + v]


@_compiled
def _jaw_map(jaw, amounts) -> np.ndarray:
    """(3, 4) affine map of the jaw: a turn by amounts[0] about the axis through the pivot, then
    a slide of amounts[1] forward and amounts[2] sideways."""
    m = _about(axis_rotation(jaw[3:6], amounts[0]), jaw[:3]) if amounts[0] != 0.0 else _identity()
    for i in range(3):
        m[i, 3] += amounts[1] * jaw[6 + i] + amounts[2] * jaw[9 + i]
    return m


@_compiled_loop
def _add_rows(flat, weights, rows, first) -> None:
    """flat += weights[r] rows[r] for the rows from ``first`` on whose weight is not 0, two rows
    a pass (a frame has up to 4: its two visemes and two expressions)."""
    pending = -1
    for r in range(first, rows.shape[0]):
        if weights[r] == 0.0:
            continue
        if pending < 0:
            pending = r
            continue
        a, b, wa, wb = rows[pending], rows[r], weights[pending], weights[r]
        for j in range(flat.shape[0]):
            flat[j] += wa * a[j] + wb * b[j]
        pending = -1
    if pending >= 0:
        a, wa = rows[pending], weights[pending]
        for j in range(flat.shape[0]):
            flat[j] += wa * a[j]


@_compiled
def _channel_map(rotate, row, amount) -> np.ndarray:
    """(3, 4) affine map of one rigid channel: a turn about its pivot, or a shift along its axis."""
    if rotate:
        return _about(axis_rotation(row[:3], amount), row[3:6])
    m = _identity()
    for i in range(3):
        m[i, 3] = amount * row[i]
    return m


@_compiled
def _identity() -> np.ndarray:
    m = np.zeros((3, 4))
    for i in range(3):
        m[i, i] = 1.0
    return m


@_compiled
def _about(turn, pivot) -> np.ndarray:
    """(3, 4) affine map of the (3, 3) rotation ``turn`` about ``pivot``: [R | pivot - R pivot]."""
    m = np.empty((3, 4))
    for i in range(3):
        m[i, 3] = pivot[i]
        for j in range(3):
            m[i, j] = turn[i, j]
            m[i, 3] -= turn[i, j] * pivot[j]
    return m


@_compiled
def _then(first, second) -> np.ndarray:
    """The (3, 4) affine map that applies ``first``, then ``second``."""
    m = np.empty((3, 4))
    for i in range(3):
        for j in range(4):
            m[i, j] = second[i, 3] if j == 3 else 0.0
            for k in range(3):
                m[i, j] += second[i, k] * first[k, j]
    return m


@_compiled_loop
def _transform(flat, n, start, stop, m, out) -> None:
    """out[v] = m (x_v, y_v, z_v, 1) for v in start..stop-1, reading coordinate-major ``flat``."""
    m = m.astype(np.float32)  # float32 arithmetic, as the product's
    m00, m01, m02, m03 = m[0, 0], m[0, 1], m[0, 2], m[0, 3]
    m10, m11, m12, m13 = m[1, 0], m[1, 1], m[1, 2], m[1, 3]
    m20, m21, m22, m23 = m[2, 0], m[2, 1], m[2, 2], m[2, 3]
    xs, ys, zs = flat[start:stop], flat[n + start : n + stop], flat[2 * n + start : 2 * n + stop]
    rows = out[start:stop].reshape(-1)
    for i in range(stop - start):
        x, y, z = xs[i], ys[i], zs[i]
        rows[3 * i] = m00 * x + m01 * y + m02 * z + m03
        rows[3 * i + 1] = m10 * x + m11 * y + m12 * z + m13
        rows[3 * i + 2] = m20 * x + m21 * y + m22 * z + m23
