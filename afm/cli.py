"""The ``afm`` command: inspect face models, and (through lazily loaded subcommands) build, render
and generate them.

Subcommands that need heavy packages (the physics, VTK) live in their own modules and are
imported only when invoked, so that ``afm info`` starts quickly and ``afm`` imports nothing of
``player`` unless asked to render.
"""

from __future__ import annotations

import contextlib
import importlib
import json
from collections.abc import Iterator

import click

import afm
import fapstream

# name -> "module:attribute" of a click command, imported on first use.
LAZY_COMMANDS = {
    "build": (
        "afm.builder.cli:command",
        "Build an Animatable Face Model from a mesh and its FDPs.",
    ),
    "build-batch": (
        "afm.builder.batch_command:command",
        "Build many models from a job file, here or on a Dask cluster.",
    ),
    "snapshot": ("player.snapshot:command", "Render a still of one pose of a face model to PNG."),
    "check": (
        "player.check_command:command",
        "Check that every frame a model plays of FAP streams is a plausible face.",
    ),
    "head": ("afm.head.cli:command", "Generate the procedural human head (OBJ + FDP)."),
    "export": (
        "player.export_command:command",
        "Export a face model (and a stream played on it) to glTF 2.0 (.glb).",
    ),
    "anatomy": (
        "player.anatomy_picture:command",
        "Picture the anatomical model (skin layers, muscles, jaw) of a mesh.",
    ),
    "points": (
        "player.points_picture:command",
        "Picture a mesh's feature points, labelled, to check an FDP file.",
    ),
}


class LazyGroup(click.Group):
    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted([*super().list_commands(ctx), *LAZY_COMMANDS])

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name in LAZY_COMMANDS:
            module, attribute = LAZY_COMMANDS[name][0].split(":")
            try:
                return getattr(importlib.import_module(module), attribute)
            except ImportError as error:
                raise click.ClickException(f"'afm {name}' is not available: {error}") from None
        return super().get_command(ctx, name)

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        rows = []
        for name in self.list_commands(ctx):
            if name in LAZY_COMMANDS:
                rows.append((name, LAZY_COMMANDS[name][1]))
            else:
                rows.append((name, self.commands[name].get_short_help_str()))
        with formatter.section("Commands"):
            formatter.write_dl(rows)


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(afm.__version__, prog_name="afm")
def main() -> None:
    """Animatable Face Models (.afm): inspect, build, render."""


@contextlib.contextmanager
def user_errors() -> Iterator[None]:
    """Inside a command: a mistake in the user's input becomes a one-line error, not a traceback."""
    try:
        yield
    except (afm.AFMError, fapstream.FapFormatError) as error:
        raise click.ClickException(str(error)) from None


def load_model(path: str) -> afm.AnimatableFaceModel:
    """`afm.load` for commands: a user mistake becomes a one-line error."""
    with user_errors():
        return afm.load(path)


def describe(model: afm.AnimatableFaceModel) -> dict:
    """What `afm info` reports, as plain data."""
    return {
        "parts": [
            {
                "name": part.name,
                "role": part.role,
                "vertices": len(part),
                "triangles": len(part.triangles),
                "uvs": part.uvs is not None,
                "texture": part.material.texture is not None,
            }
            for part in model.parts.values()
        ],
        "fdps": len(model.fdps),
        "fapu": model.fapu.as_dict(),
        "fap_targets": [
            {
                "fap": number,
                "name": fapstream.FAPS[number].name,
                "references": [key.reference for key in keys],
            }
            for number, keys in sorted(model.fap_targets.items())
        ],
        "visemes": [fapstream.VISEMES[n].name for n in sorted(model.visemes)],
        "expressions": [fapstream.EXPRESSIONS[n].name for n in sorted(model.expressions)],
        "rigid": [
            {
                "fap": c.fap,
                "name": fapstream.FAPS[c.fap].name,
                "part": c.part,
                "kind": c.kind,
                "per_unit": c.per_unit,
            }
            for c in model.rigid
        ],
        "head_pivot": None if model.head_pivot is None else model.head_pivot.tolist(),
        "supported": model.supported_faps(),
        "unsupported": {str(n): why for n, why in sorted(model.unsupported.items())},
        "provenance": model.provenance,
    }


@main.command()
@click.argument("path", type=click.Path(dir_okay=False))
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON.")
def info(path: str, as_json: bool) -> None:
    """Show a model's parts, FAPU, targets, rigid channels and provenance."""
    facts = describe(load_model(path))
    if as_json:
        click.echo(json.dumps(facts, indent=1))
        return
    click.echo(path)
    for part in facts["parts"]:
        extras = ", UVs" * part["uvs"] + ", texture" * part["texture"]
        click.echo(
            f"  part {part['name']!r} ({part['role']}): {part['vertices']} vertices, "
            f"{part['triangles']} triangles{extras}"
        )
    click.echo(f"  {facts['fdps']} feature points")
    click.echo("  FAPU0: " + ", ".join(f"{k} {v:.4g}" for k, v in facts["fapu"].items()))
    click.echo(f"  {len(facts['fap_targets'])} low-level FAPs with morph targets:")
    for target in facts["fap_targets"]:
        refs = ", ".join(f"{r:g}" for r in target["references"])
        click.echo(f"    {target['fap']:>3} {target['name']:<24} reference {refs}")
    click.echo(f"  visemes: {', '.join(facts['visemes']) or 'none'}")
    click.echo(f"  expressions: {', '.join(facts['expressions']) or 'none'}")
    for channel in facts["rigid"]:
        click.echo(
            f"  rigid: FAP {channel['fap']} {channel['name']} {channel['kind']}s {channel['part']!r}"
        )
    if facts["head_pivot"] is not None:
        click.echo(
            "  head rotation (FAPs 48-50) about "
            + " ".join(f"{x:.4g}" for x in facts["head_pivot"])
        )
    if facts["unsupported"]:
        click.echo(f"  {len(facts['unsupported'])} FAPs unsupported:")
        for number, why in facts["unsupported"].items():
            click.echo(f"    {number:>3} {fapstream.FAPS[int(number)].name}: {why}")
    for key, value in facts["provenance"].items():
        click.echo(f"  {key}: {value if not isinstance(value, dict) else json.dumps(value)}")


if __name__ == "__main__":
    main()
