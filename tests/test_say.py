"""Speech from text: `fapstream.say`, its phoneme table, its coarticulation and its bad input.

What the face does with it on the sample model (lips close on bilabials, rounding, the every-frame
checks, Rhubarb Lip Sync as a peer) is in test_say_face.py.
"""

from __future__ import annotations

import math
import wave

import numpy as np
import pytest

import fapstream
from fapstream.speech import SpeechError, coarticulation, phonemes
from fapstream.speech.engine import synthesize

FAP = {n: fapstream.FAPS[n].index for n in (3, 4, 5, 6, 16, 17, 19, 31, 44, 48)}


@pytest.fixture(scope="module")
def hello() -> fapstream.speech.Speech:
    return fapstream.say("Hello, how are you? Bob made my map.")


def test_the_stream_covers_the_sound_to_the_frame(hello):
    stream = hello.stream
    assert len(stream) == math.ceil(hello.duration * stream.fps - 1e-9)
    assert 0 <= stream.duration - hello.duration < 1 / stream.fps
    assert hello.sample_rate == 22050 and hello.audio.dtype == np.int16
    assert np.abs(hello.audio.astype(float)).max() > 3000  # speech, not silence
    assert hello.engine.startswith("espeak-ng ")


def test_the_stream_is_strictly_valid_with_visemes_and_mouth_faps(hello, tmp_path):
    path = tmp_path / "hello.fap"
    hello.write(path)
    assert fapstream.validate(path, strict=True) == []
    stream = fapstream.read(path)
    assert stream.mask[:, 0].all()  # FAP 1 in every frame
    assert stream.viseme[:, :2].max() <= 14 and stream.viseme[:, 2].max() <= 63
    for number in coarticulation.MOUTH_FAPS:
        assert stream.mask[:, fapstream.FAPS[number].index].all()
    assert not stream.mask[:, FAP[19]].any()  # no liveliness unless asked


def test_fap1_names_the_viseme_each_phoneme_is(hello):
    """At the centre of each phone the viseme that dominates FAP 1 is the phone's own."""
    times = np.arange(len(hello.stream)) / hello.stream.fps
    agree = total = 0
    for phone in hello.phones:
        if len(phone.visemes) != 1 or phone.end - phone.start < 0.06:
            continue  # a glide's shapes change inside it; short sounds are only approached
        frame = int(np.argmin(np.abs(times - 0.5 * (phone.start + phone.end))))
        total += 1
        agree += int(hello.stream.viseme[frame, 0]) == phone.visemes[0]
    assert total >= 8 and agree / total >= 0.8


def test_liveliness_blinks_nods_and_lifts_the_brows_reproducibly():
    """The same seed, the same face; another seed, another."""
    text = "This is a longer sentence, so that there is time for a blink or two, and some beats."
    one = fapstream.say(text, liveliness=True, seed=3)
    again = fapstream.say(text, liveliness=True, seed=3)
    other = fapstream.say(text, liveliness=True, seed=4)
    values = one.stream.values
    assert np.array_equal(one.audio, again.audio) and np.array_equal(values, again.stream.values)
    assert not np.array_equal(values, other.stream.values)
    assert values[:, FAP[19]].max() >= 900  # a blink shuts the lids
    assert values[:, FAP[31]].max() > 30  # a brow beat
    assert np.ptp(values[:, FAP[48]]) > 500  # the head moves


def test_a_slower_rate_speaks_longer():
    fast = fapstream.say("Speak slowly, please.", rate=250)
    slow = fapstream.say("Speak slowly, please.", rate=120)
    assert slow.duration > 1.5 * fast.duration
    assert len(slow.stream) > 1.5 * len(fast.stream)


def test_rounding_spreads_ahead_of_a_rounded_vowel():
    """The lips push out already on the s and t of "stew", not on those of "steep"."""

    def push_at_s(word: str) -> float:
        speech = fapstream.say(word)
        s = next(p for p in speech.phones if phonemes.split_stress(p.symbol)[0] == "s")
        frame = round(0.5 * (s.start + s.end) * speech.stream.fps)
        return float(speech.stream.values[frame, FAP[17]])

    assert push_at_s("stew") > push_at_s("steep") + 60


def test_every_bilabial_closes_and_stressed_open_vowels_open_in_the_faps():
    """In FAP terms: at a bilabial the lips' heights meet (upper down, lower up past rest); at an
    open vowel the jaw is wide open."""
    speech = fapstream.say("Bob bought a big map; my mom made pumpkin pie.")
    values = speech.stream.values
    times = np.arange(len(values)) / speech.stream.fps
    for phone in speech.phones:
        window = (times >= phone.start - 0.04) & (times <= phone.end + 0.04)
        if phone.visemes == (fapstream.VISEMES["PP"].number,):
            # gap = upper lip height - lower lip height = -FAP4 - FAP5 (units of MNS)
            gap = -values[window, FAP[4]] - values[window, FAP[5]]
            assert gap.min() <= -60, f"{phone.symbol} at {phone.start:.3f} s"
        long = phone.end - phone.start >= 0.15
        if phone.visemes == (fapstream.VISEMES["aa"].number,) and phone.stress == 2 and long:
            assert values[window, FAP[3]].max() >= 400, f"{phone.symbol} at {phone.start:.3f} s"


def test_other_voices_speak_and_map_their_phonemes():
    for text, voice in (("Guten Morgen, wie geht es dir?", "de"), ("Bonjour, ça va?", "fr")):
        speech = fapstream.say(text, voice=voice)
        assert len(speech.stream) > 10
        assert {p.visemes for p in speech.phones} - {(), (0,)}


# -- the phoneme table ---------------------------------------------------------------------------


def test_stress_marks_are_split_off():
    assert phonemes.split_stress("'oU") == ("oU", 2)
    assert phonemes.split_stress(",eI") == ("eI", 1)
    assert phonemes.split_stress("tS") == ("tS", 0)


def test_symbols_outside_the_table_get_the_nearest_shape():
    assert phonemes.viseme_names("u:") == (("ou",), True)
    assert phonemes.viseme_names("_:") == (("sil",), True)
    assert phonemes.viseme_names("h") == ((), True)
    assert phonemes.viseme_names("e~") == (("E",), False)  # modifier stripped
    assert phonemes.viseme_names("pf") == (("PP",), False)  # by its first character
    timed, unknown = phonemes.phones(["p", "e~", "_"], [0.1, 0.2, 0.3], 0.4)
    assert unknown == ["e~"] and timed[0].symbol == "_" and timed[0].end == 0.1


def test_transparent_sounds_take_the_next_shape():
    timed, _ = phonemes.phones(["h", "'u:", "_:"], [0.0, 0.1, 0.3], 0.5)
    segs = coarticulation.segments(timed)
    assert [s.name for s in segs] == ["ou", "sil"]
    assert segs[0].start == 0.0 and segs[0].stress == 2


def test_a_diphthong_glides_through_its_shapes():
    timed, _ = phonemes.phones(["aI"], [0.0], 0.3)
    segs = coarticulation.segments(timed)
    assert [s.name for s in segs] == ["aa", "ih"]
    assert segs[0].end == pytest.approx(0.15)


def test_the_windowed_evaluation_equals_the_full_sum():
    """Each segment touches only the frames in reach of its dominance: the same as summing all."""
    timed, _ = phonemes.phones(
        ["b", "'0", "b", "m", "'eI", "d", "_:"], [0.0, 0.05, 0.2, 0.27, 0.33, 0.45, 0.5], 0.8
    )
    segs = coarticulation.segments(timed)
    times = np.arange(0, 0.8, 0.01)
    windowed = coarticulation.coarticulate(segs, times)
    saved = coarticulation._REACH
    try:
        coarticulation._REACH = 1e3
        full = coarticulation.coarticulate(segs, times)
    finally:
        coarticulation._REACH = saved
    assert np.allclose(windowed.parameters, full.parameters, atol=1e-3)


# -- bad input -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "options", "message"),
    [
        ("", {}, "nothing to say"),
        ("   \n", {}, "nothing to say"),
        ("...", {}, "no speech sounds"),
        ("hello", {"voice": "xx-nowhere"}, "no voice 'xx-nowhere'"),
        ("hello", {"rate": 20}, "outside 80..450"),
    ],
)
def test_bad_input_is_refused_clearly(text, options, message):
    with pytest.raises(SpeechError, match=message):
        synthesize(text, options.get("voice", "en-us"), options.get("rate", 175))


def test_bad_fps_is_refused():
    with pytest.raises(ValueError, match="fps"):
        fapstream.say("hello", fps=0)


def test_both_files_or_neither(hello, tmp_path):
    """A stream that cannot be written takes the sound with it: nothing is left half-done."""
    wav = tmp_path / "hello.wav"
    blocked = tmp_path / "taken"
    blocked.mkdir()
    with pytest.raises(OSError):
        hello.write(blocked, wav)  # the .fap path is a folder
    assert sorted(p.name for p in tmp_path.iterdir()) == ["taken"]
    hello.write(tmp_path / "hello.fap", wav)
    with wave.open(str(wav), "rb") as sound:
        assert sound.getnframes() == len(hello.audio) and sound.getframerate() == 22050
