"""FAP 1 and 2 with low-level FAPs: the low-level ones have priority in the region they move."""

import numpy as np
import pytest

import afm
import fapstream
from player import Rig
from player.regions import region_of_fap

LIP_FAP = 4  # lower_t_midlip, point 2.2: the lower face
REFERENCE = 200.0
ROWS, COLUMNS = 21, 5


def grid_model() -> afm.AnimatableFaceModel:
    """A tall strip of skin: the mouth's points at the bottom, the brows' at the top, the lids'
    between; one viseme moves every vertex forward by 1, and FAP 4's key moves 2.2."""
    y, x = np.mgrid[0:ROWS, 0:COLUMNS].astype(np.float64)
    vertices = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    triangles = []
    for r in range(ROWS - 1):
        for c in range(COLUMNS - 1):
            i = r * COLUMNS + c
            triangles += [[i, i + 1, i + COLUMNS], [i + 1, i + COLUMNS + 1, i + COLUMNS]]
    skin = afm.Part("skin", vertices, np.array(triangles), role="skin")

    def at(row: int) -> tuple[str, int]:
        return ("skin", row * COLUMNS + COLUMNS // 2)

    fdps = {"2.2": at(0), "2.3": at(1), "3.1": at(10), "4.1": at(ROWS - 1)}
    fapu = afm.Fapu(IRISD0=11.0, ES0=63.0, ENS0=35.0, MNS0=25.0, MW0=50.0)
    lip = afm.Displacement(
        [fdps["2.2"][1]],
        [REFERENCE * fapu.unit(LIP_FAP) * np.asarray(fapstream.FAPS[LIP_FAP].direction)],
    )
    forward = afm.Displacement(
        np.arange(len(vertices)), np.tile([0.0, 0.0, 1.0], (len(vertices), 1))
    )
    return afm.AnimatableFaceModel(
        [skin],
        fdps,
        fapu,
        fap_targets={LIP_FAP: [afm.MorphKey({"skin": lip}, reference=REFERENCE)]},
        visemes={10: afm.MorphTarget({"skin": forward})},
    )


def forward_move(rig: Rig, lip_value: float) -> np.ndarray:
    """(ROWS,) how far the viseme moves each row's middle vertex forward."""
    values = np.zeros(68)
    values[LIP_FAP - 1] = lip_value
    viseme = np.array([10, 0, 63, 0], np.int64)
    frame = rig.positions(values, viseme, np.zeros(6, np.int64))
    return (frame - rig.neutral)[np.arange(ROWS) * COLUMNS + COLUMNS // 2, 2]


def test_the_faps_regions_follow_their_groups():
    assert region_of_fap(4) == region_of_fap(3) == region_of_fap(51) == 0  # lips, jaw
    assert region_of_fap(19) == 1  # eyelid
    assert region_of_fap(31) == 2  # eyebrow
    assert region_of_fap(23) == -1  # the eyeballs turn rigidly, overlapping nothing


def test_a_viseme_alone_plays_whole():
    rig = Rig(grid_model(), contact=False)
    np.testing.assert_allclose(forward_move(rig, 0.0), 1.0, atol=1e-6)


@pytest.mark.parametrize("share", [0.5, 1.0, 3.0])
def test_low_level_lip_faps_take_the_lower_face_from_the_viseme(share):
    rig = Rig(grid_model(), contact=False)
    moved = forward_move(rig, share * REFERENCE)
    kept = 1.0 - min(share, 1.0)
    # the mouth's rows keep (1 - activity) of the viseme, the brows' all of it, and rows between
    # blend without a step
    assert moved[0] == pytest.approx(kept, abs=1e-3) and moved[-1] == pytest.approx(1.0, abs=1e-3)
    assert np.all(np.diff(moved) >= -1e-6) and np.abs(np.diff(moved)).max() < 0.5
