"""A clip: frames of an `Animator` rendered into a video file and/or a folder of PNGs.

This is the frame loop of ``afmplay``, as a library function for host programs, the batch
runner (`player.batch`) and the benchmarks. It raises library errors (`ClipError`,
`player.video.VideoError`, `player.backend.BackendError`, `OSError`); the commands turn them
into one-line messages.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

from player.animator import Animator
from player.render import Renderer, RenderOptions
from player.video import DEFAULT_PRESET, DEFAULT_QUALITY, Mp4Writer, PngSequenceWriter, open_writer


class ClipError(ValueError):
    """A clip that cannot be made as asked (an empty stream, a start past its end...)."""


def frame_range(
    animator: Animator, start: float = 0.0, end: float | None = None
) -> tuple[int, int]:
    """(first frame, stop frame) of the clip from ``start`` to ``end`` seconds (default: the end).

    Both are rounded to whole frames, so that the audio can be cut at exactly the first frame's
    time; the clip lasts ``(stop - first) / animator.fps`` seconds.
    """
    fps, total, duration = animator.fps, len(animator), animator.duration
    if total == 0:
        raise ClipError("the stream has no frames")
    if end is not None and end <= start:
        raise ClipError(f"end ({end:g} s) must be after start ({start:g} s)")
    first = int(round(start * fps))
    if first >= total:
        raise ClipError(f"start ({start:g} s) is at or past the stream's end ({duration:.3f} s)")
    end_time = duration if end is None else min(end, duration)
    stop = min(total, max(first + 1, math.ceil(end_time * fps - 1e-9)))
    return first, stop


def render_clip(
    animator: Animator,
    first: int,
    stop: int,
    look: Renderer | RenderOptions,
    *,
    output: str | Path | None = None,
    audio: str | Path | None = None,
    frames_dir: str | Path | None = None,
    quality: int = DEFAULT_QUALITY,
    preset: str = DEFAULT_PRESET,
    on_frame: Callable[[int], None] | None = None,
    on_note: Callable[[str], None] | None = None,
) -> int:
    """Render frames ``first`` .. ``stop`` - 1 into ``output`` (.mp4 or .gif) and/or
    ``frames_dir``; returns the number of frames.

    ``look`` is a `Renderer` to draw with (left open, so that a caller rendering many clips of
    one model keeps its window) or the `RenderOptions` of a renderer made for this clip.
    ``on_frame(done)`` is called after each frame (a progress bar; it may raise to stop);
    ``on_note(text)`` receives notes such as an MP4's size made even. The writers publish their
    files only after the last frame: any error, or an interrupt, leaves nothing partial.
    """
    if output is None and frames_dir is None:
        raise ClipError("nothing to write: give an output file, a frames folder, or both")
    if isinstance(look, Renderer):
        return _render_with(animator, first, stop, look, output, audio, frames_dir,
                            quality, preset, on_frame, on_note)  # fmt: skip
    with Renderer(animator.rig, look) as renderer:
        return _render_with(animator, first, stop, renderer, output, audio, frames_dir,
                            quality, preset, on_frame, on_note)  # fmt: skip


def _render_with(
    animator, first, stop, renderer, output, audio, frames_dir, quality, preset, on_frame, on_note
) -> int:
    fps, size = animator.fps, renderer.size
    writers = []
    try:
        if output is not None:
            writer = open_writer(
                output,
                size,
                fps,
                duration=(stop - first) / fps,
                audio=audio,
                audio_start=first / fps,
                quality=quality,
                preset=preset,
            )
            writers.append(writer)
            if isinstance(writer, Mp4Writer) and writer.output_size != size and on_note:
                on_note("MP4 needs even sizes; writing {}x{}".format(*writer.output_size))
        if frames_dir is not None:
            writers.append(PngSequenceWriter(frames_dir, size))
        for done, pose in enumerate(animator.frames(first, stop), start=1):
            image = renderer.render(pose)
            for writer in writers:
                writer.write(image)
            if on_frame is not None:
                on_frame(done)
        for writer in writers:
            writer.close()
    finally:
        for writer in writers:
            writer.abort()
    return stop - first
