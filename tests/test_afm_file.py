"""The .afm file: round trips, and every corrupt archive raises AFMFormatError (never another error)."""

import contextlib
import io
import json
import zipfile

import numpy as np
import pytest
from afmmodels import random_model
from hypothesis import given
from hypothesis import strategies as st

import afm
from afm import AFMFormatError


def saved(model=None) -> bytes:
    buffer = io.BytesIO()
    afm.save(model or random_model(0), buffer)
    return buffer.getvalue()


def rewrite(data: bytes, change) -> bytes:
    """A copy of the archive with ``change(members: dict)`` applied to its member bytes."""
    with zipfile.ZipFile(io.BytesIO(data)) as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    change(members)
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as archive:
        for name, content in members.items():
            archive.writestr(name, content)
    return out.getvalue()


def manifest_of(members) -> dict:
    return json.loads(members["manifest.json"])


def with_manifest(data: bytes, edit) -> bytes:
    def change(members):
        manifest = manifest_of(members)
        edit(manifest)
        members["manifest.json"] = json.dumps(manifest).encode()

    return rewrite(data, change)


def npy(array) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array, allow_pickle=True)
    return buffer.getvalue()


def load_bytes(data: bytes, **options):
    return afm.load(io.BytesIO(data), **options)


def test_save_then_load_gives_back_an_equal_model(tmp_path):
    for seed in range(3):
        model = random_model(seed)
        path = tmp_path / f"m{seed}.afm"
        afm.save(model, path)
        assert afm.load(path) == model
    textured = random_model(4)
    skin = textured.parts["skin"]
    skin.uvs = np.random.default_rng(0).random((len(skin), 2)).astype(np.float32)
    skin.material.texture = np.zeros((8, 16, 3), np.uint8)
    skin.colors = np.full((len(skin), 3), 200, np.uint8)
    assert load_bytes(saved(textured)) == textured
    assert load_bytes(saved(textured)) != random_model(4)


def test_save_is_atomic(tmp_path):
    path = tmp_path / "face.afm"
    afm.save(random_model(0), path)
    before = path.read_bytes()

    broken = random_model(1)
    broken.parts["jaw"].vertices = None  # fails half-way through writing
    with pytest.raises(ValueError):
        afm.save(broken, path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["face.afm"]


def first_member(members, suffix):
    return next(name for name in members if name.endswith(suffix))


CORRUPTIONS = {
    "not a zip": lambda data: b"hello, this is not a zip file" * 10,
    "truncated": lambda data: data[: len(data) // 2],
    "empty": lambda data: b"",
    "no manifest": lambda data: rewrite(data, lambda m: m.pop("manifest.json")),
    "manifest not json": lambda data: rewrite(
        data, lambda m: m.update({"manifest.json": b"{nope"})
    ),
    "manifest a list": lambda data: rewrite(data, lambda m: m.update({"manifest.json": b"[]"})),
    "wrong format": lambda data: with_manifest(data, lambda m: m.update(format="other")),
    "newer version": lambda data: with_manifest(data, lambda m: m.update(version=99)),
    "version not int": lambda data: with_manifest(data, lambda m: m.update(version="1")),
    "missing member": lambda data: rewrite(data, lambda m: m.pop(first_member(m, "vertices.npy"))),
    "missing field": lambda data: with_manifest(data, lambda m: m["parts"][0].pop("triangles")),
    "wrong field type": lambda data: with_manifest(data, lambda m: m["parts"][0].update(name=3)),
    "bad role": lambda data: with_manifest(data, lambda m: m["parts"][0].update(role="hat")),
    "wrong dtype": lambda data: rewrite(
        data, lambda m: m.update({first_member(m, "vertices.npy"): npy(np.zeros((300, 3)))})
    ),
    "wrong shape": lambda data: rewrite(
        data,
        lambda m: m.update({first_member(m, "vertices.npy"): npy(np.zeros((300, 2), np.float32))}),
    ),
    "object array": lambda data: rewrite(
        data,
        lambda m: m.update(
            {first_member(m, "vertices.npy"): npy(np.array([{}, None], dtype=object))}
        ),
    ),
    "not npy": lambda data: rewrite(
        data, lambda m: m.update({first_member(m, "vertices.npy"): b"abc"})
    ),
    "triangle out of bounds": lambda data: rewrite(
        data,
        lambda m: m.update(
            {first_member(m, "triangles.npy"): npy(np.full((600, 3), 9999, np.int32))}
        ),
    ),
    "target index out of bounds": lambda data: rewrite(
        data,
        lambda m: m.update(
            {first_member(m, "part0.indices.npy"): npy(np.full(60, 100000, np.int32))}
        ),
    ),
    "deltas not matching indices": lambda data: rewrite(
        data,
        lambda m: m.update(
            {first_member(m, "part0.deltas.npy"): npy(np.zeros((2, 3), np.float32))}
        ),
    ),
    "fdp names no part": lambda data: with_manifest(
        data, lambda m: m["fdps"].update({"2.1": ["nope", 0]})
    ),
    "fdp index out of range": lambda data: with_manifest(
        data, lambda m: m["fdps"].update({"2.1": ["skin", 10**6]})
    ),
    "bad fapu": lambda data: with_manifest(data, lambda m: m["fapu"].update(MW0=-1)),
    "fapu missing": lambda data: with_manifest(data, lambda m: m["fapu"].pop("MW0")),
    "rigid names no part": lambda data: with_manifest(
        data, lambda m: m["rigid"][0].update(part="x")
    ),
    "rigid bad kind": lambda data: with_manifest(
        data, lambda m: m["rigid"][0].update(kind="wobble")
    ),
    "zero reference": lambda data: with_manifest(
        data, lambda m: m["fap_targets"][0]["keys"][0].update(reference=0)
    ),
    "viseme out of range": lambda data: with_manifest(
        data, lambda m: m["visemes"][0].update(viseme=40)
    ),
    "bool as number": lambda data: with_manifest(
        data, lambda m: m["rigid"][0].update(per_unit=True)
    ),
}


@pytest.mark.parametrize("case", sorted(CORRUPTIONS))
def test_every_corrupt_file_raises_afm_format_error(case):
    data = CORRUPTIONS[case](saved())
    with pytest.raises(AFMFormatError) as caught:
        load_bytes(data)
    assert isinstance(caught.value, ValueError)
    assert str(caught.value)


def test_newer_version_says_to_upgrade():
    with pytest.raises(AFMFormatError, match="version 99.*upgrade afmplay"):
        load_bytes(CORRUPTIONS["newer version"](saved()))


def test_oversized_members_are_refused():
    data = saved()
    with pytest.raises(AFMFormatError, match="limit"):
        load_bytes(data, max_bytes=1000)
    bomb = rewrite(
        data,
        lambda m: m.update(
            {first_member(m, "vertices.npy"): npy(np.zeros((10**6, 3), np.float32))}
        ),
    )
    with pytest.raises(AFMFormatError, match="limit"):
        load_bytes(bomb, max_bytes=10**6)


def test_error_names_the_file(tmp_path):
    path = tmp_path / "bad.afm"
    path.write_bytes(b"nonsense")
    with pytest.raises(AFMFormatError, match=r"bad\.afm: not an \.afm file"):
        afm.load(path)
    with pytest.raises(AFMFormatError, match="cannot read"):
        afm.load(tmp_path / "missing.afm")


BASE = saved(random_model(9, n_skin=40, n_eye=10))


def test_archive_needing_an_unknown_zip_version_is_a_format_error():
    # A damaged "version needed to extract" in the central directory: zipfile raises
    # NotImplementedError while opening the archive (found by the mutation test below).
    data = bytearray(BASE)
    directory = data.rfind(b"PK\x01\x02")  # the last central directory entry
    data[directory + 6] = 64  # version needed: 6.4
    with pytest.raises(AFMFormatError, match="not an .afm file"):
        load_bytes(bytes(data))


@given(
    st.lists(st.tuples(st.integers(0, len(BASE) - 1), st.integers(0, 255)), min_size=1, max_size=8)
)
def test_mutated_archives_raise_only_afm_format_error(edits):
    data = bytearray(BASE)
    for at, value in edits:
        data[at] = value
    with contextlib.suppress(AFMFormatError):
        load_bytes(bytes(data))


@given(st.integers(0, len(BASE)))
def test_truncated_archives_raise_only_afm_format_error(cut):
    with contextlib.suppress(AFMFormatError):
        load_bytes(BASE[:cut])


@pytest.mark.slow
@given(
    st.sampled_from(
        ["parts", "fap_targets", "visemes", "rigid", "fdps", "fapu", "unsupported", "provenance"]
    ),
    st.one_of(
        st.none(),
        st.integers(),
        st.text(max_size=5),
        st.lists(st.integers(), max_size=3),
        st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
    ),
)
def test_mangled_manifests_raise_only_afm_format_error(field, value):
    with contextlib.suppress(AFMFormatError):
        load_bytes(with_manifest(BASE, lambda m: m.update({field: value})))
