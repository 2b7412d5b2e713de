"""Each FAP moves its own feature point: the key weights of a frame whose FAPs drag each other.

A FAP's value is, by the standard's definition, a displacement of one feature point. A key built
by the physics moves the tissue around that point too, and with it the neighbouring feature
points: the key of FAP 4 (the inner upper lip's middle) lifts the outer lip (FAP 51's point) and
the lip's sides (FAPs 8, 9) almost as far. Streams drive such FAPs together (Xface raises all six
points of an upper lip at once), and adding their keys moved each point by the sum of all the
drags, three to six times what the stream said: lips stretched to tearing, the philtrum crushed.

So the player chooses the weights of a frame's keys to move each driven feature point along its
FAP's direction by what its FAP says. With C the coupling of the model's keys (how far the first
key of FAP k moves FAP n's point along n's direction, per unit of k, over one unit of n; 1 on the
diagonal), a frame's values v become the effective values u that minimise

    sum_n a_n ((C u)_n - v_n)^2 + sum_n l_n (u_n - v_n)^2,   u_n between 0 and 1.5 v_n

(and within n's last key, past which its key holds),

where a_n = min(|v_n| / (0.1 x the first key of n), 1) says whether the stream drives n (a FAP
that fades in fades in its constraint, so nothing jumps) and l_n = 0.1 + 100 (1 - a_n) keeps undriven
FAPs at their values. A FAP alone plays its own key exactly (u = v); FAPs whose keys do not
overlap are left as they are. The bounds keep every key on the side of its FAP's value: the
player never turns a FAP against its stream. The key curves then give the weights of u.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

import fapstream
from afm.model import AnimatableFaceModel

#: Couplings below this are left out (so that FAPs far apart stay independent).
SMALLEST_COUPLING = 0.05
#: A FAP's constraint fades in as its value grows to this share of its first key's reference.
FADE_IN = 0.1
#: How far the player may follow the stream (l_n for a driven FAP), and hold an undriven one.
FOLLOW = 0.1
HOLD = 100.0
#: An effective value stays between 0 and this many times the FAP's value.
CAP = 1.5


@dataclass(frozen=True)
class Coupling:
    """The model's couplings: ``columns`` (N,) the FAP columns with keys, ``positive`` and
    ``negative`` (N, N) the coupling through each FAP's first key of that sign (column k for
    the key of FAP k), ``first`` and ``last`` (N, 2) the |reference| of its first and last key
    for negative and positive values (0 where there is none)."""

    columns: np.ndarray
    positive: np.ndarray
    negative: np.ndarray
    first: np.ndarray
    last: np.ndarray

    def arrays(self) -> tuple:
        return self.columns, self.positive, self.negative, self.first, self.last


def coupling(model: AnimatableFaceModel) -> Coupling:
    """The coupling of ``model``'s keys at its feature points (see the module docstring)."""
    numbers = sorted(model.fap_targets)
    n = len(numbers)
    points = []
    for number in numbers:
        fap = fapstream.FAPS[number]
        part, vertex = model.fdps.get(fap.feature_point, (None, -1))
        if fap.direction is None:  # a rotation (eyeballs, head) or a dilation: no point to meet
            part = None
        direction = np.zeros(3) if fap.direction is None else np.asarray(fap.direction, float)
        points.append((part, vertex, direction))
    tables = {1: np.zeros((n, n)), -1: np.zeros((n, n))}
    first = np.zeros((n, 2))
    last = np.zeros((n, 2))
    for k, number in enumerate(numbers):
        for sign, column in ((-1, 0), (1, 1)):
            keys = [key for key in model.fap_targets[number] if np.sign(key.reference) == sign]
            if not keys:
                continue
            key = min(keys, key=lambda key: abs(key.reference))
            first[k, column] = abs(key.reference)
            last[k, column] = max(abs(key.reference) for key in keys)
            for row, (part, vertex, direction) in enumerate(points):
                if part is None or part not in key.displacements:
                    continue
                moved = key.displacements[part]
                where = np.flatnonzero(moved.indices == vertex)
                if not len(where):
                    continue
                unit = model.fapu.unit(numbers[row])
                along = float(moved.deltas[where[0]].astype(np.float64) @ direction)
                tables[sign][row, k] = along / key.reference / unit
    for table in tables.values():
        table[np.abs(table) < SMALLEST_COUPLING] = 0.0
    columns = np.array([number - 1 for number in numbers], np.int64)
    return Coupling(columns, tables[1], tables[-1], first, last)


@numba.njit(cache=True, nogil=True)
def effective_values(values, columns, positive, negative, first, last, out) -> None:
    """Write into ``out`` (68,) the frame's ``values`` (68,) with its keyed FAPs replaced by
    their effective values (module docstring): a least-squares fit with bounds, by an active set
    (solve for the free values, fix those past a bound at it, solve again).

    Only the driven FAPs take part: an undriven one (value 0) has no constraint (a_n = 0) and
    its bounds pin it at 0, so a frame costs the cube of the FAPs it drives, not of the keys."""
    out[:] = values
    driven = np.flatnonzero(values[columns] != 0.0)
    n = driven.shape[0]
    if n < 2:
        return  # a FAP alone plays its own key
    v = np.empty(n)
    c = np.empty((n, n))
    alpha = np.empty(n)
    follow = np.empty(n)
    low = np.empty(n)
    high = np.empty(n)
    for a in range(n):
        k = driven[a]
        v[a] = values[columns[k]]
        table = positive if v[a] >= 0.0 else negative
        for b in range(n):
            c[b, a] = table[driven[b], k]
        reference = first[k, 1] if v[a] >= 0.0 else first[k, 0]
        alpha[a] = min(abs(v[a]) / (FADE_IN * reference), 1.0) if reference > 0.0 else 0.0
        follow[a] = FOLLOW + (1.0 - alpha[a]) * HOLD
        # past its last key a FAP's key holds: more of it would change nothing
        low[a] = max(min(0.0, CAP * v[a]), -last[k, 0])
        high[a] = min(max(0.0, CAP * v[a]), last[k, 1])
    h = np.zeros((n, n))
    g = np.zeros(n)
    for m in range(n):
        if alpha[m] == 0.0:
            continue
        for i in range(n):
            weighted = c[m, i] * alpha[m]
            if weighted == 0.0:
                continue
            g[i] += weighted * v[m]
            for j in range(n):
                h[i, j] += weighted * c[m, j]
    for i in range(n):
        h[i, i] += follow[i]
        g[i] += follow[i] * v[i]
    u = np.zeros(n)
    free = np.empty(n, np.bool_)
    for i in range(n):
        free[i] = low[i] < high[i]
        if not free[i]:
            u[i] = low[i]
            continue
        # a FAP whose key couples with no other driven one is a problem of its own: solved
        # here, it stays out of the dense solve (most of a frame's FAPs, on most models)
        alone = True
        for j in range(n):
            if j != i and h[i, j] != 0.0:
                alone = False
                break
        if alone:
            u[i] = min(max(g[i] / h[i, i], low[i]), high[i])
            free[i] = False
    for _ in range(n + 1):
        index = np.flatnonzero(free)
        if index.shape[0] == 0:
            break
        system = np.empty((index.shape[0], index.shape[0]))
        rhs = np.empty(index.shape[0])
        for a in range(index.shape[0]):
            i = index[a]
            rhs[a] = g[i]
            for j in range(n):
                if not free[j]:
                    rhs[a] -= h[i, j] * u[j]
            for b in range(index.shape[0]):
                system[a, b] = h[i, index[b]]
        solution = np.linalg.solve(system, rhs)
        clipped = False
        for a in range(index.shape[0]):
            i = index[a]
            u[i] = solution[a]
            if u[i] < low[i] - 1e-9 or u[i] > high[i] + 1e-9:
                u[i] = min(max(u[i], low[i]), high[i])
                free[i] = False
                clipped = True
        if not clipped:
            break
    for a in range(n):
        out[columns[driven[a]]] = u[a]
