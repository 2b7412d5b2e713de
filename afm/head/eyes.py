"""Eyeballs: spheres with the pupil on the gaze axis (+z), iris and pupil given by vertex colours."""

from __future__ import annotations

import numpy as np

from .proportions import HeadProportions
from .rings import ring_surface

SCLERA = (238, 236, 230)
IRIS = (72, 104, 140)  # grey-blue
IRIS_RIM = (40, 60, 85)
PUPIL = (12, 12, 14)


def eyeball(prop: HeadProportions, centre: np.ndarray, n_target: int):
    """(vertices, triangles, colours, pupil_vertex) of one eyeball of about ``n_target`` vertices.

    Rings are placed at constant angle from the gaze axis, with rings exactly on the pupil and iris edges so
    that the colours change there; vertex 0 is the front pole, i.e. the centre of the pupil (FDP 3.5/3.6).
    """
    R = prop.eye_radius
    h = np.sqrt(4.0 * np.pi * R * R / (0.866 * max(n_target, 60)))  # target edge length
    ha = h / R
    tp = np.arcsin(prop.pupil_radius / R)
    ti = np.arcsin(prop.iris_radius / R)
    # Polar angles of the rings: pupil, iris and sclera zones, with a ring exactly on each edge.

    def seg(a, b, at_least=1):
        n = max(at_least, int(round((b - a) / ha)))
        return np.linspace(a, b, n + 1)[1:]

    # The iris always gets two rings of its own colour between the pupil and its rim.
    th = np.concatenate([seg(0.0, tp), seg(tp, ti, 3), seg(ti, np.pi)])
    th = th[th < np.pi - 1e-6]
    rings, cols = [], []
    for t in th:
        n = max(6, int(round(2.0 * np.pi * R * np.sin(t) / h)))
        a = 2.0 * np.pi * np.arange(n) / n
        ring = np.column_stack(
            [R * np.sin(t) * np.cos(a), R * np.sin(t) * np.sin(a), np.full(n, R * np.cos(t))]
        )
        rings.append(centre + ring)
        if t <= tp + 1e-9:
            c = PUPIL
        elif t < ti - 1e-9:
            c = IRIS
        elif t <= ti + 1e-9:
            c = IRIS_RIM
        else:
            c = SCLERA
        cols.append(np.tile(c, (n, 1)))
    V, F = ring_surface(centre + (0.0, 0.0, R), rings, centre - (0.0, 0.0, R))
    C = np.vstack([[PUPIL], *cols, [SCLERA]]).astype(np.uint8)
    return V, F, C, 0
