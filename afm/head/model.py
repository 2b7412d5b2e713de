"""Plain containers for a generated head (no algorithms)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from afm.model import Part

from .proportions import HeadProportions


@dataclass
class Head:
    """A generated head.

    parts: "skin", "eye_l", "eye_r", "teeth_upper", "teeth_lower", "tongue", each an `afm.Part`
        named and typed by its role: vertices in millimetres, MPEG-4 axes; triangles
        counter-clockwise seen from outside; vertex colours.
    fdps: MPEG-4 feature point name ("2.1") -> (part name, vertex index in that part).
    landmarks: constructed points that are not mesh vertices (mm): "eye_centre_l/r", "neck_pivot"
        (top of the spine, rotation centre for FAPs 48-50), "jaw_pivot_l/r" (approximate jaw joints).
    skin_mirror: (V_skin,) int32, index of each skin vertex's mirror image (x -> -x); the skin is exactly
        symmetric, vertex for vertex.

    Its FAPU0 lengths are ``afm.measure_fapu(head.fdp_positions())``.
    """

    parts: dict[str, Part]
    fdps: dict[str, tuple[str, int]]
    landmarks: dict[str, np.ndarray] = field(default_factory=dict)
    skin_mirror: np.ndarray | None = None
    proportions: HeadProportions = field(default_factory=HeadProportions)

    def fdp_position(self, name: str) -> np.ndarray:
        part, i = self.fdps[name]
        return self.parts[part].vertices[i].astype(np.float64)

    def fdp_positions(self) -> dict[str, np.ndarray]:
        """Every feature point's position (mm), by name."""
        return {name: self.fdp_position(name) for name in self.fdps}
