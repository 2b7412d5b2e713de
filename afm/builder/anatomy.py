"""The anatomical face model: skin lattice, muscles, skull, jaw and eyes, and its solver.

>>> anatomy = build_anatomy(skin, points)                                   # doctest: +SKIP
>>> moved = anatomy.solve({"zygomaticus_major_l": 0.6}, jaw=JawPose(open=0.2))  # doctest: +SKIP

``moved`` is (V, 3): the skin part's vertices at the new equilibrium.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from afm.builder import muscles as M
from afm.builder.geometry import fit_sphere
from afm.builder.lips import LipContact, lip_contact
from afm.builder.params import BuilderParams
from afm.builder.skull import (
    AnchorPull,
    BoneAnchors,
    Eyeball,
    EyeTether,
    Jaw,
    JawPose,
    above_the_bite,
    below_the_bite,
    build_jaw,
)
from afm.builder.solver import (
    Constraints,
    DynamicSystem,
    SolveStats,
    equilibrium,
)
from afm.builder.tissue import (
    DERMIS,
    EPIDERMIS,
    HYPODERMIS,
    SKULL,
    Hinges,
    NodeLayers,
    Springs,
    Tetrahedra,
    connect,
    hinges,
    node_masses,
    place_nodes,
    tetrahedra,
)
from afm.errors import AFMError
from afm.fapu import Fapu, measure_fapu
from afm.model import Part
from afm.mouth import lip_sides
from afm.topology import weld


class MissingFeaturePoints(AFMError):
    """A muscle or the jaw needs feature points the mesh does not have."""

    def __init__(self, lacking: Mapping[str, list[str]]) -> None:
        self.lacking = dict(lacking)
        detail = "; ".join(
            f"{name} needs {', '.join(points)}" for name, points in self.lacking.items()
        )
        super().__init__(f"missing feature points: {detail}")


#: Dynamic-set systems (patterns and factorisations) an anatomy keeps besides the whole lattice's.
KEPT_SYSTEMS = 8
#: Skin within this distance of a drawn eyeball (a fraction of MW0: 2.5 mm) is its lids' margin
#: and inner surface, which slide on the eye and do not leave it (`_lid_tether`), held by springs
#: this many times a typical spring's stiffness per unit length.
LID_REACH = 0.05
LID_STIFFNESS = 30.0


@dataclass
class Anatomy:
    """A built anatomical model. Use `solve` to find the skin's equilibrium for a muscle and jaw
    configuration; the rest is there to look at (pictures, tests, the build report)."""

    skin: Part
    params: BuilderParams
    fapu: Fapu
    layers: NodeLayers
    springs: Springs
    tets: Tetrahedra
    muscles: dict[str, M.LinearMuscle | M.SphincterMuscle]
    jaw: Jaw | None
    eyes: list[Eyeball]
    columns_of_vertices: np.ndarray  # (V,) lattice column of each skin vertex, -1 if unused
    tied_to_bone: np.ndarray  # (W,)
    constraints: Constraints
    diagonal: np.ndarray  # (N,) mass term of the implicit step
    force_scale: float
    lip_contact: LipContact | None = None
    hinges: Hinges | None = None
    jaw_anchors: BoneAnchors | None = None
    lid_tether: EyeTether | None = None
    skipped_muscles: dict[str, list[str]] = field(default_factory=dict)
    build_seconds: float = 0.0
    _systems: dict = field(default_factory=dict)
    _dynamic_sets: dict = field(default_factory=dict)
    _calibration: dict = field(default_factory=dict)
    last_stats: SolveStats | None = None
    last_nodes: np.ndarray | None = None
    # The last solve's converged load increments, (fraction of the load, lattice nodes), in
    # order: each is the equilibrium of the configuration at that fraction of its strength.
    last_increments: list[tuple[float, np.ndarray]] = field(default_factory=list)

    # -- sizes -----------------------------------------------------------------------------------

    @property
    def n_nodes(self) -> int:
        return len(self.layers.positions)

    @property
    def soft_nodes(self) -> np.ndarray:
        """Every node that can move: the epidermis, dermis and hypodermis of every column."""
        return np.arange(SKULL * self.layers.n_columns)

    # -- guide forces ----------------------------------------------------------------------------

    def add_guide(self, point: np.ndarray, axis: int) -> str:
        """Register a `muscles.GuideForce` round the skin point nearest ``point`` along axis
        ``axis`` (0 x, 1 y, 2 z); returns its name, usable like a muscle's in `solve`."""
        layers = self.layers
        column = int(np.argmin(np.linalg.norm(layers.surface - point, axis=1)))
        name = f"guide:{column}:{'xyz'[axis]}"
        if name not in self.muscles:
            # A push spread over at least two rings of triangles, so that a coarse mesh does not
            # fold under it.
            around = layers.triangles[(layers.triangles == column).any(axis=1)]
            ring = np.linalg.norm(layers.surface[around] - layers.surface[column], axis=2).max()
            radius = max(0.08 * self.fapu.MW0, 2.0 * float(ring))
            distance = np.linalg.norm(layers.surface - layers.surface[column], axis=1)
            near = np.flatnonzero(distance < radius)
            weights = np.exp(-((distance[near] / (0.5 * radius)) ** 2))
            nodes, weights = _both_layers(
                layers, HYPODERMIS * layers.n_columns + near, weights * self.params.muscles.strength
            )
            direction = np.zeros(3)
            direction[axis] = 1.0
            self.muscles[name] = M.GuideForce(name, direction, radius, nodes, weights)
        return name

    # -- solving ---------------------------------------------------------------------------------

    def solve(
        self,
        contractions: Mapping[str, float] | None = None,
        jaw: JawPose | None = None,
        *,
        adaptive: bool = True,
        start: np.ndarray | None = None,
    ) -> np.ndarray:
        """The skin's vertices (V, 3) at equilibrium under ``contractions`` and ``jaw``.

        With ``adaptive`` only the dynamic node sets of the active muscles (and of the jaw) are
        integrated (paper 3.4); the rest of the lattice keeps its rest position.
        """
        self.last_nodes = self.solve_nodes(contractions, jaw, adaptive=adaptive, start=start)
        return self.skin_positions(self.last_nodes)

    def solve_nodes(
        self,
        contractions: Mapping[str, float] | None = None,
        jaw: JawPose | None = None,
        *,
        adaptive: bool = True,
        start: np.ndarray | None = None,
    ) -> np.ndarray:
        """Like `solve`, but all lattice nodes (N, 3). ``start`` (N, 3) is a first guess, e.g.
        the equilibrium of a nearby configuration."""
        contractions = {k: float(v) for k, v in (contractions or {}).items() if v}
        unknown = sorted(set(contractions) - set(self.muscles))
        if unknown:
            raise KeyError(
                f"no muscle named {', '.join(unknown)} (muscles: {', '.join(self.muscles)})"
            )
        jaw = jaw or JawPose()
        if not jaw.is_rest and self.jaw is None:
            raise AFMError("this model has no jaw")
        if adaptive:
            dynamic = self._adaptive_set(contractions, jaw)
        else:
            dynamic = self.soft_nodes
        return self._equilibrium(contractions, jaw, dynamic, start)

    def _equilibrium(
        self,
        contractions: dict[str, float],
        jaw: JawPose,
        dynamic: np.ndarray,
        start: np.ndarray | None = None,
    ) -> np.ndarray:
        system = self._system(dynamic)
        x, constraints, anchors = self._move_jaw(self.layers.positions.copy(), jaw)
        active = [
            (self.muscles[name], c * self.calibration(name)) for name, c in contractions.items()
        ]
        if self.lid_tether is not None:
            active.append((self.lid_tether, 1.0))
        load = M.MuscleLoad(active, anchors=anchors)

        # Large moves are taken in increments, each starting from the last (load continuation):
        # Newton's method converges from near, not from far. An increment that fails is halved
        # and retried from the last equilibrium; one that succeeds lets the next one grow again.
        rest = self.layers.positions
        skull = slice(SKULL * self.layers.n_columns, None)
        total = SolveStats(dynamic_nodes=len(dynamic))
        done, step, y = 0.0, 1.0, rest.copy()
        tried = SolveStats()  # a failed start from a nearby equilibrium (counted, not budgeted)
        if start is not None:
            # From a nearby equilibrium the whole load is one increment; fall back on the
            # continuation from rest only if that fails.
            y = start.copy()
            y[skull] = x[skull]
            warm, stats = equilibrium(
                y,
                system,
                self.springs,
                self.tets,
                self.params.layers,
                load,
                constraints,
                self.params.solver,
                self.force_scale,
                self.fapu.MW0,
                warm=True,
            )
            if stats.converged:
                self.last_stats, self.last_increments = stats, [(1.0, warm)]
                return warm
            y, tried = rest.copy(), stats
        smallest = 1.0 / self.params.solver.max_increments
        budget = self.params.solver.max_total_steps
        increments = []
        while done < 1.0 and total.steps < budget:
            step = min(step, 1.0 - done)
            fraction = done + step
            trial = y.copy()
            trial[skull] = rest[skull] + fraction * (x[skull] - rest[skull])
            trial, stats = equilibrium(
                trial,
                system,
                self.springs,
                self.tets,
                self.params.layers,
                *((load, constraints) if fraction == 1.0 else self._load_at(load, jaw, fraction)),
                self.params.solver,
                self.force_scale,
                self.fapu.MW0,
                warm=done > 0,  # from the last increment's equilibrium, a nearby one
            )
            total.steps += stats.steps
            total.cg_iterations += stats.cg_iterations
            total.refactorisations += stats.refactorisations
            total.residual = stats.residual
            if stats.converged or step <= smallest:
                total.increments += 1
                done, y = fraction, trial
                if stats.converged:
                    increments.append((fraction, trial))
                total.converged = stats.converged if done >= 1.0 else total.converged
                if not stats.converged:
                    total.converged = False
                    break
                step *= 2.0
            else:
                step *= 0.5
        total.increments -= 1  # counted from the SolveStats default of 1
        total.steps += tried.steps
        total.cg_iterations += tried.cg_iterations
        total.refactorisations += tried.refactorisations
        total.converged = total.converged and done >= 1.0
        self.last_stats, self.last_increments = total, increments
        return y

    def _load_at(
        self, load: M.MuscleLoad, jaw: JawPose, fraction: float
    ) -> tuple[M.MuscleLoad, Constraints]:
        """The load and the constraints at ``fraction`` of the way: the muscles at that share
        of their contraction, the jaw (its constraints and anchors) at that share of its pose."""
        partial = JawPose(jaw.open * fraction, jaw.thrust * fraction, jaw.shift * fraction)
        _, constraints, anchors = self._move_jaw(self.layers.positions.copy(), partial)
        return load.scaled(fraction, anchors), constraints

    def _move_jaw(
        self, x: np.ndarray, pose: JawPose
    ) -> tuple[np.ndarray, Constraints, AnchorPull | None]:
        """Skull nodes over the jaw move with it; so do their skull constraints and the tissue's
        anchors to it."""
        if pose.is_rest or self.jaw is None:
            rest = None if self.jaw_anchors is None else self.jaw_anchors.at_rest()
            return x, self.constraints, rest
        rotation, translation = self.jaw.transform(pose)
        w = self.layers.n_columns
        columns = np.flatnonzero(self.jaw.columns)
        skull = SKULL * w + columns
        x[skull] = x[skull] @ rotation.T + translation
        c = self.constraints
        on_jaw = c.plane_on_jaw
        points = c.plane_points.copy()
        normals = c.plane_normals.copy()
        points[on_jaw] = points[on_jaw] @ rotation.T + translation
        normals[on_jaw] = normals[on_jaw] @ rotation.T
        moved = replace(c, plane_points=points, plane_normals=normals)
        anchors = (
            None if self.jaw_anchors is None else self.jaw_anchors.moved(rotation, translation)
        )
        return x, moved, anchors

    # -- adaptive node sets ----------------------------------------------------------------------

    def dynamic_set(self, muscle: str | None = None, jaw: bool = False) -> np.ndarray:
        """The dynamic node set of one muscle (or of the jaw): its zone of influence plus every
        node that the elastic wave moves by more than the wave threshold (a fraction of the largest
        move) when the whole lattice takes one implicit step from rest under that muscle alone
        (paper 3.4). Computed on first use and kept."""
        key = "jaw" if jaw else muscle
        if key not in self._dynamic_sets:
            if jaw:
                zone_columns = np.flatnonzero(self.jaw.columns)
                # Each of the jaw's motions sends its own wave: thrust and shift pull the cheeks
                # and the jaw's corners where opening hardly does.
                mw = self.fapu.MW0
                poses = (JawPose(open=0.2), JawPose(thrust=0.2 * mw), JawPose(shift=0.2 * mw))
                responses = [self.linear_response({}, pose) for pose in poses]
            else:
                zone_columns = np.unique(self.layers.column_of(self.muscles[muscle].nodes))
                responses = [self.linear_response({muscle: 1.0}, JawPose(), calibrated=False)]
                self._calibrate(muscle, responses[0])
            solver = self.params.solver
            threshold = solver.jaw_wave_threshold if jaw else solver.wave_threshold
            waves = [zone_columns]
            for response in responses:
                moved = np.linalg.norm(response, axis=1)
                near = np.flatnonzero(moved > threshold * moved.max())
                waves.append(self.layers.column_of(near))
            columns = self._grow(np.unique(np.concatenate(waves)))
            self._dynamic_sets[key] = np.sort(self.layers.soft_nodes_of(columns))
        return self._dynamic_sets[key]

    def calibration(self, muscle: str) -> float:
        """Force scale that makes a contraction of 1 this muscle's full contraction (paper 3.5)."""
        if muscle not in self._calibration:
            self.dynamic_set(muscle)
        return self._calibration[muscle]

    def _calibrate(self, muscle: str, response: np.ndarray) -> None:
        """Auto-calibration (paper 3.5): the same contraction means the same deformation on any
        mesh. The paper finds each muscle's range by pulling its fibre with a stiffening spring;
        here the linearised response to a unit force (already computed for the dynamic set) gives
        it at once: a contraction of 1 moves the skin by at most ``full_contraction`` of the
        muscle's length (its fibre, or a sphincter's semi-minor axis). Stiffening springs make the
        true, nonlinear move somewhat smaller."""
        target = self.muscles[muscle]
        if isinstance(target, M.LinearMuscle):
            wanted = self.params.muscles.full_contraction * target.length
        elif isinstance(target, M.GuideForce):
            wanted = 0.1 * self.fapu.MW0  # a unit guide moves the skin by a tenth of the mouth
        else:
            wanted = self.params.muscles.full_closure * target.semi_minor
        moved = float(np.linalg.norm(response[: SKULL * self.layers.n_columns], axis=1).max())
        # A muscle whose zone holds no skin (a mesh too coarse there) moves nothing at any scale.
        self._calibration[muscle] = wanted / moved if moved > 1e-9 * wanted else 1.0

    def linear_response(
        self,
        contractions: Mapping[str, float],
        jaw: JawPose,
        *,
        calibrated: bool = True,
        mass: float = 1.0,
    ) -> np.ndarray:
        """(N, 3) displacement of one implicit Euler step from rest over the whole lattice.

        ``mass`` scales the step's mass term. At 1 it is one implicit step from rest, the elastic
        wave that the dynamic sets and the calibration are made from (paper 3.4); its mass term
        holds the lattice's softest parts back (the lips move a half to a third of their
        linearised move). At the solver's smallest mass term it is the linearised equilibrium,
        what the fit of a morph target starts from. Cheap: one factorisation of the whole lattice
        per mass, shared by every muscle, then one back-substitution each.
        """
        if calibrated:
            contractions = {m: c * self.calibration(m) for m, c in contractions.items()}
        system = self._system(self.soft_nodes)
        x, _, anchors = self._move_jaw(self.layers.positions.copy(), jaw)
        elements = system.elements(self.springs, self.tets)
        forces, _, _ = elements.terms(x, self.params.layers, False)
        rest_anchors = None if anchors is None else self.jaw_anchors.at_rest().blocks()
        solve = system.factor(
            lambda mass: system.matrix(
                elements.terms(self.layers.positions, self.params.layers, True)[2].definite,
                rest_anchors,
                mass=mass,
            ),
            mass,
        )
        load = M.MuscleLoad(
            [(self.muscles[n], c) for n, c in contractions.items()], anchors=anchors
        )
        forces += load.forces(x)
        out = np.zeros_like(x)
        out[system.dynamic] = solve(forces[system.dynamic].reshape(-1)).reshape(-1, 3)
        out[SKULL * self.layers.n_columns :] = (
            x[SKULL * self.layers.n_columns :]
            - self.layers.positions[SKULL * self.layers.n_columns :]
        )
        return out

    def _system(self, dynamic: np.ndarray) -> DynamicSystem:
        """The system of a dynamic set, kept for its next solve. Each holds one or two sparse
        factorisations, and a build makes a new set for nearly every key (its guides), so only
        the most recently used `KEPT_SYSTEMS` are kept, besides the whole lattice's (which every
        linearised response uses)."""
        key = dynamic.tobytes()
        system = self._systems.pop(key, None)
        if system is None:
            system = DynamicSystem(
                dynamic,
                self.n_nodes,
                self.springs.pairs,
                self.tets.nodes,
                self.diagonal,
                self.lip_contact,
                self.hinges,
            )
        self._systems[key] = system  # last = most recently used
        whole = self.soft_nodes.tobytes()
        for old in [k for k in self._systems if k not in (whole, key)][:-KEPT_SYSTEMS]:
            del self._systems[old]
        return system

    def forget_systems(self) -> None:
        """Drop the kept dynamic-set systems and the whole lattice's last factorisation, so that
        the next solve starts from the rest-state factorisations whatever was solved before (its
        result then depends on nothing but its own configuration)."""
        whole = self.soft_nodes.tobytes()
        for key in [k for k in self._systems if k != whole]:
            del self._systems[key]
        if whole in self._systems:
            self._systems[whole].recent = None

    def _adaptive_set(self, contractions: Mapping[str, float], jaw: JawPose) -> np.ndarray:
        sets = [self.dynamic_set(name) for name in contractions]
        if not jaw.is_rest:
            sets.append(self.dynamic_set(jaw=True))
        if not sets:
            return np.zeros(0, np.int64)
        return np.unique(np.concatenate(sets))

    def _grow(self, columns: np.ndarray) -> np.ndarray:
        """The columns plus one ring of neighbours on the skin."""
        triangles = self.layers.triangles
        touched = np.isin(triangles, columns).any(axis=1)
        return np.union1d(columns, triangles[touched].ravel())

    # -- results ---------------------------------------------------------------------------------

    def skin_positions(self, nodes: np.ndarray) -> np.ndarray:
        """(V, 3) skin vertices from lattice node positions (epidermis = layer 0)."""
        out = self.skin.vertices.astype(np.float64).copy()
        used = self.columns_of_vertices >= 0
        out[used] = nodes[self.columns_of_vertices[used]]
        return out

    def inside_skull(
        self, nodes: np.ndarray, tolerance: float = 0.0, jaw: JawPose | None = None
    ) -> np.ndarray:
        """Soft nodes that are inside the skull (past their column's bone, the jaw in ``jaw``'s
        position), beyond ``tolerance``."""
        c = self.constraints
        if jaw is not None and not jaw.is_rest:
            c = self._move_jaw(self.layers.positions.copy(), jaw)[1]
        gap = np.einsum("ij,ij->i", nodes[c.plane_nodes] - c.plane_points, c.plane_normals)
        return c.plane_nodes[gap < -tolerance]

    def inside_eyes(self, nodes: np.ndarray, tolerance: float = 0.0) -> np.ndarray:
        """Soft nodes closer to an eyeball's centre than they may come, beyond ``tolerance``."""
        c = self.constraints
        found = [
            members[np.linalg.norm(nodes[members] - centre, axis=1) < radii - tolerance]
            for members, centre, radii in zip(
                c.sphere_nodes, c.sphere_centres, c.sphere_radii, strict=True
            )
        ]
        return np.concatenate(found) if found else np.zeros(0, np.int64)


def build_anatomy(
    skin: Part,
    points: Mapping[str, np.ndarray],
    params: BuilderParams | None = None,
    *,
    fapu: Fapu | None = None,
    eyes: list[Part] | None = None,
    mouth: list[Part] | None = None,
    allow_missing: bool = False,
) -> Anatomy:
    """Build the anatomical model of ``skin`` from its feature points (name -> position).

    ``eyes`` are the eyeball parts the lids slide over, ``mouth`` the teeth and the tongue the
    lips rest on (both kept out of the tissue). Raises `MissingFeaturePoints` naming the points and the muscles (or the jaw) that need them,
    unless ``allow_missing``: then those muscles are left out (``anatomy.skipped_muscles``).
    """
    start = time.perf_counter()
    params = params or BuilderParams()
    points = {name: np.asarray(p, dtype=np.float64) for name, p in points.items()}
    lacking = M.missing_points(points)
    from afm.builder.skull import jaw_missing_points

    jaw_lacking = jaw_missing_points(points)
    if jaw_lacking:
        lacking["jaw"] = jaw_lacking
    if lacking and not allow_missing:
        raise MissingFeaturePoints(lacking)
    fapu = fapu or measure_fapu(points)

    # The lattice is built on the welded skin, with the mouth slit kept apart.
    sides = lip_sides(skin.vertices, skin.triangles, points, fapu.MW0)
    welded = weld(skin.vertices, skin.triangles, sides=sides)
    triangles = welded.triangles
    triangles = triangles[
        (triangles[:, 0] != triangles[:, 1])
        & (triangles[:, 1] != triangles[:, 2])
        & (triangles[:, 0] != triangles[:, 2])
    ]
    used = np.unique(triangles)
    compact = np.full(len(welded.vertices), -1, dtype=np.int64)
    compact[used] = np.arange(len(used))
    layers = place_nodes(
        welded.vertices[used].astype(np.float64), compact[triangles], fapu.ES0, params.layers
    )
    columns_of_vertices = compact[welded.representative]

    muscles = _place_muscles(layers, points, params, lacking)
    jaw = None
    if "jaw" not in lacking:
        jaw = build_jaw(
            points,
            layers.surface,
            layers.normals,
            layers.directions,
            float(np.median(layers.depth)),
            params.jaw.joint_from_ear,
            params.jaw.glide,
        )
        # The mouth's own walls (cavity columns) below the bite belong to the jaw as well, and
        # so does its floor where it faces up (at the back of the mouth a ray up from the floor
        # meets no palate, so those columns do not count as cavity walls); those above the bite
        # (the palate) do not, whatever a ray from them meets.
        inside = below_the_bite(points, jaw.joints, layers.surface, 0.02 * fapu.MW0)
        jaw.columns |= inside & (layers.cavity | (layers.normals[:, 1] > 0.5))
        palate = layers.cavity & above_the_bite(points, jaw.joints, layers.surface, 0.02 * fapu.MW0)
        jaw.columns &= ~palate

    # Lips and cheeks are not tied to bone (paper 3.3), nor are eyelids (an eyeball lies under
    # them), cavity walls or thin tissue. Over the jaw, though, the chin and lower cheeks stay on
    # the bone, or the jaw could not carry them; only the lips themselves float there. The palate
    # and the upper gums lie on the maxilla.
    zone = {name: np.unique(layers.column_of(m.nodes)) for name, m in muscles.items()}
    free = layers.cavity.copy()
    if jaw is not None:
        free &= ~palate
    for name in M.LIP_AND_CHEEK_MUSCLES & set(zone):
        free[zone[name]] = True
    if jaw is not None:
        free &= ~jaw.columns
    for name in (M.EYELID_MUSCLES | {"orbicularis_oris"}) & set(zone):
        free[zone[name]] = True
    # Thin tissue (lips, lids, the nose's wings, the ears) has no bone within it.
    free |= layers.thin
    tied = ~free
    bone = np.zeros(layers.n_columns, dtype=np.int64)
    if jaw is not None:
        bone[jaw.columns] = 1
    springs = connect(layers, tied, bone, params.layers)
    tets = tetrahedra(layers, tied, params.layers)

    eyeballs = []
    for eye in eyes or []:
        centre, radius = fit_sphere(eye.vertices)
        eyeballs.append(Eyeball(centre, radius))
    spring_stiffness = float(np.median(springs.stiffness)) / float(np.median(springs.rest))
    lid_tether = _lid_tether(layers, eyeballs, fapu.MW0, spring_stiffness)
    constraints = _constraints(layers, tied, jaw, eyeballs, list(mouth or []), fapu.MW0)

    masses = node_masses(layers)
    force_scale = float(np.median(springs.stiffness))
    # The implicit step in units of the lattice's own period, so that its mass term is a small,
    # scale-free regularisation of the stiffness.
    period = np.sqrt(np.median(masses) / max(force_scale / float(np.median(springs.rest)), 1e-300))
    h = params.solver.time_step * 30.0 * period
    diagonal = masses / h**2 + params.solver.damping * masses / h

    anatomy = Anatomy(
        skin=skin,
        params=params,
        fapu=fapu,
        layers=layers,
        springs=springs,
        tets=tets,
        muscles=muscles,
        jaw=jaw,
        eyes=eyeballs,
        columns_of_vertices=columns_of_vertices,
        tied_to_bone=tied,
        constraints=constraints,
        diagonal=diagonal,
        force_scale=force_scale,
        lid_tether=lid_tether,
        lip_contact=lip_contact(
            sides,
            columns_of_vertices,
            layers.positions[: layers.n_columns],
            force_scale / float(np.median(springs.rest)),
            fapu.MW0,
        ),
        hinges=hinges(layers, params.layers) if params.layers.bending_stiffness > 0 else None,
        jaw_anchors=_mouth_anchors(layers, jaw, tied, params),
        skipped_muscles={k: v for k, v in lacking.items()},
    )
    anatomy.build_seconds = time.perf_counter() - start
    return anatomy


def _mouth_anchors(
    layers: NodeLayers, jaw: Jaw | None, tied: np.ndarray, params: BuilderParams
) -> BoneAnchors | None:
    """The tissue bound to the bones of the mouth (`skull.BoneAnchors`): the hypodermis of the
    outer skin over the jaw, and every soft layer of the mouth's own walls where they are tied,
    the floor and gums on the jaw, the palate on the maxilla (the mucosa there is thin and bound
    to the bone through all its layers)."""
    if jaw is None or params.jaw.anchor_stiffness <= 0:
        return None
    outer = np.flatnonzero(tied & jaw.columns & ~layers.cavity)
    inner = np.flatnonzero(tied & layers.cavity)
    nodes = np.concatenate([HYPODERMIS * layers.n_columns + outer, layers.soft_nodes_of(inner)])
    columns = layers.column_of(nodes)
    stiffness = (
        params.jaw.anchor_stiffness
        * params.layers.epidermis_stiffness
        * layers.areas[columns]
        / layers.depth[columns]
    )
    return BoneAnchors(nodes, layers.positions[nodes].copy(), stiffness, jaw.columns[columns])


def _place_muscles(layers: NodeLayers, points, params: BuilderParams, lacking) -> dict:
    w = layers.n_columns
    x = layers.positions
    # Muscles act on the face's outer skin, not on the walls of the mouth and nose cavities.
    outer = np.flatnonzero(~layers.cavity)
    dermis = DERMIS * w + outer
    skull = SKULL * w + outer
    # Force per unit area of skin at contraction 1, relative to the epidermis modulus.
    strength = params.muscles.strength * params.layers.epidermis_stiffness
    muscles: dict = {}

    def nearest(candidates: np.ndarray, point: np.ndarray) -> int:
        return int(candidates[np.argmin(np.linalg.norm(x[candidates] - point, axis=1))])

    for spec in M.LINEAR_MUSCLES:
        if spec.name in lacking:
            continue
        attachment = nearest(skull, spec.attachment(points))
        insertion = nearest(dermis, spec.insertion(points))
        width = params.muscles.width[spec.kind]
        # The zone is found among the dermal nodes, the layer of the insertion (the muscle layer
        # of a face mask leans towards its centre, and a narrow muscle would miss it there).
        zone, weights = M.linear_zone(
            x,
            dermis,
            x[attachment],
            x[insertion],
            width,
            params.muscles.falloff_beyond_insertion,
        )
        nodes, weights = _both_layers(
            layers, HYPODERMIS * w + layers.column_of(zone), weights * strength
        )
        muscles[spec.name] = M.LinearMuscle(
            spec.name,
            attachment,
            insertion,
            x[attachment].copy(),
            x[insertion].copy(),
            width * float(np.linalg.norm(x[insertion] - x[attachment])),
            nodes,
            weights,
        )
    for spec in M.SPHINCTERS:
        if spec.name in lacking:
            continue
        # The ellipse of equation 1 is a projection on the x-y plane: it is measured from the
        # feature points and tested on the skin surface (the epidermis), since the inner layers of
        # a face mask lean towards its centre and would slide out of a small ellipse such as the
        # mouth's. The forces go to the hypodermis and dermis under the chosen skin, as for the
        # linear muscles.
        epicentre = spec.epicentre(points)
        semi_minor = abs(float(points[spec.semi_minor][1] - epicentre[1]))
        semi_major = abs(float(points[spec.semi_major][0] - epicentre[0]))
        # A sphincter rings an orifice: the lid margins and the inner lips, which face each other
        # across the opening (and so count as cavity walls), are its own.
        skin_zone, weights = M.sphincter_zone(
            x, np.arange(w), epicentre, semi_major, semi_minor, params.muscles.sphincter_depth
        )
        nodes, weights = _both_layers(layers, HYPODERMIS * w + skin_zone, weights * strength)
        muscles[spec.name] = M.SphincterMuscle(
            spec.name, epicentre, semi_major, semi_minor, nodes, weights
        )
    return muscles


def _both_layers(
    layers: NodeLayers, hypodermal: np.ndarray, weights: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """A muscle pulls its zone's hypodermal nodes and the dermal nodes above them, half each, in
    proportion to the skin area each column stands for."""
    columns = layers.column_of(hypodermal)
    share = 0.5 * weights * layers.areas[columns]
    dermal = DERMIS * layers.n_columns + columns
    return np.concatenate([hypodermal, dermal]), np.concatenate([share, share])


def _constraints(
    layers: NodeLayers,
    tied: np.ndarray,
    jaw: Jaw | None,
    eyeballs: list[Eyeball],
    mouth: list[Part],
    mw0: float,
) -> Constraints:
    """The bone under the tied columns, the eyeballs under the lids and the teeth (and tongue)
    behind the lips, as surfaces the tissue may not enter."""
    w = layers.n_columns
    columns = np.flatnonzero(tied)
    skull_points = layers.positions[SKULL * w + columns]
    outward = -layers.directions[columns]
    nodes = layers.soft_nodes_of(columns)
    on_jaw = np.zeros(len(nodes), bool) if jaw is None else jaw.columns[nodes % w]
    planes = [(nodes, np.tile(skull_points, (SKULL, 1)), np.tile(outward, (SKULL, 1)), on_jaw)]
    teeth = _teeth_planes(layers, mouth, 0.15 * mw0, skip=nodes)
    planes += teeth
    constraints = Constraints(
        plane_nodes=np.concatenate([p[0] for p in planes]),
        plane_points=np.concatenate([p[1] for p in planes]),
        plane_normals=np.concatenate([p[2] for p in planes]),
        plane_on_jaw=np.concatenate([p[3] for p in planes]),
        plane_sticky=np.ones(sum(len(p[0]) for p in planes), bool),
    )
    for eye in eyeballs:
        near = np.flatnonzero(
            np.linalg.norm(layers.surface - eye.centre, axis=1) < 2.0 * eye.radius
        )
        nodes = layers.soft_nodes_of(near)
        # A fitted sphere can graze the lids at rest (a cornea bulges): shrink it to clear them,
        # so that the rest state is an equilibrium. (A radius per node, as large as the drawn
        # eye or a node's rest distance, left nodes at their limits at rest, and a smile's
        # orbicularis oculi chattered against them without converging; the player keeps the
        # drawn eye out of the lids, `player.contact`.)
        clearance = (
            np.linalg.norm(layers.positions[nodes] - eye.centre, axis=1).min()
            if len(nodes)
            else eye.radius
        )
        eye.radius = min(eye.radius, 0.999 * float(clearance))
        constraints.sphere_nodes.append(nodes)
        constraints.sphere_centres.append(eye.centre)
        constraints.sphere_radii.append(np.full(len(nodes), eye.radius))
    return constraints


def _lid_tether(
    layers: NodeLayers, eyeballs: list[Eyeball], mw0: float, spring_stiffness: float
) -> EyeTether | None:
    """The lids' margins and inner surfaces stay on the eyeball: epidermis nodes within
    LID_REACH of a drawn eye slide over it but do not leave their rest distance from its
    centre. Without it a raised brow lifted the upper lid's margin 4-6 mm off the eye and showed
    the dark socket behind it (VREng's surprise raises all six brow points: 10 mm). A stiff
    one-sided spring rather than a hard constraint: held on the sphere, the lid's nodes chattered
    against the skull's half-spaces and a frontalis solve did not converge."""
    nodes, centres, radii = [], [], []
    for eye in eyeballs:
        surface = layers.node(EPIDERMIS, np.arange(layers.n_columns))
        distance = np.linalg.norm(layers.positions[surface] - eye.centre, axis=1)
        on_eye = distance < eye.radius + LID_REACH * mw0
        nodes.append(surface[on_eye])
        centres.append(np.tile(eye.centre, (int(on_eye.sum()), 1)))
        radii.append(distance[on_eye])
    if not nodes or not sum(len(n) for n in nodes):
        return None
    return EyeTether(
        np.concatenate(nodes),
        np.concatenate(centres),
        np.concatenate(radii),
        LID_STIFFNESS * spring_stiffness,
    )


def _teeth_planes(
    layers: NodeLayers, mouth: list[Part], reach: float, skip: np.ndarray | None = None
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """Half-spaces that keep the tissue out of the teeth and the tongue: each soft node within
    ``reach`` of one of them may not pass the tangent plane at that part's nearest vertex, which
    moves with the jaw for the lower teeth and the tongue (a node on bone may be held by both).
    Without them the lips in front of the teeth are held by nothing: a jaw key drew the lower
    teeth through the lower lip."""
    from scipy.spatial import cKDTree

    from afm.topology import vertex_normals

    soft = np.arange(SKULL * layers.n_columns)
    if skip is not None:
        soft = np.setdiff1d(soft, skip)
    if not mouth:
        return []
    x = layers.positions[soft]
    best = np.full(len(soft), np.inf)
    chosen = np.full(len(soft), -1)
    found = []
    for k, part in enumerate(mouth):
        vertices = part.vertices.astype(np.float64)
        distance, vertex = cKDTree(vertices).query(x)
        closer = distance < best
        best[closer], chosen[closer] = distance[closer], k
        found.append((vertices, vertex_normals(vertices, part.triangles), vertex))
    planes = []
    for k, part in enumerate(mouth):
        mine = np.flatnonzero((chosen == k) & (best < reach))
        vertices, normals, vertex = found[k]
        point, normal = vertices[vertex[mine]], normals[vertex[mine]]
        # Facing the node at rest, which must lie outside: a node already inside is left free.
        gap = np.einsum("ij,ij->i", x[mine] - point, normal)
        outside = gap > 0
        mine, point, normal = mine[outside], point[outside], normal[outside]
        rides = part.role in ("teeth_lower", "tongue")
        planes.append((soft[mine], point, normal, np.full(len(mine), rides)))
    return planes
