"""afm.mouth on feature points a hostile or careless model can have."""

import warnings

import numpy as np

from afm.mouth import LOWER, UPPER, lip_sides


def test_two_inner_lip_points_at_one_place_make_no_segment_and_no_warning():
    # found by fuzzing .afm files: FDPs 2.7/2.9 and 2.2/2.3 on one vertex made 0 / 0 in the slit
    rng = np.random.default_rng(0)
    vertices = rng.uniform(-30, 30, (200, 3))
    triangles = rng.integers(0, 200, (300, 3))
    points = {"2.5": [-20, 0, 0], "2.7": [-10, 0, 0], "2.2": [-10, 0, 0], "2.6": [10, 0, 0]}
    points = {k: np.array(v, float) for k, v in points.items()} | {"2.4": np.array([20.0, 0, 0])}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sides = lip_sides(vertices, triangles, points, 50.0)
    assert set(np.unique(sides)) <= {0, UPPER, LOWER}
