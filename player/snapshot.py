"""``afm snapshot``: a still picture of a face model in one pose, as PNG.

`command` is a click command; the ``afm`` group registers it (lazily, so that ``afm --help``
does not load VTK).
"""

from __future__ import annotations

import difflib
from pathlib import Path

import click

import fapstream
from fapstream.tables import MAX_BLEND, MAX_EXPRESSION, MAX_INTENSITY, MAX_VISEME
from player.cli import (
    CAMERA,
    COLOR,
    SIZE,
    existing_file,
    load_model,
    writable_folder,
)
from player.render import ANTI_ALIASING, VIDEO_BACKGROUND


def _fap(key: str) -> fapstream.FAP:
    """A low-level FAP by name or number; ValueError with a suggestion otherwise."""
    text = key.strip()
    try:
        fap = fapstream.FAPS[int(text)] if text.isdigit() else fapstream.FAPS[text]
    except KeyError:
        close = difflib.get_close_matches(text, list(fapstream.FAPS), n=3)
        hint = f" (did you mean {', '.join(close)}?)" if close else ""
        raise ValueError(
            f"no FAP {text!r}{hint}; give a name such as open_jaw or a number 3..68"
        ) from None
    if fap.is_high_level:
        raise ValueError(f"FAP {fap.number} ({fap.name}) is high-level: use --{fap.name} instead")
    return fap


class FapSettingType(click.ParamType):
    """``NAME=VALUE`` or ``NUMBER=VALUE``: a low-level FAP and its value in FAP units."""

    name = "FAP=VALUE"

    def convert(self, value, param, ctx) -> tuple[int, int]:
        if isinstance(value, tuple):
            return value
        key, equals, amount = str(value).partition("=")
        if not equals:
            self.fail(f"{value!r} is not FAP=VALUE (e.g. open_jaw=600)", param, ctx)
        try:
            fap = _fap(key)
        except ValueError as error:
            self.fail(str(error), param, ctx)
        try:
            number = int(amount.strip())
        except ValueError:
            self.fail(f"{value!r}: the value must be a whole number of FAP units", param, ctx)
        return fap.number, number


def _lookup(table, key: str, what: str, top: int) -> int:
    """A viseme or expression number from its name (any case) or number."""
    text = key.strip()
    if text.isdigit():
        number = int(text)
        if 0 <= number <= top:
            return number
        raise ValueError(f"{what} numbers run 0..{top}, got {number}")
    by_lower = {name.lower(): table[name].number for name in table}
    if text.lower() in by_lower:
        return by_lower[text.lower()]
    raise ValueError(f"no {what} {text!r}; choose one of {', '.join(table)} or a number 0..{top}")


class VisemeType(click.ParamType):
    """A viseme by name (``aa``, ``PP``...) or number 0..14."""

    name = "VISEME"

    def convert(self, value, param, ctx) -> int:
        if isinstance(value, int):
            return value
        try:
            return _lookup(fapstream.VISEMES, str(value), "viseme", MAX_VISEME)
        except ValueError as error:
            self.fail(str(error), param, ctx)


class ExpressionType(click.ParamType):
    """``NAME[=INTENSITY]`` (or a number): an expression and its intensity 0..63 (63 if left out)."""

    name = "EXPRESSION[=INTENSITY]"

    def convert(self, value, param, ctx) -> tuple[int, int]:
        if isinstance(value, tuple):
            return value
        key, equals, amount = str(value).partition("=")
        try:
            number = _lookup(fapstream.EXPRESSIONS, key, "expression", MAX_EXPRESSION)
        except ValueError as error:
            self.fail(str(error), param, ctx)
        intensity = MAX_INTENSITY
        if equals:
            try:
                intensity = int(amount.strip())
            except ValueError:
                intensity = -1
            if not 0 <= intensity <= MAX_INTENSITY:
                self.fail(f"{value!r}: intensity must be 0..{MAX_INTENSITY}", param, ctx)
        return number, intensity


@click.command(
    "snapshot",
    context_settings={"help_option_names": ["-h", "--help"]},
    epilog="""\b
Examples:
  afm snapshot face.afm -o neutral.png
  afm snapshot face.afm -o open.png --fap open_jaw=600 --fap 31=-200
  afm snapshot face.afm -o aa.png --viseme aa --expression joy=40 --camera three_quarter_left
""",
)
@click.argument("face", type=click.Path(dir_okay=False, path_type=Path), metavar="FACE.afm")
@click.option(
    "-o",
    "--output",
    required=True,
    type=click.Path(dir_okay=False, path_type=Path),
    help="The PNG to write.",
)
@click.option(
    "--fap",
    "faps",
    multiple=True,
    type=FapSettingType(),
    help="A low-level FAP and its value in FAP units, by name or number (repeatable).",
)
@click.option("--viseme", type=VisemeType(), help="A viseme at full weight, by name or number.")
@click.option(
    "--expression",
    type=ExpressionType(),
    help="An expression and its intensity 0..63 (63 if left out), e.g. joy=40.",
)
@click.option(
    "--camera",
    type=CAMERA,
    metavar="CAMERA",
    default="front",
    show_default=True,
    help="A named view (as afmplay's) or POSITION:FOCAL[:VIEWUP[:ANGLE]].",
)
@click.option(
    "--size", type=SIZE, metavar="WxH", default="640x480", show_default=True, help="Size."
)
@click.option(
    "--background", type=COLOR, default=VIDEO_BACKGROUND, show_default=True, help="Colour."
)
@click.option(
    "--anti-aliasing",
    type=click.Choice(ANTI_ALIASING),
    default="fxaa",
    show_default=True,
    help="Smooth edges (a still can afford it).",
)
def command(
    face: Path,
    output: Path,
    faps: tuple[tuple[int, int], ...],
    viseme: int | None,
    expression: tuple[int, int] | None,
    camera,
    size: tuple[int, int],
    background: tuple[float, float, float],
    anti_aliasing: str,
) -> None:
    """Render FACE.afm in one pose (neutral unless FAPs, a viseme or an expression are given)."""
    from player import backend
    from player.animator import Animator
    from player.render import Renderer
    from player.video import write_png

    if output.suffix.lower() != ".png":
        raise click.ClickException(f"{output}: a snapshot is a PNG; name it *.png")
    existing_file(face, "face model")
    writable_folder(output)
    model = load_model(face)
    for number, _ in faps:
        if number not in model.supported_faps():
            why = model.unsupported.get(number, "no morph target or rigid channel")
            click.echo(f"note: this model does not move FAP {number}: {why}", err=True)
    live = Animator.live(model)
    pose = live.push(
        dict(faps),
        viseme=None if viseme is None else (viseme, 0, MAX_BLEND, 0),
        expression=None if expression is None else (expression[0], expression[1], 0, 0, 0, 0),
    )
    try:
        with Renderer(
            live.rig, size=size, camera=camera, background=background, anti_aliasing=anti_aliasing
        ) as renderer:
            image = renderer.render(pose)
    except backend.BackendError as error:
        raise click.ClickException(str(error)) from None
    try:
        write_png(output, image)
    except OSError as error:
        raise click.ClickException(f"{output}: {error.strerror or error}") from None
    click.echo(f"wrote {output} ({size[0]}x{size[1]})", err=True)
