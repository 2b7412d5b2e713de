"""Morph-target synthesis (paper section 4, taken further): an Animatable Face Model from the
anatomy, every target out of the simulation.

For each low-level FAP and each direction that the anatomy can move, the amounts of its actuators
(`mapping.FAP_ACTIONS`) are solved so that the FAP's feature point moves by the reference value in
the FAP's direction: a bounded, damped least-squares fit on the linearised equilibrium responses
(one back-substitution per actuator, shared by every FAP), then the nonlinear equilibrium there,
then Levenberg-Marquardt rounds, each correcting the model by what the last equilibrium really
did, until the move is within a few degrees and a tenth of the target. The key's reference value
is then the FAP value the simulated target performs (its feature point's move along the FAP's
direction, in FAP units), so that playing the value moves the point by exactly that; the build
report gives the requested value beside it. A direction is left out and reported, never faked,
when the anatomy cannot perform it within 20 degrees, or by at least a third of the requested
amount, or at all: when the fit uses no muscle and no jaw motion for it, only guide forces.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import NamedTuple

import numpy as np

import fapstream
from afm.builder.anatomy import Anatomy
from afm.builder.inputs import BuildInputs
from afm.builder.lattice import Lattice, simplify_inputs
from afm.builder.mapping import (
    CANNOT,
    EXPRESSIONS,
    FAP_ACTIONS,
    GUIDE_LIMIT,
    JAW_LIMITS,
    MAX_CONTRACTION,
    MAX_SPHINCTER,
    VISEMES,
    Actuators,
    Configuration,
    key_ladder,
)
from afm.builder.params import BuilderParams
from afm.builder.skull import JawPose
from afm.builder.solver import SolveStats
from afm.builder.workers import default_jobs, in_order
from afm.intersect import crossing_pairs
from afm.model import (
    AnimatableFaceModel,
    Displacement,
    JawAmounts,
    MorphKey,
    MorphTarget,
    Part,
    RigidChannel,
)

MAX_ANGLE = 20.0  # degrees between the achieved move and the FAP's direction
#: The eyelids' margins slide on the eyeball (`skull.EyeTether`): a lid opening or closing by
#: most of its travel follows the globe's curve, back as well as up or down (27 degrees off the
#: vertical for the upper lid's opening on the sample head).
EYELID_MAX_ANGLE = 35.0
EYELID_FAPS = (19, 20, 21, 22)


def max_angle(number: int) -> float:
    """How far (degrees) a key of FAP ``number`` may move its point off the FAP's direction."""
    return EYELID_MAX_ANGLE if number in EYELID_FAPS else MAX_ANGLE


# What the fit's amounts cost, against missing the target, per unit and relative to the strongest
# actuator's linearised move: muscles first, in moderation; guide forces only for what the
# muscles and the jaw cannot do.
MUSCLE_PENALTY = 0.025
GUIDE_PENALTY = 0.15
FIT_ROUNDS = 6  # equilibria per key at most
FIT_ANGLE = 3.0  # degrees: a move this close to the FAP's direction ...
FIT_LENGTH = 0.1  # ... and this close to the target's length (a fraction) ends the fit
FIT_STEP = 0.02  # converged when the next round would change the move by less (of the target)
FIT_PROGRESS = 0.02  # a round that lowers the best cost by less than this fraction makes none
FIT_STALE = 3  # rounds without progress that end the fit
FIT_TRUST = 1.0  # the step damping after a first failed round (x4 after each further one)
# Newton steps a key's fit may spend: a sample key takes at most 55, but past the top of the
# lower lip's range a finer lattice buckles and its rounds do not converge, each spending its
# solve's whole budget (430-910 steps a key on the lattices of 8,000-60,000-vertex heads).
FIT_STEP_BUDGET = 150
MIN_SHARE = 1.0 / 3.0  # of the requested reference value
MIN_GAIN = 0.15  # a key up the range must move the point this much further than the last
JAW_PROBE = {"open": 0.02, "thrust": 0.01, "shift": 0.01}  # radians, fractions of MW0


@dataclass
class KeyReport:
    """What the build did for one key of one FAP (or why it could not)."""

    fap: int
    name: str
    sign: int
    supported: bool
    reason: str = ""
    requested_reference: float = 0.0
    reference: float = 0.0
    expected: list[float] = field(default_factory=list)
    achieved: list[float] = field(default_factory=list)
    ratio: float = 0.0
    angle: float = 0.0
    muscles: dict[str, float] = field(default_factory=dict)
    jaw: dict[str, float] = field(default_factory=dict)
    dynamic_nodes: int = 0
    seconds: float = 0.0
    equilibria: int = 0  # nonlinear solves the key took (its fit's rounds, a retry's too)
    newton_steps: int = 0  # ... and their Newton steps: the work, whatever the machine's speed
    converged: bool = True
    guide_share: float = 0.0  # share of the move along the direction that guide forces asked for
    inverted_triangles: int = 0  # skin triangles turned inside out at the reference value
    inside_skull: int = 0  # lattice nodes inside the skull (past their bone) or the teeth
    inside_eyes: int = 0  # lattice nodes inside an eyeball
    teeth_through_skin: int = 0  # teeth and tongue triangles crossing the skin (new since rest)


@dataclass
class BuildReport:
    """The whole build: every key, the high-level targets, the rigid channels and the totals."""

    keys: list[KeyReport] = field(default_factory=list)
    high_level: list[dict] = field(default_factory=list)
    rigid: list[dict] = field(default_factory=list)
    unsupported: dict[int, str] = field(default_factory=dict)
    tb: float = 0.0
    tafm: float = 0.0
    vertices: int = 0
    #: skin vertices of the lattice the simulation ran on (= `vertices` when it ran on the skin)
    lattice: int = 0
    notes: list[str] = field(default_factory=list)

    def work(self) -> tuple[int, int]:
        """(equilibria, Newton steps) of every target: the build's work, which unlike its times
        does not depend on the machine's speed or load."""
        entries = [(k.equilibria, k.newton_steps) for k in self.keys]
        entries += [(h["equilibria"], h["newton_steps"]) for h in self.high_level]
        return sum(e for e, _ in entries), sum(n for _, n in entries)

    def as_dict(self) -> dict:
        equilibria, newton_steps = self.work()
        return {
            "vertices": self.vertices,
            "lattice": self.lattice,
            "tb_seconds": round(self.tb, 3),
            "tafm_seconds": round(self.tafm, 3),
            "equilibria": equilibria,
            "newton_steps": newton_steps,
            "keys": [asdict(k) for k in self.keys],
            "high_level": self.high_level,
            "rigid": self.rigid,
            "unsupported": {str(k): v for k, v in sorted(self.unsupported.items())},
            "notes": self.notes,
        }


class Synthesizer:
    """Fits and solves targets on one anatomy; keeps the linearised responses it has computed."""

    def __init__(
        self,
        anatomy: Anatomy,
        broken_triangles: np.ndarray | None = None,
        mouth: list[Part] | None = None,
        lattice: Lattice | None = None,
        full_skin: Part | None = None,
    ) -> None:
        self.anatomy = anatomy
        # Simulating on a lattice, the teeth are checked against the full skin the target will
        # be carried to: the lattice's coarser lips can cut a tooth the real ones clear. Only
        # the full skin's triangles within reach of the teeth and tongue are carried and tested
        # (on a 60,000-vertex head, carrying and testing all of them took a third of the build).
        self.lattice = lattice
        if lattice is not None:
            self._near_mouth = _within_reach(full_skin, mouth or [], anatomy.fapu.MW0)
            vertices, triangles = self._near_mouth
            self._mouth_embedding = lattice.embedding.subset(vertices)
            self._mouth_rest = full_skin.vertices[vertices].astype(np.float64)
        # Triangles folded or degenerate at rest: the inversion check passes over them.
        self.broken_triangles = (
            np.zeros(0, np.int64) if broken_triangles is None else broken_triangles
        )
        # The teeth and tongue, and where they cross the skin at rest (a mesh may have them
        # touch): a target may not make them cross it anywhere else.
        self.riders = [p for p in mouth or [] if p.role in ("teeth_lower", "tongue")]
        self.mouth = list(mouth or [])
        rest = anatomy.skin.vertices.astype(np.float64)
        self._rest_crossings = {p.name: self._crossings(p, p.vertices, rest) for p in self.mouth}
        self._responses: dict[str, np.ndarray] = {}
        self.equilibria = 0  # solves so far, and their Newton steps
        self.newton_steps = 0

    # -- actuators -------------------------------------------------------------------------------

    def pose(self, jaw: dict[str, float]) -> JawPose:
        """The jaw pose of a key's jaw amounts (radians; thrust and shift in fractions of MW0)."""
        mw = self.anatomy.fapu.MW0
        return JawPose(
            open=jaw.get("open", 0.0),
            thrust=jaw.get("thrust", 0.0) * mw,
            shift=jaw.get("shift", 0.0) * mw,
        )

    def jaw_amounts(self, jaw: dict[str, float]) -> JawAmounts:
        """What a target records of its jaw for the player (`afm.JawJoint`)."""
        if self.anatomy.jaw is None:
            return (0.0, 0.0, 0.0)
        return self.anatomy.jaw.amounts(self.pose(jaw))

    def _crossings(self, part: Part, points: np.ndarray, skin: np.ndarray) -> set[tuple[int, int]]:
        """(part triangle, skin triangle) pairs that cross, for ``part`` at ``points`` and the
        simulated skin at ``skin`` (the full skin it carries to, on a lattice)."""
        triangles = self.anatomy.skin.triangles
        if self.lattice is not None:
            rest = self.lattice.rest
            skin = self._mouth_rest + self._mouth_embedding.carry(rest, skin - rest)
            triangles = self._near_mouth[1]
        pairs = crossing_pairs(points, part.triangles, skin, triangles)
        return {(int(a), int(b)) for a, b in pairs}

    def teeth_through_skin(self, skin: np.ndarray, jaw: dict[str, float]) -> int:
        """Teeth and tongue triangles that cross the skin ``skin`` (V, 3) with the jaw at
        ``jaw``, and did not at rest."""
        a = self.anatomy
        rotation, translation = (
            a.jaw.transform(self.pose(jaw)) if a.jaw is not None else (np.eye(3), np.zeros(3))
        )
        count = 0
        for part in self.mouth:
            points = part.vertices.astype(np.float64)
            if part in self.riders:
                points = points @ rotation.T + translation
            count += len(self._crossings(part, points, skin) - self._rest_crossings[part.name])
        return count

    def response(self, actuator: str) -> np.ndarray:
        """Skin displacement (V, 3) per unit of an actuator, linearised (cached): the equilibrium
        of the stiffness at rest, with the solver's smallest mass term (the full one of a single
        implicit step holds the lattice's softest parts, the lips, back to a half or a third of
        their linearised move)."""
        if actuator not in self._responses:
            a = self.anatomy
            mass = a.params.solver.smallest_mass_term
            if actuator.startswith("jaw:"):
                dof = actuator[4:]
                probe = JAW_PROBE[dof]
                nodes = a.linear_response({}, self.pose({dof: probe}), mass=mass) / probe
            else:
                nodes = a.linear_response({actuator: 1.0}, JawPose(), mass=mass)
            self._responses[actuator] = (
                a.skin_positions(a.layers.positions + nodes) - a.skin.vertices
            )
        return self._responses[actuator]

    def prepare(self) -> None:
        """Every muscle's and jaw motion's linearised response, dynamic set and calibration:
        what nearly every target needs, worked out once (before worker processes fork, so that
        each inherits them)."""
        a = self.anatomy
        for name in [n for n in a.muscles if not n.startswith("guide:")]:
            self.response(name)
        if a.jaw is not None:
            a.dynamic_set(jaw=True)
            for dof in JAW_PROBE:
                self.response(f"jaw:{dof}")

    def solve(
        self, muscles: dict[str, float], jaw: dict[str, float], start: np.ndarray | None = None
    ) -> np.ndarray:
        """(V, 3) skin displacement at the equilibrium of a configuration."""
        a = self.anatomy
        moved = a.solve({m: c for m, c in muscles.items() if c}, self.pose(jaw), start=start)
        self.equilibria += 1
        self.newton_steps += a.last_stats.steps
        return moved - a.skin.vertices

    # -- fitting a key ---------------------------------------------------------------------------

    def fit(
        self, vertex: int, target: np.ndarray, actuators: Actuators, start: Fit | None = None
    ) -> Fit:
        """Amounts of ``actuators`` that move ``vertex`` by ``target``, and the displacement.

        Guide forces along x, y and z at the vertex join the anatomical actuators, weighted so
        that the least-squares fit uses them only for what the muscles and the jaw cannot do.
        ``start`` is the fit of a smaller key of the same direction: the fit starts from its
        equilibrium and its corrected linear model (a key up the range is near the last one).
        """
        from scipy.optimize import lsq_linear

        a = self.anatomy
        guides = [a.add_guide(a.skin.vertices[vertex], axis) for axis in range(3)]
        names = list(actuators.muscles) + [f"jaw:{dof}" for dof in actuators.jaw] + guides
        jacobian = np.column_stack([self.response(n)[vertex] for n in names])
        lower, upper = [], []
        for n in names:
            if n.startswith("jaw:"):
                lo, hi = JAW_LIMITS[n[4:]]
            elif n.startswith("guide:"):
                lo, hi = -GUIDE_LIMIT, GUIDE_LIMIT
            elif n.startswith("orbicularis"):
                lo, hi = 0.0, MAX_SPHINCTER
            else:
                lo, hi = 0.0, MAX_CONTRACTION
            lower.append(lo)
            upper.append(hi)
        lower, upper = np.array(lower), np.array(upper)
        scale = float(np.linalg.norm(jacobian, axis=0).max())
        weights = np.array(
            [GUIDE_PENALTY if n.startswith("guide:") else MUSCLE_PENALTY for n in names]
        )
        damping = np.diag(weights * scale)

        def aim(model: np.ndarray, base: _Round, trust: float) -> np.ndarray:
            # Gauss-Newton on the affine model about the base equilibrium, the step damped by
            # ``trust`` (Levenberg-Marquardt, each amount scaled by its column of the model).
            step_cost = trust * np.diag(np.linalg.norm(model, axis=0) + 1e-12 * scale)
            system = np.vstack([model, damping, step_cost])
            rhs = np.concatenate(
                [
                    target - base.move + model @ base.amounts,
                    np.zeros(len(names)),
                    step_cost @ base.amounts,
                ]
            )
            return lsq_linear(system, rhs, bounds=(lower, upper)).x

        # The fit minimises the miss plus the amounts' cost over the nonlinear equilibria:
        # Levenberg-Marquardt on the linearised responses, the model corrected after each round by
        # what its equilibrium really did (Broyden's secant update from the base). The base is
        # the best equilibrium so far, rest included (a round worse than doing nothing is a
        # failed step: the next is shorter), and each round starts from its nodes. Rounds stop
        # when a move is close enough to the target, when the next would change it by little
        # (with the amounts' cost the fit never aims exactly), or after FIT_STALE rounds without
        # progress.
        length = float(np.linalg.norm(target))
        model = jacobian.copy()
        base = _Round(np.zeros(len(names)), np.zeros(3), length**2)
        if start is not None and start.names == names:
            model = start.model.copy()
            miss = float(np.linalg.norm(target - start.move))
            cost = miss**2 + float(np.sum((damping @ start.amounts) ** 2))
            base = _Round(start.amounts, start.move, cost, start.field, start.nodes, start.stats)
        best, trust, stale, spent = None, 0.0, 0, 0
        amounts = aim(model, base, trust)
        for _ in range(FIT_ROUNDS):
            field_ = self.solve(*_split(names, amounts), start=base.nodes)
            move = field_[vertex]
            miss = float(np.linalg.norm(target - move))
            cost = miss**2 + float(np.sum((damping @ amounts) ** 2))
            spent += a.last_stats.steps
            if not a.last_stats.converged:
                cost = np.inf  # a key only from an equilibrium, if any round reaches one
            this = _Round(amounts, move, cost, field_, a.last_nodes, a.last_stats)
            if best is None or cost < best.cost:
                best = this
            if np.isfinite(cost) and _close_enough(move, target):
                break
            step, change = amounts - base.amounts, move - base.move
            if step @ step > 0:
                model = model + np.outer(change - model @ step, step) / (step @ step)
            stale = 0 if cost < base.cost * (1 - FIT_PROGRESS) else stale + 1
            if cost < base.cost:
                base, trust = this, trust / 4
            else:
                trust = max(4 * trust, FIT_TRUST)
            if stale >= FIT_STALE or spent >= FIT_STEP_BUDGET:
                break
            amounts = aim(model, base, trust)
            if np.linalg.norm(model @ (amounts - base.amounts)) < FIT_STEP * length:
                break
        # The best equilibrium of the rounds is the key (and the anatomy's last result).
        amounts, field_ = best.amounts, best.field
        a.last_nodes, a.last_stats = best.nodes, best.stats
        muscles, jaw = _split(names, amounts)
        # Who did the move along the target, by the model as the equilibria corrected it.
        along = target @ (model * amounts) / length**2
        guided, anatomical = float(along[-3:].sum()), float(along[:-3].sum())
        share = guided / (guided + anatomical) if guided + anatomical > 0 else 1.0
        return Fit(
            muscles, jaw, field_, share, names, amounts, best.move, model, best.nodes, best.stats
        )


#: How far from the teeth and tongue (at rest, x MW0) the full skin is tested against them: the
#: jaw's widest opening moves the lower teeth about a third of MW0.
MOUTH_REACH = 0.5


def _within_reach(skin: Part, mouth: list[Part], mw0: float) -> tuple[np.ndarray, np.ndarray]:
    """(vertices, triangles) of the skin's triangles with a corner within `MOUTH_REACH` x MW0 of
    the teeth or tongue: the vertices (indices into the skin) and the triangles over them."""
    if not mouth:
        return np.zeros(0, np.int64), np.zeros((0, 3), np.int64)
    from scipy.spatial import cKDTree

    distance, _ = cKDTree(np.concatenate([p.vertices for p in mouth])).query(skin.vertices)
    near = distance < MOUTH_REACH * mw0
    triangles = skin.triangles[near[skin.triangles].any(axis=1)]
    vertices = np.unique(triangles)
    index = np.full(len(skin), -1, np.int64)
    index[vertices] = np.arange(len(vertices))
    return vertices, index[triangles]


def _close_enough(move: np.ndarray, target: np.ndarray) -> bool:
    """A move is as good as the target when it is along its direction (within FIT_ANGLE) and of
    about its length (within FIT_LENGTH): the key's reference value is its achieved move."""
    length = float(np.linalg.norm(target))
    along = float(move @ target) / length
    across = float(np.linalg.norm(move - along * target / length))
    return across < np.tan(np.radians(FIT_ANGLE)) * along and abs(along / length - 1) < FIT_LENGTH


class _Round(NamedTuple):
    """One equilibrium of a fit (rest is one too: no field, no nodes)."""

    amounts: np.ndarray
    move: np.ndarray  # of the feature point
    cost: float  # squared miss plus the amounts' cost
    field: np.ndarray | None = None
    nodes: np.ndarray | None = None
    stats: SolveStats | None = None


@dataclass
class Fit:
    """A fitted key: its amounts by name, its skin displacement, and what a fit of the next key
    up the range starts from (the amounts in the fit's order, the point's move, the corrected
    linear model, the equilibrium's nodes)."""

    muscles: dict[str, float]
    jaw: dict[str, float]
    field: np.ndarray
    guide_share: float
    names: list[str] = field(default_factory=list)
    amounts: np.ndarray | None = None
    move: np.ndarray | None = None
    model: np.ndarray | None = None
    nodes: np.ndarray | None = None
    stats: SolveStats | None = None


def _split(names: list[str], amounts: np.ndarray) -> tuple[dict, dict]:
    muscles = {n: float(a) for n, a in zip(names, amounts, strict=True) if not n.startswith("jaw:")}
    jaw = {n[4:]: float(a) for n, a in zip(names, amounts, strict=True) if n.startswith("jaw:")}
    return muscles, jaw


def synthesize(
    inputs: BuildInputs,
    params: BuilderParams | None = None,
    *,
    allow_missing: bool = False,
    faps: list[int] | None = None,
    high_level: bool = True,
    progress: Callable[[str], None] | None = None,
    jobs: int | None = None,
    lattice: int | None = None,
) -> tuple[AnimatableFaceModel, BuildReport]:
    """Build the AFM of ``inputs`` (see the module's docstring); ``faps`` limits the FAPs built,
    ``high_level=False`` leaves out visemes and expressions (for quick builds). ``jobs`` worker
    processes build the targets (`workers`; default: the CPUs, up to 4), with the same result
    for any number of them; ``progress`` is called with each target's label as it is done.

    The simulation runs on a lattice of about ``lattice`` skin vertices (default
    `lattice.default_size`, from the skin's area in MW0; 0: on the skin as it is), a simplified
    copy of the skin, and each target is carried to the full skin by the lattice's embedding
    (`afm.builder.lattice`)."""
    jobs = default_jobs() if jobs is None else jobs
    say = progress or (lambda label: None)
    report = BuildReport(vertices=len(inputs.skin))
    start = time.perf_counter()
    full = inputs
    inputs, carrier = simplify_inputs(full, lattice)
    report.lattice = len(inputs.skin)
    if carrier is not None:
        report.notes.append(
            f"simulated on a lattice of {carrier.size} of the skin's {carrier.full_vertices} "
            f"vertices (simplified and embedded in {carrier.seconds:.1f} s)"
        )
    anatomy = inputs.anatomy(params, allow_missing=allow_missing)
    report.tb = anatomy.build_seconds
    report.notes += list(inputs.notes)
    for muscle, points in anatomy.skipped_muscles.items():
        report.notes.append(f"left out {muscle}: needs {', '.join(points)}")
    synth = Synthesizer(anatomy, inputs.broken_triangles, inputs.mouth(), carrier, full.skin)
    skin = inputs.skin
    fdps = inputs.fdps
    mw = anatomy.fapu.MW0
    threshold = 1e-4 * mw

    tasks = []
    for number, action in sorted(FAP_ACTIONS.items()):
        if faps is not None and number not in faps:
            continue
        point = fapstream.FAPS[number].feature_point
        if point not in fdps or fdps[point][0] != skin.name:
            report.unsupported[number] = f"feature point {point} is not on the skin"
            continue
        directions = [(1, action.positive), (-1, action.negative)]
        tasks.append(_FapTask(number, action.reference, directions, fdps[point][1], threshold))
    # What nearly every target needs, worked out once before the workers fork.
    synth.prepare()

    fap_targets: dict[int, list[MorphKey]] = {}
    for task, built in zip(tasks, in_order(_fap_keys, synth, tasks, jobs), strict=True):
        number = task.number
        keys = []
        for key_report, key in built:
            report.keys.append(key_report)
            if key is not None:
                keys.append(key)
        say(f"FAP {number} {fapstream.FAPS[number].name}")
        if keys:
            fap_targets[number] = keys
        else:
            reasons = "; ".join(k.reason for k in report.keys if k.fap == number)
            report.unsupported[number] = reasons or "no actuator"
    for number, reason in CANNOT.items():
        report.unsupported.setdefault(number, reason)

    targets = {"viseme": {}, "expression": {}}
    if high_level:
        tasks = [_HighLevelTask("viseme", n, c, threshold) for n, c in VISEMES.items()]
        tasks += [_HighLevelTask("expression", n, c, threshold) for n, c in EXPRESSIONS.items()]
        for task, (target, entry) in zip(
            tasks, in_order(_high_level_target, synth, tasks, jobs), strict=True
        ):
            say(f"{task.what} {task.number} {entry['name']}")
            targets[task.what][task.number] = target
            report.high_level.append(entry)
    visemes, expressions = targets["viseme"], targets["expression"]
    rigid, jaw, head_pivot = _rigid_parts(synth, inputs, report)
    if carrier is not None:
        fap_targets = {
            n: [carrier.carry(k, threshold) for k in keys] for n, keys in fap_targets.items()
        }
        visemes = {n: carrier.carry(t, threshold) for n, t in visemes.items()}
        expressions = {n: carrier.carry(t, threshold) for n, t in expressions.items()}
    report.tafm = time.perf_counter() - start - report.tb

    model = AnimatableFaceModel(
        parts=list(full.parts.values()),
        fdps=full.fdps,
        fapu=anatomy.fapu,
        fap_targets=fap_targets,
        visemes=visemes,
        expressions=expressions,
        rigid=rigid,
        jaw=jaw,
        head_pivot=head_pivot,
        unsupported={
            n: r
            for n, r in report.unsupported.items()
            if n not in fap_targets and n not in {c.fap for c in rigid}
        },
        provenance={
            "tool": f"afmplay {_version()} afm build",
            "source": inputs.source,
            "source_sha256": inputs.sha256,
            "builder": anatomy.params.as_dict(),
            "lattice": report.lattice,
            "tb_seconds": round(report.tb, 3),
            "tafm_seconds": round(report.tafm, 3),
        },
    )
    return model, report


def _version() -> str:
    import afm

    return afm.__version__


def _checks(synth: Synthesizer, nodes: np.ndarray, jaw: dict) -> dict:
    """What must not happen in a target (the lattice ``nodes`` at equilibrium, with the jaw
    amounts ``jaw``): triangles turned over, tissue inside bone, teeth or an eye, teeth or tongue
    through the skin."""
    a = synth.anatomy
    skin = a.skin
    moved = a.skin_positions(nodes)
    before = _triangle_normals(skin.vertices, skin.triangles)
    after = _triangle_normals(moved, skin.triangles)
    # A sliver of next to no area has no orientation to lose (meshes made by others have some).
    area = np.linalg.norm(before, axis=1)
    real = area > 1e-2 * np.median(area)
    real[synth.broken_triangles] = False
    tolerance = 1e-3 * a.fapu.MW0
    return {
        "inverted_triangles": int((((before * after).sum(axis=1) < 0) & real).sum()),
        "inside_skull": int(len(a.inside_skull(nodes, tolerance, synth.pose(jaw)))),
        "inside_eyes": int(len(a.inside_eyes(nodes, tolerance))),
        "teeth_through_skin": synth.teeth_through_skin(moved, jaw),
    }


def _triangle_normals(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    v = np.asarray(vertices, dtype=np.float64)
    return np.cross(
        v[triangles[:, 1]] - v[triangles[:, 0]], v[triangles[:, 2]] - v[triangles[:, 0]]
    )


class _FapTask(NamedTuple):
    number: int
    reference: float  # the reference value asked, in FAP units
    directions: list  # (sign, actuators or None) for + and -
    vertex: int  # the feature point's skin vertex
    threshold: float  # displacements below it are left out of the target


def _fap_keys(synth: Synthesizer, task: _FapTask) -> list[tuple[KeyReport, MorphKey | None]]:
    """The keys of one FAP: for each direction that has actuators, its keys up the range."""
    out = []
    for sign, actuators in task.directions:
        if actuators is not None:
            out += _direction_keys(synth, task, sign, actuators)
    return out


def _direction_keys(
    synth: Synthesizer, task: _FapTask, sign: int, actuators: Actuators
) -> list[tuple[KeyReport, MorphKey | None]]:
    """The keys of one direction of a FAP: at the reference value asked, then up the FAP's range
    (`mapping.key_ladder`), each fitted from the last one's equilibrium. The climb stops where
    the anatomy saturates (a key that would move the feature point less than `MIN_GAIN` further
    than the last: the muscles at their limits, the tissue stiffened) or where a stronger key
    fails its checks; that attempt is reported, not kept, and the value half-way to it is tried
    once (the jaw of the sample head opened to 365 units and failed at 800 with the teeth through
    the lip; 580 passes). Beyond the strongest key the player holds its shape."""
    out = []
    ladder = key_ladder(task.number, sign, task.reference)
    report, key, fit = _build_key(
        synth, task.number, sign, ladder[0], actuators, task.vertex, task.threshold
    )
    out.append((report, key))
    for requested in ladder[1:]:
        if key is None:
            break
        last, last_fit = key, fit
        report, key, fit = _attempt_key(
            synth, task.number, sign, requested, actuators, task.vertex, task.threshold, fit
        )
        if key is None and report.reason.startswith(RETRY):
            out.append((report, key))
            between = (abs(last.reference) + requested) / 2
            report, key, fit = _attempt_key(
                synth, task.number, sign, between, actuators, task.vertex, task.threshold, last_fit
            )
            ladder_ends = True
        else:
            ladder_ends = False
        if key is not None and abs(key.reference) < (1 + MIN_GAIN) * abs(last.reference):
            report.supported, key = False, None
            report.reason = (
                f"saturated: {report.reference:g} units, hardly more than the key at "
                f"{last.reference:g}"
            )
        out.append((report, key))
        if ladder_ends:
            break
    return out


def _build_key(synth: Synthesizer, number, sign, requested, actuators, vertex, threshold):
    """The first key of a direction; when the equilibrium folds the skin, enters bone or an eye,
    or does not converge, it is tried once more at half the reference value."""
    report, key, fit = _attempt_key(synth, number, sign, requested, actuators, vertex, threshold)
    if key is None and report.reason.startswith(RETRY):
        first = report
        report, key, fit = _attempt_key(
            synth, number, sign, requested / 2, actuators, vertex, threshold
        )
        report.equilibria += first.equilibria
        report.newton_steps += first.newton_steps
        report.seconds += first.seconds
    return report, key, fit


RETRY = "the equilibrium"


def _attempt_key(
    synth: Synthesizer, number, sign, requested, actuators, vertex, threshold, start=None
):
    fap = fapstream.FAPS[number]
    unit = synth.anatomy.fapu.unit(number)
    direction = sign * np.asarray(fap.direction)
    target = requested * unit * direction
    started = time.perf_counter()
    work = synth.equilibria, synth.newton_steps
    fit = synth.fit(vertex, target, actuators, start)
    muscles, jaw, field_ = fit.muscles, fit.jaw, fit.field
    stats = synth.anatomy.last_stats
    achieved = field_[vertex]
    length = float(np.linalg.norm(achieved))
    along = float(achieved @ direction)
    angle = float(np.degrees(np.arccos(np.clip(along / max(length, 1e-300), -1, 1))))
    reference = round(along / unit)
    report = KeyReport(
        fap=number,
        name=fap.name,
        sign=sign,
        supported=False,
        requested_reference=sign * requested,
        reference=sign * reference,
        expected=(reference * unit * direction).tolist(),
        achieved=achieved.tolist(),
        ratio=length / max(abs(reference) * unit, 1e-300),
        angle=angle,
        muscles={m: round(c, 4) for m, c in muscles.items() if not m.startswith("guide:")},
        guide_share=round(fit.guide_share, 3),
        jaw={k: round(v, 5) for k, v in jaw.items()},
        dynamic_nodes=stats.dynamic_nodes if stats else 0,
        seconds=time.perf_counter() - started,
        equilibria=synth.equilibria - work[0],
        newton_steps=synth.newton_steps - work[1],
        converged=bool(stats.converged) if stats else True,
        **_checks(synth, synth.anatomy.last_nodes, jaw),
    )
    if not report.converged:
        report.reason = f"{RETRY} was not reached within the solver's steps"
        return report, None, fit
    if (
        report.inverted_triangles
        or report.inside_skull
        or report.inside_eyes
        or report.teeth_through_skin
    ):
        report.reason = (
            f"{RETRY} folds {report.inverted_triangles} triangles, puts {report.inside_skull} "
            f"nodes in bone or teeth and {report.inside_eyes} in an eye, and "
            f"{report.teeth_through_skin} teeth triangles through the skin"
        )
        return report, None, fit
    if not any(report.muscles.values()) and not any(report.jaw.values()):
        report.reason = (
            f"no muscle and no jaw motion moves feature point {fap.feature_point} this way "
            "(guide forces alone would)"
        )
        return report, None, fit
    if angle > max_angle(number):
        report.reason = (
            f"the anatomy moves feature point {fap.feature_point} {angle:.0f} degrees "
            "off the FAP's direction"
        )
        return report, None, fit
    if reference < MIN_SHARE * requested:
        report.reason = (
            f"the anatomy moves {fap.feature_point} by {reference} of the {requested:g} units asked"
        )
        return report, None, fit
    report.supported = True
    key = MorphKey(
        {synth.anatomy.skin.name: Displacement.from_dense(field_, threshold)},
        jaw=synth.jaw_amounts(jaw),
        reference=sign * reference,
    )
    return report, key, fit


class _HighLevelTask(NamedTuple):
    what: str  # "viseme" or "expression"
    number: int
    configuration: Configuration
    threshold: float


class _Equilibrium(NamedTuple):
    """A high-level configuration's equilibrium at one strength."""

    strength: float
    nodes: np.ndarray
    converged: bool


HIGH_LEVEL_STRENGTHS = (1.0, 0.5, 0.25)  # the solves a configuration may take, strongest first


def _high_level_target(synth: Synthesizer, task: _HighLevelTask) -> tuple[MorphTarget, dict]:
    """One viseme or expression: its target and its entry in the report.

    A configuration that folds the skin or enters bone on this mesh is played at a lesser
    strength, never taken as it is: the strongest equilibrium that passes the checks, among
    the solves at full, half and a quarter strength and the load increments each solve went
    through (equilibria of the configuration at fractions of that strength: what a slowly
    growing contraction passes through). A solve is only made if it could be stronger than
    the best so far. If none passes, the weakest solve is taken and the report says what is wrong.
    """
    what, number, configuration, threshold = task
    a = synth.anatomy
    muscles = {m: c for m, c in configuration.muscles.items() if m in a.muscles}
    name = (fapstream.VISEMES if what == "viseme" else fapstream.EXPRESSIONS)[number].name
    started = time.perf_counter()
    work = synth.equilibria, synth.newton_steps

    def jaw_at(strength: float) -> dict[str, float]:
        return (
            {"open": configuration.jaw_open * strength} if configuration.jaw_open and a.jaw else {}
        )

    def passes(candidate: _Equilibrium) -> bool:
        checks = _checks(synth, candidate.nodes, jaw_at(candidate.strength))
        return candidate.converged and not any(checks.values())

    best: _Equilibrium | None = None  # the strongest that passes
    for strength in HIGH_LEVEL_STRENGTHS:
        if best is not None and best.strength >= strength:
            break
        synth.solve({m: c * strength for m, c in muscles.items()}, jaw_at(strength))
        last = _Equilibrium(strength, a.last_nodes, bool(a.last_stats.converged))
        increments = [
            _Equilibrium(strength * f, nodes, True)
            for f, nodes in reversed(a.last_increments)
            if f < 1.0
        ]
        for candidate in [last, *increments]:  # strongest first
            if best is not None and candidate.strength <= best.strength:
                break
            if passes(candidate):
                best = candidate
                break
    chosen = best or last
    jaw = jaw_at(chosen.strength)
    field_ = a.skin_positions(chosen.nodes) - a.skin.vertices
    target = MorphTarget(
        {a.skin.name: Displacement.from_dense(field_, threshold)}, jaw=synth.jaw_amounts(jaw)
    )
    entry = {
        "kind": what,
        "number": number,
        "name": name,
        "description": configuration.description,
        "muscles": {m: c * chosen.strength for m, c in muscles.items()},
        "jaw_open": jaw.get("open", 0.0),
        "seconds": round(time.perf_counter() - started, 3),
        "equilibria": synth.equilibria - work[0],
        "newton_steps": synth.newton_steps - work[1],
        "converged": chosen.converged,
        "strength": round(chosen.strength, 4),
        **_checks(synth, chosen.nodes, jaw),
    }
    return target, entry


def _rigid_parts(synth: Synthesizer, inputs: BuildInputs, report: BuildReport):
    """Eyeballs turn about their centres, the lower teeth and tongue ride on the jaw (every
    target's jaw moves them, `afm.JawJoint`), the head turns."""
    from afm.builder.geometry import fit_sphere

    anatomy = synth.anatomy
    channels: list[RigidChannel] = []
    fapu = anatomy.fapu
    for part in inputs.parts.values():
        if part.role in ("eye_l", "eye_r"):
            centre, _ = fit_sphere(part.vertices)
            side = 0 if part.role == "eye_l" else 1  # the right eye's FAP follows the left's
            channels += [
                RigidChannel(
                    23 + side, part.name, "rotate", (0, 1, 0), fapstream.ANGLE_UNIT, tuple(centre)
                ),
                RigidChannel(
                    25 + side, part.name, "rotate", (1, 0, 0), fapstream.ANGLE_UNIT, tuple(centre)
                ),
                RigidChannel(27 + side, part.name, "translate", (0, 0, 1), fapu.unit(27 + side)),
            ]
    for channel in channels:
        report.rigid.append(asdict(channel))
    jaw = None
    if anatomy.jaw is not None and synth.riders:
        jaw = anatomy.jaw.joint(tuple(p.name for p in synth.riders))
        report.rigid.append({"jaw": asdict(jaw)})
    head_pivot = _head_pivot(inputs, anatomy)
    if head_pivot is None:
        for number in (48, 49, 50):
            report.unsupported[number] = "no pivot for head rotation (needs 7.1 or the ear points)"
    return channels, jaw, head_pivot


def _head_pivot(inputs: BuildInputs, anatomy: Anatomy) -> np.ndarray | None:
    """FDP 7.1 (top of the spine) taken into the neck: at its height, half-way through the neck
    from the back; or, without it, below the ear points at the height of the jaw corners."""
    points = inputs.points
    skin = inputs.skin.vertices.astype(np.float64)
    if "7.1" in points:
        spine = points["7.1"]
        near = np.abs(skin[:, 1] - spine[1]) < 0.1 * anatomy.fapu.MW0
        front = skin[near, 2].max() if near.any() else spine[2]
        return np.array([0.0, spine[1], 0.5 * (spine[2] + front)])
    ears = [points[p] for p in ("10.7", "10.8", "10.9", "10.10") if p in points]
    corners = [points[p] for p in ("2.13", "2.14") if p in points]
    if ears and corners:
        return np.array([0.0, np.mean([c[1] for c in corners]), np.mean([e[2] for e in ears])])
    return None
