"""Speech from text: `fapstream.say` beside espeak-ng's synthesis alone, measured in the same run.

    python bench/bench_say.py [--repeat N]

For a sentence and for a paragraph read N times over (about a minute of speech), prints the time
of espeak-ng's synthesis alone (the baseline: the part that is not ours), of the whole `say`
(synthesis, phoneme table, coarticulation, stream), and the real-time factor. Then the
coarticulation on its own, windowed as `say` runs it, beside the dense sum of every segment over
every frame (what a first implementation does): same result, cost per segment instead of per
segment x frame.
"""

from __future__ import annotations

import argparse

import numpy as np
from _common import best_time, print_table

import fapstream
from fapstream.speech import coarticulation
from fapstream.speech.engine import synthesize
from fapstream.speech.phonemes import phones

SENTENCE = "Hello, I am a talking head made with physics."
PARAGRAPH = (
    "Watch my lips and jaw move as I read this to you. Bob bought a big map, and my mom made "
    "pumpkin pie. The quick brown fox jumps over the lazy dog, while she measured the thin judge "
    "at church, singing softly. Who knew that you could do so much with so little? "
)


def dense(segs, times: np.ndarray) -> np.ndarray:
    """The baseline coarticulation: every segment's dominance over every frame at once."""
    saved = coarticulation._REACH
    coarticulation._REACH = np.inf
    try:
        return coarticulation.coarticulate(segs, times).parameters
    finally:
        coarticulation._REACH = saved


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=4, help="paragraph copies (4: about 1 min)")
    args = parser.parse_args()
    rows = []
    for label, text in (("sentence", SENTENCE), ("paragraph", PARAGRAPH * args.repeat)):
        utterance = synthesize(text)
        engine = best_time(lambda t=text: synthesize(t))
        whole = best_time(lambda t=text: fapstream.say(t, liveliness=True))
        speech_seconds = utterance.duration
        rows.append(
            (
                label,
                f"{speech_seconds:.1f}",
                f"{engine * 1000:.0f}",
                f"{whole * 1000:.0f}",
                f"{whole / engine:.2f}",
                f"{speech_seconds / whole:.0f}x",
            )
        )
    print_table(
        "fapstream.say (ms; baseline: espeak-ng's synthesis alone)",
        ("text", "speech s", "espeak ms", "say ms", "say/espeak", "real time"),
        rows,
    )

    utterance = synthesize(PARAGRAPH * args.repeat)
    timed, _ = phones(
        [p.symbol for p in utterance.phonemes],
        [p.start for p in utterance.phonemes],
        utterance.duration,
    )
    segs = coarticulation.segments(timed)
    times = np.arange(int(np.ceil(utterance.duration * 25))) / 25
    windowed = best_time(lambda: coarticulation.coarticulate(segs, times))
    full = best_time(lambda: dense(segs, times))
    gap = np.abs(coarticulation.coarticulate(segs, times).parameters - dense(segs, times)).max()
    print_table(
        f"coarticulation of {len(segs)} segments over {len(times)} frames (ms)",
        ("windowed", "dense (baseline)", "speed-up", "largest difference, FAP units"),
        [(f"{windowed * 1000:.1f}", f"{full * 1000:.1f}", f"{full / windowed:.1f}x", f"{gap:.1e}")],
    )


if __name__ == "__main__":
    main()
