"""The ``afmplay`` command: outputs, timing and audio, and a one-line error for every mistake."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner
from rendermodels import (
    ffmpeg_children,
    jaw_stream,
    media_info,
    read_image,
    require_backend,
    write_files,
    write_wav,
)

import fapstream
from player import backend
from player.cli import main

SIZE = "160x120"


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("afmplay")
    face, stream = write_files(folder, stream=jaw_stream(10))  # 10 frames at 25 fps: 0.4 s
    return face, stream


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def play(files, *args):
    require_backend()
    face, stream = files
    result = run(face, stream, "--size", SIZE, *args)
    assert result.exit_code == 0, result.output
    return result


def one_line_error(result, text: str) -> None:
    """Failed, with a single ``Error: ...`` line that contains ``text``, and no traceback."""
    assert result.exit_code != 0
    assert "Traceback" not in result.output
    errors = [line for line in result.output.splitlines() if line.startswith("Error:")]
    assert len(errors) == 1 and text in errors[0], result.output


def partials(folder) -> list[str]:
    return [p.name for p in folder.iterdir() if "partial" in p.name]


# -- outputs ------------------------------------------------------------------------------------


@pytest.mark.slow
def test_mp4_with_audio(files, tmp_path):
    sound = write_wav(tmp_path / "speech.wav", 2.0)  # longer than the stream: cut
    out = tmp_path / "out.mp4"
    result = play(files, "-o", out, "--audio", sound)
    info = media_info(out)
    assert (info.frames, info.width, info.height) == (10, 160, 120)
    assert info.duration == pytest.approx(0.4, abs=0.02)
    assert info.audio and info.audio_time == pytest.approx(0.4, abs=0.05)
    assert "wrote" in result.output and partials(tmp_path) == []


@pytest.mark.slow
def test_short_audio_keeps_the_video_length(files, tmp_path):
    sound = write_wav(tmp_path / "blip.wav", 0.1)
    out = tmp_path / "out.mp4"
    play(files, "-o", out, "--audio", sound, "-q")
    info = media_info(out)
    assert info.frames == 10 and info.duration == pytest.approx(0.4, abs=0.02)
    assert info.audio_time == pytest.approx(0.4, abs=0.05)


@pytest.mark.slow
def test_another_frame_rate_keeps_the_duration(files, tmp_path):
    out = tmp_path / "out.mp4"
    play(files, "-o", out, "--fps", "50", "-q")
    info = media_info(out)
    assert info.frames == 20 and info.duration == pytest.approx(0.4, abs=0.02)


@pytest.mark.slow
def test_start_and_end(files, tmp_path):
    out = tmp_path / "out.mp4"
    sound = write_wav(tmp_path / "s.wav", 1.0)
    play(files, "-o", out, "--start", "0.08", "--end", "0.32", "--audio", sound, "-q")
    info = media_info(out)
    assert info.frames == 6 and info.duration == pytest.approx(0.24, abs=0.02)


@pytest.mark.slow
def test_gif_and_frames_dir(files, tmp_path):
    out, folder = tmp_path / "out.gif", tmp_path / "frames"
    play(files, "-o", out, "--frames-dir", folder, "--camera", "three_quarter_left", "-q")
    assert media_info(out).frames == 10
    pngs = sorted(folder.iterdir())
    assert [p.name for p in pngs] == [f"frame_{i:06d}.png" for i in range(10)]
    first, middle = read_image(pngs[0]), read_image(pngs[5])
    assert first.shape == (120, 160, 3)
    assert np.abs(first.astype(int) - middle.astype(int)).max() > 30  # the jaw moved


@pytest.mark.slow
def test_frames_dir_alone_with_background_and_camera(files, tmp_path):
    folder = tmp_path / "frames"
    play(
        files,
        "--frames-dir",
        folder,
        "--background",
        "#00ff00",
        "--camera",
        "0,0,8:0,0,0:0,1,0:30",
        "--end",
        "0.04",
        "-q",
    )
    (png,) = folder.iterdir()
    image = read_image(png)
    assert tuple(image[0, 0]) == (0, 255, 0)


def test_help_explains():
    result = run("--help")
    assert result.exit_code == 0
    for text in ("Example", "--audio", "shorter", "cut", "libegl1", "profile_left", "WxH"):
        assert text in result.output


# -- mistakes -------------------------------------------------------------------------------------


def test_missing_files(files, tmp_path):
    face, stream = files
    one_line_error(run(tmp_path / "nope.afm", stream, "-o", tmp_path / "o.mp4"), "no such")
    one_line_error(run(face, tmp_path / "nope.fap", "-o", tmp_path / "o.mp4"), "no such")
    result = run(face, stream, "-o", tmp_path / "o.mp4", "--audio", tmp_path / "nope.wav")
    one_line_error(result, "nope.wav: no such audio file")


def test_unreadable_model_and_stream(files, tmp_path):
    face, stream = files
    bad_face = tmp_path / "bad.afm"
    bad_face.write_bytes(b"PK\x03\x04 not really a zip")
    one_line_error(run(bad_face, stream, "-o", tmp_path / "o.mp4"), "bad.afm")
    bad_stream = tmp_path / "bad.fap"
    bad_stream.write_text("2.1 x 25 1\n1 1 1\nthis is not a frame\n")
    one_line_error(run(face, bad_stream, "-o", tmp_path / "o.mp4"), "bad.fap")
    binary = tmp_path / "binary.fap"
    binary.write_bytes(bytes(range(256)) * 4)
    one_line_error(run(face, binary, "-o", tmp_path / "o.mp4"), "binary.fap")
    assert not (tmp_path / "o.mp4").exists()


def test_swapped_arguments_are_recognised(files, tmp_path):
    face, stream = files
    result = run(stream, face, "-o", tmp_path / "o.mp4")
    one_line_error(result, "the face comes first")
    assert not (tmp_path / "o.mp4").exists()


@pytest.mark.slow
def test_a_note_names_the_faps_the_model_does_not_move(files, tmp_path):
    require_backend()
    face, _ = files
    values = np.zeros((5, fapstream.NUM_FAPS), np.int64)
    values[:, fapstream.FAPS["puff_l_cheek"].index] = 300  # the sphere has no such target
    values[:, fapstream.FAPS["open_jaw"].index] = 200
    stream = tmp_path / "cheek.fap"
    fapstream.write(fapstream.FapStream.from_frames(values, fps=25), stream)
    result = run(face, stream, "--size", SIZE, "-o", tmp_path / "o.gif")
    assert result.exit_code == 0, result.output
    notes = [line for line in result.output.splitlines() if "does not move" in line]
    assert len(notes) == 1 and "39 puff_l_cheek" in notes[0] and "open_jaw" not in notes[0]
    quiet = run(face, stream, "--size", SIZE, "-o", tmp_path / "q.gif", "-q")
    assert "does not move" not in quiet.output


def test_bad_output_and_options(files, tmp_path):
    face, stream = files
    one_line_error(run(face, stream, "-o", tmp_path / "o.avi"), "unknown output type '.avi'")
    one_line_error(run(face, stream), "give -o OUTPUT")
    one_line_error(
        run(face, stream, "-o", tmp_path / "o.gif", "--audio", face), "--audio needs an MP4"
    )
    for size, text in (("big", "WIDTHxHEIGHT"), ("640x", "WIDTHxHEIGHT"), ("8x8", "16..8192")):
        one_line_error(run(face, stream, "-o", tmp_path / "o.mp4", "--size", size), text)
    one_line_error(run(face, stream, "-o", tmp_path / "o.mp4", "--camera", "above"), "camera")
    one_line_error(run(face, stream, "-o", tmp_path / "o.mp4", "--background", "zz"), "colour")
    one_line_error(run(face, stream, "-o", tmp_path / "o.mp4", "--fps", "0"), "--fps")
    one_line_error(run(face, stream, "-o", tmp_path / "o.mp4", "--quality", "99"), "--quality")


@pytest.mark.slow
def test_bad_times(files, tmp_path):
    face, stream = files
    out = tmp_path / "o.mp4"
    one_line_error(run(face, stream, "-o", out, "--start", "0.3", "--end", "0.2"), "--end")
    one_line_error(run(face, stream, "-o", out, "--start", "5"), "past the stream's end")


@pytest.mark.slow
def test_empty_stream(files, tmp_path):
    face, _ = files
    empty = tmp_path / "empty.fap"
    fapstream.write(jaw_stream(1)[0:0], empty)
    result = run(face, empty, "-o", tmp_path / "o.mp4")
    assert result.exit_code != 0 and "Traceback" not in result.output


def test_failed_backend(files, tmp_path, monkeypatch):
    face, stream = files

    def broken():
        raise backend.BackendError("no offscreen OpenGL works here (tried egl: crashed)")

    monkeypatch.setattr(backend, "find_backend", broken)
    result = run(face, stream, "-o", tmp_path / "o.mp4")
    one_line_error(result, "no offscreen OpenGL")
    assert not (tmp_path / "o.mp4").exists()


def test_unwritable_output(files, tmp_path):
    require_backend()
    face, stream = files
    result = run(face, stream, "--size", SIZE, "-o", tmp_path / "missing" / "o.mp4")
    one_line_error(result, "missing does not exist")
    result = run(face, stream, "--frames-dir", tmp_path / "missing" / "frames")
    one_line_error(result, "missing does not exist")


@pytest.mark.slow
def test_ctrl_c_leaves_nothing(files, tmp_path, monkeypatch):
    require_backend()
    from player.render import Renderer

    face, stream = files
    real = Renderer.render
    calls = []

    def interrupted(self, pose=None):
        calls.append(1)
        if len(calls) == 4:
            raise KeyboardInterrupt
        return real(self, pose)

    monkeypatch.setattr(Renderer, "render", interrupted)
    out, folder = tmp_path / "o.mp4", tmp_path / "frames"
    result = run(face, stream, "--size", SIZE, "-o", out, "--frames-dir", folder)
    assert result.exit_code == 1 and "Aborted" in result.output
    assert not out.exists() and not folder.exists()
    assert partials(tmp_path) == [] and ffmpeg_children() == []
