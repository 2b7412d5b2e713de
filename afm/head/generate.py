"""generate_head(): assemble the skin and the separate parts, with their feature points."""

from __future__ import annotations

import copy
from functools import lru_cache

import numpy as np

from afm.model import Part

from . import fdps as fdp_table
from .basemesh import H_BASE, HalfMesh, build_base
from .colors import skin_colours
from .eyes import eyeball
from .geometry import HeadGeometry
from .model import Head
from .mouth_parts import arch_specs, teeth_arch, tongue
from .proportions import HeadProportions
from .skin import mirror_half, refine_half

MIN_VERTICES = 500
MAX_VERTICES = 100_000


@lru_cache(maxsize=4)
def _geometry(prop: HeadProportions) -> HeadGeometry:
    return HeadGeometry(prop)


@lru_cache(maxsize=4)
def _base(prop: HeadProportions) -> HalfMesh:
    return build_base(_geometry(prop), H_BASE)


def generate_head(vertices: int = 2000, proportions: HeadProportions | None = None) -> Head:
    """Build a procedural adult head whose skin has ``vertices`` vertices (+-1, for the mirror symmetry).

    Deterministic: the same arguments give identical arrays. Units mm, MPEG-4 axes (+x = the face's own
    left, +y up, +z out of the face); origin between the ear canals at the height of the pupils (roughly the
    centre of the head). ``vertices`` counts the skin only (500 ... 100000); the eyeballs, teeth and tongue
    scale with it (about vertices/12 each, within fixed bounds).
    """
    if not MIN_VERTICES <= vertices <= MAX_VERTICES:
        raise ValueError(
            f"vertices must be between {MIN_VERTICES} and {MAX_VERTICES}, got {vertices}"
        )
    prop = proportions or HeadProportions()
    geom = _geometry(prop)
    half = refine_half(geom, int(vertices), copy.deepcopy(_base(prop)))
    sk = mirror_half(half)
    parts: dict[str, Part] = {}
    fdps: dict[str, tuple[str, int]] = {}

    parts["skin"] = Part(
        "skin",
        sk.vertices,
        sk.triangles,
        role="skin",
        colors=skin_colours(geom, sk.vertices, sk.vpatch),
    )
    for name, i in sk.fdp_left.items():
        fdps[name] = ("skin", int(i))
        if name in fdp_table.MIRROR:
            fdps[fdp_table.MIRROR[name]] = ("skin", int(sk.mirror[i]))
    fdps["11.5"] = fdps["11.4"]  # bald head: no hair thickness

    # Eyeballs.
    n_part = int(np.clip(vertices // 12, 150, 2500))
    c_l = geom.eye.centre
    for role, c, fdp in (("eye_l", c_l, "3.5"), ("eye_r", c_l * (-1.0, 1.0, 1.0), "3.6")):
        V, F, C, pupil = eyeball(prop, c, n_part)
        if role == "eye_r":
            V = V.copy()
            V[:, 0] = (
                2.0 * c[0] - V[:, 0]
            )  # mirror about the eye's own centre keeps the pupil on +z
            F = F[:, [0, 2, 1]]
        parts[role] = Part(role, V, F, role=role, colors=C)
        fdps[fdp] = (role, int(pupil))

    # Teeth and tongue.
    up_spec, lo_spec = arch_specs(geom.cavity)
    h_teeth = float(np.sqrt(3300.0 / (0.866 * n_part)))
    for role, spec in (("teeth_upper", up_spec), ("teeth_lower", lo_spec)):
        V, F, C, roles = teeth_arch(spec, h_teeth)
        parts[role] = Part(role, V, F, role=role, colors=C)
        if role == "teeth_upper":
            fdps["9.10"] = (role, roles["labial_bottom"])
            fdps["9.8"] = (role, roles["lingual_bottom"])
            fdps["9.9"] = (role, roles["labial_top"])
        else:
            fdps["9.11"] = (role, roles["labial_top"])
    h_tongue = float(np.sqrt(4500.0 / (0.866 * n_part)))
    V, F, C, roles = tongue(geom.cavity, lo_spec, h_tongue)
    parts["tongue"] = Part("tongue", V, F, role="tongue", colors=C)
    for k, i in roles.items():
        fdps[k] = ("tongue", int(i))

    P = prop
    landmarks = {
        "eye_centre_l": c_l.copy(),
        "eye_centre_r": c_l * (-1.0, 1.0, 1.0),
        "neck_pivot": np.array([0.0, P.ear_bottom_y - 6.0, P.neck_centre_z - 6.0]),
        "jaw_pivot_l": np.array([52.0, -16.0, 8.0]),
        "jaw_pivot_r": np.array([-52.0, -16.0, 8.0]),
    }
    missing = set(fdp_table.ALL_FDPS) - set(fdps)
    if missing:
        raise RuntimeError(f"feature points not placed: {sorted(missing)}")
    return Head(
        parts,
        dict(sorted(fdps.items(), key=lambda kv: _fdp_key(kv[0]))),
        landmarks,
        sk.mirror.astype(np.int32),
        prop,
    )


def _fdp_key(name: str):
    g, i = name.split(".")
    return int(g), int(i)
