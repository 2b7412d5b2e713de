"""Vertex colours of the skin: skin tone, red lips, painted brows and short hair, dark mouth and sockets."""

from __future__ import annotations

import numpy as np
from scipy.interpolate import PchipInterpolator

from . import sdf
from .geometry import HeadGeometry
from .landmarks import _LOWER_BORDER, _UPPER_BORDER
from .sizing import EYE, HEAD, MOUTH

SKIN = np.array([222, 174, 148])
LIP = np.array([176, 92, 92])
BROW = np.array([72, 52, 40])
HAIR = np.array([62, 45, 34])
NOSTRIL = np.array([110, 64, 56])
MOUTH_IN = np.array([150, 66, 70])
MOUTH_DEEP = np.array([62, 18, 24])
SOCKET_IN = np.array([186, 112, 108])
SOCKET_DEEP = np.array([70, 34, 34])


def _mix(a, b, t):
    t = np.clip(t, 0.0, 1.0)[:, None]
    return a * (1.0 - t) + b * t


def skin_colours(geom: HeadGeometry, V: np.ndarray, vpatch: np.ndarray) -> np.ndarray:
    P = geom.prop
    out = np.tile(SKIN.astype(float), (len(V), 1))
    ax = np.abs(V[:, 0])
    x, y, z = ax, V[:, 1], V[:, 2]
    head = vpatch == HEAD

    # Hair: above a hairline that runs from the forehead back over the temples and down to the nape.
    theta = np.degrees(np.abs(np.arctan2(V[:, 0], V[:, 2] + 10.0)))
    line = np.interp(
        theta, [0, 30, 50, 68, 82, 100, 125, 180], [P.hairline_y, 70, 60, 40, 12, -10, -50, -62]
    )
    ear = (
        np.linalg.norm(
            (np.column_stack([x, y, z]) - [70.0, -12.0, -12.0]) * [1.0, 0.8, 1.0], axis=1
        )
        < 36.0
    )
    hair = head & (y > line) & ~ear & (y > -75.0)
    out = np.where(hair[:, None], _mix(out, HAIR, (y - line) / 3.0), out)

    # Eyebrows: a band through 4.1 -> 4.3 -> 4.5, thick at the inner end, thin at the tail.
    xs = np.array([14.0, 31.0, 52.0])
    yb = PchipInterpolator(xs, [P.brow_y - 2.0, P.brow_y + 4.0, P.brow_y - 3.0])
    thick = np.interp(x, [14.0, 31.0, 52.0], [4.5, 3.6, 1.6])
    inside = head & (x > 13.0) & (x < 53.0) & (z > 40.0)
    d = np.abs(y - yb(np.clip(x, 14.0, 52.0))) / thick
    out = np.where(inside[:, None], _mix(out, BROW, (1.25 - d) * 3.0), out)

    # Lips: between the lip edges and the outer lip contour.
    cav = geom.cavity
    xo = P.mouth_half_width
    up = PchipInterpolator(*np.array(_UPPER_BORDER).T)
    lo = PchipInterpolator(*np.array(_LOWER_BORDER).T)
    yc, _ = cav.crease(np.minimum(x, xo))
    xc = np.minimum(x, xo)
    lips = head & (x <= xo + 0.5) & (z > P.stomion_z - 20.0)
    t_up = (yc + up(xc) - y) * 1.2
    t_lo = (y - (yc - lo(xc))) * 1.2
    t = np.minimum(t_up, t_lo)
    out = np.where(lips[:, None], _mix(out, LIP, t + 0.5), out)

    # Nostrils.
    a = sdf.mirror_abs_x(V)
    nos = sdf.ellipsoid(a, (5.8, P.subnasale_y + 1.5, P.subnasale_z + 6.5), (2.8, 2.0, 4.6))
    out = np.where(head[:, None], _mix(out, NOSTRIL, (1.2 - nos) / 1.5), out)

    # Mouth cavity: pink just inside the lips, dark further in.
    m = vpatch == MOUTH
    depth = np.clip((P.stomion_z - z) / 14.0, 0.0, 1.0)
    out[m] = _mix(np.tile(MOUTH_IN, (m.sum(), 1)).astype(float), MOUTH_DEEP, depth[m])

    # Eye sockets: conjunctiva pink at the lid edge, dark behind the eyeball.
    e = vpatch == EYE
    if e.any():
        q = np.column_stack([x, y, z])[e] - geom.eye.centre
        dd = q / np.linalg.norm(q, axis=1)[:, None]
        phi, beta = geom.eye.angles(dd)
        o = geom.eye.outside(phi, beta)
        out[e] = _mix(np.tile(SOCKET_IN, (e.sum(), 1)).astype(float), SOCKET_DEEP, o / 0.6)
    return np.clip(np.round(out), 0, 255).astype(np.uint8)
