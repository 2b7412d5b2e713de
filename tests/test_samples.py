"""The committed sample streams: standard form, in range, and true to the speech they go with.

speech.events.tsv is espeak-ng's own record of the phonemes it spoke (made with speech.wav in one
synthesis run by `fapstream.say`); the checks below tie speech.fap and speech.wav to it.
"""

from __future__ import annotations

import wave
from pathlib import Path

import numpy as np
import pytest

import fapstream

SAMPLES = Path(__file__).resolve().parents[1] / "samples"
FAP = {name: fapstream.FAPS[name].index for name in ("close_t_l_eyelid", "close_t_r_eyelid")}


def _read(name: str) -> fapstream.FapStream:
    return fapstream.read(SAMPLES / name, strict=True)


@pytest.fixture(scope="module")
def speech() -> fapstream.FapStream:
    return _read("speech.fap")


@pytest.fixture(scope="module")
def expressions() -> fapstream.FapStream:
    return _read("expressions.fap")


@pytest.fixture(scope="module")
def audio() -> tuple[np.ndarray, int]:
    with wave.open(str(SAMPLES / "speech.wav"), "rb") as handle:
        assert (handle.getnchannels(), handle.getsampwidth()) == (1, 2)
        data = np.frombuffer(handle.readframes(handle.getnframes()), "<i2").astype(float)
        return data, handle.getframerate()


@pytest.fixture(scope="module")
def phonemes() -> list[tuple[str, int, int]]:
    """(symbol without its stress mark, ms, sample) of every phoneme event, in order."""
    lines = (SAMPLES / "speech.events.tsv").read_text().splitlines()
    rows = [line.split("\t") for line in lines if line.startswith("phoneme\t")]
    return [(row[3].lstrip("',%="), int(row[1]), int(row[2])) for row in rows]


@pytest.mark.parametrize("name", ["speech.fap", "expressions.fap"])
def test_strictly_valid_and_within_usual_ranges(name):
    assert fapstream.validate(SAMPLES / name, strict=True) == []
    stream = _read(name)
    assert stream.fps == 25 and stream.variant.deviations() == []


def test_speech_lasts_as_long_as_its_audio(speech, audio):
    samples, rate = audio
    assert abs(speech.duration - len(samples) / rate) <= 1 / speech.fps
    assert 3.0 <= speech.duration <= 8.0


def test_speech_uses_many_visemes_with_cross_fades(speech):
    assert speech.mask[:, 0].all()
    selects = speech.viseme[:, :2]
    assert selects.min() >= 0 and selects.max() <= 14
    assert len(set(selects.ravel().tolist()) - {0}) >= 8
    fading = selects[:, 0] != selects[:, 1]
    assert fading.sum() > len(speech) / 3  # coarticulation: the mouth is mostly moving
    assert len(set(speech.viseme[fading, 2].tolist())) >= 20  # gradual blends, not switches


def test_speech_carries_jaw_lips_blinks_and_head_motion(speech):
    values = speech.values
    assert values[:, fapstream.FAPS["open_jaw"].index].max() > 400
    for name in ("lower_t_midlip", "raise_b_midlip", "stretch_l_cornerlip", "push_t_lip"):
        assert np.ptp(values[:, fapstream.FAPS[name].index]) > 100
    _assert_blinks(speech)
    for name in ("head_pitch", "head_yaw", "head_roll"):
        track = values[:, fapstream.FAPS[name].index]
        assert 1000 <= np.abs(track).max() <= 10000
        assert np.abs(np.diff(track)).max() < 600  # smooth: under 0.35 degrees per frame


def _assert_blinks(stream: fapstream.FapStream) -> None:
    """Both upper lids shut (>= 900 IRISD units) briefly, every 2-6 s."""
    for column in FAP.values():
        lid = stream.values[:, column]
        shut = np.flatnonzero(lid >= 900)
        assert len(shut), "no blink"
        starts = shut[np.r_[True, np.diff(shut) > 1]] / stream.fps
        gaps = np.diff(starts)
        assert np.all(gaps >= 2.0 - 0.08) and np.all(gaps <= 6.0 + 0.08)
        closing = np.flatnonzero(lid >= 500)
        runs = np.split(closing, np.flatnonzero(np.diff(closing) > 1) + 1)
        assert max(len(run) for run in runs) / stream.fps <= 0.2  # a blink, not a doze


def test_phoneme_timing_is_the_synthesizers(phonemes, audio):
    """The events fall where the audio has them: pauses silent, real (uneven) phoneme lengths."""
    samples, rate = audio
    ends = [sample for _, _, sample in phonemes[1:]] + [len(samples)]
    for (symbol, ms, sample), end in zip(phonemes, ends, strict=True):
        assert abs(sample * 1000 / rate - ms) <= 1  # the two positions espeak-ng gives agree
        if symbol.startswith("_") and end > sample:
            assert np.abs(samples[sample:end]).max() < 50, f"sound during the pause at {ms} ms"
    vowels = [(s, e) for (sym, _, s), e in zip(phonemes, ends, strict=True) if sym in {"O:", "E"}]
    assert min(np.sqrt(np.mean(samples[s:e] ** 2)) for s, e in vowels) > 2000
    lengths = np.diff([sample for _, _, sample in phonemes]) / rate
    lengths = lengths[lengths > 0]
    assert lengths.std() / lengths.mean() > 0.3  # not spread evenly


def test_visemes_follow_the_phoneme_events(speech, phonemes):
    """Each lip closure espeak-ng spoke shows as a frame where PP dominates, inside (or at) its
    interval; silence dominates the middle of every pause between sentences."""
    times = np.arange(len(speech)) / speech.fps
    ends = [ms for _, ms, _ in phonemes[1:]] + [1000 * speech.duration]
    full_pp = (speech.viseme[:, 0] == 1) & (speech.viseme[:, 2] >= 56)
    closures = [(ms, end) for (sym, ms, _), end in zip(phonemes, ends, strict=True) if sym == "m"]
    assert closures
    for start, end in closures:
        near = (times * 1000 >= start - 20) & (times * 1000 <= end + 20)
        assert full_pp[near].any(), f"no closed lips for the m at {start} ms"
    # A comma's short pause may keep the mouth in motion; a sentence's rests it.
    pauses = [
        (ms, end)
        for (sym, ms, _), end in zip(phonemes, ends, strict=True)
        if sym == "_:" and end - ms >= 250
    ]
    assert pauses
    for start, end in pauses:
        third = (end - start) / 3
        inside = (times * 1000 > start + third) & (times * 1000 < end - third)
        resting = (speech.viseme[inside, 0] == 0) & (speech.viseme[inside, 2] >= 56)
        assert resting.all(), f"mouth shape during the pause at {start}"


def test_expressions_cover_the_six_in_turn(expressions):
    assert expressions.mask[:, 1].all()
    select, intensity = expressions.expression[:, 0], expressions.expression[:, 1]
    order = [int(s) for s in select[np.r_[True, np.diff(select) != 0]] if s]
    assert order == [1, 2, 3, 4, 5, 6]
    for number in range(1, 7):
        ramp = intensity[select == number]
        assert ramp.max() == 63 and ramp[0] == 0 and ramp[-1] == 0
        assert 1.2 <= len(ramp) / expressions.fps <= 1.8
        peak = int(np.argmax(ramp))
        assert np.all(np.diff(ramp[: peak + 1]) >= 0) and np.all(np.diff(ramp[peak:]) <= 0)
    assert (expressions.expression[:, 2:] == 0).all()
    _assert_blinks(expressions)
