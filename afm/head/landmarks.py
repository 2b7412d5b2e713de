"""Constructed points and curves on the skin: feature points, rings around the eyes and lips, the midline.

Every point here is placed by a rule on the constructed surface (a design position cast onto the skin), never
found by searching the finished mesh. Points are for the left half (x >= 0); right ones are mirror images.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import PchipInterpolator

from .cast import cast_from, cast_outermost, project_newton
from .curves import Curve
from .geometry import HeadGeometry

# Junction between the head and the neck used while triangulating (a plane tilted up towards the nape).
JUNCTION_PLANE = (HeadGeometry.JUNCTION_N, HeadGeometry.JUNCTION_C)  # n . x = c


def frontal_cast(geom: HeadGeometry, xy) -> np.ndarray:
    """Skin points seen straight from the front at the given (x, y)."""
    xy = np.atleast_2d(np.asarray(xy, dtype=float))
    starts = np.column_stack([xy, np.full(len(xy), 140.0)])
    pts, ok = cast_from(geom.shape.outer, starts, (0.0, 0.0, -1.0), 230.0, step=1.0)
    assert ok.all(), "frontal cast missed the head"
    return pts


def midline(geom: HeadGeometry) -> Curve:
    """The outer skin's x = 0 profile, from the front of the neck over the face and skull to the nape."""
    C = geom.centre
    a = np.radians(np.linspace(-75.0, 228.0, 1600))
    d = np.stack([np.zeros_like(a), np.sin(a), np.cos(a)], axis=1)
    pts, ok = cast_outermost(geom.shape.outer, np.tile(C, (len(a), 1)), d, t_max=200.0, step=1.0)
    assert ok.all()
    pts[:, 0] = 0.0
    n, c = JUNCTION_PLANE
    keep = pts @ n > c - 8.0
    return Curve(pts[keep], closed=False)


def junction(geom: HeadGeometry) -> Curve:
    """Left half of the head/neck junction loop (front midline -> back midline), in the tilted plane."""
    n, c = JUNCTION_PLANE
    nn = n / np.linalg.norm(n)
    # Point of the neck's centre line in the plane.
    ys = np.linspace(-140.0, -60.0, 801)
    zs = geom.shape.neck_centre(ys)
    k = int(np.argmin(np.abs(n[1] * ys + n[2] * zs - c)))
    A = np.array([0.0, ys[k], zs[k]])
    e1 = np.array([1.0, 0.0, 0.0])
    e2 = np.cross(e1, nn)  # forward and down
    th = np.linspace(0.0, np.pi, 300)
    d = np.outer(np.sin(th), e1) + np.outer(np.cos(th), e2)
    pts, ok = cast_outermost(geom.shape.outer, np.tile(A, (len(th), 1)), d, t_max=120.0, step=1.0)
    assert ok.all()
    pts[[0, -1], 0] = 0.0
    return Curve(pts, closed=False)


# Vermilion border (outer lip contour) heights above / below the crease, as (x, height) control points.
_UPPER_BORDER = [
    (0.0, 8.5),
    (3.0, 9.1),
    (6.0, 9.6),
    (12.5, 7.8),
    (18.5, 4.9),
    (22.5, 2.1),
    (25.0, 0.0),
]
_LOWER_BORDER = [(0.0, 9.5), (6.0, 9.3), (12.5, 8.1), (18.5, 5.3), (22.5, 2.3), (25.0, 0.0)]


def lip_ring(geom: HeadGeometry) -> tuple[Curve, dict[str, float]]:
    """Left half of the outer lip contour (8.1 -> 8.3 -> 8.2) and the arc-length parameters of its FDPs."""
    cav = geom.cavity
    xo = geom.prop.mouth_half_width
    up = PchipInterpolator(*np.array(_UPPER_BORDER).T)
    lo = PchipInterpolator(*np.array(_LOWER_BORDER).T)
    # Dense in x near the corner, where the contour turns.
    t = np.linspace(0.0, 1.0, 160)
    xs = xo * np.sin(0.5 * np.pi * t)
    yc, _ = cav.crease(xs)
    upper = np.column_stack([xs, yc + up(xs)])
    lower = np.column_stack([xs[::-1][1:], (yc - lo(xs))[::-1][1:]])
    pts = frontal_cast(geom, np.vstack([upper, lower]))
    curve = Curve(pts, closed=False)
    nu = len(upper)

    def at(i):
        return float(curve.s[i])

    def upper_x(x):
        return at(int(np.argmin(np.abs(xs - x))))

    def lower_x(x):
        return at(nu - 1 + int(np.argmin(np.abs(xs[::-1][1:] - x))) + 1)

    params = {
        "8.1": 0.0,
        "8.10": upper_x(6.0),
        "8.5": upper_x(0.5 * xo),
        "8.3": at(nu - 1),
        "8.7": lower_x(0.5 * xo),
        "8.2": curve.length,
    }
    return curve, params


def eye_ring(geom: HeadGeometry) -> tuple[Curve, dict[str, float]]:
    """Closed ring on the outer lids ~5 mm outside the margin (it carries 3.13 and 3.9), inner end first.

    Built in the front view: the margin's (x, y) outline offset outwards (round at the corners), then cast
    onto the skin.
    """
    e, m = geom.eye, geom.margin
    us = np.linspace(0.0, m.length, 721)[:-1]
    xy = m.eval(us)[:, :2]
    # Outward 2-D normals of the outline (the loop runs inner corner -> upper lid -> outer corner -> lower lid).
    tang = np.roll(xy, -3, axis=0) - np.roll(xy, 3, axis=0)
    nrm = np.column_stack([-tang[:, 1], tang[:, 0]])
    nrm /= np.linalg.norm(nrm, axis=1)[:, None]
    centre = xy.mean(axis=0)
    nrm *= np.sign(np.einsum("ij,ij->i", nrm, xy - centre))[:, None]
    # Smooth the normals along the loop so the offset sweeps round the corners.
    for _ in range(40):
        nrm = 0.5 * nrm + 0.25 * (np.roll(nrm, 1, axis=0) + np.roll(nrm, -1, axis=0))
        nrm /= np.linalg.norm(nrm, axis=1)[:, None]
    upper = xy[:, 1] > np.interp(xy[:, 0], *_lid_midline(xy))
    off = np.where(upper, 5.5, 4.5)
    ring_xy = xy + off[:, None] * nrm
    pts = frontal_cast(geom, ring_xy)
    curve = Curve(pts, closed=True)
    s0 = -e.phi_mid / e.phi_half
    uu = np.arccos(-s0) / (2.0 * np.pi)
    p31 = e.margin_points(np.array([uu]))[0]
    p33 = e.margin_points(np.array([1.0 - uu]))[0]
    iu = int(np.argmin(np.abs(xy[:, 0] - p31[0]) + 100.0 * ~upper))
    il = int(np.argmin(np.abs(xy[:, 0] - p33[0]) + 100.0 * upper))
    return curve, {"3.13": float(curve.s[iu]), "3.9": float(curve.s[il])}


def _lid_midline(xy):
    """Line between the two eye corners (x-sorted), to tell upper-lid points from lower-lid ones."""
    i0, i1 = int(np.argmin(xy[:, 0])), int(np.argmax(xy[:, 0]))
    return np.array([xy[i0, 0], xy[i1, 0]]), np.array([xy[i0, 1], xy[i1, 1]])


def margin_params(geom: HeadGeometry) -> dict[str, float]:
    e, m = geom.eye, geom.margin
    s0 = -e.phi_mid / e.phi_half
    uu = np.arccos(-s0) / (2.0 * np.pi)
    return {
        "3.11": 0.0,
        "3.1": m.nearest_param(e.margin_points(np.array([uu]))[0]),
        "3.7": m.nearest_param(e.margin_points(np.array([0.5]))[0]),
        "3.3": m.nearest_param(e.margin_points(np.array([1.0 - uu]))[0]),
    }


def lens_params(geom: HeadGeometry) -> dict[str, float]:
    lens, cav = geom.lens, geom.cavity
    half = 0.5 * cav.x_corner
    n = len(cav.tab_x)
    k = int(np.argmin(np.abs(cav.tab_x - half)))
    return {
        "2.2": 0.0,
        "2.6": float(lens.s[k]),
        "2.4": float(lens.s[n - 1]),
        "2.8": float(lens.s[2 * (n - 1) - k]),
        "2.3": lens.length,
    }


def pocket_ring(geom: HeadGeometry, depth: float = 4.0) -> Curve:
    """Left half of a ring inside the mouth, ``depth`` mm behind the lip edges (on the inner faces of the lips)."""
    cav = geom.cavity
    k = cav.WEDGE_SLOPE
    t = np.linspace(0.0, 1.0, 120)
    xs = cav.x_corner * np.sin(0.5 * np.pi * t)
    U = cav.edge("U", xs) + depth * np.array([0.0, k, -1.0])
    L = cav.edge("L", xs) + depth * np.array([0.0, -k, -1.0])
    # Round the lateral end (the wedge closes ~1 mm beyond the corner).
    ang = np.linspace(0.0, np.pi, 25)[1:-1]
    yc, zc = cav.crease(cav.x_corner)
    half_h = depth * k
    end = np.column_stack(
        [cav.x_corner + 1.2 * np.sin(ang), yc + half_h * np.cos(ang), np.full_like(ang, zc - depth)]
    )
    pts = np.vstack([U, end, L[::-1]])
    pts = project_newton(cav.f, pts, iters=6)
    pts[[0, -1], 0] = 0.0
    return Curve(pts, closed=False)


def feature_points(geom: HeadGeometry) -> dict[str, np.ndarray]:
    """Left / off-midline feature points of the outer skin that are not on a lip or eye curve.

    Each is the first skin point met when walking from a design position in a design direction.
    """
    P = geom.prop
    gx, gy, gz = P.gonion
    cx, cy, cz = P.cheekbone
    front = (0.0, 0.0, -1.0)

    def fr(x, y):
        return (x, y, 140.0), front

    up = np.array([0.0, np.cos(np.radians(15.0)), -np.sin(np.radians(15.0))])  # ear axis leans back
    ye = 0.5 * (P.ear_top_y + P.ear_bottom_y)
    ce = np.array([70.0, ye, -17.0])
    rays = {
        "4.1": fr(16.0, P.brow_y - 2.0),
        "4.3": fr(31.0, P.brow_y + 4.0),
        "4.5": fr(48.0, P.brow_y - 2.0),
        "5.1": fr(38.0, -47.0),
        "5.3": ((cx + 30.0, cy, cz + 52.0), (-0.5, 0.0, -0.866)),
        "9.1": ((45.0, P.subnasale_y + 5.5, P.subnasale_z + 0.5), (-1.0, 0.0, 0.0)),
        "9.5": fr(12.0, P.subnasale_y + 0.5),
        "9.7": fr(6.0, P.nasion_y - 4.0),
        "9.13": fr(8.0, -14.0),
        "2.11": fr(17.0, P.chin_y + 10.0),
        "2.13": ((gx + 40.0, gy - 40.0, gz), (-0.707, 0.707, 0.0)),
        "11.3": ((110.0, P.hairline_y - 10.0, 110.0), (-0.6, 0.0, -0.8)),
        "10.1": (ce + 60.0 * up, -up),
        "10.5": (ce - 60.0 * up, up),
        "10.3": ((74.0, ye - 2.0, -90.0), (0.0, 0.0, 1.0)),
        "10.9": ((110.0, P.ear_top_y - 9.0, -1.0), (-1.0, 0.0, 0.0)),
        "10.7": ((110.0, P.ear_bottom_y + 7.0, -4.0), (-1.0, 0.0, 0.0)),
    }
    starts = np.array([np.asarray(r[0], dtype=float) for r in rays.values()])
    dirs = np.array([np.asarray(r[1], dtype=float) / np.linalg.norm(r[1]) for r in rays.values()])
    pts, ok = cast_from(geom.shape.outer, starts, dirs, 230.0, step=1.0)
    assert ok.all(), "a feature point ray missed the head"
    return dict(zip(rays, pts, strict=True))


def _subnasale(mid: Curve, P) -> float:
    """Where the profile turns from the upper lip (rising) to the underside of the nose (running forward):
    the first point, going up, whose tangent is at 45 degrees between the two."""
    p, s = mid.pts, mid.s
    t = np.gradient(p, axis=0)
    region = np.nonzero(
        (p[:, 2] > 60.0) & (p[:, 1] > P.subnasale_y - 8.0) & (p[:, 1] < P.nose_tip_y)
    )[0]
    turn = region[t[region, 2] > np.abs(t[region, 1])]
    return float(s[turn[0]])


def midline_feature_params(geom: HeadGeometry, mid: Curve) -> dict[str, float]:
    """Arc-length parameters on the midline profile of the midline feature points (rules on the profile)."""
    P = geom.prop
    p = mid.pts
    s = mid.s

    def pick(mask, key):
        idx = np.nonzero(mask)[0]
        return float(s[idx[int(np.argmin(key[idx]))]])

    y, z = p[:, 1], p[:, 2]
    front = z > 20.0
    return {
        "2.1": pick(front & (y < P.chin_y + 25.0) & (z > 40.0), y),  # lowest point of the chin
        "2.10": pick(
            front & (y < P.stomion_y - 25.0) & (y > P.chin_y), -z
        ),  # most forward point of the chin
        "9.15": _subnasale(mid, P),
        "9.3": pick(front & (y > P.subnasale_y) & (y < P.nasion_y), -z),  # nose tip
        "9.12": pick(front & (y > P.nose_tip_y) & (y < P.nasion_y), np.abs(y + 14.0)),  # rhinion
        "11.1": pick(front & (y > P.brow_y), np.abs(y - P.hairline_y)),
        "11.4": pick(np.ones_like(y, dtype=bool), -y),  # top of the skull
        "11.6": pick((z < -40.0) & (y > -40.0), z),  # back of the skull
    }
