"""Decoding speed of fapstream on a 1-hour stream, beside a naive reader measured in the same run.

    python bench/bench_fapstream.py [--minutes 60] [--rounds 3]

Writes a 25 fps stream with all 66 low-level FAPs masked in every frame to a temporary file, then
prints frames per second for `fapstream.read()`, for `fapstream.iter_frames()` and for a naive
line-by-line Python reader (the baseline). The three are timed in turn, round after round, and each
keeps its best round, so that a busy machine slows the baseline as much as the readers. The
compiled kernel is loaded (and compiled, the first time) before any timing. Then the peak memory of
`iter_frames()` (tracemalloc) on files of a sixth, a half and the whole length: it should not grow
with the file.
"""

from __future__ import annotations

import argparse
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np
from _common import print_table

import fapstream


def naive_read(path: Path) -> np.ndarray:
    """The baseline: what a first attempt looks like (split every line, int() every token)."""
    with open(path) as handle:
        lines = [line for line in handle if line.strip() and not line.startswith("#")]
    body = lines[1:]  # after the header
    values = np.zeros((len(body) // 2, 68), np.int32)
    for row in range(len(body) // 2):
        mask = [int(t) for t in body[2 * row].split()]
        numbers = [int(t) for t in body[2 * row + 1].split()]
        columns = [k for k in range(2, 68) if mask[k]]
        values[row, columns] = numbers[1:]
    return values


def make_stream(frames: int) -> fapstream.FapStream:
    rng = np.random.default_rng(0)
    t = np.arange(frames)[:, None] / 25.0
    phases = rng.uniform(0, 2 * np.pi, 66)
    values = (300 * np.sin(2 * np.pi * 0.7 * t + phases)).astype(np.int32)
    return fapstream.FapStream.from_frames(values, fps=25, name="bench")


def peak_memory_of_streaming(path: Path) -> int:
    tracemalloc.start()
    count = sum(1 for _ in fapstream.iter_frames(path))
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert count > 0
    return peak


def interleaved_best(functions: dict, rounds: int) -> dict[str, float]:
    """Best seconds of each function, timing them in turn ``rounds`` times."""
    best = dict.fromkeys(functions, float("inf"))
    for _ in range(rounds):
        for name, function in functions.items():
            start = time.perf_counter()
            function()
            best[name] = min(best[name], time.perf_counter() - start)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=60.0)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    frames = int(args.minutes * 60 * 25)
    lengths = {"a sixth": frames // 6 or 1, "a half": frames // 2 or 1, "whole": frames}
    with tempfile.TemporaryDirectory() as folder:
        paths = {}
        for label, count in lengths.items():
            paths[label] = Path(folder) / f"{count}.fap"
            fapstream.write(make_stream(count), paths[label])
        long_path = paths["whole"]
        size_mb = long_path.stat().st_size / 1e6

        reference = naive_read(long_path)
        stream = fapstream.read(long_path)  # also loads the kernel
        assert np.array_equal(stream.values, reference), "read() disagrees with the baseline"
        streamed = np.array([f.values for f in fapstream.iter_frames(long_path)])
        assert np.array_equal(streamed, reference), "iter_frames() disagrees with the baseline"

        best = interleaved_best(
            {
                "naive": lambda: naive_read(long_path),
                "read": lambda: fapstream.read(long_path),
                "iter": lambda: sum(1 for _ in fapstream.iter_frames(long_path)),
            },
            args.rounds,
        )
        peaks = {label: peak_memory_of_streaming(path) for label, path in paths.items()}

    t_naive = best["naive"]
    print(f"{frames} frames ({args.minutes:g} min at 25 fps, 66 FAPs each), {size_mb:.1f} MB")
    print_table(
        f"decoding (best of {args.rounds} interleaved rounds)",
        ("reader", "seconds", "frames/s", "x naive"),
        [
            ("naive line-by-line (baseline)", f"{t_naive:.3f}", f"{frames / t_naive:,.0f}", "1.0"),
            *(
                (
                    label,
                    f"{best[key]:.3f}",
                    f"{frames / best[key]:,.0f}",
                    f"{t_naive / best[key]:.1f}",
                )
                for key, label in (
                    ("read", "fapstream.read()"),
                    ("iter", "fapstream.iter_frames()"),
                )
            ),
        ],
    )
    print_table(
        "iter_frames() peak memory (tracemalloc)",
        ("file", "frames", "peak KiB"),
        [(label, lengths[label], f"{peaks[label] / 1024:.0f}") for label in lengths],
    )
    ratio = peaks["whole"] / peaks["a sixth"]
    print(f"  whole/sixth peak ratio: {ratio:.2f} (flat = about 1)")


if __name__ == "__main__":
    main()
