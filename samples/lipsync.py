"""From timed phonemes to the mouth's FAPs: the phoneme -> viseme table and coarticulation.

1. Every phoneme espeak-ng reports is mapped to the MPEG-4 viseme(s) its mouth shape runs through
   (`PHONEME_VISEMES`; pauses are silence, viseme 0). A diphthong runs through two (or three)
   shapes, so its interval is shared between them in order. ``h``, the glottal stop and espeak's
   linking mark ``;`` have no mouth shape of their own: the lips are already in the next sound's
   shape while they sound (anticipatory coarticulation), so they join the next segment.
2. Neighbouring segments with the same viseme merge; each segment becomes a *target* at its centre.
3. Coarticulation: between two neighbouring targets the face cross-fades over at most
   `TRANSITION` seconds around their boundary (smoothstep), and holds a target where its segment is
   long enough. Short phonemes are therefore only approached, as in real speech, except the
   closures (PP, FF), which hold for half a frame either side of their centre so that the lips do
   close on at least one frame. FAP 1 carries each cross-fade as select1 (the earlier viseme),
   select2 (the later one) and blend = 63 * weight of select1.
4. The low-level FAPs (jaw, inner and outer lips, tongue) are the same mixture of the two visemes'
   shapes (`VISEME_SHAPES`), so the high- and low-level descriptions of a frame agree.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

import fapstream

# espeak-ng phoneme mnemonic (English voices, as reported in espeakEVENT_PHONEME) -> visemes.
PHONEME_VISEMES: dict[str, tuple[str, ...]] = {
    # PP (lips closed): p, b, m
    "p": ("PP",),
    "b": ("PP",),
    "m": ("PP",),
    # FF (lower lip to upper teeth): f, v
    "f": ("FF",),
    "v": ("FF",),
    # TH (tongue between the teeth): T (thin), D (this)
    "T": ("TH",),
    "D": ("TH",),
    # DD (tongue tip on the ridge): t, d, and en-us flapped/variant t
    "t": ("DD",),
    "d": ("DD",),
    "t#": ("DD",),
    "t2": ("DD",),
    # kk (tongue back raised): k, g, the velar nasal N (sing) and x (loch)
    "k": ("kk",),
    "g": ("kk",),
    "N": ("kk",),
    "x": ("kk",),
    # CH (lips pushed out, teeth close): tS (chair), dZ (join), S (she), Z (measure)
    "tS": ("CH",),
    "dZ": ("CH",),
    "S": ("CH",),
    "Z": ("CH",),
    # SS (teeth close, lips spread a little): s, z
    "s": ("SS",),
    "z": ("SS",),
    # nn (tongue tip up, mouth slightly open): n, l and their syllabic forms
    "n": ("nn",),
    "n-": ("nn",),
    "l": ("nn",),
    "@L": ("nn",),
    # RR (lips slightly rounded): r, and the r-coloured central vowels of en-us (bird, letter)
    "r": ("RR",),
    "r-": ("RR",),
    "3": ("RR",),
    "3:": ("RR",),
    # aa (jaw wide open): the open vowels (car, cat, cup, reduced "a")
    "A:": ("aa",),
    "aa": ("aa",),
    "a": ("aa",),
    "a#": ("aa",),
    "V": ("aa",),
    # E (mid, spread): bed, and the schwas (the nearest of the five vowel visemes)
    "E": ("E",),
    "@": ("E",),
    "@2": ("E",),
    "@-": ("E",),
    # ih (close front, spread): tip, bee, and the glide j (yes)
    "I": ("ih",),
    "I#": ("ih",),
    "I2": ("ih",),
    "i": ("ih",),
    "i:": ("ih",),
    "j": ("ih",),
    # oh (open rounded): top, thought
    "0": ("oh",),
    "O:": ("oh",),
    "O2": ("oh",),
    # ou (close rounded): book, two, and the glide w
    "U": ("ou",),
    "u:": ("ou",),
    "w": ("ou",),
    # diphthongs and r-coloured vowels: the shapes they glide through
    "aI": ("aa", "ih"),
    "aU": ("aa", "ou"),
    "eI": ("E", "ih"),
    "OI": ("oh", "ih"),
    "oU": ("oh", "ou"),
    "aI@": ("aa", "ih", "E"),
    "aI3": ("aa", "ih", "RR"),
    "i@": ("ih", "E"),
    "i@3": ("ih", "RR"),
    "e@": ("E", "RR"),
    "A@": ("aa", "RR"),
    "O@": ("oh", "RR"),
    "o@": ("oh", "RR"),
    "U@": ("ou", "RR"),
}

#: Sounds without a mouth shape of their own (they take the next segment's).
TRANSPARENT = frozenset({"h", "?", ";"})

#: Longest cross-fade between two neighbouring targets, seconds.
TRANSITION = 0.15

#: Visemes that must be reached, not only approached: half-width of their hold, in frames.
CLOSURES = {"PP": 0.5, "FF": 0.5}

# The low-level FAPs of each viseme at full weight, in FAP units (MNS for vertical lip and jaw
# motion, MW for stretch and tongue thrust). Keys are FAP numbers: 3 open_jaw, 4 lower_t_midlip
# (down +), 5 raise_b_midlip (up +), 6 stretch_cornerlip (outwards +, both sides), 12
# raise_cornerlip (both sides), 16/17 push_b/t_lip (forwards +), 44 raise_tongue_tip, 45
# thrust_tongue_tip, 46 raise_tongue. `mouth_faps` spreads them to the midway and outer-lip FAPs.
VISEME_SHAPES: dict[str, dict[int, int]] = {
    "sil": {},
    "PP": {3: 80, 4: 60, 5: 140, 6: -20, 16: 60, 17: 60},
    "FF": {3: 120, 4: -60, 5: 160, 6: 20, 16: -140, 17: 20},
    "TH": {3: 220, 4: -60, 5: -40, 44: 100, 45: 350},
    "DD": {3: 200, 4: -50, 5: -60, 6: 40, 44: 420},
    "kk": {3: 260, 4: -50, 5: -80, 6: 40, 46: 380},
    "CH": {3: 150, 4: -120, 5: -100, 6: -90, 16: 260, 17: 260, 44: 250},
    "SS": {3: 90, 4: -70, 5: -50, 6: 100, 12: 30, 44: 200},
    "nn": {3: 200, 4: -40, 5: -60, 6: 30, 44: 420},
    "RR": {3: 180, 4: -70, 5: -80, 6: -110, 16: 170, 17: 170, 44: 150, 46: 150},
    "aa": {3: 650, 4: -130, 5: -220, 6: 60},
    "E": {3: 400, 4: -90, 5: -150, 6: 130, 12: 30},
    "ih": {3: 230, 4: -70, 5: -100, 6: 190, 12: 60, 46: 200},
    "oh": {3: 480, 4: -80, 5: -160, 6: -220, 16: 260, 17: 260},
    "ou": {3: 210, 4: -40, 5: -40, 6: -330, 16: 420, 17: 420},
}

# How a shape's keys spread to the FAPs that move with them: (source FAP, target FAP, factor).
# The points midway along the lips move a little less than the middle; the outer lip contour
# (FAPs 51-60) follows the inner one.
_SPREAD = (
    (3, 3, 1.0),
    (4, 4, 1.0),
    (4, 8, 0.8),
    (4, 9, 0.8),
    (5, 5, 1.0),
    (5, 10, 0.8),
    (5, 11, 0.8),
    (6, 6, 1.0),
    (6, 7, 1.0),
    (12, 12, 1.0),
    (12, 13, 1.0),
    (16, 16, 1.0),
    (17, 17, 1.0),
    (4, 51, 1.0),
    (5, 52, 1.0),
    (6, 53, 1.0),
    (6, 54, 1.0),
    (4, 55, 0.8),
    (4, 56, 0.8),
    (5, 57, 0.8),
    (5, 58, 0.8),
    (12, 59, 1.0),
    (12, 60, 1.0),
    (44, 44, 1.0),
    (45, 45, 1.0),
    (46, 46, 1.0),
)

#: Every low-level FAP the lip-sync drives.
MOUTH_FAPS: tuple[int, ...] = tuple(sorted({target for _, target, _ in _SPREAD}))


@dataclass(frozen=True)
class Segment:
    """A stretch of time with one mouth target."""

    viseme: int  # 0..14
    start: float
    end: float

    @property
    def centre(self) -> float:
        return 0.5 * (self.start + self.end)


def visemes_of(symbol: str) -> tuple[int, ...]:
    """The viseme numbers a phoneme runs through (silence for pauses, ``_`` ...)."""
    if symbol.startswith("_"):
        return (0,)
    try:
        names = PHONEME_VISEMES[symbol]
    except KeyError:
        raise ValueError(
            f"no viseme for the espeak-ng phoneme {symbol!r}: add it to the table"
        ) from None
    return tuple(fapstream.VISEMES[name].number for name in names)


def segments(symbols: Sequence[str], starts: Sequence[float], end: float) -> list[Segment]:
    """Timed phonemes (each lasting until the next starts, the last until ``end``) as segments.

    Silence fills the time before the first phoneme. Phonemes of zero length are dropped.
    """
    timed: list[tuple[str, float, float]] = []
    if starts and starts[0] > 0:
        timed.append(("_", 0.0, starts[0]))
    bounds = [*starts[1:], end]
    timed += [(s, a, b) for s, a, b in zip(symbols, starts, bounds, strict=True) if b > a]

    # Transparent sounds take the first shape of the next sound with a shape of its own
    # (or the last shape before them, at the end of a phrase).
    shapes: list[tuple[int, ...] | None] = [
        None if s in TRANSPARENT else visemes_of(s) for s, _, _ in timed
    ]
    for i in range(len(shapes) - 1, -1, -1):
        if shapes[i] is None:
            following = shapes[i + 1] if i + 1 < len(shapes) else None
            if following is not None and following != (0,):
                shapes[i] = following[:1]
    last: tuple[int, ...] = (0,)
    for i, shape in enumerate(shapes):
        if shape is None:
            shapes[i] = last[-1:]
        last = shapes[i] or last

    out: list[Segment] = []
    for (_, a, b), shape in zip(timed, shapes, strict=True):
        assert shape is not None
        step = (b - a) / len(shape)
        for k, viseme in enumerate(shape):
            lo, hi = a + k * step, a + (k + 1) * step
            if out and out[-1].viseme == viseme:
                out[-1] = Segment(viseme, out[-1].start, hi)
            else:
                out.append(Segment(viseme, lo, hi))
    return out


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def viseme_track(segs: Sequence[Segment], times: np.ndarray, fps: float) -> np.ndarray:
    """(N, 4) FAP 1 records (select1, select2, blend, def) at ``times``, with coarticulation.

    Each segment k holds its target on [a_k, z_k]; between z_k and a_{k+1} the face cross-fades
    from k to k+1. The fade is centred on their boundary, at most `TRANSITION` long, and never
    crosses a target's centre (nor a closure's hold).
    """
    if not segs:
        raise ValueError("no segments")
    keys = []
    names = [fapstream.VISEMES[s.viseme].name for s in segs]
    hold = [CLOSURES.get(name, 0.0) / fps for name in names]
    for k, seg in enumerate(segs):
        a = 0.0 if k == 0 else min(seg.centre - hold[k], seg.start + TRANSITION / 2)
        z = max(seg.centre + hold[k], seg.end - TRANSITION / 2)
        keys += [a, z]
    keys = np.maximum.accumulate(np.array(keys))  # overlapping holds become instant switches
    position = np.searchsorted(keys, times, side="right") - 1
    position = np.clip(position, 0, len(keys) - 1)
    k = position // 2
    fading = (position % 2 == 1) & (k + 1 < len(segs))
    visemes = np.array([s.viseme for s in segs])
    out = np.zeros((len(times), 4), np.int32)
    out[:, 0] = visemes[k]
    out[:, 1] = visemes[k]
    out[:, 2] = 63
    if fading.any():
        kf = k[fading]
        z, a = keys[2 * kf + 1], keys[2 * kf + 2]
        progress = _smoothstep((times[fading] - z) / np.maximum(a - z, 1e-9))
        out[fading, 1] = visemes[kf + 1]
        out[fading, 2] = np.round(63 * (1.0 - progress)).astype(np.int32)
    return out


def mouth_faps(shape: dict[int, int]) -> dict[int, float]:
    """A viseme shape spread to every FAP in `MOUTH_FAPS` (0 where the shape does not move it)."""
    values = dict.fromkeys(MOUTH_FAPS, 0.0)
    for source, target, factor in _SPREAD:
        values[target] += factor * shape.get(source, 0)
    return values


def mouth_track(records: np.ndarray) -> dict[int, np.ndarray]:
    """Low-level mouth FAPs (FAP number -> (N,) int values) mixed exactly as FAP 1 mixes visemes."""
    table = np.array(
        [
            [mouth_faps(VISEME_SHAPES[fapstream.VISEMES[v].name])[f] for f in MOUTH_FAPS]
            for v in range(15)
        ]
    )
    weight1 = records[:, 2:3] / 63.0
    mixed = weight1 * table[records[:, 0]] + (1.0 - weight1) * table[records[:, 1]]
    rounded = np.round(mixed).astype(np.int32)
    return {fap: rounded[:, i] for i, fap in enumerate(MOUTH_FAPS)}
