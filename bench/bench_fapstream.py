"""Decoding speed of fapstream on a 1-hour stream, beside a naive reader measured in the same run.

    python bench/bench_fapstream.py [--minutes 60]

Writes a 25 fps stream with all 66 low-level FAPs masked in every frame to a temporary file, then
prints frames per second for `fapstream.read()`, for `fapstream.iter_frames()` and for a naive
line-by-line Python reader (the baseline), and the peak memory of `iter_frames()` on a short and on
the long file (it should not grow with the file).
"""

from __future__ import annotations

import argparse
import tempfile
import tracemalloc
from pathlib import Path

import numpy as np
from _common import best_time, print_table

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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=60.0)
    args = parser.parse_args()
    frames = int(args.minutes * 60 * 25)
    with tempfile.TemporaryDirectory() as folder:
        long_path = Path(folder) / "long.fap"
        short_path = Path(folder) / "short.fap"
        fapstream.write(make_stream(frames), long_path)
        fapstream.write(make_stream(frames // 60 or 1), short_path)
        size_mb = long_path.stat().st_size / 1e6

        reference = naive_read(long_path)
        stream = fapstream.read(long_path)
        assert np.array_equal(stream.values, reference), "read() disagrees with the baseline"

        t_naive = best_time(lambda: naive_read(long_path), repeat=1)
        t_read = best_time(lambda: fapstream.read(long_path), repeat=3)
        t_iter = best_time(lambda: sum(1 for _ in fapstream.iter_frames(long_path)), repeat=1)
        peak_short = peak_memory_of_streaming(short_path)
        peak_long = peak_memory_of_streaming(long_path)

    print(f"{frames} frames ({args.minutes:g} min at 25 fps, 66 FAPs each), {size_mb:.1f} MB")
    print_table(
        "decoding",
        ("reader", "seconds", "frames/s", "x naive"),
        [
            ("naive line-by-line (baseline)", f"{t_naive:.3f}", f"{frames / t_naive:,.0f}", "1.0"),
            (
                "fapstream.read()",
                f"{t_read:.3f}",
                f"{frames / t_read:,.0f}",
                f"{t_naive / t_read:.1f}",
            ),
            (
                "fapstream.iter_frames()",
                f"{t_iter:.3f}",
                f"{frames / t_iter:,.0f}",
                f"{t_naive / t_iter:.1f}",
            ),
        ],
    )
    print_table(
        "iter_frames() peak memory (tracemalloc)",
        ("file", "frames", "peak KiB"),
        [
            ("short", frames // 60 or 1, f"{peak_short / 1024:.0f}"),
            ("long", frames, f"{peak_long / 1024:.0f}"),
        ],
    )
    print(f"  long/short peak ratio: {peak_long / peak_short:.2f} (flat = about 1)")


if __name__ == "__main__":
    main()
