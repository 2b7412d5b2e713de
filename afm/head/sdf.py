"""Vectorised signed-distance primitives and smooth boolean operators.

Every function takes points ``p`` of shape (n, 3) (float64, millimetres) and returns (n,) values that are
negative inside. Most are exact distances; the ellipsoid and the bent tube are the usual good approximations,
which is all the ray casting in :mod:`afm.head.cast` needs (it bisects on the sign).
"""

from __future__ import annotations

import numpy as np

Array = np.ndarray


def ellipsoid(p: Array, centre, radii, rot: Array | None = None) -> Array:
    """Approximate distance to an ellipsoid (Quilez' k0*(k0-1)/k1 bound); ``rot`` maps world -> local axes."""
    q = p - np.asarray(centre, dtype=float)
    if rot is not None:
        q = q @ np.asarray(rot, dtype=float).T
    r = np.asarray(radii, dtype=float)
    k0 = np.sqrt(np.einsum("ij,ij->i", q / r, q / r))
    k1 = np.sqrt(np.einsum("ij,ij->i", q / (r * r), q / (r * r)))
    return k0 * (k0 - 1.0) / np.maximum(k1, 1e-12)


def sphere(p: Array, centre, radius: float) -> Array:
    return np.linalg.norm(p - np.asarray(centre, dtype=float), axis=1) - radius


def round_cone(p: Array, a, b, ra: float, rb: float) -> Array:
    """Capsule from ``a`` (radius ``ra``) to ``b`` (radius ``rb``), radius interpolated along the axis."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    ab = b - a
    t = np.clip(((p - a) @ ab) / float(ab @ ab), 0.0, 1.0)
    d = np.linalg.norm(p - (a + t[:, None] * ab), axis=1)
    return d - (ra + (rb - ra) * t)


def arc_tube(
    p: Array,
    y: float,
    z_axis: float,
    radius: float,
    half_angle: float,
    r_radial: float,
    r_vertical: float,
    end_scale: float = 0.3,
    y_sag: float = 0.0,
) -> Array:
    """Elliptic tube around a horizontal circular arc (a lip): arc centre (0, y, z_axis), arc radius ``radius``.

    The arc spans +-``half_angle`` (rad) about +z. The cross-section is an ellipse with half-axes ``r_radial``
    (out of the face) and ``r_vertical``, shrinking to ``end_scale`` times that at the ends (the mouth corners);
    the arc's height changes by ``-y_sag`` towards the ends. Approximate distance.
    """
    dx = p[:, 0]
    dz = p[:, 2] - z_axis
    th = np.clip(np.arctan2(dx, dz), -half_angle, half_angle)
    s = (th / half_angle) ** 2
    st, ct = np.sin(th), np.cos(th)
    d_rad = dx * st + dz * ct - radius
    d_tan = dx * ct - dz * st
    d_y = p[:, 1] - (y - y_sag * s)
    sc = 1.0 + (end_scale - 1.0) * s**1.5
    ra, rb = r_radial * sc, r_vertical * sc
    k = np.sqrt((d_rad / ra) ** 2 + (d_y / rb) ** 2 + (d_tan / ra) ** 2)
    return (k - 1.0) * np.minimum(ra, rb)


def smin(a: Array, b: Array, k: float) -> Array:
    """Polynomial smooth minimum (union); exact ``min`` where |a-b| >= k."""
    h = np.maximum(k - np.abs(a - b), 0.0) / k
    return np.minimum(a, b) - h * h * k * 0.25


def smax(a: Array, b: Array, k: float) -> Array:
    """Smooth maximum (intersection / subtraction with ``-b``)."""
    return -smin(-a, -b, k)


def smoothstep(e0: float, e1: float, x: Array) -> Array:
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def mirror_abs_x(p: Array) -> Array:
    """Points with x replaced by |x|: a left-side feature evaluated there appears on both sides."""
    q = p.copy()
    q[:, 0] = np.abs(q[:, 0])
    return q
