"""The lattice's forces, energy and stiffness blocks, compiled: one pass over the elements.

Each step of the solver needs the springs' and tetrahedra's forces and the system matrix built
from their 3x3 stiffness blocks. In numpy that meant (S, 3, 3) and (T, 4, 4, 3, 3) arrays of
blocks, then a sparse product to sum them into the matrix: a third of a solve's time on a small
dynamic set went into building and moving those arrays. Here each element adds its blocks
straight into the BSR data of the system matrix, at slots the `solver.DynamicSystem` works out
once per dynamic set (-1 where a node is outside the set). Two matrices are filled: the exact
stiffness and the definite one the preconditioner factorises (without a compressed spring's
negative sideways stiffness); pass empty (0, 9) arrays to get the forces and energy alone.

A spring's slots are (a a, b b, a b, b a) for its nodes a and b: +K on both diagonals, -K off
them. A tetrahedron's are the 16 (i, j) pairs of its nodes, i * 4 + j.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True, inline="always")
def _add_pair_block(data, slots, block) -> None:
    """+block at a pair's diagonal slots, -block at its off-diagonal ones."""
    for q in range(4):
        target = slots[q]
        if target >= 0:
            sign = 1.0 if q < 2 else -1.0
            for k in range(9):
                data[target, k] += sign * block[k]


@njit(cache=True, nogil=True)
def spring_terms(
    x: np.ndarray,
    pairs: np.ndarray,
    rest: np.ndarray,
    stiffness: np.ndarray,
    threshold: float,
    ratio: float,
    slots: np.ndarray,
    forces: np.ndarray,
    exact: np.ndarray,
    definite: np.ndarray,
) -> float:
    """Biphasic springs: adds their forces into ``forces`` (N, 3) and their blocks into the BSR
    data ``exact`` and ``definite`` (B, 9); returns their elastic energy.

    Force along a spring: k * strain below the strain threshold, and k * ratio past it (paper
    Fig. 2a); compression is linear. The energy is rest length x the integral of that force over
    strain.
    """
    energy = 0.0
    blocks = exact.shape[0] > 0
    u = np.empty(3)
    block = np.empty(9)
    firm = np.empty(9)
    for s in range(pairs.shape[0]):
        a, b = pairs[s, 0], pairs[s, 1]
        length = 0.0
        for i in range(3):
            u[i] = x[a, i] - x[b, i]
            length += u[i] * u[i]
        length = np.sqrt(length)
        inverse = 1.0 / max(length, 1e-12)
        for i in range(3):
            u[i] *= inverse
        k, r = stiffness[s], rest[s]
        strain = (length - r) / r
        below = min(strain, threshold)
        beyond = max(strain - threshold, 0.0)
        tension = k * (below + ratio * beyond)
        energy += k * r * (0.5 * below * below + threshold * beyond + 0.5 * ratio * beyond * beyond)
        for i in range(3):
            forces[a, i] -= tension * u[i]
            forces[b, i] += tension * u[i]
        if not blocks:
            continue
        slope = (k * ratio if strain > threshold else k) / r
        geometric = tension * inverse
        # A compressed spring's sideways stiffness is negative (it would buckle): the exact
        # block has it, the definite one (for factorisations) leaves it out.
        softening = min(geometric, 0.0)
        for i in range(3):
            for j in range(3):
                outer = u[i] * u[j]
                eye = 1.0 if i == j else 0.0
                value = (slope - geometric) * outer + geometric * eye
                block[3 * i + j] = value
                firm[3 * i + j] = value - softening * (eye - outer)
        _add_pair_block(exact, slots[s], block)
        _add_pair_block(definite, slots[s], firm)
    return energy


@njit(cache=True, nogil=True)
def tetrahedron_terms(
    x: np.ndarray,
    nodes: np.ndarray,
    rest: np.ndarray,
    modulus: np.ndarray,
    slots: np.ndarray,
    forces: np.ndarray,
    exact: np.ndarray,
    definite: np.ndarray,
) -> float:
    """The volume penalty 1/2 k (V - V0)^2 / |V0| of each tetrahedron: adds its forces and its
    Gauss-Newton blocks (k / |V0| g_i g_j^T, g_i = dV/dx_i; definite, so the same in both
    matrices); returns its energy."""
    energy = 0.0
    blocks = exact.shape[0] > 0
    g = np.empty((4, 3))
    e = np.empty((3, 3))
    for t in range(nodes.shape[0]):
        for m in range(3):
            for i in range(3):
                e[m, i] = x[nodes[t, m + 1], i] - x[nodes[t, 0], i]
        # g_1 = e2 x e3 / 6, g_2 = e3 x e1 / 6, g_3 = e1 x e2 / 6, g_0 = -(g_1 + g_2 + g_3)
        for m in range(3):
            p, q = e[(m + 1) % 3], e[(m + 2) % 3]
            g[m + 1, 0] = (p[1] * q[2] - p[2] * q[1]) / 6.0
            g[m + 1, 1] = (p[2] * q[0] - p[0] * q[2]) / 6.0
            g[m + 1, 2] = (p[0] * q[1] - p[1] * q[0]) / 6.0
        for i in range(3):
            g[0, i] = -(g[1, i] + g[2, i] + g[3, i])
        volume = e[0, 0] * g[1, 0] + e[0, 1] * g[1, 1] + e[0, 2] * g[1, 2]
        scale = modulus[t] / abs(rest[t])
        change = volume - rest[t]
        energy += 0.5 * scale * change * change
        for m in range(4):
            for i in range(3):
                forces[nodes[t, m], i] -= scale * change * g[m, i]
        if not blocks:
            continue
        for m in range(4):
            for n in range(4):
                target = slots[t, 4 * m + n]
                if target < 0:
                    continue
                for i in range(3):
                    for j in range(3):
                        value = scale * g[m, i] * g[n, j]
                        exact[target, 3 * i + j] += value
                        definite[target, 3 * i + j] += value
    return energy


@njit(cache=True, nogil=True)
def add_pair_blocks(
    slots: np.ndarray, blocks: np.ndarray, exact: np.ndarray, definite: np.ndarray
) -> None:
    """Adds (P, 3, 3) definite pair blocks (the lip contact's) into both matrices' data."""
    flat = blocks.reshape(blocks.shape[0], 9)
    for p in range(flat.shape[0]):
        _add_pair_block(exact, slots[p], flat[p])
        _add_pair_block(definite, slots[p], flat[p])
