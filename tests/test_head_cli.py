"""`afm head`: the procedural head written as OBJ + FDP, read back by afm's own importers."""

from __future__ import annotations

import re

import numpy as np
import pytest
from click.testing import CliRunner

import afm
from afm.cli import main

PARTS = {"skin", "eye_l", "eye_r", "teeth_upper", "teeth_lower", "tongue"}


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    folder = tmp_path_factory.mktemp("head")
    obj = folder / "head.obj"
    result = CliRunner().invoke(main, ["head", "-o", str(obj), "--vertices", "600"])
    return folder, obj, result


def test_writes_obj_and_fdp_with_a_summary_line(written):
    folder, obj, result = written
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in folder.iterdir()) == ["head.fdp", "head.obj"]  # no leftovers
    line = result.output.strip()
    assert "\n" not in line
    assert "skin 601" in line and "84 feature points" in line and "FAPU0 mm:" in line


def test_parts_colours_and_feature_points_read_back(written):
    _, obj, _ = written
    mesh = afm.read_mesh(obj)
    assert set(mesh.parts) == PARTS
    for name in ("eye_l", "eye_r"):
        colours = mesh.parts[name].colors
        assert colours is not None and len(np.unique(colours, axis=0)) > 1  # white, iris, pupil
    points = afm.resolve_fdps(afm.read_fdp(obj.with_suffix(".fdp")), mesh.parts, mesh.file_index)
    assert len(points.fdps) == 84
    assert points.snapped == {}  # given by vertex, not by position
    assert points.fdps["3.5"][0] == "eye_l" and points.fdps["3.6"][0] == "eye_r"
    assert points.fdps["9.10"][0] == "teeth_upper" and points.fdps["6.1"][0] == "tongue"


def test_summary_fapu_is_what_the_files_give(written):
    _, obj, result = written
    mesh = afm.read_mesh(obj)
    points = afm.resolve_fdps(afm.read_fdp(obj.with_suffix(".fdp")), mesh.parts, mesh.file_index)
    positions = {n: mesh.parts[p].vertices[i].astype(float) for n, (p, i) in points.fdps.items()}
    fapu = afm.measure_fapu(positions)
    printed = dict(re.findall(r"(\w+0) ([\d.]+)", result.output.split("FAPU0 mm:")[1]))
    for name, value in fapu.as_dict().items():
        assert float(printed[name]) == pytest.approx(value, abs=0.006)


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["--vertices", "100"], "between 500 and 100000"),
        (["--vertices", "150000"], "between 500 and 100000"),
        (["-o", "{dir}/head.ply"], "ending in .obj"),
        (["-o", "{dir}/missing/head.obj"], "does not exist"),
        (["-o", "{dir}/folder.obj"], "is a directory"),
    ],
)
def test_mistakes_are_one_line_errors(tmp_path, arguments, message):
    (tmp_path / "folder.obj").mkdir()
    arguments = [a.format(dir=tmp_path) for a in arguments]
    if "-o" not in arguments:
        arguments += ["-o", str(tmp_path / "head.obj")]
    result = CliRunner().invoke(main, ["head", *arguments])
    assert result.exit_code != 0
    assert message in result.output and "Traceback" not in result.output
    assert len(result.output.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["folder.obj"]


def test_a_failed_write_leaves_the_old_files(tmp_path, monkeypatch):
    obj, fdp = tmp_path / "head.obj", tmp_path / "head.fdp"
    obj.write_text("old mesh")
    fdp.write_text("old points")

    def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(afm, "write_fdp", full_disk)
    result = CliRunner().invoke(main, ["head", "-o", str(obj), "--vertices", "500"])
    assert result.exit_code == 1
    assert "No space left on device" in result.output
    assert len(result.output.strip().splitlines()) == 1
    assert obj.read_text() == "old mesh" and fdp.read_text() == "old points"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["head.fdp", "head.obj"]


def test_help_lists_head():
    result = CliRunner().invoke(main, ["--help"])
    assert "head" in result.output and "procedural human head" in result.output
