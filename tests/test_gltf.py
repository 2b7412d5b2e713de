"""glTF 2.0: `afm export` and `player.gltf_export` (what the .glb holds, frame for frame as the
player plays it), `afm.read_mesh` on .glb/.gltf, and the Khronos glTF-Validator's verdict.

The validator is the npm package gltf-validator, found under .tools/node_modules (.ci/run
installs it: `npm install --prefix .tools gltf-validator three`); without node or the package
those tests skip.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from gltfscene import Scene

import afm
import fapstream
from afm.cli import main as afm_main
from afm.glb import unpack
from player import Animator, Rig
from player.gltf_export import export_glb

ROOT = Path(__file__).resolve().parents[1]
NODE_MODULES = ROOT / ".tools" / "node_modules"


@pytest.fixture(scope="module")
def sample():
    return afm.load(ROOT / "samples" / "face.afm")


@pytest.fixture(scope="module")
def speech():
    return fapstream.read(ROOT / "samples" / "speech.fap")


@pytest.fixture(scope="module")
def exported(sample, speech, tmp_path_factory):
    folder = tmp_path_factory.mktemp("gltf")
    still, animated = folder / "face.glb", folder / "talk.glb"
    export_glb(sample, still)
    summary = export_glb(sample, animated, stream=speech)
    return still, animated, summary


def head_size(model) -> float:
    return float(np.ptp(model.skin.vertices, axis=0).max())


def validate(path: Path) -> dict:
    node = shutil.which("node")
    if node is None or not (NODE_MODULES / "gltf-validator").is_dir():
        pytest.skip("node or the npm package gltf-validator is missing (see module doc)")
    done = subprocess.run(
        [node, str(ROOT / "tests" / "js" / "validate_gltf.js"), str(path)],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "NODE_PATH": str(NODE_MODULES)},
        check=True,
    )
    return json.loads(done.stdout)


@pytest.mark.parametrize("which", [0, 1], ids=["model", "with animation"])
def test_the_khronos_validator_finds_nothing(exported, which):
    report = validate(exported[which])
    assert (report["errors"], report["warnings"]) == (0, 0), report["messages"][:5]


def test_every_frame_is_the_players_own(sample, speech, exported):
    """Morph weights and node motion reproduce the player's frames (contact correction aside)."""
    _, animated, summary = exported
    scene = Scene(animated)
    animator = Animator(Rig(sample, contact=False), speech)
    frames = animator.batch()
    slices = animator.part_slices
    assert scene.frames == len(frames) == summary.frames
    worst = 0.0
    for f in range(0, len(frames), 5):
        positions = scene.positions(f)
        for name, rows in slices.items():
            error = np.abs(positions[name] / summary.scale - frames[f][rows]).max()
            worst = max(worst, error)
    assert worst <= 1e-5 * head_size(sample)


def test_round_trip_through_read_mesh(sample, exported):
    still, _, summary = exported
    imported = afm.read_mesh(still)
    assert list(imported.parts) == list(sample.parts)
    tolerance = 1e-5 * head_size(sample)
    for name, part in sample.parts.items():
        back = imported.parts[name]
        assert np.abs(back.vertices / summary.scale - part.vertices).max() <= tolerance
        assert np.array_equal(back.triangles, part.triangles)
        if part.colors is not None:
            assert np.abs(back.colors.astype(int) - part.colors).max() <= 1
    assert any("morph targets not read" in note for note in imported.notes)


def test_each_target_comes_back(sample, exported):
    """Every key, viseme and expression: its shares (one per region) add up to its deltas."""
    scene = Scene(exported[0])
    tolerance = 1e-5 * head_size(sample)
    meshes = {m["name"]: i for i, m in enumerate(scene.doc.json["meshes"])}
    skin = meshes["skin"]
    names = scene.target_names(skin)
    found = {}
    for k, name in enumerate(names):
        base = name.split("@eye")[0]  # the region shares of a viseme or expression
        found[base] = found.get(base, 0) + scene.target(skin, k)
    n = len(sample.skin)
    expected = {}
    for number, keys in sample.fap_targets.items():
        fap = fapstream.FAPS[number].name
        for key in keys:
            expected[f"fap{number:02d}_{fap}@{key.reference:g}"] = key
    for number, target in sample.visemes.items():
        expected[f"viseme_{fapstream.VISEMES[number].name}"] = target
    for number, target in sample.expressions.items():
        expected[f"expression_{fapstream.EXPRESSIONS[number].name}"] = target
    checked = 0
    for name, target in expected.items():
        displacement = target.displacements.get("skin")
        if displacement is None:
            continue
        deltas = displacement.dense(n)
        assert name in found, name
        # mesh-local units: the model's own (the root node holds the scale to metres)
        assert np.abs(found[name] - deltas).max() <= tolerance, name
        checked += 1
    assert checked >= 150
    assert "fap03_open_jaw@" in " ".join(names) and "viseme_aa" in names
    assert "expression_joy" in names


def test_rigid_parts_are_nodes_under_the_head(sample, exported):
    _, animated, summary = exported
    scene = Scene(animated)
    document = scene.doc.json
    nodes = {n["name"]: n for n in document["nodes"]}
    index = {n["name"]: i for i, n in enumerate(document["nodes"])}
    assert set(nodes["jaw"]["children"]) == {index["teeth_lower"], index["tongue"]}
    assert index["jaw"] in nodes["head"]["children"]
    assert index["eye_l"] in nodes["head"]["children"]
    assert nodes["face"]["scale"] == [0.001] * 3  # millimetres to metres
    moved = {
        (document["nodes"][c["target"]["node"]]["name"], c["target"]["path"])
        for c in document["animations"][0]["channels"]
    }
    assert {("skin", "weights"), ("head", "rotation"), ("jaw", "rotation")} <= moved
    # each node sits, at rest, on the joint it turns about (so a user turns it there)
    eye_centre = next(c.pivot for c in sample.rigid if c.part == "eye_l" and c.kind == "rotate")
    joints = {"head": sample.head_pivot, "jaw": sample.jaw.pivot, "eye_l": eye_centre}
    for name, joint in joints.items():
        where = scene.world(index[name], {})[:3, 3]
        assert np.allclose(where, np.asarray(joint) * summary.scale, atol=1e-9), name


def test_short_names(sample, tmp_path):
    path = tmp_path / "short.glb"
    export_glb(sample, path, names="short")
    names = Scene(path).target_names(0)
    assert "aa" in names and "joy" in names
    assert any(n.startswith("open_jaw@") for n in names)


def test_afm_export_command(tmp_path):
    output = tmp_path / "talk.glb"
    face = ROOT / "samples" / "face.afm"
    stream = ROOT / "samples" / "speech.fap"
    result = CliRunner().invoke(
        afm_main, ["export", str(face), "-o", str(output), "--animation", str(stream)]
    )
    assert result.exit_code == 0, result.output
    assert "millimetres" in result.output and "not in the glTF: the sound" in result.output
    document, _ = unpack(output.read_bytes())
    assert len(document["animations"]) == 1


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["-o", "{tmp}/x.gltf"], "must be a .glb"),
        (["-o", "{tmp}/missing/x.glb"], "does not exist"),
        (["-o", "{tmp}/x.glb", "--fps", "30"], "--fps needs --animation"),
        (["-o", "{tmp}/x.glb", "--animation", "{tmp}/none.fap"], "no such FAP stream"),
    ],
)
def test_afm_export_mistakes_write_nothing(tmp_path, args, message):
    face = str(ROOT / "samples" / "face.afm")
    result = CliRunner().invoke(afm_main, ["export", face, *[a.format(tmp=tmp_path) for a in args]])
    assert result.exit_code != 0 and message in result.output, result.output
    assert "Traceback" not in result.output
    assert list(tmp_path.iterdir()) == []


def test_a_failed_export_leaves_no_file(sample, tmp_path, monkeypatch):
    import player.gltf_export as gltf_export

    def broken(*args, **kwargs):
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(gltf_export, "pack", broken)
    with pytest.raises(RuntimeError):
        export_glb(sample, tmp_path / "x.glb")
    assert list(tmp_path.iterdir()) == []


# -- reading glTF --------------------------------------------------------------------------------


def _as_gltf(glb: Path, folder: Path, change=None) -> Path:
    """The .glb rewritten as .gltf + .bin (and changed by ``change(document)``)."""
    document, binary = unpack(glb.read_bytes())
    (folder / "mesh.bin").write_bytes(binary)
    document["buffers"] = [{"byteLength": len(binary), "uri": "mesh.bin"}]
    if change is not None:
        change(document)
    path = folder / "mesh.gltf"
    path.write_text(json.dumps(document))
    return path


def test_gltf_with_external_buffer_and_node_transforms(sample, exported, tmp_path):
    still = exported[0]

    def move(document):
        face = next(n for n in document["nodes"] if n["name"] == "face")
        face["translation"] = [1.0, 2.0, 3.0]
        face["rotation"] = [0.0, np.sin(np.pi / 4), 0.0, np.cos(np.pi / 4)]  # 90 degrees about y

    path = _as_gltf(still, tmp_path, move)
    skin = afm.read_mesh(path).parts["skin"].vertices.astype(np.float64)
    x = sample.skin.vertices.astype(np.float64) * 0.001
    expected = np.column_stack([x[:, 2], x[:, 1], -x[:, 0]]) + [1.0, 2.0, 3.0]
    assert np.abs(skin - expected).max() < 1e-6


@pytest.mark.parametrize("extension", ["KHR_draco_mesh_compression", "EXT_meshopt_compression"])
def test_compressed_files_are_refused_by_name(exported, tmp_path, extension):
    def compress(document):
        document["extensionsUsed"] = [extension]
        document["extensionsRequired"] = [extension]

    path = _as_gltf(exported[0], tmp_path, compress)
    with pytest.raises(afm.MeshError, match=extension):
        afm.read_mesh(path)


@pytest.mark.parametrize(
    "damage",
    [
        lambda data: data[:100],
        lambda data: b"glTF" + data[4:8] + b"\xff\xff\xff\x7f" + data[12:],
        lambda data: data[:20] + b"{not json" + data[29:],
    ],
    ids=["truncated", "lying length", "bad json"],
)
def test_damaged_glb_is_a_mesh_error(exported, tmp_path, damage):
    path = tmp_path / "bad.glb"
    path.write_bytes(damage(exported[0].read_bytes()))
    with pytest.raises(afm.MeshError, match="bad.glb"):
        afm.read_mesh(path)


def test_textures_and_uvs_survive(tmp_path):
    from rendermodels import sphere_model

    model = sphere_model()
    skin = model.skin
    rng = np.random.default_rng(1)
    texture = rng.integers(0, 255, (16, 32, 3), dtype=np.uint8)
    uvs = rng.uniform(0, 1, (len(skin), 2)).astype(np.float32)
    material = afm.Material(color=(0.8, 0.6, 0.5), texture=texture)
    model.parts["skin"] = skin.copy(uvs=uvs, material=material)
    path = tmp_path / "textured.glb"
    export_glb(model, path)
    back = afm.read_mesh(path).parts["skin"]
    assert np.abs(back.uvs - uvs).max() < 1e-6
    assert np.array_equal(back.material.texture, texture)


def test_targets_turn_the_normals_they_change(exported):
    """A target's NORMAL deltas are the change of the vertex normals it makes at full weight."""
    from player.gltf_export import _normals

    scene = Scene(exported[0])
    mesh = {m["name"]: i for i, m in enumerate(scene.doc.json["meshes"])}["skin"]
    primitive = scene.doc.json["meshes"][mesh]["primitives"][0]
    rest = scene.doc.accessor(primitive["attributes"]["POSITION"]).astype(np.float64)
    normals = scene.doc.accessor(primitive["attributes"]["NORMAL"]).astype(np.float64)
    triangles = scene.doc.accessor(primitive["indices"]).reshape(-1, 3).astype(np.int64)
    names = scene.target_names(mesh)
    k = names.index("viseme_aa")
    target = primitive["targets"][k]
    assert "NORMAL" in target
    moved = _normals(rest + scene.target(mesh, k), triangles)
    turned = normals + scene.doc.accessor(target["NORMAL"])
    assert np.abs(turned - moved).max() < 2e-3
