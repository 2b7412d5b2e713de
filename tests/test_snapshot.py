"""``afm snapshot``: one pose of a model as PNG, from FAPs, a viseme or an expression."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner
from rendermodels import JAW_REFERENCE, read_image, require_backend, sphere_model

import afm
from player.snapshot import command


@pytest.fixture(scope="module")
def face(tmp_path_factory):
    path = tmp_path_factory.mktemp("snapshot") / "face.afm"
    afm.save(sphere_model(), path)
    return path


def snap(face, out, *args):
    require_backend()
    result = CliRunner().invoke(command, [str(face), "-o", str(out), "--size", "160x120", *args])
    assert result.exit_code == 0, result.output
    return read_image(out).astype(int)


def differs(a, b) -> float:
    return float((np.abs(a - b).max(axis=2) > 12).mean())


@pytest.mark.slow
def test_neutral_and_posed(face, tmp_path):
    neutral = snap(face, tmp_path / "neutral.png")
    assert neutral.shape == (120, 160, 3) and (neutral.max(axis=2) > 60).mean() > 0.2
    by_name = snap(face, tmp_path / "jaw.png", "--fap", f"open_jaw={JAW_REFERENCE:.0f}")
    by_number = snap(face, tmp_path / "jaw3.png", "--fap", f"3={JAW_REFERENCE:.0f}")
    assert differs(neutral, by_name) > 0.05
    np.testing.assert_array_equal(by_name, by_number)


@pytest.mark.slow
def test_viseme_and_expression(face, tmp_path):
    neutral = snap(face, tmp_path / "neutral.png")
    assert differs(neutral, snap(face, tmp_path / "aa.png", "--viseme", "aa")) > 0.02
    assert differs(neutral, snap(face, tmp_path / "aa10.png", "--viseme", "10")) > 0.02
    joy = snap(face, tmp_path / "joy.png", "--expression", "joy=63")
    assert differs(neutral, joy) > 0.02
    weak = snap(face, tmp_path / "joy10.png", "--expression", "JOY=10")
    assert differs(neutral, weak) < differs(neutral, joy)
    profile = snap(face, tmp_path / "side.png", "--camera", "profile_right")
    assert differs(neutral, profile) > 0.05


def test_unsupported_fap_is_noted(face, tmp_path):
    require_backend()
    result = CliRunner().invoke(
        command, [str(face), "-o", str(tmp_path / "a.png"), "--size", "160x120", "--fap", "31=100"]
    )
    assert result.exit_code == 0 and "does not move FAP 31" in result.output


@pytest.mark.parametrize(
    "args, text",
    [
        (["--fap", "open_jw=100"], "did you mean open_jaw"),
        (["--fap", "open_jaw"], "FAP=VALUE"),
        (["--fap", "open_jaw=lots"], "whole number"),
        (["--fap", "viseme=3"], "use --viseme"),
        (["--fap", "99=1"], "no FAP"),
        (["--viseme", "zz"], "no viseme 'zz'"),
        (["--viseme", "15"], "0..14"),
        (["--expression", "glee"], "no expression"),
        (["--expression", "joy=64"], "0..63"),
        (["--size", "1x1"], "16..8192"),
        (["--camera", "below"], "camera"),
    ],
)
def test_mistakes(face, tmp_path, args, text):
    result = CliRunner().invoke(command, [str(face), "-o", str(tmp_path / "a.png"), *args])
    assert result.exit_code != 0 and "Traceback" not in result.output
    errors = [line for line in result.output.splitlines() if line.startswith("Error:")]
    assert len(errors) == 1 and text in errors[0], result.output
    assert not (tmp_path / "a.png").exists()


def test_file_mistakes(face, tmp_path):
    runner = CliRunner()
    result = runner.invoke(command, [str(face), "-o", str(tmp_path / "a.jpg")])
    assert result.exit_code == 1 and "a snapshot is a PNG" in result.output
    result = runner.invoke(command, [str(tmp_path / "none.afm"), "-o", str(tmp_path / "a.png")])
    assert result.exit_code == 1 and "no such face model file" in result.output
    bad = tmp_path / "bad.afm"
    bad.write_text("not a zip")
    result = runner.invoke(command, [str(bad), "-o", str(tmp_path / "a.png")])
    assert result.exit_code == 1 and "bad.afm" in result.output
    assert "Traceback" not in result.output and not (tmp_path / "a.png").exists()
