"""Fuzz targets that misbehave on purpose, to test that `bench/fuzz.py` catches each way."""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import time
from pathlib import Path

from fuzz_core import Target

HERE = Path(__file__).resolve()


def _seeds() -> list[Path]:
    return [HERE]


def _same(data: bytes, rng) -> bytes:
    return data[: rng.randrange(1, 64)]


def _reads(path: Path) -> None:
    path.read_bytes()


def _allowed_error(path: Path) -> None:
    raise ValueError("refused, as a reader should")


def _wrong_error(path: Path) -> None:
    raise KeyError("not the reader's own error")


def _prints(path: Path) -> None:
    print("noise on standard output, which must not break the worker's answers" * 100)
    sys.stdout.flush()


def _hangs(path: Path) -> None:
    while True:
        pass


def _deaf(path: Path) -> None:
    # Deaf to the worker's alarm, as compiled code is: only the parent's kill ends it.
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGALRM})
    if "FUZZ_SUBJECTS_STARTED" in os.environ:  # tells a test that the case is under way
        Path(os.environ["FUZZ_SUBJECTS_STARTED"]).write_text(str(os.getpid()))
    time.sleep(3600)


def _blows_up(path: Path) -> None:
    bytearray(64 << 30)


def _crashes(path: Path) -> None:
    ctypes.string_at(0)


def _target(name: str, run, allowed=(ValueError,)) -> Target:
    return Target(name=name, seeds=_seeds, mutate=_same, suffix=".bin", run=run, allowed=allowed)


TARGETS = {
    target.name: target
    for target in (
        _target("reads", _reads),
        _target("allowed", _allowed_error),
        _target("prints", _prints),
        _target("wrong-error", _wrong_error),
        _target("hangs", _hangs),
        _target("deaf", _deaf),
        _target("blows-up", _blows_up),
        _target("crashes", _crashes),
    )
}
