"""espeak-ng's phonemes as mouth shapes: each mnemonic to the MPEG-4 viseme(s) it runs through.

espeak-ng names its phonemes in an ASCII alphabet of its own (close to Kirshenbaum's): ``oU``,
``tS``, ``@``, ``_:`` (a pause). Its phoneme events put the stress mark in front (``'oU`` primary,
``,eI`` secondary). The table below covers English fully and the vowels and consonants most
European voices use; a symbol it lacks is looked up without its modifiers (``e:`` -> ``e``,
``O~`` -> ``O``, ``l^`` -> ``l``) and then by its first character, so every voice gets a mouth
shape. Symbols that needed that fallback are reported, so that a table entry can be added.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from fapstream.tables import VISEMES

# espeak-ng mnemonic -> the visemes its mouth shape runs through, in order.
PHONEME_VISEMES: dict[str, tuple[str, ...]] = {
    # PP (lips closed): p, b, m; B is the bilabial approximant of Spanish (lips nearly meet)
    "p": ("PP",),
    "b": ("PP",),
    "m": ("PP",),
    "B": ("PP",),
    # FF (lower lip to upper teeth): f, v, and the labiodental approximant
    "f": ("FF",),
    "v": ("FF",),
    "V#": ("FF",),
    # TH (tongue between the teeth): T (thin), D (this)
    "T": ("TH",),
    "D": ("TH",),
    # DD (tongue tip on the ridge): t, d, en-us flapped and variant t
    "t": ("DD",),
    "d": ("DD",),
    "t#": ("DD",),
    "t2": ("DD",),
    "*": ("DD",),
    "**": ("DD",),
    # kk (tongue back raised): k, g, the velar nasal N (sing), x (loch), C (ich), G, q
    "k": ("kk",),
    "g": ("kk",),
    "N": ("kk",),
    "x": ("kk",),
    "C": ("kk",),
    "G": ("kk",),
    "Q": ("kk",),
    "q": ("kk",),
    # CH (lips pushed out, teeth close): tS (chair), dZ (join), S (she), Z (measure)
    "tS": ("CH",),
    "dZ": ("CH",),
    "S": ("CH",),
    "Z": ("CH",),
    "ts": ("SS",),
    "dz": ("SS",),
    # SS (teeth close, lips spread a little): s, z
    "s": ("SS",),
    "z": ("SS",),
    "z2": ("SS",),
    # nn (tongue tip up, mouth slightly open): n, l, their syllabic and palatal forms
    "n": ("nn",),
    "n-": ("nn",),
    "n^": ("nn",),
    "l": ("nn",),
    "l^": ("nn",),
    "L": ("nn",),
    "@L": ("nn",),
    # RR (lips slightly rounded): r, and the r-coloured central vowels of en-us (bird, letter)
    "r": ("RR",),
    "r-": ("RR",),
    "R": ("RR",),
    "3": ("RR",),
    "3:": ("RR",),
    # aa (jaw wide open): the open vowels (car, cat, cup, reduced "a")
    "A:": ("aa",),
    "A": ("aa",),
    "aa": ("aa",),
    "a": ("aa",),
    "a:": ("aa",),
    "a#": ("aa",),
    "V": ("aa",),
    # E (mid, spread): bed, and the schwas (the nearest of the five vowel visemes)
    "E": ("E",),
    "e": ("E",),
    "e:": ("E",),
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
    # oh (open rounded): top, thought; the front rounded vowels of French and German (peu, schön)
    "0": ("oh",),
    "O": ("oh",),
    "O:": ("oh",),
    "O2": ("oh",),
    "o": ("oh",),
    "o:": ("oh",),
    "W": ("oh",),
    "Y": ("oh",),
    "Y:": ("oh",),
    # ou (close rounded): book, two, the glide w; the front rounded y (French "tu", German "über")
    "U": ("ou",),
    "u": ("ou",),
    "u:": ("ou",),
    "w": ("ou",),
    "y": ("ou",),
    "y:": ("ou",),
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

#: Sounds without a mouth shape of their own: the lips are already in the next sound's shape.
TRANSPARENT = frozenset({"h", "?", ";", "h#"})

# Stress marks espeak-ng puts in front of a phoneme's name: primary, secondary, unstressed.
_STRESS = {"'": 2, ",": 1, "%": 0, "=": 0}

# The last resort, by the first character: what a sound spelled so most likely looks like.
_BY_FIRST_CHARACTER = {
    "a": "aa",
    "A": "aa",
    "e": "E",
    "E": "E",
    "@": "E",
    "i": "ih",
    "I": "ih",
    "o": "oh",
    "O": "oh",
    "0": "oh",
    "u": "ou",
    "U": "ou",
    "y": "ou",
    "Y": "oh",
    "p": "PP",
    "b": "PP",
    "m": "PP",
    "f": "FF",
    "v": "FF",
    "t": "DD",
    "d": "DD",
    "k": "kk",
    "g": "kk",
    "x": "kk",
    "s": "SS",
    "z": "SS",
    "S": "CH",
    "Z": "CH",
    "n": "nn",
    "l": "nn",
    "r": "RR",
    "R": "RR",
    "j": "ih",
    "w": "ou",
}
_MODIFIERS = ":~^#-23;!*"
_NEUTRAL = ("E",)


@dataclass(frozen=True)
class Phone:
    """A sound with its time span: the visemes it runs through, and whether it is stressed."""

    symbol: str  # as espeak-ng reported it, stress mark included
    start: float
    end: float
    visemes: tuple[int, ...]  # viseme numbers, () for a transparent sound
    stress: int  # 2 primary, 1 secondary, 0 none

    @property
    def pause(self) -> bool:
        return self.visemes == (0,)


def split_stress(symbol: str) -> tuple[str, int]:
    """(``'oU`` -> ``oU``, 2): the mnemonic without its stress mark, and the stress."""
    stress = 0
    while symbol and symbol[0] in _STRESS:
        stress = max(stress, _STRESS[symbol[0]])
        symbol = symbol[1:]
    return symbol, stress


def viseme_names(symbol: str) -> tuple[tuple[str, ...], bool]:
    """(viseme names, whether the table had the symbol) for a mnemonic without stress mark.

    Pauses (``_``, ``_:``, ``_!`` ...) are silence; transparent sounds give ``()``.
    """
    if not symbol or symbol.startswith("_"):
        return ("sil",), True
    if symbol in TRANSPARENT:
        return (), True
    if symbol in PHONEME_VISEMES:
        return PHONEME_VISEMES[symbol], True
    stripped = symbol
    while len(stripped) > 1 and stripped[-1] in _MODIFIERS:
        stripped = stripped[:-1]
        if stripped in PHONEME_VISEMES:
            return PHONEME_VISEMES[stripped], False
    first = _BY_FIRST_CHARACTER.get(symbol[0])
    return ((first,) if first else _NEUTRAL), False


def phones(
    symbols: Sequence[str], starts: Sequence[float], end: float
) -> tuple[list[Phone], list[str]]:
    """Timed mnemonics (each lasting until the next starts, the last until ``end``) as phones.

    Silence fills the time before the first. Sounds of no duration are dropped. Also returns the
    symbols the table did not have (they were given the nearest shape).
    """
    timed: list[tuple[str, float, float]] = []
    if starts and starts[0] > 0:
        timed.append(("_", 0.0, float(starts[0])))
    bounds = [*starts[1:], end]
    timed += [(s, float(a), float(b)) for s, a, b in zip(symbols, starts, bounds, strict=True)]
    out: list[Phone] = []
    unknown: list[str] = []
    for symbol, a, b in timed:
        if b <= a:
            continue
        bare, stress = split_stress(symbol)
        names, known = viseme_names(bare)
        if not known and bare not in unknown:
            unknown.append(bare)
        numbers = tuple(VISEMES[name].number for name in names)
        out.append(Phone(symbol, a, b, numbers, stress))
    return out, unknown
