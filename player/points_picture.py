"""``afm points``: a picture of a mesh's feature points, labelled, to check an FDP file by eye.

Front view on the left, the face's left profile on the right; each point is a dot with its name,
coloured by group (2 lips and chin, 3 eyes, 4 brows, 5 cheeks, 6 tongue, 8 outer lips, 9 nose
and teeth, 10 ears, 11 hair line and skull). Points on parts other than the skin are drawn on
those parts (the eyes' pupils, the teeth, the tongue), which show through a see-through skin.
"""

from __future__ import annotations

from pathlib import Path

import click
import numpy as np

from player.picture import png_and_size, polydata, save

GROUP_COLOURS = {
    "2": (1.0, 0.35, 0.3),
    "3": (0.3, 0.8, 1.0),
    "4": (1.0, 0.85, 0.2),
    "5": (0.6, 1.0, 0.4),
    "6": (1.0, 0.5, 0.8),
    "7": (1.0, 1.0, 1.0),
    "8": (1.0, 0.6, 0.1),
    "9": (0.7, 0.5, 1.0),
    "10": (0.4, 1.0, 0.8),
    "11": (0.9, 0.9, 0.9),
}


def points_picture(inputs, path: str | Path, size: tuple[int, int] = (1600, 900)) -> None:
    """Render the feature points of ``inputs`` (`afm.builder.inputs.BuildInputs`) to a PNG."""
    from player import backend

    backend.use_backend()
    from player import _vtk as pv

    skin = inputs.skin
    surface = polydata(skin.vertices, skin.triangles)
    others = [polydata(p.vertices, p.triangles) for p in inputs.parts.values() if p.role != "skin"]
    points = inputs.points
    names = sorted(points, key=lambda n: tuple(int(x) for x in n.split(".")))
    centre = skin.vertices.mean(axis=0).astype(np.float64)
    extent = float(np.ptp(skin.vertices, axis=0).max())

    plotter = pv.Plotter(off_screen=True, shape=(1, 2), window_size=size, border=False)
    plotter.set_background((0.13, 0.14, 0.16))
    # Each view labels the points on its own side of the head (the other side's would show
    # through the see-through skin and crowd the labels).
    views = [
        ("front", (0.0, 0.0, 1.0), lambda n: points[n][2] >= centre[2]),
        ("left profile", (1.0, 0.0, 0.25), lambda n: points[n][0] >= -0.01 * extent),
    ]
    face_y = float(np.mean([points[n][1] for n in names]))
    for column, (title, direction, shown) in enumerate(views):
        plotter.subplot(0, column)
        plotter.add_mesh(surface, color=(0.86, 0.67, 0.56), opacity=0.55, smooth_shading=True)
        for other in others:
            plotter.add_mesh(other, color="white")
        chosen = [n for n in names if shown(n)]
        for group, colour in GROUP_COLOURS.items():
            members = [n for n in chosen if n.split(".")[0] == group]
            if not members:
                continue
            plotter.add_point_labels(
                np.array([points[n] for n in members]),
                members,
                point_color=colour,
                text_color=colour,
                point_size=9,
                font_size=11,
                shape=None,
                render_points_as_spheres=True,
                always_visible=True,
            )
        plotter.add_text(f"feature points, {title}", font_size=10, color="white")
        look = np.array([centre[0], face_y, centre[2]])
        if column:  # the profile: the whole head, the back of the skull and the ears too
            look[2] = centre[2] - 0.1 * extent
        eye = look + 2.0 * extent * np.asarray(direction) / np.linalg.norm(direction)
        plotter.camera_position = [tuple(eye), tuple(look), (0.0, 1.0, 0.0)]
    save(plotter, path)


@click.command("points")
@click.argument("mesh", type=click.Path(dir_okay=False))
@click.argument("fdp_file", metavar="FDPFILE", type=click.Path(dir_okay=False))
@click.option(
    "-o", "--output", required=True, type=click.Path(dir_okay=False), help="PNG to write."
)
@click.option("--size", default="1600x900", show_default=True, help="Picture size WxH.")
def command(mesh: str, fdp_file: str, output: str, size: str) -> None:
    """Picture the feature points of FDPFILE on MESH, labelled by name (front and left profile),
    to check by eye that each sits where the standard puts it.

    Example: afm points samples/head.obj samples/head.fdp -o points.png
    """
    from afm.builder.inputs import load_inputs
    from afm.cli import user_errors

    width, height = png_and_size(output, size)
    with user_errors():
        inputs = load_inputs(mesh, fdp_file)
    points_picture(inputs, output, (width, height))
    click.echo(f"wrote {output}: {len(inputs.fdps)} feature points")
