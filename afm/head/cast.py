"""Putting points onto implicit surfaces: ray casting (for constructed points) and closest-point projection."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

Field = Callable[[np.ndarray], np.ndarray]


def cast_from(
    f: Field,
    starts: np.ndarray,
    dirs: np.ndarray,
    length: float,
    step: float = 1.0,
    min_step: float = 0.25,
    lengths: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """First crossing of ``f = 0`` when walking from ``starts`` (outside) along unit ``dirs`` up to ``length``.

    Sphere tracing with half the field value as step (the fields here are approximate distances that may
    overestimate by < 2x), never more than 8 * ``step`` nor less than ``min_step``; the last outside / first
    inside samples are then bisected. Returns (points, ok); misses get ``ok = False`` and the end point.
    """
    starts = np.asarray(starts, dtype=float)
    dirs = np.broadcast_to(np.asarray(dirs, dtype=float), starts.shape)
    n = len(starts)
    limit = np.full(n, float(length)) if lengths is None else np.asarray(lengths, dtype=float)
    t = np.zeros(n)
    t_in = np.full(n, np.nan)
    t_out = np.zeros(n)
    active = np.arange(n)
    while len(active):
        v = f(starts[active] + t[active, None] * dirs[active])
        inside = v < 0.0
        hit = active[inside]
        t_in[hit] = t[hit]
        rest = active[~inside]
        t_out[rest] = t[rest]
        t[rest] += np.clip(0.5 * v[~inside], min_step, 8.0 * step)
        active = rest[t[rest] <= limit[rest]]
    ok = ~np.isnan(t_in)
    th = limit.copy()
    if ok.any():
        th[ok] = bisect_rays(f, starts[ok], dirs[ok], t_in[ok], t_out[ok], iters=16)
    return starts + th[:, None] * dirs, ok


def cast_outermost(
    f: Field,
    origins: np.ndarray,
    dirs: np.ndarray,
    t_max: float = 200.0,
    step: float = 1.0,
    t_min: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Outermost crossing of ``f = 0`` along rays ``o + t d``, t in [t_min, t_max] (``t_max`` must be outside)."""
    dirs = np.asarray(dirs, dtype=float)
    origins = np.broadcast_to(np.asarray(origins, dtype=float), dirs.shape)
    return cast_from(f, origins + t_max * dirs, -dirs, t_max - t_min, step=step)


def project_ray(
    f: Field, origins: np.ndarray, x: np.ndarray, ahead: float = 6.0, behind: float = 25.0
):
    """Move points along the rays from ``origins`` through them onto the outermost crossing of f = 0 that lies
    within [-behind, +ahead] mm of their current position (a height field seen from the origins)."""
    origins = np.broadcast_to(np.asarray(origins, dtype=float), x.shape)
    d = x - origins
    t0 = np.linalg.norm(d, axis=1)
    d = d / np.maximum(t0, 1e-12)[:, None]
    back = np.minimum(behind, 0.9 * t0)
    pts, ok = cast_from(
        f, origins + (t0 + ahead)[:, None] * d, -d, 1.0, step=1.0, lengths=ahead + back
    )
    out = np.where(ok[:, None], pts, x)
    return out, ok


def bisect_rays(
    f: Field, o: np.ndarray, d: np.ndarray, t_in: np.ndarray, t_out: np.ndarray, iters: int = 22
):
    """Bisection for f(o + t d) = 0 between t_in (inside) and t_out (outside); returns t."""
    a = np.array(t_in, dtype=float)
    b = np.array(t_out, dtype=float)
    for _ in range(iters):
        m = 0.5 * (a + b)
        v = f(o + m[:, None] * d)
        inside = v < 0.0
        a = np.where(inside, m, a)
        b = np.where(inside, b, m)
    return 0.5 * (a + b)


# Regular tetrahedron stencil: f and grad f from 4 evaluations.
_TET = np.array(
    [[1.0, 1.0, 1.0], [1.0, -1.0, -1.0], [-1.0, 1.0, -1.0], [-1.0, -1.0, 1.0]]
) / np.sqrt(3.0)


def value_and_gradient(f: Field, x: np.ndarray, h: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    n = len(x)
    pts = (x[:, None, :] + h * _TET[None, :, :]).reshape(-1, 3)
    v = f(pts).reshape(n, 4)
    grad = (v @ _TET) * (3.0 / (4.0 * h))
    return v.mean(axis=1), grad


def project_newton(f: Field, x: np.ndarray, iters: int = 3, max_step: float = 3.0) -> np.ndarray:
    """Closest-point projection onto f = 0 by Newton steps along the gradient (f ~ a distance near 0)."""
    x = np.array(x, dtype=float)
    for _ in range(iters):
        v, g = value_and_gradient(f, x)
        g2 = np.maximum(np.einsum("ij,ij->i", g, g), 1e-12)
        s = np.clip(v / g2, -max_step, max_step)
        x = x - s[:, None] * g
    return x


def gradient_normal(f: Field, x: np.ndarray) -> np.ndarray:
    _, g = value_and_gradient(f, x)
    return g / np.maximum(np.linalg.norm(g, axis=1), 1e-12)[:, None]
