"""The player's contact correction on the sample model: constructed frames that the blend alone
gets wrong, and frames that need nothing."""

from pathlib import Path

import numpy as np
import pytest

import afm
from player import Rig
from player.checks import FrameChecker

MODEL = Path(__file__).resolve().parent.parent / "samples" / "face.afm"
NO_VISEME, NO_EXPRESSION = np.zeros(4, np.int64), np.zeros(6, np.int64)


@pytest.fixture(scope="module")
def rigs():
    model = afm.load(MODEL)
    on, off = Rig(model), Rig(model, contact=False)
    return on, off, FrameChecker(on)


def frame(**faps: float) -> np.ndarray:
    values = np.zeros(68)
    for name, value in faps.items():
        values[int(name.removeprefix("fap")) - 1] = value
    return values


def both(rigs, values):
    on, off, checker = rigs
    corrected = on.positions(values, NO_VISEME, NO_EXPRESSION)
    blended = off.positions(values, NO_VISEME, NO_EXPRESSION)
    return checker.check(blended), checker.check(corrected), corrected, blended


def test_lips_pushed_through_each_other_are_separated(rigs):
    # the upper lip lowered (FAPs 4, 51) and the lower lip raised (5, 52) as far as their keys go
    values = frame(fap4=360, fap5=360, fap51=360, fap52=360)
    blended, corrected, _, _ = both(rigs, values)
    assert blended.lip_overlap[0] > 0.05  # the blend alone crosses the lips by 5% of MW0
    assert corrected.lip_overlap[0] <= 0.01 and not corrected.failing()[0]


def test_an_open_jaw_with_the_lip_pushed_back_keeps_the_teeth_inside(rigs):
    values = frame(fap3=365, fap17=-300)  # jaw open, upper lip pushed back onto the teeth
    blended, corrected, _, _ = both(rigs, values)
    assert blended.mouth_contacts[0] > 0  # the teeth come through the blended lip
    assert corrected.mouth_contacts[0] == 0 and not corrected.failing()[0]


@pytest.mark.parametrize("faps", [{"fap4": -150}, {"fap61": 36}, {"fap12": -150, "fap13": -150}])
def test_a_frame_with_nothing_to_correct_is_unchanged_bit_for_bit(rigs, faps):
    _, _, corrected, blended = both(rigs, frame(**faps))
    assert np.array_equal(corrected, blended)


def test_the_neutral_face_is_left_alone(rigs):
    on, _, _ = rigs
    assert np.array_equal(on.positions(np.zeros(68), NO_VISEME, NO_EXPRESSION), on.neutral)


def test_lip_points_that_frame_no_tissue_give_no_contact_across_the_lips():
    # Found by bench/fuzz.py: a model whose lip points lie where no skin triangle is (its
    # vertices damaged) made the contact tables fail with numpy's "argmin of an empty sequence".
    from player.contact import _across

    # two vertices by the lips, but no triangle wholly there
    x = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 900.0, 0.0], [1.0, 900.0, 0.0]])
    triangles = np.array([[0, 1, 2], [1, 3, 2]])
    lips = {
        "2.2": [0.0, 1.0, 0.0],
        "2.3": [0.0, -1.0, 0.0],
        "2.4": [20.0, 0, 0],
        "2.5": [-20.0, 0, 0],
    }
    across = _across(x, triangles, {n: np.array(p) for n, p in lips.items()}, 50.0)
    assert len(across.vertex) == 0


def test_lids_lifted_onto_the_eyeballs_slide_over_them_without_folding():
    """On the MakeHuman head the brows raised past their keys (VREng's fear and surprise) lift
    both lids onto the cornea; sent straight back down the way they came, the lids bunched into
    folds. Pushed out across the eyeball and back together, they clear it and stay smooth."""
    model = afm.load(MODEL.parent / "makehuman" / "face.afm")
    on, off = Rig(model), Rig(model, contact=False)
    checker = FrameChecker(on)
    values = frame(fap33=300, fap34=300, fap35=300, fap36=300)
    blended = checker.check(off.positions(values, NO_VISEME, NO_EXPRESSION))
    corrected = checker.check(on.positions(values, NO_VISEME, NO_EXPRESSION))
    assert blended.eye_contacts[0] > 100  # the eyeballs come through the blended lids
    assert corrected.eye_contacts[0] == 0 and not corrected.failing()[0]
