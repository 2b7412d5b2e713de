"""Building the anatomical model and solving one muscle, beside the paper's Table 4.

    python bench/bench_anatomy.py

For the project's head at about 500, 900 and 2,200 vertices (the paper's kevin 498 v, joakim
909 v and beta 2197 v) it prints TB, the time to build the anatomical model, beside the paper's
figure, and the time to solve one muscle (the left zygomaticus major at half contraction, and the
jaw opened by 0.1 rad) to equilibrium over the whole lattice and over its adaptive dynamic node
set (after the dynamic set's one-off preprocessing, which is printed too), with the adaptive
solve's error against the full one (the largest difference, as a fraction of the largest move).
A third row solves over the best set any preprocessing could find at a 3% error: the nodes the
full solve itself moves by more than 3% of its largest move, the bound on the adaptive speed-up.
Each solve is the best of three from cold: the time includes building its system's sparsity
pattern and factorisations.
"""

from __future__ import annotations

import time

import numpy as np
from _common import print_table

from afm.builder import JawPose, build_anatomy
from afm.head import generate_head
from afm.model import Part

#: The error the best possible dynamic set is allowed (the tests allow the adaptive solve 4%).
ORACLE = 0.03

PAPER_TB = {500: ("kevin", 498, 1.200), 900: ("joakim", 909, 2.344), 2200: ("beta", 2197, 6.250)}


def timed(function):
    start = time.perf_counter()
    result = function()
    return result, time.perf_counter() - start


def cold_solve(anatomy, contractions, jaw, nodes) -> tuple[np.ndarray, float, object]:
    """Equilibrium over the dynamic set ``nodes``, best time of three from cold: each run builds
    its system's sparsity pattern and factorisations (the preprocessing leaves the whole
    lattice's behind, which would favour the full solve)."""
    best = float("inf")
    for _ in range(3):
        anatomy._systems.clear()
        moved, seconds = timed(lambda: anatomy._equilibrium(contractions, jaw, nodes))
        best = min(best, seconds)
    return moved, best, anatomy.last_stats


def oracle_set(anatomy, full: np.ndarray, largest: float) -> np.ndarray:
    """The smallest dynamic set that keeps the error near `ORACLE`: the columns with a node that
    the full solve itself moves by more than that fraction of its largest move. Known only after
    the full solve, so no preprocessing can do better at that accuracy: the bound on the
    adaptive speed-up."""
    soft = anatomy.soft_nodes
    moved = np.linalg.norm(full[soft] - anatomy.layers.positions[soft], axis=1)
    columns = np.unique(anatomy.layers.column_of(soft[moved > ORACLE * largest]))
    return np.sort(anatomy.layers.soft_nodes_of(columns))


def _steps(stats) -> str:
    """How the solve went: its steps, and whether it reached equilibrium."""
    return f"{stats.steps} steps" + ("" if stats.converged else " NOT CONVERGED")


def measure_warm_up() -> None:
    """Build once untimed, so that the first figure does not carry the imports (scipy, VTK)."""
    head = generate_head(vertices=500)
    parts = {n: Part(n, p.vertices, p.triangles, role=n) for n, p in head.parts.items()}
    points = {n: parts[p].vertices[i].astype(float) for n, (p, i) in head.fdps.items()}
    build_anatomy(parts["skin"], points).solve({"frontalis_major_l": 0.1})


def measure(vertices: int) -> list[tuple]:
    head = generate_head(vertices=vertices)
    parts = {n: Part(n, p.vertices, p.triangles, role=n) for n, p in head.parts.items()}
    points = {n: parts[p].vertices[i].astype(float) for n, (p, i) in head.fdps.items()}
    eyes = [parts["eye_l"], parts["eye_r"]]
    anatomy, tb = timed(lambda: build_anatomy(parts["skin"], points, eyes=eyes))
    name, paper_vertices, paper_tb = PAPER_TB[vertices]
    rows = [
        (
            f"{len(parts['skin'])} v (paper {name} {paper_vertices} v)",
            "TB: build the model",
            f"{tb:.3f}",
            f"{paper_tb:.3f}",
            f"{paper_tb / tb:.1f}x",
        )
    ]
    for label, contractions, jaw in (
        ("zygomaticus_major_l 0.5", {"zygomaticus_major_l": 0.5}, None),
        ("jaw open 0.1 rad", {}, JawPose(open=0.1)),
    ):
        jaw = jaw or JawPose()
        _, pre = timed(lambda c=contractions, j=jaw: anatomy._adaptive_set(c, j))
        full, full_time, full_stats = cold_solve(anatomy, contractions, jaw, anatomy.soft_nodes)
        rest = anatomy.layers.positions
        largest = np.linalg.norm(full - rest, axis=1).max()
        rows.append(
            (
                "",
                f"{label}: full solve",
                f"{full_time:.3f}",
                "",
                f"{len(anatomy.soft_nodes)} nodes, {_steps(full_stats)}",
            )
        )
        dynamic = anatomy._adaptive_set(contractions, jaw)
        for what, nodes in (
            (f"  adaptive (+{pre:.3f} s once)", dynamic),
            (f"  best set at {ORACLE:.0%} error", oracle_set(anatomy, full, largest)),
        ):
            moved, seconds, stats = cold_solve(anatomy, contractions, jaw, nodes)
            error = np.linalg.norm(moved - full, axis=1).max() / largest
            rows.append(
                (
                    "",
                    what,
                    f"{seconds:.3f}",
                    "",
                    f"{len(nodes)} nodes, {_steps(stats)}, {full_time / seconds:.1f}x faster, "
                    f"error {error:.1%}",
                )
            )
    return rows


def main() -> None:
    measure_warm_up()
    rows = []
    for vertices in (500, 900, 2200):
        rows += measure(vertices)
    print_table(
        "anatomical model: TB (paper Table 4, AthlonXP 2.14 GHz) and one solve, full vs adaptive",
        ("mesh", "what", "seconds", "paper s", "ratio"),
        rows,
    )
    print("  targets: TB at least 10x faster than the paper; adaptive at least 3x faster than full")


if __name__ == "__main__":
    main()
