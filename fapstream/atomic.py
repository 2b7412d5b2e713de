"""Writing files so that they appear only when complete: every writer in the project uses this
(streams, models, meshes, videos, reports), so that an error or Ctrl-C never leaves a half-written
file. It lives here, in the lowest package, so that every package can use it.

>>> with atomic_output("out.json") as handle:  # doctest: +SKIP
...     handle.write(text)  # out.json appears (or is replaced) only when the block succeeds
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path
from typing import IO


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike, binary: bool = False) -> Iterator[IO]:
    """Open a temporary file beside ``path``; rename it to ``path`` only if the block succeeds.

    An exception (or Ctrl-C) inside the block removes the temporary file and leaves any existing
    ``path`` untouched.
    """
    path = Path(path)
    temporary = path.with_name(f".{path.name}.{os.getpid()}.partial")
    try:
        if binary:
            handle = open(temporary, "wb")  # noqa: SIM115 (closed below)
        else:
            handle = open(temporary, "w", encoding="utf-8", newline="\n")  # noqa: SIM115
        with handle:
            yield handle
        os.replace(temporary, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            temporary.unlink()


def temporary_path(path: str | os.PathLike) -> Path:
    """Where `atomic_output` (or a writer that needs a path, like ffmpeg) puts the partial file."""
    path = Path(path)
    return path.with_name(f".{path.name}.{os.getpid()}.partial{path.suffix}")
