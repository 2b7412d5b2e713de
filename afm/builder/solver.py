"""Implicit integration to static equilibrium, after Baraff and Witkin (1998).

Each step is an implicit Euler step from rest, which for the large steps used here is a damped
Newton step on static equilibrium:

    (M / h^2 + c M / h + K(x)) dx = f(x)

with f the spring, volume and muscle forces and K = -df/dx their stiffness. K is the exact
Hessian of the springs, with the negative sideways stiffness of a compressed spring that
Baraff and Witkin drop to keep K definite: without it, a strongly compressed lattice (a mouth
pursed by the orbicularis oris, a cheek bunched by the zygomaticus) creeps towards its
equilibrium along the buckling direction for hundreds of steps instead of reaching it in tens.
Where K has negative curvature the conjugate gradients stop early (Steihaug's truncated CG), and
the trust region and the line search keep each step downhill. Only the nodes of a dynamic set
move; every other node keeps its position. Constraints are filters, as in Baraff and Witkin's
modified conjugate gradients: a node on the skull or an eyeball may slide along the surface but
not move into it, and a fixed node does not move at all.

Each step's linear system is solved by one preconditioned conjugate-gradient solve on a scipy
sparse matrix. The preconditioner is an exact factorisation of the definite part of the dynamic
set's matrix (without the compressed springs' negative term), at rest first, computed once per
dynamic set and reused: with the same lattice and small strains the system changes little from
one solve to the next, so conjugate gradients need a handful of iterations, and a whole face is
dozens of cheap solves rather than dozens of simulations.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from afm.builder.lips import LipContact
from afm.builder.params import LayerParams, SolverParams


@dataclass
class Constraints:
    """Surfaces nodes may not enter: half-spaces (a point and an outward normal per node) and
    spheres. Skull-layer nodes and nodes outside the dynamic set are fixed outright."""

    plane_nodes: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    plane_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    plane_normals: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    sphere_nodes: list[np.ndarray] = field(default_factory=list)
    sphere_centres: list[np.ndarray] = field(default_factory=list)
    sphere_radii: list[float] = field(default_factory=list)

    def contacts(
        self, x: np.ndarray, slack: float, held: np.ndarray | None = None, band: float = 0.0
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Nodes on or inside a surface: (nodes, their points on the surface, outward normals).

        The ``held`` nodes (those a contact held in the last step) count as on the surface up to
        ``band`` outside it: a step slides them along the tangent, which lifts a node off a
        curved surface, and letting it go for that would make the contact flicker on and off
        from step to step (and the solve never settle).
        """
        nodes, points, normals = [], [], []
        kept = np.zeros(len(x), bool)
        if held is not None:
            kept[held] = True
        if len(self.plane_nodes):
            gap = np.einsum("ij,ij->i", x[self.plane_nodes] - self.plane_points, self.plane_normals)
            hit = (gap < slack) | (kept[self.plane_nodes] & (gap < band))
            nodes.append(self.plane_nodes[hit])
            points.append(x[self.plane_nodes[hit]] - gap[hit, None] * self.plane_normals[hit])
            normals.append(self.plane_normals[hit])
        for members, centre, radius in zip(
            self.sphere_nodes, self.sphere_centres, self.sphere_radii, strict=True
        ):
            offset = x[members] - centre
            distance = np.linalg.norm(offset, axis=1)
            hit = (distance < radius + slack) | (kept[members] & (distance < radius + band))
            normal = offset[hit] / np.maximum(distance[hit], 1e-12)[:, None]
            nodes.append(members[hit])
            points.append(centre + normal * radius)
            normals.append(normal)
        if not nodes:
            return np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3))
        return np.concatenate(nodes), np.concatenate(points), np.concatenate(normals)


class SpringBlocks(NamedTuple):
    """Each spring's 3x3 stiffness block: exact, and without a compressed spring's negative
    sideways stiffness (positive semi-definite)."""

    exact: np.ndarray
    definite: np.ndarray


def spring_forces(
    x: np.ndarray,
    pairs: np.ndarray,
    rest: np.ndarray,
    stiffness: np.ndarray,
    layer: LayerParams,
    blocks: bool,
) -> tuple[np.ndarray, float, SpringBlocks | None]:
    """Forces (N, 3) and elastic energy of biphasic springs, and each spring's 3x3 stiffness
    block if asked.

    Force along a spring: k * strain below the strain threshold, and k * ratio past it (paper
    Fig. 2a); compression is linear. The energy is rest length x the integral of that force
    over strain.
    """
    d = x[pairs[:, 0]] - x[pairs[:, 1]]
    length = np.sqrt(np.einsum("ij,ij->i", d, d))
    u = d / np.maximum(length, 1e-12)[:, None]
    strain = (length - rest) / rest
    threshold = layer.strain_threshold
    over = strain > threshold
    beyond = np.maximum(strain - threshold, 0.0)
    below = np.minimum(strain, threshold)
    tension = stiffness * (below + layer.stiff_ratio * beyond)
    density = 0.5 * below**2 + threshold * beyond + 0.5 * layer.stiff_ratio * beyond**2
    energy = float((stiffness * rest * density).sum())
    forces = pair_forces(pairs, -tension[:, None] * u, len(x))
    if not blocks:
        return forces, energy, None
    slope = np.where(over, stiffness * layer.stiff_ratio, stiffness) / rest
    geometric = tension / np.maximum(length, 1e-12)
    outer = u[:, :, None] * u[:, None, :]
    block = (slope - geometric)[:, None, None] * outer + geometric[:, None, None] * np.eye(3)
    # A compressed spring's sideways stiffness is negative (it would buckle): the exact block
    # has it, the positive semi-definite one (for factorisations) leaves it out.
    softening = np.minimum(geometric, 0.0)[:, None, None] * (np.eye(3) - outer)
    return forces, energy, SpringBlocks(block, block - softening)


def pair_forces(pairs: np.ndarray, first: np.ndarray, n_nodes: int) -> np.ndarray:
    """(N, 3) forces from (P, 3) forces on each pair's first node and their opposites on its
    second."""
    forces = np.empty((n_nodes, 3))
    for k in range(3):
        forces[:, k] = np.bincount(
            pairs[:, 0], weights=first[:, k], minlength=n_nodes
        ) - np.bincount(pairs[:, 1], weights=first[:, k], minlength=n_nodes)
    return forces


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (K, 3) arrays (np.cross spends more on checks than on this)."""
    out = np.empty_like(a)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def volume_terms(
    x: np.ndarray, nodes: np.ndarray, rest: np.ndarray, modulus: np.ndarray, blocks: bool
) -> tuple[np.ndarray, float, np.ndarray | None]:
    """Forces (N, 3), energy and (K, 4, 4, 3, 3) Gauss-Newton blocks of the volume penalty
    1/2 k (V - V0)^2 / |V0| on each tetrahedron."""
    p = x[nodes]
    e1, e2, e3 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]
    g = np.empty_like(p)
    g[:, 1] = _cross(e2, e3) / 6.0
    g[:, 2] = _cross(e3, e1) / 6.0
    g[:, 3] = _cross(e1, e2) / 6.0
    g[:, 0] = -(g[:, 1] + g[:, 2] + g[:, 3])
    volume = np.einsum("ij,ij->i", e1, g[:, 1])
    scale = modulus / np.abs(rest)
    change = volume - rest
    energy = float(0.5 * (scale * change**2).sum())
    push = -(scale * change)[:, None, None] * g
    forces = np.zeros_like(x)
    for k in range(3):
        forces[:, k] = np.bincount(nodes.ravel(), weights=push[:, :, k].ravel(), minlength=len(x))
    if not blocks:
        return forces, energy, None
    root = np.sqrt(scale)[:, None, None] * g  # scale g_i g_j^T in one product
    block = root[:, :, None, :, None] * root[:, None, :, None, :]
    return forces, energy, block


@dataclass(frozen=True)
class Elements:
    """The springs and tetrahedra that touch one dynamic set, sliced out of the lattice once."""

    pairs: np.ndarray
    rest: np.ndarray
    stiffness: np.ndarray
    tet_nodes: np.ndarray
    tet_rest: np.ndarray
    tet_modulus: np.ndarray
    contact: LipContact | None = None
    contact_pairs: np.ndarray | None = None  # the contact's pairs that touch the set

    def terms(self, x: np.ndarray, layer: LayerParams, blocks: bool):
        """Internal forces (N, 3), elastic energy, and the springs' (the lip contact's pairs
        after them) and tetrahedra's stiffness blocks (for `DynamicSystem.matrix`) if asked, else
        None."""
        forces, energy, spring_blocks = spring_forces(
            x, self.pairs, self.rest, self.stiffness, layer, blocks
        )
        volume_forces, volume_energy, tet_blocks = volume_terms(
            x, self.tet_nodes, self.tet_rest, self.tet_modulus, blocks
        )
        forces += volume_forces
        energy += volume_energy
        if self.contact is not None and len(self.contact_pairs):
            push, contact_energy, contact_blocks = self.contact.terms(x, self.contact_pairs, blocks)
            forces += pair_forces(self.contact_pairs, push, len(x))
            energy += contact_energy
            if blocks:
                spring_blocks = SpringBlocks(
                    np.concatenate([spring_blocks.exact, contact_blocks]),
                    np.concatenate([spring_blocks.definite, contact_blocks]),
                )
        stiffness = (spring_blocks, tet_blocks) if blocks else None
        return forces, energy, stiffness


class DynamicSystem:
    """The linear systems of one dynamic set: their sparsity pattern, and the rest-state factorisation."""

    def __init__(
        self,
        dynamic: np.ndarray,
        n_nodes: int,
        pairs: np.ndarray,
        tets: np.ndarray,
        diagonal: np.ndarray,
        contact: LipContact | None = None,
    ) -> None:
        from scipy.sparse import coo_matrix

        # The lip contact's pairs join the springs' in the pattern (after them, in order).
        self.contact = contact
        self.n_springs = len(pairs)
        if contact is not None:
            pairs = np.concatenate([pairs, contact.pairs])
        self.dynamic = np.asarray(dynamic, dtype=np.int64)
        self.local = np.full(n_nodes, -1, dtype=np.int64)
        self.local[self.dynamic] = np.arange(len(self.dynamic))
        n = len(self.dynamic)
        la, lb = self.local[pairs[:, 0]], self.local[pairs[:, 1]]
        self.springs = np.flatnonzero((la >= 0) | (lb >= 0))
        la, lb = la[self.springs], lb[self.springs]
        both = (la >= 0) & (lb >= 0)
        local_tets = self.local[tets]
        self.tets = np.flatnonzero((local_tets >= 0).any(axis=1))
        local_tets = local_tets[self.tets]
        ti, tj = np.meshgrid(np.arange(4), np.arange(4), indexing="ij")
        tet_rows = local_tets[:, ti.ravel()]
        tet_cols = local_tets[:, tj.ravel()]
        tet_used = (tet_rows >= 0) & (tet_cols >= 0)
        rows = np.concatenate([np.arange(n), la[both], lb[both], tet_rows[tet_used]])
        cols = np.concatenate([np.arange(n), lb[both], la[both], tet_cols[tet_used]])
        pattern = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n)).tocsr()
        pattern.sum_duplicates()
        pattern.sort_indices()
        self.indptr, self.indices = pattern.indptr, pattern.indices
        keys = np.repeat(np.arange(n), np.diff(self.indptr)) * n + self.indices

        def slot(r, c):
            ok = (r >= 0) & (c >= 0)
            return np.where(ok, np.searchsorted(keys, np.maximum(r, 0) * n + np.maximum(c, 0)), -1)

        # One sparse matrix scatters every element block into the BSR data: +K on both diagonals
        # and -K off them for a spring, g_i g_j^T for each pair of a tetrahedron's nodes.
        n_springs, n_tets = len(self.springs), len(self.tets)
        spring_index = np.arange(n_springs)
        contributions = [
            (slot(la, la), spring_index, 1.0),
            (slot(lb, lb), spring_index, 1.0),
            (np.where(both, slot(la, lb), -1), spring_index, -1.0),
            (np.where(both, slot(lb, la), -1), spring_index, -1.0),
            (slot(tet_rows, tet_cols).ravel(), n_springs + np.arange(n_tets * 16), 1.0),
        ]
        targets, sources, signs = [], [], []
        for target, source, sign in contributions:
            used = target >= 0
            targets.append(target[used])
            sources.append(source[used])
            signs.append(np.full(int(used.sum()), sign))
        self.scatter = coo_matrix(
            (np.concatenate(signs), (np.concatenate(targets), np.concatenate(sources))),
            shape=(len(keys), n_springs + 16 * n_tets),
        ).tocsr()
        self.diagonal_slots = slot(np.arange(n), np.arange(n))
        self.diagonal = diagonal[self.dynamic]  # the mass term, per node
        self.n_blocks = len(keys)
        self._factor = None
        # The last factorisation a solve needed (of a strained state): the next solve on this set,
        # in a build usually from a nearby equilibrium, starts with it instead of the rest one.
        self.recent: Callable[[np.ndarray], np.ndarray] | None = None
        self._elements: Elements | None = None

    def elements(self, springs, tets) -> Elements:
        """The lattice's springs and tetrahedra that touch this dynamic set (kept after first use)."""
        if self._elements is None:
            t = self.tets
            s = self.springs[self.springs < self.n_springs]
            contact_pairs = None
            if self.contact is not None:
                contact_pairs = self.contact.pairs[self.springs[len(s) :] - self.n_springs]
            self._elements = Elements(
                springs.pairs[s],
                springs.rest[s],
                springs.stiffness[s],
                tets.nodes[t],
                tets.rest[t],
                tets.modulus[t],
                self.contact,
                contact_pairs,
            )
        return self._elements

    def matrix(
        self,
        blocks: np.ndarray,
        tet_blocks: np.ndarray,
        node_blocks: tuple[np.ndarray, np.ndarray] | None = None,
    ):
        """The BSR system matrix from the blocks of the springs in ``self.springs`` and of the
        tetrahedra in ``self.tets``, plus ``node_blocks`` (nodes, (n, 3, 3)) on the diagonal
        (the muscles' stiffness; nodes outside the dynamic set are left out)."""
        from scipy.sparse import bsr_matrix

        flat = np.concatenate([blocks.reshape(-1, 9), tet_blocks.reshape(-1, 9)])
        data = self.scatter @ flat
        data[self.diagonal_slots, 0] += self.diagonal
        data[self.diagonal_slots, 4] += self.diagonal
        data[self.diagonal_slots, 8] += self.diagonal
        if node_blocks is not None:
            local = self.local[node_blocks[0]]
            mine = local >= 0
            np.add.at(data, self.diagonal_slots[local[mine]], node_blocks[1][mine].reshape(-1, 9))
        n = 3 * len(self.dynamic)
        return bsr_matrix((data.reshape(-1, 3, 3), self.indices, self.indptr), shape=(n, n))

    def factor(self, rest_matrix) -> Callable[[np.ndarray], np.ndarray]:
        """The rest-state factorisation (computed on first use), as a solve function."""
        if self._factor is None:
            self._factor = factorise(rest_matrix)
        return self._factor.solve


def factorise(matrix):
    """Sparse LU of a symmetric positive definite system, ordered for its symmetry (minimum degree
    on A + A^T, no pivoting): several times less fill than the default for these lattices."""
    from scipy.sparse.linalg import splu

    return splu(
        matrix.tocsc(),
        permc_spec="MMD_AT_PLUS_A",
        diag_pivot_thresh=0.0,
        options={"SymmetricMode": True},
    )


def filtered_pcg(
    matrix,
    rhs: np.ndarray,
    precondition: Callable[[np.ndarray], np.ndarray],
    normals: np.ndarray | None,
    constrained: np.ndarray | None,
    iterations: int,
    tolerance: float,
) -> tuple[np.ndarray, int]:
    """Baraff and Witkin's modified PCG: solve A x = b for x free of the constrained normals.

    ``constrained`` local node indices may not move along their ``normals`` (a filter S applied to
    the residual and the search directions).
    """

    def filt(v: np.ndarray) -> np.ndarray:
        if constrained is None or not len(constrained):
            return v
        v = v.reshape(-1, 3).copy()
        along = np.einsum("ij,ij->i", v[constrained], normals)
        v[constrained] -= along[:, None] * normals
        return v.reshape(-1)

    x = np.zeros_like(rhs)
    r = filt(rhs.copy())
    z = filt(precondition(r))
    p = z.copy()
    rz = r @ z
    if not rz > 0:
        return x, 0
    target = tolerance**2 * rz
    done = 0
    for done in range(1, iterations + 1):  # noqa: B007 (the count is returned)
        q = filt(matrix @ p)
        curvature = p @ q
        if not curvature > 0:
            # Negative curvature (compressed springs buckling): stop, as Steihaug's truncated
            # conjugate gradients do, with the step so far, or on the first iteration the
            # preconditioned gradient (the trust region and the line search size it).
            if done == 1:
                x = p.copy()
            break
        alpha = rz / curvature
        x += alpha * p
        r -= alpha * q
        z = filt(precondition(r))
        rz_next = r @ z
        if rz_next < target:
            break
        p = z + (rz_next / rz) * p
        rz = rz_next
    return x, done


class _State(NamedTuple):
    """Where one step of `equilibrium` starts (or where one trial of its line search lands)."""

    x: np.ndarray  # (N, 3) positions, contacts on their surfaces
    residual: np.ndarray  # (D, 3) net force on the dynamic nodes, filtered by the contacts
    local: np.ndarray  # dynamic-set indices of the nodes a contact holds
    normals: np.ndarray  # their surfaces' outward normals
    energy: float  # potential energy: the elements' and the muscles'
    stiffness: tuple | None  # the elements' and muscles' stiffness blocks at x, if computed


@dataclass
class SolveStats:
    steps: int = 0
    cg_iterations: int = 0
    residual: float = 0.0
    converged: bool = False
    dynamic_nodes: int = 0
    refactorisations: int = 0
    increments: int = 1


def _definite(system: DynamicSystem, blocks: tuple):
    """The matrix to factorise: the springs' definite blocks, the rest as they are."""
    return system.matrix(blocks[0].definite, *blocks[1:])


def equilibrium(
    x: np.ndarray,
    system: DynamicSystem,
    springs,
    tets,
    layer: LayerParams,
    load,
    constraints: Constraints,
    params: SolverParams,
    force_scale: float,
    length_scale: float,
) -> tuple[np.ndarray, SolveStats]:
    """Iterate implicit Euler steps from ``x`` until forces and steps fall below the tolerances.

    ``load`` is the muscles' pull (a `MuscleLoad`): its forces (N, 3), potential energy and
    stiffness at given positions. The muscles' stiffness is in each step's matrix: a pull
    towards a point turns as the skin moves, and without its derivative the steps converge
    only linearly (a strong contraction took hundreds). Each step is limited to a fraction of a
    spring's length (a trust region), then halved until the energy falls enough (a backtracking
    line search): a stiff, strongly nonlinear lattice overshoots otherwise. Returns the positions
    and what it took.
    """
    stats = SolveStats(dynamic_nodes=len(system.dynamic))
    elements = system.elements(springs, tets)
    dyn = system.dynamic
    slack = 1e-6 * length_scale
    reach = 1.0 * float(np.median(elements.rest))

    def state(x: np.ndarray, blocks: bool, held: np.ndarray) -> _State:
        """Positions put back onto the surfaces, the filtered residual and the active contacts,
        the potential energy, and the stiffness blocks if asked."""
        x = x.copy()
        nodes, points, normals = constraints.contacts(x, slack, dyn[held], reach)
        local = system.local[nodes]
        mine = local >= 0
        x[nodes[mine]] = points[mine]
        local, normals = local[mine], normals[mine]
        forces, energy, stiffness = elements.terms(x, layer, blocks)
        residual = forces[dyn] + load.forces(x)[dyn]
        energy += load.energy(x)
        if blocks:
            stiffness = (*stiffness, load.stiffness(x))
        # A contact holds only while the force presses the node into the surface.
        pressing = np.einsum("ij,ij->i", residual[local], normals) < 0
        local, normals = local[pressing], normals[pressing]
        residual[local] -= np.einsum("ij,ij->i", residual[local], normals)[:, None] * normals
        return _State(x, residual, local, normals, energy, stiffness)

    now = state(x, True, np.zeros(0, np.int64))
    precondition = None
    for step in range(1, params.max_steps + 1):
        blocks = now.stiffness or (*elements.terms(now.x, layer, True)[2], load.stiffness(now.x))
        matrix = system.matrix(blocks[0].exact, *blocks[1:])
        if precondition is None:
            precondition = system.recent or system.factor(_definite(system, blocks))
        dx, iterations = filtered_pcg(
            matrix,
            now.residual.reshape(-1),
            precondition,
            now.normals,
            now.local,
            params.cg_iterations,
            params.cg_tolerance,
        )
        stats.steps, stats.cg_iterations = step, stats.cg_iterations + iterations
        if iterations >= params.refactor_iterations:
            # The strains have moved the system far from the rest state (biphasic springs past
            # their threshold): factorise the current matrix for the steps that remain.
            precondition = system.recent = factorise(_definite(system, blocks)).solve
            stats.refactorisations += 1
        dx = dx.reshape(-1, 3)
        # Trust region: no node moves farther than a typical spring's length in one step, so
        # a step cannot jump the lattice through itself (mass-spring prisms can invert).
        longest = float(np.linalg.norm(dx, axis=1).max()) if len(dx) else 0.0
        if longest > reach:
            dx *= reach / longest
        # Backtracking on the energy (springs, volumes, lip contact and the muscles' potential):
        # a truncated conjugate-gradient step points downhill, and a step that overshoots is
        # halved until the energy falls enough. The first trial, usually taken,
        # also computes the blocks of the next step's matrix.
        slope = -float((now.residual * dx).sum())
        scale = 1.0
        while True:
            trial_x = now.x.copy()
            trial_x[dyn] += scale * dx
            trial = state(trial_x, scale == 1.0, now.local)
            if trial.energy <= now.energy + 1e-4 * scale * slope or scale < 1 / 64:
                break
            scale *= 0.5
        now = trial
        moved = scale * float(np.abs(dx).max()) if len(dx) else 0.0
        largest = float(np.abs(now.residual).max(initial=0.0))
        stats.residual = largest
        # Equilibrium is reached when the forces balance; a node may still drift along a
        # direction that costs no energy (a compressed, straightened spring has none sideways),
        # so once the residual is ten times below the tolerance the step size no longer matters.
        tolerance = params.force_tolerance * force_scale
        if largest < tolerance and (
            moved < params.step_tolerance * length_scale or largest < 0.1 * tolerance
        ):
            stats.converged = True
            break
    return now.x, stats
