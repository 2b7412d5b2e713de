"""Speak a text with espeak-ng (through ctypes) and keep the synthesizer's own phoneme timing.

libespeak-ng reports, while it synthesizes, an event for every phoneme and word it produces,
each stamped with its position in the audio it is generating (``audio_position`` in ms). Asking
for the audio and the events in one synchronous run ties the timing to exactly the samples
returned: nothing is estimated here.

The library comes from the ``espeakng-loader`` wheel, which bundles libespeak-ng and its data for
Linux, macOS and Windows; where that wheel is missing, a system libespeak-ng (``apt-get install
espeak-ng``, ``brew install espeak-ng``) is used instead.
"""

from __future__ import annotations

import _ctypes
import ctypes
import ctypes.util
import threading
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
_AUDIO_OUTPUT_SYNCHRONOUS = 2  # audio handed to the callback; espeak_Synth returns when done
_INITIALIZE_PHONEME_EVENTS = 0x0001  # also report espeakEVENT_PHONEME
_INITIALIZE_DONT_EXIT = 0x8000  # report a missing data folder instead of calling exit()
_CHARS_UTF8 = 1
_POS_CHARACTER = 1
_EVENT_LIST_TERMINATED = 0
_EVENT_WORD = 1
_EVENT_PHONEME = 7
_PARAMETER_RATE = 1
_EE_OK = 0

#: Speaking rates espeak-ng accepts, words per minute.
RATES = (80, 450)
DEFAULT_RATE = 175
DEFAULT_VOICE = "en-us"


class SpeechError(Exception):
    """The text cannot be spoken: no speech engine, no such voice, nothing to say."""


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
        ("sample", c_int),
        ("user_data", c_void_p),
        ("id", _EventId),
    ]


class _Voice(Structure):
    """``espeak_VOICE``."""

    _fields_ = [
        ("name", c_char_p),
        ("languages", c_char_p),  # priority byte, then a zero-terminated name, repeated
        ("identifier", c_char_p),
        ("gender", ctypes.c_ubyte),
        ("age", ctypes.c_ubyte),
        ("variant", ctypes.c_ubyte),
        ("xx1", ctypes.c_ubyte),
        ("score", c_int),
        ("spare", c_void_p),
    ]


_CALLBACK = CFUNCTYPE(c_int, POINTER(c_short), c_int, POINTER(_Event))

# libespeak-ng keeps one global synthesizer: one synthesis at a time in this process.
_LOCK = threading.Lock()


@dataclass(frozen=True)
class Phoneme:
    """A phoneme as espeak-ng reported it: its mnemonic and where it starts in the audio."""

    symbol: str  # espeak-ng's mnemonic with its stress mark, e.g. "'oU", "tS", "_:" (a pause)
    start: float  # seconds (the event's audio_position / 1000)
    sample: int  # the same position as a sample index (the event's own field)


@dataclass(frozen=True)
class Word:
    text: str
    start: float  # seconds


@dataclass(frozen=True)
class Voice:
    name: str
    language: str
    identifier: str


@dataclass(frozen=True)
class Utterance:
    """What one synthesis produced: the audio, and the phonemes and words in it, in order."""

    text: str
    voice: str
    words_per_minute: int
    engine: str  # "espeak-ng 1.52.0"
    rate: int  # samples per second
    audio: np.ndarray  # (S,) int16, mono
    phonemes: tuple[Phoneme, ...]
    words: tuple[Word, ...]

    @property
    def duration(self) -> float:
        return len(self.audio) / self.rate


@dataclass(frozen=True)
class _Engine:
    library: str  # what to load: a path, or a name for the system's loader
    data: bytes | None  # the espeak-ng-data folder, or None for the library's own default


_engine: _Engine | None = None


def _find_engine() -> _Engine:
    """The bundled library (espeakng-loader) if it loads, else the system's libespeak-ng."""
    global _engine
    if _engine is not None:
        return _engine
    tried = []
    try:
        import espeakng_loader

        found = _Engine(
            espeakng_loader.get_library_path(), espeakng_loader.get_data_path().encode()
        )
        _close(ctypes.CDLL(found.library))
    except (ImportError, OSError, RuntimeError) as error:
        tried.append(f"espeakng-loader: {error}")
        found = _Engine(ctypes.util.find_library("espeak-ng") or "libespeak-ng.so.1", None)
        try:
            _close(ctypes.CDLL(found.library))
        except OSError as system_error:
            tried.append(f"system library: {system_error}")
            raise SpeechError(
                "no espeak-ng speech engine ("
                + "; ".join(tried)
                + "): pip install espeakng-loader, or install espeak-ng from your system's packages"
            ) from None
    _engine = found
    return found


def _open(path: str) -> ctypes.CDLL:
    try:
        lib = ctypes.CDLL(path)
    except OSError as error:
        raise SpeechError(f"espeak-ng could not be loaded: {error}") from None
    lib.espeak_Initialize.argtypes = [c_int, c_int, c_char_p, c_int]
    lib.espeak_Initialize.restype = c_int
    lib.espeak_Info.argtypes = [c_void_p]
    lib.espeak_Info.restype = c_char_p
    lib.espeak_SetVoiceByName.argtypes = [c_char_p]
    lib.espeak_SetParameter.argtypes = [c_int, c_int, c_int]
    lib.espeak_ListVoices.argtypes = [c_void_p]
    lib.espeak_ListVoices.restype = POINTER(POINTER(_Voice))
    lib.espeak_Synth.argtypes = [
        c_void_p,
        ctypes.c_size_t,
        c_uint,
        c_int,
        c_uint,
        c_uint,
        c_void_p,
        c_void_p,
    ]
    return lib


def _close(lib: ctypes.CDLL) -> None:
    # libespeak-ng keeps wave state from one synthesis to the next that espeak_Terminate does
    # not reset (the same text then comes out up to 10 ms longer or shorter): unloading the
    # library makes every synthesis start as the first one did, so the same text gives the
    # same samples.
    unload = getattr(_ctypes, "dlclose", None) or getattr(_ctypes, "FreeLibrary", None)
    if unload is not None:
        unload(lib._handle)


class _Session:
    """Load, espeak_Initialize ... espeak_Terminate, unload: under the process-wide lock."""

    def __enter__(self) -> tuple[ctypes.CDLL, int]:
        engine = _find_engine()
        _LOCK.acquire()
        try:
            self.lib = _open(engine.library)
            options = _INITIALIZE_PHONEME_EVENTS | _INITIALIZE_DONT_EXIT
            rate = self.lib.espeak_Initialize(_AUDIO_OUTPUT_SYNCHRONOUS, 0, engine.data, options)
            if rate <= 0:
                _close(self.lib)
                where = engine.data.decode() if engine.data else "the default location"
                raise SpeechError(f"espeak-ng could not start (its data is missing from {where})")
        except BaseException:
            _LOCK.release()
            raise
        return self.lib, rate

    def __exit__(self, *exc) -> None:
        try:
            self.lib.espeak_Terminate()
            _close(self.lib)
        finally:
            _LOCK.release()


def voices() -> list[Voice]:
    """The voices espeak-ng has, by language (``--voice`` takes the language, e.g. ``en-us``)."""
    with _Session() as (lib, _):
        listed = lib.espeak_ListVoices(None)
        out = []
        i = 0
        while listed[i]:
            voice = listed[i].contents
            languages = voice.languages or b"\0\0"
            language = languages[1:].split(b"\0", 1)[0].decode("utf-8", "replace")
            out.append(
                Voice(
                    voice.name.decode("utf-8", "replace"),
                    language,
                    voice.identifier.decode("utf-8", "replace"),
                )
            )
            i += 1
    return sorted(out, key=lambda v: v.language)


def synthesize(
    text: str, voice: str = DEFAULT_VOICE, words_per_minute: int = DEFAULT_RATE
) -> Utterance:
    """Speak ``text`` with ``voice``; return the audio and espeak-ng's phoneme and word events.

    The same text, voice and rate give the same samples every time (see `_close`).
    """
    if not text.strip():
        raise SpeechError("nothing to say: the text is empty")
    lo, hi = RATES
    if not lo <= words_per_minute <= hi:
        raise SpeechError(f"rate {words_per_minute} is outside {lo}..{hi} words per minute")
    chunks: list[np.ndarray] = []
    phonemes: list[Phoneme] = []
    words: list[Word] = []
    encoded = text.encode("utf-8")

    def on_synth(wav, count: int, events) -> int:
        if wav and count > 0:
            chunks.append(np.ctypeslib.as_array(wav, shape=(count,)).copy())
        i = 0
        while events[i].type != _EVENT_LIST_TERMINATED:
            event = events[i]
            if event.type == _EVENT_PHONEME:
                # id.string is 8 bytes, zero-terminated unless the name fills all 8.
                symbol = bytes(event.id.string).split(b"\0", 1)[0].decode("utf-8", "replace")
                phonemes.append(Phoneme(symbol, event.audio_position / 1000.0, event.sample))
            elif event.type == _EVENT_WORD:
                start = event.text_position - 1
                word = encoded[start : start + event.length].decode("utf-8", "replace")
                words.append(Word(word, event.audio_position / 1000.0))
            i += 1
        return 0  # go on

    callback = _CALLBACK(on_synth)  # referenced until the synthesis ends
    with _Session() as (lib, rate):
        lib.espeak_SetSynthCallback(callback)
        if lib.espeak_SetVoiceByName(voice.encode("utf-8")) != _EE_OK:
            raise SpeechError(
                f"espeak-ng has no voice {voice!r} (`fapstream say --list-voices` lists them)"
            )
        lib.espeak_SetParameter(_PARAMETER_RATE, int(words_per_minute), 0)
        status = lib.espeak_Synth(
            encoded, len(encoded) + 1, 0, _POS_CHARACTER, 0, _CHARS_UTF8, None, None
        )
        if status != _EE_OK:
            raise SpeechError(f"espeak-ng failed to speak the text (status {status})")
        lib.espeak_Synchronize()
        engine = "espeak-ng " + lib.espeak_Info(None).decode()
    audio = np.concatenate(chunks).astype(np.int16) if chunks else np.zeros(0, np.int16)
    if not any(not p.symbol.startswith("_") for p in phonemes):
        raise SpeechError(f"nothing to say: espeak-ng found no speech sounds in {text!r}")
    return Utterance(
        text, voice, int(words_per_minute), engine, rate, audio, tuple(phonemes), tuple(words)
    )
