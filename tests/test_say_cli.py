"""`fapstream say` and `afmplay --say`: the files they write, and a one-line error for each mistake."""

from __future__ import annotations

import wave

import pytest
from click.testing import CliRunner
from rendermodels import media_info, require_backend, write_files

import fapstream
from fapstream.cli import main as fapstream_main
from player.cli import main as afmplay_main


def run(command, *args, stdin: str | None = None):
    return CliRunner().invoke(command, [str(a) for a in args], input=stdin)


def one_line_error(result, text: str) -> None:
    assert result.exit_code != 0
    assert "Traceback" not in result.output
    errors = [line for line in result.output.splitlines() if line.startswith("Error:")]
    assert len(errors) == 1 and text in errors[0], result.output


def test_say_writes_a_strict_stream_and_its_sound(tmp_path):
    fap, wav = tmp_path / "hello.fap", tmp_path / "hello.wav"
    result = run(fapstream_main, "say", "Hello, how are you?", "-o", fap, "--wav", wav)
    assert result.exit_code == 0, result.output
    assert "espeak-ng" in result.output and "visemes" in result.output
    assert fapstream.validate(fap, strict=True) == []
    stream = fapstream.read(fap)
    with wave.open(str(wav), "rb") as sound:
        seconds = sound.getnframes() / sound.getframerate()
    assert 0 <= stream.duration - seconds < 1 / stream.fps


def test_say_reads_standard_input_and_passes_the_options(tmp_path):
    fap = tmp_path / "in.fap"
    options = ("--rate", "120", "--fps", "30", "--liveliness", "--seed", "5", "--voice", "en")
    result = run(fapstream_main, "say", "-", "-o", fap, *options, stdin="Read from a pipe.")
    assert result.exit_code == 0, result.output
    stream = fapstream.read(fap)
    assert stream.fps == 30
    assert stream.mask[:, fapstream.FAPS["close_t_l_eyelid"].index].all()  # liveliness


def test_list_voices():
    result = run(fapstream_main, "say", "--list-voices")
    assert result.exit_code == 0
    languages = {line.split()[0] for line in result.output.splitlines()}
    assert {"en-us", "de", "fr-fr"} <= languages


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["", "-o", "{tmp}/x.fap"], "nothing to say"),
        (["hi", "-o", "{tmp}/x.fap", "--voice", "xx-nowhere"], "no voice 'xx-nowhere'"),
        (["hi", "-o", "{tmp}/missing/x.fap"], "does not exist"),
        (["hi", "-o", "{tmp}/x.fap", "--wav", "{tmp}/missing/x.wav"], "does not exist"),
        (["hi", "-o", "{tmp}/x.fap", "--rate", "10"], "10 is not in the range"),
        (["hi"], "-o OUTPUT.fap"),
        (["-o", "{tmp}/x.fap"], "TEXT"),
    ],
)
def test_say_refuses_bad_input_and_writes_nothing(tmp_path, args, message):
    result = run(fapstream_main, "say", *[a.format(tmp=tmp_path) for a in args])
    one_line_error(result, message)
    assert list(tmp_path.rglob("*")) == [p for p in tmp_path.rglob("*") if p.is_dir()]


@pytest.mark.slow
def test_afmplay_says_a_text_into_a_video_with_its_sound(tmp_path):
    require_backend()
    face, _ = write_files(tmp_path)
    video = tmp_path / "hello.mp4"
    result = run(afmplay_main, face, "--say", "Hello there.", "-o", video, "--size", "160x120")
    assert result.exit_code == 0, result.output
    assert "with its speech" in result.output
    info = media_info(video)
    speech = fapstream.say("Hello there.")
    assert info.audio and abs(info.audio_time - speech.duration) < 0.1
    assert info.frames == len(speech.stream)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["face.afm", "hello.mp4", "stream.fap"]


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["{stream}", "--say", "hi"], "either STREAM.fap or --say"),
        ([], "either STREAM.fap or --say"),
        (["--say", "hi", "--audio", "{stream}"], "leave out --audio"),
        (["--say", "hi", "--voice", "xx-nowhere"], "no voice"),
    ],
)
def test_afmplay_say_mistakes(tmp_path, extra, message):
    face, stream = write_files(tmp_path)
    args = [a.format(stream=stream) for a in extra]
    result = run(afmplay_main, face, *args, "-o", tmp_path / "out.mp4")
    one_line_error(result, message)
    assert not (tmp_path / "out.mp4").exists()
