"""Everything the skin mesher needs to know about the head's shape, in one object.

Three surface patches make up the skin: the outer skin (``HEAD``, implicit), the mouth cavity (``MOUTH``,
implicit, seen from inside) and the left eye socket (``EYE``, radial; the right one is its mirror image). They
meet along constrained curves: the lip edges ("lens", outer skin / mouth), the lid margin (outer skin / socket);
the neck cut is the skin's one open boundary.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np

from .cast import cast_outermost, gradient_normal, project_newton, project_ray
from .cavity import MouthCavity
from .curves import Curve
from .proportions import HeadProportions
from .shape import HeadShape
from .sizing import EYE, HEAD, MOUTH, Sizing


class HeadGeometry:
    def __init__(self, prop: HeadProportions | None = None):
        self.prop = prop or HeadProportions()
        self.shape = HeadShape(self.prop)
        self.eye = self.shape.eye
        self.cavity = MouthCavity(self.shape)
        self.sizing = Sizing(self.prop, self.eye.centre, self.prop.stomion_z)
        # Point inside the head from which the outer skin is star-shaped (used to triangulate it).
        self.centre = np.array([0.0, -8.0, 0.0])

    # --- constrained curves ---------------------------------------------------------------------------------
    @cached_property
    def lens(self) -> Curve:
        """Lip edges of the left half: upper edge from the midline (2.2) to the corner (2.4), lower edge back (2.3)."""
        c = self.cavity
        return Curve(np.vstack([c.tab_U, c.tab_L[::-1][1:]]), closed=False)

    @cached_property
    def margin(self) -> Curve:
        """Left lid margin, closed: inner corner -> upper lid -> outer corner -> lower lid."""
        u = np.linspace(0.0, 1.0, 1200, endpoint=False)
        return Curve(self.eye.margin_points(u), closed=True)

    @cached_property
    def cut(self) -> Curve:
        """Neck cut (the skin's open boundary), left half from the front midline round to the back."""
        y = self.prop.neck_cut_y
        th = np.linspace(0.0, np.pi, 400)
        o = np.tile([0.0, y, float(self.shape.neck_centre(y))], (len(th), 1))
        d = np.stack([np.sin(th), np.zeros_like(th), np.cos(th)], axis=1)
        pts, ok = cast_outermost(self.shape.outer, o, d, t_max=110.0, step=1.0)
        assert ok.all()
        pts[[0, -1], 0] = 0.0
        return Curve(pts, closed=False)

    # --- per-patch surface access ---------------------------------------------------------------------------
    def field(self, patch: int):
        return self.shape.outer if patch == HEAD else self.cavity.f

    def ray_origins(self, x: np.ndarray, patch: int) -> np.ndarray:
        """Origin of the ray through each point along which it is projected (the surfaces are height fields
        seen from these): the head centre above the neck junction, the neck's centre line below it (horizontal
        rays), the mouth cavity's centre for the cavity."""
        if patch == MOUTH:
            return np.broadcast_to(self.cavity.centre, x.shape)
        o = np.broadcast_to(self.centre, x.shape).copy()
        neck = x @ self.JUNCTION_N < self.JUNCTION_C
        o[neck, 0] = 0.0
        o[neck, 1] = x[neck, 1]
        o[neck, 2] = self.shape.neck_centre(x[neck, 1])
        return o

    JUNCTION_N = np.array([0.0, 1.0, 0.5])
    JUNCTION_C = -102.0

    def project(self, x: np.ndarray, patch: int, along_rays: bool = False) -> np.ndarray:
        """Put points onto their patch's surface.

        Default: closest point (for new edge midpoints). ``along_rays``: move each point along its ray (see
        :meth:`ray_origins`) to the surface within a few millimetres (for relaxation: the surfaces are height
        fields seen from the ray origins, so points cannot pile up in concave creases); points whose ray
        misses the surface there are returned unchanged and flagged by NaN.
        """
        if len(x) == 0:
            return x
        if patch == EYE:
            return self.eye.project_socket(x)
        if not along_rays:
            return project_newton(self.field(patch), x)
        out, ok = project_ray(
            self.field(patch), self.ray_origins(x, patch), x, ahead=4.0, behind=4.0
        )
        out[~ok] = np.nan
        return out

    def normal(self, x: np.ndarray, patch: int) -> np.ndarray:
        """Outward normal of the skin (pointing out of the body: into the air, the mouth, the eye socket)."""
        if patch == EYE:
            n = self.eye.centre - x
            return n / np.linalg.norm(n, axis=1)[:, None]
        n = gradient_normal(self.field(patch), x)
        return n if patch == HEAD else -n

    def socket_cap(self, x: np.ndarray) -> np.ndarray:
        """Longest edge (mm) allowed on the eye socket near ``x``: its chords must not cut the eyeball."""
        q = x - self.eye.centre
        dz = q[:, 2] / np.maximum(np.linalg.norm(q, axis=1), 1e-9)
        return 8.5 + 5.0 * np.clip((0.15 - dz) / 0.65, 0.0, 1.0)

    def size(self, x: np.ndarray, patch: int) -> np.ndarray:
        if patch == HEAD:
            return self.sizing.outer(x)
        if patch == MOUTH:
            return self.sizing.mouth_pocket(x)
        q = x - self.eye.centre
        d = q / np.linalg.norm(q, axis=1)[:, None]
        phi, beta = self.eye.angles(d)
        return self.sizing.eye_pocket(self.eye.outside(phi, beta))
