"""What keeps a talking head from looking frozen: blinks (FAPs 19-22), slight head motion (48-50),
and the small lift of the brows and nod of the head that mark stressed words (31-36, 48).

All are random but reproducible: they take a `numpy.random.Generator` made from a fixed seed.
"""

from __future__ import annotations

import numpy as np

#: Seconds from one blink to the next (people at rest blink every few seconds).
BLINK_INTERVAL = (2.0, 6.0)
#: Seconds a blink lasts, closing and opening.
BLINK_DURATION = (0.15, 0.25)
#: Share of a blink spent closing (lids close fast and open more slowly).
BLINK_CLOSING = 0.4
#: Fully closed, in IRISD units: upper lids (FAPs 19, 20; down +), lower lids (21, 22; up +).
UPPER_LID = 1000
LOWER_LID = 150

#: Largest head rotation, AU (1e-5 rad): pitch (48), yaw (49), roll (50); 4000 AU is 2.3 degrees.
HEAD_AMPLITUDE = {48: 3000, 49: 4000, 50: 1500}
#: Smoothness of the head motion: the standard deviation of its Gaussian filter, seconds.
HEAD_SMOOTHING = 0.45
#: Seconds over which head motion fades in at the start and out at the end (so a stream starts and
#: ends on the neutral pose).
HEAD_FADE = 0.5

#: Share of the stressed syllables that get a beat (brows up, a slight nod): speakers mark some
#: of their accents with the brows, not every one.
ACCENT_SHARE = 0.35
#: A beat's brow lift (ENS units; 80 is about 3 mm on a face of 39 mm ENS0) and nod (AU, down +).
ACCENT_BROW = 80
ACCENT_NOD = 1200
#: A beat rises in this many seconds before the vowel's centre and falls over this many after.
ACCENT_RISE = 0.12
ACCENT_FALL = 0.35


def blink_times(duration: float, rng: np.random.Generator, first: float = 0.8) -> list[float]:
    """When each blink is fully closed: the first after about ``first`` s, then every 2-6 s."""
    times = []
    t = first + rng.uniform(0.0, 0.8)
    while t < duration - BLINK_DURATION[1]:
        times.append(t)
        t += rng.uniform(*BLINK_INTERVAL)
    return times


def blink_closure(n: int, fps: float, rng: np.random.Generator) -> np.ndarray:
    """(n,) how closed the eyes are, 0 (open) .. 1 (shut), frame by frame.

    Each blink's closed instant is put on a frame, so that the lids do close fully on screen.
    """
    t = np.arange(n) / fps
    closure = np.zeros(n)
    for peak in blink_times(n / fps, rng):
        peak = round(peak * fps) / fps
        length = rng.uniform(*BLINK_DURATION)
        closing, opening = BLINK_CLOSING * length, (1 - BLINK_CLOSING) * length
        shape = np.where(
            t <= peak,
            np.cos(0.5 * np.pi * np.clip((peak - t) / closing, 0, 1)) ** 2,
            np.cos(0.5 * np.pi * np.clip((t - peak) / opening, 0, 1)) ** 2,
        )
        closure = np.maximum(closure, shape)
    return closure


def eyelids(
    closure: np.ndarray, base: dict[int, np.ndarray] | None = None
) -> dict[int, np.ndarray]:
    """FAPs 19-22 for a blink track on top of the lids' own motion ``base`` (e.g. an expression).

    A blink shuts the eye whatever the lids were doing: each lid goes from its base value towards
    closed (`UPPER_LID`, `LOWER_LID`) by the closure, instead of adding to it.
    """
    base = base or {}
    out = {}
    for fap, shut in ((19, UPPER_LID), (20, UPPER_LID), (21, LOWER_LID), (22, LOWER_LID)):
        own = np.asarray(base.get(fap, np.zeros(len(closure))), dtype=float)
        out[fap] = np.round(own + (shut - own) * closure).astype(np.int32)
    return out


def head_motion(n: int, fps: float, rng: np.random.Generator) -> dict[int, np.ndarray]:
    """FAPs 48-50 for ``n`` frames: low-pass filtered noise, peaking at `HEAD_AMPLITUDE`."""
    from scipy.ndimage import gaussian_filter1d  # here: `fapstream` starts without scipy

    t = np.arange(n) / fps
    fade = np.minimum(1.0, np.minimum(t, t[-1] - t) / HEAD_FADE) if n > 1 else np.zeros(n)
    fade = np.sin(0.5 * np.pi * fade) ** 2
    out = {}
    for fap, amplitude in HEAD_AMPLITUDE.items():
        # Filter a longer run than needed so that the ends are as smooth as the middle.
        pad = int(3 * HEAD_SMOOTHING * fps)
        noise = gaussian_filter1d(rng.standard_normal(n + 2 * pad), HEAD_SMOOTHING * fps)
        noise = noise[pad : pad + n] * fade
        peak = np.abs(noise).max()
        out[fap] = np.round(amplitude * noise / peak if peak else noise).astype(np.int32)
    return out


def accents(
    n: int, fps: float, stressed: list[float], rng: np.random.Generator
) -> dict[int, np.ndarray]:
    """Brow lifts (FAPs 31-36) and nods (48, added to the head motion) on some stressed vowels.

    ``stressed`` holds the centres (seconds) of the vowels espeak-ng gave primary stress; a
    share `ACCENT_SHARE` of them, chosen by ``rng``, get a beat that peaks at the vowel.
    """
    t = np.arange(n) / fps
    beat = np.zeros(n)
    for centre in stressed:
        if rng.uniform() >= ACCENT_SHARE:
            continue
        strength = rng.uniform(0.6, 1.0)
        rise = np.clip((t - (centre - ACCENT_RISE)) / ACCENT_RISE, 0, 1)
        fall = np.clip((t - centre) / ACCENT_FALL, 0, 1)
        shape = np.where(
            t <= centre, np.sin(0.5 * np.pi * rise) ** 2, np.cos(0.5 * np.pi * fall) ** 2
        )
        beat = np.maximum(beat, strength * shape)
    brows = np.round(ACCENT_BROW * beat).astype(np.int32)
    out = {fap: brows for fap in range(31, 37)}
    out[48] = np.round(ACCENT_NOD * beat).astype(np.int32)
    return out
