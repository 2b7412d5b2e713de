"""Fuzz targets for the face-model readers: ``.afm`` files, FDP files and meshes.

`TARGETS` maps "afm", "fdp" and "mesh" to a `fuzz_core.Target`. Each mutation starts from the
project's own files (``samples/face.afm``, ``samples/head.fdp``, ``samples/head.obj``, the shared
corpus's FDP file, small meshes made here in each format) and does what a hostile or broken
file would: byte flips and truncation; for an .afm, sizes and CRCs in the zip headers that lie,
truncated and huge members, JSON integers no float holds, NaN and infinities, .npy members of the
wrong shape or dtype, missing and extra members; for an FDP file, digits such as '²', indices of
thousands of digits, missing fields, both the text and the Xface XML form; for a mesh, coincident
vertices by the thousand, faces that index out of range, NaN and huge coordinates, headers whose
counts lie.

``run`` reads a case as a user's program would: `afm.load` and then the player's `Rig` and a
posed frame (contact tables too for one loaded model in eight, picked by the file's bytes: they
take most of a second on the sample); `afm.read_fdp` and `afm.resolve_fdps` onto the mesh it
names; `afm.read_mesh`. A frame that is not finite fails the case: a model that loads must play.
"""

from __future__ import annotations

import io
import json
import os
import random
import struct
import sys
import tempfile
import zipfile
import zlib
from collections.abc import Callable
from functools import cache
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from fuzz_core import Target  # noqa: E402

import afm  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "samples"
CORPUS = ROOT.parent / "shared" / "corpus"

# -- values a hostile file puts where a number belongs ---------------------------------------------

HUGE_INTS = [10**20, 10**40, 10**309, -(10**400), 2**31, 2**63, 2**64 + 1]
ODD_NUMBERS = [float("nan"), float("inf"), float("-inf"), 1e308, -1e308, 3e38, 1e31, -0.0, 0]
ODD_JSON = [None, True, "1", [], {}, [1, 2], [[0, 0, 0]], "parts/0/vertices.npy"]


def _odd_value(rng: random.Random):
    return rng.choice([*HUGE_INTS, *ODD_NUMBERS, *ODD_JSON, rng.randint(-(2**31), 2**31)])


def _flip_bytes(data: bytes, rng: random.Random) -> bytes:
    if not data:
        return bytes([rng.randrange(256)])
    out = bytearray(data)
    for _ in range(rng.randint(1, 8)):
        out[rng.randrange(len(out))] = rng.randrange(256)
    return bytes(out)


def _truncate(data: bytes, rng: random.Random) -> bytes:
    return data[: rng.randrange(len(data) + 1)]


def _damaged(data: bytes, rng: random.Random, kind: float, flips: float, cuts: float):
    """Flipped bytes for ``kind`` below ``flips``, a truncation below ``cuts``, else None."""
    if kind < flips:
        return _flip_bytes(data, rng)
    return _truncate(data, rng) if kind < cuts else None


# -- .afm: zip-level and manifest-level --------------------------------------------------------------


@cache
def _unpacked(data: bytes) -> tuple[dict[str, bytes], dict]:
    """A seed's members (inflated) and manifest, once per seed."""
    with zipfile.ZipFile(io.BytesIO(data)) as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    return members, json.loads(members["manifest.json"])


def _pack(members: dict[str, bytes], rng: random.Random) -> bytes:
    # Stored members are quick to write; some cases deflate, so that lies meet the inflater.
    method = zipfile.ZIP_DEFLATED if rng.random() < 0.3 else zipfile.ZIP_STORED
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", method, compresslevel=1) as archive:
        for name, content in members.items():
            archive.writestr(name, content)
    return out.getvalue()


def _npy(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array, allow_pickle=False)
    return buffer.getvalue()


def _npy_header(shape: tuple, descr: str = "<f4", fortran: bool = False) -> bytes:
    buffer = io.BytesIO()
    header = {"descr": descr, "fortran_order": fortran, "shape": shape}
    np.lib.format.write_array_header_1_0(buffer, header)
    return buffer.getvalue()


def _leaves(node, path=()):
    """Every (path, value) of a JSON tree: numbers, strings, and the lists and objects too."""
    yield path, node
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _leaves(value, (*path, key))
    elif isinstance(node, list):
        for index, value in enumerate(node):
            yield from _leaves(value, (*path, index))


def _set(tree, path, value) -> None:
    for key in path[:-1]:
        tree = tree[key]
    tree[path[-1]] = value


def _mutate_manifest(manifest: dict, members: dict[str, bytes], rng: random.Random) -> None:
    leaves = list(_leaves(manifest))[1:]
    path, value = rng.choice(leaves)
    kind = rng.random()
    if kind < 0.45:  # a number where a number was, but hostile
        numbers = [(p, v) for p, v in leaves if isinstance(v, (int, float))]
        path, value = rng.choice(numbers or leaves)
        _set(manifest, path, _odd_value(rng))
    elif kind < 0.52:
        _set(manifest, path, _odd_value(rng))
    elif kind < 0.6:  # a string that makes sense elsewhere: another role, part or member name
        strings = [(p, v) for p, v in leaves if isinstance(v, str)]
        if strings:
            path, _ = rng.choice(strings)
            words = [v for _, v in strings] + list(afm.ROLES)
            _set(manifest, path, rng.choice(words))
    elif kind < 0.75:  # a field gone, or one more
        parent = manifest
        for key in path[:-1]:
            parent = parent[key]
        if isinstance(parent, dict):
            parent.pop(path[-1])
            if rng.random() < 0.3:
                parent["extra"] = _odd_value(rng)
        else:
            del parent[path[-1]]
    elif kind < 0.85:  # a member name pointing elsewhere or nowhere
        names = [(p, v) for p, v in leaves if isinstance(v, str) and v.endswith(".npy")]
        if names:
            path, _ = rng.choice(names)
            _set(manifest, path, rng.choice([*members, "nowhere.npy", "../../etc/passwd"]))
    elif kind < 0.93:  # an empty or doubled list
        lists = [(p, v) for p, v in leaves if isinstance(v, list) and v]
        if lists:
            path, value = rng.choice(lists)
            _set(manifest, path, [] if rng.random() < 0.5 else value + value)
    else:  # whole tables gone
        for key in rng.sample(sorted(manifest), rng.randint(1, 3)):
            manifest.pop(key)


def _mutate_array(content: bytes, rng: random.Random) -> bytes:
    try:
        array = np.load(io.BytesIO(content), allow_pickle=False)
    except ValueError:
        return _flip_bytes(content, rng)
    kind = rng.randrange(9)
    flat = array.reshape(-1)
    if kind == 0 and flat.size and array.dtype.kind == "f":
        flat[rng.randrange(flat.size)] = rng.choice([np.nan, np.inf, -np.inf, 3e38, -3e38, 1e31])
        return _npy(array)
    if kind == 1 and flat.size and array.dtype.kind == "i":
        flat[rng.randrange(flat.size)] = rng.choice([-1, 2**31 - 1, len(flat), -(2**31)])
        return _npy(array)
    if kind == 2:
        dtype = rng.choice(["<f8", ">f4", "<i8", "<u4", "<f2", "|u1", "<c8"])
        return _npy(array.astype(dtype))
    if kind == 3:
        shapes = [array.T, array.reshape(-1), array[:0], array[None]]
        shapes += [array[:, :1]] if array.ndim > 1 else [array.reshape(-1, 1)]
        return _npy(np.ascontiguousarray(rng.choice(shapes)))
    if kind == 4:  # a header that lies about the data behind it
        shape = tuple(rng.choice([10**9, 2**31, 0, s + 1]) for s in array.shape) or (10**9,)
        return _npy_header(shape, array.dtype.str, rng.random() < 0.2) + content[128:]
    if kind == 5:
        return _npy_header(array.shape, rng.choice(["|O", "<U3", "[('a', '<f4')]", "<f4"]), True)
    if kind == 6 and array.ndim and len(array) > 1:  # rows repeated (duplicate indices)
        return _npy(np.ascontiguousarray(array[np.zeros(len(array), np.int64)]))
    if kind == 7:
        return _truncate(content, rng)
    return _flip_bytes(content, rng)


def _patch_headers(data: bytes, rng: random.Random) -> bytes:
    """Sizes or CRCs in a member's local and central headers that lie."""
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as archive:
            info = rng.choice(archive.infolist())
    except zipfile.BadZipFile:
        return _flip_bytes(data, rng)
    field = rng.choice([(14, 16, info.CRC), (18, 20, info.compress_size), (22, 24, info.file_size)])
    value = rng.choice([0, 1, field[2] + 1, max(field[2] - 1, 0), field[2] * 1000, 2**32 - 1])
    value = value if field[0] != 14 else field[2] ^ rng.randrange(1, 2**32)
    packed = struct.pack("<I", value % 2**32)
    out = bytearray(data)
    where = rng.choice(["local", "central", "both"])
    if where in ("local", "both"):
        out[info.header_offset + field[0] : info.header_offset + field[0] + 4] = packed
    if where in ("central", "both"):
        entry = out.find(b"PK\x01\x02")
        name = info.filename.encode()
        while entry >= 0 and out[entry + 46 : entry + 46 + len(name)] != name:
            entry = out.find(b"PK\x01\x02", entry + 4)
        if entry >= 0:
            out[entry + field[1] : entry + field[1] + 4] = packed
    return bytes(out)


def _huge_member(rng: random.Random) -> bytes:
    """A member that inflates far beyond what it costs to store."""
    if rng.random() < 0.5:
        return _npy_header((rng.choice([10**6, 10**8, 10**10]), 3)) + bytes(rng.choice([0, 100]))
    return _npy_header((4 * 2**20, 3)) + bytes(48 * 2**20)  # 48 MB of zeros, deflates to 50 KB


def mutate_afm(data: bytes, rng: random.Random) -> bytes:
    """One hostile variant of an .afm file."""
    kind = rng.random()
    damaged = _damaged(data, rng, kind, 0.08, 0.12)
    if damaged is not None:
        return damaged
    members, manifest = _unpacked(data)
    members = dict(members)
    manifest = json.loads(json.dumps(manifest))
    arrays = [name for name in members if name.endswith(".npy")]
    if kind < 0.55:
        for _ in range(rng.choice([1, 1, 1, 2, 3])):
            _mutate_manifest(manifest, members, rng)
    elif kind < 0.8:
        for _ in range(rng.choice([1, 1, 2])):
            name = rng.choice(arrays)
            members[name] = _mutate_array(members[name], rng)
    elif kind < 0.85:
        members.pop(rng.choice(arrays))
    elif kind < 0.88:
        members[f"extra/{rng.randrange(100)}.npy"] = _npy(np.zeros(3))
    elif kind < 0.92:
        members[rng.choice(arrays)] = _huge_member(rng)
    elif kind < 0.95:
        name = rng.choice(arrays)
        members[name] = _truncate(members[name], rng)
    members["manifest.json"] = json.dumps(manifest).encode()  # NaN and Infinity as JSON reads them
    packed = _pack(members, rng)
    if kind >= 0.95:
        packed = _patch_headers(packed, rng)
    return packed


# -- FDP files: text and Xface XML -----------------------------------------------------------------

ODD_INDICES = ["²", "٣", "9" * 4301, "9" * 20, "-1", "1.5", "nan", "1e999", "", "0x10", "+3", "१"]
ODD_NAMES = ["12.1", "2.99", "2.1.1", "x", "", "².1", "02.01", "11.6"]


def _xface(text: str) -> str:
    """The text form's index lines as Xface XML (``<fdp name= index= affects=>``)."""
    lines = ['<?xml version="1.0"?>', "<xfdp>", ' <head><fapu ES0="69" IRISD0="16" ENS0="51" '
             'MNS0="30" MW0="50"/></head>', " <source>"]  # fmt: skip
    for raw in text.splitlines():
        fields = raw.split("#", 1)[0].split()
        if len(fields) >= 2 and fields[1].isdigit():
            part = next((f[5:] for f in fields if f.startswith("part=")), "")
            affects = f' affects="{part}"' if part else ""
            lines.append(f'  <fdp name="{fields[0]}" index="{fields[1]}"{affects}/>')
    return "\n".join([*lines, " </source>", "</xfdp>", ""])


def mutate_fdp(data: bytes, rng: random.Random) -> bytes:
    """One hostile variant of an FDP file, in its text or Xface form."""
    text = data.decode("utf-8", "replace")
    if rng.random() < 0.4 and not text.lstrip().startswith("<"):
        text = _xface(text)
    damaged = _damaged(text.encode(), rng, rng.random(), 0.15, 0.25)
    if damaged is not None:
        return damaged
    lines = text.splitlines()
    for _ in range(rng.randint(1, 3)):
        if not lines:
            break
        k = rng.randrange(len(lines))
        line = lines[k]
        choice = rng.randrange(7)
        if choice == 0:  # an index no vertex has
            if 'index="' in line:
                start = line.index('index="') + 7
                line = line[:start] + rng.choice(ODD_INDICES) + line[line.index('"', start) :]
            else:
                fields = line.split(" ")
                if len(fields) > 1:
                    fields[1] = rng.choice(ODD_INDICES)
                line = " ".join(fields)
        elif choice == 1:  # an unknown point
            line = line.replace(line.split(" ")[0], rng.choice(ODD_NAMES), 1)
            line = line.replace('name="', f'name="{rng.choice(ODD_NAMES)}', 1)
        elif choice == 2:  # fields dropped or added
            fields = line.split(" ")
            line = " ".join(fields[: rng.randrange(len(fields) + 1)] + ["7"] * rng.randint(0, 2))
        elif choice == 3:
            lines.insert(k, line)  # given twice
            continue
        elif choice == 4:  # positions and FAPU values no float holds as a length
            value = rng.choice(["nan", "inf", "-inf", "1e309", "9" * 400, "1e-320"])
            line = f"{line.split(' ')[0]} {value} 0 0" if 'name="' not in line else line
            line = line.replace('MW0="50"', f'MW0="{value}"')
        elif choice == 5:  # a part that is not there, or an empty one
            line += rng.choice([" part=", " part=hat", ' affects=""', " part=skin part=eye_l"])
        else:
            del lines[k]
            continue
        lines[k] = line
    out = "\n".join(lines) + "\n"
    encoding = rng.choice(["utf-8"] * 8 + ["utf-16", "latin-1"])
    return out.encode(encoding, "replace")


# -- meshes: OBJ, OFF, PLY, STL ----------------------------------------------------------------------

#: What the mesh target writes a case as, by how the file starts (a mutation may change that).
_MAGIC_SUFFIX = [(b"OFF", ".off"), (b"ply", ".ply"), (b"solid", ".stl"), (b"AFMFUZZSTL", ".stl")]


def _small_meshes(folder: Path) -> list[Path]:
    """A small mesh (a few triangles with a seam) in each format the mesh target fuzzes."""
    import meshio

    points = np.array(
        [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0.5, 1], [1, 0, 0]], np.float64
    )
    cells = [("triangle", np.array([[0, 1, 2], [0, 2, 3], [0, 5, 4], [2, 3, 4]], np.int32))]
    mesh = meshio.Mesh(points, cells)
    paths = []
    # Written under a name of this process's, then renamed: workers make them side by side.
    scratch = folder / f"writing-{os.getpid()}"
    for name, kind, options in (
        ("small.off", "off", {}),
        ("small_ascii.ply", "ply", {"binary": False}),
        ("small_binary.ply", "ply", {"binary": True}),
        ("small_ascii.stl", "stl", {"binary": False}),
        ("small_binary.stl", "stl", {"binary": True}),
    ):
        meshio.write(scratch, mesh, file_format=kind, **options)
        if name == "small_binary.stl":  # a header that says which format it is
            scratch.write_bytes(b"AFMFUZZSTL".ljust(80, b" ") + scratch.read_bytes()[80:])
        os.replace(scratch, folder / name)
        paths.append(folder / name)
    scratch.write_text(
        "o skin\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n"
        "f 1/1 2/2 3/3 4/4\no eye_l\nv 5 0 0\nv 6 0 0\nv 5 1 0\nf 5 6 7\n"
    )
    os.replace(scratch, folder / "small.obj")
    return [*paths, folder / "small.obj"]


@cache
def mesh_seeds() -> list[Path]:
    folder = Path(tempfile.gettempdir()) / "afmplay-fuzz-seeds"
    folder.mkdir(exist_ok=True)
    return [SAMPLES / "head.obj", *_small_meshes(folder)]


def _coincident(text: str, rng: random.Random) -> str:
    """Thousands of copies of one vertex (and faces over them), as a welding stress."""
    count = rng.choice([2000, 10000, 50000])
    lines = text.splitlines()
    if text.startswith("OFF") and len(lines) > 2:
        try:
            n_vertices, n_faces, _ = (int(x) for x in lines[1].split())
        except ValueError:
            return text
        vertex = lines[2]
        faces = [f"3 {n_vertices + k} {n_vertices + k + 1} {n_vertices + k + 2}" for k in range(0, count - 2, 3)]  # fmt: skip
        body = lines[2 : 2 + n_vertices] + [vertex] * count + lines[2 + n_vertices :] + faces
        return "\n".join(["OFF", f"{n_vertices + count} {n_faces + len(faces)} 0", *body]) + "\n"
    vertex = next((line for line in lines if line.startswith("v ")), "v 0 0 0")
    faces = [f"f -{k} -{k + 1} -{k + 2}" for k in range(1, count - 2, 3)]
    return "\n".join([*lines, *([vertex] * count), *faces]) + "\n"


def _mutate_mesh_text(text: str, rng: random.Random) -> str:
    lines = text.splitlines()
    if not lines:
        return text
    kind = rng.randrange(6)
    if kind == 0:
        return _coincident(text, rng)
    k = rng.randrange(len(lines))
    fields = lines[k].split()
    if kind == 1 and fields:  # a face or a count that points past the end
        j = rng.randrange(len(fields))
        fields[j] = rng.choice(["0", "-1", "999999", "4294967296", "9" * 4400, "-999999", "1.5"])
    elif kind == 2 and fields:  # a coordinate no vertex has
        j = rng.randrange(len(fields))
        fields[j] = rng.choice(["nan", "inf", "-inf", "1e308", "1e39", "-0", "9" * 400])
    elif kind == 3:
        lines.insert(k, lines[k])
    elif kind == 4 and fields:
        fields = fields[: rng.randrange(len(fields) + 1)]
    else:
        del lines[k]
        return "\n".join(lines) + "\n"
    lines[k] = " ".join(fields)
    return "\n".join(lines) + "\n"


def _mutate_binary_stl(data: bytes, rng: random.Random) -> bytes:
    out = bytearray(data)
    if len(out) >= 84 and rng.random() < 0.5:  # the triangle count lies
        count = rng.choice([0, 1, 2**31, 2**32 - 1, (len(out) - 84) // 50 + 1])
        out[80:84] = struct.pack("<I", count)
        return bytes(out)
    if len(out) >= 96 and rng.random() < 0.7:  # a coordinate no vertex has
        at = 84 + 12 + 4 * rng.randrange(9) + 50 * rng.randrange(max(1, (len(out) - 84) // 50))
        out[at : at + 4] = struct.pack("<f", rng.choice([float("nan"), float("inf"), 3e38]))
        return bytes(out)
    return _flip_bytes(data, rng)


def mutate_mesh(data: bytes, rng: random.Random) -> bytes:
    """One hostile variant of a mesh file in any of the fuzzed formats."""
    damaged = _damaged(data, rng, rng.random(), 0.15, 0.25)
    if damaged is not None:
        return damaged
    if data.startswith(b"AFMFUZZSTL") or (data.startswith(b"ply") and b"binary" in data[:200]):
        return (
            _mutate_binary_stl(data, rng)
            if data.startswith(b"AFMFUZZSTL")
            else _flip_bytes(data, rng)
        )
    return _mutate_mesh_text(data.decode("latin-1"), rng).encode("latin-1", "replace")


def _mesh_suffix(data: bytes) -> str:
    return next((suffix for magic, suffix in _MAGIC_SUFFIX if data.startswith(magic)), ".obj")


def read_mesh_case(path: Path) -> object:
    """`afm.read_mesh` on the case, named with the suffix its first bytes call for."""
    data = path.read_bytes()
    suffix = _mesh_suffix(data)
    if suffix == path.suffix:
        return afm.read_mesh(path)
    with tempfile.TemporaryDirectory() as folder:
        renamed = Path(folder) / f"case{suffix}"
        renamed.write_bytes(data)
        return afm.read_mesh(renamed)


# -- running a case ----------------------------------------------------------------------------------


@cache
def _meshes() -> dict[str, afm.ImportedMesh]:
    meshes = {"head": afm.read_mesh(SAMPLES / "head.obj")}
    candide = CORPUS / "faces" / "candide3" / "candide3.obj"
    if candide.exists():
        meshes["candide"] = afm.read_mesh(candide)
    return meshes


def read_fdp_case(path: Path) -> object:
    """`afm.read_fdp`, then `afm.resolve_fdps` onto the mesh the points belong to (points that
    name parts: the sample head; points that do not: CANDIDE-3, a one-part mesh)."""
    points = afm.read_fdp(path)
    meshes = _meshes()
    names_parts = any(entry.part for entry in points.entries)
    mesh = meshes["head"] if names_parts or "candide" not in meshes else meshes["candide"]
    return afm.resolve_fdps(points, mesh.parts, mesh.file_index)


def _frame() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    values = np.where(np.arange(68) % 2, 400.0, -250.0)
    return values, np.array([3, 7, 40, 0]), np.array([2, 50, 5, 20, 0, 0])


def load_and_play(path: Path) -> object:
    """`afm.load`, then what a player does first: compile the rig and pose a frame."""
    from player.blend import Rig

    model = afm.load(path)
    contact = zlib.crc32(path.read_bytes()) % 8 == 0
    rig = Rig(model, contact=contact)
    for frame in (np.zeros(68), _frame()[0]):
        positions = rig.positions(frame, *_frame()[1:])
        if not np.all(np.isfinite(positions)):
            raise AssertionError("the model loaded, but a posed frame is not finite")
    return model


def _existing(*paths: Path) -> Callable[[], list[Path]]:
    return lambda: [p for p in paths if p.exists()]


TARGETS = {
    "afm": Target(
        name="afm",
        seeds=_existing(SAMPLES / "face.afm"),
        mutate=mutate_afm,
        suffix=".afm",
        run=load_and_play,
        allowed=(afm.AFMFormatError,),
    ),
    "fdp": Target(
        name="fdp",
        seeds=_existing(SAMPLES / "head.fdp", CORPUS / "faces" / "candide3" / "candide3.fdp"),
        mutate=mutate_fdp,
        suffix=".fdp",
        run=read_fdp_case,
        allowed=(afm.FDPError,),
    ),
    "mesh": Target(
        name="mesh",
        seeds=mesh_seeds,
        mutate=mutate_mesh,
        suffix=".obj",
        run=read_mesh_case,
        allowed=(afm.MeshError,),
    ),
}
