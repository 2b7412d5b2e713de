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
from afm.builder.synthesis import MAX_ANGLE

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


def test_every_key_of_the_sample_is_what_the_report_vouches_for(sample):
    model, report = sample
    built = [k for k in report["keys"] if k["supported"]]
    assert len(built) >= 60 and len(model.visemes) == 14 and len(model.expressions) == 6
    for key in built:
        assert 0.85 <= key["ratio"] <= 1.15 and key["angle"] <= MAX_ANGLE, key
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
    assert {c.fap for c in model.rigid} >= {3, 23, 24, 25, 26}


def test_the_sample_plays_the_sample_speech_and_real_streams(sample):
    model, _ = sample
    streams = [fapstream.read(ROOT / "samples" / "speech.fap")]
    streams += [fapstream.read(path) for path in corpus_files("fap", "*/*.fap")[:4]]
    for stream in streams:
        block = player.Animator(model, stream).batch()
        assert np.isfinite(block).all() and block.shape == (len(stream), model.n_vertices, 3)
