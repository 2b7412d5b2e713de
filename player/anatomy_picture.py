"""``afm anatomy``: a picture of the anatomical model over the face, after the paper's Fig. 3.

Left: the multi-layer skin, cut open along the midline so that the layers show (epidermis,
dermis, hypodermis, skull nodes in their colours) with the jaw mesh and the eyeballs. Right: the
muscle map on the face: each linear muscle as its fibre from attachment (green) to insertion
(red), the nodes of its zone of influence shaded by their fall-off, the sphincters' ellipses.
"""

from __future__ import annotations

from pathlib import Path

import click
import numpy as np

from player.picture import png_and_size, polydata, save

LAYER_COLORS = ((0.95, 0.75, 0.6), (0.9, 0.45, 0.35), (0.75, 0.2, 0.25), (0.85, 0.85, 0.8))


def anatomy_picture(anatomy, path: str | Path, size: tuple[int, int] = (1400, 700)) -> None:
    """Render ``anatomy`` (an `afm.builder.Anatomy`) to a PNG at ``path``."""
    from player import backend

    backend.use_backend()
    from player import _vtk as pv

    layers = anatomy.layers
    w = layers.n_columns
    skin = polydata(layers.surface, layers.triangles)
    centre = layers.surface.mean(axis=0)
    extent = float(np.ptp(layers.surface, axis=0).max())

    plotter = pv.Plotter(off_screen=True, shape=(1, 2), window_size=size, border=False)
    plotter.set_background((0.13, 0.14, 0.16))

    # Left: the layers, on the face's right half (x < 0) cut away at the midline.
    plotter.subplot(0, 0)
    half = layers.surface[:, 0] <= 0.02 * extent
    plotter.add_mesh(
        skin.clip(normal="x", origin=(0.0, 0.0, 0.0), invert=True),
        color=LAYER_COLORS[0],
        opacity=0.25,
    )
    for layer in range(4):
        nodes = layer * w + np.flatnonzero(half)
        plotter.add_points(
            layers.positions[nodes],
            color=LAYER_COLORS[layer],
            point_size=4 if layer else 3,
            render_points_as_spheres=True,
        )
    if anatomy.jaw is not None:
        jaw = polydata(anatomy.jaw.vertices, anatomy.jaw.triangles)
        plotter.add_mesh(jaw, color=(0.4, 0.7, 1.0), opacity=0.6)
        plotter.add_points(
            anatomy.jaw.joints, color=(1.0, 0.9, 0.2), point_size=14, render_points_as_spheres=True
        )
    for eye in anatomy.eyes:
        plotter.add_mesh(
            pv.Sphere(radius=eye.radius, center=eye.centre), color="white", opacity=0.5
        )
    plotter.add_text("skin layers, jaw, eyes (cut at the midline)", font_size=10, color="white")
    plotter.camera_position = [
        (centre[0] - 2.2 * extent, centre[1], centre[2] + 0.6 * extent),
        tuple(centre),
        (0.0, 1.0, 0.0),
    ]

    # Right: the muscle map.
    plotter.subplot(0, 1)
    weight = np.zeros(len(layers.positions))
    for muscle in anatomy.muscles.values():
        np.maximum.at(weight, muscle.nodes, muscle.weights / max(muscle.weights.max(), 1e-12))
    shade = np.maximum(weight[:w], np.maximum(weight[w : 2 * w], weight[2 * w : 3 * w]))
    face = skin.copy()
    face["zone"] = shade
    plotter.add_mesh(
        face, scalars="zone", cmap="magma", clim=(0, 1), show_scalar_bar=False, smooth_shading=True
    )
    for muscle in anatomy.muscles.values():
        if not hasattr(muscle, "epicentre") and not hasattr(muscle, "attachment_position"):
            continue  # a guide force of the build, not a muscle
        if hasattr(muscle, "attachment_position"):
            a, b = muscle.attachment_position, muscle.insertion_position
            plotter.add_mesh(
                pv.Tube(pointa=a, pointb=b, radius=0.004 * extent), color=(0.3, 0.9, 1.0)
            )
            plotter.add_points(
                np.array([a]), color=(0.2, 1.0, 0.3), point_size=11, render_points_as_spheres=True
            )
            plotter.add_points(
                np.array([b]), color=(1.0, 0.25, 0.2), point_size=11, render_points_as_spheres=True
            )
        else:
            t = np.linspace(0, 2 * np.pi, 80)
            ring = np.column_stack(
                [
                    muscle.epicentre[0] + muscle.semi_major * np.cos(t),
                    muscle.epicentre[1] + muscle.semi_minor * np.sin(t),
                    np.full_like(t, muscle.epicentre[2] + 0.02 * extent),
                ]
            )
            plotter.add_mesh(pv.Spline(ring, 80), color=(1.0, 0.85, 0.2), line_width=3)
    plotter.add_text(
        "muscles: attachment (green), insertion (red), zones", font_size=10, color="white"
    )
    plotter.camera_position = [
        (centre[0] + 0.35 * extent, centre[1] - 0.05 * extent, centre[2] + 2.4 * extent),
        (centre[0], centre[1] - 0.1 * extent, centre[2]),
        (0.0, 1.0, 0.0),
    ]
    save(plotter, path)


@click.command("anatomy")
@click.argument("mesh", type=click.Path(dir_okay=False))
@click.argument("fdp_file", metavar="FDPFILE", type=click.Path(dir_okay=False))
@click.option(
    "-o", "--output", required=True, type=click.Path(dir_okay=False), help="PNG to write."
)
@click.option("--size", default="1400x700", show_default=True, help="Picture size WxH.")
@click.option(
    "--allow-missing", is_flag=True, help="Leave out muscles whose feature points are missing."
)
def command(mesh: str, fdp_file: str, output: str, size: str, allow_missing: bool) -> None:
    """Picture the anatomical model built from MESH and its feature points FDPFILE: the skin
    layers, the jaw and eyes, and the muscle map, so that you can see the muscles sit where the
    anatomy says.

    Example: afm anatomy samples/head.obj samples/head.fdp -o anatomy.png
    """
    from afm.builder.inputs import load_inputs
    from afm.cli import user_errors

    width, height = png_and_size(output, size)
    with user_errors():
        anatomy = load_inputs(mesh, fdp_file).anatomy(allow_missing=allow_missing)
    anatomy_picture(anatomy, output, (width, height))
    click.echo(
        f"wrote {output}: {anatomy.layers.n_columns} skin nodes x 4 layers, "
        f"{len(anatomy.springs.pairs)} springs, {len(anatomy.muscles)} muscles"
    )
