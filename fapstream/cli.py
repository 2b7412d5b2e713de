"""The ``fapstream`` command: inspect, validate and convert .fap files."""

from __future__ import annotations

import json
import os
import sys
import warnings
from pathlib import Path

import click
import numpy as np

import fapstream
from fapstream.standard import standard_form
from fapstream.stream import FapStream

_v20_option = click.option(
    "--v20-scaling",
    is_flag=True,
    help="For version 2.0 files, divide low-level values by 20 (VREng's convention).",
)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(fapstream.__version__, prog_name="fapstream")
def main() -> None:
    """Inspect, validate, convert and make MPEG-4 FAP streams (.fap text files).

    Every variant of the text format seen in real files is read (comments, CRLF or CR line ends,
    69-flag masks, one-value FAP 1/FAP 2, no header, version 2.0, frame numbers from 1, ...);
    `convert` writes the standard form; `say` makes a stream (and its sound) from text.
    """


def _load(path: str, v20_scaling: bool) -> FapStream:
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", fapstream.FapFormatWarning)
            stream = fapstream.read(path, v20_scaling=v20_scaling)
    except fapstream.FapFormatError as error:
        raise click.ClickException(str(error)) from None
    for warning in caught:
        click.echo(f"warning: {warning.message}", err=True)
    return stream


def describe(stream: FapStream) -> dict:
    """What `fapstream info` reports about a stream, as plain data."""
    held = stream.held()
    animated = []
    for column in np.flatnonzero(stream.mask[:, 2:].any(axis=0)) + 2:
        fap = fapstream.FAPS[int(column) + 1]
        sent = stream.values[stream.mask[:, column], column]
        animated.append(
            {"fap": fap.number, "name": fap.name, "min": int(sent.min()), "max": int(sent.max())}
        )
    visemes = sorted({int(v) for v in held.viseme[stream.mask[:, 0], :2].ravel()} - {0})
    expressions = sorted(
        {int(v) for v in held.expression[stream.mask[:, 1]][:, [0, 2]].ravel()} - {0}
    )
    return {
        "version": stream.version,
        "name": stream.name,
        "fps": stream.fps,
        "frames": len(stream),
        "duration": round(stream.duration, 6),
        "variant": stream.variant.deviations() or ["standard form"],
        "high_level_layout": stream.variant.high_level_layout,
        "visemes": [fapstream.VISEMES[v].name for v in visemes],
        "expressions": [fapstream.EXPRESSIONS[e].name for e in expressions],
        "animated": animated,
    }


@main.command()
@click.argument("files", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object per file.")
@_v20_option
def info(files: tuple[str, ...], as_json: bool, v20_scaling: bool) -> None:
    """Show version, name, frame rate, frames, duration, the variant and each animated FAP."""
    for path in files:
        facts = describe(_load(path, v20_scaling))
        if as_json:
            click.echo(json.dumps({"file": path, **facts}))
            continue
        click.echo(f"{path}")
        click.echo(f"  version {facts['version']}, name {facts['name']!r}")
        click.echo(f"  {facts['frames']} frames at {facts['fps']:g} fps, {facts['duration']:.3f} s")
        click.echo(f"  variant: {'; '.join(facts['variant'])}")
        if facts["visemes"]:
            click.echo(f"  visemes: {', '.join(facts['visemes'])}")
        if facts["expressions"]:
            click.echo(f"  expressions: {', '.join(facts['expressions'])}")
        click.echo(f"  {len(facts['animated'])} low-level FAPs animated")
        for item in facts["animated"]:
            click.echo(f"    {item['fap']:>3} {item['name']:<24} {item['min']:>8} .. {item['max']}")


@main.command()
@click.argument("files", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option(
    "--strict", is_flag=True, help="Report every departure from the standard form as an error."
)
@_v20_option
def validate(files: tuple[str, ...], strict: bool, v20_scaling: bool) -> None:
    """List every problem in each file with its line; exit with status 1 if there is any.

    Errors (cannot be decoded) and warnings (e.g. a header frame count that disagrees) count; with
    --strict, so does every departure from the standard form. Notes (a value outside a FAP's usual
    range, which the standard allows) are printed and never count.
    """
    failed = False
    for path in files:
        problems = fapstream.validate(path, strict=strict, v20_scaling=v20_scaling)
        counted = [p for p in problems if p.severity != "note"]
        for problem in problems:
            click.echo(str(problem))
        if counted:
            failed = True
        click.echo(f"{path}: {'FAIL' if counted else 'ok'} ({len(problems)} problem(s))")
    if failed:
        raise SystemExit(1)


@main.command()
@click.argument("source", type=click.Path(dir_okay=False))
@click.argument("target", type=click.Path(dir_okay=False))
@click.option(
    "--v20-scaling/--no-v20-scaling",
    default=True,
    show_default=True,
    help="For a version 2.0 SOURCE, divide low-level values by 20 (VREng's convention) before "
    "writing them under the 2.1 header; --no-v20-scaling keeps them as they are, which a VREng "
    "player then shows 20 times stronger than the source.",
)
def convert(source: str, target: str, v20_scaling: bool) -> None:
    """Rewrite SOURCE (any variant) as TARGET in the standard form, which passes
    `fapstream validate --strict`.

    The standard form: a 2.1 header with a one-word name (blanks become _), 68 mask flags, 4/6
    values for FAP 1/FAP 2, frame numbers 0, 1, 2, ... (skipped frames are filled with frames that
    transmit nothing, so the stream plays as before), nothing else. Version 2.0 values are divided
    by 20 unless --no-v20-scaling.
    """
    stream = _load(source, v20_scaling)
    try:
        standard = standard_form(stream)
    except ValueError as error:
        raise click.ClickException(f"{source}: {error}") from None
    try:
        fapstream.write(standard, target)
    except OSError as error:
        raise click.ClickException(f"{target}: {error.strerror}") from None
    for change in _changes(stream, standard):
        click.echo(f"note: {change}", err=True)
    click.echo(f"wrote {target}: {len(standard)} frames, standard form")


def _changes(stream: FapStream, standard: FapStream) -> list[str]:
    """What `convert` changed beyond the layout, in words."""
    changes = []
    if stream.variant.version_scaled:
        changes.append("version 2.0: low-level values divided by 20 (--no-v20-scaling keeps them)")
    elif float(stream.version) == 2.0:
        changes.append(
            "version 2.0 values kept as they are under a 2.1 header: a VREng player shows them "
            "20 times stronger than the source"
        )
    if standard.name != stream.name:
        changes.append(f"sequence name {stream.name!r} written as {standard.name!r}")
    if len(stream) and stream.frame_numbers[0] != 0:
        changes.append(f"frames renumbered from 0 (they started at {stream.frame_numbers[0]})")
    if len(standard) > len(stream):
        changes.append(
            f"{len(standard) - len(stream)} skipped frame(s) filled with frames that transmit "
            "nothing (every FAP holds its value)"
        )
    return changes


def speech_options(command):
    """--voice, --rate, --liveliness and --seed: how `say` speaks (shared with ``afmplay --say``)."""
    from fapstream.speech.engine import DEFAULT_RATE, DEFAULT_VOICE, RATES

    options = (
        click.option(
            "--voice",
            default=DEFAULT_VOICE,
            show_default=True,
            help="An espeak-ng voice: a language such as en-us, en, de, fr, es "
            "(`fapstream say --list-voices` lists them).",
        ),
        click.option(
            "--rate",
            type=click.IntRange(*RATES),
            default=DEFAULT_RATE,
            show_default=True,
            metavar="WPM",
            help=f"Speaking rate, words per minute ({RATES[0]}..{RATES[1]}).",
        ),
        click.option(
            "--liveliness/--no-liveliness",
            default=False,
            help="Also blink, move the head slightly and lift the brows on some stressed "
            "syllables.",
        ),
        click.option(
            "--seed",
            type=int,
            default=0,
            show_default=True,
            help="Seed of the liveliness: the same seed gives the same blinks and motion.",
        ),
    )
    for option in reversed(options):
        command = option(command)
    return command


def read_text(text: str) -> str:
    """TEXT as given, or standard input for ``-``."""
    return sys.stdin.read() if text == "-" else text


def writable_folder(target: Path) -> None:
    """A ClickException now, before any work, unless ``target``'s folder exists and can be
    written to (``target`` itself may be a file or a folder to make)."""
    folder = target.parent
    if not folder.is_dir():
        raise click.ClickException(f"{target}: the folder {folder} does not exist")
    if not os.access(folder, os.W_OK):
        raise click.ClickException(f"{target}: cannot write into {folder} (permission denied)")


def check_writable(path: Path) -> None:
    """`writable_folder` for a file: also refused where ``path`` is a folder."""
    if path.is_dir():
        raise click.ClickException(f"{path}: is a folder")
    writable_folder(path)


@main.command(
    epilog="""\b
Examples:
  fapstream say "Hello, how are you?" -o hello.fap --wav hello.wav
  fapstream say "Guten Tag" --voice de -o tag.fap --wav tag.wav --liveliness
  fapstream say - -o story.fap --wav story.wav < story.txt
  afmplay face.afm --say "Hello, how are you?" -o hello.mp4
"""
)
@click.argument("text", required=False)
@click.option(
    "-o",
    "--output",
    type=click.Path(dir_okay=False, path_type=Path),
    help="The .fap stream to write.",
)
@click.option(
    "--wav",
    type=click.Path(dir_okay=False, path_type=Path),
    help="Also write the sound (16-bit mono WAV); both files appear, or neither.",
)
@speech_options
@click.option(
    "--fps",
    type=click.FloatRange(min=0, min_open=True, max=240),
    default=25.0,
    show_default=True,
    help="Frames per second of the stream.",
)
@click.option("--list-voices", is_flag=True, help="List espeak-ng's voices and exit.")
@click.option("-q", "--quiet", is_flag=True, help="No summary.")
def say(
    text: str | None,
    output: Path | None,
    wav: Path | None,
    voice: str,
    rate: int,
    liveliness: bool,
    seed: int,
    fps: float,
    list_voices: bool,
    quiet: bool,
) -> None:
    """Speak TEXT (or standard input for -): a FAP stream of its mouth, and its sound.

    espeak-ng speaks the text and reports each phoneme with its time in the sound. Each phoneme
    becomes its viseme (FAP 1) and the jaw, lip and tongue FAPs of its mouth shape, blended with
    its neighbours by dominance functions (Cohen and Massaro): rounding spreads ahead of a
    rounded vowel, bilabials always close. The stream lasts as long as the sound, to the frame.
    """
    from fapstream.speech import SpeechError, voices
    from fapstream.speech import say as speak

    if list_voices:
        try:
            for v in voices():
                click.echo(f"{v.language:<24} {v.name}")
        except SpeechError as error:
            raise click.ClickException(str(error)) from None
        return
    if text is None:
        raise click.UsageError("give the TEXT to say (or - to read it from standard input)")
    if output is None:
        raise click.UsageError("give -o OUTPUT.fap")
    for path in (output, wav):
        if path is not None:
            check_writable(path)
    try:
        speech = speak(
            read_text(text), voice=voice, rate=rate, fps=fps, liveliness=liveliness, seed=seed
        )
        speech.write(output, wav)
    except SpeechError as error:
        raise click.ClickException(str(error)) from None
    except OSError as error:
        where = error.filename or output
        raise click.ClickException(f"{where}: {error.strerror or error}") from None
    if quiet:
        return
    report_speech(speech, output, wav)


def report_speech(speech, output: Path | None, wav: Path | None) -> None:
    """The summary line of a `say`, and a note on phonemes the viseme table lacked."""
    stream = speech.stream
    used = sorted({int(v) for v in stream.viseme[:, :2].ravel()} - {0})
    names = " ".join(fapstream.VISEMES[v].name for v in used)
    written = [f"{output} ({len(stream)} frames at {stream.fps:g} fps, visemes {names})"]
    if wav is not None:
        written.append(f"{wav} ({speech.duration:.3f} s, {speech.sample_rate} Hz)")
    click.echo(f"wrote {' and '.join(written)}: {speech.engine}, voice {speech.voice}", err=True)
    note_unknown(speech)


def note_unknown(speech) -> None:
    """A note naming the phonemes the viseme table lacked (they were given the nearest shape)."""
    if speech.unknown:
        click.echo(
            "note: phonemes not in the viseme table, given the nearest shape: "
            + " ".join(speech.unknown),
            err=True,
        )


if __name__ == "__main__":
    main()
