"""Write the sample streams: speech.wav + speech.fap (+ speech.events.tsv) and expressions.fap.

    python samples/make_streams.py [--out DIR] [--only speech|expressions]

speech: espeak-ng speaks `TEXT`; its own phoneme events (with their audio positions) drive the
visemes (FAP 1 with coarticulated cross-fades) and the jaw, lip and tongue FAPs; blinks and slight
head motion are added. The stream covers the WAV frame for frame. speech.events.tsv lists the
synthesizer's word and phoneme events as received, so the timing can be checked against the audio.

expressions: the six expressions in turn (FAP 2), with their low-level FAPs and blinks.

Deterministic: the same espeak-ng output gives the same files (blinks and head motion use fixed
seeds). Needs espeak-ng only for the speech (apt-get install espeak-ng).
"""

from __future__ import annotations

import argparse
import wave
from pathlib import Path

import emotions
import lipsync
import liveliness
import numpy as np

import fapstream
from fapstream._atomic import atomic_output

TEXT = "Hello, I am a talking head made with physics. Watch my lips and jaw move as I read this to you."
VOICE = "en-us"
FPS = 25
SPEECH_SEED = 2024
EXPRESSION_SEED = 6


def assemble(
    n: int,
    low: dict[int, np.ndarray],
    viseme: np.ndarray | None = None,
    expression: np.ndarray | None = None,
    name: str = "",
) -> fapstream.FapStream:
    """A stream transmitting, in every frame, FAP 1/2 (if given) and the low-level FAPs in ``low``.

    Values outside a FAP's usual range are refused: the tracks are designed to stay inside them,
    so that the stream validates strictly.
    """
    values = np.zeros((n, fapstream.NUM_FAPS), np.int64)
    mask = np.zeros((n, fapstream.NUM_FAPS), bool)
    for number, track in low.items():
        fap = fapstream.FAPS[number]
        lo, hi = fap.range
        if track.min() < lo or track.max() > hi:
            raise ValueError(f"{fap.name} leaves its usual range {lo}..{hi}")
        values[:, fap.index] = track
        mask[:, fap.index] = True
    mask[:, 0] = viseme is not None
    mask[:, 1] = expression is not None
    return fapstream.FapStream.from_frames(
        values, mask=mask, fps=FPS, viseme=viseme, expression=expression, name=name
    )


def write_wav(audio: np.ndarray, rate: int, path: Path) -> None:
    with atomic_output(path, binary=True) as handle, wave.open(handle, "wb") as out:
        out.setnchannels(1)
        out.setsampwidth(2)
        out.setframerate(rate)
        out.writeframes(audio.astype("<i2").tobytes())


def write_events(utterance, path: Path) -> None:
    """The synthesizer's word and phoneme events, in the order it sent them."""
    rows = [("word", w.start, -1, w.text, "") for w in utterance.words]
    for p in utterance.phonemes:
        if p.symbol in lipsync.TRANSPARENT:
            names = "(next)"  # takes the next sound's shape
        else:
            names = " ".join(fapstream.VISEMES[v].name for v in lipsync.visemes_of(p.symbol))
        rows.append(("phoneme", p.start, p.sample, p.symbol, names))
    # Words first at equal times: a word event precedes its first phoneme.
    rows.sort(key=lambda r: (r[1], r[0] != "word"))
    with atomic_output(path) as out:
        out.write(
            f"# espeak-ng {utterance.version}, voice {utterance.voice}, {utterance.rate} Hz, "
            f"{len(utterance.audio)} samples: {utterance.text}\n"
            "# ms = the event's audio_position; sample = its sample field (-1: not given)\n"
        )
        out.write("kind\tms\tsample\tlabel\tvisemes\n")
        for kind, start, sample, label, names in rows:
            out.write(f"{kind}\t{round(start * 1000)}\t{sample}\t{label}\t{names}\n")


def speech(out: Path) -> None:
    import tts  # needs libespeak-ng; imported only for the speech sample

    utterance = tts.synthesize(TEXT, VOICE)
    n = round(utterance.duration * FPS)
    times = np.arange(n) / FPS
    segs = lipsync.segments(
        [p.symbol for p in utterance.phonemes],
        [p.start for p in utterance.phonemes],
        utterance.duration,
    )
    records = lipsync.viseme_track(segs, times, FPS)
    rng = np.random.default_rng(SPEECH_SEED)
    low = lipsync.mouth_track(records)
    low.update(liveliness.eyelids(liveliness.blink_closure(n, FPS, rng)))
    low.update(liveliness.head_motion(n, FPS, rng))
    stream = assemble(n, low, viseme=records, name="speech")
    write_wav(utterance.audio, utterance.rate, out / "speech.wav")
    write_events(utterance, out / "speech.events.tsv")
    fapstream.write(stream, out / "speech.fap")
    used = sorted({int(v) for v in records[:, :2].ravel()})
    print(
        f"wrote {out / 'speech.wav'} ({utterance.duration:.3f} s, espeak-ng {utterance.version}), "
        f"{out / 'speech.fap'} ({n} frames, {stream.duration:.3f} s, "
        f"visemes {' '.join(fapstream.VISEMES[v].name for v in used)}), "
        f"{out / 'speech.events.tsv'} ({len(utterance.phonemes)} phonemes)"
    )


def expressions(out: Path) -> None:
    records, low = emotions.expression_track(FPS)
    n = len(records)
    closure = liveliness.blink_closure(n, FPS, np.random.default_rng(EXPRESSION_SEED))
    low.update(liveliness.eyelids(closure, base=low))
    stream = assemble(n, low, expression=records, name="expressions")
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
