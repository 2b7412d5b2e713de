"""The .afm file: a zip archive of ``manifest.json`` and ``.npy`` members.

`write` lays a model out as members (the newest version); `read` checks every field, shape, dtype
and index while it builds the model back. The layout is documented in ``docs/afm-format.md``.
Version 2 adds the jaw (`JawJoint`) and each target's jaw amounts to version 1; a version-1
file reads as a model without a jaw (its jaw-following parts move by their rigid channels).
"""

from __future__ import annotations

import io
import json
import math
import zipfile
import zlib
from typing import Any

import numpy as np

from afm._npy import NpyError, read_npy
from afm.errors import AFMFormatError
from afm.fapu import Fapu
from afm.model import (
    NO_JAW,
    ROLES,
    AnimatableFaceModel,
    Displacement,
    JawJoint,
    Material,
    MorphKey,
    MorphTarget,
    Part,
    RigidChannel,
)

VERSION = 2
VERSIONS = (1, 2)
FORMAT = "afmplay-afm"

#: What reading a damaged zip member can raise (bad CRC or lengths, an unknown or encrypted method).
ARCHIVE_ERRORS = (
    zipfile.BadZipFile,
    zlib.error,
    OSError,
    EOFError,
    ValueError,
    NotImplementedError,
    RuntimeError,
)

#: Largest magnitude of any number in a model: beyond any face in any unit, and far enough below
#: float32's 3.4e38 that a sum of many targets cannot overflow.
MAX_MAGNITUDE = 1e30
#: FAP values are 32-bit integers: a key beyond this reference could never be reached.
MAX_REFERENCE = 2.0**31
#: A channel moves by value * per_unit: with a 32-bit value that stays well below MAX_MAGNITUDE.
MAX_PER_UNIT = 1e20

# -- writing ---------------------------------------------------------------------------------------


def write(model: AnimatableFaceModel, archive: zipfile.ZipFile) -> None:
    part_numbers = {name: i for i, name in enumerate(model.parts)}

    def put(member: str, array: np.ndarray) -> str:
        buffer = io.BytesIO()
        np.save(buffer, np.ascontiguousarray(array), allow_pickle=False)
        archive.writestr(member, buffer.getvalue())
        return member

    def jaw_entry(target: MorphTarget) -> dict:
        return {} if target.jaw == NO_JAW else {"jaw": list(target.jaw)}

    def target_entry(prefix: str, target: MorphTarget) -> list[dict]:
        out = []
        for part, displacement in target.displacements.items():
            number = part_numbers[part]
            out.append(
                {
                    "part": part,
                    "indices": put(f"{prefix}/part{number}.indices.npy", displacement.indices),
                    "deltas": put(f"{prefix}/part{number}.deltas.npy", displacement.deltas),
                }
            )
        return out

    parts = []
    for name, part in model.parts.items():
        prefix = f"parts/{part_numbers[name]}"
        entry: dict[str, Any] = {
            "name": name,
            "role": part.role,
            "vertices": put(f"{prefix}/vertices.npy", part.vertices),
            "triangles": put(f"{prefix}/triangles.npy", part.triangles),
            "material": {
                "color": list(part.material.color),
                "specular": part.material.specular,
                "specular_power": part.material.specular_power,
            },
        }
        if part.uvs is not None:
            entry["uvs"] = put(f"{prefix}/uvs.npy", part.uvs)
        if part.colors is not None:
            entry["colors"] = put(f"{prefix}/colors.npy", part.colors)
        if part.material.texture is not None:
            entry["material"]["texture"] = put(
                f"{prefix}/texture.npy", np.asarray(part.material.texture, np.uint8)
            )
        parts.append(entry)

    manifest = {
        "format": FORMAT,
        "version": VERSION,
        "axes": "+x the face's own left, +y up, +z out of the face (MPEG-4)",
        "units": model.provenance.get("units", "model units"),
        "fapu": model.fapu.as_dict(),
        "fdps": {name: [part, index] for name, (part, index) in model.fdps.items()},
        "parts": parts,
        "fap_targets": [
            {
                "fap": number,
                "keys": [
                    {
                        "reference": key.reference,
                        "displacements": target_entry(f"fap/{number}/key{k}", key),
                        **jaw_entry(key),
                    }
                    for k, key in enumerate(keys)
                ],
            }
            for number, keys in sorted(model.fap_targets.items())
        ],
        "visemes": [
            {"viseme": n, "displacements": target_entry(f"viseme/{n}", t), **jaw_entry(t)}
            for n, t in sorted(model.visemes.items())
        ],
        "expressions": [
            {"expression": n, "displacements": target_entry(f"expression/{n}", t), **jaw_entry(t)}
            for n, t in sorted(model.expressions.items())
        ],
        "rigid": [
            {
                "fap": c.fap,
                "part": c.part,
                "kind": c.kind,
                "axis": list(c.axis),
                "pivot": list(c.pivot),
                "per_unit": c.per_unit,
            }
            for c in model.rigid
        ],
        "jaw": None
        if model.jaw is None
        else {
            "pivot": list(model.jaw.pivot),
            "axis": list(model.jaw.axis),
            "forward": list(model.jaw.forward),
            "sideways": list(model.jaw.sideways),
            "parts": list(model.jaw.parts),
        },
        "head_pivot": None if model.head_pivot is None else model.head_pivot.tolist(),
        "unsupported": {str(n): why for n, why in sorted(model.unsupported.items())},
        "provenance": model.provenance,
    }
    archive.writestr("manifest.json", json.dumps(manifest, indent=1, allow_nan=False))


# -- reading ---------------------------------------------------------------------------------------


class _Reader:
    """Reads members within a byte budget and checks what each field holds."""

    def __init__(self, archive: zipfile.ZipFile, filename: str, max_bytes: int) -> None:
        self.archive = archive
        self.filename = filename
        self.budget = max_bytes

    def fail(self, message: str) -> AFMFormatError:
        return AFMFormatError(message, self.filename)

    def array(self, member: Any, dtype: str, shape: tuple, where: str) -> np.ndarray:
        """Member ``member`` as an array of exactly ``dtype``; ``-1`` in ``shape`` matches any size.

        A float array must hold finite numbers of at most `MAX_MAGNITUDE`.
        """
        if not isinstance(member, str):
            raise self.fail(f"{where}: expected the name of a .npy member, found {member!r}")
        try:
            info = self.archive.getinfo(member)
        except KeyError:
            raise self.fail(f"{where}: member {member!r} is missing from the archive") from None
        if info.file_size > self.budget:
            raise self.fail(
                f"{where}: member {member!r} would unpack to {info.file_size} bytes, over the "
                "limit for the whole model (pass a larger max_bytes to load it)"
            )
        try:
            with self.archive.open(info) as handle:
                array = read_npy(handle, np.dtype(dtype), shape, self.budget)
        except NpyError as error:
            raise self.fail(f"{where}: member {member!r} {error}") from None
        except ARCHIVE_ERRORS as error:
            raise self.fail(f"{where}: member {member!r} is corrupt ({error})") from None
        self.budget -= array.nbytes
        if array.dtype.kind == "f" and not _within(array):
            raise self.fail(
                f"{where}: member {member!r} holds a NaN, an infinity or a number beyond "
                f"{MAX_MAGNITUDE:g}"
            )
        return array


def _within(array: np.ndarray) -> bool:
    # NaN fails the comparison too; chunks keep the temporary small.
    step = 1 << 16
    flat = array.reshape(-1)
    return all(
        bool(np.all(np.abs(flat[k : k + step]) <= MAX_MAGNITUDE)) for k in range(0, len(flat), step)
    )


def _get(
    obj: Any, key: str, kinds: type | tuple, where: str, filename: str, optional: bool = False
):
    if not isinstance(obj, dict):
        raise AFMFormatError(f"{where}: expected an object, found {type(obj).__name__}", filename)
    if key not in obj:
        if optional:
            return None
        raise AFMFormatError(f"{where}: field {key!r} is missing", filename)
    value = obj[key]
    if optional and value is None:
        return None
    if isinstance(value, bool) and bool not in (kinds if isinstance(kinds, tuple) else (kinds,)):
        raise AFMFormatError(f"{where}.{key}: expected a number, found {value!r}", filename)
    if not isinstance(value, kinds):
        raise AFMFormatError(
            f"{where}.{key}: expected {_kind_name(kinds)}, found {value!r:.60}", filename
        )
    return value


def _kind_name(kinds) -> str:
    kinds = kinds if isinstance(kinds, tuple) else (kinds,)
    names = {
        int: "an integer",
        float: "a number",
        str: "a string",
        list: "a list",
        dict: "an object",
    }
    return " or ".join(names.get(k, k.__name__) for k in kinds)


def _number(value: Any, where: str, filename: str, limit: float = MAX_MAGNITUDE) -> float:
    """A JSON number as a float, finite and at most ``limit`` in magnitude (JSON also gives NaN,
    Infinity and integers too large for a float)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise AFMFormatError(f"{where}: expected a number, found {value!r:.60}", filename)
    try:
        number = float(value)
    except OverflowError:
        number = math.inf
    if not abs(number) <= limit:
        raise AFMFormatError(
            f"{where}: expected a finite number of at most {limit:g} in magnitude, "
            f"found {value!r:.60}",
            filename,
        )
    return number


def _vector(value: Any, where: str, filename: str) -> tuple[float, float, float]:
    if not isinstance(value, list) or len(value) != 3:
        raise AFMFormatError(f"{where}: expected three numbers, found {value!r:.60}", filename)
    return tuple(_number(x, f"{where}[{k}]", filename) for k, x in enumerate(value))


def read(
    archive: zipfile.ZipFile, manifest: dict, filename: str, max_bytes: int
) -> AnimatableFaceModel:
    """Build the model from a version-1 archive, checking everything on the way."""
    try:
        return _read(archive, manifest, filename, max_bytes)
    except AFMFormatError:
        raise
    except (
        ValueError,
        KeyError,
        TypeError,
    ) as error:  # a record's own checks (a zero reference...)
        raise AFMFormatError(f"inconsistent model: {error}", filename) from None


def _read(
    archive: zipfile.ZipFile, manifest: dict, filename: str, max_bytes: int
) -> AnimatableFaceModel:
    reader = _Reader(archive, filename, max_bytes)
    has_jaw = manifest["version"] >= 2

    def get(obj, key, kinds, where, optional=False):
        return _get(obj, key, kinds, where, filename, optional)

    def finite(obj, key, where, limit=MAX_MAGNITUDE):
        return _number(get(obj, key, (int, float), where), f"{where}.{key}", filename, limit)

    def jaw_of(entry: dict, where: str) -> tuple[float, float, float]:
        if not has_jaw:
            return NO_JAW
        value = get(entry, "jaw", list, where, optional=True)
        return NO_JAW if value is None else _vector(value, f"{where}.jaw", filename)

    def each(key: str, where: str) -> list:
        return get(manifest, key, list, where)

    parts = []
    for k, entry in enumerate(each("parts", "manifest")):
        where = f"parts[{k}]"
        name = get(entry, "name", str, where)
        role = get(entry, "role", str, where)
        if role not in ROLES:
            raise reader.fail(f"{where}.role: {role!r} is not one of {', '.join(ROLES)}")
        vertices = reader.array(
            get(entry, "vertices", str, where), "float32", (-1, 3), f"{where}.vertices"
        )
        n = len(vertices)
        triangles = reader.array(
            get(entry, "triangles", str, where), "int32", (-1, 3), f"{where}.triangles"
        )
        if triangles.size and (triangles.min() < 0 or triangles.max() >= n):
            raise reader.fail(f"{where}.triangles: a vertex index is out of bounds (0..{n - 1})")
        uvs = colors = texture = None
        if get(entry, "uvs", str, where, optional=True) is not None:
            uvs = reader.array(entry["uvs"], "float32", (n, 2), f"{where}.uvs")
        if get(entry, "colors", str, where, optional=True) is not None:
            colors = reader.array(entry["colors"], "uint8", (n, 3), f"{where}.colors")
        material = get(entry, "material", dict, where)
        color = _vector(
            get(material, "color", list, f"{where}.material"), f"{where}.material.color", filename
        )
        if get(material, "texture", str, f"{where}.material", optional=True) is not None:
            texture = reader.array(
                material["texture"], "uint8", (-1, -1, -1), f"{where}.material.texture"
            )
            if texture.shape[2] not in (3, 4):
                raise reader.fail(
                    f"{where}.material.texture: expected RGB or RGBA, found {texture.shape}"
                )
        parts.append(
            Part(
                name,
                vertices,
                triangles,
                role=role,
                uvs=uvs,
                colors=colors,
                material=Material(
                    color=color,
                    specular=finite(material, "specular", f"{where}.material"),
                    specular_power=finite(material, "specular_power", f"{where}.material"),
                    texture=texture,
                ),
            )
        )
    if not parts:
        raise reader.fail("parts: the model has no parts (nothing to show)")
    sizes = {p.name: len(p) for p in parts}
    if len(sizes) != len(parts):
        raise reader.fail("parts: two parts share a name")

    def displacements(items: Any, where: str) -> dict[str, Displacement]:
        if not isinstance(items, list):
            raise reader.fail(f"{where}: expected a list")
        out = {}
        for j, item in enumerate(items):
            at = f"{where}[{j}]"
            part = get(item, "part", str, at)
            if part not in sizes:
                raise reader.fail(f"{at}.part: no part named {part!r}")
            indices = reader.array(get(item, "indices", str, at), "int32", (-1,), f"{at}.indices")
            deltas = reader.array(
                get(item, "deltas", str, at), "float32", (len(indices), 3), f"{at}.deltas"
            )
            if indices.size and (indices.min() < 0 or indices.max() >= sizes[part]):
                raise reader.fail(
                    f"{at}.indices: a vertex index is out of bounds for part {part!r}"
                )
            out[part] = Displacement(indices, deltas)
        return out

    fap_targets = {}
    for k, entry in enumerate(each("fap_targets", "manifest")):
        where = f"fap_targets[{k}]"
        number = get(entry, "fap", int, where)
        keys = []
        for j, key in enumerate(get(entry, "keys", list, where)):
            at = f"{where}.keys[{j}]"
            reference = finite(key, "reference", at, MAX_REFERENCE)
            keys.append(
                MorphKey(
                    displacements(get(key, "displacements", list, at), f"{at}.displacements"),
                    jaw_of(key, at),
                    reference,
                )
            )
        fap_targets[number] = keys
    high_level: dict[str, dict[int, MorphTarget]] = {}
    for table, field in (("visemes", "viseme"), ("expressions", "expression")):
        high_level[table] = {}
        for k, entry in enumerate(each(table, "manifest")):
            where = f"{table}[{k}]"
            number = get(entry, field, int, where)
            high_level[table][number] = MorphTarget(
                displacements(get(entry, "displacements", list, where), f"{where}.displacements"),
                jaw_of(entry, where),
            )
    rigid = []
    for k, entry in enumerate(each("rigid", "manifest")):
        where = f"rigid[{k}]"
        rigid.append(
            RigidChannel(
                fap=get(entry, "fap", int, where),
                part=get(entry, "part", str, where),
                kind=get(entry, "kind", str, where),
                axis=_vector(get(entry, "axis", list, where), f"{where}.axis", filename),
                pivot=_vector(get(entry, "pivot", list, where), f"{where}.pivot", filename),
                per_unit=finite(entry, "per_unit", where, MAX_PER_UNIT),
            )
        )
    jaw = None
    entry = get(manifest, "jaw", dict, "manifest", optional=True) if has_jaw else None
    if entry is not None:
        parts_of_jaw = get(entry, "parts", list, "jaw")
        if not all(isinstance(p, str) for p in parts_of_jaw):
            raise reader.fail("jaw.parts: expected a list of part names")
        jaw = JawJoint(
            pivot=_vector(get(entry, "pivot", list, "jaw"), "jaw.pivot", filename),
            axis=_vector(get(entry, "axis", list, "jaw"), "jaw.axis", filename),
            forward=_vector(get(entry, "forward", list, "jaw"), "jaw.forward", filename),
            sideways=_vector(get(entry, "sideways", list, "jaw"), "jaw.sideways", filename),
            parts=tuple(parts_of_jaw),
        )
    head_pivot = get(manifest, "head_pivot", list, "manifest", optional=True)
    fdps = {}
    for point, value in get(manifest, "fdps", dict, "manifest").items():
        if (
            not isinstance(value, list)
            or len(value) != 2
            or not isinstance(value[0], str)
            or not isinstance(value[1], int)
            or isinstance(value[1], bool)
        ):
            raise reader.fail(
                f"fdps.{point}: expected [part name, vertex index], found {value!r:.60}"
            )
        fdps[point] = (value[0], value[1])
    unsupported = {}
    for number, why in get(manifest, "unsupported", dict, "manifest").items():
        if not (number.isascii() and number.isdigit() and len(number) <= 2) or not isinstance(
            why, str
        ):
            raise reader.fail(f"unsupported.{number}: expected a FAP number and a reason")
        unsupported[int(number)] = why
    fapu_fields = get(manifest, "fapu", dict, "manifest")
    fapu_fields = {key: finite(fapu_fields, key, "fapu") for key in fapu_fields}
    model = AnimatableFaceModel(
        parts=parts,
        fdps=fdps,
        fapu=Fapu.from_dict(fapu_fields),
        fap_targets=fap_targets,
        visemes=high_level["visemes"],
        expressions=high_level["expressions"],
        rigid=rigid,
        jaw=jaw,
        head_pivot=None
        if head_pivot is None
        else np.array(_vector(head_pivot, "head_pivot", filename)),
        unsupported=unsupported,
        provenance=get(manifest, "provenance", dict, "manifest"),
    )
    # The player starts from the skin (contact, regions): a model without one cannot play.
    if not any(p.role == "skin" for p in parts) and "2.1" not in fdps:
        raise reader.fail("parts: no part has the role 'skin' (and no feature point 2.1 names one)")
    return model
