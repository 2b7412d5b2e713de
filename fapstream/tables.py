"""The MPEG-4 face animation tables as typed records with look-ups by number and by name.

>>> import fapstream
>>> fapstream.FAPS["open_jaw"].number
3
>>> fapstream.FAPS[3].unit
'MNS'
>>> fapstream.FDPS["2.1"].faps
(3, 14, 15)

Axes follow the standard: +x is the face's own left, +y up, +z out of the face (the gaze direction).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Generic, TypeVar

from fapstream._tabledata import FAP_ROWS, FDP_ROWS

#: Number of FAPs in the standard (2 high-level + 66 low-level).
NUM_FAPS = 68
#: FAPs 1 and 2 are the high-level viseme and expression; the low-level ones are 3..NUM_FAPS.
FIRST_LOW_LEVEL_FAP = 3

#: One angle unit (AU) in radians.
ANGLE_UNIT = 1e-5

# Translation of the table's "positive motion" words into unit vectors (MPEG-4 axes).
_MOTION_VECTORS: dict[str, tuple[float, float, float]] = {
    "left": (1.0, 0.0, 0.0),
    "right": (-1.0, 0.0, 0.0),
    "up": (0.0, 1.0, 0.0),
    "down": (0.0, -1.0, 0.0),
    "forward": (0.0, 0.0, 1.0),
}

# Angle FAPs rotate about a fixed axis; the sign is chosen so that a positive value gives the table's
# positive motion under the right-hand rule: pitch down turns the gaze (+z) towards -y, which is a
# positive rotation about +x; yaw left turns it towards +x (about +y); roll right tips the top of
# the head (+y) towards -x (about +z).
_ROTATION_AXES: dict[int, tuple[float, float, float]] = {
    23: (0.0, 1.0, 0.0),
    24: (0.0, 1.0, 0.0),
    25: (1.0, 0.0, 0.0),
    26: (1.0, 0.0, 0.0),
    48: (1.0, 0.0, 0.0),
    49: (0.0, 1.0, 0.0),
    50: (0.0, 0.0, 1.0),
}


@dataclass(frozen=True)
class FAP:
    """One facial animation parameter of the standard.

    ``unit`` is the FAPU that scales it (``"MNS"``, ``"MW"``, ``"ENS"``, ``"ES"``, ``"IRISD"``, ``"AU"``) or
    ``None`` for the two high-level FAPs. ``direction`` is the unit vector of positive motion for
    translation FAPs, ``axis`` the rotation axis for angle FAPs (right-hand rule), both ``None`` where
    the motion is neither (pupil dilation, tongue roll, high-level FAPs). ``range`` is the range the
    standard's codec covers at the finest quantiser (its default I-frame range times ``quant_step``);
    values outside it are legal in a file but unusual.
    """

    number: int
    name: str
    description: str
    unit: str | None
    bidirectional: bool | None
    motion: str | None
    group: int
    feature_point: str | None
    quant_step: int
    range: tuple[int, int] | None
    direction: tuple[float, float, float] | None
    axis: tuple[float, float, float] | None

    @property
    def index(self) -> int:
        """Column of this FAP in a ``FapStream``'s ``mask`` and ``values`` arrays."""
        return self.number - 1

    @property
    def is_high_level(self) -> bool:
        return self.number <= 2

    @property
    def is_angle(self) -> bool:
        return self.unit == "AU"


@dataclass(frozen=True)
class FeaturePoint:
    """One MPEG-4 feature point (FDP), e.g. ``"2.1"`` (bottom of the chin)."""

    name: str
    group: int
    index: int
    description: str
    faps: tuple[int, ...]

    @property
    def side(self) -> str:
        """``"left"``, ``"right"`` or ``"middle"``, from the description (the face's own sides)."""
        text = self.description.lower()
        if "left" in text and "right" not in text:
            return "left"
        if "right" in text and "left" not in text:
            return "right"
        return "middle"


@dataclass(frozen=True)
class FapuDefinition:
    """How a FAPU0 length is measured on the neutral face: ``point_a[axis] - point_b[axis]``.

    Where the standard gives two equal definitions (IRISD0 on either eye), ``pairs`` lists both and
    the measured value is the mean of those whose points are present.
    """

    name: str
    description: str
    pairs: tuple[tuple[str, str], ...]
    axis: int


@dataclass(frozen=True)
class Viseme:
    number: int
    name: str
    phonemes: str
    examples: str


@dataclass(frozen=True)
class Expression:
    number: int
    name: str
    description: str


K = TypeVar("K")
V = TypeVar("V")


class Table(Mapping, Generic[V]):
    """A read-only table of records looked up by number or by name."""

    def __init__(self, records: list[V], number_key: str | None, title: str) -> None:
        self._records = list(records)
        self._by_name = {r.name: r for r in self._records}
        self._by_number = {getattr(r, number_key): r for r in self._records} if number_key else {}
        self._title = title

    def __getitem__(self, key: int | str) -> V:
        try:
            if isinstance(key, (int,)) and not isinstance(key, bool) and self._by_number:
                return self._by_number[key]
            return self._by_name[key]
        except KeyError:
            raise KeyError(f"no {self._title} {key!r}") from None

    def __iter__(self) -> Iterator[str]:
        return iter(self._by_name)

    def __len__(self) -> int:
        return len(self._records)

    def records(self) -> list[V]:
        """The records in table order."""
        return list(self._records)

    def __repr__(self) -> str:
        return f"<{self._title} table, {len(self)} entries>"


def _fap_record(row: tuple) -> FAP:
    number, name, description, unit, bidirectional, motion, group, point, qstep, irange = row
    if irange is None:
        value_range = None
    else:
        top = irange * qstep
        value_range = (-top if bidirectional else 0, top)
    return FAP(
        number=number,
        name=name,
        description=description,
        unit=unit,
        bidirectional=bidirectional,
        motion=motion,
        group=group,
        feature_point=point.split(",")[0] if point else None,
        quant_step=qstep,
        range=value_range,
        direction=None if unit == "AU" else _MOTION_VECTORS.get(motion or ""),
        axis=_ROTATION_AXES.get(number),
    )


def _fdp_record(row: tuple) -> FeaturePoint:
    name, description, faps = row
    group, index = (int(part) for part in name.split("."))
    return FeaturePoint(name=name, group=group, index=index, description=description, faps=faps)


FAPS: Table[FAP] = Table([_fap_record(r) for r in FAP_ROWS], "number", "FAP")
FDPS: Table[FeaturePoint] = Table([_fdp_record(r) for r in FDP_ROWS], None, "feature point")

FAPU_DEFINITIONS: dict[str, FapuDefinition] = {
    d.name: d
    for d in (
        FapuDefinition(
            "IRISD0", "iris diameter (upper to lower eyelid)", (("3.1", "3.3"), ("3.2", "3.4")), 1
        ),
        FapuDefinition("ES0", "eye separation (pupil to pupil)", (("3.5", "3.6"),), 0),
        FapuDefinition("ENS0", "eye to nose separation", (("3.5", "9.15"),), 1),
        FapuDefinition("MNS0", "mouth to nose separation", (("9.15", "2.2"),), 1),
        FapuDefinition("MW0", "mouth width", (("8.3", "8.4"),), 0),
    )
}

#: FAPU name used by a FAP's ``unit`` -> the FAPU0 length it is measured in (1 unit = FAPU0 / 1024).
FAPU_OF_UNIT: dict[str, str] = {
    "IRISD": "IRISD0",
    "ES": "ES0",
    "ENS": "ENS0",
    "MNS": "MNS0",
    "MW": "MW0",
}

VISEMES: Table[Viseme] = Table(
    [
        Viseme(0, "sil", "", "(neutral face)"),
        Viseme(1, "PP", "p, b, m", "put, bed, mill"),
        Viseme(2, "FF", "f, v", "far, voice"),
        Viseme(3, "TH", "T, D", "think, that"),
        Viseme(4, "DD", "t, d", "tip, doll"),
        Viseme(5, "kk", "k, g", "call, gas"),
        Viseme(6, "CH", "tS, dZ, S", "chair, join, she"),
        Viseme(7, "SS", "s, z", "sir, zeal"),
        Viseme(8, "nn", "n, l", "lot, not"),
        Viseme(9, "RR", "r", "red"),
        Viseme(10, "aa", "A:", "car"),
        Viseme(11, "E", "e", "bed"),
        Viseme(12, "ih", "I", "tip"),
        Viseme(13, "oh", "Q", "top"),
        Viseme(14, "ou", "U", "book"),
    ],
    "number",
    "viseme",
)

EXPRESSIONS: Table[Expression] = Table(
    [
        Expression(0, "neutral", "no expression"),
        Expression(1, "joy", "eyebrows relaxed; mouth open, corners pulled back towards the ears"),
        Expression(2, "sadness", "inner eyebrows bent upward; eyes slightly closed; mouth relaxed"),
        Expression(
            3,
            "anger",
            "inner eyebrows pulled down and together; eyes wide open; lips pressed or showing teeth",
        ),
        Expression(
            4, "fear", "eyebrows raised and pulled together, inner parts bent upward; eyes alert"
        ),
        Expression(5, "disgust", "eyebrows and eyelids relaxed; upper lip raised and curled"),
        Expression(
            6, "surprise", "eyebrows raised; upper eyelids wide open, lower relaxed; jaw open"
        ),
    ],
    "number",
    "expression",
)

#: Largest viseme select, viseme blend, expression select and expression intensity.
MAX_VISEME = 14
MAX_BLEND = 63
MAX_EXPRESSION = 6
MAX_INTENSITY = 63
