"""Writers for rendered frames: MP4 (H.264, with audio), animated GIF, PNG sequences.

Every writer takes (H, W, 3) uint8 frames one at a time and makes its output appear only when
complete: it writes to a temporary file (or folder) beside the target and renames it on `close`.
`abort` (also what leaving a ``with`` block by an exception does, Ctrl-C included) kills the
encoder, waits for it and removes the temporary output, so nothing half-written is left behind.

MP4 and GIF go through the ffmpeg binary that imageio-ffmpeg ships: raw RGB frames are streamed
to its stdin, so memory does not grow with the video's length.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import struct
import subprocess
import tempfile
import zlib
from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

import numpy as np

from fapstream.atomic import atomic_output, temporary_path

#: Output file suffix -> format name.
FORMATS = {".mp4": "mp4", ".gif": "gif"}

#: x264 presets, fastest first.
PRESETS = (
    "ultrafast",
    "superfast",
    "veryfast",
    "faster",
    "fast",
    "medium",
    "slow",
    "slower",
    "veryslow",
)
DEFAULT_QUALITY = 20  # x264 CRF: 0 lossless .. 51 worst; 18-23 look clean on rendered faces
WORST_QUALITY = 51  # the top of x264's CRF scale
# Seconds to let ffmpeg finish writing its error once it stopped reading our frames.
FAILED_EXIT_WAIT = 10
DEFAULT_PRESET = "veryfast"
AUDIO_BITRATE = "128k"
FRAME_PATTERN = "frame_{:06d}.png"
_UNREADABLE = re.compile(r"^Error opening input file (.+?)\.?$")
_PREFIX = re.compile(r"^\[[^\]]*@ 0x[0-9a-f]+\]\s*")  # ffmpeg's "[in#1 @ 0x5646...] "


class VideoError(RuntimeError):
    """The encoder failed (the message carries ffmpeg's own reason)."""


class UnsupportedFormatError(ValueError):
    """An output whose suffix names no format that afmplay writes."""


def output_format(path: str | os.PathLike) -> str:
    """``"mp4"`` or ``"gif"`` from the suffix; raises `UnsupportedFormatError` otherwise."""
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        known = ", ".join(FORMATS)
        raise UnsupportedFormatError(
            f"{path}: unknown output type {suffix or '(no suffix)'!r}; afmplay writes {known} "
            "(and PNG frames with --frames-dir)"
        )
    return FORMATS[suffix]


def ffmpeg_exe() -> str:
    """The ffmpeg binary bundled with imageio-ffmpeg."""
    try:
        import imageio_ffmpeg

        return imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError) as error:
        raise VideoError(f"cannot find ffmpeg (install imageio-ffmpeg): {error}") from None


class FrameWriter:
    """Base of the writers: ``write`` frames, then ``close`` (output appears) or ``abort``."""

    size: tuple[int, int]  # (width, height) of the frames it takes

    def write(self, frame: np.ndarray) -> None:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError

    def abort(self) -> None:
        raise NotImplementedError

    def _check(self, frame: np.ndarray) -> np.ndarray:
        width, height = self.size
        if frame.shape != (height, width, 3) or frame.dtype != np.uint8:
            raise ValueError(
                f"frames must be ({height}, {width}, 3) uint8, got {frame.shape} {frame.dtype}"
            )
        return np.ascontiguousarray(frame)

    def __enter__(self) -> FrameWriter:
        return self

    def __exit__(self, kind, error, traceback) -> None:
        if kind is None:
            self.close()
        else:
            self.abort()


class _FfmpegWriter(FrameWriter):
    """Streams raw RGB frames to an ffmpeg process that writes ``path`` via a temporary file."""

    def __init__(
        self,
        path: str | os.PathLike,
        size: tuple[int, int],
        fps: float,
        inputs: list[str],
        outputs: list[str],
    ) -> None:
        self.path = Path(path)
        self.size = (int(size[0]), int(size[1]))
        self.fps = float(fps)
        self.frames = 0
        self._partial = temporary_path(self.path)
        # ffmpeg's messages go to a file, not a pipe, so that a chatty ffmpeg cannot block.
        self._log = tempfile.TemporaryFile()  # noqa: SIM115 (closed by abort)
        width, height = self.size
        command = [
            ffmpeg_exe(),
            "-hide_banner",
            "-nostats",
            "-loglevel",
            "error",
            "-y",
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgb24",
            "-s",
            f"{width}x{height}",
            "-framerate",
            f"{self.fps!r}",
            "-i",
            "pipe:0",
            *inputs,
            *outputs,
            str(self._partial),
        ]
        try:
            # Its own session: a Ctrl-C in the terminal reaches only us, and we stop ffmpeg
            # (abort), so an interrupted run always ends the same way.
            self._process = subprocess.Popen(
                command,
                stdin=subprocess.PIPE,
                stdout=subprocess.DEVNULL,
                stderr=self._log,
                start_new_session=True,
            )
        except OSError as error:
            self._log.close()
            raise VideoError(f"cannot start ffmpeg: {error}") from None

    def write(self, frame: np.ndarray) -> None:
        frame = self._check(frame)
        try:
            self._process.stdin.write(frame.data)
        except OSError:  # BrokenPipeError: ffmpeg stopped reading because it failed
            with contextlib.suppress(subprocess.TimeoutExpired):
                self._process.wait(timeout=FAILED_EXIT_WAIT)
            message = self._failure()
            self.abort()
            raise VideoError(message) from None
        self.frames += 1

    def close(self) -> None:
        try:
            with contextlib.suppress(OSError):
                self._process.stdin.close()
            if self._process.wait() != 0:
                raise VideoError(self._failure())
            if self.frames == 0:
                raise VideoError(f"{self.path}: no frames to write")
            os.replace(self._partial, self.path)
        finally:
            self.abort()

    def abort(self) -> None:
        """Stop ffmpeg (kill, then wait, so no process is left) and remove the partial file."""
        process = self._process
        if process.poll() is None:
            process.kill()
        with contextlib.suppress(OSError):
            process.stdin.close()
        process.wait()
        with contextlib.suppress(FileNotFoundError):
            self._partial.unlink()
        self._log.close()

    def _failure(self) -> str:
        """ffmpeg's reason in one line: its first and last error lines, naming the output."""
        lines = [_PREFIX.sub("", line).strip() for line in self._log_lines()]
        lines = [line for line in lines if line]
        if not lines:
            return f"{self.path}: ffmpeg failed (exit status {self._process.returncode})"
        for line in lines:
            unreadable = _UNREADABLE.match(line)
            if unreadable and unreadable.group(1) != "pipe:0":
                return f"{unreadable.group(1)}: ffmpeg cannot read it: {lines[0]}"
        reason = lines[0] if len(lines) == 1 else f"{lines[0]} ... {lines[-1]}"
        return f"{self.path}: ffmpeg failed: {reason}"

    def _log_lines(self) -> list[str]:
        try:
            self._log.seek(0)
            return self._log.read().decode("utf-8", "replace").strip().splitlines()
        except (OSError, ValueError):
            return []

    def __del__(self) -> None:
        with contextlib.suppress(Exception):
            self.abort()


class Mp4Writer(_FfmpegWriter):
    """H.264 (yuv420p) MP4, with an audio track muxed in if ``audio`` (WAV, MP3...) is given.

    ``duration`` is the video's length in seconds (frames / fps); the audio is read from
    ``audio_start`` seconds on and fitted to it: cut at the video's end when longer, followed by
    silence when shorter. yuv420p needs even sizes: an odd width or height loses its last column
    or row (``output_size`` says what is written). ``quality`` is x264's CRF (lower is better).
    """

    def __init__(
        self,
        path: str | os.PathLike,
        size: tuple[int, int],
        fps: float,
        *,
        duration: float | None = None,
        audio: str | os.PathLike | None = None,
        audio_start: float = 0.0,
        quality: int = DEFAULT_QUALITY,
        preset: str = DEFAULT_PRESET,
    ) -> None:
        if not 0 <= int(quality) <= WORST_QUALITY:
            raise ValueError(f"quality (CRF) must be 0..{WORST_QUALITY}, got {quality}")
        if preset not in PRESETS:
            raise ValueError(f"preset must be one of {', '.join(PRESETS)}, got {preset!r}")
        width, height = int(size[0]), int(size[1])
        self.output_size = (width - width % 2, height - height % 2)
        if min(self.output_size) < 2:
            raise ValueError(f"an MP4 needs at least 2x2 pixels, got {width}x{height}")
        inputs, outputs = [], ["-map", "0:v:0"]
        if self.output_size != (width, height):
            outputs += ["-vf", "crop=trunc(iw/2)*2:trunc(ih/2)*2:0:0"]
        outputs += [
            "-c:v",
            "libx264",
            "-preset",
            preset,
            "-crf",
            str(int(quality)),
            "-pix_fmt",
            "yuv420p",
        ]
        if audio is not None:
            if audio_start > 0:
                inputs += ["-ss", f"{audio_start:.6f}"]
            inputs += ["-i", os.fspath(audio)]
            # apad: silence after a short sound; -t below cuts a long one at the video's end.
            outputs += ["-map", "1:a:0", "-c:a", "aac", "-b:a", AUDIO_BITRATE, "-af", "apad"]
            if duration is None:
                raise ValueError("an MP4 with audio needs the video's duration")
        if duration is not None:
            outputs += ["-t", f"{duration:.6f}"]
        outputs += ["-movflags", "+faststart", "-f", "mp4"]
        self.audio = None if audio is None else Path(audio)
        super().__init__(path, (width, height), fps, inputs, outputs)

    def _failure(self) -> str:
        if self.audio is not None and any("matches no streams" in x for x in self._log_lines()):
            return f"{self.audio}: has no audio stream"
        return super()._failure()


class GifWriter(_FfmpegWriter):
    """Animated GIF, looping. Each frame gets its own 256-colour palette (palettegen in
    single-frame mode), so nothing is buffered and the smooth shading of a face keeps its
    gradients. Frame delays are in hundredths of a second; ffmpeg alternates them to keep time
    at rates such as 30 fps."""

    def __init__(self, path: str | os.PathLike, size: tuple[int, int], fps: float) -> None:
        palette = (
            "split[a][b];[a]palettegen=stats_mode=single:reserve_transparent=0[p];"
            "[b][p]paletteuse=new=1:dither=bayer:bayer_scale=4"
        )
        outputs = ["-map", "0:v:0", "-vf", palette, "-loop", "0", "-f", "gif"]
        super().__init__(path, size, fps, [], outputs)


# -- PNG -----------------------------------------------------------------------------------------


def encode_png(image: np.ndarray, level: int = 3) -> bytes:
    """PNG bytes of an (H, W, 3) uint8 image (8-bit RGB; every row uses the 'Up' filter, which
    suits rendered pictures: rows change little from one to the next)."""
    image = np.ascontiguousarray(image, dtype=np.uint8)
    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"a PNG image must be (H, W, 3) uint8, got {image.shape}")
    height, width, _ = image.shape
    rows = np.empty((height, 1 + 3 * width), np.uint8)
    rows[:, 0] = 2  # filter type Up
    flat = image.reshape(height, 3 * width)
    rows[0, 1:] = flat[0]
    np.subtract(flat[1:], flat[:-1], out=rows[1:, 1:])  # uint8: wraps modulo 256, as PNG wants

    def chunk(kind: bytes, data: bytes) -> bytes:
        body = kind + data
        return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body))

    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", header)
        + chunk(b"IDAT", zlib.compress(rows.tobytes(), level))
        + chunk(b"IEND", b"")
    )


def write_png(path: str | os.PathLike, image: np.ndarray) -> None:
    """Write one PNG atomically."""
    data = encode_png(image)
    with atomic_output(path, binary=True) as handle:
        handle.write(data)


def _only_frames(folder: Path) -> bool:
    return all(entry.is_file() and _is_frame_name(entry.name) for entry in folder.iterdir())


def _is_frame_name(name: str) -> bool:
    return name.startswith("frame_") and name.endswith(".png") and name[6:-4].isdigit()


class PngSequenceWriter(FrameWriter):
    """``frame_000000.png``, ``frame_000001.png``... in ``folder``.

    The frames go into a temporary folder beside it, which replaces ``folder`` on `close`. A
    ``folder`` that exists must be empty or hold only such frames (an earlier run's): anything
    else is refused, so no file of the user's is ever deleted. PNGs are compressed in a worker
    thread (zlib lets go of the GIL), overlapping the rendering of the next frames.
    """

    PENDING = 4  # frames queued for the worker at most: bounds memory

    def __init__(self, folder: str | os.PathLike, size: tuple[int, int]) -> None:
        self.folder = Path(folder)
        self.size = (int(size[0]), int(size[1]))
        self.frames = 0
        if self.folder.exists() and not (self.folder.is_dir() and _only_frames(self.folder)):
            raise FileExistsError(
                f"{self.folder}: exists and is not a folder of afmplay frames; "
                "remove it or choose another"
            )
        self._partial = temporary_path(self.folder)
        shutil.rmtree(self._partial, ignore_errors=True)  # our own leftover name, if any
        self._partial.mkdir()
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="png")
        self._pending: deque[Future] = deque()

    def write(self, frame: np.ndarray) -> None:
        frame = self._check(frame).copy()  # the caller may reuse its array
        path = self._partial / FRAME_PATTERN.format(self.frames)
        self._pending.append(self._pool.submit(_write_png_file, path, frame))
        self.frames += 1
        while len(self._pending) > self.PENDING:
            self._pending.popleft().result()  # re-raises the worker's error, if any

    def close(self) -> None:
        try:
            while self._pending:
                self._pending.popleft().result()
            if self.folder.exists():
                old = self.folder.with_name(self._partial.name + ".old")
                os.replace(self.folder, old)
                os.replace(self._partial, self.folder)
                shutil.rmtree(old, ignore_errors=True)
            else:
                os.replace(self._partial, self.folder)
        finally:
            self.abort()

    def abort(self) -> None:
        for future in self._pending:
            future.cancel()
        self._pool.shutdown(wait=True)
        self._pending.clear()
        shutil.rmtree(self._partial, ignore_errors=True)


def _write_png_file(path: Path, frame: np.ndarray) -> None:
    path.write_bytes(encode_png(frame))


def open_writer(
    path: str | os.PathLike, size: tuple[int, int], fps: float, **mp4_options
) -> FrameWriter:
    """The writer for ``path``'s format (`output_format`); ``mp4_options`` go to `Mp4Writer`."""
    kind = output_format(path)
    if kind == "gif":
        return GifWriter(path, size, fps)
    return Mp4Writer(path, size, fps, **mp4_options)
