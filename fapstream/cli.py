"""The ``fapstream`` command: inspect, validate and convert .fap files."""

from __future__ import annotations

import json
import warnings

import click
import numpy as np

import fapstream
from fapstream.stream import FapStream

_v20_option = click.option(
    "--v20-scaling",
    is_flag=True,
    help="For version 2.0 files, divide low-level values by 20 (VREng's convention).",
)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(fapstream.__version__, prog_name="fapstream")
def main() -> None:
    """Inspect, validate and convert MPEG-4 FAP streams (.fap text files).

    Every variant of the text format seen in real files is read (comments, CRLF, 69-flag masks,
    one-value FAP 1/FAP 2, no header, version 2.0, frame numbers from 1, ...); `convert` writes the
    standard form.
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

    Errors (cannot be decoded) and warnings (e.g. a header frame count that disagrees) always
    count; notes (a value outside a FAP's usual range) are printed but count only with --strict.
    """
    failed = False
    for path in files:
        problems = fapstream.validate(path, strict=strict, v20_scaling=v20_scaling)
        counted = [p for p in problems if strict or p.severity != "note"]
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
@_v20_option
def convert(source: str, target: str, v20_scaling: bool) -> None:
    """Rewrite SOURCE (any variant) as TARGET in the standard form."""
    stream = _load(source, v20_scaling)
    try:
        fapstream.write(stream, target)
    except OSError as error:
        raise click.ClickException(f"{target}: {error.strerror}") from None
    click.echo(f"wrote {target}: {len(stream)} frames, standard form")


if __name__ == "__main__":
    main()
