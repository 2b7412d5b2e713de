"""The builder's parameters, in one place, with the reasons for their defaults.

Lengths are fractions of the face's own measures (ES0, the pupil separation, or MW0, the mouth
width), never absolute units, so that one set of parameters fits a face in millimetres, in metres
or in CANDIDE's units alike. Stiffnesses are relative: only their ratios shape the result, since a
morph target is an equilibrium, and the muscle contraction scale is calibrated per mesh.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field


@dataclass(frozen=True)
class LayerParams:
    """Depth of each inner layer as a fraction of the skull depth, and its spring constants."""

    #: Skull depth below the epidermis, as a fraction of ES0: about 12 mm for a 63 mm ES0, the
    #: soft-tissue thickness over the cheek bones and forehead of an adult.
    skull_depth: float = 0.2
    #: Dermis and hypodermis (muscle layer) depths, as fractions of the skull depth.
    dermis: float = 0.25
    hypodermis: float = 0.6
    #: Where the skin is thin (lips, eyelids, nose), the layers go no deeper than this fraction of
    #: the tissue's thickness along the column, so that they stay inside it.
    thickness_limit: float = 0.45
    #: Low (toe-region) stiffness of each layer's springs, relative to the epidermis (paper 3.1:
    #: epidermis moderately stiff, dermal fat soft, muscle layer in between).
    epidermis_stiffness: float = 1.0
    dermis_stiffness: float = 0.15
    hypodermis_stiffness: float = 0.5
    #: Springs between layers and across prism faces, and from hypodermis to bone.
    column_stiffness: float = 0.4
    diagonal_stiffness: float = 0.2
    bone_stiffness: float = 0.8
    #: Volume preservation (Lee, Terzopoulos and Waters): the bulk modulus of each tetrahedron,
    #: relative to the epidermis modulus.
    bulk_modulus: float = 2.0
    #: Bending rigidity of the epidermis (`tissue.Hinges`): a thin plate's E t^3 / 12, written
    #: as the springs' E t times this fraction of the tissue thickness squared.
    bending_stiffness: float = 0.03
    #: Biphasic springs (paper Fig. 2a): strain above which collagen fibres are straight, and the
    #: stiffness ratio above it.
    strain_threshold: float = 0.15
    stiff_ratio: float = 8.0


@dataclass(frozen=True)
class MuscleParams:
    #: Muscular width coefficients (width / fibre length; paper 3.4). The paper gives no values;
    #: these follow the proportions of the muscles in anatomy atlases: the frontalis is a wide
    #: sheet, the zygomatici narrow bands.
    width: dict[str, float] = field(
        default_factory=lambda: {
            "frontalis_inner": 0.55,
            "frontalis_major": 0.55,
            "frontalis_outer": 0.55,
            "corrugator": 0.45,
            "nasalis": 0.35,
            "upper_lip": 0.35,
            "zygomaticus_minor": 0.25,
            "zygomaticus_major": 0.25,
            "risorius": 0.3,
            "depressor_anguli": 0.4,
            "mentalis": 0.45,
        }
    )
    #: Waters' radial fall-off ends this far past the insertion (fraction of the fibre length).
    falloff_beyond_insertion: float = 0.35
    #: Force per unit area of skin of an uncalibrated unit contraction, relative to the
    #: epidermis modulus (calibration rescales it per muscle and per mesh).
    strength: float = 0.05
    #: Calibration (paper 3.5): at a contraction of 1 the skin moves by at most this fraction of
    #: the muscle's length (a linear muscle's fibre, a sphincter's semi-minor axis) in the
    #: linearised response. Skeletal muscle shortens by up to about a third of its length.
    full_contraction: float = 0.2
    #: ... and a sphincter draws its ring in by this fraction of its semi-minor axis (the eyelids
    #: close over about their opening).
    full_closure: float = 0.8
    #: Sphincters act on skin in front of their epicentre: nodes farther behind it than this
    #: fraction of the semi-major axis are outside the zone (equation 1 looks at x and y only).
    sphincter_depth: float = 0.8


@dataclass(frozen=True)
class SolverParams:
    #: Implicit Euler step (s). Large steps are the point of Baraff and Witkin's method: as the
    #: step grows the step tends to a Newton step on static equilibrium; the mass term stays as a
    #: small regularisation.
    time_step: float = 1.0
    #: Mass-proportional damping (1/s).
    damping: float = 1.0
    #: Pseudo-transient continuation: the implicit step's mass and damping terms shrink in
    #: proportion to the residual force from one step to the next (switched evolution
    #: relaxation, Kelley and Keyes 1998), down to this fraction of their first value. Far from
    #: equilibrium they keep a step small and definite; near it they would slow the lattice's
    #: softest modes (the mass term is comparable to their stiffness) to hundreds of steps.
    smallest_mass_term: float = 1e-3
    #: Equilibrium: largest residual force, relative to the force a unit strain makes on a typical
    #: spring, and largest step, as a fraction of MW0.
    force_tolerance: float = 5e-3
    step_tolerance: float = 5e-4
    max_steps: int = 40
    #: A solve that does not converge is redone in 2, 4, ... load increments, up to this many,
    #: and gives up (reporting that it did not converge) after this many steps in all.
    max_increments: int = 8
    max_total_steps: int = 150
    #: Conjugate-gradient iterations per step, and their relative tolerance. Each step is a
    #: Newton step, so its linear system needs solving only well enough to reduce the residual
    #: (an inexact Newton method, Dembo, Eisenstat and Steihaug 1982): 1e-2 took as many steps as
    #: 1e-8 with a third of the iterations, and 0.1, over a whole build of the 900-vertex head,
    #: 6% more steps than 1e-2 with a quarter fewer iterations and a third fewer
    #: refactorisations (0.2: 15% more steps, hardly fewer iterations).
    cg_iterations: int = 30
    cg_tolerance: float = 0.1
    #: When a solve needs this many iterations, the system has drifted from the factorised one:
    #: factorise the current matrix for the steps that remain. (The factorisation leaves out the
    #: compressed springs' negative stiffness, so even a fresh one needs several iterations on a
    #: compressed lattice: 10 refactorised at nearly every step there, 16 does not.)
    refactor_iterations: int = 16
    #: Adaptive simulation (paper 3.4): nodes that move more than this fraction of the largest
    #: move in the preprocessing step join a muscle's dynamic set.
    wave_threshold: float = 0.01
    #: The jaw's own threshold: its bone anchors pull the whole hypodermis over it, so its wave
    #: runs further, and at 0.01 a thrust solved on the set was 4.4% off the whole-lattice solve
    #: on the 900-vertex head (2.6% at 0.005, for 15% more dynamic nodes).
    jaw_wave_threshold: float = 0.005


@dataclass(frozen=True)
class JawParams:
    #: The jaw joints sit this fraction of the way from the ear-face contacts (between 10.7 and
    #: 10.9, or 10.8 and 10.10) towards the jaw corner.
    joint_from_ear: float = 0.25
    #: Forward glide of the jaw joints while opening, per radian and per unit of jaw length
    #: (joint to chin): the condyles slide about 15-20 mm forward in a full opening of about
    #: 0.5 rad, so that the chin drops instead of swinging back into the throat.
    glide: float = 0.35
    #: The deep tissue over the mandible is bound to it (`skull.BoneAnchors`): each of those
    #: hypodermal nodes is held to its place on the bone by a spring of this stiffness times
    #: its column's area over its depth, relative to the epidermis modulus.
    anchor_stiffness: float = 10.0


@dataclass(frozen=True)
class BuilderParams:
    """Everything the anatomical model depends on besides the mesh and its feature points."""

    layers: LayerParams = field(default_factory=LayerParams)
    muscles: MuscleParams = field(default_factory=MuscleParams)
    solver: SolverParams = field(default_factory=SolverParams)
    jaw: JawParams = field(default_factory=JawParams)

    def as_dict(self) -> dict:
        return asdict(self)
