"""The mouth: the lip edges at the slit and the cavity behind them (an implicit solid, negative inside).

* The slit ("lens"): the lips touch along a V-shaped crease (see :meth:`HeadShape.lips`). The upper lip edge
  U(x) and the lower lip edge L(x) are the points of the outer skin ``lip_gap/2`` above and below that crease;
  they are distinct (a real gap) and meet only at the inner mouth corners x = +-``x_corner``.
* The cavity: a wedge that opens backwards from the two lip edges (the inner faces of the lips), joined to the
  oral cavity proper, which follows the dental arch and holds the teeth and the tongue.

Curves are tabulated once on a fine x grid (by casting onto the skin) and interpolated.
"""

from __future__ import annotations

import numpy as np

from . import sdf
from .cast import cast_from
from .shape import HeadShape


class MouthCavity:
    WEDGE_SLOPE = np.tan(np.radians(40.0))  # inner lip faces rise/fall at 40 degrees going back

    def __init__(self, shape: HeadShape):
        self.shape = shape
        P = shape.prop
        self.ys, self.zs = P.stomion_y, P.stomion_z
        self.x_corner = P.mouth_half_width - P.inner_corner_dx
        self.gap = P.lip_gap
        self._tabulate()
        # Oral cavity proper: elliptic in plan view (follows the arch), bounded by palate and floor.
        self.body_z = self.zs - 38.0
        self.body_ax, self.body_az = 32.0, 30.0
        self.roof_y = self.ys + 12.0
        self.floor_y = self.ys - 14.0
        # Centre from which the cavity surface is star-shaped (used to triangulate the pocket).
        self.centre = np.array([0.0, self.ys - 1.0, self.zs - 33.0])

    # --- lip edges ---------------------------------------------------------------------------------------------
    def _crease(self, xs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Height and depth of the lip crease at each x: the deepest point of the V seen from the front."""
        dy = np.linspace(-3.0, 3.0, 61)
        X = np.repeat(xs, len(dy))
        Y = self.ys + np.tile(dy, len(xs))
        o = np.stack([X, Y, np.full_like(X, 110.0)], axis=1)
        pts, _ = cast_from(self.shape.outer, o, (0.0, 0.0, -1.0), 50.0, step=0.5)
        z = pts[:, 2].reshape(len(xs), len(dy))
        k = np.argmin(z, axis=1)
        return self.ys + dy[k], z[np.arange(len(xs)), k]

    def _tabulate(self) -> None:
        xc = self.x_corner
        xs = np.linspace(0.0, self.shape.prop.mouth_half_width, 26)
        yc, zc = self._crease(xs)
        # Smooth the tabulated crease (the argmin is quantised) with a low-order fit; it is symmetric in x.
        u = (xs / xc) ** 2
        self._cy = np.polyfit(u, yc, 3)
        self._cz = np.polyfit(u, zc, 3)
        self.tab_x = np.linspace(0.0, xc, 257)
        half = 0.5 * self.gap_at(self.tab_x)
        ym = np.polyval(self._cy, (self.tab_x / xc) ** 2)
        self.tab_U = self._cast_front(self.tab_x, ym + half)
        self.tab_L = self._cast_front(self.tab_x, ym - half)
        self.tab_L[-1] = self.tab_U[-1]  # the edges meet exactly at the corner

    def _cast_front(self, xs, ys):
        o = np.stack([xs, ys, np.full_like(xs, 110.0)], axis=1)
        pts, ok = cast_from(self.shape.outer, o, (0.0, 0.0, -1.0), 50.0, step=0.5)
        assert ok.all()
        pts[:, 0], pts[:, 1] = xs, ys
        return pts

    def gap_at(self, x):
        """Vertical gap between the lip edges (mm); negative beyond the corners (used to close the wedge)."""
        ax = np.abs(np.asarray(x, dtype=float))
        inside = self.gap * np.sqrt(np.clip(1.0 - (ax / self.x_corner) ** 2, 0.0, None))
        return np.where(ax <= self.x_corner, inside, -6.0 * (ax - self.x_corner))

    def crease(self, x):
        """(y, z) of the lip crease; beyond the outer mouth corners it continues straight back (45 degrees)."""
        ax = np.abs(np.asarray(x, dtype=float))
        xm = self.shape.prop.mouth_half_width
        u = (np.minimum(ax, xm) / self.x_corner) ** 2
        return np.polyval(self._cy, u), np.polyval(self._cz, u) - np.maximum(ax - xm, 0.0)

    def edge(self, which: str, x) -> np.ndarray:
        """Points of the upper ('U') or lower ('L') lip edge for 0 <= x <= x_corner (left half; mirror for x < 0)."""
        ax = np.abs(np.asarray(x, dtype=float))
        tab = self.tab_U if which == "U" else self.tab_L
        out = np.stack([np.interp(ax, self.tab_x, tab[:, k]) for k in range(3)], axis=1)
        out[:, 0] = np.asarray(x, dtype=float)
        return out

    # --- cavity solid ----------------------------------------------------------------------------------------
    def _edge_yz(self, ax):
        """(yU, zU, yL, zL) of the wedge's edge lines at |x| = ax (beyond the corners: closing)."""
        inside = ax <= self.x_corner
        xi = np.minimum(ax, self.x_corner)
        yU = np.interp(xi, self.tab_x, self.tab_U[:, 1])
        zU = np.interp(xi, self.tab_x, self.tab_U[:, 2])
        yL = np.interp(xi, self.tab_x, self.tab_L[:, 1])
        zL = np.interp(xi, self.tab_x, self.tab_L[:, 2])
        yc, zc = self.crease(ax)
        g = self.gap_at(ax)
        yU = np.where(inside, yU, yc + 0.5 * g)
        yL = np.where(inside, yL, yc - 0.5 * g)
        zU = np.where(inside, zU, zc)
        zL = np.where(inside, zL, zc)
        return yU, zU, yL, zL

    def wedge(self, p):
        k = self.WEDGE_SLOPE
        ax = np.abs(p[:, 0])
        yU, zU, yL, zL = self._edge_yz(ax)
        upper = p[:, 1] - (yU + (zU - p[:, 2]) * k)
        lower = (yL - (zL - p[:, 2]) * k) - p[:, 1]
        return np.maximum(upper, lower) / np.sqrt(1.0 + k * k)

    def body(self, p):
        q = np.stack([p[:, 0] / self.body_ax, (p[:, 2] - self.body_z) / self.body_az], axis=1)
        plan = (np.linalg.norm(q, axis=1) - 1.0) * min(self.body_ax, self.body_az)
        # The floor rises towards the front (room for the chin and lower lip below it).
        floor = self.floor_y + 4.0 * np.clip((p[:, 2] - (self.zs - 21.0)) / 13.0, 0.0, 1.0)
        slab = np.maximum(p[:, 1] - self.roof_y, floor - p[:, 1])
        return sdf.smax(plan, slab, 8.0)

    def f(self, p):
        """Implicit function of the cavity (negative inside the air space of the mouth)."""
        p = np.asarray(p, dtype=float)
        w = self.wedge(p)
        slab = np.maximum(p[:, 1] - (self.roof_y + 1.0), (self.floor_y + 3.0) - p[:, 1])
        # The wedge only bridges the lips and the cavity proper; keep it out of the back of the head.
        w = sdf.smax(np.maximum(w, slab), (self.zs - 24.0) - p[:, 2], 4.0)
        return sdf.smin(w, self.body(p), 5.0)
