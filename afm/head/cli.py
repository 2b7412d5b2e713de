"""``afm head``: write the procedural head as an OBJ (one object per part) and its FDP file.

    afm head -o head.obj [--vertices 2000]

The feature points go beside the mesh, same stem (``head.fdp``), as ``<point> <vertex> part=<part>``
lines, so that ``afm.read_fdp`` + ``afm.resolve_fdps`` find them again without snapping.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

import click

import afm
from afm.head.generate import MAX_VERTICES, MIN_VERTICES, generate_head
from afm.head.model import Head
from fapstream.atomic import temporary_path

# The order the parts are written in (the OBJ's ``o`` sections).
PART_ORDER = ("skin", "eye_l", "eye_r", "teeth_upper", "teeth_lower", "tongue")


def fdp_path_for(obj_path: str | os.PathLike) -> Path:
    """Where the feature points of ``obj_path`` go: the same name with ``.fdp``."""
    return Path(obj_path).with_suffix(".fdp")


def check_output(path: Path) -> None:
    """Refuse, before the (seconds-long) generation, an output that cannot be written."""
    if path.suffix.lower() != ".obj":
        raise click.ClickException(
            f"{path}: the head is written as OBJ (it keeps parts and vertex colours); "
            "give a name ending in .obj"
        )
    if path.is_dir():
        raise click.ClickException(f"cannot write {path}: it is a directory")
    folder = path.parent
    if not folder.is_dir():
        raise click.ClickException(f"cannot write {path}: the directory {folder} does not exist")
    if not os.access(folder, os.W_OK):
        raise click.ClickException(f"cannot write {path}: the directory {folder} is not writable")


def model_parts(head: Head) -> list[afm.Part]:
    """The head's parts (`afm.Part`, named and typed by their role) in the order they are written."""
    return [head.parts[name] for name in PART_ORDER]


def write_head(head: Head, obj_path: Path, header: str = "") -> Path:
    """Write the OBJ and the FDP file beside it; returns the FDP path.

    Both are first written completely under temporary names beside their targets and only then
    renamed into place, one right after the other: a failure while writing (a full disk) leaves
    any earlier pair untouched, and a reader never sees a half-written file.
    """
    fdp_path = fdp_path_for(obj_path)
    obj_tmp, fdp_tmp = temporary_path(obj_path), temporary_path(fdp_path)
    positions = head.fdp_positions()
    try:
        afm.write_mesh(model_parts(head), obj_tmp, header=header)
        afm.write_fdp(head.fdps, fdp_tmp, positions=positions, header=header)
        os.replace(fdp_tmp, fdp_path)
        os.replace(obj_tmp, obj_path)
    finally:
        for leftover in (obj_tmp, fdp_tmp):
            with contextlib.suppress(FileNotFoundError):
                leftover.unlink()
    return fdp_path


def summary(head: Head, obj_path: Path, fdp_path: Path) -> str:
    """One line: where the files went, vertices per part, feature points and FAPU0 (mm)."""
    counts = ", ".join(f"{name} {len(head.parts[name].vertices)}" for name in PART_ORDER)
    fapu = afm.measure_fapu(head.fdp_positions())
    units = ", ".join(f"{name} {value:.2f}" for name, value in fapu.as_dict().items())
    return (
        f"wrote {obj_path} (vertices: {counts}) and {fdp_path} ({len(head.fdps)} feature points); "
        f"FAPU0 mm: {units}"
    )


@click.command("head")
@click.option(
    "-o",
    "--output",
    required=True,
    type=click.Path(path_type=Path),
    help="The OBJ to write; the feature points go beside it with .fdp.",
)
@click.option(
    "--vertices",
    type=int,
    default=2000,
    show_default=True,
    help=f"Vertices of the skin ({MIN_VERTICES}..{MAX_VERTICES}); the other parts scale with it.",
)
def command(output: Path, vertices: int) -> None:
    """Generate the procedural human head (OBJ + FDP).

    Parts skin, eye_l, eye_r, teeth_upper, teeth_lower and tongue (with vertex colours), in
    millimetres and MPEG-4 axes (+x the face's own left, +y up, +z out of the face), and the 84
    MPEG-4 feature points placed on it. The same --vertices always gives the same files.
    """
    if not MIN_VERTICES <= vertices <= MAX_VERTICES:
        raise click.ClickException(
            f"--vertices must be between {MIN_VERTICES} and {MAX_VERTICES}, got {vertices}"
        )
    check_output(output)
    head = generate_head(vertices=vertices)
    header = (
        f"afm head --vertices {vertices} (afmplay {afm.__version__}): procedural human head, "
        "millimetres, MPEG-4 axes (+x the face's own left, +y up, +z out of the face)"
    )
    try:
        fdp_path = write_head(head, output, header)
    except (OSError, afm.MeshError, afm.FDPError) as error:
        reason = error.strerror if isinstance(error, OSError) and error.strerror else error
        raise click.ClickException(f"cannot write {output}: {reason}") from None
    click.echo(summary(head, output, fdp_path))
