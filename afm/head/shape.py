"""The outer skin of the head as an implicit solid (negative inside), built from anatomical primitives.

The solid has no openings: the eyes are covered by the lid shells (the fissure is cut out later, in the mesh)
and the lips are closed. :mod:`afm.head.cavity` describes the mouth cavity and :mod:`afm.head.socket` the eye
sockets; the mesh joins the three along the lid margins and the lip edges.

Left-right symmetry is exact: every off-midline feature is evaluated at (|x|, y, z).
"""

from __future__ import annotations

import numpy as np

from . import sdf
from .proportions import HeadProportions
from .socket import EyeSocket


class HeadShape:
    def __init__(self, prop: HeadProportions | None = None):
        self.prop = prop or HeadProportions()
        self.eye = EyeSocket(self.prop)

    # The parts are separate methods so that they can be inspected (and tuned) one at a time.
    def skull(self, p):
        P = self.prop
        # Cranium: ellipsoid, narrower at the forehead than at the parietal bones (egg shape seen from above).
        q = p.copy()
        zc, yc = -8.0, 45.0
        taper = 1.0 - 0.10 * np.clip((q[:, 2] - zc) / 95.0, 0.0, 1.0) ** 2
        q[:, 0] = q[:, 0] / taper
        f = sdf.ellipsoid(
            q, (0.0, yc, zc), (0.5 * P.head_breadth, P.vertex_y - yc, 0.5 * P.head_length)
        )
        # Lower cranium (temporal and occipital region down to the ear level).
        f = sdf.smin(f, sdf.ellipsoid(q, (0.0, 5.0, -25.0), (68.0, 60.0, 80.0)), 15.0)
        # Frontal bone: flatter, more upright forehead.
        f = sdf.smin(f, sdf.ellipsoid(p, (0.0, 40.0, 41.5), (57.0, 48.0, 49.0)), 15.0)
        # Brow ridge (supraorbital), a soft horizontal bar.
        f = sdf.smin(f, sdf.ellipsoid(p, (0.0, 18.5, 62.0), (54.0, 11.5, 28.0)), 11.0)
        # Occipital bulge and temples.
        f = sdf.smin(f, sdf.ellipsoid(p, (0.0, 10.0, -62.0), (58.0, 50.0, 38.0)), 20.0)
        return f

    def face(self, p):
        P = self.prop
        a = sdf.mirror_abs_x(p)
        # Mid-face (maxilla and cheeks): curves back strongly away from the midline.
        f = sdf.ellipsoid(p, (0.0, -28.0, 40.0), (58.0, 46.0, 45.0))
        # Front of the mouth region, following the dental arch.
        f = sdf.smin(f, sdf.ellipsoid(p, (0.0, -60.0, 55.0), (36.0, 28.0, 35.0)), 18.0)
        # Skin of the upper lip between nose and mouth (philtrum region).
        f = sdf.smin(
            f,
            sdf.ellipsoid(p, (0.0, P.subnasale_y - 9.0, P.subnasale_z - 12.0), (17.0, 11.0, 13.5)),
            8.0,
        )
        # Cheek bones (5.3/5.4), and the side of the face from them back to the ears (over the zygomatic
        # arch and the temporal muscle: a broad, flat mass rather than a ridge).
        cx, cy, cz = P.cheekbone
        f = sdf.smin(f, sdf.ellipsoid(a, (cx - 2.0, cy, cz - 6.0), (16.0, 10.0, 14.0)), 12.0)
        f = sdf.smin(f, sdf.ellipsoid(a, (44.0, -18.0, 22.0), (22.0, 26.0, 40.0)), 16.0)
        # Soft cheeks between the cheek bones and the jaw.
        f = sdf.smin(f, sdf.ellipsoid(a, (33.0, -44.0, 50.0), (23.0, 24.0, 28.0)), 14.0)
        # Lower face: one smooth U-shaped mass for the mandible and the soft tissue over it.
        gx, gy, gz = P.gonion
        jaw = sdf.ellipsoid(p, (0.0, gy + 10.0, 28.0), (gx - 3.0, 30.0, 53.0))
        # Ramus: the back edge of the jaw rising towards the ear.
        jaw = sdf.smin(
            jaw, sdf.round_cone(a, (gx - 4.0, gy + 4.0, gz), (gx, -40.0, gz - 2.0), 7.0, 8.0), 14.0
        )
        f = sdf.smin(f, jaw, 16.0)
        # Chin: boss (2.10) in front, menton (2.1) below.
        chin = sdf.ellipsoid(p, (0.0, P.chin_y + 15.0, P.pogonion_z - 15.0), (23.0, 15.0, 15.0))
        f = sdf.smin(f, chin, 16.0)
        return f

    def nose(self, p):
        P = self.prop
        a = sdf.mirror_abs_x(p)
        tip = np.array([0.0, P.nose_tip_y, P.nose_tip_z - 7.0])
        # Dorsum: a tapered bar from the root (nasion) to just above the tip.
        root = np.array([0.0, P.nasion_y, P.nasion_z - 5.0])
        f = sdf.round_cone(p, root, tip + (0.0, 6.0, -2.0), 5.0, 6.0)
        # Side walls of the nose.
        f = sdf.smin(f, sdf.ellipsoid(p, (0.0, -22.0, 88.0), (11.0, 16.0, 11.0)), 6.0)
        # Tip lobule and columella.
        f = sdf.smin(f, sdf.ellipsoid(p, tip, (8.0, 7.0, 7.0)), 5.0)
        f = sdf.smin(
            f,
            sdf.ellipsoid(p, (0.0, P.subnasale_y + 3.5, P.subnasale_z + 6.0), (4.0, 3.0, 7.0)),
            3.0,
        )
        # Alae (nostril wings).
        ala = sdf.ellipsoid(
            a, (P.alar_half_width - 5.0, P.subnasale_y + 5.5, P.subnasale_z + 0.5), (4.5, 5.0, 7.5)
        )
        f = sdf.smin(f, ala, 10.0)
        # Nostrils are painted (colors.py), not carved: a pit a few mm wide cannot be meshed cleanly at every
        # resolution.
        return f

    def lips(self, p):
        P = self.prop
        ys, zs = P.stomion_y, P.stomion_z
        R = 36.0
        half = np.arcsin(P.mouth_half_width / R)
        # Upper and lower lip: elliptic tubes along the dental arch. They overlap by ~2 mm, so their outlines
        # cross at ~45 degrees: the mouth line is a V-shaped crease ~2 mm deep, and the lip edges on either side
        # of it face forward (they stay visible from inside the head, which the mesher relies on).
        up = sdf.arc_tube(p, ys + 4.6, zs - R - 1.5, R, half, 4.2, 5.6, 0.25, y_sag=0.8)
        lo = sdf.arc_tube(p, ys - 5.0, zs - R - 2.2, R, half, 4.8, 6.0, 0.25, y_sag=-0.6)
        return sdf.smin(up, lo, 0.6)

    def ears(self, p):
        """Simple ears: a tilted plate with a rim (helix) round the top and back, a bowl (concha), a lobe."""
        P = self.prop
        a = sdf.mirror_abs_x(p)
        half = 0.5 * (P.ear_top_y - P.ear_bottom_y)
        c = np.array([67.0, 0.5 * (P.ear_top_y + P.ear_bottom_y), -17.0])
        t = np.radians(15.0)  # the long axis leans back
        q = a - c
        w = q[:, 0]  # lateral
        u = q[:, 1] * np.cos(t) - q[:, 2] * np.sin(t)  # along the ear, up
        v = q[:, 1] * np.sin(t) + q[:, 2] * np.cos(t)  # across the ear, forward
        B = 15.5
        plate = sdf.ellipsoid(np.stack([w, u, v], axis=1), (1.0, 0.0, -1.0), (7.0, half, B))
        # Rim: a tube along the outline from the front of the top, over the top and down the back.
        th = np.clip(np.arctan2(u / half, v / B), np.radians(35.0), np.radians(245.0))
        th = np.where(np.arctan2(u / half, v / B) < -np.pi / 2, np.radians(245.0), th)
        ru, rv = (half - 3.0) * np.sin(th), (B - 3.0) * np.cos(th)
        rim = np.sqrt((w - 5.5) ** 2 + (u - ru) ** 2 + (v - rv) ** 2) - 3.0
        lobe = sdf.ellipsoid(np.stack([w, u, v], axis=1), (3.0, -half + 7.0, -1.0), (4.0, 7.5, 7.5))
        ear = sdf.smin(sdf.smin(plate, rim, 3.0), lobe, 3.0)
        bowl = sdf.ellipsoid(np.stack([w, u, v], axis=1), (9.5, -3.0, 2.5), (5.0, 9.5, 7.0))
        return sdf.smax(ear, -bowl, 2.5)

    def neck_centre(self, y):
        """z of the neck's centre line at height y: the neck leans forward going down."""
        return self.prop.neck_centre_z + 0.12 * np.clip(
            -60.0 - np.asarray(y, dtype=float), 0.0, None
        )

    def neck(self, p):
        P = self.prop
        zc = self.neck_centre(p[:, 1])
        # The neck widens towards the shoulders, more so near its base.
        below = -60.0 - p[:, 1]
        grow = (
            1.0
            + 0.0004 * np.clip(below, 0.0, None)
            + 2.0e-5 * np.clip(below - 80.0, 0.0, None) ** 2
        )
        q = (
            np.stack([p[:, 0] / P.neck_half_width, (p[:, 2] - zc) / P.neck_half_depth], axis=1)
            / grow[:, None]
        )
        f = (np.linalg.norm(q, axis=1) - 1.0) * min(P.neck_half_width, P.neck_half_depth)
        return np.maximum(f, p[:, 1] + 40.0)

    # Bounding boxes (lo, hi) of the feature groups, for skipping far-away points; mirrored groups in |x|.
    _BOX_FACE = ((-80.0, -130.0, -30.0), (80.0, 25.0, 110.0))
    _BOX_NOSE = ((-22.0, -46.0, 72.0), (22.0, 16.0, 122.0))
    _BOX_LIPS = ((-30.0, -76.0, 72.0), (30.0, -48.0, 106.0))
    _BOX_EYE = ((4.0, -26.0, 36.0), (60.0, 26.0, 92.0))
    _BOX_EAR = ((48.0, -58.0, -48.0), (96.0, 32.0, 22.0))
    _BOX_NECK = ((-75.0, -320.0, -90.0), (75.0, -38.0, 70.0))
    _CAP = 30.0  # beyond this (> largest blend radius + 8 mm) only the sign of the field matters

    def _near(self, q, f, box, k):
        lo, hi = np.asarray(box[0]), np.asarray(box[1])
        d = np.linalg.norm(np.maximum(np.maximum(lo - q, q - hi), 0.0), axis=1)
        # The primitives underestimate far distances (by < 35 % here), hence the factor.
        return 0.65 * d < np.minimum(f, self._CAP) + k + 10.0

    def _union(self, f, q, fn, box, k):
        m = self._near(q, f, box, k)
        if m.any():
            f = f.copy()
            f[m] = sdf.smin(f[m], fn(q[m]), k)
        return f

    def outer(self, p):
        """Implicit function of the whole outer skin (no openings); negative inside.

        Exact (up to the primitives' own approximation) within ~8 mm of the surface; further out only the sign
        is meaningful, which is all that ray marching needs.
        """
        p = np.asarray(p, dtype=float)
        a = sdf.mirror_abs_x(p)
        f = self.skull(p)
        f = self._union(f, p, self.face, self._BOX_FACE, 11.0)
        f = self._union(f, p, self.nose, self._BOX_NOSE, 9.0)
        f = self._union(f, p, self.lips, self._BOX_LIPS, 6.0)
        # Eye region: soft tissue around the orbit sits a little behind the lids, which blend into it.
        f = self._union(f, a, self._orbit_fill, self._BOX_EYE, 8.0)
        f = self._union(f, a, self.eye.lid_sdf, self._BOX_EYE, 3.0)
        f = self._union(f, p, self.ears, self._BOX_EAR_FULL, 5.0)
        f = self._union(f, p, self.neck, self._BOX_NECK, 22.0)
        return self._lid_override(f, a)

    def _lid_override(self, f, a):
        """Near the eye opening the skin IS the lid shell (so the lid margin lies exactly on the socket).

        The blends above push the surface out in front of the margin; within ~1.5 mm of the opening and ~3 mm of
        the socket surface the field is replaced by the lid shell's, fading back over the next few millimetres.
        """
        e = self.eye
        m = self._near(a, f, self._BOX_EYE, 0.0)
        if not m.any():
            return f
        q = a[m] - e.centre
        r = np.linalg.norm(q, axis=1)
        d = q / np.maximum(r, 1e-9)[:, None]
        phi, beta = e.angles(d)
        o = e.outside(phi, beta)
        rho = e.rho(phi, beta)
        lid = r - (rho + e.lid_thickness(o))
        w = (
            (1.0 - sdf.smoothstep(0.12, 0.45, o))
            * (1.0 - sdf.smoothstep(3.0, 8.0, r - rho))
            * (d[:, 2] > -0.2)
        )
        f = f.copy()
        f[m] = w * lid + (1.0 - w) * f[m]
        return f

    _BOX_EAR_FULL = ((-96.0, -58.0, -48.0), (96.0, 32.0, 22.0))

    def _orbit_fill(self, a):
        return sdf.ellipsoid(a, self.eye.centre + (0.5, -2.0, -12.5), (23.0, 21.0, 20.0))
