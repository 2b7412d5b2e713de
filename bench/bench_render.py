"""End-to-end speed of ``afmplay`` (load, animate, render offscreen, encode MP4), beside a bare
pyvista loop on the same mesh, measured in the same run.

    python bench/bench_render.py [--seconds 10] [--sizes 640x480,1280x720] [--repeat 2]

The model is samples/face.afm if it exists, else a face-sized stand-in built here (about 10,000
skin triangles, two eyes, 88 morph targets, eye and head rotation); the stream moves every FAP,
with visemes, an expression and the head turning. Printed per size:

* bare pyvista: ``mesh.points[:] = new; plotter.render(); plotter.screenshot()`` on the same
  parts (positions computed beforehand, normals not updated, pyvista's default lights), the
  baseline;
* afmplay loop: `player.clip.render_clip`, what the command runs after loading: blend, update
  points and normals, render, read back, stream to ffmpeg (H.264), wait for the file;
* afmplay command: the installed command in a subprocess, start-up and all.

Targets: the command at least 25 fps at 640x480 on a 2-core CPU-only machine, and no more than
1.3 x the bare loop's time per frame. Times are the best of ``--repeat`` runs, the three
measurements interleaved (the machine may be shared, and its load drift).
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from functools import partial
from pathlib import Path

import numpy as np
from _common import best_time, print_table

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import afm  # noqa: E402
import fapstream  # noqa: E402
import player  # noqa: E402
from player import backend  # noqa: E402


def build_inputs(folder: Path, seconds: float) -> tuple[Path, Path, str]:
    from rendermodels import face_like_model, talking_stream

    sample = ROOT / "samples" / "face.afm"
    face = folder / "face.afm"
    if sample.exists():
        shutil.copy(sample, face)
        source = str(sample.relative_to(ROOT))
    else:
        afm.save(face_like_model(), face)
        source = "stand-in sphere face (bench)"
    stream = folder / "talk.fap"
    fapstream.write(talking_stream(seconds), stream)
    return face, stream, source


def bare_pyvista(model, positions, size: tuple[int, int]) -> None:
    """The baseline: pyvista's own way of animating a mesh offscreen."""
    from player import _vtk

    plotter = _vtk.Plotter(off_screen=True, window_size=list(size))
    plotter.disable_anti_aliasing()
    shown = []
    for part in model.parts.values():
        mesh = _vtk.PolyData.from_regular_faces(part.vertices.copy(), part.triangles)
        actor = plotter.add_mesh(mesh, color=part.material.color, smooth_shading=True)
        shown.append(actor.mapper.dataset)  # smooth shading draws a copy with normals
    plotter.screenshot(return_img=True)  # the first screenshot sets pyvista up for render()
    slices = list(player.Animator.live(model).rig.part_slices.values())
    for stacked in positions:
        for mesh, rows in zip(shown, slices, strict=True):
            mesh.points[:] = stacked[rows]
        plotter.render()
        plotter.screenshot(return_img=True)
    plotter.close()


def afmplay_loop(model, stream, size: tuple[int, int], out: Path) -> None:
    from player.clip import render_clip
    from player.render import RenderOptions

    animator = player.Animator(model, stream)
    render_clip(animator, 0, len(animator), RenderOptions(size=size), output=out)


def afmplay_command(face: Path, stream: Path, size: tuple[int, int], out: Path) -> None:
    command = shutil.which("afmplay")
    prefix = [command] if command else [sys.executable, "-m", "player.cli"]
    subprocess.run(
        [*prefix, str(face), str(stream), "-o", str(out), "--size", f"{size[0]}x{size[1]}", "-q"],
        check=True,
    )


def render_only(model, poses, size, anti_aliasing: str) -> float:
    """Seconds per frame of `Renderer.render` alone (update, normals, draw, read back)."""
    from player.render import Renderer

    with Renderer(model, size=size, anti_aliasing=anti_aliasing) as renderer:
        renderer.render(poses[0])

        def frames():
            for pose in poses:
                renderer.render(pose)

        return best_time(frames, 3) / len(poses)


def normals_per_frame(part, positions) -> tuple[float, float]:
    """Seconds per frame: our numpy normals, and vtkPolyDataNormals (splitting off)."""
    from vtkmodules.vtkFiltersCore import vtkPolyDataNormals

    from player import _vtk
    from player.render import SmoothNormals

    smooth, out = SmoothNormals(part), np.empty_like(part.vertices)
    mesh = _vtk.PolyData.from_regular_faces(part.vertices.copy(), part.triangles)
    points = _vtk.vtk_to_numpy(mesh.GetPoints().GetData())
    vtk_filter = vtkPolyDataNormals()
    vtk_filter.SetInputData(mesh)
    vtk_filter.SplittingOff()
    vtk_filter.ConsistencyOff()
    vtk_filter.ComputeCellNormalsOff()

    def ours():
        for p in positions:
            smooth(p, out)

    def theirs():
        for p in positions:
            points[:] = p
            mesh.GetPoints().GetData().Modified()
            vtk_filter.Update()

    return best_time(ours, 3) / len(positions), best_time(theirs, 3) / len(positions)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--sizes", default="640x480,1280x720")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    sizes = [tuple(int(x) for x in s.split("x")) for s in args.sizes.split(",")]

    found = backend.use_backend()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        face, stream_path, source = build_inputs(folder, args.seconds)
        model = afm.load(face)
        stream = fapstream.read(stream_path)
        animator = player.Animator(model, stream)
        frames = len(animator)
        positions = animator.batch()  # the baseline gets its positions for free
        skin_triangles = len(model.skin.triangles)
        print(
            f"model: {source}: {len(model.parts)} parts, {model.n_vertices} vertices, "
            f"{sum(len(p.triangles) for p in model.parts.values())} triangles "
            f"({skin_triangles} skin), {sum(len(k) for k in model.fap_targets.values())} FAP keys "
            f"+ {len(model.visemes)} visemes + {len(model.expressions)} expressions"
        )
        print(f"stream: {frames} frames at {animator.fps:g} fps ({animator.duration:.1f} s)")
        print(f"backend: {found}")

        rows = []
        for size in sizes:
            label = f"{size[0]}x{size[1]}"
            out = folder / f"out_{label}.mp4"
            # Interleaved, best of each: a shared machine's load drifts during a run.
            runs = {
                "bare": partial(bare_pyvista, model, positions, size),
                "loop": partial(afmplay_loop, model, stream, size, out),
                "command": partial(afmplay_command, face, stream_path, size, out),
            }
            best = dict.fromkeys(runs, float("inf"))
            for _ in range(args.repeat):
                for name, run in runs.items():
                    best[name] = min(best[name], best_time(run, 1))
            bare, loop, command = best["bare"], best["loop"], best["command"]
            base_ms = 1000 * bare / frames
            for name, seconds in (
                ("bare pyvista loop", bare),
                ("afmplay loop (render+encode)", loop),
                ("afmplay command (all)", command),
            ):
                ms = 1000 * seconds / frames
                rows.append(
                    (
                        label,
                        name,
                        f"{seconds:.2f}",
                        f"{frames / seconds:.1f}",
                        f"{ms:.1f}",
                        f"{ms / base_ms:.2f}",
                    )
                )
        poses = list(animator.frames(0, 50))
        skin_rows = animator.part_slices[model.skin.name]
        ours, theirs = normals_per_frame(model.skin, [p.stacked[skin_rows] for p in poses])
        print_table(
            f"vertex normals of the skin ({skin_triangles} triangles), per frame",
            ("method", "ms"),
            [
                ("numpy, area-weighted (used)", f"{1000 * ours:.2f}"),
                ("vtkPolyDataNormals, no splitting", f"{1000 * theirs:.2f}"),
            ],
        )
        aa_rows = []
        for smoothing in ("none", "fxaa", "msaa"):
            seconds = render_only(model, poses, sizes[0], smoothing)
            aa_rows.append((smoothing, f"{1000 * seconds:.1f}", f"{1 / seconds:.1f}"))
        print_table(
            f"Renderer.render alone at {sizes[0][0]}x{sizes[0][1]}, by anti-aliasing",
            ("anti-aliasing", "ms/frame", "fps"),
            aa_rows,
        )
        print_table(
            "afmplay end to end vs a bare pyvista loop (best of "
            f"{args.repeat}; ratio = time per frame / bare loop's)",
            ("size", "what", "seconds", "fps", "ms/frame", "ratio"),
            rows,
        )


if __name__ == "__main__":
    main()
