"""The coarse base mesh of the left half of the skin, with the right topology; refined later by :mod:`remesh`.

Construction (all deterministic, resolution independent):

* constrained curves get vertices first: lip edges (lens), lid margin, neck cut; feature points are pinned on
  them;
* rings of vertices around the openings (outer lip contour, a ring on the lids, inside the mouth) are joined
  to those curves by lofted strips, so that the thin openings never have to be recovered by a triangulation;
* the rest of the outer skin is a spherical Delaunay triangulation (convex hull of directions) seen from a
  point inside the head, the eye socket one seen from the eye centre and the mouth cavity one from the
  cavity centre; the neck is a stack of lofted rings;
* the half mesh is bounded by the midline x = 0 and the neck cut.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import landmarks as lm
from .cast import cast_outermost
from .curves import Curve, sample_curve
from .geometry import HeadGeometry
from .meshtools import (
    check_half_edges,
    fibonacci_sphere,
    gnomonic,
    loft,
    orient_consistently,
    points_in_polygon,
    poisson_select,
    sphere_triangulation,
)
from .sizing import EYE, HEAD, MOUTH

LENS, MARGIN, CUT = 0, 1, 2  # constrained curve ids
H_BASE = 16.5  # base mesh edge length (mm) where the relative size is 1


@dataclass
class HalfMesh:
    """Left half of the skin (x >= 0) with per-vertex constraints."""

    V: np.ndarray  # (n, 3) float64
    F: np.ndarray  # (m, 3) int64, outward oriented
    fpatch: np.ndarray  # (m,) patch of each triangle
    vpatch: np.ndarray  # (n,) patch used to project a free vertex
    vcurve: np.ndarray  # (n,) -1 or constrained curve id
    vu: np.ndarray  # (n,) arc-length parameter on that curve
    vfixed: np.ndarray  # (n,) pinned (feature points, curve ends)
    vmid: np.ndarray  # (n,) on the midline x = 0
    fdp: dict[str, int] = field(default_factory=dict)  # left and midline feature points -> vertex


class _Builder:
    def __init__(self):
        self.pos: list[np.ndarray] = []
        self.attr: list[tuple[int, int, float, bool, bool]] = []
        self.tris: list[np.ndarray] = []
        self.tpatch: list[np.ndarray] = []
        self.fdp: dict[str, int] = {}

    def add(self, pts, patch, curve=-1, u=None, fixed=None, mid=None) -> np.ndarray:
        pts = np.atleast_2d(np.asarray(pts, dtype=float))
        n = len(pts)
        u = np.zeros(n) if u is None else np.asarray(u, dtype=float)
        fixed = np.zeros(n, bool) if fixed is None else np.asarray(fixed, dtype=bool)
        mid = np.zeros(n, bool) if mid is None else np.asarray(mid, dtype=bool)
        start = len(self.pos)
        for i in range(n):
            p = pts[i].copy()
            if mid[i]:
                p[0] = 0.0
            self.pos.append(p)
            self.attr.append((patch, curve, float(u[i]), bool(fixed[i]), bool(mid[i])))
        return np.arange(start, start + n)

    def tri(self, t, patch):
        t = np.asarray(t, dtype=np.int64).reshape(-1, 3)
        self.tris.append(t)
        self.tpatch.append(np.full(len(t), patch))

    def chain_on_curve(
        self, curve: Curve, cid, patch, spacing, pins: dict[str, float], ends_mid=True
    ):
        """Vertices along a constrained curve; pinned feature points become fixed vertices."""
        us = sample_curve(curve, spacing, list(pins.values()))
        fixed = np.array([any(abs(u - p) < 1e-9 for p in pins.values()) for u in us])
        mid = np.zeros(len(us), bool)
        if ends_mid and not curve.closed:
            mid[[0, -1]] = True
            fixed[[0, -1]] = True
        idx = self.add(curve.eval(us), patch, cid, us, fixed, mid)
        for name, p in pins.items():
            self.fdp[name] = int(idx[int(np.argmin(np.abs(us - p)))])
        return idx

    def chain_free(self, curve: Curve, patch, spacing, pins: dict[str, float], ends_mid=True):
        """Vertices along a construction ring: free afterwards, except the pinned feature points."""
        us = sample_curve(curve, spacing, list(pins.values()))
        fixed = np.array([any(abs(u - p) < 1e-9 for p in pins.values()) for u in us])
        mid = np.zeros(len(us), bool)
        if ends_mid and not curve.closed:
            mid[[0, -1]] = True
        idx = self.add(curve.eval(us), patch, -1, None, fixed, mid)
        for name, p in pins.items():
            self.fdp[name] = int(idx[int(np.argmin(np.abs(us - p)))])
        return idx

    def finish(self) -> HalfMesh:
        V = np.array(self.pos)
        A = self.attr
        return HalfMesh(
            V=V,
            F=np.vstack(self.tris),
            fpatch=np.concatenate(self.tpatch),
            vpatch=np.array([a[0] for a in A]),
            vcurve=np.array([a[1] for a in A]),
            vu=np.array([a[2] for a in A]),
            vfixed=np.array([a[3] for a in A]),
            vmid=np.array([a[4] for a in A]),
            fdp=dict(self.fdp),
        )


def _hole_mask(dirs_tri_centres, poly_dirs, centre_dir):
    """Triangles (by centroid direction) inside a hole bounded by ``poly_dirs`` (gnomonic chart at centre)."""
    poly = gnomonic(poly_dirs, centre_dir)
    pts = gnomonic(dirs_tri_centres, centre_dir)
    return points_in_polygon(pts, poly)


def _segment_blockers(pos, chains):
    """Points along the edges of boundary chains, with radius > half the edge: keeps fill points out of the
    edges' diametral circles so that the Delaunay triangulation contains the chain edges."""
    pts, rad = [], []
    for chain, closed in chains:
        a = pos[chain]
        b = np.roll(a, -1, axis=0) if closed else a[1:]
        a = a if closed else a[:-1]
        t = np.linspace(0.0, 1.0, 9)[1:-1]
        for p, q in zip(a, b, strict=True):
            L = np.linalg.norm(q - p)
            pts.append(p + t[:, None] * (q - p))
            rad.append(np.full(len(t), 0.62 * L))
    return np.vstack(pts), np.concatenate(rad)


def _count_misoriented(F, V, normals) -> int:
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    n = np.cross(b - a, c - a)
    n /= np.maximum(np.linalg.norm(n, axis=1), 1e-12)[:, None]
    return int(np.sum(np.einsum("ij,ij->i", n, normals) < -0.2))


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _require_edges(tri, chain, closed, what):
    e = {
        tuple(sorted(x))
        for x in np.vstack([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]).tolist()
    }
    nxt = np.roll(chain, -1) if closed else chain[1:]
    cur = chain if closed else chain[:-1]
    missing = [
        (int(a), int(b))
        for a, b in zip(cur, nxt, strict=True)
        if tuple(sorted((int(a), int(b)))) not in e
    ]
    if missing:
        raise RuntimeError(
            f"base mesh: {len(missing)} edges of {what} not recovered: {missing[:5]}"
        )


def build_base(geom: HeadGeometry, h_base: float = H_BASE, strict: bool = False) -> HalfMesh:
    B = _Builder()
    P = geom.prop

    # Stay below the remesher's absolute caps (remesh.Remesher._cap) in the socket and the cavity.
    def sp(patch):
        if patch == EYE:
            return lambda x: np.minimum(h_base * geom.size(x, patch), 0.8 * geom.socket_cap(x))
        if patch == MOUTH:
            return lambda x: np.minimum(h_base * geom.size(x, patch), 11.0)
        return lambda x: h_base * geom.size(x, patch)

    # ---------------------------------------------------------------- constrained curves
    lens_i = B.chain_on_curve(geom.lens, LENS, HEAD, sp(HEAD), lm.lens_params(geom))
    margin_i = B.chain_on_curve(
        geom.margin, MARGIN, HEAD, sp(HEAD), lm.margin_params(geom), ends_mid=False
    )
    cut_i = B.chain_on_curve(geom.cut, CUT, HEAD, sp(HEAD), {})

    # ---------------------------------------------------------------- rings on the outer skin
    lip_curve, lip_pins = lm.lip_ring(geom)
    lip_i = B.chain_free(lip_curve, HEAD, sp(HEAD), lip_pins)
    eye_curve, eye_pins = lm.eye_ring(geom)
    eye_i = B.chain_free(eye_curve, HEAD, sp(HEAD), eye_pins, ends_mid=False)
    junc = lm.junction(geom)
    junc_us = sample_curve(junc, sp(HEAD), [])
    junc_i = B.add(
        junc.eval(junc_us), HEAD, mid=np.isin(np.arange(len(junc_us)), [0, len(junc_us) - 1])
    )
    B.fdp["7.1"] = int(junc_i[-1])  # nape point on the back midline, behind the top of the spine

    # ---------------------------------------------------------------- outer midline
    mid = lm.midline(geom)
    mpins = lm.midline_feature_params(geom, mid)
    pos = np.array(B.pos)
    s_jf, s_82 = mid.nearest_param(pos[junc_i[0]]), mid.nearest_param(pos[B.fdp["8.2"]])
    s_81, s_jb = mid.nearest_param(pos[B.fdp["8.1"]]), mid.nearest_param(pos[junc_i[-1]])
    mids = []
    for a, b, names in [
        (s_jf, s_82, ["2.1", "2.10"]),
        (s_81, s_jb, ["9.15", "9.3", "9.12", "11.1", "11.4", "11.6"]),
    ]:
        piece = Curve(mid.eval(np.linspace(a, b, 600)), closed=False)
        pins = {n: piece.nearest_param(mid.eval(mpins[n])) for n in names}
        us = sample_curve(piece, sp(HEAD), list(pins.values()))[1:-1]
        fixed = np.array([any(abs(u - p) < 1e-9 for p in pins.values()) for u in us])
        idx = B.add(piece.eval(us), HEAD, fixed=fixed, mid=np.ones(len(us), bool))
        for n, p in pins.items():
            B.fdp[n] = int(idx[int(np.argmin(np.abs(us - p)))])
        mids.append(idx)

    # ---------------------------------------------------------------- pinned feature points in the open skin
    feats = lm.feature_points(geom)
    feat_i = B.add(np.array(list(feats.values())), HEAD, fixed=np.ones(len(feats), bool))
    for n, i in zip(feats, feat_i, strict=True):
        B.fdp[n] = int(i)

    # ---------------------------------------------------------------- fill of the outer skin
    C = geom.centre
    head_known = np.concatenate([lip_i, eye_i, junc_i, mids[0], mids[1], feat_i])
    pos = np.array(B.pos)
    nrm, cval = lm.JUNCTION_PLANE
    lip_poly = _unit(pos[lip_i] - C)
    eye_poly = _unit(pos[eye_i] - C)
    jun_poly = _unit(pos[junc_i] - C)
    lip_c, eye_c, jun_c = (
        _unit(lip_poly.mean(0)),
        _unit(eye_poly.mean(0)),
        np.array([0.0, -1.0, 0.0]),
    )

    cand_d = fibonacci_sphere(8000)
    cand_d = cand_d[cand_d[:, 0] > 0.02]
    cand, ok = cast_outermost(
        geom.shape.outer, np.tile(C, (len(cand_d), 1)), cand_d, t_max=200.0, step=1.5
    )
    keep = ok & (cand @ nrm > cval + 4.0)
    keep &= ~_hole_mask(cand_d, lip_poly, lip_c) & ~_hole_mask(cand_d, eye_poly, eye_c)
    cand, cand_d = cand[keep], cand_d[keep]
    h_c = sp(HEAD)(cand)
    h_k = sp(HEAD)(pos[head_known])
    bp, br = _segment_blockers(pos, [(lip_i, False), (eye_i, True), (junc_i, False)])
    sel = poisson_select(
        cand, 0.9 * h_c, np.vstack([pos[head_known], bp]), np.concatenate([0.7 * h_k, br])
    )
    fill_i = B.add(cand[sel], HEAD)

    # ---------------------------------------------------------------- outer skin triangulation
    head_i = np.concatenate([head_known, fill_i])
    pos = np.array(B.pos)
    dirs = _unit(pos[head_i] - C)
    is_mid = np.array([B.attr[i][4] for i in head_i])
    tri = head_i[sphere_triangulation(dirs, is_mid)]
    cen = _unit(sum(_unit(pos[tri[:, k]] - C) for k in range(3)))
    drop = (
        _hole_mask(cen, lip_poly, lip_c)
        | _hole_mask(cen, eye_poly, eye_c)
        | _hole_mask(cen, jun_poly, jun_c)
    )
    tri = tri[~drop]
    _require_edges(tri, lip_i, False, "the outer lip contour")
    _require_edges(tri, eye_i, True, "the lid ring")
    _require_edges(tri, junc_i, False, "the neck junction")
    B.tri(tri, HEAD)

    # ---------------------------------------------------------------- strips on the outer skin
    pos = np.array(B.pos)
    B.tri(loft(lens_i, lip_i, pos), HEAD)
    start = int(np.argmin(np.linalg.norm(pos[eye_i] - pos[margin_i[0]], axis=1)))
    B.tri(loft(margin_i, np.roll(eye_i, -start), pos, closed=True), HEAD)

    # ---------------------------------------------------------------- neck: rings from the junction to the cut
    cut_c = geom.cut
    jp = pos[junc_i]
    zc = geom.shape.neck_centre(jp[:, 1])
    th_j = np.arctan2(jp[:, 0], jp[:, 2] - zc)
    th_j[0], th_j[-1] = 0.0, np.pi
    h_neck = float(np.mean(sp(HEAD)(cut_c.pts)))
    n_rings = max(1, int(round((np.mean(jp[:, 1]) - P.neck_cut_y) / h_neck)))
    prev = junc_i
    for k in range(n_rings - 1, 0, -1):
        tau = k / n_rings
        th = np.linspace(0.0, np.pi, 240)
        y = P.neck_cut_y + tau * (np.interp(th, th_j, jp[:, 1]) - P.neck_cut_y)
        o = np.column_stack([np.zeros_like(th), y, geom.shape.neck_centre(y)])
        d = np.column_stack([np.sin(th), np.zeros_like(th), np.cos(th)])
        ring_pts, ok = cast_outermost(geom.shape.outer, o, d, t_max=110.0, step=1.0)
        assert ok.all()
        ring = Curve(ring_pts, closed=False)
        us = sample_curve(ring, sp(HEAD), [])
        ring_i = B.add(ring.eval(us), HEAD, mid=np.isin(np.arange(len(us)), [0, len(us) - 1]))
        B.tri(loft(prev, ring_i, np.array(B.pos)), HEAD)
        prev = ring_i
    B.tri(loft(prev, cut_i, np.array(B.pos)), HEAD)

    # ---------------------------------------------------------------- mouth cavity
    cav = geom.cavity
    cm = cav.centre
    ring = lm.pocket_ring(geom)
    ring_i = B.chain_free(ring, MOUTH, sp(MOUTH), {})
    pos = np.array(B.pos)
    B.tri(loft(lens_i, ring_i, pos), MOUTH)
    # Cavity midline.
    a = np.radians(np.linspace(0.0, 360.0, 1440, endpoint=False))
    d = np.stack([np.zeros_like(a), np.sin(a), np.cos(a)], axis=1)
    mp, ok = cast_outermost(cav.f, np.tile(cm, (len(a), 1)), d, t_max=90.0, step=0.5)
    ring_poly = _unit(pos[ring_i] - cm)
    ring_c = _unit(ring_poly.mean(0))
    inside_hole = _hole_mask(d, ring_poly, ring_c)
    ang0 = np.arctan2(pos[ring_i[0]][1] - cm[1], pos[ring_i[0]][2] - cm[2])
    ang1 = np.arctan2(pos[ring_i[-1]][1] - cm[1], pos[ring_i[-1]][2] - cm[2])
    a0, a1 = (
        np.mod(ang0, 2 * np.pi),
        np.mod(ang1, 2 * np.pi),
    )  # from the upper ring end round the back
    sel_a = (a > a0 + 0.02) & (a < a1 - 0.02) & ok & ~inside_hole
    cmid = Curve(np.vstack([pos[ring_i[0]], mp[sel_a], pos[ring_i[-1]]]), closed=False)
    us = sample_curve(cmid, sp(MOUTH), [])[1:-1]
    cmid_i = B.add(cmid.eval(us), MOUTH, mid=np.ones(len(us), bool))
    # Cavity fill.
    cd = fibonacci_sphere(5000)
    cd = cd[cd[:, 0] > 0.02]
    cp, ok = cast_outermost(cav.f, np.tile(cm, (len(cd), 1)), cd, t_max=90.0, step=0.5)
    keep = ok & ~_hole_mask(cd, ring_poly, ring_c)
    cp, cd = cp[keep], cd[keep]
    pos = np.array(B.pos)
    known = np.concatenate([ring_i, cmid_i])
    bp, br = _segment_blockers(pos, [(ring_i, False)])
    sel = poisson_select(
        cp,
        0.9 * sp(MOUTH)(cp),
        np.vstack([pos[known], bp]),
        np.concatenate([0.7 * sp(MOUTH)(pos[known]), br]),
    )
    cfill_i = B.add(cp[sel], MOUTH)
    mouth_i = np.concatenate([known, cfill_i])
    pos = np.array(B.pos)
    dirs = _unit(pos[mouth_i] - cm)
    is_mid = np.array([B.attr[i][4] for i in mouth_i])
    tri = mouth_i[sphere_triangulation(dirs, is_mid)]
    cen = _unit(sum(_unit(pos[tri[:, k]] - cm) for k in range(3)))
    tri = tri[~_hole_mask(cen, ring_poly, ring_c)]
    _require_edges(tri, ring_i, False, "the mouth ring")
    B.tri(tri, MOUTH)

    # ---------------------------------------------------------------- eye socket
    e = geom.eye
    sd = fibonacci_sphere(3000)
    phi, beta = e.angles(sd)
    o = e.outside(phi, beta)
    keep = o > 0.10
    sp_pts = e.socket_point(phi[keep], beta[keep])
    pos = np.array(B.pos)
    bp, br = _segment_blockers(pos, [(margin_i, True)])
    sel = poisson_select(
        sp_pts,
        0.9 * sp(EYE)(sp_pts),
        np.vstack([pos[margin_i], bp]),
        np.concatenate([0.75 * sp(EYE)(pos[margin_i]), br]),
    )
    efill_i = B.add(sp_pts[sel], EYE)
    eye_all = np.concatenate([margin_i, efill_i])
    pos = np.array(B.pos)
    dirs = _unit(pos[eye_all] - e.centre)
    tri = eye_all[sphere_triangulation(dirs)]
    cen = _unit(sum(_unit(pos[tri[:, k]] - e.centre) for k in range(3)))
    cphi, cbeta = e.angles(cen)
    mphi, mbeta = e.angles(_unit(pos[margin_i] - e.centre))
    opening = points_in_polygon(np.column_stack([cphi, cbeta]), np.column_stack([mphi, mbeta]))
    tri = tri[~opening]
    _require_edges(tri, margin_i, True, "the lid margin (socket side)")
    B.tri(tri, EYE)

    mesh = B.finish()
    # Orientation from the analytic outward normals.
    cen = mesh.V[mesh.F].mean(axis=1)
    normals = np.zeros_like(cen)
    for patch in (HEAD, MOUTH, EYE):
        m = mesh.fpatch == patch
        normals[m] = geom.normal(cen[m], patch)
    mesh.F = orient_consistently(mesh.F, mesh.V, normals)
    bad = _count_misoriented(mesh.F, mesh.V, normals)
    if bad and strict:
        raise RuntimeError(f"base mesh: {bad} triangles face inwards")
    boundary, dup, over = check_half_edges(mesh.F)
    if len(dup) or len(over):
        raise RuntimeError(
            f"base mesh not manifold: {len(dup)} duplicated, {len(over)} over-used edges"
        )
    return mesh
