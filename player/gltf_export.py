"""A face model, and a stream played on it, as glTF 2.0 (.glb) for Blender, three.js and engines.

Every morph target of the model becomes a glTF morph target of the meshes it moves (sparse
where it moves few vertices), named in ``mesh.extras.targetNames``: ``fap03_open_jaw@400`` for a
low-level key (FAP 3 at 400 units), ``viseme_aa``, ``expression_joy``. Each target also turns the normals it changes (NORMAL deltas), so viewers shade a moved
face as moved. The player fades visemes
and expressions region by region where low-level FAPs drive the region (`player.regions`), so
on the skin each of them is split into its share of each region it moves: ``viseme_aa`` (the
lower face), ``viseme_aa@eyelids``, ``viseme_aa@eyebrows``. Setting all of a viseme's shares to
one weight plays it whole.

Rigid motion is node motion: one node per part under a ``head`` node (FAPs 48-50), the parts
that ride the jaw under a ``jaw`` node. With a stream, the animation is the player's own: its
weights frame by frame (several keys per FAP, the rule for FAPs 1 and 2, the regions), the jaw,
the eyes and the head, sampled at the stream's (or the given) frame rate and interpolated
linearly between frames. What glTF cannot hold: the sound, and the contact correction the
player applies to each frame (`player.contact`); `ExportSummary.left_out` says so.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

import fapstream
from afm.glb import ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER, Builder, pack
from afm.model import AnimatableFaceModel, Part
from afm.topology import vertex_normals
from fapstream.atomic import atomic_output
from fapstream.stream import FapStream
from fapstream.tables import MAX_EXPRESSION, MAX_VISEME
from player import kernels
from player.animator import Animator
from player.blend import Rig
from player.regions import REGIONS

NAME_STYLES = ("mpeg4", "short")
_REGION_SUFFIX = ("", "@eyelids", "@eyebrows")
# A region's share of a target that moves no vertex farther than this (times the head's size)
# is left out: it is the smoothing's tail, not a motion.
_NEGLIGIBLE = 1e-6
# A normal that turns by less than this (a unit vector's change) is left as it is.
_NORMAL_CHANGE = 1e-3


@dataclass
class ExportSummary:
    """What `export_glb` wrote."""

    path: str
    bytes: int
    meshes: int
    targets: int  # morph targets over all meshes
    frames: int  # 0 without an animation
    scale: float  # metres per model unit
    left_out: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class _Target:
    name: str
    row: int  # the Rig's weight column
    region: int  # -1: not split (a low-level key); else the region whose share this is
    displacements: dict  # part -> Displacement


def guess_scale(model: AnimatableFaceModel) -> float:
    """Metres per model unit, from the head's size: a head is about a quarter metre across, so
    one hundreds of units across is in millimetres, tens in centimetres, else metres."""
    skin = model.skin.vertices
    size = float(np.linalg.norm(skin.max(axis=0) - skin.min(axis=0)))
    if size > 100:
        return 0.001
    if size > 10:
        return 0.01
    return 1.0


def target_names(model: AnimatableFaceModel, rig: Rig, style: str = "mpeg4") -> list[_Target]:
    """Every glTF morph target, in the order of the Rig's weights (high-level ones per region)."""
    if style not in NAME_STYLES:
        raise ValueError(f"names must be one of {', '.join(NAME_STYLES)}, got {style!r}")
    out = []
    for row, (number, reference) in enumerate(rig.key_names):
        key = next(k for k in model.fap_targets[number] if k.reference == reference)
        fap = fapstream.FAPS[number].name
        label = f"fap{number:02d}_{fap}" if style == "mpeg4" else fap
        out.append(_Target(f"{label}@{reference:g}", row, -1, key.displacements))
    row = len(rig.key_names)
    high = [("viseme", fapstream.VISEMES, model.visemes, MAX_VISEME)]
    high.append(("expression", fapstream.EXPRESSIONS, model.expressions, MAX_EXPRESSION))
    for kind, table, targets, top in high:
        for number in range(1, top + 1):
            if number not in targets:
                continue
            label = table[number].name if style == "short" else f"{kind}_{table[number].name}"
            for region in range(len(REGIONS)):
                suffix = _REGION_SUFFIX[region]
                out.append(_Target(label + suffix, row, region, targets[number].displacements))
            row += 1
    return out


def _target_deltas(
    target: _Target, part: Part, rig: Rig, threshold: float
) -> tuple[np.ndarray, np.ndarray] | None:
    """(indices, deltas) of ``target`` on ``part`` (its region's share), or None if it moves
    nothing there."""
    displacement = target.displacements.get(part.name)
    if displacement is None or not len(displacement.indices):
        return None
    indices, deltas = displacement.indices, displacement.deltas.astype(np.float64)
    if target.region >= 0:
        rows = rig.part_slices[part.name]
        share = rig.regions.masks[target.region, rows][indices]
        deltas = deltas * share[:, None]
    moving = np.abs(deltas).max(axis=1) > threshold
    if not moving.any():
        return None
    return indices[moving], deltas[moving].astype(np.float32)


def _normals(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Unit vertex normals (`afm.topology.vertex_normals`); +z where a vertex has no triangle,
    since glTF asks every normal to be of unit length."""
    out = vertex_normals(vertices, triangles)
    out[~np.any(out, axis=1)] = (0.0, 0.0, 1.0)
    return out.astype(np.float32)


def _normal_deltas(
    part: Part, triangles: np.ndarray, base: np.ndarray, indices: np.ndarray, deltas: np.ndarray
) -> tuple[np.ndarray, np.ndarray] | None:
    """(indices, normal deltas) of a target at full weight: how its vertex normals turn, so that
    a viewer shades the moved face as it is (viewers blend normals with the same weights)."""
    moved = part.vertices.astype(np.float64).copy()
    moved[indices] += deltas
    change = _normals(moved, triangles) - base
    turning = np.flatnonzero(np.abs(change).max(axis=1) > _NORMAL_CHANGE)
    if not len(turning):
        return None
    return turning, change[turning].astype(np.float32)


def _linear(srgb: np.ndarray) -> np.ndarray:
    """sRGB 0..1 -> linear (glTF's colours are linear)."""
    srgb = np.asarray(srgb, np.float64)
    return np.where(srgb <= 0.04045, srgb / 12.92, ((srgb + 0.055) / 1.055) ** 2.4)


def _material(part: Part, builder: Builder, images: list, textures: list) -> dict:
    material = part.material
    # Phong's specular power to a PBR roughness: sharp highlights (high power) are smooth.
    roughness = float(np.clip(np.sqrt(2.0 / (material.specular_power + 2.0)), 0.05, 1.0))
    pbr = {
        "baseColorFactor": [*_linear(material.color).tolist(), 1.0],
        "metallicFactor": 0.0,
        "roughnessFactor": roughness,
    }
    if part.colors is not None:
        pbr["baseColorFactor"] = [1.0, 1.0, 1.0, 1.0]  # the vertex colours carry it
    if material.texture is not None and part.uvs is not None:
        images.append({"bufferView": builder.view(_png(material.texture)), "mimeType": "image/png"})
        textures.append({"source": len(images) - 1})
        pbr["baseColorTexture"] = {"index": len(textures) - 1}
        pbr["baseColorFactor"] = [1.0, 1.0, 1.0, 1.0]
    return {"name": part.name, "pbrMetallicRoughness": pbr, "doubleSided": part.role == "skin"}


def _png(image: np.ndarray) -> bytes:
    """A PNG of an (H, W, 3|4) uint8 image (filter 0 rows, zlib)."""
    import struct
    import zlib

    image = np.ascontiguousarray(image, np.uint8)
    height, width, channels = image.shape
    raw = b"".join(b"\0" + image[y].tobytes() for y in range(height))

    def chunk(kind: bytes, data: bytes) -> bytes:
        body = kind + data
        return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body))

    colour = 2 if channels == 3 else 6
    header = struct.pack(">IIBBBBB", width, height, 8, colour, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", header)
        + chunk(b"IDAT", zlib.compress(raw, 6))
        + chunk(b"IEND", b"")
    )


def _quaternions(rotations: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotation matrices -> (N, 4) unit quaternions (x, y, z, w), w >= 0."""
    m = rotations
    w = np.sqrt(np.maximum(0.0, 1.0 + m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2])) / 2
    x = np.sqrt(np.maximum(0.0, 1.0 + m[:, 0, 0] - m[:, 1, 1] - m[:, 2, 2])) / 2
    y = np.sqrt(np.maximum(0.0, 1.0 - m[:, 0, 0] + m[:, 1, 1] - m[:, 2, 2])) / 2
    z = np.sqrt(np.maximum(0.0, 1.0 - m[:, 0, 0] - m[:, 1, 1] + m[:, 2, 2])) / 2
    x = np.copysign(x, m[:, 2, 1] - m[:, 1, 2])
    y = np.copysign(y, m[:, 0, 2] - m[:, 2, 0])
    z = np.copysign(z, m[:, 1, 0] - m[:, 0, 1])
    q = np.stack([x, y, z, w], axis=1)
    return (q / np.linalg.norm(q, axis=1, keepdims=True)).astype(np.float32)


def _frame_maps(rig: Rig, values: np.ndarray, weights: np.ndarray, activity: np.ndarray):
    """Per frame: the head's map, the jaw's, and each part's before the head (3 x 4 affine,
    model units), exactly as `kernels.pose` composes them (contact aside). ``weights`` has the
    neutral face's column first, as the kernels' rows."""
    (jaw_rows, _, channel_index, channel_float, head, jaw, jaw_parts, *_rest) = rig._pose_tables
    first_high = rig._first_high
    n, parts = len(values), len(rig.part_names)
    head_maps = np.empty((n, 3, 4))
    jaw_maps = np.empty((n, 3, 4))
    part_maps = np.empty((n, parts, 3, 4))
    identity = np.hstack([np.eye(3), np.zeros((3, 1))])
    for f in range(n):
        fade = 1.0 - activity[f, 0]
        share = weights[f].astype(np.float64).copy()
        share[first_high:] *= fade
        amounts = share @ jaw_rows
        head_map = identity
        pitch, yaw, roll = values[f, 47], values[f, 48], values[f, 49]
        if head[3] != 0.0 and (pitch or yaw or roll):
            turn = kernels.head_rotation_matrix(pitch * head[4], yaw * head[4], roll * head[4])
            head_map = kernels._about(turn, head[:3])
        head_maps[f] = head_map
        jaw_map = jaw_maps[f] = kernels._jaw_map(jaw, amounts)
        for p in range(parts):
            part_map = jaw_map if jaw_parts[p] else identity
            for c in range(len(channel_index)):
                if channel_index[c, 1] != p:
                    continue
                amount = values[f, channel_index[c, 0]] * channel_float[c, 6]
                if amount != 0.0:
                    step = kernels._channel_map(channel_index[c, 2], channel_float[c], amount)
                    part_map = kernels._then(part_map, step)
            part_maps[f, p] = part_map
    return head_maps, jaw_maps, part_maps


def _activity(rig: Rig, values: np.ndarray) -> np.ndarray:
    """(N, G) each region's low-level drive per frame (`kernels._region_activity`)."""
    tables = rig.regions
    out = np.zeros((len(values), tables.masks.shape[0]))
    for f in range(len(values)):
        kernels._region_activity(values[f], tables.fap_region, tables.scale, out[f])
    return out


def export_glb(
    model: AnimatableFaceModel,
    path: str | os.PathLike,
    *,
    stream: FapStream | None = None,
    fps: float | None = None,
    names: str = "mpeg4",
    scale: float | None = None,
) -> ExportSummary:
    """Write ``model`` (and ``stream`` played on it, baked) to ``path`` as a .glb, atomically.

    ``scale`` is metres per model unit (glTF is in metres); by default it is guessed from the
    head's size (`guess_scale`). ``fps`` resamples the stream as ``afmplay --fps`` does.
    """
    rig = Rig(model, contact=False)
    scale = guess_scale(model) if scale is None else float(scale)
    if not (np.isfinite(scale) and scale > 0):
        raise ValueError(f"scale must be positive, got {scale}")
    skin = model.skin.vertices
    threshold = _NEGLIGIBLE * float(np.linalg.norm(skin.max(axis=0) - skin.min(axis=0)))
    targets = target_names(model, rig, names)
    builder = Builder()
    meshes, materials, images, textures = [], [], [], []
    nodes: list[dict] = []
    part_node: dict[str, int] = {}
    mesh_targets: dict[str, list[_Target]] = {}
    origins = _origins(model)
    for part in model.parts.values():
        triangles = part.triangles
        local = (part.vertices - origins[part.name]).astype(np.float32)
        attributes = {
            "POSITION": builder.accessor(local, target=ARRAY_BUFFER, bounds=True),
            "NORMAL": builder.accessor(_normals(part.vertices, triangles), target=ARRAY_BUFFER),
        }
        if part.uvs is not None:
            # glTF's v runs down the image, OBJ's and VTK's up
            flipped = np.column_stack([part.uvs[:, 0], 1.0 - part.uvs[:, 1]]).astype(np.float32)
            attributes["TEXCOORD_0"] = builder.accessor(flipped, target=ARRAY_BUFFER)
        if part.colors is not None:
            colours = _linear(part.colors / 255.0).astype(np.float32)
            attributes["COLOR_0"] = builder.accessor(colours, target=ARRAY_BUFFER)
        index_type = np.uint16 if len(part) <= 0xFFFF else np.uint32
        indices = builder.accessor(
            triangles.reshape(-1).astype(index_type), target=ELEMENT_ARRAY_BUFFER
        )
        materials.append(_material(part, builder, images, textures))
        primitive = {"attributes": attributes, "indices": indices, "material": len(materials) - 1}
        moving = []
        morphs = []
        base_normals = _normals(part.vertices, triangles)
        for target in targets:
            found = _target_deltas(target, part, rig, threshold)
            if found is not None:
                moving.append(target)
                morph = {"POSITION": builder.sparse_vec3(len(part), *found)}
                turned = _normal_deltas(part, triangles, base_normals, *found)
                if turned is not None:
                    morph["NORMAL"] = builder.sparse_vec3(len(part), *turned)
                morphs.append(morph)
        mesh = {"name": part.name, "primitives": [primitive]}
        if morphs:
            primitive["targets"] = morphs
            mesh["weights"] = [0.0] * len(morphs)
            mesh["extras"] = {"targetNames": [t.name for t in moving]}
        meshes.append(mesh)
        mesh_targets[part.name] = moving
        node = {"name": part.name, "mesh": len(meshes) - 1}
        _place(node, origins[part.name] - origins[_parent_of(model, part.name)])
        nodes.append(node)
        part_node[part.name] = len(nodes) - 1

    jaw_parts = list(model.jaw.parts) if model.jaw is not None else []
    head_children = [part_node[p] for p in model.parts if p not in jaw_parts]
    if jaw_parts:
        jaw = {"name": "jaw", "children": [part_node[p] for p in jaw_parts]}
        nodes.append(_place(jaw, origins["jaw"] - origins["head"]))
        jaw_node = len(nodes) - 1
        head_children.append(jaw_node)
    nodes.append(_place({"name": "head", "children": head_children}, origins["head"]))
    head_node = len(nodes) - 1
    nodes.append({"name": "face", "children": [head_node], "scale": [scale] * 3})
    root = len(nodes) - 1

    document = {
        "asset": {"version": "2.0", "generator": f"afmplay {fapstream.__version__}"},
        "scene": 0,
        "scenes": [{"name": "face", "nodes": [root]}],
        "nodes": nodes,
        "meshes": meshes,
        "materials": materials,
        "extras": {"model_units_per_metre": 1.0 / scale},
    }
    if images:
        document["images"] = images
        document["textures"] = textures
    left_out = []
    frames = 0
    if stream is not None:
        animator = Animator(rig, stream, fps=fps)
        frames = len(animator)
        if frames:
            layout = _Layout(targets, mesh_targets, part_node, jaw_parts, head_node, origins)
            if jaw_parts:
                layout.jaw_node = jaw_node
            document["animations"] = [_animation(rig, animator, layout, builder)]
        left_out.append("the sound (glTF has none: play the WAV beside it)")
        left_out.append(
            "the player's contact correction (lips, teeth, tongue, eyes), which is not linear "
            "in the weights: where a stream presses the lips together they may overlap a little"
        )
    document["buffers"] = [{"byteLength": 0}]
    document["bufferViews"] = builder.buffer_views
    document["accessors"] = builder.accessors
    binary = builder.binary
    document["buffers"][0]["byteLength"] = len(binary)
    data = pack(document, binary)
    with atomic_output(path, binary=True) as handle:
        handle.write(data)
    return ExportSummary(
        path=str(path),
        bytes=len(data),
        meshes=len(meshes),
        targets=sum(len(t) for t in mesh_targets.values()),
        frames=frames,
        scale=scale,
        left_out=left_out,
    )


@dataclass
class _Layout:
    """Where the animation's channels go."""

    targets: list[_Target]
    mesh_targets: dict[str, list[_Target]]
    part_node: dict[str, int]
    jaw_parts: list[str]
    head_node: int
    origins: dict[str, np.ndarray]
    jaw_node: int = -1


def _animation(rig: Rig, animator: Animator, layout: _Layout, builder: Builder) -> dict:
    """The stream as one glTF animation: morph weights per mesh, node motion per moving part."""
    times = animator.times()
    values, viseme, expression = animator.values_at(times)
    weights = rig._weights(*_frame_arrays(values, viseme, expression))  # neutral's 1 first
    activity = _activity(rig, values)
    head_maps, jaw_maps, part_maps = _frame_maps(rig, values, weights, activity)
    seconds = builder.accessor(times.astype(np.float32), bounds=True)
    samplers: list[dict] = []
    channels: list[dict] = []

    def channel(node: int, path: str, output: np.ndarray) -> None:
        accessor = builder.accessor(np.ascontiguousarray(output, np.float32))
        samplers.append({"input": seconds, "output": accessor, "interpolation": "LINEAR"})
        channels.append({"sampler": len(samplers) - 1, "target": {"node": node, "path": path}})

    for part, moving in layout.mesh_targets.items():
        if not moving:
            continue
        columns = []
        for target in moving:
            w = weights[:, target.row + 1].astype(np.float64)
            if target.region >= 0:
                w = w * (1.0 - activity[:, target.region])
            columns.append(w)
        channel(layout.part_node[part], "weights", np.stack(columns, axis=1).reshape(-1))

    origins = layout.origins

    def motion(node: int, maps: np.ndarray, origin: np.ndarray, parent: np.ndarray) -> None:
        """Translation and rotation channels for a node whose (N, 3, 4) maps, relative to its
        parent's and in model space, move: the node sits at ``origin`` (its parent at
        ``parent``), so it turns about it, and its translation is R origin + t - parent."""
        still = np.allclose(maps[:, :, :3], np.eye(3), atol=1e-9) and np.allclose(
            maps[:, :, 3], 0.0, atol=1e-9
        )
        if still:
            return
        rotation = maps[:, :, :3]
        channel(node, "translation", rotation @ origin + maps[:, :, 3] - parent)
        channel(node, "rotation", _quaternions(rotation))

    zero = np.zeros(3)
    motion(layout.head_node, head_maps, origins["head"], zero)
    if layout.jaw_node >= 0:
        motion(layout.jaw_node, jaw_maps, origins["jaw"], origins["head"])
    inverse_jaw = _inverse(jaw_maps)
    for p, name in enumerate(rig.part_names):
        local = part_maps[:, p]
        parent = origins["head"]
        if name in layout.jaw_parts:
            local = _compose(inverse_jaw, local)  # under the jaw node: what is left after it
            parent = origins["jaw"]
        motion(layout.part_node[name], local, origins[name], parent)
    return {"name": animator.stream.name or "stream", "samplers": samplers, "channels": channels}


def _origins(model: AnimatableFaceModel) -> dict[str, np.ndarray]:
    """Where each node sits at rest (model space): the head at its pivot, the jaw at its joint,
    an eyeball at the centre it turns about; other parts where their parent sits. So a user
    who turns a node in Blender turns it about the joint it has in the face."""
    head = np.zeros(3) if model.head_pivot is None else np.asarray(model.head_pivot, np.float64)
    out = {"head": head, "jaw": np.asarray(model.jaw.pivot) if model.jaw is not None else head}
    for name in model.parts:
        turns = [c for c in model.rigid if c.part == name and c.kind == "rotate"]
        out[name] = np.asarray(turns[0].pivot) if turns else out[_parent_of(model, name)]
    return out


def _parent_of(model: AnimatableFaceModel, part: str) -> str:
    return "jaw" if model.jaw is not None and part in model.jaw.parts else "head"


def _place(node: dict, offset: np.ndarray) -> dict:
    """``node`` translated by ``offset`` from its parent (nothing written for none)."""
    if np.any(offset != 0):
        node["translation"] = [float(x) for x in offset]
    return node


def _frame_arrays(values, viseme, expression):
    return (
        np.ascontiguousarray(values, np.float64),
        np.ascontiguousarray(viseme, np.int64),
        np.ascontiguousarray(expression, np.int64),
    )


def _inverse(maps: np.ndarray) -> np.ndarray:
    """(N, 3, 4) inverse affine maps of rigid (N, 3, 4) maps: [R^T | -R^T t]."""
    rotation = np.transpose(maps[:, :, :3], (0, 2, 1))
    shift = -np.einsum("nij,nj->ni", rotation, maps[:, :, 3])
    return np.concatenate([rotation, shift[:, :, None]], axis=2)


def _compose(outer: np.ndarray, inner: np.ndarray) -> np.ndarray:
    """(N, 3, 4) maps that apply ``inner`` then ``outer``."""
    rotation = np.einsum("nij,njk->nik", outer[:, :, :3], inner[:, :, :3])
    shift = np.einsum("nij,nj->ni", outer[:, :, :3], inner[:, :, 3]) + outer[:, :, 3]
    return np.concatenate([rotation, shift[:, :, None]], axis=2)
