"""The interface between the fuzz harness (`bench/fuzz.py`) and its targets.

A target module (`bench/fuzz_fap.py`, `bench/fuzz_models.py`) exposes ``TARGETS``, a dict of
name -> `Target`. The harness draws seed files, mutates them, writes each case to a file with the
target's suffix and calls ``run`` on it in a bounded worker process. A case conforms when ``run``
returns or raises one of ``allowed``; anything else (another exception, a crash, a timeout, a
memory blow-up) is non-conforming.
"""

from __future__ import annotations

import random
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Target:
    name: str
    #: The files mutations start from (the project's samples and, where present, the corpus).
    seeds: Callable[[], list[Path]]
    #: One hostile variant of a seed's bytes.
    mutate: Callable[[bytes, random.Random], bytes]
    #: File suffix the case is written with (".fap", ".afm", ".fdp", ".obj", ...).
    suffix: str
    #: Read the case the way a user's program would (may raise).
    run: Callable[[Path], object]
    #: The reader's own error classes.
    allowed: tuple[type[BaseException], ...]
