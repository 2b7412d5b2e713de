"""Acceptance tests of the procedural head (afm.head).

Every geometric claim is checked on the generated arrays: manifoldness and boundary loops by edge
counting, orientation by edge directions and the capped signed volume, self-intersections by exact
segment/triangle tests over bounding-sphere candidate pairs (afm.head.checks), symmetry vertex by vertex.
"""

from __future__ import annotations

import csv
import subprocess
import sys

import numpy as np
import pytest
from conftest import SHARED

import afm
from afm.head import Head, generate_head
from afm.head import checks as ck
from afm.head import fdps as fdp_table
from afm.raycast import ray_triangle

# The 10,000-vertex head takes seconds to make: only the full run checks it.
RESOLUTIONS = [500, 2000, pytest.param(10000, marks=pytest.mark.slow)]
PARTS = ["skin", "eye_l", "eye_r", "teeth_upper", "teeth_lower", "tongue"]
FDPS_TSV = SHARED / "mpeg4" / "fdps.tsv"


@pytest.fixture(scope="module", params=RESOLUTIONS, ids=lambda n: f"v{n}")
def head(request) -> Head:
    return generate_head(vertices=request.param)


@pytest.fixture(scope="module")
def head2000() -> Head:
    return generate_head(vertices=2000)


def _skin(head):
    s = head.parts["skin"]
    return s.vertices.astype(np.float64), s.triangles


# ------------------------------------------------------------------------------------------- interface


def test_interface(head: Head):
    assert sorted(head.parts) == sorted(PARTS)
    for name, part in head.parts.items():
        assert isinstance(part, afm.Part)
        assert part.name == part.role == name
        assert part.vertices.dtype == np.float32 and part.vertices.shape[1] == 3
        assert part.triangles.dtype == np.int32 and part.triangles.shape[1] == 3
        assert part.colors is not None and part.colors.dtype == np.uint8
        assert part.colors.shape == part.vertices.shape
        assert part.triangles.min() >= 0 and part.triangles.max() < len(part.vertices)
        assert np.isfinite(part.vertices).all()


def test_vertex_count_within_10_percent(head: Head):
    requested = {500: 500, 2000: 2000, 10000: 10000}
    n = len(head.parts["skin"].vertices)
    target = min(requested, key=lambda k: abs(k - n))
    assert abs(n - target) <= 0.1 * target
    assert abs(n - target) <= 1  # in fact exact up to the mirror's parity


@pytest.mark.slow
def test_deterministic():
    a, b = generate_head(1500), generate_head(1500)
    assert a.fdps == b.fdps
    for k in PARTS:
        assert np.array_equal(a.parts[k].vertices, b.parts[k].vertices)
        assert np.array_equal(a.parts[k].triangles, b.parts[k].triangles)
        assert np.array_equal(a.parts[k].colors, b.parts[k].colors)


def test_rejects_out_of_range():
    with pytest.raises(ValueError):
        generate_head(100)


# ------------------------------------------------------------------------------------------- topology


def test_skin_edge_manifold_one_boundary_loop(head: Head):
    V, F = _skin(head)
    rep = ck.edge_report(F)
    assert rep["non_manifold"] == 0
    loops = ck.boundary_loops(F)
    assert len(loops) == 1, "the skin must be open only at the neck"
    # every boundary edge belongs to that loop, and the loop is the neck cut (lowest part of the skin)
    assert rep["boundary"] == len(loops[0])
    assert V[loops[0], 1].max() < V[:, 1].min() + 1.0
    assert len(ck.nonmanifold_vertices(F)) == 0


def test_skin_single_component(head: Head):
    V, F = _skin(head)
    assert ck.components(F, len(V)) == 1
    assert len(np.unique(F)) == len(V)  # no unused vertices


def test_skin_consistently_oriented_outward(head: Head):
    V, F = _skin(head)
    assert ck.edge_report(F)["duplicate_directed"] == 0  # each interior edge used once each way
    assert ck.signed_volume(V, F) > 3.0e6  # mm^3, capped at the neck: a head-sized, outward surface
    # outward at a few known places: nose tip forward, top of the skull up
    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    for name, axis in (("9.3", 2), ("11.4", 1)):
        i = head.fdps[name][1]
        around = np.any(i == F, axis=1)
        n = fn[around].sum(axis=0)
        assert n[axis] / np.linalg.norm(n) > 0.7, name


def test_parts_closed_and_oriented(head: Head):
    for k in PARTS[1:]:
        p = head.parts[k]
        rep = ck.edge_report(p.triangles)
        assert (
            rep["boundary"] == 0 and rep["non_manifold"] == 0 and rep["duplicate_directed"] == 0
        ), k
        assert ck.components(p.triangles, len(p.vertices)) == 1, k
        assert ck.signed_volume(p.vertices.astype(float), p.triangles, cap_loops=False) > 0, k


# ------------------------------------------------------------------------------------------- geometry


def test_no_self_intersections(head: Head):
    V, F = _skin(head)
    assert len(ck.self_intersections(V, F)) == 0
    for k in PARTS[1:]:
        p = head.parts[k]
        assert len(ck.self_intersections(p.vertices, p.triangles)) == 0, k


def test_parts_do_not_intersect_skin_or_each_other(head: Head):
    V, F = _skin(head)
    for k in PARTS[1:]:
        p = head.parts[k]
        assert len(ck.intersections_between(V, F, p.vertices, p.triangles)) == 0, k
    pairs = [("teeth_upper", "teeth_lower"), ("teeth_lower", "tongue"), ("teeth_upper", "tongue")]
    for a, b in pairs:
        pa, pb = head.parts[a], head.parts[b]
        assert (
            len(ck.intersections_between(pa.vertices, pa.triangles, pb.vertices, pb.triangles)) == 0
        )


def _ray_hits(V, F, origin, direction):
    """Number of skin triangles crossed by the ray."""
    ok, u, v, t = ray_triangle(origin, direction, V[F[:, 0]], V[F[:, 1]], V[F[:, 2]])
    return int(np.sum(ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)))


def test_inner_parts_are_enclosed(head: Head):
    """Eyeballs, teeth and tongue are inside closed pockets of the skin: every ray from their centre
    meets the skin (the only way out is through the lid or lip gap, which is slit-thin)."""
    V, F = _skin(head)
    dirs = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, -1]], dtype=float)
    for k in PARTS[1:]:
        c = head.parts[k].vertices.astype(float).mean(axis=0)
        for d in dirs:
            assert _ray_hits(V, F, c, d) >= 1, (k, d)
        # ... and they sit in air pockets, outside the body solid: an even number of crossings backwards
        # (into the pocket wall, out through the back of the head).
        assert _ray_hits(V, F, c, np.array([0.0, 0.0, -1.0])) % 2 == 0, k


def test_mouth_and_lids_are_real_openings(head: Head):
    """The lip edges (2.2 / 2.3) and the lid margins (3.1 / 3.3) are distinct vertices with a gap."""
    p = head.fdp_position
    assert head.fdps["2.2"] != head.fdps["2.3"]
    gap = p("2.2")[1] - p("2.3")[1]
    assert 0.5 < gap < 3.0
    V, F = _skin(head)
    e = {tuple(sorted(x)) for x in np.vstack([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]).tolist()}
    for a, b in (("2.2", "2.3"), ("3.1", "3.3"), ("3.2", "3.4"), ("2.6", "2.8")):
        ia, ib = head.fdps[a][1], head.fdps[b][1]
        assert (min(ia, ib), max(ia, ib)) not in e, f"{a}-{b} must not be joined across the opening"
    assert p("3.1")[1] - p("3.3")[1] > 8.0


def test_mirror_symmetric_vertex_for_vertex(head: Head):
    V, F = _skin(head)
    m = head.skin_mirror
    assert np.array_equal(m[m], np.arange(len(V)))
    assert np.allclose(V[m] * [-1.0, 1.0, 1.0], V, atol=1e-4)
    mirrored = {tuple(sorted(t)) for t in m[F].tolist()}
    assert mirrored == {tuple(sorted(t)) for t in F.tolist()}
    on_mid = m == np.arange(len(V))
    assert np.all(np.abs(V[on_mid, 0]) < 1e-6)


def test_triangle_quality(head: Head):
    V, F = _skin(head)
    q = ck.quality_report(V, F)
    print(f"\n{len(V)} vertices: {q}")
    assert q["min_angle"] > 12.0
    assert q["min_angle_p1"] > 17.0
    assert q["mean_min_angle"] > 42.0
    assert q["max_aspect"] < 6.0


def test_head_proportions(head: Head):
    V, _ = _skin(head)
    above_neck = V[V[:, 1] > head.fdp_position("2.1")[1] - 1.0]
    breadth = above_neck[:, 0].max() - above_neck[:, 0].min()
    height = head.fdp_position("11.4")[1] - head.fdp_position("2.1")[1]
    length = V[:, 2].max() - V[:, 2].min()
    assert 135.0 < breadth < 175.0, breadth  # includes the ears
    assert 215.0 < height < 245.0, height
    assert 175.0 < length < 230.0, length  # nose tip to the back of the head


# ------------------------------------------------------------------------------------------- feature points


def test_all_84_fdps_present(head: Head):
    assert set(head.fdps) == set(fdp_table.ALL_FDPS)
    assert len(head.fdps) == 84
    for name, (part, i) in head.fdps.items():
        assert part in head.parts, name
        assert 0 <= i < len(head.parts[part].vertices), name


def test_fdp_parts(head: Head):
    f = head.fdps
    assert f["3.5"][0] == "eye_l" and f["3.6"][0] == "eye_r"
    assert {f[k][0] for k in ("6.1", "6.2", "6.3", "6.4")} == {"tongue"}
    assert f["9.8"][0] == f["9.9"][0] == f["9.10"][0] == "teeth_upper"
    assert f["9.11"][0] == "teeth_lower"
    others = set(fdp_table.ALL_FDPS) - {
        "3.5",
        "3.6",
        "6.1",
        "6.2",
        "6.3",
        "6.4",
        "9.8",
        "9.9",
        "9.10",
        "9.11",
    }
    assert {f[k][0] for k in others} == {"skin"}


def test_fdp_sides(head: Head):
    for name in fdp_table.ALL_FDPS:
        x = head.fdp_position(name)[0]
        s = fdp_table.side(name)
        if s > 0:
            assert x > 1.0, (name, x)
        elif s < 0:
            assert x < -1.0, (name, x)
        else:
            assert abs(x) <= 1e-3, (name, x)
    # left and right partners are mirror images
    for left, right in fdp_table.MIRROR.items():
        assert np.allclose(
            head.fdp_position(left) * [-1, 1, 1], head.fdp_position(right), atol=1e-4
        )


@pytest.mark.skipif(not FDPS_TSV.exists(), reason="shared MPEG-4 tables not available")
def test_fdp_table_matches_shared_tsv():
    with FDPS_TSV.open() as fh:
        rows = list(csv.DictReader(fh, delimiter="\t"))
    assert [r["feature_point"] for r in rows] == fdp_table.ALL_FDPS
    for r in rows:
        d = r["description"].lower()
        s = fdp_table.side(r["feature_point"])
        if " left" in f" {d}" and "right" not in d:
            assert s == 1, r["feature_point"]
        if " right" in f" {d}" and "left" not in d:
            assert s == -1, r["feature_point"]


def test_fdp_geometry(head: Head):
    p = head.fdp_position
    # pupils: centre of the eyeball's front, on its gaze axis (+z)
    for fdp, eye in (("3.5", "eye_l"), ("3.6", "eye_r")):
        V = head.parts[eye].vertices.astype(float)
        c = V.mean(axis=0)
        assert np.allclose(p(fdp) - c, [0.0, 0.0, np.linalg.norm(p(fdp) - c)], atol=1e-3)
    # vertical order of the face
    assert p("11.4")[1] > p("11.1")[1] > p("4.3")[1] > p("3.1")[1] > p("3.5")[1] > p("3.3")[1]
    assert p("3.3")[1] > p("9.3")[1] > p("9.15")[1] > p("8.1")[1] > p("2.2")[1] > p("2.3")[1]
    assert p("2.3")[1] > p("8.2")[1] > p("2.10")[1] > p("2.1")[1]
    # nose tip is the most forward skin point on the midline; the back of the skull the most backward
    V, _ = _skin(head)
    assert p("9.3")[2] >= V[:, 2].max() - 2.0
    assert p("11.6")[2] <= V[np.abs(V[:, 0]) < 5, 2].min() + 2.0
    # lip corners: outer lateral of inner, teeth behind the lips, tongue behind the teeth
    assert p("8.3")[0] > p("2.4")[0]
    assert p("9.10")[2] < p("2.2")[2] - 5.0 and p("6.1")[2] < p("9.11")[2]
    # ears at the sides, top above bottom
    assert p("10.1")[0] > 55.0 and p("10.1")[1] > p("10.5")[1] + 40.0


def test_fapu_human_ranges(head: Head):
    f = afm.measure_fapu(head.fdp_positions()).as_dict()
    assert 10.0 <= f["IRISD0"] <= 12.0
    assert 58.0 <= f["ES0"] <= 68.0
    assert 30.0 <= f["ENS0"] <= 40.0
    assert 20.0 <= f["MNS0"] <= 30.0
    assert 45.0 <= f["MW0"] <= 55.0


# ------------------------------------------------------------------------------------------- misc


def test_eye_colours(head2000: Head):
    eye = head2000.parts["eye_l"]
    i = head2000.fdps["3.5"][1]
    assert eye.colors[i].max() < 40  # black pupil at the gaze axis
    V = eye.vertices.astype(float)
    c = V.mean(axis=0)
    back = np.argmin(V[:, 2])
    assert eye.colors[back].min() > 200  # white sclera behind
    ang = np.degrees(np.arccos(np.clip((V - c)[:, 2] / np.linalg.norm(V - c, axis=1), -1, 1)))
    iris = (ang > 12) & (ang < 25)
    assert iris.any() and np.all(eye.colors[iris, 2] > eye.colors[iris, 0])  # coloured (blue) iris


def test_import_is_light():
    code = "import sys, afm.head; bad = [m for m in ('pyvista', 'vtk', 'vtkmodules') if m in sys.modules]; print(bad)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.slow
def test_50k():
    h = generate_head(50000)
    V, F = h.parts["skin"].vertices.astype(float), h.parts["skin"].triangles
    assert abs(len(V) - 50000) <= 1
    assert len(ck.boundary_loops(F)) == 1 and ck.edge_report(F)["non_manifold"] == 0
    assert len(ck.self_intersections(V, F)) == 0
    q = ck.quality_report(V, F)
    assert q["min_angle"] > 12.0 and q["max_aspect"] < 6.0
