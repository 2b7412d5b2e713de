"""Teeth (two simple arches) and the tongue, placed inside the mouth cavity from the construction.

Teeth: a band swept along a U-shaped arch, cross-section a rounded rectangle (labial face on the arch
curve), rounded off at both ends. The midline station lies exactly in the plane x = 0, which carries the
teeth feature points:

* 9.10: upper incisal edge, labial (front) corner, on the midline;
* 9.9: upper incisors' labial face at the gum line (top front), on the midline;
* 9.8: upper incisal edge, lingual (inner) corner, on the midline;
* 9.11: lower incisal edge, labial (front) corner, on the midline.

Tongue: stacked super-elliptic rings from the tip (6.1) to the root, flat underneath, resting on the floor
of the cavity inside the lower arch; 6.2 is the top of its middle ring, 6.3 / 6.4 that ring's left / right
extremes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .cavity import MouthCavity
from .rings import ring_surface

TOOTH = (236, 232, 214)
GUM = (196, 110, 110)
TONGUE = (186, 92, 96)
TONGUE_TIP = (196, 106, 108)


@dataclass(frozen=True)
class ArchSpec:
    front_z: float  # z of the labial face at the midline
    half_width: float  # A: x reach of the arch
    depth: float  # B: arch depth scale
    top_y: tuple[float, float]  # top of the band (incisors, molars)
    bottom_y: tuple[float, float]  # bottom of the band
    thickness: tuple[float, float]  # labio-lingual thickness (incisors, molars)
    gum_top: bool  # the gum is on top (upper teeth) or below (lower teeth)


def arch_specs(cav: MouthCavity) -> tuple[ArchSpec, ArchSpec]:
    ys, zs = cav.ys, cav.zs
    # Incisal edges 2 mm above / 3 mm below the slit: through the lips' gap one sees the dark mouth.
    upper = ArchSpec(
        zs - 11.0, 26.5, 38.7, (ys + 10.3, ys + 7.8), (ys + 2.0, ys + 2.0), (6.0, 9.0), True
    )
    lower = ArchSpec(
        zs - 12.5, 25.0, 37.0, (ys - 3.0, ys - 3.0), (ys - 9.3, ys - 8.3), (5.5, 8.5), False
    )
    return upper, lower


S_MAX = np.radians(80.0)  # the arch runs from -80 to +80 degrees of its parameter


def _section(w: float, hgt: float, n_side: int, r: float):
    """Rounded rectangle in local (u = inward from the labial face, v = up) coordinates, corners first.

    Returns (points (k, 2), indices of the corner vertices: labial-bottom, lingual-bottom, lingual-top,
    labial-top).
    """
    r = min(r, 0.45 * w, 0.45 * hgt)
    corners = [(r, r), (w - r, r), (w - r, hgt - r), (r, hgt - r)]
    starts = [np.pi, 1.5 * np.pi, 0.0, 0.5 * np.pi]
    pts, cidx = [], []
    for (cx, cy), a0 in zip(corners, starts, strict=True):
        arc = a0 + np.linspace(0.0, 0.5 * np.pi, 5)
        cidx.append(len(pts) + 2)
        pts.extend(np.column_stack([cx + r * np.cos(arc), cy + r * np.sin(arc)]).tolist())
    pts = np.array(pts)
    # Densify the straight sides so the section has ~n_side points per side.
    out, cmap = [], []
    for i in range(len(pts)):
        p, q = pts[i], pts[(i + 1) % len(pts)]
        if i in cidx:
            cmap.append(len(out))
        L = np.linalg.norm(q - p)
        k = max(1, int(round(L / max(w, hgt) * n_side)))
        out.extend((p + (q - p) * t).tolist() for t in np.linspace(0.0, 1.0, k + 1)[:-1])
    return np.array(out), cmap


def teeth_arch(spec: ArchSpec, h: float):
    """(vertices, triangles, colours, {role: vertex}) of one tooth arch with target edge length ``h``."""
    A, B = spec.half_width, spec.depth
    # Arch length ~ integrate; stations evenly in the parameter, refined by the target length.
    ss = np.linspace(-S_MAX, S_MAX, 2001)
    xz = np.column_stack([A * np.sin(ss), spec.front_z - B * (1.0 - np.cos(ss))])
    L = np.sum(np.linalg.norm(np.diff(xz, axis=0), axis=1))
    n_st = max(8, int(round(L / h)))
    n_st += n_st % 2  # even: a station exactly on the midline
    sts = np.linspace(-S_MAX, S_MAX, n_st + 1)
    sts[n_st // 2] = 0.0
    rings = []
    mid_ring = None
    for s in sts:
        t = abs(s) / S_MAX
        w = spec.thickness[0] + (spec.thickness[1] - spec.thickness[0]) * t
        top = spec.top_y[0] + (spec.top_y[1] - spec.top_y[0]) * t
        bot = spec.bottom_y[0] + (spec.bottom_y[1] - spec.bottom_y[0]) * t
        sec, cidx = _section(w, top - bot, max(3, int(round(max(w, top - bot) / h))), 1.4)
        c = np.array([A * np.sin(s), 0.0, spec.front_z - B * (1.0 - np.cos(s))])
        tang = np.array([A * np.cos(s), 0.0, -B * np.sin(s)])
        tang /= np.linalg.norm(tang)
        inward = np.cross(tang, [0.0, 1.0, 0.0])  # towards the inside of the arch
        inward /= np.linalg.norm(inward)
        if inward @ np.array([-np.sin(s), 0.0, -np.cos(s)]) < 0:
            inward = -inward
        ring = (
            c
            + sec[:, :1] * inward
            + np.column_stack([np.zeros(len(sec)), bot + sec[:, 1], np.zeros(len(sec))])
        )
        if s == 0.0:
            ring[:, 0] = 0.0
            mid_ring = (len(rings), cidx)
        rings.append(ring)

    # Rounded ends: shrink the end sections towards their centre.
    def end_cap(ring, tang):
        cen = ring.mean(axis=0)
        return [cen + 0.55 * (ring - cen) + 0.9 * tang, cen + 1.4 * tang]

    def tangent(s):
        t = np.array([A * np.cos(s), 0.0, -B * np.sin(s)])
        return t / np.linalg.norm(t)

    c0 = end_cap(rings[0], -tangent(sts[0]))
    c1 = end_cap(rings[-1], tangent(sts[-1]))
    all_rings = [c0[0]] + rings + [c1[0]]
    V, F = ring_surface(c0[1], all_rings, c1[1])
    # Colours: gum band on the root side.
    y = V[:, 1]
    lo, hi = y.min(), y.max()
    frac = (y - lo) / (hi - lo)
    gum = frac > 0.78 if spec.gum_top else frac < 0.22
    C = np.where(gum[:, None], np.array(GUM), np.array(TOOTH)).astype(np.uint8)
    # Vertex indices of the midline corners (ring k -> offset 1 + sum of earlier ring sizes).
    k, cidx = mid_ring
    off = 1 + sum(len(r) for r in all_rings[: k + 1])
    roles = {
        "labial_bottom": off + cidx[0],
        "lingual_bottom": off + cidx[1],
        "lingual_top": off + cidx[2],
        "labial_top": off + cidx[3],
    }
    return V, F, C, roles


def tongue(cav: MouthCavity, lower: ArchSpec, h: float):
    """(vertices, triangles, colours, {6.1, 6.2, 6.3, 6.4: vertex}) of the tongue."""
    ys = cav.ys
    z_tip = lower.front_z - lower.thickness[0] - 2.5
    z_back = cav.body_z - cav.body_az + 6.0
    y_bot = cav.floor_y + 1.6
    y_top = ys - 4.0
    half_w = 14.0
    Lz = z_tip - z_back
    n_st = max(6, int(round(Lz / h)))
    n_st += n_st % 2
    ts = np.linspace(0.0, 1.0, n_st + 1)[1:-1]  # 0 = tip, 1 = root (poles excluded)
    rings = []
    mid = None
    for i, t in enumerate(ts):
        z = z_tip - t * Lz
        # Width / height grow quickly from the tip and taper a little at the root.
        g = np.sin(0.5 * np.pi * min(1.0, t / 0.35)) ** 0.8
        w = half_w * (0.35 + 0.65 * g) * (1.0 - 0.15 * max(0.0, t - 0.8) / 0.2)
        hh = (y_top - y_bot) / 1.25 * (0.35 + 0.65 * g)
        n = max(8, int(round(np.pi * (w + hh) / h)))
        n += (-n) % 4  # multiple of 4: vertices at the top, bottom and both sides
        a = 2.0 * np.pi * np.arange(n) / n  # a = 0 top, pi/2 left (+x)
        se = np.sign(np.sin(a)) * np.abs(np.sin(a)) ** 0.6
        ce = np.cos(a)
        yy = np.where(ce > 0, y_bot + hh * ce, y_bot + 0.25 * hh * ce)  # flat-ish underside
        yy = yy + 0.25 * hh
        ring = np.column_stack([w * se, yy, np.full(n, z)])
        rings.append(ring)
        if abs(t - 0.5) < 0.5 / n_st + 1e-9 and mid is None:
            mid = (i, n)
    tip = rings[0].mean(axis=0) + (0.0, 0.0, 1.5)
    tip[0] = 0.0
    root = rings[-1].mean(axis=0) - (0.0, 0.0, 1.0)
    root[0] = 0.0
    V, F = ring_surface(tip, rings, root)
    k, n = mid
    off = 1 + sum(len(r) for r in rings[:k])
    roles = {"6.1": 0, "6.2": off + 0, "6.3": off + n // 4, "6.4": off + 3 * n // 4}
    col = np.tile(np.array(TONGUE), (len(V), 1))
    col[V[:, 2] > z_tip - 6.0] = TONGUE_TIP
    return V, F, col.astype(np.uint8), roles
