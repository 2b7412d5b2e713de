"""Blending speed: one frame and batches of frames, beside a bare dense numpy product.

    python bench/bench_blend.py

For skins of 2,000, 10,000 and 50,000 vertices with 88 morph targets each touching about 20% of
the vertices (66 low-level FAPs, 14 visemes, 6 expressions + 2 extra keys), it prints the time of
one frame through `Rig.positions` (weights from FAP values, the product, rigid parts, head rotation)
and of a 1,000-frame `Rig.batch`, beside the baseline measured in the same run: a bare dense
``weights @ deltas`` over the same targets.

A second table measures what makes every frame a face, on the procedural head at 10,000 skin
vertices (real lips, teeth, tongue and eyes, so the contact tables are a face's): one frame with
the decoupling of coupled FAPs and the contact correction, beside the same rig without contact
and the bare product, over frames of the sample speech stream played on random smooth targets
driven past their keys (so that lips and teeth do need correcting in some frames).

One frame's product leaves out the 20 visemes and expressions (FAPs 1 and 2 put at most 4 of them
to work in a frame, here 3) and adds those with a weight after it; that is why a frame at 50,000
vertices beats the bare product over all 88 targets. The batch multiplies all of them.
"""

from __future__ import annotations

import time

import numpy as np
from _common import best_time, print_table

import afm
from player import Rig


def face_sized_model(n_vertices: int, seed: int = 0) -> afm.AnimatableFaceModel:
    rng = np.random.default_rng(seed)
    vertices = rng.normal(size=(n_vertices, 3)) * 80
    skin = afm.Part("skin", vertices, rng.integers(0, n_vertices, (2 * n_vertices, 3)), role="skin")
    eye = afm.Part(
        "eye_l", rng.normal(size=(400, 3)) * 12, rng.integers(0, 400, (800, 3)), role="eye_l"
    )

    def target():
        moved = np.sort(rng.choice(n_vertices, n_vertices // 5, replace=False))
        return {"skin": afm.Displacement(moved, rng.normal(size=(len(moved), 3)))}

    fap_targets = {n: [afm.MorphKey(target(), reference=512.0)] for n in range(3, 69)}
    fap_targets[3].append(afm.MorphKey(target(), reference=1024.0))
    fap_targets[6].insert(0, afm.MorphKey(target(), reference=-512.0))
    model = afm.AnimatableFaceModel(
        parts=[skin, eye],
        fdps={"2.1": ("skin", 0)},
        fapu=afm.Fapu(11, 63, 35, 25, 50),
        fap_targets=fap_targets,
        visemes={n: afm.MorphTarget(target()) for n in range(1, 15)},
        expressions={n: afm.MorphTarget(target()) for n in range(1, 7)},
        rigid=[afm.RigidChannel(23, "eye_l", "rotate", (0, 1, 0), 1e-5, pivot=(30, 40, 50))],
        head_pivot=np.zeros(3),
    )
    return model


def measure(n_vertices: int, frames: int = 1000) -> tuple:
    # random triangles have no lips or teeth to keep apart: the contact pass is measured on the
    # procedural head (`measure_contact`)
    rig = Rig(face_sized_model(n_vertices), contact=False)
    rng = np.random.default_rng(1)
    values = rng.uniform(-600, 600, (frames, 68))
    viseme = np.column_stack(
        [rng.integers(0, 15, (frames, 2)), rng.integers(0, 64, frames), np.zeros(frames)]
    ).astype(np.int64)
    expression = np.column_stack(
        [rng.integers(0, 7, frames), rng.integers(0, 64, frames), np.zeros((frames, 4))]
    ).astype(np.int64)
    targets = rig.basis.shape[0]
    weights = rng.normal(size=(frames, targets)).astype(np.float32)
    deltas = rig.basis  # the same targets, dense (targets, 3V)
    calls = 300

    def frames_through_rig():
        for i in range(calls):
            rig.positions(values[i], viseme[i], expression[i])

    def frames_bare():
        for i in range(calls):
            weights[i] @ deltas

    # Interleave the two so that a noisy machine disturbs both alike.
    t_frame = t_bare = float("inf")
    for _ in range(5):
        t_frame = min(t_frame, best_time(frames_through_rig, repeat=1) / calls)
        t_bare = min(t_bare, best_time(frames_bare, repeat=1) / calls)
    t_batch = best_time(lambda: rig.batch(values, viseme, expression), repeat=3)
    t_bare_batch = best_time(lambda: weights @ deltas, repeat=3)
    return (
        n_vertices,
        targets,
        f"{t_frame * 1e3:.3f}",
        f"{t_bare * 1e3:.3f}",
        f"{t_frame / t_bare:.2f}",
        f"{frames / t_batch:,.0f}",
        f"{frames / t_bare_batch:,.0f}",
        f"{t_batch / t_bare_batch:.2f}",
    )


def head_model(n_vertices: int, seed: int = 0) -> afm.AnimatableFaceModel:
    """The procedural head with smooth random targets: each moves the skin within a few
    centimetres of one feature point by up to 4 mm (a Gaussian bump), as a real key does."""
    from afm.head import generate_head

    rng = np.random.default_rng(seed)
    head = generate_head(vertices=n_vertices)
    parts = [afm.Part(n, p.vertices, p.triangles, role=n) for n, p in head.parts.items()]
    skin = head.parts["skin"].vertices.astype(np.float64)
    fdps = dict(head.fdps)
    points = {n: head.parts[p].vertices[i].astype(np.float64) for n, (p, i) in fdps.items()}
    skin_points = [skin[i] for part, i in fdps.values() if part == "skin"]

    def target():
        centre = skin_points[rng.integers(len(skin_points))]
        weight = np.exp(-((np.linalg.norm(skin - centre, axis=1) / 15.0) ** 2))
        moved = np.flatnonzero(weight > 0.01)
        deltas = weight[moved, None] * rng.normal(scale=4.0 / 3**0.5, size=3)
        return {"skin": afm.Displacement(moved, deltas)}

    return afm.AnimatableFaceModel(
        parts=parts,
        fdps=fdps,
        fapu=afm.measure_fapu(points),
        fap_targets={n: [afm.MorphKey(target(), reference=200.0)] for n in range(3, 69)},
        visemes={n: afm.MorphTarget(target()) for n in range(1, 15)},
        expressions={n: afm.MorphTarget(target()) for n in range(1, 7)},
        head_pivot=np.zeros(3),
    )


def measure_contact(n_vertices: int = 10000, frames: int = 120) -> tuple:
    from pathlib import Path

    import fapstream
    from player import Animator

    model = head_model(n_vertices)
    rig, bare_rig = Rig(model), Rig(model, contact=False)
    stream = fapstream.read(Path(__file__).resolve().parent.parent / "samples" / "speech.fap")
    values, viseme, expression = Animator(rig, stream).values_at(
        Animator(rig, stream).times(0, frames)
    )
    values = values * 2.0  # past the keys: the lips and teeth meet
    weights = np.random.default_rng(1).normal(size=(frames, rig.basis.shape[0]))
    weights = weights.astype(np.float32)
    n = len(values)

    def run(r):
        return lambda: [r.positions(values[i], viseme[i], expression[i]) for i in range(n)]

    def bare():
        for i in range(n):
            weights[i] @ rig.basis

    corrected = sum(
        not np.array_equal(
            rig.positions(values[i], viseme[i], expression[i]),
            bare_rig.positions(values[i], viseme[i], expression[i]),
        )
        for i in range(n)
    )
    t_contact = t_plain = t_bare = float("inf")
    for _ in range(3):
        t_contact = min(t_contact, best_time(run(rig), repeat=1) / n)
        t_plain = min(t_plain, best_time(run(bare_rig), repeat=1) / n)
        t_bare = min(t_bare, best_time(bare, repeat=1) / n)
    return (
        n_vertices,
        f"{corrected}/{n}",
        f"{t_contact * 1e3:.3f}",
        f"{t_plain * 1e3:.3f}",
        f"{t_bare * 1e3:.3f}",
        f"{t_contact / t_bare:.2f}",
        f"{t_contact / t_plain:.2f}",
    )


def main() -> None:
    print_table(
        "every frame a face: one frame with decoupling + contact vs without contact vs bare",
        (
            "skin V",
            "frames corrected",
            "frame ms",
            "no contact ms",
            "bare ms",
            "x bare",
            "x no contact",
        ),
        [measure_contact()],
    )
    print("  target: one frame with contact within 2x the bare product at V=10,000")
    rows = [measure(n) for n in (2000, 10000, 50000)]
    print_table(
        "blending: Rig without contact (weights + decoupling + product + rigid + head) vs bare",
        (
            "skin V",
            "targets",
            "frame ms",
            "bare ms",
            "x bare",
            "batch fps",
            "bare batch fps",
            "x bare",
        ),
        rows,
    )
    print("  targets: one frame within 1.5x of bare; batch at V=10,000 >= 2,000 fps")


if __name__ == "__main__":
    start = time.perf_counter()
    main()
    print(f"  ({time.perf_counter() - start:.0f} s)")
