"""The committed sample model: built by `afm build` from the committed head, and as its report says."""

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import corpus_files

import afm
import fapstream
import player
from afm.builder.inputs import load_inputs
from afm.builder.synthesis import max_angle

ROOT = Path(__file__).resolve().parent.parent
MODEL, REPORT = ROOT / "samples" / "face.afm", ROOT / "docs" / "face-build.json"


@pytest.fixture(scope="module")
def sample():
    return afm.load(MODEL), json.loads(REPORT.read_text())


def test_the_sample_model_is_built_from_the_sample_head(sample):
    model, report = sample
    inputs = load_inputs(ROOT / "samples" / "head.obj", ROOT / "samples" / "head.fdp")
    assert model.provenance["source_sha256"] == inputs.sha256, "rebuild with samples/make_all.sh"
    assert "afm build" in model.provenance["tool"]
    assert report["vertices"] == len(model.skin)
    assert model.provenance["tafm_seconds"] == pytest.approx(report["tafm_seconds"], abs=1e-3)


@pytest.mark.parametrize("path", [MODEL, ROOT / "samples" / "makehuman" / "face.afm"])
def test_each_part_of_the_shipped_models_looks_as_its_role(path):
    for part in afm.load(path).parts.values():
        assert part.material == afm.Material.for_role(part.role), part.name


def test_every_key_of_the_sample_is_what_the_report_vouches_for(sample):
    model, report = sample
    built = [k for k in report["keys"] if k["supported"]]
    # 150 keys since each FAP has keys up its range (67 with one key a direction)
    assert len(built) >= 140 and len(model.visemes) == 14 and len(model.expressions) == 6
    for key in built:
        along = key["ratio"] * np.cos(np.radians(key["angle"]))
        assert along == pytest.approx(1.0, abs=0.05) and key["angle"] <= max_angle(key["fap"]), key
        assert key["inverted_triangles"] == key["inside_skull"] == key["inside_eyes"] == 0, key
    for number, keys in model.fap_targets.items():
        vouched = sorted(k["reference"] for k in built if k["fap"] == number)
        assert sorted(k.reference for k in keys) == vouched, number
    for target in report["high_level"]:
        assert target["inverted_triangles"] == target["inside_skull"] == 0, target
    assert {int(n) for n in report["unsupported"]} == set(model.unsupported)


def test_the_sample_blinks_and_turns_its_eyes(sample):
    model, _ = sample
    assert all(any(k.reference > 0 for k in model.fap_targets[n]) for n in (19, 20))
    assert {c.fap for c in model.rigid} >= {23, 24, 25, 26}
    assert model.jaw is not None and {"teeth_lower", "tongue"} <= set(model.jaw.parts)


@pytest.mark.slow
def test_the_sample_plays_the_sample_speech_and_real_streams(sample):
    model, _ = sample
    streams = [fapstream.read(ROOT / "samples" / "speech.fap")]
    streams += [fapstream.read(path) for path in corpus_files("fap", "*/*.fap")[:4]]
    for stream in streams:
        block = player.Animator(model, stream).batch()
        assert np.isfinite(block).all() and block.shape == (len(stream), model.n_vertices, 3)


def _mirror_pairs() -> list[tuple[int, int]]:
    """(left, right) FAP numbers whose names differ only in the side (l/r, lm/rm)."""
    import re

    def sideless(name: str) -> str:
        return re.sub(r"(^|_)([lr])(m?)(_|$)", r"\1X\3\4", name)

    return [
        (n, n + 1)
        for n in range(3, 68)
        if sideless(fapstream.FAPS[n].name) == sideless(fapstream.FAPS[n + 1].name)
        and sideless(fapstream.FAPS[n].name) != fapstream.FAPS[n].name
    ]


def test_the_symmetric_sample_head_has_mirror_image_targets(sample):
    from scipy.spatial import cKDTree

    model, _ = sample
    skin = model.skin
    distance, mirror = cKDTree(skin.vertices).query(skin.vertices * np.array([-1.0, 1.0, 1.0]))
    assert distance.max() < 1e-3 * model.fapu.MW0, "the sample head is symmetric"
    pairs = _mirror_pairs()
    assert (8, 9) in pairs and (19, 20) in pairs and (61, 62) in pairs
    compared = 0
    for left, right in pairs:
        keys_l, keys_r = model.fap_targets.get(left, []), model.fap_targets.get(right, [])
        assert [np.sign(k.reference) for k in keys_l] == [np.sign(k.reference) for k in keys_r]
        for key_l, key_r in zip(keys_l, keys_r, strict=True):
            field_l = key_l.displacements[skin.name].dense(len(skin))
            field_r = key_r.displacements[skin.name].dense(len(skin))
            flipped = field_l[mirror] * np.array([-1.0, 1.0, 1.0])
            assert np.abs(flipped - field_r).max() < 0.01 * model.fapu.MW0, (left, right)
            compared += 1
    assert compared >= 20


def test_the_keys_of_each_fap_climb_along_its_direction(sample):
    # one key after another moves the feature point further along the FAP's direction, so the
    # piecewise-linear curve through them is monotone
    model, _ = sample
    for number, keys in model.fap_targets.items():
        fap = fapstream.FAPS[number]
        part, vertex = model.fdps[fap.feature_point]
        for sign in (-1, 1):
            side = sorted(
                (k for k in keys if np.sign(k.reference) == sign), key=lambda k: abs(k.reference)
            )
            along = [
                sign
                * float(k.displacements[part].dense(len(model.parts[part]))[vertex] @ fap.direction)
                for k in side
            ]
            assert along == sorted(along) and all(a > 0 for a in along), (number, sign, along)


@pytest.mark.slow
def test_afm_check_passes_every_sample_and_corpus_stream_on_the_sample(sample):
    from click.testing import CliRunner

    from afm.cli import main

    streams = sorted((ROOT / "samples").glob("*.fap")) + corpus_files("fap", "*/*.fap")
    result = CliRunner().invoke(main, ["check", str(MODEL), *map(str, streams), "--quiet"])
    assert result.exit_code == 0, result.output
    assert result.output.count(" 0 fail (0.0%)") == len(streams)
