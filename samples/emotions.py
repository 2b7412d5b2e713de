"""The six MPEG-4 expressions in turn (FAP 2), and the low-level FAPs that go with each.

Each expression gets a window of `WINDOW` frames: its intensity rises from 0 to 63, holds and falls
back to 0 before the next one starts, so the select can change while the face is neutral.

`EXPRESSION_FAPS` adds, under the same intensity, a few low-level FAPs that follow the standard's
description of each expression (`fapstream.EXPRESSIONS`), so that a model without expression
targets still shows them. A model with expression targets gets both (the player adds high- and
low-level FAPs).
"""

from __future__ import annotations

import numpy as np

#: Frames per expression (1.52 s at 25 fps).
WINDOW = 38
#: Seconds to rise from 0 to full intensity, and to fall back.
RAMP = 0.5
#: Neutral frames before the first and after the last expression.
LEAD = 10

# Expression number -> {FAP: value at intensity 63}, in FAP units. Signs follow each FAP's positive
# direction (fapstream.FAPS[n].motion): e.g. 19/20 close_t_eyelid is down +, so -200 opens the eyes
# wide; 31/32 raise_i_eyebrow is up +; 37/38 squeeze_eyebrow is towards the nose +.
EXPRESSION_FAPS: dict[int, dict[int, int]] = {
    # joy: eyebrows relaxed; mouth open, corners pulled back towards the ears (and up)
    1: {3: 150, 5: -60, 6: 150, 7: 150, 53: 150, 54: 150, 12: 180, 13: 180, 59: 180, 60: 180,
        41: 200, 42: 200, 21: 100, 22: 100},
    # sadness: inner eyebrows bent upward; eyes slightly closed; mouth relaxed (corners down)
    2: {31: 200, 32: 200, 35: -80, 36: -80, 19: 250, 20: 250, 12: -120, 13: -120, 59: -120,
        60: -120, 18: 80},
    # anger: inner eyebrows pulled down and together; eyes wide open; lips pressed together
    3: {31: -200, 32: -200, 33: -100, 34: -100, 37: 150, 38: 150, 19: -150, 20: -150, 4: 60,
        5: 80, 51: 60, 52: 80, 6: -40, 7: -40},
    # fear: eyebrows raised and pulled together, inner parts bent upward; eyes tense and alert
    4: {31: 250, 32: 250, 33: 180, 34: 180, 35: 100, 36: 100, 37: 120, 38: 120, 19: -200,
        20: -200, 3: 150, 6: 120, 7: 120, 53: 120, 54: 120},
    # disgust: eyebrows and eyelids relaxed; upper lip raised and curled, asymmetrically
    5: {31: -80, 32: -80, 19: 150, 20: 150, 21: 120, 22: 120, 4: -150, 51: -180, 55: -220,
        56: -120, 8: -180, 9: -100, 61: 60, 62: 60, 63: 80},
    # surprise: eyebrows raised; upper eyelids wide open, lower relaxed; jaw open
    6: {31: 300, 32: 300, 33: 320, 34: 320, 35: 260, 36: 260, 19: -250, 20: -250, 3: 500,
        4: -60, 5: -150, 51: -60, 52: -150},
}  # fmt: skip


def envelope(frames: int, fps: float) -> np.ndarray:
    """(frames,) intensity 0..1: smooth rise over `RAMP` s, hold, smooth fall; 0 at both ends."""
    t = np.arange(frames) / fps
    last = (frames - 1) / fps
    x = np.clip(np.minimum(t, last - t) / RAMP, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def expression_track(fps: float) -> tuple[np.ndarray, dict[int, np.ndarray]]:
    """(N, 6) FAP 2 records for expressions 1..6 in turn, and their low-level FAPs."""
    n = 2 * LEAD + 6 * WINDOW
    records = np.zeros((n, 6), np.int32)
    weight = np.zeros((n, 7))  # per expression 0..6
    rise_fall = envelope(WINDOW, fps)
    for number in range(1, 7):
        start = LEAD + (number - 1) * WINDOW
        rows = slice(start, start + WINDOW)
        intensity = np.round(63 * rise_fall).astype(np.int32)
        records[rows, 0] = number
        records[rows, 1] = intensity
        weight[rows, number] = intensity / 63.0
    faps = sorted({f for values in EXPRESSION_FAPS.values() for f in values})
    low = {
        f: np.round(
            sum(weight[:, e] * EXPRESSION_FAPS[e].get(f, 0) for e in EXPRESSION_FAPS)
        ).astype(np.int32)
        for f in faps
    }
    return records, low
