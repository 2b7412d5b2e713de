import numpy as np
import pytest

import fapstream
from fapstream import EXPRESSIONS, FAPS, FAPU_DEFINITIONS, FDPS, VISEMES


def test_sizes_of_the_tables():
    assert len(FAPS) == 68
    assert len(FDPS) == 84
    assert len(VISEMES) == 15  # 0 (silence) .. 14
    assert len(EXPRESSIONS) == 7  # 0 (neutral) .. 6
    groups = {}
    for point in FDPS.values():
        groups[point.group] = groups.get(point.group, 0) + 1
    assert groups == {2: 14, 3: 14, 4: 6, 5: 4, 6: 4, 7: 1, 8: 10, 9: 15, 10: 10, 11: 6}


def test_look_up_by_number_and_by_name():
    assert FAPS["open_jaw"] is FAPS[3]
    assert FAPS[3].unit == "MNS" and FAPS[3].feature_point == "2.1"
    assert FAPS["open_jaw"].bidirectional is False
    assert FAPS[48].name == "head_pitch" and FAPS[48].is_angle
    assert VISEMES["aa"].number == 10 and VISEMES[10].name == "aa"
    assert EXPRESSIONS["joy"].number == 1
    with pytest.raises(KeyError, match="no FAP 'nope'"):
        FAPS["nope"]
    with pytest.raises(KeyError):
        FAPS[69]


def test_directions_are_unit_vectors_that_match_the_motion_words():
    for fap in FAPS.values():
        if fap.direction is not None:
            assert np.isclose(np.linalg.norm(fap.direction), 1.0)
        if fap.is_angle and fap.number not in (47,):
            assert fap.axis is not None and fap.direction is None
    assert FAPS["stretch_l_cornerlip"].direction == (1.0, 0.0, 0.0)  # the face's left is +x
    assert FAPS["stretch_r_cornerlip"].direction == (-1.0, 0.0, 0.0)
    assert FAPS["open_jaw"].direction == (0.0, -1.0, 0.0)
    assert FAPS["thrust_jaw"].direction == (0.0, 0.0, 1.0)
    assert FAPS["dilate_l_pupil"].direction is None


def test_rotation_axes_give_the_positive_motion():
    # A positive head_yaw turns the gaze (+z) towards the face's left (+x).
    def rotate(axis, angle, v):
        axis = np.asarray(axis)
        v = np.asarray(v, float)
        return (
            v * np.cos(angle)
            + np.cross(axis, v) * np.sin(angle)
            + axis * axis.dot(v) * (1 - np.cos(angle))
        )

    assert rotate(FAPS["head_yaw"].axis, 0.1, [0, 0, 1])[0] > 0
    assert rotate(FAPS["head_pitch"].axis, 0.1, [0, 0, 1])[1] < 0  # pitch down
    assert rotate(FAPS["head_roll"].axis, 0.1, [0, 1, 0])[0] < 0  # roll right
    assert rotate(FAPS["yaw_l_eyeball"].axis, 0.1, [0, 0, 1])[0] > 0


def test_every_feature_point_named_by_a_fap_exists():
    for fap in FAPS.values():
        if fap.feature_point:
            assert fap.feature_point in FDPS
    for point in FDPS.values():
        for number in point.faps:
            assert 1 <= number <= 68


def test_sides_of_feature_points():
    assert FDPS["2.4"].side == "left" and FDPS["2.5"].side == "right"
    assert FDPS["8.3"].side == "left" and FDPS["8.4"].side == "right"
    assert FDPS["2.1"].side == "middle"
    assert FDPS["3.5"].side == "left" and FDPS["3.6"].side == "right"


def test_fapu_definitions_use_known_points():
    assert set(FAPU_DEFINITIONS) == {"IRISD0", "ES0", "ENS0", "MNS0", "MW0"}
    for definition in FAPU_DEFINITIONS.values():
        for a, b in definition.pairs:
            assert a in FDPS and b in FDPS
    assert FAPU_DEFINITIONS["MW0"].pairs == (("8.3", "8.4"),)
    assert set(fapstream.FAPU_OF_UNIT) == {"IRISD", "ES", "ENS", "MNS", "MW"}


def test_usual_ranges():
    assert FAPS["open_jaw"].range == (0, 1080 * 4)  # unidirectional
    assert FAPS["head_yaw"].range == (-1860 * 170, 1860 * 170)
    assert FAPS["viseme"].range is None
