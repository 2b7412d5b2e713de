"""Which muscles and jaw motions perform each FAP, viseme and expression: the readable tables.

The paper's Table 3 (and its web tables) fix contraction percentages per FAP. Here each low-level
FAP names the actuators that can move its feature point in each direction, and the build solves
their amounts so that the point moves by the reference value in the FAP's direction. A direction
with no actuator gets no key: the FAP then has one key, and its negative values mirror it (the
player's value / reference rule).

Reference values are in FAP units, chosen expressive and well inside each FAP's usual range
(`fapstream.FAPS[n].range`), for an adult face (MNS0 ~22 mm, MW0 ~50 mm, ENS0 ~39 mm, IRISD0
~11 mm): about 2.6 mm for the middle of a lip (120 MNS units), 5 mm for a lip corner's
stretch (100 MW), 9 mm of jaw drop at the chin (400 MNS), most of an eyelid's travel (700 IRISD),
6 mm of eyebrow (150 ENS). Small enough that a target stays near the lattice's linear range;
the player scales them by value / reference.
"""

from __future__ import annotations

from dataclasses import dataclass, field

L, R = "_l", "_r"


@dataclass(frozen=True)
class Actuators:
    """Muscles (contraction 0..`MAX_CONTRACTION`) and jaw degrees of freedom a key may use."""

    muscles: tuple[str, ...] = ()
    jaw: tuple[str, ...] = ()  # "open", "thrust", "shift"


@dataclass(frozen=True)
class FapAction:
    """A low-level FAP: its reference value and the actuators for each sign of motion."""

    reference: float
    positive: Actuators
    negative: Actuators | None = None


#: Largest calibrated contraction the fit may ask of a muscle (a sphincter closes its orifice
#: before that: beyond about 0.35 the lips or lids would pass through each other, which the
#: lattice cannot resolve), and the jaw's range (radians for opening, fractions of MW0 for thrust
#: and shift): an adult mandible opens by about 0.5 rad (40-50 mm between the incisors, with
#: the condyles' glide), protrudes by 8-10 mm, retrudes by 1-2 and moves 8-10 mm to either side.
MAX_CONTRACTION = 0.8
MAX_SPHINCTER = 0.35
JAW_LIMITS = {"open": (0.0, 0.45), "thrust": (-0.04, 0.2), "shift": (-0.2, 0.2)}
#: A guide force pushes at most this many units (a unit moves the skin by a tenth of MW0 in the
#: linearised response): it stands in for a muscle the map lacks, and a muscle saturates.
GUIDE_LIMIT = 1.5

OO = "orbicularis_oris"


def _sided(side: str, *names: str) -> tuple[str, ...]:
    return tuple(n if n == OO else n + side for n in names)


def _lip_actions() -> dict[int, FapAction]:
    actions: dict[int, FapAction] = {
        # jaw (3, 14, 15): open is the hinge and the glide of the condyles (`skull.Jaw`); a
        # little thrust (within the jaw's limits) turns the chin's arc, down and back, downwards
        3: FapAction(400, Actuators(jaw=("open", "thrust"))),
        14: FapAction(150, Actuators(jaw=("thrust",))),
        15: FapAction(150, Actuators(jaw=("shift",)), Actuators(jaw=("shift",))),
        # middle of the lips: the sphincter closes them, the lip raisers and the jaw part them
        4: FapAction(120, Actuators((OO,)), Actuators(("upper_lip_l", "upper_lip_r"))),
        5: FapAction(120, Actuators((OO,)), Actuators(("mentalis_l", "mentalis_r"), ("open",))),
        51: FapAction(120, Actuators((OO,)), Actuators(("upper_lip_l", "upper_lip_r"))),
        52: FapAction(120, Actuators((OO,)), Actuators(("mentalis_l", "mentalis_r"), ("open",))),
        16: FapAction(100, Actuators((OO, "mentalis_l", "mentalis_r")), Actuators(("risorius_l", "risorius_r"))),
        17: FapAction(100, Actuators((OO, "upper_lip_l", "upper_lip_r")), Actuators(("risorius_l", "risorius_r"))),
        18: FapAction(100, Actuators(("mentalis_l", "mentalis_r")), Actuators(("depressor_anguli_l", "depressor_anguli_r"))),
    }  # fmt: skip
    for (
        side,
        stretch,
        midtop,
        midbottom,
        corner_up,
        stretch_o,
        midtop_o,
        midbottom_o,
        corner_up_o,
    ) in (
        (L, 6, 8, 10, 12, 53, 55, 57, 59),
        (R, 7, 9, 11, 13, 54, 56, 58, 60),
    ):
        widen = Actuators(_sided(side, "risorius", "zygomaticus_major"))
        narrow = Actuators((OO,))
        down_top = Actuators((OO,))
        up_top = Actuators(_sided(side, "upper_lip", "zygomaticus_minor"))
        up_bottom = Actuators((OO,))
        down_bottom = Actuators(_sided(side, "depressor_anguli", "mentalis"), ("open",))
        raise_corner = Actuators(_sided(side, "zygomaticus_major", "zygomaticus_minor"))
        lower_corner = Actuators(_sided(side, "depressor_anguli"))
        for number in (stretch, stretch_o):
            actions[number] = FapAction(100, widen, narrow)
        for number in (midtop, midtop_o):
            actions[number] = FapAction(120, down_top, up_top)
        for number in (midbottom, midbottom_o):
            actions[number] = FapAction(120, up_bottom, down_bottom)
        for number in (corner_up, corner_up_o):
            actions[number] = FapAction(120, raise_corner, lower_corner)
    return actions


def _face_actions() -> dict[int, FapAction]:
    actions: dict[int, FapAction] = {}
    for side, upper, lower, inner, middle, outer, squeeze, cheek in (
        (L, 19, 21, 31, 33, 35, 37, 41),
        (R, 20, 22, 32, 34, 36, 38, 42),
    ):
        lids = Actuators(("orbicularis_oculi" + side,))
        actions[upper] = FapAction(700, lids, Actuators(("frontalis_major" + side,)))
        actions[lower] = FapAction(250, lids)
        actions[inner] = FapAction(
            150, Actuators(("frontalis_inner" + side,)), Actuators(("corrugator" + side,))
        )
        actions[middle] = FapAction(
            150, Actuators(("frontalis_major" + side,)), Actuators(("orbicularis_oculi" + side,))
        )
        actions[outer] = FapAction(
            150, Actuators(("frontalis_outer" + side,)), Actuators(("orbicularis_oculi" + side,))
        )
        actions[squeeze] = FapAction(
            100, Actuators(("corrugator" + side, "frontalis_inner" + side))
        )
        actions[cheek] = FapAction(
            100, Actuators(("zygomaticus_minor" + side, "orbicularis_oculi" + side))
        )
    # nose: the nostril wings and the tip
    actions[61] = FapAction(100, Actuators(("nasalis_l", "upper_lip_l")))
    actions[62] = FapAction(100, Actuators(("nasalis_r", "upper_lip_r")))
    actions[63] = FapAction(
        100, Actuators(("nasalis_l", "nasalis_r", "upper_lip_l", "upper_lip_r"))
    )
    return actions  # fmt: skip


FAP_ACTIONS: dict[int, FapAction] = {**_lip_actions(), **_face_actions()}

#: How far up its range each FAP is simulated, in FAP units, for (negative, positive) values:
#: about the largest values that real streams drive it to (Xface, VREng and Greta files, the
#: sample streams: lips and brows to about 1000, eyelids 1080), within what a face can do. The build
#: adds keys above the reference value, doubling it, up to this (`key_ladder`), and stops where
#: the anatomy saturates; the player holds the last key's shape beyond it.
FAP_RANGES: dict[int, tuple[float, float]] = {
    3: (0, 1024),  # jaw: 23 mm at the chin on an adult (streams: 713)
    14: (0, 300),  # jaw thrust: 7 mm
    15: (300, 300),  # jaw shift (MW): 15 mm
    **{n: (360, 360) for n in (4, 8, 9, 51, 55, 56)},  # upper lip: 8 mm down or up
    **{n: (1000, 360) for n in (5, 10, 11, 52, 57, 58)},  # lower lip: 22 mm down with the jaw
    **{n: (300, 300) for n in (6, 7, 53, 54)},  # lip corners' stretch (MW): 15 mm
    **{n: (400, 400) for n in (12, 13, 59, 60)},  # lip corners up or down: 9 mm
    16: (300, 400),  # lower lip forward
    17: (300, 400),  # upper lip forward
    18: (300, 300),  # chin
    **{n: (400, 1024) for n in (19, 20)},  # upper lids (IRISD): closed at 1024
    **{n: (300, 300) for n in (21, 22)},  # lower lids
    **{n: (450, 450) for n in range(31, 37)},  # eyebrows (ENS): 17 mm
    **{n: (150, 150) for n in (37, 38)},  # eyebrows drawn together
    **{n: (300, 300) for n in (41, 42)},  # cheeks
    **{n: (150, 150) for n in (61, 62, 63)},  # nose
}


def key_ladder(number: int, sign: int, reference: float) -> list[float]:
    """The requested values of a FAP's keys in one direction (positive amounts): the reference
    value, then doubling, then the FAP's range (`FAP_RANGES`)."""
    top = FAP_RANGES.get(number, (reference, reference))[0 if sign < 0 else 1]
    values = [reference]
    while values[-1] * 2 < top:
        values.append(values[-1] * 2)
    if top > values[-1] * 1.25:
        values.append(top)
    return values


#: FAPs no muscle of the model can perform, and why (the paper's reference value -1).
CANNOT = {
    29: "no iris geometry to dilate the pupil",
    30: "no iris geometry to dilate the pupil",
    39: "no air pressure in the mouth to puff the cheek",
    40: "no air pressure in the mouth to puff the cheek",
    43: "the tongue has no muscles in this model (it rides on the jaw)",
    44: "the tongue has no muscles in this model (it rides on the jaw)",
    45: "the tongue has no muscles in this model (it rides on the jaw)",
    46: "the tongue has no muscles in this model (it rides on the jaw)",
    47: "the tongue has no muscles in this model (it rides on the jaw)",
    64: "no muscle bends the nose sideways",
    65: "the ears have no muscles in this model",
    66: "the ears have no muscles in this model",
    67: "the ears have no muscles in this model",
    68: "the ears have no muscles in this model",
}


@dataclass(frozen=True)
class Configuration:
    """A muscle and jaw configuration for a viseme or an expression, and what it stands for."""

    description: str
    muscles: dict[str, float] = field(default_factory=dict)
    jaw_open: float = 0.0


def _both(**contractions: float) -> dict[str, float]:
    out = {}
    for name, value in contractions.items():
        if name == OO:
            out[name] = value
        else:
            out[name + L] = value
            out[name + R] = value
    return out


# Visemes by their mouth shapes (jaw opening in radians, calibrated contractions).
VISEMES: dict[int, Configuration] = {
    1: Configuration("PP: lips pressed together", {OO: 0.6}),
    # Not mentalis: placed by the paper's Table 1 (attachment below the chin) it pulls the lower
    # lip down and back, and with orbicularis oris squeezing it the lip buckled (no equilibrium
    # above 0.4 of the old configuration's strength, which showed the lower teeth).
    2: Configuration(
        "FF: lower lip raised and tucked under the upper teeth (orbicularis oris), upper lip "
        "lifted (levator labii superioris)",
        {OO: 0.5, **_both(upper_lip=0.8)},
    ),
    3: Configuration("TH: tongue between the teeth, jaw a little open", {OO: 0.1}, 0.06),
    4: Configuration("DD: jaw slightly open, lips relaxed", {}, 0.07),
    5: Configuration("kk: jaw open, lips relaxed", {}, 0.09),
    6: Configuration(
        "CH: lips pushed forward and rounded", {OO: 0.5, **_both(upper_lip=0.2)}, 0.05
    ),
    7: Configuration("SS: teeth nearly together, lips spread", _both(risorius=0.4), 0.03),
    8: Configuration("nn: jaw slightly open", {}, 0.06),
    9: Configuration("RR: lips slightly rounded", {OO: 0.35}, 0.05),
    10: Configuration("aa: jaw wide open", {}, 0.22),
    11: Configuration(
        "E: jaw half open, lips spread", _both(risorius=0.3, zygomaticus_major=0.15), 0.13
    ),
    12: Configuration("ih: jaw a little open, lips spread", _both(risorius=0.45), 0.07),
    13: Configuration("oh: jaw open, lips rounded", {OO: 0.45}, 0.15),
    14: Configuration("ou: lips rounded and protruded", {OO: 0.8}, 0.05),
}

# Expressions by the FACS actions of Ekman and Friesen (AU numbers in the descriptions).
EXPRESSIONS: dict[int, Configuration] = {
    1: Configuration(
        "joy: AU6 cheek raiser (orbicularis oculi), AU12 lip corner puller (zygomaticus major)",
        _both(zygomaticus_major=0.8, zygomaticus_minor=0.2, orbicularis_oculi=0.25),
        0.04,
    ),
    2: Configuration(
        "sadness: AU1 inner brow raiser, AU4 brow lowerer (corrugator), AU15 lip corner depressor",
        _both(frontalis_inner=0.6, corrugator=0.4, depressor_anguli=0.6),
    ),
    3: Configuration(
        "anger: AU4 brow lowerer, AU7 lid tightener (orbicularis oculi), AU23 lip tightener",
        {**_both(corrugator=0.8, orbicularis_oculi=0.3), OO: 0.5},
    ),
    4: Configuration(
        "fear: AU1+2 brow raisers (frontalis), AU4, AU20 lip stretcher (risorius), AU26 jaw drop",
        _both(frontalis_inner=0.6, frontalis_outer=0.4, corrugator=0.3, risorius=0.5),
        0.06,
    ),
    5: Configuration(
        "disgust: AU9 nose wrinkler (nasalis), AU10 upper lip raiser, AU15 lip corner depressor",
        _both(nasalis=0.6, upper_lip=0.6, depressor_anguli=0.3),
    ),
    6: Configuration(
        "surprise: AU1+2 brow raisers (frontalis), AU26 jaw drop",
        _both(frontalis_inner=0.7, frontalis_major=0.7, frontalis_outer=0.7),
        0.2,
    ),
}
