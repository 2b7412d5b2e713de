"""The muscle map of the paper (its Tables 1 and 2): 22 linear muscles after Waters, 3 sphincters.

Key points come from the feature points by the tables below, then each is mapped to the nearest
node of its layer (paper 3.2): attachments of linear muscles to the skull layer, insertions to
the dermal layer, sphincter key points to the hypodermal layer (the epicentre stays a point).

A contraction produces forces on the nodes in the muscle's zone of influence, not displacements:
a linear muscle pulls each node towards its attachment, weighted by Waters' angular and radial
cosine fall-offs; a sphincter pulls towards its epicentre inside its ellipse (equation 1). The
skin moves because the solver finds the new equilibrium.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from afm.builder.skull import AnchorPull

Points = Mapping[str, np.ndarray]


def _at(name: str) -> Callable[[Points], np.ndarray]:
    return lambda p: p[name]


def _towards(base: str, other: str, fraction: float) -> Callable[[Points], np.ndarray]:
    """``base + fraction * (other - base)``: the tables' additions of position vectors."""
    return lambda p: p[base] + fraction * (p[other] - p[base])


def _beyond(base: str, away_from: str) -> Callable[[Points], np.ndarray]:
    """``base + (base - away_from)``: the point mirrored through ``base``."""
    return lambda p: p[base] + (p[base] - p[away_from])


def _mentalis(
    depressor_attachment: Callable[[Points], np.ndarray],
) -> Callable[[Points], np.ndarray]:
    """Table 1's mentalis attachment: ``2.1 + (2.1 - m)`` with m the *other* side's depressor
    anguli attachment, which lands on this side, below the chin."""
    return lambda p: p["2.1"] + (p["2.1"] - depressor_attachment(p))


@dataclass(frozen=True)
class LinearMuscleSpec:
    name: str
    kind: str  # key in MuscleParams.width
    attachment: Callable[[Points], np.ndarray]
    insertion: Callable[[Points], np.ndarray]
    needs: tuple[str, ...]


@dataclass(frozen=True)
class SphincterSpec:
    name: str
    semi_minor: str  # the point the semi-minor (vertical) axis reaches
    semi_major: str  # the point the semi-major (horizontal) axis reaches
    epicentre: Callable[[Points], np.ndarray]
    needs: tuple[str, ...]


_depressor_l = _beyond("8.3", "9.1")
_depressor_r = _beyond("8.4", "9.2")

# Table 1 of the paper, left (+x, the face's own left) and right. Fixes of the table's typos:
# - right frontalis (inner): the paper writes 11.1 + 1/6 (11.3 - 11.1) for both sides; 11.3 is the
#   left hairline point, so the right muscle uses 11.2;
# - right risorius: the paper attaches it at 5.4 (the right cheek bone, the zygomaticus major's
#   attachment); the risorius runs from the cheek centre, so the right one attaches at 5.2 as
#   the left one does at 5.1.
LINEAR_MUSCLES: tuple[LinearMuscleSpec, ...] = (
    LinearMuscleSpec("frontalis_inner_l", "frontalis_inner", _towards("11.1", "11.3", 1 / 6), _at("4.1"), ("11.1", "11.3", "4.1")),
    LinearMuscleSpec("frontalis_inner_r", "frontalis_inner", _towards("11.1", "11.2", 1 / 6), _at("4.2"), ("11.1", "11.2", "4.2")),
    LinearMuscleSpec("frontalis_major_l", "frontalis_major", _towards("11.1", "11.3", 1 / 3), _at("4.3"), ("11.1", "11.3", "4.3")),
    LinearMuscleSpec("frontalis_major_r", "frontalis_major", _towards("11.1", "11.2", 1 / 3), _at("4.4"), ("11.1", "11.2", "4.4")),
    LinearMuscleSpec("frontalis_outer_l", "frontalis_outer", _towards("11.1", "11.3", 2 / 3), _at("4.5"), ("11.1", "11.3", "4.5")),
    LinearMuscleSpec("frontalis_outer_r", "frontalis_outer", _towards("11.1", "11.2", 2 / 3), _at("4.6"), ("11.1", "11.2", "4.6")),
    LinearMuscleSpec("corrugator_l", "corrugator", _at("4.3"), _beyond("4.3", "4.1"), ("4.3", "4.1")),
    LinearMuscleSpec("corrugator_r", "corrugator", _at("4.4"), _beyond("4.4", "4.2"), ("4.4", "4.2")),
    LinearMuscleSpec("nasalis_l", "nasalis", _at("9.7"), _at("9.1"), ("9.7", "9.1")),
    LinearMuscleSpec("nasalis_r", "nasalis", _at("9.6"), _at("9.2"), ("9.6", "9.2")),
    LinearMuscleSpec("upper_lip_l", "upper_lip", _towards("9.5", "9.15", 0.5), _at("8.10"), ("9.5", "9.15", "8.10")),
    LinearMuscleSpec("upper_lip_r", "upper_lip", _towards("9.4", "9.15", 0.5), _at("8.9"), ("9.4", "9.15", "8.9")),
    LinearMuscleSpec("zygomaticus_minor_l", "zygomaticus_minor", _at("3.9"), _towards("8.5", "2.6", 0.5), ("3.9", "8.5", "2.6")),
    LinearMuscleSpec("zygomaticus_minor_r", "zygomaticus_minor", _at("3.10"), _towards("8.6", "2.7", 0.5), ("3.10", "8.6", "2.7")),
    LinearMuscleSpec("zygomaticus_major_l", "zygomaticus_major", _at("5.3"), _at("8.3"), ("5.3", "8.3")),
    LinearMuscleSpec("zygomaticus_major_r", "zygomaticus_major", _at("5.4"), _at("8.4"), ("5.4", "8.4")),
    LinearMuscleSpec("risorius_l", "risorius", _at("5.1"), _at("8.3"), ("5.1", "8.3")),
    LinearMuscleSpec("risorius_r", "risorius", _at("5.2"), _at("8.4"), ("5.2", "8.4")),
    LinearMuscleSpec("depressor_anguli_l", "depressor_anguli", _depressor_l, _at("8.3"), ("8.3", "9.1")),
    LinearMuscleSpec("depressor_anguli_r", "depressor_anguli", _depressor_r, _at("8.4"), ("8.4", "9.2")),
    LinearMuscleSpec("mentalis_l", "mentalis", _mentalis(_depressor_r), _at("2.8"), ("2.1", "8.4", "9.2", "2.8")),
    LinearMuscleSpec("mentalis_r", "mentalis", _mentalis(_depressor_l), _at("2.9"), ("2.1", "8.3", "9.1", "2.9")),
)  # fmt: skip

# Table 2. Fix: the paper puts the orbicularis oris epicentre at (8.2 + 8.3) / 2, between the lower
# lip and the left corner; a sphincter round the mouth is centred on the mouth, so the epicentre
# is the mean of 8.1, 8.2 (upper and lower lip middles) and 8.3, 8.4 (the corners).
SPHINCTERS: tuple[SphincterSpec, ...] = (
    SphincterSpec("orbicularis_oculi_l", "3.9", "3.7", _at("3.5"), ("3.9", "3.7", "3.5")),
    SphincterSpec("orbicularis_oculi_r", "3.10", "3.12", _at("3.6"), ("3.10", "3.12", "3.6")),
    SphincterSpec(
        "orbicularis_oris",
        "8.2",
        "8.3",
        lambda p: (p["8.1"] + p["8.2"] + p["8.3"] + p["8.4"]) / 4.0,
        ("8.1", "8.2", "8.3", "8.4"),
    ),
)

MUSCLE_NAMES: tuple[str, ...] = tuple(m.name for m in LINEAR_MUSCLES) + tuple(
    s.name for s in SPHINCTERS
)

# Muscles whose zones are lips and cheeks: skin there is not tied to bone (paper 3.3).
LIP_AND_CHEEK_MUSCLES = frozenset(
    {
        "upper_lip_l",
        "upper_lip_r",
        "zygomaticus_minor_l",
        "zygomaticus_minor_r",
        "zygomaticus_major_l",
        "zygomaticus_major_r",
        "risorius_l",
        "risorius_r",
        "depressor_anguli_l",
        "depressor_anguli_r",
        "orbicularis_oris",
    }
)
# Eyelids have an eyeball beneath them, not bone.
EYELID_MUSCLES = frozenset({"orbicularis_oculi_l", "orbicularis_oculi_r"})


def missing_points(points: Points) -> dict[str, list[str]]:
    """Muscle name -> the feature points it needs that are not given."""
    out = {}
    for spec in (*LINEAR_MUSCLES, *SPHINCTERS):
        lacking = [p for p in spec.needs if p not in points]
        if lacking:
            out[spec.name] = lacking
    return out


@dataclass
class LinearMuscle:
    """A Waters linear muscle placed on the lattice.

    ``attachment`` is a skull-layer node, ``insertion`` a dermal node; ``nodes`` are the nodes it
    pulls (dermal and hypodermal layers) with their fall-off ``weights`` (area-weighted).
    """

    name: str
    attachment: int
    insertion: int
    attachment_position: np.ndarray
    insertion_position: np.ndarray
    width: float  # half-width of the zone at the insertion (model units)
    nodes: np.ndarray
    weights: np.ndarray

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.insertion_position - self.attachment_position))

    def forces(self, positions: np.ndarray, contraction: float) -> tuple[np.ndarray, np.ndarray]:
        """(nodes, (n, 3) forces): each zone node pulled towards the attachment."""
        towards = self.attachment_position - positions[self.nodes]
        length = np.linalg.norm(towards, axis=1, keepdims=True)
        return self.nodes, contraction * self.weights[:, None] * towards / np.maximum(length, 1e-12)

    def energy(self, positions: np.ndarray, contraction: float) -> float:
        """The pull's potential: a constant pull towards a point is the gradient of the distance."""
        length = np.linalg.norm(self.attachment_position - positions[self.nodes], axis=1)
        return float(contraction * (self.weights * length).sum())

    def stiffness(self, positions: np.ndarray, contraction: float) -> tuple[np.ndarray, np.ndarray]:
        """(nodes, (n, 3, 3) blocks of -d force / d position): a pull of strength T towards a
        point at distance L resists sideways moves with stiffness T / L, like a taut string."""
        towards = self.attachment_position - positions[self.nodes]
        return self.nodes, _string_stiffness(towards, contraction * self.weights, 0.0)


#: Within this fraction of its semi-minor axis from the epicentre a sphincter's pull fades to zero.
SPHINCTER_CORE = 0.5
#: A muscle's zone keeps the nodes it pulls with a weight (at most 1) above this: lighter ones
#: would cost work in every solve for no visible pull.
LEAST_WEIGHT = 1e-3


@dataclass
class SphincterMuscle:
    """An elliptic sphincter (equation 1) pulling towards its epicentre in the x-y plane.

    The pull has the muscle's full strength down to `SPHINCTER_CORE` of the semi-minor axis from
    the epicentre and falls linearly to zero at it: ring fibres drawn nearly shut can shorten no
    further (a muscle's force falls far below its rest length). A constant pull would turn about
    at the epicentre, a force field with a kink there in which the equilibrium solver chatters
    instead of converging (the eyelids' sphincter did: nodes behind the lids lie a few
    millimetres from the pupil).
    """

    name: str
    epicentre: np.ndarray
    semi_major: float
    semi_minor: float
    nodes: np.ndarray
    weights: np.ndarray

    def _towards(self, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        towards = self.epicentre - positions[self.nodes]
        towards[:, 2] = 0.0
        return towards, np.linalg.norm(towards, axis=1), SPHINCTER_CORE * self.semi_minor

    def forces(self, positions: np.ndarray, contraction: float) -> tuple[np.ndarray, np.ndarray]:
        towards, length, core = self._towards(positions)
        pull = contraction * self.weights / np.maximum(length, core)
        return self.nodes, pull[:, None] * towards

    def energy(self, positions: np.ndarray, contraction: float) -> float:
        """The pull's potential: the in-plane distance to the epicentre, quadratic in the core."""
        _, length, core = self._towards(positions)
        far = np.where(length > core, length - 0.5 * core, 0.5 * length**2 / core)
        return float(contraction * (self.weights * far).sum())

    def stiffness(self, positions: np.ndarray, contraction: float) -> tuple[np.ndarray, np.ndarray]:
        """(nodes, (n, 3, 3) blocks of -d force / d position), in the x-y plane only."""
        towards, _, core = self._towards(positions)
        return self.nodes, _string_stiffness(towards, contraction * self.weights, core, planar=True)


@dataclass
class GuideForce:
    """A push on the skin round one feature point, in a fixed direction.

    Not a muscle: the build uses it where the 25-muscle map has no muscle for a FAP's direction
    (it lacks, for example, the levator palpebrae, the depressor labii inferioris, the buccinator),
    as a finger pressing on the face would. The skin still moves to the lattice's equilibrium, so
    the deformation around the point is the tissue's own; the build report says how much of each
    target such guidance contributes.
    """

    name: str
    direction: np.ndarray
    radius: float
    nodes: np.ndarray
    weights: np.ndarray

    def forces(self, positions: np.ndarray, contraction: float) -> tuple[np.ndarray, np.ndarray]:
        return self.nodes, contraction * self.weights[:, None] * self.direction[None, :]

    def energy(self, positions: np.ndarray, contraction: float) -> float:
        return -float(contraction * (self.weights * (positions[self.nodes] @ self.direction)).sum())

    def stiffness(self, positions: np.ndarray, contraction: float) -> tuple[np.ndarray, np.ndarray]:
        """A push in a fixed direction does not change as the skin moves: no stiffness."""
        return self.nodes[:0], np.zeros((0, 3, 3))


def _string_stiffness(
    towards: np.ndarray, strength: np.ndarray, core: float, planar: bool = False
) -> np.ndarray:
    """(n, 3, 3) blocks of -d f / d x for f = strength * t / max(|t|, core), t = target - x
    (in the x-y plane if ``planar``): (strength / |t|) (I - u u^T) outside the core, where the
    pull's size is constant and only its direction turns, and (strength / core) I inside it."""
    length = np.linalg.norm(towards, axis=1)
    u = towards / np.maximum(length, 1e-12)[:, None]
    plane = np.diag([1.0, 1.0, 0.0]) if planar else np.eye(3)
    outside = length > core
    turning = plane[None] - u[:, :, None] * u[:, None, :]
    blocks = np.where(outside[:, None, None], turning, plane[None])
    return (strength / np.maximum(length, max(core, 1e-12)))[:, None, None] * blocks


@dataclass
class MuscleLoad:
    """The pull of the active muscles (and guides), each at its contraction, times ``fraction``
    of the load, and of the tissue's anchors to a moving bone (`skull.AnchorPull`, where the
    jaw is at that fraction of its pose): its forces, its potential energy and its stiffness,
    for the solver."""

    active: list[tuple[LinearMuscle | SphincterMuscle | GuideForce, float]]
    fraction: float = 1.0
    anchors: AnchorPull | None = None

    def scaled(self, fraction: float, anchors: AnchorPull | None = None) -> MuscleLoad:
        return MuscleLoad(self.active, fraction, anchors)

    def forces(self, positions: np.ndarray) -> np.ndarray:
        out = np.zeros_like(positions) if self.anchors is None else self.anchors.forces(positions)
        for muscle, contraction in self.active:
            nodes, forces = muscle.forces(positions, contraction * self.fraction)
            np.add.at(out, nodes, forces)
        return out

    def energy(self, positions: np.ndarray) -> float:
        energy = 0.0 if self.anchors is None else self.anchors.energy(positions)
        return energy + sum(m.energy(positions, c * self.fraction) for m, c in self.active)

    def stiffness(self, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(nodes, (n, 3, 3) blocks): -d force / d position at each pulled node (a node may
        appear once per muscle that pulls it)."""
        parts = [m.stiffness(positions, c * self.fraction) for m, c in self.active]
        if self.anchors is not None:
            parts.append(self.anchors.blocks())
        if not parts:
            return np.zeros(0, np.int64), np.zeros((0, 3, 3))
        return np.concatenate([n for n, _ in parts]), np.concatenate([b for _, b in parts])


def linear_zone(
    positions: np.ndarray,
    candidates: np.ndarray,
    attachment: np.ndarray,
    insertion: np.ndarray,
    width_coefficient: float,
    beyond: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Waters' zone of a linear muscle: (nodes, fall-off weights in 0..1).

    Angular sector about the fibre from the attachment with half-angle atan(width coefficient)
    (so the zone is as wide as the coefficient times the fibre length at the insertion), angular
    fall-off cos(pi/2 mu/Omega), radial fall-off cos(pi/2 (1 - D/Rs)) up to the insertion and
    cos(pi/2 (D - Rs)/(Rf - Rs)) beyond it.
    """
    fibre = insertion - attachment
    rs = float(np.linalg.norm(fibre))
    rf = rs * (1.0 + beyond)
    offset = positions[candidates] - attachment
    distance = np.linalg.norm(offset, axis=1)
    cos_mu = offset @ fibre / np.maximum(distance * rs, 1e-12)
    mu = np.arccos(np.clip(cos_mu, -1.0, 1.0))
    omega = np.arctan(width_coefficient)
    inside = (mu < omega) & (distance < rf) & (distance > 0)
    angular = np.cos(0.5 * np.pi * mu / omega)
    radial = np.where(
        distance <= rs,
        np.cos(0.5 * np.pi * (1.0 - distance / rs)),
        np.cos(0.5 * np.pi * (distance - rs) / (rf - rs)),
    )
    weights = angular * radial
    keep = inside & (weights > LEAST_WEIGHT)
    return candidates[keep], weights[keep]


def sphincter_zone(
    positions: np.ndarray,
    candidates: np.ndarray,
    epicentre: np.ndarray,
    semi_major: float,
    semi_minor: float,
    depth: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Equation 1's elliptic zone in x-y, restricted to skin in front of the epicentre.

    The paper looks at x and y only (the gaze is +z); without a limit in z the ellipse would also
    take in the back of the head, so nodes more than ``depth`` x semi-major behind the epicentre
    are left out. Weight sin(pi rho): zero at the centre (the orifice) and at the rim.
    """
    offset = positions[candidates] - epicentre
    rho = np.sqrt((offset[:, 0] / semi_major) ** 2 + (offset[:, 1] / semi_minor) ** 2)
    inside = (rho <= 1.0) & (offset[:, 2] > -depth * semi_major)
    weights = np.sin(np.pi * np.clip(rho, 0.0, 1.0))
    keep = inside & (weights > LEAST_WEIGHT)
    return candidates[keep], weights[keep]
