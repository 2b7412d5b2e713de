"""Facial animation parameter units (FAPU), measured on the neutral face from its feature points.

A FAP value of 1 moves its feature point by FAPU0 / 1024 (IRISD, ES, ENS, MNS, MW) or turns by
1e-5 rad (AU). The FAPU0 lengths are the standard's distances between feature points (see
`fapstream.FAPU_DEFINITIONS`), in the model's own units.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass

import numpy as np

import fapstream
from afm.errors import FapuError

FAPU_NAMES = ("IRISD0", "ES0", "ENS0", "MNS0", "MW0")


@dataclass(frozen=True)
class Fapu:
    """The five FAPU0 lengths of a face, in model units (the angle unit AU is fixed by the standard)."""

    IRISD0: float
    ES0: float
    ENS0: float
    MNS0: float
    MW0: float

    def __post_init__(self) -> None:
        for name in FAPU_NAMES:
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise FapuError(
                    f"{name} must be a positive length, got {value:g}"
                    + (
                        " (is the mesh mirrored? MPEG-4 puts the face's own left at +x)"
                        if name in ("ES0", "MW0") and value < 0
                        else ""
                    )
                )

    def unit(self, fap: int | str) -> float:
        """Model units (or radians) per unit of this FAP's value."""
        record = fapstream.FAPS[fap]
        if record.unit is None:
            raise FapuError(f"FAP {record.number} ({record.name}) is high-level and has no unit")
        if record.unit == "AU":
            return fapstream.ANGLE_UNIT
        return getattr(self, fapstream.FAPU_OF_UNIT[record.unit]) / 1024.0

    def as_dict(self) -> dict[str, float]:
        return {name: float(value) for name, value in asdict(self).items()}

    @classmethod
    def from_dict(cls, values: Mapping[str, float]) -> Fapu:
        missing = [name for name in FAPU_NAMES if name not in values]
        if missing:
            raise FapuError(f"missing FAPU value(s): {', '.join(missing)}")
        return cls(**{name: float(values[name]) for name in FAPU_NAMES})


def measure_fapu(points: Mapping[str, np.ndarray]) -> Fapu:
    """FAPU0 lengths from feature-point positions (name such as ``"3.5"`` -> (3,) position).

    Raises `FapuError` listing, for every unit that cannot be measured, the points it lacks.
    """
    values: dict[str, float] = {}
    lacking: dict[str, list[str]] = {}
    for name in FAPU_NAMES:
        definition = fapstream.FAPU_DEFINITIONS[name]
        measured = [
            float(points[a][definition.axis] - points[b][definition.axis])
            for a, b in definition.pairs
            if a in points and b in points
        ]
        if measured:
            values[name] = float(np.mean(measured))
        else:
            lacking[name] = sorted({p for pair in definition.pairs for p in pair} - set(points))
    if lacking:
        detail = "; ".join(f"{name} needs {', '.join(pts)}" for name, pts in lacking.items())
        raise FapuError(
            f"cannot measure FAPU from the feature points: {detail} "
            "(give the FAPU explicitly to do without them)"
        )
    return Fapu(**values)
