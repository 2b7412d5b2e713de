"""What the picture commands (`afm anatomy`, `afm points`) share: their options' checks, and
writing the plotter's image."""

from __future__ import annotations

from pathlib import Path

import click
import numpy as np


def png_and_size(output: str, size: str) -> tuple[int, int]:
    """Check that ``output`` is a .png and parse ``size`` (WxH), or raise click's usage error."""
    if not output.lower().endswith(".png"):
        raise click.BadParameter("the picture is written as PNG", param_hint="-o")
    try:
        width, height = (int(v) for v in size.lower().split("x"))
    except ValueError:
        raise click.BadParameter(f"expected WxH, got {size!r}", param_hint="--size") from None
    return width, height


def polydata(vertices: np.ndarray, triangles: np.ndarray):
    """A pyvista mesh of (V, 3) vertices and (T, 3) triangles."""
    from player._vtk import PolyData

    faces = np.column_stack([np.full(len(triangles), 3), triangles]).ravel()
    return PolyData(np.asarray(vertices, np.float64), faces)


def save(plotter, path: str | Path) -> None:
    """Render ``plotter``, write its image to ``path`` (PNG, atomically) and close it."""
    from player.video import write_png

    plotter.render()
    image = plotter.screenshot(return_img=True)
    plotter.close()
    write_png(path, image[:, :, :3])
