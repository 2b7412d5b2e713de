"""The ``afmplay`` command: play a FAP stream on a face model into a video, offscreen.

Everything heavy (VTK, the model, the encoder) is loaded inside the command, so that ``--help``
and option errors answer at once. Library errors become one-line `click.ClickException` s here.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
import warnings
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import click
import numpy as np

from fapstream.cli import note_unknown, read_text, speech_options, writable_folder
from player.cameras import Camera, parse_camera
from player.render import ANTI_ALIASING, VIDEO_BACKGROUND, RenderOptions, parse_size
from player.video import DEFAULT_PRESET, DEFAULT_QUALITY, PRESETS


class SizeType(click.ParamType):
    """``WIDTHxHEIGHT`` in pixels, e.g. 640x480."""

    name = "WxH"

    def convert(self, value, param, ctx) -> tuple[int, int]:
        try:
            return parse_size(value)
        except ValueError as error:
            self.fail(str(error), param, ctx)


class CameraType(click.ParamType):
    """A camera name, or POSITION:FOCAL[:VIEWUP[:ANGLE]]."""

    name = "CAMERA"

    def convert(self, value, param, ctx) -> str | Camera:
        if isinstance(value, Camera):
            return value
        try:
            return parse_camera(str(value))
        except ValueError as error:
            self.fail(str(error), param, ctx)


class ColorType(click.ParamType):
    """A colour: a name, #rrggbb or R,G,B."""

    name = "COLOR"

    def convert(self, value, param, ctx) -> tuple[float, float, float]:
        from player.render import parse_color

        try:
            return parse_color(value)
        except ValueError as error:
            self.fail(str(error), param, ctx)


SIZE = SizeType()
CAMERA = CameraType()
COLOR = ColorType()


def existing_file(path: Path, what: str) -> Path:
    """``path`` if it is a readable file, else a one-line ClickException."""
    if not path.exists():
        raise click.ClickException(f"{path}: no such {what} file")
    if not path.is_file():
        raise click.ClickException(f"{path}: not a file (a {what} file was expected)")
    if not os.access(path, os.R_OK):
        raise click.ClickException(f"{path}: cannot read this {what} file (permission denied)")
    return path


def load_model(path: Path):
    """The .afm model, or a ClickException naming what is wrong with the file."""
    import afm

    existing_file(path, "face model")
    try:
        return afm.load(path)
    except afm.AFMError as error:
        raise click.ClickException(str(error)) from None


def load_stream(path: Path, quiet: bool):
    """The FAP stream, its warnings echoed (unless ``quiet``), or a ClickException."""
    import fapstream

    existing_file(path, "FAP stream")
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", fapstream.FapFormatWarning)
            stream = fapstream.read(path)
    except fapstream.FapFormatError as error:
        raise click.ClickException(str(error)) from None
    except UnicodeDecodeError:
        raise click.ClickException(f"{path}: not a text .fap file") from None
    if not quiet:
        for warning in caught:
            click.echo(f"warning: {warning.message}", err=True)
    return stream


def frame_range(animator, start: float, end: float | None) -> tuple[int, int, float]:
    """(first frame, stop frame, video duration in seconds) for --start/--end, or a
    ClickException."""
    from player.clip import ClipError
    from player.clip import frame_range as clip_range

    if len(animator) == 0:
        raise click.ClickException("the stream has no frames")
    try:
        first, stop = clip_range(animator, start, end)
    except ClipError as error:  # the start or the end: name the option
        raise click.ClickException(f"--{error}") from None
    return first, stop, (stop - first) / animator.fps


HELP_EPILOG = """\b
Examples:
  afmplay face.afm speech.fap -o talk.mp4 --audio speech.wav
  afmplay face.afm speech.fap -o talk.gif --size 320x240 --camera profile_left
  afmplay face.afm speech.fap --frames-dir frames/ --start 2 --end 4 --fps 50

\b
Timing: the video covers --start to --end (default: the whole stream), both
rounded to whole frames, at --fps (default: the stream's rate; other rates
interpolate the FAPs), so it lasts as long as the stream whatever the rate.
\b
Audio (MP4 only) starts with the video, read from --start on. A longer sound
is cut at the video's end; a shorter one is followed by silence and the video
keeps its full length.
\b
Many clips at once, on this machine or a Dask cluster: afmplay batch --help.
\b
Rendering is offscreen: no display or GPU is needed, only an offscreen OpenGL
(EGL or OSMesa). On Debian/Ubuntu: apt-get install libegl1 libegl-mesa0
libgl1-mesa-dri (or libosmesa6).
"""


class PlayCommand(click.Command):
    """afmplay itself, and ``afmplay batch ...`` for many clips (`player.batch_command`)."""

    def main(self, args=None, prog_name=None, **extra):
        args = sys.argv[1:] if args is None else list(args)
        if args[:1] == ["batch"]:
            from player.batch_command import command

            name = f"{prog_name or 'afmplay'} batch"
            return command.main(args[1:], prog_name=name, **extra)
        return super().main(args, prog_name, **extra)


@click.command(
    cls=PlayCommand,
    context_settings={"help_option_names": ["-h", "--help"]},
    epilog=HELP_EPILOG,
)
@click.argument("face", type=click.Path(dir_okay=False, path_type=Path), metavar="FACE.afm")
@click.argument(
    "stream",
    type=click.Path(dir_okay=False, path_type=Path),
    metavar="[STREAM.fap]",
    required=False,
)
@click.option(
    "--say",
    "text",
    metavar="TEXT",
    help="Instead of STREAM.fap, speak TEXT (- reads standard input): the stream and its sound "
    "are made by `fapstream say` and played together.",
)
@speech_options
@click.option(
    "-o",
    "--output",
    type=click.Path(dir_okay=False, path_type=Path),
    help="The video to write: .mp4 (H.264, with --audio) or .gif.",
)
@click.option(
    "--audio",
    type=click.Path(dir_okay=False, path_type=Path),
    help="Sound to mux into the MP4 (WAV, MP3, or anything ffmpeg reads).",
)
@click.option(
    "--size", type=SIZE, metavar="WxH", default="640x480", show_default=True, help="Frame size."
)
@click.option(
    "--fps",
    type=click.FloatRange(min=0, min_open=True, max=240),
    metavar="FPS",
    help="Frames per second of the video [default: the stream's].",
)
@click.option(
    "--start",
    type=click.FloatRange(min=0),
    metavar="SECONDS",
    default=0.0,
    help="Start this many seconds into the stream.",
)
@click.option(
    "--end",
    type=click.FloatRange(min=0),
    metavar="SECONDS",
    help="Stop at this time in the stream.",
)
@click.option(
    "--camera",
    type=CAMERA,
    default="front",
    show_default=True,
    metavar="CAMERA",
    help="front, three_quarter_left, three_quarter_right, profile_left or profile_right "
    "(left = the face's own left), or POSITION:FOCAL[:VIEWUP[:ANGLE]] such as 0,0,500:0,0,0.",
)
@click.option(
    "--background",
    type=COLOR,
    default=VIDEO_BACKGROUND,
    show_default=True,
    help="Background colour: a name, #rrggbb or R,G,B.",
)
@click.option(
    "--anti-aliasing",
    type=click.Choice(ANTI_ALIASING),
    default="none",
    show_default=True,
    help="Smooth edges: on a CPU, fxaa makes a frame 2-3 times slower, msaa 3-4 times.",
)
@click.option(
    "--quality",
    type=click.IntRange(0, 51),
    metavar="CRF",
    default=DEFAULT_QUALITY,
    show_default=True,
    help="MP4 quality as x264's CRF, 0..51: lower is better and bigger (18-23 is usual).",
)
@click.option(
    "--preset",
    type=click.Choice(PRESETS),
    default=DEFAULT_PRESET,
    show_default=True,
    help="x264 speed preset: slower ones make smaller files of the same quality.",
)
@click.option(
    "--frames-dir",
    type=click.Path(file_okay=False, path_type=Path),
    help="Also (or only) write every frame as PNG into this folder (frame_000000.png, ...).",
)
@click.option("-q", "--quiet", is_flag=True, help="No progress bar, no summary, no warnings.")
@click.version_option(package_name="afmplay", prog_name="afmplay")
def main(
    face: Path,
    stream: Path | None,
    text: str | None,
    voice: str,
    rate: int,
    liveliness: bool,
    seed: int,
    output: Path | None,
    audio: Path | None,
    size: tuple[int, int],
    fps: float | None,
    start: float,
    end: float | None,
    camera: str | Camera,
    background: tuple[float, float, float],
    anti_aliasing: str,
    quality: int,
    preset: str,
    frames_dir: Path | None,
    quiet: bool,
) -> None:
    """Play STREAM.fap (MPEG-4 facial animation parameters) on FACE.afm into a video, or make
    FACE.afm say a text with --say.

    The output appears only when complete: an error or Ctrl-C leaves no partial file.
    """
    from player.video import UnsupportedFormatError, output_format

    if output is None and frames_dir is None:
        raise click.UsageError("give -o OUTPUT (.mp4 or .gif), --frames-dir DIR, or both")
    if (stream is None) == (text is None):
        raise click.UsageError("give either STREAM.fap or --say TEXT")
    if text is not None and audio is not None:
        raise click.UsageError("--say makes its own sound: leave out --audio")
    kind = None
    if output is not None:
        try:
            kind = output_format(output)
        except UnsupportedFormatError as error:
            raise click.ClickException(str(error)) from None
    if audio is not None:
        if kind != "mp4":
            raise click.ClickException("--audio needs an MP4 output (-o NAME.mp4)")
        existing_file(audio, "audio")
    existing_file(face, "face model")
    if stream is not None:
        existing_file(stream, "FAP stream")
        if _is_zip(stream) and not _is_zip(face):
            raise click.UsageError(
                f"{stream} is a face model and {face} is not: the face comes first, "
                f"afmplay FACE.afm STREAM.fap"
            )
    for target in (output, frames_dir):
        if target is not None:
            writable_folder(target)

    with tempfile.TemporaryDirectory(prefix="afmplay-") as scratch:
        _run(
            face,
            stream,
            text,
            (voice, rate, liveliness, seed),
            Path(scratch),
            kind,
            output=output,
            audio=audio,
            frames_dir=frames_dir,
            fps=fps,
            start=start,
            end=end,
            looks=RenderOptions(
                size=size, camera=camera, background=background, anti_aliasing=anti_aliasing
            ),
            quality=quality,
            preset=preset,
            quiet=quiet,
        )


def _run(
    face: Path,
    stream: Path | None,
    text: str | None,
    speaking: tuple[str, int, bool, int],
    scratch: Path,
    kind: str | None,
    *,
    output: Path | None,
    audio: Path | None,
    frames_dir: Path | None,
    fps: float | None,
    start: float,
    end: float | None,
    looks: RenderOptions,
    quality: int,
    preset: str,
    quiet: bool,
) -> None:
    """Load (or speak), then render: the body of `main`, with a scratch folder for the sound."""
    from player import backend as backends

    # Probing OpenGL takes a subprocess and about half a second: do it while the files load
    # and VTK is imported.
    with ThreadPoolExecutor(max_workers=1) as pool:
        probing = pool.submit(backends.find_backend)
        if text is None:
            fap_stream = load_stream(stream, quiet)
        else:
            speech = speak(read_text(text), *speaking, quiet=quiet)
            fap_stream = speech.stream
            if kind == "mp4":
                audio = scratch / "speech.wav"
                speech.write_wav(audio)
            elif not quiet:
                click.echo("note: a GIF has no sound; the speech's sound is left out", err=True)
        model = load_model(face)
        if not quiet:
            note_unmoved(model, fap_stream)
        from player.render import preload

        preload()
        try:
            found = probing.result()
        except backends.BackendError as error:
            raise click.ClickException(str(error)) from None

    from player.animator import Animator

    animator = Animator(model, fap_stream, fps=fps)
    first, stop, duration = frame_range(animator, start, end)
    if kind == "gif" and animator.fps > 50 and not quiet:
        click.echo("note: browsers play GIFs faster than 50 fps too slowly; try --fps 25", err=True)
    size = looks.size
    started = time.perf_counter()
    written = render_video(
        animator,
        first,
        stop,
        looks,
        output=output,
        audio=audio,
        frames_dir=frames_dir,
        quality=quality,
        preset=preset,
        quiet=quiet,
    )
    if not quiet:
        elapsed = time.perf_counter() - started
        where = " and ".join(str(p) for p in (output, frames_dir) if p is not None)
        if text is not None:
            sound = ", with its speech" if kind == "mp4" else ""
        else:
            sound = f", audio from {audio}" if audio is not None else ""
        click.echo(
            f"wrote {where}: {written} frames {size[0]}x{size[1]} at {animator.fps:g} fps, "
            f"{duration:.2f} s{sound}; {elapsed:.1f} s ({written / elapsed:.1f} fps, {found})",
            err=True,
        )


def _is_zip(path: Path) -> bool:
    """An .afm is a zip archive: its first bytes say so whatever the file is called."""
    with open(path, "rb") as handle:
        return handle.read(4) == b"PK\x03\x04"


def note_unmoved(model, stream) -> None:
    """One note naming the FAPs the stream drives that the model does not move."""
    import fapstream

    driven = (stream.values != 0) & stream.mask
    numbers = [int(c) + 1 for c in np.flatnonzero(driven[:, 2:].any(axis=0)) + 2]
    supported = model.supported_faps()
    unmoved = [n for n in numbers if n not in supported]
    if unmoved:
        names = ", ".join(f"{n} {fapstream.FAPS[n].name}" for n in unmoved)
        click.echo(
            f"note: the stream drives FAPs this model does not move: {names} (`afm info` says why)",
            err=True,
        )


def speak(text: str, voice: str, rate: int, liveliness: bool, seed: int, *, quiet: bool):
    """`fapstream.say`, its errors as one-line messages, its summary unless ``quiet``."""
    from fapstream.speech import SpeechError, say

    try:
        speech = say(text, voice=voice, rate=rate, liveliness=liveliness, seed=seed)
    except SpeechError as error:
        raise click.ClickException(str(error)) from None
    if not quiet:
        click.echo(
            f"said {speech.duration:.2f} s ({speech.engine}, voice {speech.voice}): "
            f"{len(speech.stream)} frames",
            err=True,
        )
        note_unknown(speech)
    return speech


def render_video(
    animator,
    first: int,
    stop: int,
    looks: RenderOptions,
    *,
    output: Path | None = None,
    audio: Path | None = None,
    frames_dir: Path | None = None,
    quality: int = DEFAULT_QUALITY,
    preset: str = DEFAULT_PRESET,
    quiet: bool = False,
) -> int:
    """`player.clip.render_clip` with a progress bar; its errors as one-line messages."""
    from player.backend import BackendError
    from player.clip import render_clip
    from player.video import VideoError

    started = time.perf_counter()

    def rate(done: int | None) -> str:
        if not done:
            return ""
        return f"{done / max(time.perf_counter() - started, 1e-9):.1f} fps"

    def note(text: str) -> None:
        if not quiet:
            click.echo(f"note: {text}", err=True)

    with click.progressbar(
        length=stop - first,
        label="rendering",
        show_eta=True,
        show_pos=True,
        item_show_func=rate,
        file=sys.stderr,
        hidden=quiet,
    ) as bar:
        try:
            return render_clip(
                animator,
                first,
                stop,
                looks,
                output=output,
                audio=audio,
                frames_dir=frames_dir,
                quality=quality,
                preset=preset,
                on_frame=lambda done: bar.update(1, done),
                on_note=note,
            )
        except (BackendError, VideoError, FileExistsError) as error:
            raise click.ClickException(str(error)) from None
        except OSError as error:
            where = f"{error.filename}: " if error.filename else ""
            raise click.ClickException(f"{where}{error.strerror or error}") from None


if __name__ == "__main__":
    main()
