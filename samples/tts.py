"""Speak a text with libespeak-ng (through ctypes) and keep the synthesizer's own phoneme timing.

libespeak-ng reports, while it synthesizes, an event for every phoneme and word it produces, each
stamped with its position in the audio it is generating (``audio_position`` in ms, and ``sample``,
the sample index). Asking for the audio and the events in the same synchronous run means the
timing belongs to exactly the samples returned, with nothing estimated here.

Needs the Debian package espeak-ng (``apt-get install espeak-ng``); used only to make samples.
"""

from __future__ import annotations

import ctypes
import ctypes.util
from ctypes import (
    CFUNCTYPE,
    POINTER,
    Structure,
    Union,
    c_char,
    c_char_p,
    c_int,
    c_short,
    c_uint,
    c_void_p,
)
from dataclasses import dataclass

import numpy as np

# From espeak-ng's speak_lib.h (API revision 12).
AUDIO_OUTPUT_SYNCHRONOUS = 2  # audio handed to the callback; espeak_Synth returns when done
INITIALIZE_PHONEME_EVENTS = 0x0001  # also report espeakEVENT_PHONEME
CHARS_UTF8 = 1
POS_CHARACTER = 1
EVENT_LIST_TERMINATED = 0
EVENT_WORD = 1
EVENT_PHONEME = 7
EE_OK = 0


class _EventId(Union):
    _fields_ = [("number", c_int), ("name", c_char_p), ("string", c_char * 8)]


class _Event(Structure):
    """``espeak_EVENT``."""

    _fields_ = [
        ("type", c_int),
        ("unique_identifier", c_uint),
        ("text_position", c_int),  # 1-based character position in the text
        ("length", c_int),  # word length in characters (WORD events)
        ("audio_position", c_int),  # ms from the start of the generated audio
        ("sample", c_int),  # the same position as a sample index
        ("user_data", c_void_p),
        ("id", _EventId),
    ]


_CALLBACK = CFUNCTYPE(c_int, POINTER(c_short), c_int, POINTER(_Event))


@dataclass(frozen=True)
class Phoneme:
    """A phoneme as espeak-ng reported it: its mnemonic and where it starts in the audio."""

    symbol: str  # espeak-ng's phoneme mnemonic, e.g. "oU", "tS", "_:" (a pause)
    start: float  # seconds (the event's audio_position / 1000)
    sample: int  # the event's sample index


@dataclass(frozen=True)
class Word:
    text: str
    start: float  # seconds


@dataclass(frozen=True)
class Utterance:
    """What one synthesis produced: the audio, and the phonemes and words in it, in order."""

    text: str
    voice: str
    version: str  # espeak-ng's version string
    rate: int  # samples per second
    audio: np.ndarray  # (S,) int16, mono
    phonemes: tuple[Phoneme, ...]
    words: tuple[Word, ...]

    @property
    def duration(self) -> float:
        return len(self.audio) / self.rate


def _library() -> ctypes.CDLL:
    name = ctypes.util.find_library("espeak-ng") or "libespeak-ng.so.1"
    try:
        return ctypes.CDLL(name)
    except OSError as error:
        raise RuntimeError(
            f"libespeak-ng not found ({error}); install it with: apt-get install espeak-ng"
        ) from None


def synthesize(text: str, voice: str = "en-us") -> Utterance:
    """Speak ``text`` with ``voice``; return the audio and espeak-ng's phoneme and word events."""
    lib = _library()
    lib.espeak_Info.restype = c_char_p
    lib.espeak_Info.argtypes = [c_void_p]
    rate = lib.espeak_Initialize(AUDIO_OUTPUT_SYNCHRONOUS, 0, None, INITIALIZE_PHONEME_EVENTS)
    if rate <= 0:
        raise RuntimeError("espeak_Initialize failed (is espeak-ng-data installed?)")
    chunks: list[np.ndarray] = []
    phonemes: list[Phoneme] = []
    words: list[Word] = []
    encoded = text.encode("utf-8")

    def on_synth(wav, count: int, events) -> int:
        if wav and count > 0:
            chunks.append(np.ctypeslib.as_array(wav, shape=(count,)).copy())
        i = 0
        while events[i].type != EVENT_LIST_TERMINATED:
            event = events[i]
            if event.type == EVENT_PHONEME:
                # id.string is 8 bytes, zero-terminated unless the name fills all 8.
                symbol = bytes(event.id.string).split(b"\0", 1)[0].decode("utf-8")
                phonemes.append(Phoneme(symbol, event.audio_position / 1000.0, event.sample))
            elif event.type == EVENT_WORD:
                start = event.text_position - 1
                word = encoded[start : start + event.length].decode("utf-8", "replace")
                words.append(Word(word, event.audio_position / 1000.0))
            i += 1
        return 0  # 0 = go on

    callback = _CALLBACK(on_synth)  # kept referenced until synthesis ends
    lib.espeak_SetSynthCallback(callback)
    try:
        if lib.espeak_SetVoiceByName(voice.encode()) != EE_OK:
            raise RuntimeError(f"espeak-ng has no voice {voice!r}")
        status = lib.espeak_Synth(
            encoded, len(encoded) + 1, 0, POS_CHARACTER, 0, CHARS_UTF8, None, None
        )
        if status != EE_OK:
            raise RuntimeError(f"espeak_Synth failed with status {status}")
        lib.espeak_Synchronize()
        version = lib.espeak_Info(None).decode()
    finally:
        lib.espeak_Terminate()
    audio = np.concatenate(chunks).astype(np.int16) if chunks else np.zeros(0, np.int16)
    return Utterance(text, voice, version, rate, audio, tuple(phonemes), tuple(words))
