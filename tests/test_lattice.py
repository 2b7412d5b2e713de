"""The simulation lattice (`afm.builder.lattice`): the simplified skin keeps what it must, the
embedding carries displacements exactly where it should, and a build on a lattice gives full-skin
targets that meet their feature points and pass the every-frame checks."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from afm.builder.inputs import procedural_inputs
from afm.builder.lattice import (
    MIN_QUALITY,
    default_size,
    detail_weights,
    mirror_vertices,
    simplify,
    simplify_inputs,
)
from afm.builder.synthesis import synthesize
from afm.topology import edges


@pytest.fixture(scope="module")
def head():
    return procedural_inputs(3000)


@pytest.fixture(scope="module")
def lattice(head):
    return simplify_inputs(head, 900)


def quality(x: np.ndarray, t: np.ndarray) -> np.ndarray:
    a, b, c = x[t[:, 0]], x[t[:, 1]], x[t[:, 2]]
    area = np.linalg.norm(np.cross(b - a, c - a), axis=1)
    squares = ((b - a) ** 2).sum(1) + ((c - b) ** 2).sum(1) + ((a - c) ** 2).sum(1)
    return 2 * np.sqrt(3) * area / squares


@pytest.mark.slow
def test_the_lattice_keeps_feature_points_and_stays_a_clean_surface(head, lattice):
    simplified, carrier = lattice
    assert carrier is not None and abs(carrier.size - 900) <= 2
    skin, small = head.skin, simplified.skin
    # every lattice vertex is a skin vertex; every feature point is one of them, in place
    assert np.array_equal(small.vertices, skin.vertices[carrier.kept])
    for name, (part, index) in head.fdps.items():
        if part == skin.name:
            lattice_index = simplified.fdps[name][1]
            assert np.array_equal(small.vertices[lattice_index], skin.vertices[index]), name
    _, counts = edges(small.triangles)
    assert counts.max() <= 2  # manifold: an edge has one triangle (a border) or two
    assert quality(small.vertices.astype(float), small.triangles).min() >= MIN_QUALITY - 1e-9
    # the symmetric head gives a symmetric lattice
    assert (mirror_vertices(small.vertices.astype(float)) >= 0).all()


@pytest.mark.slow
def test_no_triangle_of_the_lattice_faces_the_other_way(head, lattice):
    simplified, carrier = lattice
    small = simplified.skin
    x = small.vertices.astype(float)
    t = small.triangles
    normal = np.cross(x[t[:, 1]] - x[t[:, 0]], x[t[:, 2]] - x[t[:, 0]])
    # the skin's own normal where the lattice triangle's centroid embeds
    full = head.skin
    fx = full.vertices.astype(float)
    centroid = x[t].mean(axis=1)
    from scipy.spatial import cKDTree

    nearest = cKDTree(fx[full.triangles].mean(axis=1)).query(centroid)[1]
    ft = full.triangles[nearest]
    skin_normal = np.cross(fx[ft[:, 1]] - fx[ft[:, 0]], fx[ft[:, 2]] - fx[ft[:, 0]])
    assert ((normal * skin_normal).sum(axis=1) > 0).mean() > 0.99


def test_simplify_locks_boundaries_with_twins_and_locked_vertices():
    """A grid with a slit whose two sides are coincident copies (a closed mouth): the copies,
    and the locked vertex, stay."""
    n = 21
    xs, ys = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n))
    x = np.column_stack([xs.ravel(), ys.ravel(), np.zeros(n * n)])
    index = np.arange(n * n).reshape(n, n)
    tris = []
    for i in range(n - 1):
        for j in range(n - 1):
            a, b, c, d = index[i, j], index[i, j + 1], index[i + 1, j], index[i + 1, j + 1]
            tris += [(a, b, d), (a, d, c)]
    tris = np.array(tris)
    # cut along the middle row from column 5 to 15: the upper triangles get copies
    row = n // 2
    slit = index[row, 5:16]
    copies = np.arange(len(x), len(x) + len(slit))
    x = np.vstack([x, x[slit]])
    remap = dict(zip(slit.tolist(), copies.tolist(), strict=True))
    centroid_y = x[tris].mean(axis=1)[:, 1]
    upper = centroid_y > x[index[row, 0], 1]
    for t in np.flatnonzero(upper):
        tris[t] = [remap.get(int(v), int(v)) for v in tris[t]]
    locked = np.zeros(len(x), bool)
    locked[index[2, 2]] = True
    result = simplify(x, tris, 120, locked)
    kept = set(result.kept.tolist())
    assert set(slit.tolist()) <= kept and set(copies.tolist()) <= kept
    assert index[2, 2] in kept
    assert len(kept) <= 160


@pytest.mark.slow
def test_the_embedding_is_exact_at_the_lattice_and_carries_rigid_motion(head, lattice):
    _, carrier = lattice
    full = head.skin.vertices.astype(float)
    rest = carrier.rest
    rng = np.random.default_rng(0)
    field = rng.normal(size=rest.shape)
    carried = carrier.embedding.carry(rest, field)
    assert np.allclose(carried[carrier.kept], field, atol=1e-9)
    shift = np.tile([0.3, -1.2, 2.0], (len(rest), 1))
    assert np.allclose(carrier.embedding.carry(rest, shift), shift[0], atol=1e-9)
    # a small rotation about the head's centre: the normal offsets turn with it
    angle = 0.02
    turn = np.array(
        [[1, 0, 0], [0, np.cos(angle), -np.sin(angle)], [0, np.sin(angle), np.cos(angle)]]
    )
    moved = carrier.embedding.carry(rest, rest @ turn.T - rest)
    expected = full @ turn.T - full
    assert np.abs(moved - expected).max() < 0.02 * np.abs(expected).max()


@pytest.mark.slow
def test_the_embedding_does_not_jump_across_the_mouth(head, lattice):
    """Each lip's vertices follow their own lip: a field moving only the lower lip's lattice
    vertices leaves the upper lip's skin where it was."""
    simplified, carrier = lattice
    skin = head.skin
    y = skin.vertices[:, 1]
    upper_lip = skin.vertices[head.fdps["2.2"][1]]
    lower_lip = skin.vertices[head.fdps["2.3"][1]]
    split = 0.5 * (upper_lip[1] + lower_lip[1])
    near_mouth = np.linalg.norm(skin.vertices - 0.5 * (upper_lip + lower_lip), axis=1) < 12
    rest = carrier.rest
    lattice_y = rest[:, 1]
    lattice_near = np.linalg.norm(rest - 0.5 * (upper_lip + lower_lip), axis=1) < 20
    field = np.zeros_like(rest)
    field[lattice_near & (lattice_y < split), 1] = -3.0  # the lower lip drops
    carried = carrier.embedding.carry(rest, field)
    upper = near_mouth & (y > split + 0.5) & (skin.vertices[:, 2] > upper_lip[2] - 4)
    assert upper.any()
    assert np.abs(carried[upper]).max() < 0.5


@pytest.mark.slow
def test_default_size_follows_the_head_not_its_vertex_count():
    small, big = procedural_inputs(2000), procedural_inputs(8000)
    a = default_size(small.skin, small.fapu.MW0)
    b = default_size(big.skin, big.fapu.MW0)
    assert abs(a - b) <= 0.02 * a
    assert 800 <= a <= 2000
    # a skin not much bigger than its lattice is simulated as it is
    assert simplify_inputs(small, 1800)[1] is None
    assert simplify_inputs(small, 0)[1] is None


def test_detail_weights_are_highest_at_the_lips(head):
    x = head.skin.vertices.astype(float)
    w = detail_weights(x, head.points, head.fapu.MW0)
    lip = head.fdps["2.2"][1]
    crown = int(np.argmax(x[:, 1]))
    assert w[lip] > 10 * w[crown]


@pytest.mark.slow
def test_a_build_on_a_lattice_meets_its_feature_points_on_the_full_skin():
    """Keys built on a lattice of 700 and carried to a 2,500-vertex skin: each key moves its
    feature point as the report says, and every target passes the checks on the full skin."""
    from player import check_targets

    inputs = procedural_inputs(2500)
    model, report = synthesize(inputs, faps=[3, 5, 31], high_level=False, lattice=700, jobs=1)
    assert report.lattice == 700 and len(model.skin) == len(inputs.skin)
    assert any("lattice of 700" in note for note in report.notes)
    built = [k for k in report.keys if k.supported]
    assert {k.fap for k in built} == {3, 5, 31}
    for entry in built:
        key = next(k for k in model.fap_targets[entry.fap] if k.reference == entry.reference)
        point = inputs.fdps[{3: "2.1", 5: "2.3", 31: "4.1"}[entry.fap]][1]
        moved = key.displacements["skin"].dense(len(inputs.skin))[point]
        assert np.allclose(moved, entry.achieved, atol=1e-3 * inputs.fapu.MW0)
    names, checks = check_targets(model)
    failing = np.flatnonzero(checks.failing())
    assert not len(failing), [(names[i], checks.reasons(i)) for i in failing]


@pytest.mark.slow
def test_a_subset_carries_as_the_whole_skin_does(head, lattice):
    """The build checks the teeth against the skin near the mouth only: its evening out, done
    over the subset and a few rings around it, gives what the whole skin's does."""
    _, carrier = lattice
    rest = carrier.rest
    rng = np.random.default_rng(1)
    field = 0.5 * rng.normal(size=rest.shape) + (rest - rest.mean(axis=0)) @ np.diag([0.05, 0.1, 0])
    whole = carrier.embedding.carry(rest, field)
    near = np.flatnonzero(np.abs(head.skin.vertices[:, 1] - head.points["2.3"][1]) < 15)
    part = carrier.embedding.subset(near).carry(rest, field)
    unsmoothed = replace(carrier.embedding, smoothing=None).carry(rest, field)
    correction = np.abs(whole - unsmoothed)[near].max()
    assert correction > 0.05
    assert np.abs(part - whole[near]).max() < 0.02 * correction


@pytest.mark.slow
def test_the_evening_out_keeps_small_triangles_from_turning_over():
    """On the MakeHuman head, the upper lid's key carried triangle by triangle turns a small
    triangle at the inner corner of the eye by over 60 degrees (simulated at full resolution,
    23: `bench/bench_build.py --only carry`). The lattice's own values of that key, carried with
    the evening out, stay within 35 degrees everywhere."""
    import afm
    from afm.builder.inputs import load_inputs

    root = Path(__file__).parent.parent / "samples" / "makehuman"
    inputs = load_inputs(root / "head.obj", root / "head.fdp")
    _, carrier = simplify_inputs(inputs)
    model = afm.load(root / "face.afm")
    key = max(model.fap_targets[20], key=lambda k: k.reference)  # the lid closed
    skin = inputs.skin
    full = skin.vertices.astype(np.float64)
    on_lattice = key.displacements["skin"].dense(len(full))[carrier.kept]

    def worst_turn(embedding) -> float:
        moved = full + embedding.carry(carrier.rest, on_lattice)
        return float(turns(full, moved, skin.triangles).max())

    assert worst_turn(replace(carrier.embedding, smoothing=None)) > 60
    assert worst_turn(carrier.embedding) < 35


def turns(before: np.ndarray, after: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """(T,) degrees each triangle's normal turns."""

    def normals(x):
        n = np.cross(
            x[triangles[:, 1]] - x[triangles[:, 0]], x[triangles[:, 2]] - x[triangles[:, 0]]
        )
        return n / np.linalg.norm(n, axis=1, keepdims=True)

    cosine = np.clip((normals(before) * normals(after)).sum(axis=1), -1, 1)
    return np.degrees(np.arccos(cosine))


def test_the_evening_out_keeps_held_vertices_and_pieces_without_any():
    from afm.builder.lattice import Smoothing

    points = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [5, 5, 0], [6, 5, 0], [5, 6, 0]])
    triangles = np.array([[0, 1, 2], [1, 3, 2], [4, 5, 6]])
    still = np.tile(np.eye(3), (7, 1, 1))
    carried = np.zeros((7, 3))
    carried[4:] = 2.0  # a loose piece (an eyelash, a tooth left in the skin) with no lattice vertex
    carried[3] = 1.0
    every = Smoothing.build(points, triangles, np.arange(7), 0.5)
    assert np.array_equal(every.apply(carried, still), carried)
    first = Smoothing.build(points, triangles, np.array([0, 1, 2]), 0.5)
    even = first.apply(carried, still)
    assert np.allclose(even[4:], 2.0)  # nothing pulls it elsewhere
    assert np.array_equal(even[:3], carried[:3])  # the lattice's own stay exact
    assert 0.0 < even[3, 0] < 1.0  # drawn towards its held neighbours
