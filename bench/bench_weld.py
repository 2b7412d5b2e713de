"""Benchmark: welding (`afm.topology.weld`) against listing every close pair, as it was done before.

Run: python bench/bench_weld.py

Baseline, measured in the same run: `cKDTree.query_pairs` over all vertices, chained into
components (the weld before issue 23), on the inputs where it is feasible. Ordinary meshes (the
sample head, a procedural head) show what the near-linear grouping costs where there are no
clumps; clumps of coincident vertices (as in a hostile 16 KB OBJ) show what it saves. Times are
the best of 3; memory is tracemalloc's peak (numpy's arrays: the trees' own memory is not
counted, which flatters the baseline).
"""

from __future__ import annotations

import sys
import tracemalloc
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import best_time, print_table  # noqa: E402

import afm  # noqa: E402
from afm.topology import components, weld  # noqa: E402

SAMPLES = Path(__file__).resolve().parents[1] / "samples"


def weld_by_all_pairs(vertices: np.ndarray, tolerance: float) -> np.ndarray:
    pairs = cKDTree(vertices).query_pairs(tolerance, output_type="ndarray")
    return components(len(vertices), np.column_stack([pairs, pairs[:, :1]]) if len(pairs) else None)


def peak_mib(function) -> float:
    tracemalloc.start()
    try:
        function()
        return tracemalloc.get_traced_memory()[1] / 2**20
    finally:
        tracemalloc.stop()


def clump(n: int, seed: int = 0) -> np.ndarray:
    """A head-sized mesh's worth of scattered vertices with ``n`` copies of one vertex."""
    rng = np.random.default_rng(seed)
    return np.concatenate([rng.normal(size=(1000, 3)) * 50, np.full((n, 3), 10.0)])


def main() -> None:
    from afm.head import generate_head

    cases = {
        "sample head skin (2,001 vertices)": afm.read_mesh(SAMPLES / "head.obj").parts["skin"],
        "procedural head skin (~20,000)": generate_head(20000).parts["skin"],
    }
    inputs = {name: part.vertices.astype(np.float64) for name, part in cases.items()}
    for n in (500, 2000, 5000):
        inputs[f"{n:,} coincident + 1,000 others"] = clump(n)
    # the baseline would list 5e9 pairs here
    too_many = "100,000 coincident + 1,000 others"
    inputs[too_many] = clump(100_000)
    no_triangles = np.zeros((0, 3), np.int64)
    weld(clump(10), no_triangles)  # imports and first calls outside the timings
    rows = []
    for name, vertices in inputs.items():
        tolerance = 1e-6 * float(np.linalg.norm(np.ptp(vertices, axis=0)))
        new_time = best_time(lambda v=vertices, t=tolerance: weld(v, no_triangles, t))
        new_peak = peak_mib(lambda v=vertices, t=tolerance: weld(v, no_triangles, t))
        if name != too_many:
            old_time = best_time(lambda v=vertices, t=tolerance: weld_by_all_pairs(v, t))
            old_peak = peak_mib(lambda v=vertices, t=tolerance: weld_by_all_pairs(v, t))
            ratio = f"{old_time / new_time:.2f}x"
            memory_ratio = f"{old_peak / new_peak:.2f}x" if old_peak > 0.05 else "-"
            old = (f"{old_time * 1e3:.1f}", f"{old_peak:.1f}")
        else:  # n^2/2 pairs of 16 bytes: not run
            pairs = len(vertices) ** 2 / 2
            ratio, memory_ratio = "-", f"(~{pairs * 16 / 2**30:.0f} GiB of pairs)"
            old = ("not run", "-")
        rows.append(
            (name, old[0], f"{new_time * 1e3:.1f}", ratio, old[1], f"{new_peak:.1f}", memory_ratio)
        )
    print_table(
        "welding: all pairs (before) vs grouping by cells (now); ratio = before / now",
        ("input", "pairs ms", "now ms", "speed-up", "pairs MiB", "now MiB", "memory ratio"),
        rows,
    )


if __name__ == "__main__":
    main()
