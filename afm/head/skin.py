"""The skin part: base mesh -> refinement to the requested count -> mirrored full mesh.

How the skin is made (see the modules named for details):

1. Shape (:mod:`shape`, :mod:`socket`, :mod:`cavity`): the outer skin is an implicit solid built from
   anatomical primitives placed by :class:`~afm.head.proportions.HeadProportions`; the eye sockets are radial
   surfaces round each eyeball, the mouth cavity an implicit pocket behind the lips.
2. Base mesh (:mod:`basemesh`): a fixed, coarse mesh of the left half with the right topology: the lip edges
   and lid margins are constrained curves shared by the outer skin and the pockets, so the mouth slit and the
   eye openings are real openings that continue into closed pockets; feature points are pinned vertices.
3. Refinement (:mod:`remesh`): edge splits to the exact count, Delaunay flips and tangential relaxation with
   re-projection, all vectorised; nothing is ever removed, so feature points and topology survive.
4. Mirror: the right half is the mirror image, vertex for vertex (``SkinMesh.mirror``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .basemesh import H_BASE, HalfMesh, build_base
from .geometry import HeadGeometry
from .remesh import Remesher


@dataclass
class SkinMesh:
    vertices: np.ndarray  # (V, 3) float64
    triangles: np.ndarray  # (T, 3) int64
    vpatch: np.ndarray  # (V,) patch id per vertex (0 outer skin, 1 mouth, 2 eye socket)
    mirror: np.ndarray  # (V,) index of the mirror-image vertex (x -> -x)
    fdp_left: dict[str, int]  # left and midline feature points -> vertex index
    half_count: int  # vertices of the left half (indices < half_count are the original half)


def refine_half(geom: HeadGeometry, n_full: int, base: HalfMesh | None = None) -> HalfMesh:
    base = base or build_base(geom, H_BASE)
    r = Remesher(geom, base)
    r.refine_to(n_full)
    for _ in range(6):
        r.flip_delaunay()
        r.relax(1)
    r.flip_delaunay()
    return r.m


def mirror_half(h: HalfMesh) -> SkinMesh:
    n = len(h.V)
    mid = h.vmid
    off = np.nonzero(~mid)[0]
    mirror_of = np.arange(n)
    mirror_of[off] = n + np.arange(len(off))
    Vm = h.V[off] * np.array([-1.0, 1.0, 1.0])
    V = np.vstack([h.V, Vm])
    F2 = mirror_of[h.F][:, [0, 2, 1]]
    F = np.vstack([h.F, F2])
    mirror = np.concatenate([mirror_of, off])
    vpatch = np.concatenate([h.vpatch, h.vpatch[off]])
    return SkinMesh(V, F, vpatch, mirror, dict(h.fdp), n)
