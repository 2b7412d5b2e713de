"""The per-frame checks (`player.checks`) and `afm check`: constructed faces that fail each check,
and the exit status users and CI rely on."""

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import afm
from afm.cli import main
from player import Rig
from player.checks import FrameChecker

ROOT = Path(__file__).resolve().parent.parent
MODEL = ROOT / "samples" / "face.afm"


@pytest.fixture(scope="module")
def checker():
    return FrameChecker(Rig(afm.load(MODEL)))


def failed(checker: FrameChecker, stacked: np.ndarray) -> dict[str, bool]:
    figures = checker.check(stacked)
    return {name: bool(mask[0]) for name, mask in figures.failing_checks().items()}


def vertex(checker: FrameChecker, point: str) -> int:
    part, index = checker.model.fdps[point]
    return checker.rig.part_slices[part].start + index


@pytest.mark.slow
def test_the_neutral_face_passes_every_check(checker):
    assert not any(failed(checker, checker.rig.neutral.copy()).values())


@pytest.mark.slow
def test_a_vertex_pushed_through_the_face_folds_and_stretches(checker):
    face = checker.rig.neutral.copy()
    tip = vertex(checker, "9.3")  # the nose tip, pushed back through the head
    face[tip, 2] -= 0.8 * checker.model.fapu.MW0
    result = failed(checker, face)
    assert result["fold"] and result["stretch"]


@pytest.mark.slow
def test_an_upper_lip_below_the_lower_one_crosses_the_lips(checker):
    face = checker.rig.neutral.copy()
    upper, lower = vertex(checker, "2.2"), vertex(checker, "2.3")
    face[upper, 1] = face[lower, 1] - 0.05 * checker.model.fapu.MW0
    assert failed(checker, face)["lips"]


@pytest.mark.slow
def test_teeth_moved_through_the_lips_are_contact(checker):
    face = checker.rig.neutral.copy()
    teeth = checker.rig.part_slices["teeth_lower"]
    face[teeth, 2] += 0.3 * checker.model.fapu.MW0  # forward, out through the lower lip
    assert failed(checker, face)["contact"]
    figures = checker.check(face)
    assert figures.mouth_contacts[0] > 0 and "teeth/tongue through skin" in figures.reasons(0)[0]


@pytest.mark.slow
def test_a_rippled_skin_creases(checker):
    face = checker.rig.neutral.copy()
    skin = checker.rig.part_slices[checker.model.skin.name]
    rng = np.random.default_rng(0)
    face[skin] += rng.normal(scale=0.04 * checker.model.fapu.MW0, size=face[skin].shape)
    result = failed(checker, face)
    assert result["crease"]


@pytest.mark.slow
def test_afm_check_passes_the_sample_and_says_so():
    result = CliRunner().invoke(
        main, ["check", str(MODEL), str(ROOT / "samples" / "demo.fap"), "--quiet"]
    )
    assert result.exit_code == 0, result.output
    assert "0 fail at their own value" in result.output and "0 fail (0.0%)" in result.output


@pytest.mark.slow
def test_afm_check_fails_a_model_with_a_torn_key_and_names_it(tmp_path):
    model = afm.load(MODEL)
    key = model.fap_targets[3][0]
    for displacement in key.displacements.values():
        displacement.deltas[:] *= 6.0  # the jaw's key six times as far: the chin tears
    broken = tmp_path / "broken.afm"
    afm.save(model, broken)
    result = CliRunner().invoke(main, ["check", str(broken), "--quiet"])
    assert result.exit_code == 1, result.output
    assert "open_jaw@365" in result.output


def test_afm_check_names_a_bad_stream(tmp_path):
    garbled = tmp_path / "garbled.fap"
    garbled.write_text("2.1 garbage\n")
    result = CliRunner().invoke(main, ["check", str(MODEL), str(garbled), "--quiet"])
    assert result.exit_code != 0 and "garbled.fap" in result.output
    assert "Traceback" not in result.output
