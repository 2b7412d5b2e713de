"""Random and small Animatable Face Models for tests."""

from __future__ import annotations

import numpy as np

import afm


def random_model(seed: int = 0, n_skin: int = 300, n_eye: int = 40) -> afm.AnimatableFaceModel:
    """Several parts, sparse targets with one, two and three keys, visemes, expressions, rigid parts."""
    rng = np.random.default_rng(seed)

    def part(name, n, role):
        return afm.Part(
            name, rng.normal(size=(n, 3)) * 50, rng.integers(0, n, (2 * n, 3)), role=role
        )

    parts = [
        part("skin", n_skin, "skin"),
        part("eye_l", n_eye, "eye_l"),
        part("jaw", 30, "teeth_lower"),
    ]

    def sparse(part_name, n, fraction=0.2):
        chosen = np.sort(rng.choice(n, max(1, int(n * fraction)), replace=False))
        return afm.Displacement(chosen, rng.normal(size=(len(chosen), 3)))

    def target(**_):
        displacements = {"skin": sparse("skin", n_skin)}
        if rng.random() < 0.5:
            displacements["jaw"] = sparse("jaw", 30)
        return displacements

    fap_targets = {}
    for number in rng.choice(np.arange(3, 69), 12, replace=False):
        refs = rng.choice(
            [-1024.0, -300.0, 200.0, 512.0, 1024.0, 2048.0], rng.integers(1, 4), replace=False
        )
        fap_targets[int(number)] = [afm.MorphKey(target(), reference=float(r)) for r in refs]
    visemes = {
        int(n): afm.MorphTarget(target()) for n in rng.choice(np.arange(1, 15), 5, replace=False)
    }
    expressions = {
        int(n): afm.MorphTarget(target()) for n in rng.choice(np.arange(1, 7), 3, replace=False)
    }
    rigid = [
        afm.RigidChannel(23, "eye_l", "rotate", (0, 1, 0), 1e-5, pivot=(30, 40, 50)),
        afm.RigidChannel(25, "eye_l", "rotate", (1, 0, 0), 1e-5, pivot=(30, 40, 50)),
        afm.RigidChannel(27, "eye_l", "translate", (0, 0, 1), 0.06),
        afm.RigidChannel(3, "jaw", "rotate", (1, 0, 0), 2e-4, pivot=(0, -20, -40)),
    ]
    return afm.AnimatableFaceModel(
        parts=parts,
        fdps={"2.1": ("skin", 0), "3.5": ("eye_l", 1), "8.3": ("skin", 5)},
        fapu=afm.Fapu(IRISD0=11.0, ES0=63.0, ENS0=35.0, MNS0=25.0, MW0=50.0),
        fap_targets=fap_targets,
        visemes=visemes,
        expressions=expressions,
        rigid=rigid,
        head_pivot=np.array([0.0, -90.0, -30.0]),
        unsupported={65: "the model has no ears"},
        provenance={"tool": "tests", "seed": seed},
    )
