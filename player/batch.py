"""Rendering many clips at once: `RenderJob`, `read_jobs` (a job file) and `render`.

>>> jobs = read_jobs("jobs.csv", out_dir="clips")                     # doctest: +SKIP
>>> results = render(jobs, workers=2)                                  # doctest: +SKIP
>>> results = render(jobs, client=distributed.Client("tcp://host:8786"))  # doctest: +SKIP

Each worker process keeps the models it has loaded, compiled into rigs, and a renderer (an
offscreen window) for the last looks it drew, so a batch of many clips of one model compiles it
once a worker. A job is one ``afmplay`` run: the same frames come out of both.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import warnings
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from afm.batch import Control, Fields, jobs_from_rows, read_rows, run_jobs
from afm.batch.jobfile import require_file
from player.cameras import Camera, parse_camera
from player.render import ANTI_ALIASING, VIDEO_BACKGROUND, RenderOptions, parse_color, parse_size
from player.video import DEFAULT_PRESET, DEFAULT_QUALITY, PRESETS, output_format

MODELS_KEPT = 4  # rigs a worker keeps (each a few tens of MB at 10,000 vertices)
RENDERERS_KEPT = 2  # offscreen windows a worker keeps


@dataclass(frozen=True)
class RenderJob:
    """One clip: ``face`` playing ``stream`` (or saying ``text``) into ``output`` (.mp4 or .gif)
    and/or ``frames_dir`` (PNGs). The other fields are afmplay's options of the same names."""

    face: Path
    output: Path | None = None
    stream: Path | None = None
    text: str | None = None
    audio: Path | None = None
    frames_dir: Path | None = None
    size: tuple[int, int] = (640, 480)
    camera: str | Camera = "front"
    background: str | tuple[float, float, float] = VIDEO_BACKGROUND
    anti_aliasing: str = "none"
    fps: float | None = None
    start: float = 0.0
    end: float | None = None
    quality: int = DEFAULT_QUALITY
    preset: str = DEFAULT_PRESET
    voice: str | None = None
    rate: int | None = None
    liveliness: bool = False
    seed: int = 0
    line: int = field(default=0, compare=False)

    def __post_init__(self) -> None:
        for name in ("face", "output", "stream", "audio", "frames_dir"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, Path(value))
        if self.output is None and self.frames_dir is None:
            raise ValueError("no output: give output (.mp4 or .gif), frames_dir, or both")
        if (self.stream is None) == (self.text is None):
            raise ValueError("give either stream or text")
        kind = output_format(self.output) if self.output is not None else None
        if self.audio is not None and kind != "mp4":
            raise ValueError("audio needs an .mp4 output")
        if self.audio is not None and self.text is not None:
            raise ValueError("text makes its own sound: leave out audio")
        object.__setattr__(self, "size", parse_size(self.size))
        object.__setattr__(self, "background", parse_color(self.background))
        if self.anti_aliasing not in ANTI_ALIASING:
            raise ValueError(f"anti_aliasing: one of {', '.join(ANTI_ALIASING)}")
        if self.preset not in PRESETS:
            raise ValueError(f"preset: one of {', '.join(PRESETS)}")
        if not 0 <= self.quality <= 51:
            raise ValueError(f"quality: x264's CRF, 0..51, got {self.quality}")
        if self.fps is not None and not 0 < self.fps <= 240:
            raise ValueError(f"fps: above 0 and at most 240, got {self.fps:g}")
        if self.start < 0 or (self.end is not None and self.end <= self.start):
            raise ValueError("start must be >= 0 and end after start")

    @property
    def outputs(self) -> tuple[Path, ...]:
        return tuple(p for p in (self.output, self.frames_dir) if p is not None)

    @property
    def affinity(self) -> str:
        return os.path.abspath(self.face)

    def run(self, control: Control) -> dict:
        """Render the clip (in this process); returns its frame count and notes."""
        from player.animator import Animator
        from player.clip import ClipError, frame_range, render_clip

        notes: list[str] = []
        rig = _rig_of(self.face)
        with tempfile.TemporaryDirectory(prefix="afmplay-batch-") as scratch:
            stream, audio = self._stream_and_audio(Path(scratch), notes)
            animator = Animator(rig, stream, fps=self.fps)
            try:
                first, stop_frame = frame_range(animator, self.start, self.end)
            except ClipError as error:
                raise ClipError(f"{self.stream or 'the speech'}: {error}") from None
            looks = RenderOptions(self.size, self.camera, self.background, self.anti_aliasing)
            frames = render_clip(
                animator,
                first,
                stop_frame,
                _renderer_for(rig, looks),
                output=self.output,
                audio=audio,
                frames_dir=self.frames_dir,
                quality=self.quality,
                preset=self.preset,
                on_frame=lambda done: _frame_done(control, done, stop_frame - first),
                on_note=notes.append,
            )
        details: dict[str, Any] = {"frames": frames, "fps": animator.fps}
        if notes:
            details["notes"] = notes
        return details

    def _stream_and_audio(self, scratch: Path, notes: list[str]):
        import fapstream

        if self.stream is not None:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", fapstream.FapFormatWarning)
                stream = fapstream.read(self.stream)
            notes.extend(str(w.message) for w in caught)
            return stream, self.audio
        from fapstream.speech import say

        options = {k: v for k, v in (("voice", self.voice), ("rate", self.rate)) if v is not None}
        speech = say(self.text, liveliness=self.liveliness, seed=self.seed, **options)
        if self.output is None or output_format(self.output) != "mp4":
            return speech.stream, None
        audio = scratch / "speech.wav"
        speech.write_wav(audio)
        return speech.stream, audio


def _frame_done(control: Control, done: int, total: int) -> None:
    control()
    control.tell(f"frame {done}/{total}")


# -- a job file --------------------------------------------------------------------------------

#: Columns of a render job file: RenderJob's fields; ``model`` is another name for ``face``.
COLUMNS = tuple(f.name for f in fields(RenderJob) if f.name != "line")
_INPUTS = ("face", "stream", "audio")  # files that must be there before anything runs


def read_jobs(
    path: str | os.PathLike, out_dir: str | os.PathLike = ".", check_files: bool = True
) -> list[RenderJob]:
    """The jobs of a CSV or JSON-lines job file (columns: `COLUMNS`). Input paths (face, stream,
    audio) are relative to the job file's folder, outputs to ``out_dir``. Raises
    `afm.batch.JobFileError` listing every bad row by line, before anything is rendered; with
    ``check_files``, a face, stream or audio file that is not there is a bad row too."""
    path = Path(path)
    inputs, outputs = path.parent, Path(out_dir)

    def make(row) -> RenderJob:
        values = Fields(row, COLUMNS, aliases={"model": "face"})
        values.check_columns()
        if values.get("face") is None:
            raise ValueError("no face: give the model (.afm) in column face")
        job = RenderJob(
            face=values.path("face", inputs),
            stream=values.path("stream", inputs),
            audio=values.path("audio", inputs),
            output=values.path("output", outputs),
            frames_dir=values.path("frames_dir", outputs),
            text=values.text("text"),
            size=_parsed(values, "size", parse_size, (640, 480)),
            camera=_parsed(values, "camera", parse_camera, "front"),
            background=_parsed(values, "background", parse_color, VIDEO_BACKGROUND),
            anti_aliasing=values.text("anti_aliasing", "none"),
            fps=values.number("fps", None),
            start=values.number("start", 0.0),
            end=values.number("end", None),
            quality=values.integer("quality", DEFAULT_QUALITY),
            preset=values.text("preset", DEFAULT_PRESET),
            voice=values.text("voice"),
            rate=values.integer("rate", None),
            liveliness=values.flag("liveliness"),
            seed=values.integer("seed", 0),
            line=row.line,
        )
        if check_files:
            for name in _INPUTS:
                if getattr(job, name) is not None:
                    require_file(name, getattr(job, name))
        return job

    return jobs_from_rows(path, read_rows(path), make)


def _parsed(values: Fields, name: str, parse: Callable, default):
    value = values.get(name)
    if value is None:
        return default
    try:
        return parse(value)
    except ValueError as error:
        raise ValueError(f"{name}: {error}") from None
    except (TypeError, AttributeError):  # JSON's other types: a number, a list, an object
        raise ValueError(f"{name}: {value!r} is not understood") from None


#: Render jobs here (``workers`` processes, default: the CPUs) or on the Dask cluster of ``client``
#: (a `distributed.Client`; its workers must see the same files): `afm.batch.run_jobs`, since each
#: job renders itself. One `afm.batch.JobResult` a job, in order.
render = run_jobs


# -- what a worker keeps between jobs ----------------------------------------------------------

_RIGS: OrderedDict[tuple, Any] = OrderedDict()
_RENDERERS: OrderedDict[tuple, Any] = OrderedDict()


def _rig_of(face: Path):
    """The compiled rig of ``face``, from this worker's cache while the file is unchanged."""
    import afm
    from player.blend import Rig

    status = face.stat()
    key = (os.path.abspath(face), status.st_mtime_ns, status.st_size)
    if key in _RIGS:
        _RIGS.move_to_end(key)
        return _RIGS[key]
    rig = Rig(afm.load(face))
    _RIGS[key] = rig
    while len(_RIGS) > MODELS_KEPT:
        _RIGS.popitem(last=False)
        # renderers of a forgotten rig go with it
        for stale in [k for k in _RENDERERS if k[0] not in {id(r) for r in _RIGS.values()}]:
            _close(_RENDERERS.pop(stale))
    return rig


def _renderer_for(rig, looks: RenderOptions):
    """A renderer of ``rig`` with ``looks``: the same window as the last job's when they agree."""
    from player.render import Renderer

    key = (id(rig), looks)
    if key in _RENDERERS:
        _RENDERERS.move_to_end(key)
        return _RENDERERS[key]
    renderer = Renderer(rig, looks)
    _RENDERERS[key] = renderer
    while len(_RENDERERS) > RENDERERS_KEPT:
        _close(_RENDERERS.popitem(last=False)[1])
    return renderer


def _close(renderer) -> None:
    with contextlib.suppress(Exception):
        renderer.close()
