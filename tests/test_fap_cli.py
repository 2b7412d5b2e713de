import gzip
import json

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import ROOT, corpus_files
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


def test_validate_notes_values_outside_the_usual_range_without_failing(tmp_path):
    # The usual ranges are the encoders' defaults, not the standard's limits: a note, never a
    # failure, so that a converted file with the source's own values passes --strict.
    path = tmp_path / "wide.fap"
    path.write_text(fap_text([(0, {19: 5000})]))
    for options in ((), ("--strict",)):
        result = run("validate", *options, str(path))
        assert result.exit_code == 0 and "outside its usual range" in result.output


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


def convert(tmp_path, text: str | bytes, *options: str):
    source = tmp_path / "in.fap"
    source.write_bytes(text if isinstance(text, bytes) else text.encode())
    target = tmp_path / "out.fap"
    result = run("convert", *options, str(source), str(target))
    assert result.exit_code == 0, result.output
    assert run("validate", "--strict", str(target)).exit_code == 0, target.read_text()[:300]
    return fapstream.read(source), fapstream.read(target), result


def test_convert_gives_a_one_word_name_and_frames_from_0_and_plays_the_same(tmp_path):
    frames = [(1, {3: 100}), (2, {4: 5}), (5, {3: 300})]
    source, target, result = convert(tmp_path, fap_text(frames, header="2.1 my take 25 {n}"))
    assert target.name == "my_take"
    assert target.frame_numbers.tolist() == [0, 1, 2, 3, 4]
    assert not target.mask[2:4].any()  # the skipped frames transmit nothing...
    assert target.held().values[2:4].tolist() == [target.held().values[1].tolist()] * 2
    # ... so the stream plays the same: each source frame at its time holds the same values
    assert np.array_equal(target.held().values[source.frame_numbers - 1], source.held().values)
    assert target.duration == source.duration
    assert (
        "renumbered" in result.output and "filled" in result.output and "my_take" in result.output
    )


def test_convert_scales_version_20_by_default_and_says_so(tmp_path):
    text = fap_text([(0, {3: 400}), (1, {3: 410})], header="2.0 v 10 {n}")
    _, target, result = convert(tmp_path, text)
    assert target.values[:, 2].tolist() == [20, 20] and target.version == "2.1"
    assert "divided by 20" in result.output
    _, kept, result = convert(tmp_path, text, "--no-v20-scaling")
    assert kept.values[:, 2].tolist() == [400, 410]
    assert "20 times stronger" in result.output
    assert "--v20-scaling / --no-v20-scaling" in run("convert", "--help").output


def test_convert_refuses_gaps_too_long_to_fill(tmp_path):
    source = tmp_path / "in.fap"
    source.write_text(fap_text([(0, {3: 1}), (10**12, {3: 2})], header="2.1 x 25 2"))
    result = run("convert", str(source), str(tmp_path / "out.fap"))
    assert result.exit_code == 1 and "too many to fill" in result.output
    assert not (tmp_path / "out.fap").exists()


FILES = sorted((ROOT / "samples").glob("*.fap")) + corpus_files("fap", "*/*.fap")


@pytest.mark.parametrize("path", FILES, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_convert_output_of_every_sample_and_corpus_file_passes_validate_strict(path, tmp_path):
    source, target, _ = convert(tmp_path, path.read_bytes())
    assert np.array_equal(
        target.held().values[source.frame_numbers - source.frame_numbers[0]], source.held().values
    )


def test_info_names_cr_line_ends(tmp_path):
    path = tmp_path / "mac.fap"
    path.write_bytes(fap_text(BASIC).replace("\n", "\r").encode())
    result = run("info", str(path))
    assert result.exit_code == 0, result.output
    assert "2 frames" in result.output
    assert "CR line ends (old Mac)" in result.output and "CRLF" not in result.output


@pytest.mark.parametrize(
    ("data", "words"),
    [
        (fap_text(BASIC).encode("utf-16"), "UTF-16 text: save it as UTF-8"),
        (fap_text(BASIC).encode("utf-16-le"), "UTF-16 text: save it as UTF-8"),
        (gzip.compress(fap_text(BASIC).encode()), "compressed (gzip) file"),
    ],
    ids=["utf-16", "utf-16-le", "gzip"],
)
def test_every_command_names_utf16_and_gzip_files(tmp_path, data, words):
    path = tmp_path / "odd.fap"
    path.write_bytes(data)
    for command in (["info"], ["validate"], ["convert"]):
        extra = [str(tmp_path / "out.fap")] if command == ["convert"] else []
        result = run(*command, str(path), *extra)
        assert result.exit_code == 1, result.output
        assert f"odd.fap: {words}" in result.output and "Traceback" not in result.output
        assert "\\x" not in result.output  # no garbled bytes


def test_every_command_gives_one_line_for_numbers_too_big(tmp_path):
    path = tmp_path / "big.fap"
    path.write_text(fap_text([(0, {3: 1})], viseme={0: [2**40, 0, 0, 0]}))
    for command in ("info", "validate"):
        result = run(command, str(path))
        assert result.exit_code == 1 and "big.fap:3: viseme_select1" in result.output
        assert result.exception is None or isinstance(result.exception, SystemExit)
