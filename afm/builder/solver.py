"""Implicit integration to static equilibrium, after Baraff and Witkin (1998).

Each step is an implicit Euler step from rest, which for the large steps used here is a damped
Newton step on static equilibrium:

    (M / h^2 + c M / h + K(x)) dx = f(x)

with f the spring and muscle forces and K = -df/dx the springs' stiffness (the part of each
spring's Hessian that stays positive semi-definite: a compressed spring's geometric term is
dropped, as Baraff and Witkin do). Only the nodes of a dynamic set move; every other node keeps
its position. Constraints are filters, as in Baraff and Witkin's modified conjugate gradients: a
node on the skull or an eyeball may slide along the surface but not move into it, and a fixed node
does not move at all.

Each step's linear system is solved by one preconditioned conjugate-gradient solve on a scipy
sparse matrix. The preconditioner is the exact factorisation of the dynamic set's matrix at
rest, computed once per dynamic set and reused: with the same lattice and small strains the
system changes little from one solve to the next, so conjugate gradients need a handful of
iterations, and a whole face is dozens of cheap solves rather than dozens of simulations.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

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

    def contacts(self, x: np.ndarray, slack: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Nodes on or inside a surface: (nodes, their surface points, outward normals)."""
        nodes, points, normals = [], [], []
        if len(self.plane_nodes):
            gap = np.einsum("ij,ij->i", x[self.plane_nodes] - self.plane_points, self.plane_normals)
            hit = gap < slack
            nodes.append(self.plane_nodes[hit])
            inside = x[self.plane_nodes[hit]]
            points.append(inside - np.minimum(gap[hit], 0.0)[:, None] * self.plane_normals[hit])
            normals.append(self.plane_normals[hit])
        for members, centre, radius in zip(
            self.sphere_nodes, self.sphere_centres, self.sphere_radii, strict=True
        ):
            offset = x[members] - centre
            distance = np.linalg.norm(offset, axis=1)
            hit = distance < radius + slack
            normal = offset[hit] / np.maximum(distance[hit], 1e-12)[:, None]
            nodes.append(members[hit])
            points.append(centre + normal * np.maximum(distance[hit], radius)[:, None])
            normals.append(normal)
        if not nodes:
            return np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3))
        return np.concatenate(nodes), np.concatenate(points), np.concatenate(normals)


def spring_forces(
    x: np.ndarray,
    pairs: np.ndarray,
    rest: np.ndarray,
    stiffness: np.ndarray,
    layer: LayerParams,
    blocks: bool,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Forces (N, 3) of biphasic springs, and each spring's 3x3 stiffness block if asked.

    Force along a spring: k * strain below the strain threshold, and k * ratio past it (paper
    Fig. 2a); compression is linear.
    """
    d = x[pairs[:, 0]] - x[pairs[:, 1]]
    length = np.linalg.norm(d, axis=1)
    u = d / np.maximum(length, 1e-12)[:, None]
    strain = (length - rest) / rest
    threshold = layer.strain_threshold
    over = strain > threshold
    tension = np.where(
        over, stiffness * (threshold + layer.stiff_ratio * (strain - threshold)), stiffness * strain
    )
    f = -tension[:, None] * u  # on the first node
    forces = np.zeros_like(x)
    for k in range(3):
        forces[:, k] = np.bincount(pairs[:, 0], weights=f[:, k], minlength=len(x)) - np.bincount(
            pairs[:, 1], weights=f[:, k], minlength=len(x)
        )
    if not blocks:
        return forces, None
    slope = np.where(over, stiffness * layer.stiff_ratio, stiffness) / rest
    geometric = np.maximum(tension, 0.0) / np.maximum(length, 1e-12)
    outer = u[:, :, None] * u[:, None, :]
    block = (slope - geometric)[:, None, None] * outer + geometric[:, None, None] * np.eye(3)
    return forces, block


def volume_terms(
    x: np.ndarray, nodes: np.ndarray, rest: np.ndarray, modulus: np.ndarray, blocks: bool
) -> tuple[np.ndarray, float, np.ndarray | None]:
    """Forces (N, 3), energy and (K, 4, 4, 3, 3) Gauss-Newton blocks of the volume penalty
    1/2 k (V - V0)^2 / |V0| on each tetrahedron."""
    p = x[nodes]
    e1, e2, e3 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]
    g = np.empty_like(p)
    g[:, 1] = np.cross(e2, e3) / 6.0
    g[:, 2] = np.cross(e3, e1) / 6.0
    g[:, 3] = np.cross(e1, e2) / 6.0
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
    block = scale[:, None, None, None, None] * g[:, :, None, :, None] * g[:, None, :, None, :]
    return forces, energy, block


def internal_forces(x: np.ndarray, system, springs, tets, layer: LayerParams, blocks: bool):
    """Spring and volume forces (N, 3) on the elements that touch ``system``'s dynamic set, and
    their stiffness blocks if asked (for `DynamicSystem.matrix`)."""
    sel, tsel = system.springs, system.tets
    forces, spring_blocks = spring_forces(
        x, springs.pairs[sel], springs.rest[sel], springs.stiffness[sel], layer, blocks
    )
    volume_forces, _, tet_blocks = volume_terms(
        x, tets.nodes[tsel], tets.rest[tsel], tets.modulus[tsel], blocks
    )
    return forces + volume_forces, spring_blocks, tet_blocks


def spring_energy(
    x: np.ndarray, pairs: np.ndarray, rest: np.ndarray, stiffness: np.ndarray, layer: LayerParams
) -> float:
    """Elastic energy of biphasic springs: rest length x the integral of the force over strain."""
    length = np.linalg.norm(x[pairs[:, 0]] - x[pairs[:, 1]], axis=1)
    strain = (length - rest) / rest
    c = layer.strain_threshold
    over = np.maximum(strain - c, 0.0)
    below = np.minimum(strain, c)
    density = 0.5 * below**2 + c * over + 0.5 * layer.stiff_ratio * over**2
    return float((stiffness * rest * density).sum())


class DynamicSystem:
    """The linear systems of one dynamic set: their sparsity pattern, and the rest-state factorisation."""

    def __init__(
        self,
        dynamic: np.ndarray,
        n_nodes: int,
        pairs: np.ndarray,
        tets: np.ndarray,
        diagonal: np.ndarray,
    ) -> None:
        from scipy.sparse import coo_matrix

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

    def matrix(self, blocks: np.ndarray, tet_blocks: np.ndarray):
        """The BSR system matrix from the blocks of the springs in ``self.springs`` and of the
        tetrahedra in ``self.tets``."""
        from scipy.sparse import bsr_matrix

        flat = np.concatenate([blocks.reshape(-1, 9), tet_blocks.reshape(-1, 9)])
        data = self.scatter @ flat
        data[self.diagonal_slots, 0] += self.diagonal
        data[self.diagonal_slots, 4] += self.diagonal
        data[self.diagonal_slots, 8] += self.diagonal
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
        alpha = rz / (p @ q)
        x += alpha * p
        r -= alpha * q
        z = filt(precondition(r))
        rz_next = r @ z
        if rz_next < target:
            break
        p = z + (rz_next / rz) * p
        rz = rz_next
    return x, done


@dataclass
class SolveStats:
    steps: int = 0
    cg_iterations: int = 0
    residual: float = 0.0
    converged: bool = False
    dynamic_nodes: int = 0
    refactorisations: int = 0
    increments: int = 1


def equilibrium(
    x: np.ndarray,
    system: DynamicSystem,
    springs,
    tets,
    layer: LayerParams,
    external: Callable[[np.ndarray], np.ndarray],
    constraints: Constraints,
    params: SolverParams,
    force_scale: float,
    length_scale: float,
) -> tuple[np.ndarray, SolveStats]:
    """Iterate implicit Euler steps from ``x`` until forces and steps fall below the tolerances.

    ``external(x)`` gives the muscle forces (N, 3). Each step is limited to a fraction of a
    spring's length (a trust region), then halved until the energy falls enough (a backtracking
    line search): a stiff, strongly nonlinear lattice overshoots otherwise. Returns the positions
    and what it took.
    """
    stats = SolveStats(dynamic_nodes=len(system.dynamic))
    pairs = springs.pairs[system.springs]
    rest = springs.rest[system.springs]
    stiffness = springs.stiffness[system.springs]
    tet_nodes = tets.nodes[system.tets]
    tet_rest = tets.rest[system.tets]
    tet_modulus = tets.modulus[system.tets]
    dyn = system.dynamic
    slack = 1e-6 * length_scale
    reach = 1.0 * float(np.median(rest))

    def internal(x: np.ndarray, blocks: bool):
        forces, spring_blocks = spring_forces(x, pairs, rest, stiffness, layer, blocks)
        volume_forces, volume_energy, tet_blocks = volume_terms(
            x, tet_nodes, tet_rest, tet_modulus, blocks
        )
        return forces + volume_forces, spring_blocks, tet_blocks

    def energy_of(x: np.ndarray, push: np.ndarray) -> float:
        _, volume_energy, _ = volume_terms(x, tet_nodes, tet_rest, tet_modulus, False)
        return (
            spring_energy(x, pairs, rest, stiffness, layer)
            + volume_energy
            - float((push * x[dyn]).sum())
        )

    def state(x: np.ndarray, blocks: bool):
        """Positions put back onto the surfaces, the filtered residual, and the active contacts."""
        x = x.copy()
        nodes, points, normals = constraints.contacts(x, slack)
        local = system.local[nodes]
        mine = local >= 0
        x[nodes[mine]] = points[mine]
        local, normals = local[mine], normals[mine]
        forces, spring_blocks, tet_blocks = internal(x, blocks)
        residual = (forces + external(x))[dyn]
        # A contact holds only while the force presses the node into the surface.
        pressing = np.einsum("ij,ij->i", residual[local], normals) < 0
        local, normals = local[pressing], normals[pressing]
        residual[local] -= np.einsum("ij,ij->i", residual[local], normals)[:, None] * normals
        return x, residual, (spring_blocks, tet_blocks), local, normals

    x, residual, blocks, local, normals = state(x, True)
    precondition = None
    for step in range(1, params.max_steps + 1):
        if step > 1:
            _, *blocks = internal(x, True)
        matrix = system.matrix(*blocks)
        if precondition is None:
            precondition = system.factor(matrix)
        dx, iterations = filtered_pcg(
            matrix,
            residual.reshape(-1),
            precondition,
            normals,
            local,
            params.cg_iterations,
            params.cg_tolerance,
        )
        stats.steps, stats.cg_iterations = step, stats.cg_iterations + iterations
        if iterations >= params.refactor_iterations:
            # The strains have moved the system far from the rest state (biphasic springs past
            # their threshold): factorise the current matrix for the steps that remain.
            precondition = factorise(matrix).solve
            stats.refactorisations += 1
        dx = dx.reshape(-1, 3)
        # Trust region: no node moves farther than a quarter of a typical spring in one step, so
        # a step cannot jump the lattice through itself (mass-spring prisms can invert).
        longest = float(np.linalg.norm(dx, axis=1).max()) if len(dx) else 0.0
        if longest > reach:
            dx *= reach / longest
        # Backtracking on the energy (springs, plus the muscles' work with their forces held
        # fixed over the step): the step solves a positive definite system, so it always points
        # downhill, and a step that overshoots is halved until the energy falls enough.
        push = external(x)[dyn]
        energy = energy_of(x, push)
        slope = -float((residual * dx).sum())
        scale = 1.0
        while True:
            trial = x.copy()
            trial[dyn] += scale * dx
            trial, trial_residual, _, trial_local, trial_normals = state(trial, False)
            trial_energy = energy_of(trial, push)
            if trial_energy <= energy + 1e-4 * scale * slope or scale < 1 / 64:
                break
            scale *= 0.5
        x, residual, local, normals = trial, trial_residual, trial_local, trial_normals
        moved = scale * float(np.abs(dx).max()) if len(dx) else 0.0
        largest = float(np.abs(residual).max(initial=0.0))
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
    return x, stats
