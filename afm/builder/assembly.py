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
        _add_gauss_newton(nodes[t], slots[t], g, scale, change, blocks, forces, exact, definite)
    return energy


@njit(cache=True, nogil=True, inline="always")
def _dihedral(x, a, b, c, d, gradient) -> float:
    """The signed angle between the normals of triangles (a, b, c) and (b, a, d) about the edge
    a -> b, and its gradient (4, 3) with respect to a, b, c and d (written into ``gradient``).

    The opposite corners move along their triangles' normals, by 1 over their heights above the
    edge; the edge's ends take the opposite, shared in proportion to where the corners project
    onto the edge (so that a translation or a rotation of the four leaves the angle as it is).
    """
    e = np.empty(3)
    n1 = np.empty(3)
    n2 = np.empty(3)
    ac = np.empty(3)
    bd = np.empty(3)
    for i in range(3):
        e[i] = x[b, i] - x[a, i]
        ac[i] = x[c, i] - x[a, i]
        bd[i] = x[d, i] - x[b, i]
    # n1 = e x (c - a), n2 = (a - b) x (d - b) = -e x (d - b): both outward for a consistently
    # oriented surface
    n1[0] = e[1] * ac[2] - e[2] * ac[1]
    n1[1] = e[2] * ac[0] - e[0] * ac[2]
    n1[2] = e[0] * ac[1] - e[1] * ac[0]
    n2[0] = -(e[1] * bd[2] - e[2] * bd[1])
    n2[1] = -(e[2] * bd[0] - e[0] * bd[2])
    n2[2] = -(e[0] * bd[1] - e[1] * bd[0])
    length2 = e[0] * e[0] + e[1] * e[1] + e[2] * e[2]
    length = np.sqrt(length2)
    a1 = n1[0] * n1[0] + n1[1] * n1[1] + n1[2] * n1[2]  # (twice the area)^2
    a2 = n2[0] * n2[0] + n2[1] * n2[1] + n2[2] * n2[2]
    cross0 = n1[1] * n2[2] - n1[2] * n2[1]
    cross1 = n1[2] * n2[0] - n1[0] * n2[2]
    cross2 = n1[0] * n2[1] - n1[1] * n2[0]
    sine = (cross0 * e[0] + cross1 * e[1] + cross2 * e[2]) / max(length, 1e-300)
    cosine = n1[0] * n2[0] + n1[1] * n2[1] + n1[2] * n2[2]
    angle = np.arctan2(sine, cosine)
    # where c and d project onto the edge, as fractions of it from a
    sc = (ac[0] * e[0] + ac[1] * e[1] + ac[2] * e[2]) / max(length2, 1e-300)
    sd = (
        (x[d, 0] - x[a, 0]) * e[0] + (x[d, 1] - x[a, 1]) * e[1] + (x[d, 2] - x[a, 2]) * e[2]
    ) / max(length2, 1e-300)
    for i in range(3):
        gc = -length * n1[i] / max(a1, 1e-300)
        gd = -length * n2[i] / max(a2, 1e-300)
        gradient[2, i] = gc
        gradient[3, i] = gd
        gradient[0, i] = -(1.0 - sc) * gc - (1.0 - sd) * gd
        gradient[1, i] = -sc * gc - sd * gd
    return angle


@njit(cache=True, nogil=True)
def hinge_terms(
    x: np.ndarray,
    nodes: np.ndarray,
    rest: np.ndarray,
    weight: np.ndarray,
    slots: np.ndarray,
    forces: np.ndarray,
    exact: np.ndarray,
    definite: np.ndarray,
) -> float:
    """Bending of a thin shell over the surface's inner edges (Grinspun et al., Discrete Shells,
    2003): each hinge (a, b, c, d) has the energy 1/2 w (theta - theta_rest)^2 of its dihedral
    angle's change. Adds its forces and its Gauss-Newton blocks (w g_i g_j^T, g = d theta / dx;
    definite, so the same in both matrices); returns its energy. Slots as a tetrahedron's."""
    energy = 0.0
    blocks = exact.shape[0] > 0
    g = np.empty((4, 3))
    for h in range(nodes.shape[0]):
        angle = _dihedral(x, nodes[h, 0], nodes[h, 1], nodes[h, 2], nodes[h, 3], g)
        change = angle - rest[h]
        # the change of an angle, the short way round
        if change > np.pi:
            change -= 2.0 * np.pi
        elif change < -np.pi:
            change += 2.0 * np.pi
        energy += 0.5 * weight[h] * change * change
        _add_gauss_newton(nodes[h], slots[h], g, weight[h], change, blocks, forces, exact, definite)
    return energy


@njit(cache=True, nogil=True, inline="always")
def _add_gauss_newton(nodes, slots, g, weight, change, blocks, forces, exact, definite) -> None:
    """A four-node term of energy weight / 2 * change^2 with gradient ``g`` (4, 3) of the
    change: its forces, and its Gauss-Newton stiffness weight g g^T into the 4 x 4 slots."""
    for m in range(4):
        for i in range(3):
            forces[nodes[m], i] -= weight * change * g[m, i]
    if not blocks:
        return
    for m in range(4):
        for n in range(4):
            target = slots[4 * m + n]
            if target < 0:
                continue
            for i in range(3):
                for j in range(3):
                    value = weight * g[m, i] * g[n, j]
                    exact[target, 3 * i + j] += value
                    definite[target, 3 * i + j] += value


@njit(cache=True, nogil=True)
def add_pair_blocks(
    slots: np.ndarray, blocks: np.ndarray, exact: np.ndarray, definite: np.ndarray
) -> None:
    """Adds (P, 3, 3) definite pair blocks (the lip contact's) into both matrices' data."""
    flat = blocks.reshape(blocks.shape[0], 9)
    for p in range(flat.shape[0]):
        _add_pair_block(exact, slots[p], flat[p])
        _add_pair_block(definite, slots[p], flat[p])
