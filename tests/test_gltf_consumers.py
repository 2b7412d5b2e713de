"""The exported .glb in the programs people use: Blender 3.4's own glTF importer (shape keys and
the action), and three.js's GLTFLoader in headless Chromium (a frame's silhouette against
afmplay's own render of the same pose from the same camera).

Each skips, saying why, where its program is missing: `blender` (Debian: blender and
python3-numpy), `chromium` with the npm package three under .tools/node_modules. .ci/run installs
them.
"""

from __future__ import annotations

import functools
import http.server
import json
import os
import shutil
import subprocess
import threading
import urllib.parse
from pathlib import Path

import numpy as np
import pytest
from rendermodels import read_image, require_backend

import afm
import fapstream
from player import Animator
from player.gltf_export import export_glb
from player.render import Renderer, RenderOptions

ROOT = Path(__file__).resolve().parents[1]
NODE_MODULES = ROOT / ".tools" / "node_modules"
SIZE = (320, 240)
FRAME = 15  # "Hello": the mouth open, the head turned a little
BACKGROUND = (0.0, 0.0, 1.0)  # pure blue: no part of the face is that colour


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    model = afm.load(ROOT / "samples" / "face.afm")
    stream = fapstream.read(ROOT / "samples" / "speech.fap")
    path = tmp_path_factory.mktemp("consumers") / "talk.glb"
    summary = export_glb(model, path, stream=stream)
    return model, stream, path, summary


@pytest.mark.slow
def test_blender_imports_the_shape_keys_and_the_action(exported):
    blender = shutil.which("blender")
    if blender is None:
        pytest.skip("blender is not installed (Debian: apt-get install blender python3-numpy)")
    model, stream, path, summary = exported
    done = subprocess.run(
        [
            blender,
            "-b",
            "--factory-startup",
            "--python",
            str(ROOT / "tests" / "js" / "blender_gltf.py"),
            "--",
            str(path),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    lines = [line for line in done.stdout.splitlines() if line.startswith("RESULT")]
    if not lines and "No module named 'numpy'" in done.stdout + done.stderr:
        pytest.skip("Blender's Python has no numpy (Debian: apt-get install python3-numpy)")
    assert lines, done.stdout[-2000:] + done.stderr[-2000:]
    result = json.loads(lines[-1][len("RESULT") :])
    from gltfscene import Scene

    expected = Scene(path).target_names(0)
    skin = result["meshes"]["skin"]
    assert skin["vertices"] == len(model.skin)
    assert skin["shape_keys"] == expected and len(expected) == summary.targets
    last = (summary.frames - 1) / stream.fps * result["fps"]
    ranges = result["actions"]
    assert any(name.endswith("skin") for name in ranges)  # the shape keys' action
    for start, end in ranges.values():
        assert start == pytest.approx(0.0, abs=1e-3) and end == pytest.approx(last, abs=0.05)


class _Quiet(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args) -> None:
        pass


def _serve(folder: Path):
    handler = functools.partial(_Quiet, directory=str(folder))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server


def _silhouette(image: np.ndarray) -> np.ndarray:
    background = np.array(BACKGROUND) * 255
    return np.abs(image.astype(float) - background).sum(axis=2) > 60


def test_three_js_draws_the_frame_afmplay_draws(exported, tmp_path):
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        pytest.skip("chromium is not installed (Debian: apt-get install chromium)")
    if not (NODE_MODULES / "three").is_dir():
        pytest.skip("the npm package three is missing (npm install --prefix .tools three)")
    require_backend()
    model, stream, path, summary = exported

    animator = Animator(model, stream)
    pose = next(animator.frames(FRAME, FRAME + 1))
    with Renderer(model, RenderOptions(size=SIZE, background=BACKGROUND)) as renderer:
        ours = renderer.render(pose)
        camera = renderer.camera

    site = tmp_path / "site"
    site.mkdir()
    os.symlink(NODE_MODULES, site / "node_modules")
    shutil.copy(ROOT / "tests" / "js" / "three_pose.html", site / "pose.html")
    shutil.copy(path, site / "talk.glb")
    scale = summary.scale
    view = {
        "position": [c * scale for c in camera.position],
        "target": [c * scale for c in camera.focal_point],
        "up": list(camera.view_up),
        "fov": camera.view_angle,
        "near": 0.01,
        "far": 100.0,
    }
    query = urllib.parse.urlencode(
        {
            "file": "/talk.glb",
            "time": FRAME / stream.fps,
            "camera": json.dumps(view),
            "w": SIZE[0],
            "h": SIZE[1],
            "background": "#0000ff",
        }
    )
    server = _serve(site)
    try:
        shot = tmp_path / "three.png"
        url = f"http://127.0.0.1:{server.server_address[1]}/pose.html?{query}"
        subprocess.run(
            [
                chromium,
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--enable-unsafe-swiftshader",
                "--use-angle=swiftshader",
                "--hide-scrollbars",
                f"--window-size={SIZE[0]},{SIZE[1]}",
                "--virtual-time-budget=30000",
                f"--screenshot={shot}",
                url,
            ],
            capture_output=True,
            timeout=180,
            check=True,
        )
    finally:
        server.shutdown()
    theirs = read_image(shot)
    assert theirs.shape == ours.shape
    a, b = _silhouette(ours), _silhouette(theirs)
    assert a.sum() > 0.1 * a.size  # the face is there
    iou = (a & b).sum() / (a | b).sum()
    assert iou >= 0.97, f"silhouette IoU {iou:.3f}"
