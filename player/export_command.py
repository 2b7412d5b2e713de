"""``afm export``: a face model, and optionally a stream played on it, as glTF 2.0 (.glb).

`command` is a click command; the ``afm`` group registers it lazily.
"""

from __future__ import annotations

from pathlib import Path

import click

from player.cli import load_model, load_stream, writable_folder
from player.gltf_export import NAME_STYLES, export_glb


@click.command(
    "export",
    context_settings={"help_option_names": ["-h", "--help"]},
    epilog="""\\b
Every morph target becomes a glTF morph target, named in mesh.extras.targetNames:
  fap03_open_jaw@400   FAP 3's key at 400 units (--names short: open_jaw@400)
  viseme_aa            the viseme (on the skin, its share of the lower face; the
  viseme_aa@eyelids    shares of the eyelids and brows follow, as the player fades
  viseme_aa@eyebrows   them region by region: give all shares one weight)
  expression_joy       the expression, likewise
The eyes, the jaw (lower teeth, tongue) and the head (FAPs 48-50) are nodes.
With --animation, the stream is baked as the player plays it: its weights, jaw, eyes
and head frame by frame. Left out: the sound, and the player's contact correction.

\\b
Examples:
  afm export face.afm -o face.glb
  afm export face.afm -o talk.glb --animation speech.fap --fps 30
""",
)
@click.argument("face", type=click.Path(dir_okay=False, path_type=Path), metavar="FACE.afm")
@click.option(
    "-o",
    "--output",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="The .glb to write.",
)
@click.option(
    "--animation",
    type=click.Path(dir_okay=False, path_type=Path),
    metavar="STREAM.fap",
    help="Bake this stream, as the player plays it, into a glTF animation.",
)
@click.option(
    "--fps",
    type=click.FloatRange(min=0, min_open=True, max=240),
    help="Keyframes per second of the animation [default: the stream's].",
)
@click.option(
    "--names",
    type=click.Choice(NAME_STYLES),
    default="mpeg4",
    show_default=True,
    help="Target names: mpeg4 (fap03_open_jaw@400, viseme_aa) or short (open_jaw@400, aa).",
)
@click.option(
    "--scale",
    type=click.FloatRange(min=0, min_open=True),
    metavar="METRES",
    help="Metres per model unit [default: guessed from the head's size; mm for afm head].",
)
@click.option("-q", "--quiet", is_flag=True, help="No summary.")
def command(
    face: Path,
    output: Path,
    animation: Path | None,
    fps: float | None,
    names: str,
    scale: float | None,
    quiet: bool,
) -> None:
    """Export FACE.afm (and a stream played on it) to glTF 2.0 for Blender, three.js and game
    engines. The .glb appears only when complete."""
    if output.suffix.lower() != ".glb":
        raise click.ClickException(f"{output}: the output must be a .glb file")
    if fps is not None and animation is None:
        raise click.UsageError("--fps needs --animation")
    writable_folder(output)
    model = load_model(face)
    stream = load_stream(animation, quiet) if animation is not None else None
    if stream is not None and len(stream) == 0:
        raise click.ClickException(f"{animation}: the stream has no frames")
    try:
        summary = export_glb(model, output, stream=stream, fps=fps, names=names, scale=scale)
    except OSError as error:
        raise click.ClickException(f"{output}: {error.strerror or error}") from None
    if quiet:
        return
    guessed = " (guessed from the head's size)" if scale is None else ""
    unit = {0.001: "millimetres", 0.01: "centimetres", 1.0: "metres"}.get(summary.scale)
    units = f"model units taken as {unit}" if unit else f"{summary.scale:g} m per model unit"
    animated = f", {summary.frames} frames of animation" if summary.frames else ""
    click.echo(
        f"wrote {output} ({summary.bytes / 1e6:.1f} MB): {summary.meshes} meshes, "
        f"{summary.targets} morph targets{animated}; {units}{guessed}",
        err=True,
    )
    for what in summary.left_out:
        click.echo(f"note: not in the glTF: {what}", err=True)
