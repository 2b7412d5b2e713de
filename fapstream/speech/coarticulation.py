"""Coarticulation: timed phones to the mouth's FAPs, frame by frame, by dominance functions.

The model is Cohen and Massaro's (1993). Every segment (a phone, or one shape of a diphthong)
has, for each articulatory parameter, a target value and a *dominance*: how strongly it pulls
that parameter at a given time. A frame's value of a parameter is the dominance-weighted mean of
all targets:

    value_p(t) = sum_s D_sp(t) T_sp / sum_s D_sp(t)
    D_sp(t)    = alpha_sp * exp(-(max(0, |t - c_s| - h_s) / sigma_sp)^2)

with c_s the segment's centre, h_s a plateau over its middle (a quarter of its length either
side of the centre), and sigma_sp different before and after the centre (anticipation and
carry-over). Two departures from the paper, both for what a face must show:

- The Gaussian fall-off after a plateau (Cohen and Massaro fit exp(-theta |t|^c) with c near 1,
  which has a cusp at the centre) gives smooth trajectories; the plateau lets a long vowel hold.
- The lips are planned as the standard defines them: FAPs 4 and 5 are the heights of 2.2 and
  2.3 in the face, jaw included (afmplay plays them so: a driven lip point goes where its FAP
  says, whatever FAP 3 does). A bilabial's lips dominate strongly and narrowly, so they close
  whatever the jaw does around them; the averaging alone is known to keep bilabials from
  closing (the literature's complaint).

Which parameter each kind of sound dominates (`DOMINANCE`) carries the phonetics: bilabials and
labiodentals own the lips; the lingual consonants (t, d, n, l, k, g, th) own only the tongue, so
the lips and jaw flow through them from the vowels around; rounded vowels own the lip shape
early (rounding spreads about 200 ms ahead, as in "strew"); sibilants keep the teeth close.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fapstream.speech.phonemes import Phone
from fapstream.tables import VISEMES

# The articulatory parameters, in FAP units.
PARAMETERS = (
    "jaw",  # FAP 3, down +
    "upper_lip",  # height of the upper lip (FDP 2.2) in the face, up +: FAP 4 = -upper_lip
    "lower_lip",  # height of the lower lip (FDP 2.3) in the face, jaw included, up +: FAP 5
    "width",  # lip corners outwards +: FAPs 6, 7
    "corners",  # lip corners up +: FAPs 12, 13
    "push_top",  # FAP 17
    "push_bottom",  # FAP 16
    "tongue_tip",  # FAP 44
    "tongue_thrust",  # FAP 45
    "tongue_back",  # FAP 46
)
_INDEX = {name: i for i, name in enumerate(PARAMETERS)}
_GROUPS = {
    "jaw": ("jaw",),
    "lips": ("upper_lip", "lower_lip"),
    "shape": ("width", "corners", "push_top", "push_bottom"),
    "tongue": ("tongue_tip", "tongue_thrust", "tongue_back"),
}

# Each viseme's low-level FAPs at full weight, in FAP units (MNS for vertical lip and jaw motion
# and protrusion, MW for stretch and tongue thrust). Keys are FAP numbers: 3 open_jaw, 4
# lower_t_midlip (down +), 5 raise_b_midlip (up +; jaw included: an open vowel's lower lip drops
# with the jaw, about 0.85 of the chin's travel, plus its own lowering), 6 stretch (outwards +,
# both sides), 12 raise_cornerlip (both sides), 16/17 push_b/t_lip (forwards +), 44
# raise_tongue_tip, 45 thrust_tongue_tip, 46 raise_tongue. A closure (PP) brings the lips
# 95 units (2 mm at MNS0 23 mm) past the neutral face's: they meet even where the neutral
# mouth is slightly open, and press a little where it is shut. Sizes are a real mouth's: "oo"
# narrows the mouth by about 40% (200 MW units a corner, 10 mm on MW0 50 mm) and pushes the
# lips 6 mm out (280 MNS units); "ah" drops the chin 13 mm (600).
VISEME_SHAPES: dict[str, dict[int, int]] = {
    "sil": {},
    "PP": {3: 60, 4: 50, 5: 45, 6: -20, 16: 40, 17: 40},
    "FF": {3: 100, 4: -50, 5: -45, 6: 20, 16: -160, 17: 20},
    "TH": {3: 200, 4: -60, 5: -210, 44: 100, 45: 350},
    "DD": {3: 180, 4: -50, 5: -215, 6: 40, 44: 420},
    "kk": {3: 240, 4: -50, 5: -285, 6: 40, 46: 380},
    "CH": {3: 120, 4: -100, 5: -200, 6: -60, 16: 200, 17: 200, 44: 250},
    "SS": {3: 80, 4: -60, 5: -120, 6: 100, 12: 30, 44: 200},
    "nn": {3: 180, 4: -40, 5: -215, 6: 30, 44: 420},
    "RR": {3: 160, 4: -60, 5: -215, 6: -70, 16: 130, 17: 130, 44: 150, 46: 150},
    "aa": {3: 600, 4: -130, 5: -730, 6: 60},
    "E": {3: 380, 4: -90, 5: -475, 6: 130, 12: 30},
    "ih": {3: 220, 4: -70, 5: -285, 6: 190, 12: 60, 46: 200},
    "oh": {3: 450, 4: -80, 5: -545, 6: -130, 16: 200, 17: 200},
    "ou": {3: 200, 4: -40, 5: -210, 6: -200, 16: 280, 17: 280},
}


@dataclass(frozen=True)
class Dominance:
    """How strongly a kind of sound pulls each group of parameters, and for how long."""

    jaw: float
    lips: float
    shape: float
    tongue: float
    spread: float = 0.07  # sigma either side of the plateau, seconds
    lips_spread: float | None = None  # a narrower sigma for the lips (closures)
    shape_ahead: float | None = None  # a longer sigma before the centre for the lip shape


DOMINANCE: dict[str, Dominance] = {
    "sil": Dominance(jaw=0.6, lips=0.6, shape=0.6, tongue=0.6),
    # closures own the lips, strongly and briefly, and let rounding flow through them
    "PP": Dominance(jaw=3.0, lips=40.0, shape=0.3, tongue=0.1, lips_spread=0.04),
    "FF": Dominance(jaw=3.0, lips=25.0, shape=0.3, tongue=0.1, lips_spread=0.04),
    # the tongue's consonants: the lips and jaw belong to the vowels around them
    "TH": Dominance(jaw=0.8, lips=0.4, shape=0.3, tongue=8.0),
    "DD": Dominance(jaw=0.6, lips=0.3, shape=0.2, tongue=8.0),
    "kk": Dominance(jaw=0.6, lips=0.3, shape=0.2, tongue=6.0),
    "nn": Dominance(jaw=0.5, lips=0.3, shape=0.2, tongue=6.0),
    # sibilants keep the teeth close; sh/ch also push the lips out
    "CH": Dominance(jaw=2.0, lips=1.0, shape=4.0, tongue=4.0),
    "SS": Dominance(jaw=2.0, lips=0.8, shape=0.8, tongue=4.0),
    "RR": Dominance(jaw=0.8, lips=0.8, shape=1.5, tongue=3.0),
    # vowels own the jaw; rounded ones own the lip shape from well ahead
    "aa": Dominance(jaw=1.5, lips=1.0, shape=1.0, tongue=0.5),
    "E": Dominance(jaw=1.2, lips=1.0, shape=1.0, tongue=0.5),
    "ih": Dominance(jaw=1.2, lips=1.0, shape=1.2, tongue=0.5),
    "oh": Dominance(jaw=1.2, lips=1.0, shape=2.5, tongue=0.5, shape_ahead=0.2),
    "ou": Dominance(jaw=1.0, lips=1.0, shape=3.0, tongue=0.5, shape_ahead=0.2),
}

#: Jaw opening of a vowel by its stress (espeak-ng's marks): unstressed vowels are reduced.
STRESS_JAW = {0: 0.85, 1: 1.0, 2: 1.1}
_VOWELS = frozenset({"aa", "E", "ih", "oh", "ou"})

# Every low-level FAP the mouth drives, and how it is made from the parameters:
# (FAP, [(parameter, factor), ...]). The points midway along the lips move a little less than
# the middle; the outer lip contour (FAPs 51-60) follows the inner one.
_UPPER = ((("upper_lip", -1.0),), 1.0)
_LOWER = ((("lower_lip", 1.0),), 1.0)
FAP_RECIPES: dict[int, tuple[tuple[tuple[str, float], ...], float]] = {
    3: ((("jaw", 1.0),), 1.0),
    4: _UPPER,
    5: _LOWER,
    6: ((("width", 1.0),), 1.0),
    7: ((("width", 1.0),), 1.0),
    8: (_UPPER[0], 0.8),
    9: (_UPPER[0], 0.8),
    10: (_LOWER[0], 0.8),
    11: (_LOWER[0], 0.8),
    12: ((("corners", 1.0),), 1.0),
    13: ((("corners", 1.0),), 1.0),
    16: ((("push_bottom", 1.0),), 1.0),
    17: ((("push_top", 1.0),), 1.0),
    44: ((("tongue_tip", 1.0),), 1.0),
    45: ((("tongue_thrust", 1.0),), 1.0),
    46: ((("tongue_back", 1.0),), 1.0),
    51: _UPPER,
    52: _LOWER,
    53: ((("width", 1.0),), 1.0),
    54: ((("width", 1.0),), 1.0),
    55: (_UPPER[0], 0.8),
    56: (_UPPER[0], 0.8),
    57: (_LOWER[0], 0.8),
    58: (_LOWER[0], 0.8),
    59: ((("corners", 1.0),), 1.0),
    60: ((("corners", 1.0),), 1.0),
}
MOUTH_FAPS: tuple[int, ...] = tuple(sorted(FAP_RECIPES))

# Far from every segment (never, once silence fills the gaps) the face rests.
_FLOOR = 1e-6
# How many sigmas a dominance reaches before it is taken as zero (exp(-16) ~ 1e-7).
_REACH = 4.0


@dataclass(frozen=True)
class Segment:
    """A stretch of time with one mouth target: a phone, or one shape of a diphthong."""

    viseme: int
    start: float
    end: float
    stress: int = 0

    @property
    def centre(self) -> float:
        return 0.5 * (self.start + self.end)

    @property
    def name(self) -> str:
        return VISEMES[self.viseme].name


def segments(phones: Sequence[Phone]) -> list[Segment]:
    """The phones as segments: diphthongs split into their shapes, neighbours of one shape merged.

    A transparent sound (h, the glottal stop) has the next sound's shape already (anticipation):
    it joins the next segment, or the previous one at the end of a phrase.
    """
    out: list[Segment] = []
    pending: float | None = None  # start of transparent sounds waiting for a shape
    for phone in phones:
        if not phone.visemes:
            pending = phone.start if pending is None else pending
            continue
        start = phone.start if pending is None else pending
        if pending is not None and phone.pause and out:
            # "h" before a pause: it belongs to what came before.
            out[-1] = Segment(out[-1].viseme, out[-1].start, phone.start, out[-1].stress)
            start = phone.start
        pending = None
        step = (phone.end - start) / len(phone.visemes)
        for k, viseme in enumerate(phone.visemes):
            lo, hi = start + k * step, start + (k + 1) * step
            stress = phone.stress if k == 0 else 0
            if out and out[-1].viseme == viseme:
                last = out[-1]
                out[-1] = Segment(viseme, last.start, hi, max(last.stress, stress))
            else:
                out.append(Segment(viseme, lo, hi, stress))
    if pending is not None and out:
        last = out[-1]
        out[-1] = Segment(last.viseme, last.start, phones[-1].end, last.stress)
    return out


def targets(segment: Segment) -> np.ndarray:
    """(P,) the segment's target for each parameter."""
    shape = VISEME_SHAPES[segment.name]
    # An unstressed vowel opens the jaw less, and the lower lip drops with it.
    opening = STRESS_JAW[segment.stress] if segment.name in _VOWELS else 1.0
    out = np.zeros(len(PARAMETERS))
    out[_INDEX["jaw"]] = opening * shape.get(3, 0)
    out[_INDEX["upper_lip"]] = -shape.get(4, 0)
    out[_INDEX["lower_lip"]] = opening * shape.get(5, 0)
    out[_INDEX["width"]] = shape.get(6, 0)
    out[_INDEX["corners"]] = shape.get(12, 0)
    out[_INDEX["push_top"]] = shape.get(17, 0)
    out[_INDEX["push_bottom"]] = shape.get(16, 0)
    out[_INDEX["tongue_tip"]] = shape.get(44, 0)
    out[_INDEX["tongue_thrust"]] = shape.get(45, 0)
    out[_INDEX["tongue_back"]] = shape.get(46, 0)
    return out


def _dominance_table(segment: Segment) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(alpha, sigma before the centre, sigma after), each (P,)."""
    d = DOMINANCE[segment.name]
    alpha = np.zeros(len(PARAMETERS))
    before = np.full(len(PARAMETERS), d.spread)
    after = np.full(len(PARAMETERS), d.spread)
    for group, names in _GROUPS.items():
        for name in names:
            alpha[_INDEX[name]] = getattr(d, group)
    if segment.name == "FF":
        # The labiodental's lower lip is tucked under the teeth: it owns the bottom lip's push.
        alpha[_INDEX["push_bottom"]] = d.lips
    if d.lips_spread is not None:
        for name in _GROUPS["lips"] + (("push_bottom",) if segment.name == "FF" else ()):
            before[_INDEX[name]] = after[_INDEX[name]] = d.lips_spread
    if d.shape_ahead is not None:
        for name in _GROUPS["shape"]:
            before[_INDEX[name]] = d.shape_ahead
    return alpha, before, after


@dataclass(frozen=True)
class Tracks:
    """The coarticulated mouth: parameter values and viseme dominance, frame by frame."""

    times: np.ndarray  # (N,) seconds
    parameters: np.ndarray  # (N, P) in FAP units, columns as `PARAMETERS`
    viseme_weight: np.ndarray  # (N, 15) summed lip dominance of each viseme

    def column(self, name: str) -> np.ndarray:
        return self.parameters[:, _INDEX[name]]


def coarticulate(segs: Sequence[Segment], times: np.ndarray) -> Tracks:
    """Evaluate the dominance model at ``times``.

    Each segment touches only the frames within reach of its dominance, so the cost grows with
    the number of segments, not with segments x frames.
    """
    times = np.asarray(times, dtype=np.float64)
    n, p = len(times), len(PARAMETERS)
    numerator = np.zeros((n, p))
    denominator = np.full((n, p), _FLOOR)
    viseme_weight = np.zeros((n, len(VISEMES)))
    lips = _INDEX["upper_lip"]
    for seg in segs:
        alpha, before, after = _dominance_table(seg)
        plateau = 0.25 * (seg.end - seg.start)
        lo = np.searchsorted(times, seg.centre - plateau - _REACH * before.max())
        hi = np.searchsorted(times, seg.centre + plateau + _REACH * after.max(), side="right")
        if hi <= lo:
            continue
        offset = times[lo:hi, None] - seg.centre
        sigma = np.where(offset < 0, before, after)
        reach = np.maximum(np.abs(offset) - plateau, 0.0) / sigma
        d = alpha * np.exp(-(reach**2))
        numerator[lo:hi] += d * targets(seg)
        denominator[lo:hi] += d
        viseme_weight[lo:hi, seg.viseme] += d[:, lips]
    return Tracks(times, numerator / denominator, viseme_weight)


def viseme_records(tracks: Tracks) -> np.ndarray:
    """(N, 4) FAP 1 records: the two visemes that dominate the lips, blended by their weights.

    blend = 63 x w1 / (w1 + w2), as the standard mixes select1 and select2.
    """
    weight = tracks.viseme_weight
    order = np.argsort(-weight, axis=1, kind="stable")
    first, second = order[:, 0], order[:, 1]
    rows = np.arange(len(weight))
    w1, w2 = weight[rows, first], weight[rows, second]
    total = w1 + w2
    out = np.zeros((len(weight), 4), np.int32)
    out[:, 0] = first
    out[:, 1] = np.where(w2 > 0, second, first)
    out[:, 2] = np.where(total > 0, np.round(63 * w1 / np.where(total > 0, total, 1)), 63)
    return out


def fap_tracks(tracks: Tracks) -> dict[int, np.ndarray]:
    """The mouth's low-level FAPs (number -> (N,) float values) from the parameter tracks."""
    out = {}
    for fap, (terms, factor) in FAP_RECIPES.items():
        value = sum(weight * tracks.column(name) for name, weight in terms)
        out[fap] = factor * value
    return out
