"""The writers: MP4 (with audio in sync), GIF, PNG; outputs that appear only when complete.

No OpenGL needed: the frames are made with numpy. Videos are decoded back with the ffmpeg
binary (there is no ffprobe).
"""

from __future__ import annotations

import numpy as np
import pytest
from rendermodels import ffmpeg_children, media_info, read_image, write_wav

from player.video import (
    GifWriter,
    Mp4Writer,
    PngSequenceWriter,
    UnsupportedFormatError,
    VideoError,
    encode_png,
    open_writer,
    output_format,
    write_png,
)

W, H = 160, 120


def frames(n: int, width: int = W, height: int = H):
    """Frames that differ (a bar moving across a gradient), so the encoder cannot cheat."""
    ramp = np.linspace(0, 255, width, dtype=np.uint8)[None, :, None]
    for i in range(n):
        image = np.broadcast_to(ramp, (height, width, 3)).copy()
        image[:, (i * 7) % width] = (255, 40, 40)
        yield image


def leftovers(folder):
    return sorted(p.name for p in folder.iterdir() if "partial" in p.name)


def test_mp4_frames_size_duration(tmp_path):
    out = tmp_path / "a.mp4"
    with Mp4Writer(out, (W, H), 25, duration=1.0) as writer:
        for image in frames(25):
            writer.write(image)
    info = media_info(out)
    assert (info.frames, info.width, info.height) == (25, W, H)
    assert info.duration == pytest.approx(1.0, abs=0.02) and not info.audio
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize("sound_seconds", [3.0, 0.3])
def test_mp4_audio_fits_the_video(tmp_path, sound_seconds):
    """A longer sound is cut at the video's end; a shorter one is padded with silence."""
    sound = write_wav(tmp_path / "s.wav", sound_seconds)
    out = tmp_path / "a.mp4"
    with Mp4Writer(out, (W, H), 30, duration=1.0, audio=sound) as writer:
        for image in frames(30):
            writer.write(image)
    info = media_info(out)
    assert info.frames == 30 and info.audio
    assert info.duration == pytest.approx(1.0, abs=0.03)
    assert info.audio_time == pytest.approx(1.0, abs=0.05)


def test_mp4_audio_starts_where_asked(tmp_path):
    sound = write_wav(tmp_path / "s.wav", 1.0)
    out = tmp_path / "a.mp4"
    with Mp4Writer(out, (W, H), 25, duration=1.0, audio=sound, audio_start=0.6) as writer:
        for image in frames(25):
            writer.write(image)
    info = media_info(out)
    assert info.audio and info.duration == pytest.approx(1.0, abs=0.03)


def test_mp4_odd_size_is_cropped_to_even(tmp_path):
    out = tmp_path / "odd.mp4"
    with Mp4Writer(out, (W + 1, H + 1), 25) as writer:
        assert writer.output_size == (W, H)
        for image in frames(5, W + 1, H + 1):
            writer.write(image)
    info = media_info(out)
    assert (info.width, info.height, info.frames) == (W, H, 5)


def test_mp4_options_are_checked(tmp_path):
    with pytest.raises(ValueError, match="CRF"):
        Mp4Writer(tmp_path / "a.mp4", (W, H), 25, quality=60)
    with pytest.raises(ValueError, match="preset"):
        Mp4Writer(tmp_path / "a.mp4", (W, H), 25, preset="warp")


def test_gif(tmp_path):
    out = tmp_path / "a.gif"
    with GifWriter(out, (W, H), 25) as writer:
        for image in frames(10):
            writer.write(image)
    info = media_info(out)
    assert (info.frames, info.width, info.height) == (10, W, H)
    assert out.read_bytes()[:6] == b"GIF89a"
    first = read_image(out).astype(int)
    assert np.abs(first - next(frames(1)).astype(int)).mean() < 12  # 256 colours, close enough


def test_png_round_trip(tmp_path):
    rng = np.random.default_rng(1)
    image = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    path = tmp_path / "a.png"
    write_png(path, image)
    np.testing.assert_array_equal(read_image(path), image)
    assert encode_png(image)[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ValueError):
        encode_png(np.zeros((4, 4), np.uint8))


def test_png_sequence_appears_only_when_complete(tmp_path):
    folder = tmp_path / "frames"
    writer = PngSequenceWriter(folder, (W, H))
    for image in frames(3):
        writer.write(image)
    assert not folder.exists()
    writer.close()
    assert sorted(p.name for p in folder.iterdir()) == [f"frame_00000{i}.png" for i in range(3)]
    assert leftovers(tmp_path) == []
    # A second run replaces an earlier run's frames (and only those).
    with PngSequenceWriter(folder, (W, H)) as again:
        again.write(next(frames(1)))
    assert sorted(p.name for p in folder.iterdir()) == ["frame_000000.png"]
    (folder / "notes.txt").write_text("mine")
    with pytest.raises(FileExistsError, match="not a folder of afmplay frames"):
        PngSequenceWriter(folder, (W, H))


@pytest.mark.parametrize("interrupt", [RuntimeError, KeyboardInterrupt])
@pytest.mark.parametrize("suffix", [".mp4", ".gif"])
def test_an_interrupted_video_leaves_nothing(tmp_path, interrupt, suffix):
    out = tmp_path / f"a{suffix}"
    out_before = tmp_path / f"b{suffix}"
    out_before.write_bytes(b"an earlier video")
    for target in (out, out_before):
        with pytest.raises(interrupt), open_writer(target, (W, H), 25, duration=1.0) as writer:
            for i, image in enumerate(frames(20)):
                writer.write(image)
                if i == 5:
                    raise interrupt()
        assert writer._process.poll() is not None  # ffmpeg killed and reaped
    assert not out.exists()
    assert out_before.read_bytes() == b"an earlier video"  # untouched
    assert leftovers(tmp_path) == []
    assert ffmpeg_children() == []


def test_an_interrupted_png_sequence_leaves_nothing(tmp_path):
    folder = tmp_path / "frames"
    with pytest.raises(KeyboardInterrupt), PngSequenceWriter(folder, (W, H)) as writer:
        writer.write(next(frames(1)))
        raise KeyboardInterrupt
    assert not folder.exists() and leftovers(tmp_path) == []


def test_ffmpeg_failure_is_a_clear_error(tmp_path):
    bad_sound = tmp_path / "noise.wav"
    bad_sound.write_bytes(b"this is not a sound file" * 10)
    out = tmp_path / "a.mp4"
    with (
        pytest.raises(VideoError, match="noise.wav: ffmpeg cannot read it") as caught,
        Mp4Writer(out, (W, H), 25, duration=1.0, audio=bad_sound) as writer,
    ):
        for image in frames(200):
            writer.write(image)
    assert "\n" not in str(caught.value)
    assert not out.exists() and leftovers(tmp_path) == [] and ffmpeg_children() == []


def test_a_sound_without_audio_is_named(tmp_path):
    silent = tmp_path / "silent.mp4"
    with Mp4Writer(silent, (W, H), 25) as writer:
        writer.write(next(frames(1)))
    with (
        pytest.raises(VideoError, match="silent.mp4: has no audio stream"),
        Mp4Writer(tmp_path / "a.mp4", (W, H), 25, duration=1.0, audio=silent) as writer,
    ):
        for image in frames(200):
            writer.write(image)


def test_frames_are_checked(tmp_path):
    with (
        pytest.raises(ValueError, match="frames must be"),
        Mp4Writer(tmp_path / "a.mp4", (W, H), 25) as writer,
    ):
        writer.write(np.zeros((H, W, 4), np.uint8))
    assert leftovers(tmp_path) == []


def test_output_formats():
    assert output_format("x.MP4") == "mp4" and output_format("x.gif") == "gif"
    for bad in ("x.avi", "x", "x.png"):
        with pytest.raises(UnsupportedFormatError, match="afmplay writes"):
            output_format(bad)
