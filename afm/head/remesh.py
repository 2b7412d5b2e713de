"""Refine the base half mesh to an exact vertex count with well-shaped triangles.

Only three operations, all vectorised and applied to independent sets (no two touching the same triangle):

* **split** the edges that are longest relative to the sizing field (new vertex projected onto its surface,
  or onto the constrained curve / midline it lies on), until the mirrored skin has the requested count;
* **flip** edges that are not locally Delaunay (3-D angles), unless the flip would fold the surface, cross a
  patch boundary or join two boundary vertices;
* **relax**: tangential Laplacian smoothing followed by re-projection; curve vertices slide along their curve,
  midline vertices stay at x = 0, feature points never move; a step that would flip a triangle is undone.

No vertex is ever removed, so pinned feature points and the topology of the base mesh are preserved.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .basemesh import CUT, LENS, MARGIN, HalfMesh
from .geometry import HeadGeometry
from .sizing import EYE, HEAD, MOUTH


class Remesher:
    def __init__(self, geom: HeadGeometry, mesh: HalfMesh):
        self.g = geom
        self.m = mesh
        self.curves = {LENS: geom.lens, MARGIN: geom.margin, CUT: geom.cut}
        self.size = self._sizes(np.arange(len(mesh.V)))

    # ------------------------------------------------------------------ bookkeeping
    @property
    def n(self) -> int:
        return len(self.m.V)

    def full_count(self) -> int:
        return 2 * self.n - int(self.m.vmid.sum())

    def _sizes(self, idx: np.ndarray) -> np.ndarray:
        m = self.m
        out = np.empty(len(idx))
        for patch in np.unique(m.vpatch[idx]):
            s = m.vpatch[idx] == patch
            out[s] = self.g.size(m.V[idx[s]], int(patch))
        return out

    def _topology(self):
        """Half-edge arrays: for half-edge h = 3 t + k: tail, head, opposite vertex, triangle, edge id."""
        F = self.m.F
        m = len(F)
        tail = F.ravel()
        head = np.roll(F, -1, axis=1).ravel()
        opp = np.roll(F, -2, axis=1).ravel()
        tri = np.repeat(np.arange(m), 3)
        lo, hi = np.minimum(tail, head), np.maximum(tail, head)
        key = lo.astype(np.int64) * (self.n + 1) + hi
        ukey, eid, cnt = np.unique(key, return_inverse=True, return_counts=True)
        eid = eid.ravel()
        # First and second half-edge of each edge.
        order = np.argsort(eid, kind="stable")
        first = np.full(len(ukey), -1)
        second = np.full(len(ukey), -1)
        starts = np.concatenate([[0], np.cumsum(cnt)[:-1]])
        first[:] = order[starts]
        two = cnt == 2
        second[two] = order[starts[two] + 1]
        return dict(
            tail=tail, head=head, opp=opp, tri=tri, eid=eid, key=ukey, cnt=cnt, h1=first, h2=second
        )

    def _edge_kinds(self, T):
        """Per edge: 0 interior, 1 curve edge (patch boundary or neck cut), 2 midline boundary edge."""
        m = self.m
        h1, h2 = T["h1"], T["h2"]
        a, b = T["tail"][h1], T["head"][h1]
        kind = np.zeros(len(h1), dtype=np.int64)
        bnd = h2 < 0
        p1 = m.fpatch[T["tri"][h1]]
        p2 = np.where(bnd, -1, m.fpatch[T["tri"][np.maximum(h2, 0)]])
        same_curve = (m.vcurve[a] >= 0) & (m.vcurve[a] == m.vcurve[b])
        patch_border = ~bnd & (p1 != p2)
        kind[patch_border] = 1
        kind[bnd & same_curve & (m.vcurve[a] == CUT)] = 1
        kind[bnd & ~(same_curve & (m.vcurve[a] == CUT))] = 2
        if np.any(patch_border & ~same_curve):
            raise RuntimeError("patch border edge whose ends are not on one curve")
        return kind

    # ------------------------------------------------------------------ splitting
    def _independent(self, T, cand: np.ndarray, prio: np.ndarray) -> np.ndarray:
        """Subset of candidate edges no two of which share a triangle (greedy by priority)."""
        m = len(self.m.F)
        p = prio + 1e-9 * np.arange(len(prio)) / max(len(prio), 1)
        best = np.full(m, -np.inf)
        h1, h2 = T["h1"][cand], T["h2"][cand]
        t1 = T["tri"][h1]
        t2 = np.where(h2 >= 0, T["tri"][np.maximum(h2, 0)], -1)
        np.maximum.at(best, t1, p)
        has2 = t2 >= 0
        np.maximum.at(best, t2[has2], p[has2])
        ok = best[t1] == p
        ok[has2] &= best[t2[has2]] == p[has2]
        return cand[ok]

    def split(self, edges: np.ndarray, T=None, kinds=None) -> int:
        """Split the given (independent) edges at their midpoints."""
        if len(edges) == 0:
            return 0
        m = self.m
        T = T or self._topology()
        kinds = self._edge_kinds(T) if kinds is None else kinds
        h1, h2 = T["h1"][edges], T["h2"][edges]
        a, b = T["tail"][h1], T["head"][h1]
        kind = kinds[edges]
        t1 = T["tri"][h1]
        patch1 = m.fpatch[t1]
        k = len(edges)
        newV = 0.5 * (m.V[a] + m.V[b])
        vpatch = patch1.copy()
        vcurve = np.full(k, -1)
        vu = np.zeros(k)
        vmid = kind == 2
        # Curve edges: midpoint in curve parameter.
        for cid, curve in self.curves.items():
            s = (kind == 1) & (m.vcurve[a] == cid)
            if s.any():
                u = curve.mid_param(m.vu[a[s]], m.vu[b[s]])
                newV[s] = curve.eval(u)
                vcurve[s] = cid
                vu[s] = u
                vpatch[s] = HEAD
        # Free and midline vertices: project onto their patch's surface.
        free = kind != 1
        for patch in np.unique(vpatch[free]):
            s = free & (vpatch == patch)
            newV[s] = self.g.project(newV[s], int(patch))
        newV[vmid, 0] = 0.0
        base = self.n
        w = base + np.arange(k)
        m.V = np.vstack([m.V, newV])
        m.vpatch = np.concatenate([m.vpatch, vpatch])
        m.vcurve = np.concatenate([m.vcurve, vcurve])
        m.vu = np.concatenate([m.vu, vu])
        m.vfixed = np.concatenate([m.vfixed, np.zeros(k, bool)])
        m.vmid = np.concatenate([m.vmid, vmid])
        self.size = np.concatenate([self.size, self._sizes(w)])
        # Rewire triangles: (a, b, c) -> (a, w, c) + (w, b, c) for each side.
        F = m.F
        new_tris, new_patch = [], []
        for h in (h1, h2[h2 >= 0]):
            ww = w if h is h1 else w[h2 >= 0]
            t = T["tri"][h]
            kk = h - 3 * t
            ta, tb, tc = T["tail"][h], T["head"][h], T["opp"][h]
            F[t, kk] = ta
            F[t, (kk + 1) % 3] = ww
            F[t, (kk + 2) % 3] = tc
            new_tris.append(np.stack([ww, tb, tc], axis=1))
            new_patch.append(m.fpatch[t])
        m.F = np.vstack([F] + new_tris)
        m.fpatch = np.concatenate([m.fpatch] + new_patch)
        return k

    def _cap(self, patch: int, mid: np.ndarray) -> np.ndarray:
        """Absolute edge-length cap (mm) where chords must stay close to a curved surface whatever the count:
        the eye socket (1.1 mm from the eyeball in front, more room behind it) and the mouth cavity."""
        if patch == MOUTH:
            return np.full(len(mid), 14.0)
        return self.g.socket_cap(mid)

    def _edge_priority(self, T):
        m = self.m
        a, b = T["tail"][T["h1"]], T["head"][T["h1"]]
        L = np.linalg.norm(m.V[a] - m.V[b], axis=1)
        p = L / (0.5 * (self.size[a] + self.size[b]))
        # Edges over their cap go first (priority above any relative length).
        t1 = T["tri"][T["h1"]]
        t2 = np.where(T["h2"] >= 0, T["tri"][np.maximum(T["h2"], 0)], t1)
        mid = 0.5 * (m.V[a] + m.V[b])
        for patch in (EYE, MOUTH):
            near = (m.fpatch[t1] == patch) | (m.fpatch[t2] == patch)
            cap = self._cap(patch, mid[near])
            over = np.zeros(len(p), bool)
            over[near] = L[near] > cap
            p[over] += 1e3 * L[over] / cap[(L[near] > cap)]
        return p

    def weighted_area(self) -> float:
        m = self.m
        P = m.V[m.F]
        A = 0.5 * np.linalg.norm(np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0]), axis=1)
        s = self.size[m.F].mean(axis=1)
        return float(np.sum(A / s**2))

    def refine_to(self, n_full: int, relax_every: int = 3) -> None:
        """Split until the mirrored mesh has exactly ``n_full`` vertices (or +1 if parity forbids).

        Each round splits (an independent set of) the edges longer than 4/3 of the target relative length
        for the requested count, longest first; the target shrinks when no edge is that long any more.
        """
        # First bring every edge under its absolute cap (this may exceed a very small request slightly).
        for _ in range(20):
            T = self._topology()
            prio = self._edge_priority(T)
            cand = np.nonzero(prio > 1e3)[0]
            if len(cand) == 0:
                break
            self.split(self._independent(T, cand, prio[cand]), T)
            self.flip_delaunay(2)
        n_half = 0.5 * (n_full + self.m.vmid.sum())
        L_t = np.sqrt(self.weighted_area() / (np.sqrt(3.0) / 2.0 * n_half))
        rounds = 0
        while self.full_count() < n_full:
            T = self._topology()
            kinds = self._edge_kinds(T)
            prio = self._edge_priority(T)
            cand = np.nonzero(prio > 4.0 / 3.0 * L_t)[0]
            if len(cand) == 0:
                L_t *= 0.92
                continue
            remaining = n_full - self.full_count()
            sel = self._independent(T, cand, prio[cand])
            sel = sel[np.argsort(-prio[sel], kind="stable")]
            gain = np.where(kinds[sel] == 2, 1, 2)
            take = np.searchsorted(np.cumsum(gain), remaining, side="left") + 1
            self.split(sel[:take], T, kinds)
            rounds += 1
            self.flip_delaunay(2)
            if rounds % relax_every == 0:
                self.relax(1)

    # ------------------------------------------------------------------ flipping
    def flip_delaunay(self, passes: int = 4) -> int:
        total = 0
        for _ in range(passes):
            k = self._flip_once()
            total += k
            if k == 0:
                break
        return total

    def _flip_once(self) -> int:
        m = self.m
        T = self._topology()
        kinds = self._edge_kinds(T)
        h1, h2 = T["h1"], T["h2"]
        cand = np.nonzero((kinds == 0) & (h2 >= 0))[0]
        if len(cand) == 0:
            return 0
        a, b = T["tail"][h1[cand]], T["head"][h1[cand]]
        c, d = T["opp"][h1[cand]], T["opp"][h2[cand]]
        V = m.V

        def angle(p, q, r):  # angle at p
            u, v = q - p, r - p
            cosv = np.einsum("ij,ij->i", u, v) / np.maximum(
                np.linalg.norm(u, axis=1) * np.linalg.norm(v, axis=1), 1e-12
            )
            return np.arccos(np.clip(cosv, -1.0, 1.0))

        excess = angle(V[c], V[a], V[b]) + angle(V[d], V[a], V[b]) - np.pi
        ok = (excess > 1e-3) & (c != d)
        ok &= ~(m.vmid[c] & m.vmid[d])
        ok &= ~((m.vcurve[c] >= 0) & (m.vcurve[c] == m.vcurve[d]))
        # Geometry: both new triangles must keep facing the way the old pair did.
        n_old = np.cross(V[b] - V[a], V[c] - V[a]) + np.cross(V[a] - V[b], V[d] - V[b])
        n_old /= np.maximum(np.linalg.norm(n_old, axis=1), 1e-12)[:, None]
        n1 = np.cross(V[d] - V[a], V[c] - V[a])
        n2 = np.cross(V[b] - V[d], V[c] - V[d])
        n1 /= np.maximum(np.linalg.norm(n1, axis=1), 1e-12)[:, None]
        n2 /= np.maximum(np.linalg.norm(n2, axis=1), 1e-12)[:, None]
        ok &= (np.einsum("ij,ij->i", n1, n_old) > 0.7) & (np.einsum("ij,ij->i", n2, n_old) > 0.7)
        # The new edge must not exist already.
        lo, hi = np.minimum(c, d), np.maximum(c, d)
        newkey = lo.astype(np.int64) * (self.n + 1) + hi
        ok &= ~np.isin(newkey, T["key"])
        cand, excess = cand[ok], excess[ok]
        a, b, c, d, newkey = a[ok], b[ok], c[ok], d[ok], newkey[ok]
        if len(cand) == 0:
            return 0
        sel_idx = self._independent(T, cand, excess)
        pick = np.isin(cand, sel_idx)
        # Two flips creating the same edge: keep one.
        _, first = np.unique(newkey[pick], return_index=True)
        keep = np.zeros(pick.sum(), bool)
        keep[first] = True
        cand, a, b, c, d = (x[pick][keep] for x in (cand, a, b, c, d))
        t1, t2 = T["tri"][h1[cand]], T["tri"][h2[cand]]
        m.F[t1] = np.stack([a, d, c], axis=1)
        m.F[t2] = np.stack([d, b, c], axis=1)
        return len(cand)

    # ------------------------------------------------------------------ relaxation
    def _neighbours(self, T):
        n = self.n
        a, b = T["tail"][T["h1"]], T["head"][T["h1"]]
        A = sp.coo_matrix(
            (np.ones(2 * len(a)), (np.concatenate([a, b]), np.concatenate([b, a]))), shape=(n, n)
        )
        return A.tocsr()

    def _face_normals(self, V):
        F = self.m.F
        n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
        return n / np.maximum(np.linalg.norm(n, axis=1), 1e-12)[:, None]

    def relax(self, iters: int = 1, lam: float = 0.5) -> None:
        m = self.m
        for _ in range(iters):
            T = self._topology()
            kinds = self._edge_kinds(T)
            A = self._neighbours(T)
            deg = np.asarray(A.sum(axis=1)).ravel()
            V = m.V
            avg = (A @ V) / np.maximum(deg, 1)[:, None]
            # Vertex normals (area weighted).
            fn = np.cross(V[m.F[:, 1]] - V[m.F[:, 0]], V[m.F[:, 2]] - V[m.F[:, 0]])
            vn = np.zeros_like(V)
            for k in range(3):
                np.add.at(vn, m.F[:, k], fn)
            vn /= np.maximum(np.linalg.norm(vn, axis=1), 1e-12)[:, None]
            delta = avg - V
            delta -= np.einsum("ij,ij->i", delta, vn)[:, None] * vn
            newV = V.copy()
            vu_old = m.vu.copy()
            free = ~m.vfixed & (m.vcurve < 0)
            newV[free] = V[free] + lam * delta[free]
            newV[m.vmid, 0] = 0.0
            for patch in np.unique(m.vpatch[free]):
                s = free & (m.vpatch == patch)
                newV[s] = self.g.project(newV[s], int(patch), along_rays=True)
            lost = np.isnan(newV).any(axis=1)
            newV[lost] = V[lost]
            newV[m.vmid, 0] = 0.0
            # Curve vertices: slide to the parameter midway between their two curve neighbours.
            self._relax_curves(T, kinds, newV, lam)
            # Undo moves that flip or fold triangles, or that collapse an edge (vertices piling up in creases).
            n0 = self._face_normals(V)
            ea, eb = T["tail"][T["h1"]], T["head"][T["h1"]]
            L0 = np.linalg.norm(V[ea] - V[eb], axis=1)
            for _ in range(4):
                n1 = self._face_normals(newV)
                bad_f = np.einsum("ij,ij->i", n0, n1) < 0.5
                L1 = np.linalg.norm(newV[ea] - newV[eb], axis=1)
                bad_e = L1 < 0.4 * L0
                if not bad_f.any() and not bad_e.any():
                    break
                verts = np.unique(np.concatenate([m.F[bad_f].ravel(), ea[bad_e], eb[bad_e]]))
                newV[verts] = V[verts]
                m.vu[verts] = vu_old[verts]
            m.V = newV
            moved = np.nonzero(np.any(newV != V, axis=1))[0]
            if len(moved):
                self.size[moved] = self._sizes(moved)

    def _relax_curves(self, T, kinds, newV, lam):
        m = self.m
        h1 = T["h1"]
        ce = np.nonzero(kinds == 1)[0]
        a, b = T["tail"][h1[ce]], T["head"][h1[ce]]
        nb: dict[int, list[int]] = {}
        for x, y in zip(a.tolist(), b.tolist(), strict=True):
            nb.setdefault(x, []).append(y)
            nb.setdefault(y, []).append(x)
        for cid, curve in self.curves.items():
            idx = np.nonzero((m.vcurve == cid) & ~m.vfixed)[0]
            if len(idx) == 0:
                continue
            pairs = [nb.get(int(i), []) for i in idx]
            ok = np.array([len(p) == 2 for p in pairs])
            idx = idx[ok]
            if len(idx) == 0:
                continue
            p0 = np.array([p[0] for p, o in zip(pairs, ok, strict=True) if o])
            p1 = np.array([p[1] for p, o in zip(pairs, ok, strict=True) if o])
            target = curve.mid_param(m.vu[p0], m.vu[p1])
            u = curve.mid_param(
                m.vu[idx], m.vu[idx] + lam * self._pdiff(curve, m.vu[idx], target) * 2.0
            )
            m.vu[idx] = u
            newV[idx] = curve.eval(u)

    @staticmethod
    def _pdiff(curve, u, target):
        d = target - u
        if curve.closed:
            d = np.mod(d + 0.5 * curve.length, curve.length) - 0.5 * curve.length
        return d
