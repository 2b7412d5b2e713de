"""Implicit integration to static equilibrium, after Baraff and Witkin (1998).

Each step is an implicit Euler step from rest, which for the large steps used here is a damped
Newton step on static equilibrium:

    (M / h^2 + c M / h + K(x)) dx = f(x)

with f the spring, volume and muscle forces and K = -df/dx their stiffness. The mass terms
shrink as the residual falls (pseudo-transient continuation: the time step grows towards a pure
Newton step near equilibrium, where the mass term would otherwise hold the lattice's softest
modes back for dozens of steps), and each linear system is solved only as well as a Newton step
needs (inexact Newton). K is the exact Hessian of the springs, with the negative sideways
stiffness of a compressed spring that Baraff and Witkin drop to keep K definite: without it, a
strongly compressed lattice (a mouth pursed by the orbicularis oris, a cheek bunched by the
zygomaticus) creeps towards its equilibrium along the buckling direction for hundreds of steps
instead of reaching it in tens. Where K has negative curvature the conjugate gradients stop
early (Steihaug's truncated CG), and the trust region and the line search keep each step
downhill. Only the nodes of a dynamic set move; every other node keeps its position. Constraints
are filters, as in Baraff and Witkin's modified conjugate gradients: a node on the skull or an
eyeball may slide along the surface but not move into it, and a fixed node does not move at all.

Each step's linear system is solved by one preconditioned conjugate-gradient solve on a scipy
sparse matrix, which the compiled kernels of `assembly` fill from the elements. The
preconditioner is an exact factorisation of the definite part of the dynamic set's matrix
(without the compressed springs' negative term), at rest first, computed once per dynamic set
and reused: with the same lattice and small strains the system changes little from one solve to
the next, so conjugate gradients need a handful of iterations, and a whole face is dozens of
cheap solves rather than dozens of simulations.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from afm.builder.assembly import add_pair_blocks, hinge_terms, spring_terms, tetrahedron_terms
from afm.builder.lips import LipContact
from afm.builder.params import LayerParams, SolverParams
from afm.builder.tissue import Hinges


@dataclass
class Constraints:
    """Surfaces nodes may not enter: half-spaces (a point and an outward normal per node: the
    bone under a column, the teeth in front of a lip) and spheres (eyeballs, with a radius per
    node). Skull-layer nodes and nodes outside the dynamic set are fixed outright.
    ``plane_on_jaw`` says which half-spaces move with the jaw (the bone of the columns over it,
    the lower teeth)."""

    plane_nodes: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    plane_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    plane_normals: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    sphere_nodes: list[np.ndarray] = field(default_factory=list)
    sphere_centres: list[np.ndarray] = field(default_factory=list)
    sphere_radii: list[np.ndarray] = field(default_factory=list)
    plane_on_jaw: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    #: Which half-spaces hold a node that touched them last step until it is ``band`` away
    #: (`contacts`): the bone, over which tissue slides. Not the teeth, which move away from
    #: the tissue as often as into it (held, a lip would stick to a tooth).
    plane_sticky: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))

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
            held_here = kept[self.plane_nodes] & self.plane_sticky
            hit = (gap < slack) | (held_here & (gap < band))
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
            points.append(centre + normal * radius[hit, None])
            normals.append(normal)
        if not nodes:
            return np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3))
        return np.concatenate(nodes), np.concatenate(points), np.concatenate(normals)


class Stiffness(NamedTuple):
    """The elements' stiffness as BSR data (B, 9) of a dynamic set's matrix pattern: exact, and
    without a compressed spring's negative sideways stiffness (positive semi-definite)."""

    exact: np.ndarray
    definite: np.ndarray


def spring_forces(
    x: np.ndarray,
    pairs: np.ndarray,
    rest: np.ndarray,
    stiffness: np.ndarray,
    layer: LayerParams,
    blocks: bool,
) -> tuple[np.ndarray, float, Stiffness | None]:
    """Forces (N, 3) and elastic energy of biphasic springs (`assembly.spring_terms`), and each
    spring's own 3x3 stiffness block (S, 3, 3) if asked (for tests and inspection; the solver
    assembles its matrices directly)."""
    n = len(pairs)
    slots = np.full((n, 4), -1, np.int64)
    slots[:, 0] = np.arange(n)  # each spring's a-a block in a slot of its own
    forces = np.zeros((len(x), 3))
    rows = n if blocks else 0
    exact, definite = np.zeros((rows, 9)), np.zeros((rows, 9))
    energy = spring_terms(
        np.ascontiguousarray(x, dtype=np.float64),
        np.ascontiguousarray(pairs, dtype=np.int64),
        np.ascontiguousarray(rest, dtype=np.float64),
        np.ascontiguousarray(stiffness, dtype=np.float64),
        layer.strain_threshold,
        layer.stiff_ratio,
        slots,
        forces,
        exact,
        definite,
    )
    if not blocks:
        return forces, energy, None
    return forces, energy, Stiffness(exact.reshape(-1, 3, 3), definite.reshape(-1, 3, 3))


def volume_terms(
    x: np.ndarray, nodes: np.ndarray, rest: np.ndarray, modulus: np.ndarray
) -> tuple[np.ndarray, float]:
    """Forces (N, 3) and energy of the volume penalty on tetrahedra (`assembly.tetrahedron_terms`)."""
    forces = np.zeros((len(x), 3))
    none = np.zeros((0, 9))
    energy = tetrahedron_terms(
        np.ascontiguousarray(x, dtype=np.float64),
        np.ascontiguousarray(nodes, dtype=np.int64),
        np.ascontiguousarray(rest, dtype=np.float64),
        np.ascontiguousarray(modulus, dtype=np.float64),
        np.zeros((0, 16), np.int64),
        forces,
        none,
        none,
    )
    return forces, energy


def pair_forces(pairs: np.ndarray, first: np.ndarray, n_nodes: int) -> np.ndarray:
    """(N, 3) forces from (P, 3) forces on each pair's first node and their opposites on its
    second."""
    forces = np.empty((n_nodes, 3))
    for k in range(3):
        forces[:, k] = np.bincount(
            pairs[:, 0], weights=first[:, k], minlength=n_nodes
        ) - np.bincount(pairs[:, 1], weights=first[:, k], minlength=n_nodes)
    return forces


@dataclass(frozen=True)
class Elements:
    """The springs and tetrahedra that touch one dynamic set, sliced out of the lattice once,
    with the slots of their blocks in the set's matrix (`assembly`)."""

    pairs: np.ndarray
    rest: np.ndarray
    stiffness: np.ndarray
    spring_slots: np.ndarray  # (S, 4)
    tet_nodes: np.ndarray
    tet_rest: np.ndarray
    tet_modulus: np.ndarray
    tet_slots: np.ndarray  # (T, 16)
    n_blocks: int
    contact: LipContact | None = None
    contact_pairs: np.ndarray | None = None  # indices of the contact's pairs that touch the set
    contact_slots: np.ndarray | None = None
    hinge_nodes: np.ndarray | None = None  # the epidermis' hinges that touch the set
    hinge_rest: np.ndarray | None = None
    hinge_weight: np.ndarray | None = None
    hinge_slots: np.ndarray | None = None  # (H, 16)

    def terms(
        self, x: np.ndarray, layer: LayerParams, blocks: bool
    ) -> tuple[np.ndarray, float, Stiffness | None]:
        """Internal forces (N, 3) and elastic energy of the springs, tetrahedra, hinges and lip
        contact, and their `Stiffness` in the set's matrix pattern if asked, else None."""
        forces = np.zeros((len(x), 3))
        rows = self.n_blocks if blocks else 0
        exact, definite = np.zeros((rows, 9)), np.zeros((rows, 9))
        energy = spring_terms(
            x,
            self.pairs,
            self.rest,
            self.stiffness,
            layer.strain_threshold,
            layer.stiff_ratio,
            self.spring_slots,
            forces,
            exact,
            definite,
        )
        energy += tetrahedron_terms(
            x,
            self.tet_nodes,
            self.tet_rest,
            self.tet_modulus,
            self.tet_slots,
            forces,
            exact,
            definite,
        )
        if self.hinge_nodes is not None and len(self.hinge_nodes):
            energy += hinge_terms(
                x,
                self.hinge_nodes,
                self.hinge_rest,
                self.hinge_weight,
                self.hinge_slots,
                forces,
                exact,
                definite,
            )
        if self.contact is not None and len(self.contact_pairs):
            push, contact_energy, contact_blocks = self.contact.terms(x, self.contact_pairs, blocks)
            forces += pair_forces(self.contact.pairs[self.contact_pairs], push, len(x))
            energy += contact_energy
            if blocks:
                add_pair_blocks(
                    self.contact_slots, np.ascontiguousarray(contact_blocks), exact, definite
                )
        return forces, energy, Stiffness(exact, definite) if blocks else None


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
        hinges: Hinges | None = None,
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
        # Tetrahedra and the epidermis' hinges are elements of four nodes each, with a block for
        # each pair of them.
        self.hinge_data = hinges
        hinge_nodes = np.zeros((0, 4), np.int64) if hinges is None else hinges.nodes
        local_tets = self.local[tets]
        self.tets = np.flatnonzero((local_tets >= 0).any(axis=1))
        local_hinges = self.local[hinge_nodes]
        self.hinges = np.flatnonzero((local_hinges >= 0).any(axis=1))
        local_quads = np.concatenate([local_tets[self.tets], local_hinges[self.hinges]])
        ti, tj = np.meshgrid(np.arange(4), np.arange(4), indexing="ij")
        tet_rows = local_quads[:, ti.ravel()]
        tet_cols = local_quads[:, tj.ravel()]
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

        # Where each element's blocks go in the BSR data (`assembly`).
        self.spring_slots = np.column_stack(
            [slot(la, la), slot(lb, lb), slot(la, lb), slot(lb, la)]
        )
        quad_slots = slot(tet_rows, tet_cols)
        self.tet_slots = quad_slots[: len(self.tets)]
        self.hinge_slots = quad_slots[len(self.tets) :]
        self.diagonal_slots = slot(np.arange(n), np.arange(n))
        self.diagonal = diagonal[self.dynamic]  # the mass term, per node
        self.n_blocks = len(keys)
        self._factors: dict[float, object] = {}
        # The last factorisation a solve needed (of the state it started from, or of a strained
        # one): the next solve on this set, in a build usually from a nearby equilibrium, starts
        # with it. The rest-state ones (`factor`) are the linearised responses' alone.
        self.recent: Callable[[np.ndarray], np.ndarray] | None = None
        self._elements: Elements | None = None

    def elements(self, springs, tets) -> Elements:
        """The lattice's springs, tetrahedra and hinges that touch this dynamic set (kept after
        first use)."""
        if self._elements is None:
            t = self.tets
            lattice = self.springs < self.n_springs
            s = self.springs[lattice]
            contact_pairs = None
            if self.contact is not None:
                contact_pairs = self.springs[~lattice] - self.n_springs
            self._elements = Elements(
                springs.pairs[s],
                springs.rest[s],
                springs.stiffness[s],
                self.spring_slots[lattice],
                tets.nodes[t],
                tets.rest[t],
                tets.modulus[t],
                self.tet_slots,
                self.n_blocks,
                self.contact,
                contact_pairs,
                self.spring_slots[~lattice],
                *self._hinge_elements(),
            )
        return self._elements

    def _hinge_elements(self) -> tuple:
        h = self.hinge_data
        if h is None:
            return None, None, None, None
        return h.nodes[self.hinges], h.rest[self.hinges], h.weight[self.hinges], self.hinge_slots

    def matrix(
        self,
        data: np.ndarray,
        node_blocks: tuple[np.ndarray, np.ndarray] | None = None,
        mass: float = 1.0,
    ):
        """The BSR system matrix from the elements' ``data`` (one of a `Stiffness`'s), plus
        ``node_blocks`` (nodes, (n, 3, 3)) on the diagonal (the muscles' stiffness; nodes outside
        the dynamic set are left out), plus ``mass`` x the mass term."""
        from scipy.sparse import bsr_matrix

        data = data.copy()
        for k in (0, 4, 8):
            data[self.diagonal_slots, k] += mass * self.diagonal
        if node_blocks is not None:
            local = self.local[node_blocks[0]]
            mine = local >= 0
            np.add.at(data, self.diagonal_slots[local[mine]], node_blocks[1][mine].reshape(-1, 9))
        n = 3 * len(self.dynamic)
        return bsr_matrix((data.reshape(-1, 3, 3), self.indices, self.indptr), shape=(n, n))

    def factor(
        self, rest_matrix: Callable[[float], object], mass: float = 1.0
    ) -> Callable[[np.ndarray], np.ndarray]:
        """The rest-state factorisation with ``mass`` x the mass term, as a solve function: of
        the matrix that ``rest_matrix(mass)`` assembles, on first use only."""
        if mass not in self._factors:
            self._factors[mass] = factorise(rest_matrix(mass))
        return self._factors[mass].solve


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

    held = None if constrained is None or not len(constrained) else Held(constrained, normals)

    def filt(v: np.ndarray) -> np.ndarray:
        if held is None:
            return v
        return held.project(v.reshape(-1, 3)).reshape(-1)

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


class Held:
    """Contacts as a filter: each held node may not move along its surfaces' normals. A node may
    be held by two surfaces at once (the bone under it and a tooth in front of it): its normals
    are made orthonormal, so that taking them out one after the other takes out their span."""

    def __init__(self, nodes: np.ndarray, normals: np.ndarray) -> None:
        order = np.argsort(nodes, kind="stable")
        nodes, normals = nodes[order], normals[order].copy()
        rank = np.zeros(len(nodes), np.int64)
        if len(nodes) > 1:
            repeat = np.flatnonzero(nodes[1:] == nodes[:-1]) + 1
            for i in repeat:  # a node's second (or later) surface, after its first
                rank[i] = rank[i - 1] + 1
                for j in range(i - rank[i], i):
                    normals[i] -= (normals[i] @ normals[j]) * normals[j]
                length = float(np.linalg.norm(normals[i]))
                normals[i] = normals[i] / length if length > 1e-6 else 0.0
        self.groups = [
            (nodes[rank == r], normals[rank == r]) for r in range(rank.max(initial=-1) + 1)
        ]

    def project(self, v: np.ndarray) -> np.ndarray:
        """``v`` (n, 3) without its components along the held normals (a copy)."""
        v = v.copy()
        for nodes, normals in self.groups:
            along = np.einsum("ij,ij->i", v[nodes], normals)
            v[nodes] -= along[:, None] * normals
        return v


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


def _definite(system: DynamicSystem, blocks: tuple, mass: float):
    """The matrix to factorise: the elements' definite stiffness, the muscles' as it is."""
    return system.matrix(blocks[0].definite, blocks[1], mass=mass)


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
    warm: bool = False,
) -> tuple[np.ndarray, SolveStats]:
    """Iterate implicit Euler steps from ``x`` until forces and steps fall below the tolerances;
    ``warm`` when ``x`` is a nearby equilibrium (the steps start as Newton steps).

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
        # onto the surfaces (a node on two of them takes both moves)
        np.add.at(x, nodes[mine], points[mine] - x[nodes[mine]])
        local, normals = local[mine], normals[mine]
        forces, energy, stiffness = elements.terms(x, layer, blocks)
        residual = forces[dyn] + load.forces(x)[dyn]
        energy += load.energy(x)
        if blocks:
            stiffness = (stiffness, load.stiffness(x))
        # A contact holds only while the force presses the node into the surface.
        pressing = np.einsum("ij,ij->i", residual[local], normals) < 0
        local, normals = local[pressing], normals[pressing]
        if len(local):
            residual = Held(local, normals).project(residual)
        return _State(x, residual, local, normals, energy, stiffness)

    now = state(x, True, np.zeros(0, np.int64))
    precondition = None
    # The mass term's share (pseudo-transient continuation): in full far from equilibrium, at
    # the smallest from a nearby equilibrium, where a Newton step is what is wanted.
    mass = params.smallest_mass_term if warm else 1.0
    for step in range(1, params.max_steps + 1):
        blocks = now.stiffness or (elements.terms(now.x, layer, True)[2], load.stiffness(now.x))
        matrix = system.matrix(blocks[0].exact, blocks[1], mass=mass)
        if precondition is None:
            if system.recent is None:
                # This state's own factorisation, not the system's rest-state one: those are the
                # linearised responses' and must not depend on which solve came first.
                system.recent = factorise(_definite(system, blocks, 1.0)).solve
            precondition = system.recent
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
            precondition = system.recent = factorise(_definite(system, blocks, mass)).solve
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
        # The time step grows as the residual falls (the mass term shrinks with it), and
        # shrinks again when a step overshot.
        if scale == 1.0:
            shrink = np.linalg.norm(trial.residual) / max(np.linalg.norm(now.residual), 1e-300)
            mass = float(np.clip(mass * shrink, params.smallest_mass_term, 1.0))
        else:
            mass = min(1.0, 4.0 * mass)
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
