"""Each FAP moves its own feature point, however a stream combines FAPs whose keys overlap."""

import numpy as np
import pytest
from test_blend import reference_effective_values

import afm
import fapstream
from player import Rig
from player.decouple import CAP

# FAP 4 (lower_t_midlip, point 2.2) and FAP 51 (lower_t_midlip_o, point 8.1): their keys drag
# each other's points, as the physics' keys of an inner and outer lip do.
INNER, OUTER = 4, 51
REFERENCE = 200.0


def coupled_model(drag_inner: float, drag_outer: float) -> afm.AnimatableFaceModel:
    """A strip of skin whose key of FAP 4 moves 2.2 by its reference and 8.1 by ``drag_outer``
    of 8.1's own unit per unit, and the key of FAP 51 the other way round."""
    x = np.arange(6, dtype=np.float64)
    vertices = np.column_stack([x, np.zeros(6), np.zeros(6)])
    vertices = np.vstack([vertices, vertices + [0.0, 1.0, 0.0]])
    triangles = [[i, i + 1, i + 6] for i in range(5)] + [[i + 1, i + 7, i + 6] for i in range(5)]
    skin = afm.Part("skin", vertices, np.array(triangles), role="skin")
    fapu = afm.Fapu(IRISD0=11.0, ES0=63.0, ENS0=35.0, MNS0=25.0, MW0=50.0)
    fdps = {"2.2": ("skin", 2), "8.1": ("skin", 8)}

    def key(own: int, own_vertex: int, other: int, other_vertex: int, drag: float):
        deltas = np.zeros((2, 3))
        deltas[0] = REFERENCE * fapu.unit(own) * np.asarray(fapstream.FAPS[own].direction)
        deltas[1] = (
            REFERENCE * drag * fapu.unit(other) * np.asarray(fapstream.FAPS[other].direction)
        )
        indices = np.array([own_vertex, other_vertex])
        return afm.MorphKey({"skin": afm.Displacement(indices, deltas)}, reference=REFERENCE)

    targets = {
        INNER: [key(INNER, 2, OUTER, 8, drag_outer)],
        OUTER: [key(OUTER, 8, INNER, 2, drag_inner)],
    }
    return afm.AnimatableFaceModel([skin], fdps, fapu, fap_targets=targets)


def moved_along(rig: Rig, values: np.ndarray) -> dict[int, float]:
    """How far each FAP's point moves along its direction, in its FAP's units."""
    model = rig.model
    frame = rig.positions(values, np.zeros(4, np.int64), np.zeros(6, np.int64))
    out = {}
    for number in (INNER, OUTER):
        fap = fapstream.FAPS[number]
        vertex = model.fdps[fap.feature_point][1]
        move = frame[vertex] - rig.neutral[vertex]
        out[number] = float(move @ np.asarray(fap.direction)) / model.fapu.unit(number)
    return out


def frame(inner: float, outer: float) -> np.ndarray:
    values = np.zeros(68)
    values[INNER - 1], values[OUTER - 1] = inner, outer
    return values


def test_a_fap_alone_plays_its_own_key_exactly():
    rig = Rig(coupled_model(0.7, 0.8), contact=False)
    assert moved_along(rig, frame(150.0, 0.0))[INNER] == pytest.approx(150.0, rel=1e-5)


def test_coupled_faps_driven_together_each_move_their_point_by_their_value():
    rig = Rig(coupled_model(0.7, 0.8), contact=False)
    moved = moved_along(rig, frame(150.0, 150.0))
    # added up, each point would move 1.7 and 1.8 times as far
    assert moved[INNER] == pytest.approx(150.0, rel=0.05)
    assert moved[OUTER] == pytest.approx(150.0, rel=0.05)


def test_no_key_plays_against_its_stream_or_past_the_cap():
    # The outer key drags the inner point further than the inner key moves it: meeting the
    # inner point exactly would play FAP 4 backwards. It stays at 0 instead.
    rig = Rig(coupled_model(1.4, 0.1), contact=False)
    weights = rig.weights(frame(100.0, 150.0)[None], np.zeros((1, 4)), np.zeros((1, 6)))[0]
    keys = weights[: len(rig.key_names)]
    assert (keys >= 0).all() and (keys <= CAP * np.array([100.0, 150.0]) / REFERENCE + 1e-9).all()


@pytest.mark.parametrize("seed", range(6))
def test_the_active_set_solve_agrees_with_scipy(seed):
    rng = np.random.default_rng(seed)
    rig = Rig(coupled_model(*rng.uniform(-0.5, 1.5, 2)), contact=False)
    values = frame(*rng.uniform(-300, 300, 2))
    # rig.weights divides the effective values by the key's reference (one key each)
    expected = reference_effective_values(rig, values)
    weights = rig.weights(values[None], np.zeros((1, 4)), np.zeros((1, 6)))[0]
    for k, (number, reference) in enumerate(rig.key_names):
        held = np.clip(expected[number - 1] / reference, 0.0, 1.0)
        assert weights[k] == pytest.approx(held, abs=1e-6), number


def test_keys_of_rotation_faps_are_left_uncoupled():
    # FAPs 23-26 and 48-50 turn things: they have no direction to meet a feature point along
    base = coupled_model(0.7, 0.8)
    yaw = afm.MorphKey({"skin": afm.Displacement([0], [[1.0, 0.0, 0.0]])}, reference=1000.0)
    model = afm.AnimatableFaceModel(
        list(base.parts.values()), base.fdps, base.fapu, fap_targets={**base.fap_targets, 48: [yaw]}
    )
    rig = Rig(model, contact=False)
    column = list(rig.coupling.columns).index(47)
    assert not rig.coupling.positive[:, column].any() and not rig.coupling.positive[column].any()
    assert moved_along(rig, frame(150.0, 150.0))[INNER] == pytest.approx(150.0, rel=0.05)
