"""`say`: a text to a FAP stream and the sound it goes with."""

from __future__ import annotations

import math
import os
import wave
from dataclasses import dataclass

import numpy as np

from fapstream.atomic import atomic_output
from fapstream.io import write as write_fap
from fapstream.speech import coarticulation, liveliness
from fapstream.speech.engine import DEFAULT_RATE, DEFAULT_VOICE, Utterance, synthesize
from fapstream.speech.phonemes import Phone, phones
from fapstream.stream import FapStream
from fapstream.tables import FAPS, NUM_FAPS

DEFAULT_FPS = 25.0


@dataclass(frozen=True)
class Speech:
    """What `say` made: the stream, and the synthesis (sound, phonemes, words) it follows."""

    stream: FapStream
    utterance: Utterance  # espeak-ng's output: the audio and its timed phoneme and word events
    phones: tuple[Phone, ...]  # the phonemes as mouth shapes, each with its span
    unknown: tuple[str, ...]  # phonemes the viseme table lacked (given the nearest shape)

    @property
    def text(self) -> str:
        return self.utterance.text

    @property
    def audio(self) -> np.ndarray:
        """(S,) int16 mono samples."""
        return self.utterance.audio

    @property
    def sample_rate(self) -> int:
        return self.utterance.rate

    @property
    def voice(self) -> str:
        return self.utterance.voice

    @property
    def engine(self) -> str:
        """``espeak-ng 1.52.0``."""
        return self.utterance.engine

    @property
    def duration(self) -> float:
        """Seconds of sound."""
        return self.utterance.duration

    def write_wav(self, path: str | os.PathLike) -> None:
        """The sound as 16-bit mono WAV, written atomically."""
        with atomic_output(path, binary=True) as handle:
            _write_wav(handle, self.audio, self.sample_rate)

    def write(self, fap: str | os.PathLike, wav: str | os.PathLike | None = None) -> None:
        """The stream (and the sound): both files appear, or neither does."""
        if wav is None:
            write_fap(self.stream, fap)
            return
        with atomic_output(wav, binary=True) as sound:
            _write_wav(sound, self.audio, self.sample_rate)
            write_fap(self.stream, fap)


def _write_wav(handle, audio: np.ndarray, rate: int) -> None:
    with wave.open(handle, "wb") as out:
        out.setnchannels(1)
        out.setsampwidth(2)
        out.setframerate(rate)
        out.writeframes(audio.astype("<i2").tobytes())


def say(
    text: str,
    *,
    voice: str = DEFAULT_VOICE,
    rate: int = DEFAULT_RATE,
    fps: float = DEFAULT_FPS,
    liveliness: bool = False,
    seed: int = 0,
    name: str = "",
) -> Speech:
    """Speak ``text``: the FAP stream of its visemes, jaw, lips and tongue, and its sound.

    ``voice`` is an espeak-ng voice (``en-us``, ``en``, ``de``, ``fr``...), ``rate`` the speed in
    words per minute. The stream has FAP 1 (the two visemes that dominate, blended) and the
    low-level mouth FAPs of `coarticulation`; with ``liveliness`` also blinks, slight head motion
    and brow beats on stressed syllables, random from ``seed`` (the same seed, the same face).
    It covers the sound to the frame: ``ceil(duration x fps)`` frames, the last of which
    starts before the sound ends.

    Raises `fapstream.speech.SpeechError` for an empty text, a voice that does not exist, or no
    speech engine.
    """
    if not (np.isfinite(fps) and 0 < fps <= 240):
        raise ValueError(f"fps must be in (0, 240], got {fps}")
    utterance = synthesize(text, voice, rate)
    timed, unknown = phones(
        [p.symbol for p in utterance.phonemes],
        [p.start for p in utterance.phonemes],
        utterance.duration,
    )
    n = max(1, math.ceil(utterance.duration * fps - 1e-9))
    times = np.arange(n) / fps
    segs = coarticulation.segments(timed)
    tracks = coarticulation.coarticulate(segs, times)
    low = coarticulation.fap_tracks(tracks)
    if liveliness:
        rng = np.random.default_rng(seed)
        low.update(liveliness_tracks(n, fps, segs, rng))
    stream = _assemble(n, fps, low, coarticulation.viseme_records(tracks), name or "say")
    return Speech(stream, utterance, tuple(timed), tuple(unknown))


def liveliness_tracks(
    n: int, fps: float, segs: list[coarticulation.Segment], rng: np.random.Generator
) -> dict[int, np.ndarray]:
    """Blinks, head motion and accents for ``n`` frames of speech."""
    out = liveliness.eyelids(liveliness.blink_closure(n, fps, rng))
    head = liveliness.head_motion(n, fps, rng)
    stressed = [s.centre for s in segs if s.stress == 2]
    beats = liveliness.accents(n, fps, stressed, rng)
    head[48] = head[48] + beats.pop(48)
    out.update(head)
    out.update(beats)
    return out


def _assemble(
    n: int, fps: float, low: dict[int, np.ndarray], visemes: np.ndarray, name: str
) -> FapStream:
    """A stream transmitting, in every frame, FAP 1 and the low-level FAPs in ``low``.

    Values are rounded to whole FAP units and kept inside each FAP's usual range, so that the
    stream validates strictly.
    """
    values = np.zeros((n, NUM_FAPS), np.int64)
    mask = np.zeros((n, NUM_FAPS), bool)
    for number, track in low.items():
        fap = FAPS[number]
        lo, hi = fap.range
        values[:, fap.index] = np.clip(np.round(track), lo, hi)
        mask[:, fap.index] = True
    mask[:, 0] = True
    return FapStream.from_frames(values, mask=mask, fps=fps, viseme=visemes, name=name)
