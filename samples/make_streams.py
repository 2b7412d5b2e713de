"""Write the sample streams: speech.wav + speech.fap (+ speech.events.tsv) and expressions.fap.

    python samples/make_streams.py [--out DIR] [--only speech|expressions]

speech: `fapstream.say` speaks `TEXT` with liveliness (blinks, slight head motion, brow beats);
speech.events.tsv lists the synthesizer's word and phoneme events as received, so that the timing
can be checked against the audio.

expressions: the six expressions in turn (FAP 2), with their low-level FAPs and blinks.

Deterministic: the same espeak-ng gives the same files (the liveliness uses fixed seeds).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import emotions
import numpy as np

import fapstream
from fapstream.atomic import atomic_output
from fapstream.speech import liveliness
from fapstream.speech.phonemes import split_stress, viseme_names

TEXT = "Hello, I am a talking head made with physics. Watch my lips and jaw move as I read this to you."
VOICE = "en-us"
FPS = 25
SPEECH_SEED = 2024
EXPRESSION_SEED = 6


def write_events(speech: fapstream.speech.Speech, path: Path) -> None:
    """The synthesizer's word and phoneme events, in the order it sent them."""
    utterance = speech.utterance
    rows = [("word", w.start, -1, w.text, "") for w in utterance.words]
    for p in utterance.phonemes:
        names, _ = viseme_names(split_stress(p.symbol)[0])
        rows.append(("phoneme", p.start, p.sample, p.symbol, " ".join(names) or "(next)"))
    # Words first at equal times: a word event precedes its first phoneme.
    rows.sort(key=lambda r: (r[1], r[0] != "word"))
    with atomic_output(path) as out:
        out.write(
            f"# {utterance.engine}, voice {utterance.voice}, {utterance.rate} Hz, "
            f"{len(utterance.audio)} samples: {utterance.text}\n"
            "# ms = the event's audio_position; sample = its sample field (-1: not given); "
            "(next) = takes the next sound's shape\n"
        )
        out.write("kind\tms\tsample\tlabel\tvisemes\n")
        for kind, start, sample, label, names in rows:
            out.write(f"{kind}\t{round(start * 1000)}\t{sample}\t{label}\t{names}\n")


def speech(out: Path) -> None:
    said = fapstream.say(
        TEXT, voice=VOICE, fps=FPS, liveliness=True, seed=SPEECH_SEED, name="speech"
    )
    said.write(out / "speech.fap", out / "speech.wav")
    write_events(said, out / "speech.events.tsv")
    print(
        f"wrote {out / 'speech.wav'} ({said.duration:.3f} s, {said.engine}), "
        f"{out / 'speech.fap'} ({len(said.stream)} frames, {said.stream.duration:.3f} s), "
        f"{out / 'speech.events.tsv'} ({len(said.utterance.phonemes)} phonemes)"
    )


def expressions(out: Path) -> None:
    records, low = emotions.expression_track(FPS)
    n = len(records)
    closure = liveliness.blink_closure(n, FPS, np.random.default_rng(EXPRESSION_SEED))
    low.update(liveliness.eyelids(closure, base=low))
    values = np.zeros((n, fapstream.NUM_FAPS), np.int64)
    mask = np.zeros((n, fapstream.NUM_FAPS), bool)
    for number, track in low.items():
        fap = fapstream.FAPS[number]
        lo, hi = fap.range
        if track.min() < lo or track.max() > hi:
            raise ValueError(f"{fap.name} leaves its usual range {lo}..{hi}")
        values[:, fap.index] = track
        mask[:, fap.index] = True
    mask[:, 1] = True
    stream = fapstream.FapStream.from_frames(
        values, mask=mask, fps=FPS, expression=records, name="expressions"
    )
    fapstream.write(stream, out / "expressions.fap")
    print(f"wrote {out / 'expressions.fap'} ({n} frames, {stream.duration:.2f} s)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent)
    parser.add_argument("--only", choices=("speech", "expressions"))
    args = parser.parse_args()
    if args.only in (None, "speech"):
        speech(args.out)
    if args.only in (None, "expressions"):
        expressions(args.out)


if __name__ == "__main__":
    main()
