"""The whole build, TB and TAFM, beside the paper's Table 4.

    python bench/bench_build.py [--vertices 500 900 2200]

Builds an AFM of the project's head at about 500, 900 and 2,200 skin vertices (the paper's kevin
498 v, joakim 909 v and beta 2197 v) and prints TB (the anatomical model) and TAFM (every target)
beside the paper's figures (AthlonXP 2.14 GHz), with the ratios, how many keys were built, and
the work: the nonlinear solves and their Newton steps (the same on any machine, unlike times).
The targets are built by as many worker processes as there are CPUs (up to 4; ``--jobs``), and
the smallest head once more by one process, the workers' baseline in the same run. Last, each
build's keys are solved once each from their final configurations (one process): what TAFM would
be if a fit needed no more than one solve a key, the paper's way.
"""

from __future__ import annotations

import argparse
import time

from _common import print_table

from afm.builder.inputs import BuildInputs
from afm.builder.synthesis import Synthesizer, synthesize
from afm.builder.workers import default_jobs
from afm.fapu import measure_fapu
from afm.head import generate_head
from afm.model import Part

PAPER = {
    500: ("kevin", 498, 1.200, 13.314),
    900: ("joakim", 909, 2.344, 32.376),
    2200: ("beta", 2197, 6.250, 40.250),
}


def head_inputs(vertices: int) -> BuildInputs:
    head = generate_head(vertices=vertices)
    parts = {
        n: Part(n, p.vertices, p.triangles, role=n, colors=p.colors) for n, p in head.parts.items()
    }
    points = {n: parts[p].vertices[i].astype(float) for n, (p, i) in head.fdps.items()}
    return BuildInputs(parts, dict(head.fdps), measure_fapu(points), f"head {vertices}", "bench")


def one_solve_a_key(inputs: BuildInputs, report) -> tuple[float, int]:
    """Seconds and Newton steps to solve every built key once, in one process, from rest, with
    its muscles and jaw as the build found them (known beforehand, the paper's way: one solve a
    FAP): the floor of any fit with this solver. The report leaves the fits' guide forces out,
    so these solves do without them; the preparation shared by all targets (linearised
    responses, dynamic sets) is not timed."""
    synth = Synthesizer(inputs.anatomy())
    synth.prepare()
    seconds, steps = 0.0, 0
    for key in report.keys:
        if key.supported:
            synth.anatomy.forget_systems()
            start = time.perf_counter()
            synth.solve(key.muscles, key.jaw)
            seconds += time.perf_counter() - start
            steps += synth.anatomy.last_stats.steps
    return seconds, steps


def measure(vertices: int, jobs: int, label: str = "", floor: bool = True) -> tuple:
    inputs = head_inputs(vertices)
    model, report = synthesize(inputs, jobs=jobs)
    name, paper_vertices, paper_tb, paper_tafm = PAPER.get(
        vertices, ("-", 0, float("nan"), float("nan"))
    )
    keys = sum(k.supported for k in report.keys)
    equilibria, newton_steps = report.work()
    floor_text = "-"
    if floor:
        floor_seconds, floor_steps = one_solve_a_key(inputs, report)
        floor_text = f"{floor_seconds:.1f} ({paper_tafm / floor_seconds:.1f}x, {floor_steps} steps)"
    return (
        f"{len(inputs.skin)} v ({name} {paper_vertices} v){label}",
        f"{report.tb:.2f}",
        f"{paper_tb:.2f}",
        f"{paper_tb / report.tb:.1f}x",
        f"{report.tafm:.1f}",
        f"{paper_tafm:.1f}",
        f"{paper_tafm / report.tafm:.2f}x",
        f"{keys} keys, {len(model.fap_targets)} FAPs + 20",
        f"{equilibria} / {newton_steps}",
        floor_text,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vertices", type=int, nargs="*", default=[500, 900, 2200])
    parser.add_argument(
        "--jobs",
        type=int,
        default=default_jobs(),
        help="worker processes (default: the CPUs, up to 4)",
    )
    args = parser.parse_args()
    rows = []
    # A first anatomy warms up imports and caches, so that TB measures the work, not the start-up.
    head_inputs(min(args.vertices)).anatomy()
    for vertices in args.vertices:
        rows.append(measure(vertices, args.jobs))
    if args.jobs > 1:
        # The same-run baseline of the workers: the smallest head built by one process.
        rows.append(measure(min(args.vertices), 1, " (1 process)", floor=False))
    print_table(
        f"afm build ({args.jobs} worker processes): TB and TAFM beside the paper's Table 4",
        (
            "mesh",
            "TB s",
            "paper TB",
            "TB x",
            "TAFM s",
            "paper TAFM",
            "TAFM x",
            "targets",
            "solves / steps",
            "keys solved once s",
        ),
        rows,
    )
    print("  target: at least 10x faster than the paper at the same vertex counts")
    print(
        "  keys solved once: every key's muscles and jaw (as the build found them) solved once"
        " from rest by one process, the floor of any fit with this solver"
    )


if __name__ == "__main__":
    main()
