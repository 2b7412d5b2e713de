"""glTF 2.0 binary containers (.glb) and the buffer they carry, written and read with numpy.

`Builder` collects arrays into one binary buffer and makes the bufferViews and accessors that
describe them (with the min/max the specification asks of positions and animation inputs);
`pack` and `unpack` turn a glTF document and its buffer into .glb bytes and back; `Document`
reads accessors (sparse ones included) out of a parsed file.

No glTF library is used: the format is JSON plus little-endian arrays, which numpy writes and
reads directly, and the libraries on PyPI either cannot write morph targets (trimesh) or add a
typed object model (pygltflib) that this module would only translate into the same dictionaries.
"""

from __future__ import annotations

import base64
import json
import struct
from pathlib import Path

import numpy as np

MAGIC = 0x46546C67  # "glTF"
JSON_CHUNK = 0x4E4F534A
BIN_CHUNK = 0x004E4942
ARRAY_BUFFER = 34962
ELEMENT_ARRAY_BUFFER = 34963

_COMPONENT = {
    np.dtype(np.float32): 5126,
    np.dtype(np.uint32): 5125,
    np.dtype(np.uint16): 5123,
    np.dtype(np.uint8): 5121,
    np.dtype(np.int16): 5122,
    np.dtype(np.int8): 5120,
}
_DTYPE = {code: dtype for dtype, code in _COMPONENT.items()}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}
_TYPE = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4", 16: "MAT4"}


class GltfError(ValueError):
    """A glTF file that cannot be read: what is wrong, and where (accessor, node, chunk...)."""


class Builder:
    """One binary buffer and the bufferViews and accessors that point into it."""

    def __init__(self) -> None:
        self._chunks: list[bytes] = []
        self._length = 0
        self.buffer_views: list[dict] = []
        self.accessors: list[dict] = []

    def view(self, data: bytes, target: int | None = None) -> int:
        """A bufferView over ``data`` (4-byte aligned); returns its index."""
        view = {"buffer": 0, "byteOffset": self._length, "byteLength": len(data)}
        if target is not None:
            view["target"] = target
        self._chunks.append(data)
        self._length += len(data)
        padding = -self._length % 4
        if padding:
            self._chunks.append(b"\0" * padding)
            self._length += padding
        self.buffer_views.append(view)
        return len(self.buffer_views) - 1

    def accessor(
        self,
        array: np.ndarray,
        *,
        target: int | None = None,
        bounds: bool = False,
        normalized: bool = False,
    ) -> int:
        """An accessor over ``array`` ((N,) or (N, k), a glTF component type); returns its index."""
        array = np.ascontiguousarray(array)
        width = 1 if array.ndim == 1 else array.shape[1]
        accessor = {
            "bufferView": self.view(array.astype(array.dtype.newbyteorder("<")).tobytes(), target),
            "componentType": _COMPONENT[array.dtype],
            "count": int(array.shape[0]),
            "type": _TYPE[width],
        }
        if normalized:
            accessor["normalized"] = True
        if bounds:
            rows = array.reshape(len(array), width)
            accessor["min"] = _numbers(rows.min(axis=0))
            accessor["max"] = _numbers(rows.max(axis=0))
        self.accessors.append(accessor)
        return len(self.accessors) - 1

    def sparse_vec3(self, count: int, indices: np.ndarray, values: np.ndarray) -> int:
        """A VEC3 float accessor of ``count`` elements, zero except ``values`` at ``indices``
        (sorted, unique, at least one): how a morph target that moves few vertices is stored."""
        indices = np.asarray(indices)
        values = np.ascontiguousarray(values, np.float32)
        index_type = np.uint16 if count <= 0xFFFF else np.uint32
        full_min = np.minimum(values.min(axis=0), 0.0)
        full_max = np.maximum(values.max(axis=0), 0.0)
        if len(indices) == count:  # every vertex moves: a plain accessor is smaller
            dense = np.zeros((count, 3), np.float32)
            dense[indices] = values
            index = self.accessor(dense, target=ARRAY_BUFFER)
            self.accessors[index]["min"] = _numbers(full_min)
            self.accessors[index]["max"] = _numbers(full_max)
            return index
        accessor = {
            "componentType": 5126,
            "count": int(count),
            "type": "VEC3",
            "min": _numbers(full_min),
            "max": _numbers(full_max),
            "sparse": {
                "count": int(len(indices)),
                "indices": {
                    "bufferView": self.view(indices.astype(index_type).tobytes()),
                    "componentType": _COMPONENT[np.dtype(index_type)],
                },
                "values": {"bufferView": self.view(values.astype("<f4").tobytes())},
            },
        }
        self.accessors.append(accessor)
        return len(self.accessors) - 1

    @property
    def binary(self) -> bytes:
        return b"".join(self._chunks)


def _numbers(values: np.ndarray) -> list[float]:
    # float32 values as JSON numbers that read back to the same float32
    return [float(np.float32(v)) for v in values]


def pack(document: dict, binary: bytes) -> bytes:
    """A .glb: the 12-byte header, the JSON chunk (space-padded), the BIN chunk (zero-padded)."""
    text = json.dumps(document, separators=(",", ":"), allow_nan=False).encode("utf-8")
    text += b" " * (-len(text) % 4)
    binary += b"\0" * (-len(binary) % 4)
    chunks = struct.pack("<II", len(text), JSON_CHUNK) + text
    if binary:
        chunks += struct.pack("<II", len(binary), BIN_CHUNK) + binary
    return struct.pack("<III", MAGIC, 2, 12 + len(chunks)) + chunks


def unpack(data: bytes, name: str = "<bytes>") -> tuple[dict, bytes]:
    """(document, BIN chunk) of .glb bytes; `GltfError` for anything that is not a glTF 2.0 GLB."""
    if len(data) < 20:
        raise GltfError(f"{name}: too short for a .glb ({len(data)} bytes)")
    magic, version, length = struct.unpack_from("<III", data)
    if magic != MAGIC:
        raise GltfError(f"{name}: not a .glb (no 'glTF' magic)")
    if version != 2:
        raise GltfError(f"{name}: glTF version {version}; only 2 is read")
    if length > len(data):
        raise GltfError(f"{name}: the header says {length} bytes, the file has {len(data)}")
    offset, document, binary = 12, None, b""
    while offset + 8 <= length:
        size, kind = struct.unpack_from("<II", data, offset)
        body = data[offset + 8 : offset + 8 + size]
        if len(body) != size:
            raise GltfError(f"{name}: chunk at byte {offset} is cut short")
        if kind == JSON_CHUNK and document is None:
            try:
                document = json.loads(body.decode("utf-8"))
            except (UnicodeDecodeError, json.JSONDecodeError) as error:
                raise GltfError(f"{name}: the JSON chunk is not valid JSON ({error})") from None
        elif kind == BIN_CHUNK and not binary:
            binary = body
        offset += 8 + size
    if not isinstance(document, dict):
        raise GltfError(f"{name}: no JSON chunk")
    return document, binary


class Document:
    """A parsed glTF document with its buffers, to read accessors as numpy arrays."""

    def __init__(self, document: dict, buffers: list[bytes], name: str) -> None:
        self.json = document
        self.buffers = buffers
        self.name = name

    @classmethod
    def read(cls, path: str | Path) -> Document:
        """A .glb, or a .gltf with its buffers (external files beside it, or data: URIs)."""
        path = Path(path)
        data = path.read_bytes()
        if data[:4] == b"glTF":
            document, binary = unpack(data, str(path))
            buffers = [
                binary if "uri" not in b else load_uri(b["uri"], path)
                for b in document.get("buffers", [])
            ]
        else:
            try:
                document = json.loads(data.decode("utf-8-sig"))
            except (UnicodeDecodeError, json.JSONDecodeError) as error:
                raise GltfError(f"{path}: neither a .glb nor glTF JSON ({error})") from None
            if not isinstance(document, dict):
                raise GltfError(f"{path}: glTF JSON must be an object")
            buffers = [load_uri(b.get("uri", ""), path) for b in document.get("buffers", [])]
        return cls(document, buffers, str(path))

    def _list(self, key: str) -> list:
        value = self.json.get(key, [])
        if not isinstance(value, list):
            raise GltfError(f"{self.name}: '{key}' must be a list")
        return value

    def item(self, key: str, index) -> dict:
        items = self._list(key)
        if not isinstance(index, int) or not 0 <= index < len(items):
            raise GltfError(f"{self.name}: {key}[{index}] does not exist ({len(items)} there)")
        return items[index]

    def view_bytes(self, index: int) -> tuple[bytes, int | None]:
        view = self.item("bufferViews", index)
        buffer = view.get("buffer", 0)
        if not isinstance(buffer, int) or not 0 <= buffer < len(self.buffers):
            raise GltfError(f"{self.name}: bufferViews[{index}] names buffer {buffer}")
        start = int(view.get("byteOffset", 0))
        length = int(view.get("byteLength", 0))
        data = self.buffers[buffer]
        if start < 0 or length < 0 or start + length > len(data):
            raise GltfError(f"{self.name}: bufferViews[{index}] runs past its buffer")
        return data[start : start + length], view.get("byteStride")

    def accessor(self, index: int) -> np.ndarray:
        """(count,) or (count, k) array of accessor ``index`` (normalized integers as 0..1
        floats, sparse substitution applied)."""
        accessor = self.item("accessors", index)
        where = f"{self.name}: accessors[{index}]"
        try:
            dtype = np.dtype(_DTYPE[accessor["componentType"]]).newbyteorder("<")
            width = _WIDTH[accessor["type"]]
            count = int(accessor["count"])
        except (KeyError, TypeError, ValueError):
            raise GltfError(f"{where}: componentType, type or count missing or unknown") from None
        if count < 0:
            raise GltfError(f"{where}: negative count")
        if "bufferView" in accessor:
            data, stride = self.view_bytes(accessor["bufferView"])
            offset = int(accessor.get("byteOffset", 0))
            element = dtype.itemsize * width
            stride = stride or element
            needed = offset + (count - 1) * stride + element if count else 0
            if offset < 0 or needed > len(data):
                raise GltfError(f"{where}: runs past its bufferView")
            raw = np.frombuffer(data, np.uint8, needed - offset if count else 0, offset)
            rows = np.lib.stride_tricks.as_strided(
                raw, shape=(count, element), strides=(stride, 1)
            ).copy()
            out = rows.view(dtype).reshape(count, width)
        else:
            out = np.zeros((count, width), dtype)
        sparse = accessor.get("sparse")
        if sparse:
            out = out.copy()
            n = int(sparse["count"])
            ind = sparse["indices"]
            ind_data, _ = self.view_bytes(ind["bufferView"])
            ind_type = np.dtype(_DTYPE[ind["componentType"]]).newbyteorder("<")
            positions = np.frombuffer(ind_data, ind_type, n, int(ind.get("byteOffset", 0)))
            val = sparse["values"]
            val_data, _ = self.view_bytes(val["bufferView"])
            values = np.frombuffer(val_data, dtype, n * width, int(val.get("byteOffset", 0)))
            if positions.size and (positions.max() >= count):
                raise GltfError(f"{where}: a sparse index is past the accessor's count")
            out[positions.astype(np.int64)] = values.reshape(n, width)
        if accessor.get("normalized"):
            out = out.astype(np.float64) / np.iinfo(dtype).max
        return out if width > 1 else out.reshape(count)


def load_uri(uri: str, beside: Path) -> bytes:
    if uri.startswith("data:"):
        header, _, payload = uri.partition(",")
        if not header.endswith(";base64"):
            raise GltfError(f"{beside}: only base64 data URIs are read")
        return base64.b64decode(payload)
    if not uri:
        raise GltfError(f"{beside}: a buffer without data")
    from urllib.parse import unquote

    folder = beside.parent.resolve()
    target = (folder / unquote(uri)).resolve()
    if folder not in target.parents:
        raise GltfError(f"{beside}: its buffer {uri} is outside the file's folder")
    try:
        return target.read_bytes()
    except OSError as error:
        raise GltfError(f"{beside}: cannot read its buffer {uri} ({error.strerror})") from None
