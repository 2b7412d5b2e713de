import json

from click.testing import CliRunner
from fapfiles import fap_text

import fapstream
from fapstream.cli import main

BASIC = [(0, {3: 100, 31: -20}), (1, {3: 200, 31: -40})]


def run(*args):
    return CliRunner().invoke(main, list(args))


def test_info_text_and_json(tmp_path):
    path = tmp_path / "a.fap"
    path.write_text("# a comment\n" + fap_text(BASIC, header="2.1 my take 25 {n}"))
    result = run("info", str(path))
    assert result.exit_code == 0, result.output
    assert "2 frames at 25 fps" in result.output
    assert "open_jaw" in result.output and "raise_l_i_eyebrow" in result.output
    assert "comment" in result.output
    result = run("info", "--json", str(path))
    facts = json.loads(result.output)
    assert facts["frames"] == 2 and facts["name"] == "my take"
    assert {"fap": 3, "name": "open_jaw", "min": 100, "max": 200} in facts["animated"]


def test_validate_exit_status(tmp_path):
    good = tmp_path / "good.fap"
    good.write_text(fap_text(BASIC))
    assert run("validate", "--strict", str(good)).exit_code == 0
    variant = tmp_path / "variant.fap"
    variant.write_text("# hello\n" + fap_text(BASIC))
    assert run("validate", str(variant)).exit_code == 0
    strict = run("validate", "--strict", str(variant))
    assert strict.exit_code == 1 and "variant.fap:1" in strict.output
    bad = tmp_path / "bad.fap"
    bad.write_text(fap_text(BASIC).replace("1 200 -40", "1 2x0 -40").replace("0 100 -20", "0 100"))
    result = run("validate", str(bad))
    assert result.exit_code == 1
    assert "bad.fap:3:" in result.output and "bad.fap:5:" in result.output  # every problem


def test_validate_notes_values_outside_the_usual_range(tmp_path):
    path = tmp_path / "wide.fap"
    path.write_text(fap_text([(0, {19: 5000})]))
    result = run("validate", str(path))
    assert result.exit_code == 0 and "outside its usual range" in result.output
    assert run("validate", "--strict", str(path)).exit_code == 1


def test_convert_writes_the_standard_form(tmp_path):
    source = tmp_path / "in.fap"
    source.write_text(fap_text(BASIC, flags=69, newline="\r\n", header=None))
    target = tmp_path / "out.fap"
    result = run("convert", str(source), str(target))
    assert result.exit_code == 0, result.output
    assert fapstream.validate(target, strict=True) == []
    assert fapstream.read(target).values.tolist() == fapstream.read(source).values.tolist()


def test_errors_are_one_line_and_non_zero(tmp_path):
    result = run("info", str(tmp_path / "missing.fap"))
    assert result.exit_code != 0 and "missing.fap" in result.output
    assert "Traceback" not in result.output
    broken = tmp_path / "broken.fap"
    broken.write_text("2.1 x 25 1\n1 1 1\n")
    result = run("info", str(broken))
    assert result.exit_code == 1 and "broken.fap:2" in result.output
    result = run("convert", str(broken), str(tmp_path / "out.fap"))
    assert result.exit_code == 1 and not (tmp_path / "out.fap").exists()
    assert run("bogus").exit_code == 2
