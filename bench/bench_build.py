"""The build's speed at any resolution, and what the lattice costs in accuracy.

    python bench/bench_build.py [--only sample|scale|accuracy|carry|paper] [--jobs N]
                                [--lattice N]

- sample: `afm build` of samples/head.obj (2,000 skin vertices, keys up each FAP's range) as the
  command runs it, on its lattice; target at most 60 s.
- scale: the procedural head at 4,000 and at 60,000 skin vertices, each built on its lattice
  (the same size for both: it follows the head's area in MW0, not its vertex count); target: the
  big one in at most 1.5x the small one's time, no process over 3 GB.
- accuracy: the procedural head at 17,000 vertices: a few keys built on the lattice and carried,
  against the same keys simulated on the full skin (`--lattice 0`); target: they differ by at
  most 5% of the key's largest displacement.
- carry: the carrying alone, on the MakeHuman head (samples/makehuman, 4,326 vertices): keys
  simulated on the full skin, sampled at the lattice's vertices and carried back, triangle by
  triangle and evened out (`lattice.Smoothing`): how far each is from the full simulation, the
  most any triangle turns (cos; the full simulation's beside it), and the time a carry takes.
- paper: per equilibrium, one solve of a key from rest (the paper's way: the muscles and jaw
  known beforehand, here the sample build's) at 500, 900 and 2,200 lattice vertices, beside the
  paper's Table 4 TAFM divided by its 88 targets (68 FAPs, 14 visemes, 6 expressions; AthlonXP
  2.14 GHz).

``--lattice N`` builds the sample and scale heads on lattices of N vertices instead of their
default size. Times vary by 1.6x on these machines: the work (equilibria, Newton steps) is printed beside
them, and every ratio is of two builds in the same run.
"""

from __future__ import annotations

import argparse
import json
import resource
import time
from pathlib import Path

import numpy as np
from _common import print_table

from afm.builder.inputs import BuildInputs, load_inputs, procedural_inputs
from afm.builder.synthesis import Synthesizer, synthesize
from afm.builder.workers import default_jobs

ROOT = Path(__file__).resolve().parents[1]
PAPER = {  # vertices: (name, paper vertices, TB s, TAFM s)
    500: ("kevin", 498, 1.200, 13.314),
    900: ("joakim", 909, 2.344, 32.376),
    2200: ("beta", 2197, 6.250, 40.250),
}
PAPER_TARGETS = 88
ACCURACY_KEYS = (3, 5, 12, 31)  # open_jaw, raise_b_midlip, raise_l_cornerlip, raise_l_i_eyebrow
# open_jaw, raise_l_cornerlip, close_t_r_eyelid, raise_r_i_eyebrow, stretch_r_cornerlip_o
CARRY_KEYS = (3, 12, 20, 32, 54)


def peak_memory_mb() -> tuple[float, float]:
    """(this process, its largest child) peak resident memory so far, MB (Linux: KB units)."""
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    children = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    return own, children


def timed_build(inputs: BuildInputs, jobs: int, **options):
    start = time.perf_counter()
    model, report = synthesize(inputs, jobs=jobs, **options)
    return model, report, time.perf_counter() - start


def sample(jobs: int, lattice: int | None = None) -> None:
    inputs = load_inputs(ROOT / "samples" / "head.obj", ROOT / "samples" / "head.fdp")
    _, report, seconds = timed_build(inputs, jobs, lattice=lattice)
    equilibria, steps = report.work()
    keys = sum(k.supported for k in report.keys)
    print_table(
        "the sample head, as `afm build` builds it (target: at most 60 s)",
        ("skin", "lattice", "seconds", "keys", "equilibria / Newton steps"),
        [(report.vertices, report.lattice, f"{seconds:.1f}", keys, f"{equilibria} / {steps}")],
    )


def scale(jobs: int, lattice: int | None = None) -> None:
    rows, times = [], {}
    for vertices in (4000, 60000):
        inputs = procedural_inputs(vertices)
        _, report, seconds = timed_build(inputs, jobs, lattice=lattice)
        times[vertices] = seconds
        own, child = peak_memory_mb()
        equilibria, steps = report.work()
        rows.append(
            (
                vertices,
                report.lattice,
                f"{seconds:.1f}",
                f"{seconds / times[4000]:.2f}",
                f"{equilibria} / {steps}",
                f"{own:.0f} / {child:.0f}",
            )
        )
    print_table(
        "the procedural head at 4,000 and 60,000 vertices (target: at most 1.5x, 3 GB a process)",
        ("skin", "lattice", "seconds", "vs 4,000", "equilibria / steps", "peak MB main / worker"),
        rows,
    )


def accuracy(jobs: int, lattice: int | None = None) -> None:
    inputs = procedural_inputs(17000)
    options = {"faps": list(ACCURACY_KEYS), "high_level": False}
    lattice_model, lattice_report, lattice_seconds = timed_build(
        inputs, jobs, lattice=lattice, **options
    )
    full_model, full_report, full_seconds = timed_build(inputs, jobs, lattice=0, **options)
    n = len(inputs.skin)
    rows = []
    for number in ACCURACY_KEYS:
        carried = {k.reference: k for k in lattice_model.fap_targets.get(number, [])}
        for key in full_model.fap_targets.get(number, []):
            # keys of the same reference value, the first of each direction (the FAP's own)
            match = carried.get(key.reference)
            if match is None:
                continue
            full = key.displacements["skin"].dense(n)
            ours = match.displacements["skin"].dense(n)
            largest = np.linalg.norm(full, axis=1).max()
            error = np.linalg.norm(ours - full, axis=1)
            rows.append(
                (
                    number,
                    f"{key.reference:g}",
                    f"{largest:.2f}",
                    f"{error.max() / largest:.1%}",
                    f"{np.percentile(error, 99) / largest:.1%}",
                )
            )
    print_table(
        f"17,000 vertices: lattice of {lattice_report.lattice} ({lattice_seconds:.0f} s) against "
        f"the full skin ({full_seconds:.0f} s); target: at most 5% of the key's largest move",
        ("FAP", "reference", "largest mm", "largest difference", "99th percentile"),
        rows,
    )


def carry(jobs: int, lattice: int | None = None) -> None:
    from dataclasses import replace

    from afm.builder.lattice import simplify_inputs

    head = ROOT / "samples" / "makehuman"
    inputs = load_inputs(head / "head.obj", head / "head.fdp")
    _, carrier = simplify_inputs(inputs, lattice)
    options = {"faps": list(CARRY_KEYS), "high_level": False}
    model, _, seconds = timed_build(inputs, jobs, lattice=0, **options)
    skin = inputs.skin
    rest = skin.vertices.astype(np.float64)
    plain = replace(carrier.embedding, smoothing=None)
    rows, times = [], {"plain": 0.0, "even": 0.0}
    for number in CARRY_KEYS:
        for key in model.fap_targets.get(number, []):
            full = key.displacements["skin"].dense(len(rest)).astype(np.float64)
            largest = np.linalg.norm(full, axis=1).max()
            row = [
                number,
                f"{key.reference:g}",
                f"{largest:.1f}",
                f"{_least_cos(rest, full, skin):.2f}",
            ]
            for name, embedding in (("plain", plain), ("even", carrier.embedding)):
                start = time.perf_counter()
                carried = embedding.carry(carrier.rest, full[carrier.kept])
                times[name] += time.perf_counter() - start
                error = np.linalg.norm(carried - full, axis=1)
                row += [
                    f"{error.max() / largest:.1%}",
                    f"{np.percentile(error, 99) / largest:.1%}",
                    f"{_least_cos(rest, carried, skin):.2f}",
                ]
            rows.append(tuple(row))
    print_table(
        f"carrying keys simulated on the full skin ({len(rest):,} vertices, {seconds:.0f} s) from "
        f"the lattice's {carrier.size:,} vertices: triangle by triangle, then evened out; "
        f"a carry takes {times['even'] / max(times['plain'], 1e-9):.1f}x as long evened out "
        f"({1e3 * times['even'] / max(len(rows), 1):.1f} ms)",
        (
            "FAP", "reference", "largest mm", "full cos",
            "plain largest", "plain p99", "plain cos", "even largest", "even p99", "even cos",
        ),
        rows,
    )  # fmt: skip


def _least_cos(rest: np.ndarray, displacement: np.ndarray, skin) -> float:
    """The least cosine between a skin triangle's normal at rest and displaced."""
    t = skin.triangles

    def normals(x):
        n = np.cross(x[t[:, 1]] - x[t[:, 0]], x[t[:, 2]] - x[t[:, 0]])
        return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)

    return float((normals(rest) * normals(rest + displacement)).sum(axis=1).min())


def paper(jobs: int, lattice: int | None = None) -> None:
    report = json.loads((ROOT / "docs" / "face-build.json").read_text())
    keys = [k for k in report["keys"] if k["supported"]]
    rows = []
    for vertices, (name, paper_vertices, _, paper_tafm) in PAPER.items():
        inputs = procedural_inputs(vertices)
        synth = Synthesizer(inputs.anatomy())
        synth.prepare()
        seconds, steps = 0.0, 0
        for key in keys:
            synth.anatomy.forget_systems()
            start = time.perf_counter()
            synth.solve(key["muscles"], key["jaw"])
            seconds += time.perf_counter() - start
            steps += synth.anatomy.last_stats.steps
        ours = seconds / len(keys)
        theirs = paper_tafm / PAPER_TARGETS
        rows.append(
            (
                f"{len(inputs.skin)} ({name} {paper_vertices})",
                f"{ours:.3f}",
                f"{theirs:.3f}",
                f"{theirs / ours:.2f}x",
                f"{steps / len(keys):.1f}",
            )
        )
    print_table(
        f"one solve of a key from rest, per equilibrium ({len(keys)} keys of the sample build)",
        ("lattice vertices", "seconds", "paper TAFM / 88", "vs paper", "Newton steps"),
        rows,
    )


SECTIONS = {
    "sample": sample,
    "scale": scale,
    "accuracy": accuracy,
    "carry": carry,
    "paper": paper,
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", choices=SECTIONS, action="append")
    parser.add_argument("--jobs", type=int, default=default_jobs(), help="worker processes")
    parser.add_argument("--lattice", type=int, help="lattice size (default: the builder's)")
    args = parser.parse_args()
    for name in args.only or SECTIONS:
        SECTIONS[name](args.jobs, args.lattice)


if __name__ == "__main__":
    main()
