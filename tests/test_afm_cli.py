import json

from afmmodels import random_model
from click.testing import CliRunner

import afm
from afm.cli import main


def test_info_reports_parts_targets_rigid_and_provenance(tmp_path):
    path = tmp_path / "m.afm"
    afm.save(random_model(0), path)
    result = CliRunner().invoke(main, ["info", str(path)])
    assert result.exit_code == 0, result.output
    assert "part 'skin' (skin): 300 vertices" in result.output
    assert "FAPU0: IRISD0 11" in result.output
    assert "rigid: FAP 23 yaw_l_eyeball rotates 'eye_l'" in result.output
    assert "65 raise_l_ear: the model has no ears" in result.output
    facts = json.loads(CliRunner().invoke(main, ["info", "--json", str(path)]).output)
    assert facts["provenance"]["tool"] == "tests"
    assert {t["fap"] for t in facts["fap_targets"]} == set(random_model(0).fap_targets)
    assert 48 in facts["supported"]


def test_info_on_a_broken_file_is_one_line(tmp_path):
    path = tmp_path / "bad.afm"
    path.write_bytes(b"junk")
    result = CliRunner().invoke(main, ["info", str(path)])
    assert result.exit_code == 1
    assert "bad.afm: not an .afm file" in result.output and "Traceback" not in result.output


def test_help_lists_the_lazy_commands():
    result = CliRunner().invoke(main, ["--help"])
    assert result.exit_code == 0 and "info" in result.output and "snapshot" in result.output
