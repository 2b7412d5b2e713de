"""Small face models, streams and sounds for the rendering tests (and the render benchmark),
and helpers that read videos and images back with the ffmpeg binary.

`sphere_model` is a ball of skin with two eyes and three targets (open_jaw, viseme aa,
expression joy); `face_like_model` is face-sized (about 10,000 skin triangles, 88 targets) for
speed measurements. `require_backend` skips a test when no offscreen OpenGL works.
"""

from __future__ import annotations

import re
import subprocess
import wave
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

import afm
import fapstream

JAW_REFERENCE = 1000.0  # open_jaw value at which the jaw target applies fully
FAPU = afm.Fapu(IRISD0=0.1, ES0=0.7, ENS0=0.5, MNS0=0.3, MW0=0.6)

# Feature points on the unit ball, by the direction they sit in.
_FEATURE_DIRECTIONS = {
    "2.1": (0.0, -0.8, 0.6),  # chin
    "3.5": (0.35, 0.3, 0.88),  # left eye
    "3.6": (-0.35, 0.3, 0.88),  # right eye
    "8.1": (0.0, -0.35, 0.94),  # upper lip
    "8.2": (0.0, -0.5, 0.87),  # lower lip
    "9.3": (0.0, 0.0, 1.0),  # nose tip
    "11.1": (0.0, 0.95, 0.3),  # hairline
    "10.9": (0.95, 0.0, 0.3),  # left ear
    "10.10": (-0.95, 0.0, 0.3),  # right ear
}


def require_backend():
    """The offscreen OpenGL, or skip the calling test with the probe's reason."""
    from player import backend

    try:
        return backend.find_backend()
    except backend.BackendError as error:
        pytest.skip(f"no offscreen OpenGL: {error}")


def _sphere(radius: float, centre, theta: int, phi: int) -> tuple[np.ndarray, np.ndarray]:
    import pyvista

    ball = pyvista.Sphere(
        radius=radius, center=centre, theta_resolution=theta, phi_resolution=phi
    ).triangulate()
    return np.asarray(ball.points, np.float32), np.asarray(ball.regular_faces, np.int32)


def _eye(name: str, side: float, colors: bool) -> afm.Part:
    vertices, triangles = _sphere(0.15, (0.35 * side, 0.3, 0.82), 24, 16)
    part_colors = None
    if colors:
        direction = vertices - vertices.mean(axis=0)
        facing = direction[:, 2] / np.linalg.norm(direction, axis=1)
        part_colors = np.where((facing > 0.9)[:, None], [20, 60, 30], [240, 240, 235])
    return afm.Part(name, vertices, triangles, role=name, colors=part_colors)


def _nearest(vertices: np.ndarray, direction) -> int:
    d = np.asarray(direction, np.float64)
    return int(np.argmin(np.linalg.norm(vertices - d / np.linalg.norm(d), axis=1)))


def sphere_model(
    theta: int = 40, phi: int = 30, eye_colors: bool = True
) -> afm.AnimatableFaceModel:
    """A unit ball of skin, a left eye with vertex colours (and a right one without), open_jaw."""
    vertices, triangles = _sphere(1.0, (0.0, 0.0, 0.0), theta, phi)
    # open_jaw: the lower front of the ball moves down and forward, fading out towards the top.
    weight = np.clip((-vertices[:, 1] - 0.1) / 0.5, 0, 1) * np.clip(vertices[:, 2] + 0.2, 0, 1)
    deltas = weight[:, None] * np.array([0.0, -0.45, 0.25], np.float32)
    jaw = afm.MorphKey(
        displacements={"skin": afm.Displacement.from_dense(deltas, 1e-6)},
        reference=JAW_REFERENCE,
    )
    aa = afm.MorphTarget({"skin": afm.Displacement.from_dense(deltas / 2, 1e-6)})
    lower = np.clip(-vertices[:, 1], 0, 1)
    widen = (lower * 0.3)[:, None] * vertices * np.array([1.0, 0.0, 0.0], np.float32)
    joy = afm.MorphTarget({"skin": afm.Displacement.from_dense(widen, 1e-6)})
    fdps = {name: ("skin", _nearest(vertices, d)) for name, d in _FEATURE_DIRECTIONS.items()}
    return afm.AnimatableFaceModel(
        parts=[
            afm.Part("skin", vertices, triangles, role="skin"),
            _eye("eye_l", 1.0, eye_colors),
            _eye("eye_r", -1.0, False),
        ],
        fdps=fdps,
        fapu=FAPU,
        fap_targets={3: [jaw]},
        visemes={fapstream.VISEMES["aa"].number: aa},
        expressions={fapstream.EXPRESSIONS["joy"].number: joy},
        head_pivot=np.zeros(3),
    )


_TWO_SIDED = (4, 5, 6, 7, 12, 13, 53, 54, 55)  # FAPs given a key of each sign in face_like_model


def face_like_model(theta: int = 100, phi: int = 52, seed: int = 0) -> afm.AnimatableFaceModel:
    """About 10,000 skin triangles and 88 morph targets, so that a frame costs what a real face's
    does: a key for each low-level FAP but the eyeball and head rotations (59), a second key
    of the other sign for 9 bidirectional ones, the 14 visemes and 6 expressions. Each target is
    a smooth bump of displacement about a random point; the eyes turn rigidly, the head too."""
    rng = np.random.default_rng(seed)
    vertices, triangles = _sphere(1.0, (0.0, 0.0, 0.0), theta, phi)

    def bump() -> afm.Displacement:
        centre = rng.normal(size=3)
        centre /= np.linalg.norm(centre)
        centre[2] = abs(centre[2])  # on the face side
        fall = np.exp(-np.sum((vertices - centre) ** 2, axis=1) / 0.05)
        deltas = fall[:, None] * rng.normal(scale=0.05, size=3).astype(np.float32)
        return afm.Displacement.from_dense(deltas, 1e-4)

    fap_targets = {}
    for number in range(3, 69):
        if number in (23, 24, 25, 26, 48, 49, 50):
            continue  # eyeball and head rotations are rigid
        keys = [afm.MorphKey({"skin": bump()}, reference=500.0)]
        if number in _TWO_SIDED:
            keys.append(afm.MorphKey({"skin": bump()}, reference=-500.0))
        fap_targets[number] = keys
    visemes = {n: afm.MorphTarget({"skin": bump()}) for n in range(1, 15)}
    expressions = {n: afm.MorphTarget({"skin": bump()}) for n in range(1, 7)}
    eyes = [_eye("eye_l", 1.0, True), _eye("eye_r", -1.0, False)]
    rigid = [
        afm.RigidChannel(fap, eye.name, "rotate", axis, 1e-5, tuple(eye.vertices.mean(axis=0)))
        for eye, (yaw, pitch) in zip(eyes, ((23, 25), (24, 26)), strict=True)
        for fap, axis in ((yaw, (0.0, 1.0, 0.0)), (pitch, (1.0, 0.0, 0.0)))
    ]
    fdps = {name: ("skin", _nearest(vertices, d)) for name, d in _FEATURE_DIRECTIONS.items()}
    return afm.AnimatableFaceModel(
        parts=[afm.Part("skin", vertices, triangles, role="skin"), *eyes],
        fdps=fdps,
        fapu=FAPU,
        fap_targets=fap_targets,
        visemes=visemes,
        expressions=expressions,
        rigid=rigid,
        head_pivot=np.array([0.0, -0.8, 0.0]),
    )


def jaw_stream(frames: int, fps: float = 25.0, peak: int = 1000) -> fapstream.FapStream:
    """open_jaw rising from 0 to ``peak`` and back, over ``frames`` frames."""
    values = np.zeros((frames, 68), np.int32)
    values[:, 2] = np.round(peak * np.sin(np.linspace(0, np.pi, frames)))
    mask = np.zeros((frames, 68), bool)
    mask[:, 2] = True
    return fapstream.FapStream.from_frames(values, mask=mask, fps=fps, name="jaw")


def talking_stream(seconds: float, fps: float = 25.0, seed: int = 0) -> fapstream.FapStream:
    """Every low-level FAP moving smoothly, with visemes and an expression, for benchmarks."""
    rng = np.random.default_rng(seed)
    n = int(round(seconds * fps))
    t = np.arange(n)[:, None] / fps
    values = np.round(300 * np.sin(2 * np.pi * rng.uniform(0.3, 2, 68) * t + rng.uniform(0, 6, 68)))
    values[:, 47:50] = np.round(20000 * np.sin(2 * np.pi * 0.2 * t))  # head turning, in AU
    viseme = np.zeros((n, 4), np.int32)
    viseme[:, 0] = 1 + (np.arange(n) // 5) % 14
    viseme[:, 2] = 63
    expression = np.zeros((n, 6), np.int32)
    expression[:, 0], expression[:, 1] = 1, 40
    return fapstream.FapStream.from_frames(
        values.astype(np.int32), fps=fps, viseme=viseme, expression=expression, name="talk"
    )


def write_files(folder: Path, model=None, stream=None) -> tuple[Path, Path]:
    """Save a model and a stream in ``folder``: (face.afm, stream.fap)."""
    face, fap = folder / "face.afm", folder / "stream.fap"
    afm.save(model if model is not None else sphere_model(), face)
    fapstream.write(stream if stream is not None else jaw_stream(10), fap)
    return face, fap


def write_wav(path: Path, seconds: float, rate: int = 16000, tone: float = 440.0) -> Path:
    """A mono 16-bit WAV: a sine tone of ``seconds``."""
    t = np.arange(int(round(seconds * rate))) / rate
    samples = (8000 * np.sin(2 * np.pi * tone * t)).astype("<i2")
    with wave.open(str(path), "wb") as out:
        out.setnchannels(1)
        out.setsampwidth(2)
        out.setframerate(rate)
        out.writeframes(samples.tobytes())
    return path


# -- reading media back (there is no ffprobe: ffmpeg itself decodes and reports) ----------------


@dataclass
class MediaInfo:
    frames: int  # video frames decoded
    width: int
    height: int
    duration: float  # the container's duration, seconds
    video_time: float  # decoded video's end time, seconds
    audio: bool
    audio_time: float  # decoded audio's end time, seconds (0 without audio)


def _ffmpeg() -> str:
    import imageio_ffmpeg

    return imageio_ffmpeg.get_ffmpeg_exe()


def _decode(path: Path, stream: str) -> str:
    done = subprocess.run(
        [_ffmpeg(), "-hide_banner", "-nostdin", "-i", str(path), "-map", stream, "-f", "null", "-"],
        capture_output=True,
        text=True,
        check=True,
    )
    return done.stderr


def _seconds(text: str) -> float:
    hours, minutes, seconds = text.split(":")
    return int(hours) * 3600 + int(minutes) * 60 + float(seconds)


def media_info(path: Path) -> MediaInfo:
    """What a video holds, by decoding it with the ffmpeg binary."""
    log = _decode(path, "0:v:0")
    size = re.search(r"Stream #0:\d+.*?: Video: .*?\b(\d{2,5})x(\d{2,5})\b", log)
    duration = re.search(r"Duration: (\d+:\d+:[\d.]+)", log)
    frames = re.findall(r"frame=\s*(\d+)", log)
    times = re.findall(r"time=(\d+:\d+:[\d.]+)", log)
    audio = re.search(r"Stream #0:\d+.*?: Audio:", log) is not None
    audio_time = 0.0
    if audio:
        audio_times = re.findall(r"time=(\d+:\d+:[\d.]+)", _decode(path, "0:a:0"))
        audio_time = _seconds(audio_times[-1])
    return MediaInfo(
        frames=int(frames[-1]),
        width=int(size.group(1)),
        height=int(size.group(2)),
        duration=_seconds(duration.group(1)) if duration else float("nan"),
        video_time=_seconds(times[-1]) if times else float("nan"),
        audio=audio,
        audio_time=audio_time,
    )


def read_image(path: Path) -> np.ndarray:
    """An image file (PNG, or a video's first frame) as (H, W, 3) uint8, decoded by ffmpeg."""
    log = _decode(path, "0:v:0")
    size = re.search(r"Stream #0:\d+.*?: Video: .*?\b(\d{2,5})x(\d{2,5})\b", log)
    width, height = int(size.group(1)), int(size.group(2))
    done = subprocess.run(
        [
            _ffmpeg(),
            "-nostdin",
            "-loglevel",
            "error",
            "-i",
            str(path),
            "-frames:v",
            "1",
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgb24",
            "-",
        ],
        capture_output=True,
        check=True,
    )
    return np.frombuffer(done.stdout, np.uint8).reshape(height, width, 3)


def ffmpeg_children() -> list[int]:
    """Process ids of ffmpeg processes whose parent is this process."""
    import os

    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        name = stat[stat.index("(") + 1 : stat.rindex(")")]
        parent = int(stat[stat.rindex(")") + 2 :].split()[1])
        if parent == os.getpid() and "ffmpeg" in name:
            found.append(int(entry.name))
    return found
