"""Geometry of one eye region: eyeball centre, the eye opening (palpebral fissure), the socket skin and the lids.

Everything is built for the LEFT eye (+x); the right eye is its mirror image. Directions from the eye centre
are described by two angles: ``phi`` (horizontal, positive towards the face's own left = lateral for the left
eye, 0 = gaze direction +z) and ``beta`` (elevation, positive up).

* The socket skin behind the opening is the radial surface ``c + rho(w) w``: a sphere of radius
  ``eyeball + clearance``, widened towards the eye corners so that the fissure can be ~29 mm wide while the
  eyeball is only 24 mm across (the real fissure also wraps around the globe).
* The opening is bounded by the upper and lower lid margins ``beta_U(s) / beta_L(s)``, s in [-1, 1] from the
  inner (medial) to the outer (lateral) corner.
* The lid surface is the socket radius plus a lid thickness that rises from 0 at the margin, so the outer lid
  skin meets the socket skin at the margin at a real angle (the lid edge) instead of tangentially.
"""

from __future__ import annotations

import numpy as np

from .proportions import HeadProportions


class EyeSocket:
    def __init__(self, prop: HeadProportions):
        self.prop = prop
        self.centre = np.array(prop.eye_centre_l, dtype=float)
        self.r_socket = prop.socket_radius
        # Widening of the socket towards the corners (mm at phi = +-90 deg), chosen so that the corners land at
        # the requested distance from the pupil at a realistic depth (~9 mm behind the cornea laterally).
        self.phi_out = np.radians(78.0)
        self.phi_in = np.radians(-68.0)
        so, si = np.sin(self.phi_out), np.sin(-self.phi_in)
        # The widening peaks at the corners and fades beyond them, so that the socket curves away from the
        # skin just outside the eye corners instead of bulging towards it.
        self.w_sigma = 0.45
        self.w_lat = prop.outer_canthus_dx / so - self.r_socket
        self.w_med = prop.inner_canthus_dx / si - self.r_socket
        self.phi_mid = 0.5 * (self.phi_out + self.phi_in)
        self.phi_half = 0.5 * (self.phi_out - self.phi_in)
        # Corner elevations (canthal tilt: the lateral corner sits higher).
        self.beta_in = np.arcsin(-0.5 * prop.canthal_tilt / (self.r_socket + self.w_med * si**4))
        self.beta_out = np.arcsin(0.5 * prop.canthal_tilt / (self.r_socket + self.w_lat * so**4))
        # Lid heights above / below the pupil (phi = 0) give the arch amplitudes.
        s0 = -self.phi_mid / self.phi_half
        base0 = self._corner_line(np.array([s0]))[0]
        bu = np.arcsin(prop.upper_lid_y / self.r_socket)
        bl = np.arcsin(prop.lower_lid_y / self.r_socket)
        self.amp_u = (bu - base0) / self._arch_u(np.array([s0]))[0]
        self.amp_l = (base0 - bl) / self._arch_l(np.array([s0]))[0]
        self.lid_t = prop.lid_thickness
        self.lid_ramp = 3.0 / self.r_socket  # the lid reaches full thickness ~3 mm from the margin

    # --- opening ------------------------------------------------------------------------------------------
    def _corner_line(self, s):
        return self.beta_in + (self.beta_out - self.beta_in) * 0.5 * (s + 1.0)

    @staticmethod
    def _arch_u(s):
        # Upper lid: full arch, highest point a little medial of the pupil.
        s = np.clip(s, -1.0, 1.0)
        return (1.0 - s * s) ** 0.75 * (1.0 - 0.18 * s)

    @staticmethod
    def _arch_l(s):
        # Lower lid: flatter, lowest point a little lateral of the pupil.
        s = np.clip(s, -1.0, 1.0)
        return (1.0 - s * s) ** 0.9 * (1.0 + 0.15 * s)

    def margin_beta(self, s):
        """(beta_upper, beta_lower) of the lid margins at fissure parameter s in [-1, 1]."""
        s = np.asarray(s, dtype=float)
        base = self._corner_line(s)
        return base + self.amp_u * self._arch_u(s), base - self.amp_l * self._arch_l(s)

    def s_to_phi(self, s):
        return self.phi_mid + self.phi_half * np.asarray(s, dtype=float)

    # --- radial socket surface ------------------------------------------------------------------------------
    BACK_ROOM = (
        2.5  # extra clearance behind the eyeball's equator (coarse chords must not cut the eyeball)
    )

    def rho(self, phi, beta):
        """Socket skin radius for direction angles (phi, beta)."""
        dz = np.cos(beta) * np.cos(phi)
        t = np.clip((0.15 - dz) / 0.65, 0.0, 1.0)
        back = self.BACK_ROOM * t * t * (3.0 - 2.0 * t)
        lat = phi > 0
        pc = np.where(lat, self.phi_out, self.phi_in)
        wid = np.where(lat, self.w_lat, self.w_med) * np.exp(-(((phi - pc) / self.w_sigma) ** 2))
        return self.r_socket + wid * np.cos(beta) ** 2 + back

    @staticmethod
    def angles(d):
        """(phi, beta) of unit direction vectors d (n, 3)."""
        return np.arctan2(d[:, 0], d[:, 2]), np.arcsin(np.clip(d[:, 1], -1.0, 1.0))

    @staticmethod
    def direction(phi, beta):
        cb = np.cos(beta)
        return np.stack([cb * np.sin(phi), np.sin(beta), cb * np.cos(phi)], axis=-1)

    def outside(self, phi, beta):
        """Signed angular distance (rad) outside the opening: < 0 inside the fissure, 0 on the margin."""
        s = (phi - self.phi_mid) / self.phi_half
        bu, bl = self.margin_beta(s)
        o_in = np.maximum(beta - bu, bl - beta)
        # Beyond the corners: distance to the corner, scaled like the angles inside.
        sc = np.clip(s, -1.0, 1.0)
        dphi = (np.abs(s) - 1.0) * self.phi_half * np.cos(beta)
        bc = self._corner_line(sc)
        o_out = np.sqrt(np.maximum(dphi, 0.0) ** 2 + (beta - bc) ** 2)
        return np.where(np.abs(s) <= 1.0, o_in, o_out)

    def lid_thickness(self, o):
        """Lid thickness over the socket surface as a function of ``outside`` (0 at the margin)."""
        t = np.clip(o / self.lid_ramp, 0.0, 1.0)
        return self.lid_t * (1.0 - (1.0 - t) ** 2)

    def lid_sdf(self, p):
        """Signed distance (approx.) of the eyelid shell around the left eye: socket radius + lid thickness."""
        q = p - self.centre
        r = np.linalg.norm(q, axis=1)
        d = q / np.maximum(r, 1e-9)[:, None]
        phi, beta = self.angles(d)
        o = self.outside(phi, beta)
        return r - (self.rho(phi, beta) + self.lid_thickness(o))

    def socket_point(self, phi, beta):
        """Points of the socket surface for the given direction angles."""
        d = self.direction(phi, beta)
        return self.centre + self.rho(phi, beta)[..., None] * d

    def project_socket(self, x):
        """Radial projection of points onto the socket surface."""
        q = x - self.centre
        d = q / np.linalg.norm(q, axis=1)[:, None]
        phi, beta = self.angles(d)
        return self.centre + self.rho(phi, beta)[:, None] * d

    def margin_points(self, u):
        """Points of the lid margin loop, u in [0, 1): 0 = inner corner, 0.5 = outer corner (upper lid first)."""
        u = np.mod(np.asarray(u, dtype=float), 1.0)
        upper = u < 0.5
        s = np.where(upper, -np.cos(2.0 * np.pi * u), -np.cos(2.0 * np.pi * u))
        bu, bl = self.margin_beta(s)
        beta = np.where(upper, bu, bl)
        return self.socket_point(self.s_to_phi(s), beta)
