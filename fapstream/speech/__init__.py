"""Speech from text: espeak-ng speaks, and its timed phonemes become a FAP stream.

    speech = fapstream.say("Hello, how are you?", liveliness=True)
    speech.write("hello.fap", "hello.wav")

`engine` binds libespeak-ng (bundled by the ``espeakng-loader`` wheel); `phonemes` maps its
phonemes to visemes; `coarticulation` blends them across neighbours with dominance functions
(Cohen and Massaro); `liveliness` adds blinks, head motion and brow beats; `talk.say` puts it
together.
"""

from fapstream.speech.engine import DEFAULT_RATE, DEFAULT_VOICE, RATES, SpeechError, Voice, voices
from fapstream.speech.talk import DEFAULT_FPS, Speech, say

__all__ = [
    "DEFAULT_FPS",
    "DEFAULT_RATE",
    "DEFAULT_VOICE",
    "RATES",
    "Speech",
    "SpeechError",
    "Voice",
    "say",
    "voices",
]
