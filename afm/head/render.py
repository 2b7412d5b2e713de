"""Offscreen pictures of a head (front, three-quarter, profile, feature points). Imports pyvista lazily."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .model import Head

VIEWS = {
    # name: (camera direction from the focus, up)
    "front": ((0.0, 0.05, 1.0), (0.0, 1.0, 0.0)),
    "three_quarter": ((0.72, 0.12, 0.68), (0.0, 1.0, 0.0)),
    "profile": ((1.0, 0.05, 0.0), (0.0, 1.0, 0.0)),
}


def _polydata(pv, part):
    faces = np.hstack([np.full((len(part.triangles), 1), 3), part.triangles]).ravel()
    mesh = pv.PolyData(part.vertices.astype(float), faces)
    if part.colors is not None:
        mesh.point_data["rgb"] = part.colors
    # Keep creases (lip and lid edges) sharp, smooth elsewhere.
    return mesh.compute_normals(feature_angle=70.0, split_vertices=True, auto_orient_normals=False)


def render_head_views(
    head: Head,
    outdir: str | os.PathLike,
    size: tuple[int, int] = (640, 480),
    prefix: str = "head_",
    fdp_view: bool = True,
    section_view: bool = True,
) -> list[Path]:
    """Write ``{prefix}front.png``, ``three_quarter``, ``profile``, ``fdps`` (feature points as dots) and
    ``section`` (the head cut open along the midline: mouth cavity, eye socket, teeth, tongue) into ``outdir``.

    Uses VTK offscreen rendering (EGL when available: set VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow on a
    machine without display).
    """
    os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    import pyvista as pv

    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    meshes = {k: _polydata(pv, p) for k, p in head.parts.items()}
    focus = np.array([0.0, -18.0, 20.0])
    written = []
    shots = list(VIEWS.items())
    if fdp_view:
        shots.append(("fdps", VIEWS["front"]))
    for name, (d, up) in shots:
        pl = pv.Plotter(off_screen=True, window_size=size, lighting="none")
        pl.set_background((0.93, 0.93, 0.95))
        for k, m in meshes.items():
            spec = 0.25 if k.startswith("eye") else 0.08
            pl.add_mesh(
                m,
                scalars="rgb",
                rgb=True,
                smooth_shading=True,
                specular=spec,
                specular_power=30,
                ambient=0.18,
                diffuse=0.85,
            )
        d = np.asarray(d) / np.linalg.norm(d)
        cam = focus + 600.0 * d
        pl.add_light(
            pv.Light(
                position=tuple(focus + 600 * np.array([0.4, 0.5, 0.8])),
                focal_point=tuple(focus),
                intensity=0.75,
            )
        )
        pl.add_light(
            pv.Light(
                position=tuple(focus + 600 * np.array([-0.7, 0.1, 0.5])),
                focal_point=tuple(focus),
                intensity=0.35,
            )
        )
        pl.add_light(
            pv.Light(
                position=tuple(focus + 600 * np.array([0.0, 0.3, -1.0])),
                focal_point=tuple(focus),
                intensity=0.25,
            )
        )
        if name == "fdps":
            pts = np.array([head.fdp_position(n) for n in head.fdps])
            pl.add_points(
                pts, color=(0.05, 0.55, 0.95), point_size=7, render_points_as_spheres=True
            )
        pl.camera_position = [tuple(cam), tuple(focus), up]
        pl.camera.view_angle = 30.0
        pl.render()
        path = out / f"{prefix}{name}.png"
        pl.screenshot(str(path))
        pl.close()
        written.append(path)
    if section_view:
        written.append(_section(pv, head, meshes, out / f"{prefix}section.png", size))
    return written


def _section(pv, head, meshes, path, size):
    """Cross-sections of all parts: at the midline (mouth cavity, teeth, tongue) and through the left eye's
    centre (socket wrapped behind the eyeball), seen from the face's left side."""
    colours = {
        "skin": (0.55, 0.35, 0.3),
        "eye_l": (0.2, 0.35, 0.8),
        "eye_r": (0.2, 0.35, 0.8),
        "teeth_upper": (0.55, 0.55, 0.5),
        "teeth_lower": (0.55, 0.55, 0.5),
        "tongue": (0.85, 0.25, 0.3),
    }
    cx = float(head.landmarks["eye_centre_l"][0])
    pl = pv.Plotter(off_screen=True, window_size=size, shape=(1, 2), border=False)
    for col, (x0, focus, zoom) in enumerate(
        [(0.0, (0.0, -40.0, 30.0), 1.0), (cx, (cx, -5.0, 60.0), 2.4)]
    ):
        pl.subplot(0, col)
        pl.set_background((1.0, 1.0, 1.0))
        for k, m in meshes.items():
            cut = m.slice(normal=(1.0, 0.0, 0.0), origin=(x0, 0.0, 0.0))
            if cut.n_points:
                pl.add_mesh(cut, color=colours[k], line_width=2.5)
        pl.add_text(f"x = {x0:.1f} mm", font_size=9, color="black")
        f = np.array(focus)
        pl.camera_position = [tuple(f + (600.0, 0.0, 0.0)), tuple(f), (0.0, 1.0, 0.0)]
        pl.enable_parallel_projection()
        pl.camera.parallel_scale = 150.0 / zoom
    pl.render()
    pl.screenshot(str(path))
    pl.close()
    return path
