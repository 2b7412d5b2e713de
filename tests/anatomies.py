"""Faces for the physics tests: CANDIDE-3 (subdivided) from the shared corpus, and our own head."""

from __future__ import annotations

from functools import cache

import numpy as np
from conftest import corpus_path

import afm
from afm.builder import BuilderParams, SolverParams, build_anatomy
from afm.topology import subdivide


@cache
def candide_inputs(levels: int = 1):
    """The CANDIDE-3 mask, subdivided ``levels`` times, as (skin part, feature point positions)."""
    mesh = afm.read_mesh(corpus_path("faces", "candide3", "candide3.obj"))
    resolved = afm.resolve_fdps(
        afm.read_fdp(corpus_path("faces", "candide3", "candide3.fdp")), mesh.parts, mesh.file_index
    )
    (part,) = mesh.parts.values()
    vertices, triangles = part.vertices, part.triangles
    for _ in range(levels):
        vertices, triangles = subdivide(vertices, triangles)
    skin = afm.Part("skin", vertices, triangles, role="skin")
    points = {n: skin.vertices[i].astype(float) for n, (_, i) in resolved.fdps.items()}
    vertex_of = {n: i for n, (_, i) in resolved.fdps.items()}
    return skin, points, vertex_of


@cache
def head_inputs(vertices: int = 900):
    from afm.builder.inputs import procedural_inputs

    inputs = procedural_inputs(vertices)
    vertex_of = {n: i for n, (p, i) in inputs.fdps.items() if p == "skin"}
    return inputs.parts, inputs.points, vertex_of


@cache
def candide_anatomy():
    skin, points, vertex_of = candide_inputs()
    return build_anatomy(skin, points), vertex_of


@cache
def head_anatomy():
    parts, points, vertex_of = head_inputs()
    anatomy = build_anatomy(parts["skin"], points, eyes=[parts["eye_l"], parts["eye_r"]])
    return anatomy, vertex_of


@cache
def hurried_anatomy():
    """The 500-vertex head with solves cut short at 6 steps, so that a strong contraction is
    taken in load increments (with the skin's bending stiffness, 10 steps solved it whole)."""
    parts, points, _ = head_inputs(500)
    params = BuilderParams(solver=SolverParams(max_steps=6))
    return build_anatomy(parts["skin"], points, params, eyes=[parts["eye_l"], parts["eye_r"]])


def displacement(anatomy, moved: np.ndarray) -> np.ndarray:
    return moved - anatomy.skin.vertices.astype(np.float64)
