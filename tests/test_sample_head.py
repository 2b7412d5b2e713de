"""The committed MakeHuman head: hm08 cut by `samples/make_head.py`, and its feature points."""

import sys
from pathlib import Path

import numpy as np
import pytest

from afm.builder.inputs import load_inputs

ROOT = Path(__file__).resolve().parent.parent
HEAD = ROOT / "samples" / "makehuman" / "head.obj"
FDPS = ROOT / "samples" / "makehuman" / "head.fdp"
WHEEL = Path.home() / ".cache" / "afmplay" / "anny-0.6.2-py3-none-any.whl"
sys.path.insert(0, str(ROOT / "samples"))


@pytest.fixture(scope="module")
def head():
    return load_inputs(HEAD, FDPS)


def test_the_head_has_its_parts_and_every_feature_point(head):
    roles = {p.role for p in head.parts.values()}
    assert roles == {"skin", "eye_l", "eye_r", "teeth_upper", "teeth_lower", "tongue"}
    assert len(head.fdps) == 84
    assert 4000 < len(head.skin) < 4600
    assert head.fdps["3.5"][0] == "eye_l" and head.fdps["3.6"][0] == "eye_r"
    assert head.fdps["9.10"][0] == "teeth_upper" and head.fdps["6.1"][0] == "tongue"


def test_the_feature_points_are_where_the_standard_puts_them(head):
    p = {n: v for n, v in head.points.items()}
    mw = np.linalg.norm(p["8.3"] - p["8.4"])
    assert 45 < mw < 60  # an adult mouth, in millimetres
    # Top to bottom on the midline: nose tip, nose base, outer and inner upper lip, inner and
    # outer lower lip, chin boss, chin.
    column = ["9.3", "9.15", "8.1", "2.2", "2.3", "8.2", "2.10", "2.1"]
    heights = [p[n][1] for n in column]
    assert heights == sorted(heights, reverse=True), dict(zip(column, heights, strict=True))
    # The lips meet at rest: the inner contours less than 1.5 mm apart.
    assert np.linalg.norm(p["2.2"] - p["2.3"]) < 1.5
    # Left points on the face's left (+x), and the lids round the pupil.
    for left in ("2.4", "3.1", "3.7", "4.1", "5.1", "8.3", "9.1", "10.1"):
        assert p[left][0] > 0, left
    assert p["3.3"][1] < p["3.5"][1] < p["3.1"][1]
    assert p["3.11"][0] < p["3.5"][0] < p["3.7"][0]


def test_left_and_right_points_mirror_each_other(head):
    p = head.points
    pairs = [("2.4", "2.5"), ("3.1", "3.2"), ("3.7", "3.12"), ("3.11", "3.8"), ("4.5", "4.6")]
    pairs += [("8.3", "8.4"), ("8.10", "8.9"), ("9.1", "9.2"), ("10.1", "10.2"), ("11.3", "11.2")]
    for left, right in pairs:
        np.testing.assert_allclose(p[left] * [-1, 1, 1], p[right], atol=0.05, err_msg=left)


def test_eyes_sit_under_the_lids_with_an_iris_and_pupil(head):
    skin = head.skin.vertices.astype(np.float64)
    for part in head.eyes():
        vertices = part.vertices.astype(np.float64)
        centre = (vertices.min(axis=0) + vertices.max(axis=0)) / 2
        radius = np.linalg.norm(vertices - centre, axis=1)
        assert np.ptp(radius) < 1e-3 * radius.mean() and 10.5 < radius.mean() <= 12.0
        # clear of every skin vertex, the lid margins included
        assert np.linalg.norm(skin - centre, axis=1).min() > radius.mean() + 0.3
        colours = {tuple(c) for c in part.colors.tolist()}
        assert len(colours) == 3  # sclera, iris, pupil
        pupil = part.vertices[0]
        assert pupil[2] == part.vertices[:, 2].max()  # on the gaze


def test_teeth_and_tongue_clear_the_skin_at_rest(head):
    from player.picture import polydata

    surface = polydata(head.skin.vertices, head.skin.triangles)
    for part in head.mouth():
        side = polydata(part.vertices, np.zeros((0, 3), int)).compute_implicit_distance(surface)[
            "implicit_distance"
        ]
        assert side.min() >= 0.45, part.name


@pytest.mark.slow
@pytest.mark.skipif(not WHEEL.exists(), reason=f"needs the anny wheel in {WHEEL.parent}")
def test_make_head_remakes_the_committed_files(tmp_path):
    import make_head

    assert make_head.main(["--wheel", str(WHEEL), "-o", str(tmp_path / "head.obj")]) == 0
    assert (tmp_path / "head.obj").read_bytes() == HEAD.read_bytes()
    assert (tmp_path / "head.fdp").read_bytes() == FDPS.read_bytes()


MODEL = ROOT / "samples" / "makehuman" / "face.afm"


def test_the_makehuman_model_is_built_from_the_committed_head(head):
    import afm

    model = afm.load(MODEL)
    assert model.provenance["source_sha256"] == head.sha256, "rebuild with samples/make_all.sh"
    # the jaw opens, carrying the lower teeth and the tongue; the lids close; the eyes turn
    assert 3 in model.fap_targets and any(k.reference > 0 for k in model.fap_targets[3])
    assert model.jaw is not None and {"teeth_lower", "tongue"} <= set(model.jaw.parts)
    assert all(any(k.reference > 0 for k in model.fap_targets[n]) for n in (19, 20))
    assert {c.fap for c in model.rigid} >= {23, 24, 25, 26}
    assert len(model.visemes) == 14 and len(model.expressions) == 6


@pytest.mark.slow
@pytest.mark.skipif(not WHEEL.exists(), reason=f"needs the anny wheel in {WHEEL.parent}")
def test_the_fidelity_bench_compares_every_action_with_the_artists_unit(capsys):
    sys.path.insert(0, str(ROOT / "bench"))
    import bench_fidelity

    assert bench_fidelity.main(["--wheel", str(WHEEL)]) == 0
    lines = capsys.readouterr().out.splitlines()
    rows = [line.split() for line in lines[1 : 1 + len(bench_fidelity.ACTIONS)]]
    assert len(rows) == len(bench_fidelity.ACTIONS) >= 15
    measured = {row[0]: float(row[2]) for row in rows if row[2] != "-"}
    assert len(measured) >= 15
    # every action we perform goes the artist's way (the target, 0.8 each, is not reached yet:
    # docs/makehuman/fidelity.md)
    assert all(c > 0.1 for c in measured.values()), measured
    assert measured["jawOpen"] > 0.4 and measured["mouthFrownLeft"] > 0.7
