"""The embedded playback API: vertex positions of a face model for every frame of a FAP stream.

>>> animator = Animator(afm.load("face.afm"), fapstream.read("speech.fap"))   # doctest: +SKIP
>>> for pose in animator.frames():                                           # doctest: +SKIP
...     draw(pose.positions["skin"])                                         # (V, 3) float32

At the stream's own frame rate every output frame is a stream frame. At another rate, FAP values
are interpolated in time (linearly for low-level FAPs; a viseme or expression record is held, and
its blend or intensity interpolated while the selects stay the same). Frames that a file skips are
interpolated the same way. A FAP that a frame does not transmit holds its last value.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from functools import cached_property

import numpy as np

import fapstream
from afm.model import AnimatableFaceModel
from fapstream.stream import FapStream
from player.blend import Rig
from player.kernels import EXPRESSION_WIDTH, NUM_FAPS, VISEME_WIDTH

# Rounding errors forgiven: a duration this short of a frame boundary (in frames) adds no frame,
# and a time this short of a stream frame's (in seconds) is that frame.
_FRAME_SLACK = 1e-9
_TIME_SLACK = 1e-9


@dataclass(frozen=True)
class Pose:
    """One frame of the face: ``stacked`` (V, 3) float32 holds every part, in the model's order."""

    time: float
    index: int
    stacked: np.ndarray
    part_slices: Mapping[str, slice]

    @cached_property
    def positions(self) -> dict[str, np.ndarray]:
        """Part name -> (V_part, 3) float32 (views into ``stacked``)."""
        return {name: self.stacked[s] for name, s in self.part_slices.items()}


def _rig(model: AnimatableFaceModel | Rig) -> Rig:
    return model if isinstance(model, Rig) else Rig(model)


class Animator:
    """Plays ``stream`` on ``model`` at ``fps`` frames per second (the stream's own by default).

    ``model`` may also be a `player.blend.Rig` compiled earlier, to play many streams on one model
    without compiling it each time.
    """

    def __init__(
        self, model: AnimatableFaceModel | Rig, stream: FapStream, fps: float | None = None
    ) -> None:
        self.rig = _rig(model)
        self.stream = stream
        self.fps = float(fps) if fps is not None else stream.fps
        if not np.isfinite(self.fps) or self.fps <= 0:
            raise ValueError(f"fps must be positive, got {fps}")
        self.duration = stream.duration
        held = stream.held()
        self._times = stream.times
        self._values = held.values.astype(np.float64)
        self._viseme = np.asarray(held.viseme)
        self._expression = np.asarray(held.expression)

    @property
    def part_slices(self) -> dict[str, slice]:
        return self.rig.part_slices

    def __len__(self) -> int:
        """Number of output frames: those that start before the stream ends."""
        if len(self.stream) == 0:
            return 0
        return int(np.ceil(self.duration * self.fps - _FRAME_SLACK))

    def times(self, start: int = 0, stop: int | None = None) -> np.ndarray:
        stop = len(self) if stop is None else min(stop, len(self))
        return np.arange(max(start, 0), max(stop, 0)) / self.fps

    # -- FAP values at any time ------------------------------------------------------------------

    def values_at(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(N, 68) low-level values, (N, 4) viseme and (N, 6) expression records at ``times``."""
        times = np.atleast_1d(np.asarray(times, dtype=np.float64))
        if len(self._times) == 0:
            n = len(times)
            return (
                np.zeros((n, NUM_FAPS)),
                np.zeros((n, VISEME_WIDTH), np.int64),
                np.zeros((n, EXPRESSION_WIDTH), np.int64),
            )
        last = len(self._times) - 1
        i = np.clip(np.searchsorted(self._times, times + _TIME_SLACK, side="right") - 1, 0, last)
        j = np.minimum(i + 1, last)
        span = self._times[j] - self._times[i]
        alpha = np.where(
            span > 0, np.clip((times - self._times[i]) / np.where(span > 0, span, 1), 0, 1), 0.0
        )
        values = self._values[i] * (1 - alpha[:, None]) + self._values[j] * alpha[:, None]
        viseme = self._viseme[i].astype(np.float64)
        expression = self._expression[i].astype(np.float64)
        same_viseme = np.all(self._viseme[i, :2] == self._viseme[j, :2], axis=1)
        viseme[:, 2] += np.where(same_viseme, alpha * (self._viseme[j, 2] - self._viseme[i, 2]), 0)
        same_expression = np.all(
            self._expression[i][:, [0, 2]] == self._expression[j][:, [0, 2]], axis=1
        )
        for column in (1, 3):
            change = self._expression[j, column] - self._expression[i, column]
            expression[:, column] += np.where(same_expression, alpha * change, 0)
        return values, viseme, expression

    # -- poses -----------------------------------------------------------------------------------

    def pose_at(self, time: float) -> Pose:
        """The face at ``time`` seconds (any time; outside the stream the nearest end holds)."""
        values, viseme, expression = self.values_at(np.array([time]))
        stacked = self.rig.positions(values[0], viseme[0], expression[0])
        return Pose(float(time), int(round(time * self.fps)), stacked, self.rig.part_slices)

    def frames(self, start: int = 0, stop: int | None = None, chunk: int = 64) -> Iterator[Pose]:
        """Poses for output frames ``start`` .. ``stop`` - 1, computed ``chunk`` frames at a time."""
        stop = len(self) if stop is None else min(stop, len(self))
        for first in range(max(start, 0), stop, chunk):
            last = min(first + chunk, stop)
            block = self.batch(first, last)
            for offset, stacked in enumerate(block):
                index = first + offset
                yield Pose(index / self.fps, index, stacked, self.rig.part_slices)

    def batch(self, start: int = 0, stop: int | None = None) -> np.ndarray:
        """(N, V, 3) float32 positions of output frames ``start`` .. ``stop`` - 1 (all parts stacked;
        `part_slices` says which rows are which part). Memory: N x V x 12 bytes."""
        times = self.times(start, stop)
        values, viseme, expression = self.values_at(times)
        return self.rig.batch(values, viseme, expression)

    @classmethod
    def live(cls, model: AnimatableFaceModel | Rig, fps: float = 25.0) -> LiveAnimator:
        """A face driven by FAP frames as they arrive (from a socket, a TTS engine...)."""
        return LiveAnimator(model, fps)


class LiveAnimator:
    """Drive a face frame by frame: `push` a frame, get its pose.

    A frame is a `fapstream` frame (from `fapstream.iter_frames`), or a mapping from FAP (number or
    name) to value, with ``viseme=(select1, select2, blend, def)`` and ``expression=(...)``
    records optional. FAPs a frame leaves out hold their last value.
    """

    def __init__(self, model: AnimatableFaceModel | Rig, fps: float = 25.0) -> None:
        self.rig = _rig(model)
        self.fps = float(fps)
        self._holder = fapstream.Holder()
        self.frames_pushed = 0
        self.current = Pose(0.0, 0, self.rig.neutral.copy(), self.rig.part_slices)

    def reset(self) -> None:
        """Back to the neutral face: every FAP 0, no viseme, no expression."""
        self._holder = fapstream.Holder()

    def push(self, frame=None, *, viseme=None, expression=None) -> Pose:
        holder = self._holder
        if frame is not None and hasattr(frame, "mask"):
            holder.update(frame)
        elif frame is not None:
            for key, value in dict(frame).items():
                holder.values[fapstream.FAPS[key].index] = int(round(value))
        if viseme is not None:
            holder.viseme[:] = np.asarray(viseme, dtype=np.int32)
        if expression is not None:
            holder.expression[:] = np.asarray(expression, dtype=np.int32)
        stacked = self.rig.positions(
            holder.values.astype(np.float64), holder.viseme, holder.expression
        )
        self.current = Pose(
            self.frames_pushed / self.fps, self.frames_pushed, stacked, self.rig.part_slices
        )
        self.frames_pushed += 1
        return self.current
