"""fapstream: MPEG-4 facial animation parameter (FAP) streams.

The standard's tables (`FAPS`, `FDPS`, `FAPU_DEFINITIONS`, `VISEMES`, `EXPRESSIONS`), the text
.fap decoder for every real-world variant (`read`, `iter_frames`, `validate`), the encoder
(`write`, with `standard_form` for the standard form) and `FapStream`, the decoded stream as numpy arrays; `say` makes a stream (and its
sound) from text (`fapstream.speech`). Knows nothing of meshes.
"""

from fapstream.errors import FapFormatError, FapFormatWarning, Problem
from fapstream.io import FrameReader, Holder, format_stream, iter_frames, read, validate, write
from fapstream.standard import standard_form
from fapstream.stream import EXPRESSION_FIELDS, VISEME_FIELDS, FapStream, Held, Variant
from fapstream.tables import (
    ANGLE_UNIT,
    EXPRESSIONS,
    FAP,
    FAPS,
    FAPU_DEFINITIONS,
    FAPU_OF_UNIT,
    FDPS,
    NUM_FAPS,
    VISEMES,
    Expression,
    FapuDefinition,
    FeaturePoint,
    Viseme,
)

__version__ = "0.1.0"

__all__ = [
    "ANGLE_UNIT",
    "EXPRESSIONS",
    "EXPRESSION_FIELDS",
    "FAP",
    "FAPS",
    "FAPU_DEFINITIONS",
    "FAPU_OF_UNIT",
    "FDPS",
    "NUM_FAPS",
    "VISEMES",
    "VISEME_FIELDS",
    "Expression",
    "FapFormatError",
    "FapFormatWarning",
    "FapStream",
    "FapuDefinition",
    "FeaturePoint",
    "FrameReader",
    "Held",
    "Holder",
    "Problem",
    "Variant",
    "Viseme",
    "format_stream",
    "iter_frames",
    "read",
    "validate",
    "say",
    "standard_form",
    "write",
]


def __getattr__(name: str):
    # Speech from text loads its engine only when asked for.
    if name in ("say", "Speech", "SpeechError"):
        from fapstream import speech

        return getattr(speech, name)
    raise AttributeError(f"module 'fapstream' has no attribute {name!r}")
