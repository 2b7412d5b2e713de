"""Plain containers for a generated head (no algorithms)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .proportions import HeadProportions


@dataclass
class HeadPart:
    """One mesh of the head.

    vertices: (V, 3) float32, millimetres, MPEG-4 axes; triangles: (T, 3) int32, counter-clockwise seen from
    outside; role: the part's name ("skin", "eye_l", ...); colors: (V, 3) uint8 or None.
    """

    vertices: np.ndarray
    triangles: np.ndarray
    role: str
    colors: np.ndarray | None = None

    def __post_init__(self):
        self.vertices = np.ascontiguousarray(self.vertices, dtype=np.float32)
        self.triangles = np.ascontiguousarray(self.triangles, dtype=np.int32)
        if self.vertices.ndim != 2 or self.vertices.shape[1] != 3:
            raise ValueError(f"{self.role}: vertices must be (V, 3), got {self.vertices.shape}")
        if self.triangles.ndim != 2 or self.triangles.shape[1] != 3:
            raise ValueError(f"{self.role}: triangles must be (T, 3), got {self.triangles.shape}")
        if len(self.triangles) and (
            self.triangles.min() < 0 or self.triangles.max() >= len(self.vertices)
        ):
            raise ValueError(
                f"{self.role}: triangle index out of range for {len(self.vertices)} vertices"
            )
        if self.colors is not None:
            self.colors = np.ascontiguousarray(self.colors, dtype=np.uint8)
            if self.colors.shape != self.vertices.shape:
                raise ValueError(
                    f"{self.role}: {len(self.colors)} colours for {len(self.vertices)} vertices"
                )


@dataclass
class Head:
    """A generated head.

    parts: "skin", "eye_l", "eye_r", "teeth_upper", "teeth_lower", "tongue".
    fdps: MPEG-4 feature point name ("2.1") -> (part name, vertex index in that part).
    landmarks: constructed points that are not mesh vertices (mm): "eye_centre_l/r", "neck_pivot"
        (top of the spine, rotation centre for FAPs 48-50), "jaw_pivot_l/r" (approximate jaw joints).
    skin_mirror: (V_skin,) int32, index of each skin vertex's mirror image (x -> -x); the skin is exactly
        symmetric, vertex for vertex.
    """

    parts: dict[str, HeadPart]
    fdps: dict[str, tuple[str, int]]
    landmarks: dict[str, np.ndarray] = field(default_factory=dict)
    skin_mirror: np.ndarray | None = None
    proportions: HeadProportions = field(default_factory=HeadProportions)

    def fdp_position(self, name: str) -> np.ndarray:
        part, i = self.fdps[name]
        return self.parts[part].vertices[i].astype(np.float64)

    def fapu0(self) -> dict[str, float]:
        """FAPU reference distances (mm) as defined in MPEG-4 (NOTES.md section 4)."""
        p = self.fdp_position
        return {
            "IRISD0": float(p("3.1")[1] - p("3.3")[1]),
            "ES0": float(p("3.5")[0] - p("3.6")[0]),
            "ENS0": float(p("3.5")[1] - p("9.15")[1]),
            "MNS0": float(p("9.15")[1] - p("2.2")[1]),
            "MW0": float(p("8.3")[0] - p("8.4")[0]),
        }
