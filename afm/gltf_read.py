"""glTF 2.0 heads (.glb, .gltf) as parts, for `afm.read_mesh`.

Each mesh primitive of the default scene becomes a part named after its node (or its mesh),
with the node transforms applied, so the vertices come out where a viewer shows them. UVs
(flipped back to the OBJ convention, v up), vertex colours and the base-colour texture are
kept; morph targets, skins and animations are not read (the neutral mesh is what `afm build`
needs), and the notes say so. Compressed files (Draco, meshopt, KTX2/Basis) are refused with the
extension named: decompress them first (for example with gltf-transform).
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from afm.errors import MeshError
from afm.glb import Document, GltfError, load_uri
from afm.model import Material, Part

#: Extensions that compress geometry or textures: reading them needs a decoder this reader lacks.
COMPRESSED = {
    "KHR_draco_mesh_compression": "Draco-compressed geometry",
    "EXT_meshopt_compression": "meshopt-compressed buffers",
    "KHR_texture_basisu": "KTX2/Basis textures",
    "EXT_texture_webp": "WebP textures",
}


def read_gltf_parts(path, name: str) -> tuple[list[Part], list[tuple[str, int]], list[str]]:
    """(parts, file index, notes) of a .glb/.gltf file; `MeshError` naming what is wrong."""
    try:
        document = Document.read(path)
        return _parts(document, name)
    except GltfError as error:
        raise MeshError(str(error).removeprefix(f"{name}: "), name) from None
    except (KeyError, TypeError, ValueError, IndexError) as error:
        raise MeshError(
            f"not a readable glTF file ({type(error).__name__}: {error})", name
        ) from None


def _parts(document: Document, name: str):
    gltf = document.json
    required = set(gltf.get("extensionsRequired", [])) | set(gltf.get("extensionsUsed", []))
    for extension in sorted(required):
        if extension in COMPRESSED:
            raise MeshError(
                f"uses {extension} ({COMPRESSED[extension]}), which this reader cannot decode: "
                "decompress it first (e.g. gltf-transform copy in.glb out.glb)",
                name,
            )
    scenes = gltf.get("scenes", [])
    if scenes:
        scene = scenes[gltf.get("scene", 0)]
        roots = scene.get("nodes", [])
    else:  # no scene: every node that is nobody's child
        children = {c for n in gltf.get("nodes", []) for c in n.get("children", [])}
        roots = [i for i in range(len(gltf.get("nodes", []))) if i not in children]
    notes: list[str] = []
    parts: list[Part] = []
    used: set[str] = set()
    stack = [(index, np.eye(4)) for index in reversed(roots)]
    seen = set()
    while stack:
        index, parent = stack.pop()
        if index in seen:
            raise MeshError(f"node {index} is its own ancestor", name)
        seen.add(index)
        node = document.item("nodes", index)
        world = parent @ _local(node)
        if "mesh" in node:
            mesh = document.item("meshes", node["mesh"])
            label = node.get("name") or mesh.get("name") or f"mesh{node['mesh']}"
            primitives = mesh.get("primitives", [])
            for k, primitive in enumerate(primitives):
                part = _primitive(document, primitive, world, label, k, len(primitives), notes)
                if part is None:
                    continue
                part.name = _unique(part.name, used)
                parts.append(part)
            if any(p.get("targets") for p in primitives):
                notes.append(f"{label}: morph targets not read (the neutral mesh is)")
            if "skin" in node:
                notes.append(f"{label}: skinning not read (the mesh as bound)")
        for child in reversed(node.get("children", [])):
            stack.append((child, world))
    file_index = [(p.name, i) for p in parts for i in range(len(p))]
    return parts, file_index, notes


def _local(node: dict) -> np.ndarray:
    if "matrix" in node:
        return np.array(node["matrix"], np.float64).reshape(4, 4).T  # column-major
    m = np.eye(4)
    x, y, z, w = np.asarray(node.get("rotation", [0.0, 0.0, 0.0, 1.0]), np.float64)
    rotation = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    m[:3, :3] = rotation * np.asarray(node.get("scale", [1.0, 1.0, 1.0]), np.float64)
    m[:3, 3] = node.get("translation", [0.0, 0.0, 0.0])
    return m


def _triangles(mode: int, indices: np.ndarray, label: str, name: str) -> np.ndarray | None:
    if mode == 4:
        if len(indices) % 3:
            raise MeshError(f"{label}: {len(indices)} indices is not a multiple of 3", name)
        return indices.reshape(-1, 3)
    if mode == 5:  # strip: every other triangle turned back
        t = np.stack([indices[:-2], indices[1:-1], indices[2:]], axis=1)
        t[1::2] = t[1::2][:, [1, 0, 2]]
        return t
    if mode == 6:  # fan
        return np.stack([np.full(len(indices) - 2, indices[0]), indices[1:-1], indices[2:]], 1)
    return None


def _primitive(document, primitive, world, label, k, count, notes) -> Part | None:
    name = document.name
    where = label if count == 1 else f"{label}_{k}"
    attributes = primitive.get("attributes", {})
    if "POSITION" not in attributes:
        notes.append(f"{where}: a primitive without positions, skipped")
        return None
    local = document.accessor(attributes["POSITION"]).astype(np.float64)
    if local.ndim != 2 or local.shape[1] != 3:
        raise MeshError(f"{where}: POSITION must be VEC3", name)
    n = len(local)
    if "indices" in primitive:
        indices = document.accessor(primitive["indices"]).astype(np.int64).reshape(-1)
    else:
        indices = np.arange(n)
    if indices.size and (indices.min() < 0 or indices.max() >= n):
        raise MeshError(f"{where}: an index names vertex {int(indices.max())} of {n}", name)
    mode = int(primitive.get("mode", 4))
    triangles = _triangles(mode, indices, where, name)
    if triangles is None:
        notes.append(f"{where}: points or lines (mode {mode}), skipped")
        return None
    vertices = local @ world[:3, :3].T + world[:3, 3]
    if np.linalg.det(world[:3, :3]) < 0:  # a mirroring transform turns the faces inside out
        triangles = triangles[:, [0, 2, 1]]
    uvs = None
    if "TEXCOORD_0" in attributes:
        st = document.accessor(attributes["TEXCOORD_0"]).astype(np.float64)
        uvs = np.column_stack([st[:, 0], 1.0 - st[:, 1]])
    colors = None
    if "COLOR_0" in attributes:
        # floats, or normalized integers that the accessor already gives as 0..1
        linear = np.clip(np.asarray(document.accessor(attributes["COLOR_0"]), np.float64), 0, 1)
        linear = linear[:, :3]
        srgb = np.where(linear <= 0.0031308, 12.92 * linear, 1.055 * linear ** (1 / 2.4) - 0.055)
        colors = np.clip(np.round(srgb * 255), 0, 255).astype(np.uint8)
    material = _material(document, primitive.get("material"), notes, where)
    return Part(where, vertices, triangles, uvs=uvs, colors=colors, material=material)


def _material(document: Document, index, notes: list[str], where: str) -> Material | None:
    if index is None:
        return None
    gltf_material = document.item("materials", index)
    pbr = gltf_material.get("pbrMetallicRoughness", {})
    factor = np.asarray(pbr.get("baseColorFactor", [1.0, 1.0, 1.0, 1.0]), np.float64)[:3]
    srgb = np.where(factor <= 0.0031308, 12.92 * factor, 1.055 * factor ** (1 / 2.4) - 0.055)
    roughness = float(pbr.get("roughnessFactor", 1.0))
    # a PBR roughness back to a Phong power, the inverse of the exporter's mapping
    power = float(np.clip(2.0 / max(roughness, 0.05) ** 2 - 2.0, 1.0, 200.0))
    texture = None
    if "baseColorTexture" in pbr:
        texture = _texture(document, pbr["baseColorTexture"].get("index"), notes, where)
    return Material(
        color=tuple(float(c) for c in srgb),
        specular=0.2,
        specular_power=power,
        texture=texture,
    )


def _texture(document: Document, index, notes: list[str], where: str) -> np.ndarray | None:
    texture = document.item("textures", index)
    if "source" not in texture:
        notes.append(f"{where}: a texture without an image (an extension's?), not read")
        return None
    image = document.item("images", texture["source"])
    if "bufferView" in image:
        data, _ = document.view_bytes(image["bufferView"])
    else:
        data = load_uri(image.get("uri", ""), Path(document.name))
    try:
        from PIL import Image

        with Image.open(io.BytesIO(data)) as opened:
            return np.asarray(opened.convert("RGBA" if opened.mode in ("RGBA", "LA") else "RGB"))
    except Exception as error:  # PIL raises many kinds for a bad image
        notes.append(f"{where}: its base-colour image could not be decoded ({error})")
        return None


def _unique(name: str, used: set[str]) -> str:
    candidate, k = name, 1
    while candidate in used:
        k += 1
        candidate = f"{name}_{k}"
    used.add(candidate)
    return candidate
