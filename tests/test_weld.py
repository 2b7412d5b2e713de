"""Welding: the same welds as listing every close pair, on real and generated meshes, and
bounded time and memory on clumps of coincident vertices."""

import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

import afm
from afm.topology import components, weld

SAMPLES = Path(__file__).resolve().parents[1] / "samples"


def welded_by_all_pairs(vertices, tolerance, sides=None) -> np.ndarray:
    """The welds as the first weld found them: every pair within the tolerance, chained.

    Returns each vertex's representative (the first vertex of its group in file order)."""
    pairs = cKDTree(vertices).query_pairs(tolerance, output_type="ndarray")
    if sides is not None and len(pairs):
        a, b = sides[pairs[:, 0]], sides[pairs[:, 1]]
        pairs = pairs[(a == 0) | (b == 0) | (a == b)]
    triangles = np.column_stack([pairs, pairs[:, :1]]) if len(pairs) else None
    labels = components(len(vertices), triangles)
    first = np.full(labels.max() + 1, len(vertices))
    np.minimum.at(first, labels, np.arange(len(vertices)))
    return first[labels]


def representatives(vertices, tolerance, sides=None) -> np.ndarray:
    welded = weld(vertices, np.zeros((0, 3), np.int64), tolerance, sides)
    return welded.first[welded.representative]


def default_tolerance(vertices) -> float:
    return 1e-6 * float(np.linalg.norm(np.ptp(np.asarray(vertices, np.float64), axis=0)))


def assert_same_welds(vertices, tolerance, sides=None):
    vertices = np.asarray(vertices, np.float64)
    expected = welded_by_all_pairs(vertices, tolerance, sides)
    assert np.array_equal(representatives(vertices, tolerance, sides), expected)


def sample_parts():
    yield from afm.read_mesh(SAMPLES / "head.obj").parts.values()
    yield from afm.load(SAMPLES / "face.afm").parts.values()


@pytest.mark.parametrize("with_sides", [False, True])
def test_the_samples_weld_as_before(with_sides):
    rng = np.random.default_rng(0)
    for part in sample_parts():
        sides = rng.integers(0, 3, len(part)) if with_sides else None
        assert_same_welds(part.vertices, default_tolerance(part.vertices), sides)
        # a coarser tolerance, so that there are welds to agree on
        assert_same_welds(part.vertices, 300 * default_tolerance(part.vertices), sides)


@pytest.mark.slow
def test_generated_heads_weld_as_before():
    from afm.head import generate_head

    for part in generate_head(6000).parts.values():
        for scale in (1, 1000):
            assert_same_welds(part.vertices, scale * default_tolerance(part.vertices))


@pytest.mark.parametrize("seed", range(12))
def test_seams_jitter_and_clumps_weld_as_before(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(20, 1500))
    base = rng.normal(size=(n, 3))
    tolerance = float(rng.choice([1e-3, 0.05, 0.2]))
    copies = rng.integers(0, n, int(rng.integers(0, 2 * n)))
    jitter = rng.normal(size=(len(copies), 3)) * tolerance * rng.choice([0, 0.3, 1, 2])
    clumps = [
        centre + rng.uniform(-1, 1, (int(rng.integers(1, 200)), 3)) * tolerance * spread
        for centre, spread in zip(
            rng.normal(size=(4, 3)), rng.choice([0.01, 0.3, 0.6, 1.5], 4), strict=True
        )
    ]
    vertices = np.concatenate([base, base[copies] + jitter, *clumps])
    vertices = vertices[rng.permutation(len(vertices))]
    sides = rng.integers(0, 3, len(vertices)) if seed % 2 else None
    assert_same_welds(vertices, tolerance, sides)


@pytest.mark.parametrize("spacing", [1.0, 0.577, 0.5, 0.3])
def test_lattices_at_the_tolerance_weld_as_before(spacing):
    # points exactly one tolerance apart weld (at most, not less than)
    grid = np.stack(np.meshgrid(*[np.arange(10) * spacing] * 3), -1).reshape(-1, 3)
    assert_same_welds(grid, 1.0)


def test_a_zero_tolerance_welds_exact_copies_only():
    rng = np.random.default_rng(1)
    vertices = np.repeat(rng.normal(size=(40, 3)), 12, axis=0)
    vertices[::7] += 1e-12
    assert_same_welds(vertices, 0.0)
    distinct = len(np.unique(vertices, axis=0))
    assert len(weld(vertices, np.zeros((0, 3), int), 0.0).vertices) == distinct > 40


def test_copies_on_two_sides_of_a_slit_stay_apart():
    vertices = np.zeros((6, 3))
    sides = np.array([1, 1, 2, 2, 1, 2])
    welded = weld(vertices, np.zeros((0, 3), int), 1e-6, sides)
    assert welded.representative.tolist() == [0, 0, 1, 1, 0, 1]
    sides[5] = 0  # a vertex on neither side joins them
    assert weld(vertices, np.zeros((0, 3), int), 1e-6, sides).merged == 5


def test_a_hundred_thousand_coincident_vertices_weld_in_bounded_memory():
    # Listing all pairs of them would be 5e9 pairs (80 GB); a clump costs what its points do.
    n = 100_000
    vertices = np.full((n, 3), 7.0)
    vertices[n // 2 :] += np.random.default_rng(2).uniform(0, 1e-9, (n - n // 2, 3))
    triangles = np.arange(n - n % 3).reshape(-1, 3)
    weld(vertices[:10], triangles[:3])  # the imports, outside the measurement
    tracemalloc.start()
    try:
        welded = weld(vertices, triangles, tolerance=1e-6)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert len(welded.vertices) == 1 and welded.merged == n - 1
    assert peak < 40 * n * 8  # a few arrays of n numbers


def test_non_finite_vertices_cannot_be_welded():
    with pytest.raises(ValueError, match="finite"):
        weld(np.array([[0.0, 0.0, np.nan], [1.0, 0.0, 0.0]]), np.zeros((0, 3), int))
