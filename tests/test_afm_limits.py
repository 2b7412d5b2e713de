"""What afm.load refuses beyond structure: numbers no float can hold, NaN and infinities, a model
without parts, and members that would cost more memory than the size limit."""

import io
import struct
import tracemalloc
import zipfile

import numpy as np
import pytest
from afmmodels import random_model
from test_afm_file import first_member, load_bytes, rewrite, saved, with_manifest

from afm import AFMFormatError

BASE = saved(random_model(0))
HUGE = 10**400  # a JSON integer that float() cannot convert


def set_path(manifest: dict, path: str, value) -> None:
    """``manifest`` with the field at a dotted path (list items by number) set to ``value``."""
    *parents, last = path.split(".")
    node = manifest
    for key in parents:
        node = node[int(key)] if isinstance(node, list) else node[key]
    node[int(last) if isinstance(node, list) else last] = value


FIELDS = [
    "parts.0.material.color.0",
    "parts.0.material.specular",
    "parts.0.material.specular_power",
    "rigid.0.axis.1",
    "rigid.0.pivot.2",
    "rigid.0.per_unit",
    "head_pivot.0",
    "fap_targets.0.keys.0.reference",
    "fapu.MW0",
]


def field_name(path: str) -> str:
    """How the error names a field: ``rigid[0].pivot[2]``."""
    out = ""
    for key in path.split("."):
        out += f"[{key}]" if key.isdigit() else f".{key}"
    return out.lstrip(".")


@pytest.mark.parametrize("path", FIELDS)
@pytest.mark.parametrize("value", [HUGE, -HUGE, float("nan"), float("inf"), -float("inf"), 1e31])
def test_numbers_no_float_holds_are_refused_naming_the_field(path, value):
    data = with_manifest(BASE, lambda m: set_path(m, path, value))
    with pytest.raises(AFMFormatError) as caught:
        load_bytes(data)
    assert field_name(path) in str(caught.value)


def test_references_and_per_unit_have_bounds_of_their_own():
    # FAP values are 32-bit: a key past 2**31 could never be reached
    key = "fap_targets.0.keys.0.reference"
    with pytest.raises(AFMFormatError, match=r"reference.*at most 2\.1"):
        load_bytes(with_manifest(BASE, lambda m: set_path(m, key, 2.0**31 + 1)))
    with pytest.raises(AFMFormatError, match=r"per_unit.*at most 1e\+20"):
        load_bytes(with_manifest(BASE, lambda m: set_path(m, "rigid.0.per_unit", 1e21)))


def with_array(data: bytes, suffix: str, change) -> bytes:
    """The archive with the first member ending in ``suffix`` replaced by ``change(array)``."""

    def edit(members):
        name = first_member(members, suffix)
        array = np.load(io.BytesIO(members[name]))
        buffer = io.BytesIO()
        np.save(buffer, change(array.copy()))
        members[name] = buffer.getvalue()

    return rewrite(data, edit)


def poke(value):
    def change(array):
        array.reshape(-1)[len(array.reshape(-1)) // 2] = value
        return array

    return change


@pytest.mark.parametrize("suffix", ["vertices.npy", "deltas.npy"])
@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf, 3e38])
def test_arrays_with_nan_infinite_or_overflowing_numbers_are_refused(suffix, value):
    # 3e38 is a float32, but a vertex there plus a delta overflows
    data = with_array(BASE, suffix, poke(value))
    with pytest.raises(AFMFormatError, match=r"NaN, an infinity or a number beyond 1e\+30"):
        load_bytes(data)


def test_a_model_without_parts_is_refused_at_load():
    def empty(manifest):
        manifest.update(parts=[], fdps={}, fap_targets=[], visemes=[], expressions=[], rigid=[])

    with pytest.raises(AFMFormatError, match="no parts"):
        load_bytes(with_manifest(BASE, empty))


def test_a_model_without_a_skin_is_refused_at_load():
    # the player starts from the skin: Rig failed on it with "the model has no skin part"
    def skinless(manifest):
        for part in manifest["parts"]:
            part["role"] = "other"
        manifest["fdps"].pop("2.1")

    with pytest.raises(AFMFormatError, match="no part has the role 'skin'"):
        load_bytes(with_manifest(BASE, skinless))


def test_an_unsupported_fap_named_by_a_non_ascii_digit_is_refused():
    data = with_manifest(BASE, lambda m: m["unsupported"].update({"²": "squared"}))
    with pytest.raises(AFMFormatError, match=r"unsupported\.²"):
        load_bytes(data)


def npy_header(shape, descr="<f4", fortran=False) -> bytes:
    buffer = io.BytesIO()
    header = {"descr": descr, "fortran_order": fortran, "shape": shape}
    np.lib.format.write_array_header_1_0(buffer, header)
    return buffer.getvalue()


def with_member(data: bytes, suffix: str, content: bytes) -> bytes:
    return rewrite(data, lambda m: m.update({first_member(m, suffix): content}))


def test_npy_headers_are_checked_before_any_data_is_read():
    n = len(random_model(0).parts["skin"])
    cases = {
        "would unpack to 12000000000 bytes": npy_header((10**9, 3)) + bytes(100),
        "Fortran order": npy_header((n, 3), fortran=True) + bytes(n * 12),
        "bytes after its array": npy_header((n, 3)) + bytes(n * 12 + 1),
        "truncated": npy_header((n, 3)) + bytes(n * 12 - 1),
        "dtype object": npy_header((n, 3), descr="|O") + bytes(n * 8),
        "format version 9.0": b"\x93NUMPY\x09\x00" + bytes(100),
        "broken .npy header": b"\x93NUMPY\x01\x00\x10\x00{'descr': <f4,  }\n",
    }
    for words, content in cases.items():
        with pytest.raises(AFMFormatError, match=words):
            load_bytes(with_member(BASE, MEMBER, content))


def patched(data: bytes, member: str, local: int, central: int, value: int) -> bytes:
    """The archive with a 4-byte field of ``member``'s local header (at offset ``local``) and of
    its central directory entry (at ``central``) set to ``value``."""
    with zipfile.ZipFile(io.BytesIO(data)) as archive:
        info = archive.getinfo(member)
    field = struct.pack("<I", value)
    out = bytearray(data)
    out[info.header_offset + local : info.header_offset + local + 4] = field
    entry = out.find(b"PK\x01\x02")
    while out[entry + 46 : entry + 46 + len(member)] != member.encode():
        entry = out.find(b"PK\x01\x02", entry + 4)
    out[entry + central : entry + central + 4] = field
    return bytes(out)


LIMIT = 16 * 2**20
MEMBER = "parts/0/vertices.npy"


def peak_of_load(data: bytes) -> int:
    tracemalloc.start()
    try:
        with pytest.raises(AFMFormatError, match="CRC"):
            load_bytes(data, max_bytes=LIMIT)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_a_member_that_fails_its_crc_costs_no_more_than_the_limit():
    # A member that fills the whole budget and turns out corrupt only at its end: the old loader
    # held its bytes and numpy's copy of them (twice the limit), this one the array alone.
    count = (LIMIT - 2**17) // 12
    data = with_member(BASE, MEMBER, npy_header((count, 3)) + bytes(count * 12))
    with zipfile.ZipFile(io.BytesIO(data)) as archive:
        crc = archive.getinfo(MEMBER).CRC
    assert peak_of_load(patched(data, MEMBER, 14, 16, crc ^ 1)) < LIMIT + 2**20


@pytest.mark.slow
def test_a_member_whose_header_understates_its_size_costs_no_more_than_the_limit():
    # The zip headers claim a member within the limit; it inflates to ten times that.
    count = (LIMIT - 2**17) // 12
    header = npy_header((count, 3))
    data = with_member(BASE, MEMBER, header + bytes(count * 12 * 10))
    assert peak_of_load(patched(data, MEMBER, 22, 24, len(header) + count * 12)) < LIMIT + 2**20


class Pipe:
    """A stream that can only be read (as from a pipe): the loader reads it whole."""

    def __init__(self, data: bytes) -> None:
        self._stream = io.BytesIO(data)

    def read(self, size: int = -1) -> bytes:
        return self._stream.read(size)


def test_a_stream_that_cannot_seek_still_loads():
    import afm

    assert afm.load(Pipe(BASE)) == random_model(0)
