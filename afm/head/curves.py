"""Densely tabulated 3-D curves parametrised by arc length (lid margins, lip edges, neck cut, rings)."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np


class Curve:
    def __init__(self, points: np.ndarray, closed: bool):
        p = np.asarray(points, dtype=float)
        if closed and np.allclose(p[0], p[-1]):
            p = p[:-1]
        self.closed = closed
        self.pts = np.vstack([p, p[:1]]) if closed else p
        seg = np.linalg.norm(np.diff(self.pts, axis=0), axis=1)
        self.s = np.concatenate([[0.0], np.cumsum(seg)])
        self.length = float(self.s[-1])

    def eval(self, u) -> np.ndarray:
        """Points at arc length ``u`` (wrapped for closed curves, clamped for open ones)."""
        u = np.asarray(u, dtype=float)
        u = np.mod(u, self.length) if self.closed else np.clip(u, 0.0, self.length)
        return np.stack([np.interp(u, self.s, self.pts[:, k]) for k in range(3)], axis=-1)

    def tangent(self, u) -> np.ndarray:
        h = 1e-3 * self.length
        t = self.eval(np.asarray(u) + h) - self.eval(np.asarray(u) - h)
        return t / np.maximum(np.linalg.norm(t, axis=-1, keepdims=True), 1e-12)

    def nearest_param(self, x: np.ndarray) -> float:
        """Arc length of the tabulated point nearest to ``x``."""
        d = np.linalg.norm(self.pts - np.asarray(x, dtype=float), axis=1)
        return float(self.s[int(np.argmin(d))])

    def mid_param(self, ua, ub):
        """Arc-length midpoint between two parameters (the short way round on closed curves)."""
        ua, ub = np.asarray(ua, dtype=float), np.asarray(ub, dtype=float)
        if not self.closed:
            return 0.5 * (ua + ub)
        d = np.mod(ub - ua + 0.5 * self.length, self.length) - 0.5 * self.length
        return np.mod(ua + 0.5 * d, self.length)


def sample_curve(
    curve: Curve,
    spacing: Callable[[np.ndarray], np.ndarray],
    pinned: Sequence[float],
) -> np.ndarray:
    """Arc-length parameters of vertices along ``curve``, including ``pinned`` ones, spaced by ``spacing(points)``.

    Open curves always get both ends. Between consecutive pinned parameters the segment is divided evenly into
    as many pieces as its length over the mean local spacing asks for (at least one).
    """
    pins = sorted({float(p) for p in pinned})
    if not curve.closed:
        pins = sorted(set(pins) | {0.0, curve.length})
        segs = list(zip(pins[:-1], pins[1:], strict=True))
    else:
        if not pins:
            pins = [0.0]
        segs = [(a, b) for a, b in zip(pins, pins[1:] + [pins[0] + curve.length], strict=True)]
    out = []
    for a, b in segs:
        uu = np.linspace(a, b, 17)
        h = float(np.mean(spacing(curve.eval(uu))))
        n = max(1, int(round((b - a) / h)))
        out.extend(np.linspace(a, b, n + 1)[:-1].tolist())
    if not curve.closed:
        out.append(curve.length)
    else:
        out = [float(np.mod(u, curve.length)) for u in out]
    return np.array(out)
