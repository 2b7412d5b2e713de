"""`FapStream`: a decoded MPEG-4 FAP stream as numpy arrays, and the record of how it was read."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from fapstream.tables import MAX_BLEND, MAX_EXPRESSION, MAX_INTENSITY, MAX_VISEME, NUM_FAPS

VISEME_FIELDS = ("select1", "select2", "blend", "def")
EXPRESSION_FIELDS = ("select1", "intensity1", "select2", "intensity2", "init_face", "def")

# (column, largest value) for the fields of FAP 1 and FAP 2 that the standard bounds.
_VISEME_LIMITS = ((0, MAX_VISEME), (1, MAX_VISEME), (2, MAX_BLEND), (3, 1))
_EXPRESSION_LIMITS = (
    (0, MAX_EXPRESSION),
    (1, MAX_INTENSITY),
    (2, MAX_EXPRESSION),
    (3, MAX_INTENSITY),
    (4, 1),
    (5, 1),
)


@dataclass
class Variant:
    """How a file departed from the standard text form, as found while decoding it.

    The standard form has a header line ``2.1 <name> <fps> <frames>``, then per frame a line of 68
    mask flags and a value line (frame number, then 4 values for FAP 1, 6 for FAP 2 and one per
    masked low-level FAP), frame numbers 0, 1, 2, ... and nothing else.
    """

    header: bool = True
    mask_flags: int = 68
    high_level_layout: str = (
        "none"  # "standard" (4/6 values), "compact" (1/1), "none" (never masked)
    )
    version_scaled: bool = False  # version 2.0 values divided by 20 (VREng's convention)
    comment_lines: int = 0
    blank_lines: int = 0
    crlf: bool = False
    cr: bool = False  # lines ended by CR alone (old Mac)
    bom: bool = False
    tabs: bool = False
    decimal_values: bool = False
    first_frame_number: int = 0
    skipped_frames: int = 0
    header_frame_count: int | None = None
    notes: list[str] = field(default_factory=list)

    def deviations(self) -> list[str]:
        """Every way the file differs from the standard form, in words."""
        found = []
        if not self.header:
            found.append("no header line")
        if self.mask_flags != 68:
            found.append(f"{self.mask_flags} mask flags per line")
        if self.high_level_layout == "compact":
            found.append("FAP 1/FAP 2 written as one value each")
        if self.version_scaled:
            found.append("version 2.0 values divided by 20")
        if self.comment_lines:
            found.append(f"{self.comment_lines} comment line(s)")
        if self.blank_lines:
            found.append(f"{self.blank_lines} blank line(s)")
        if self.crlf:
            found.append("CRLF line ends")
        if self.cr:
            found.append("CR line ends (old Mac)")
        if self.bom:
            found.append("byte-order mark")
        if self.tabs:
            found.append("tab separators")
        if self.decimal_values:
            found.append("decimal values (rounded)")
        if self.first_frame_number != 0:
            found.append(f"frame numbers start at {self.first_frame_number}")
        if self.skipped_frames:
            found.append(f"frames skipped at {self.skipped_frames} place(s)")
        return found + list(self.notes)


class Held(NamedTuple):
    """Per-frame FAP values with the hold rule applied (see `FapStream.held`)."""

    values: np.ndarray  # (N, 68) int32
    viseme: np.ndarray  # (N, 4) int32
    expression: np.ndarray  # (N, 6) int32


class FapStream:
    """A FAP stream: ``N`` frames of the 68 MPEG-4 facial animation parameters.

    Attributes
    ----------
    fps : float
        Frames per second.
    name, version : str
        The sequence name and the format version from the header.
    frame_numbers : (N,) int64
        The frame number of each frame, as in the file (0, 1, 2, ... in the standard form).
    mask : (N, 68) bool
        Which FAPs each frame transmits; column ``k`` is FAP ``k + 1``.
    values : (N, 68) int32
        Low-level FAP values in FAP units; columns 0 and 1 (the high-level FAPs) are unused, and
        entries that a frame does not transmit are 0.
    viseme : (N, 4) int32
        FAP 1 per frame: select1, select2, blend, def (zero where not transmitted).
    expression : (N, 6) int32
        FAP 2 per frame: select1, intensity1, select2, intensity2, init_face, def.
    variant : Variant
        How the source departed from the standard form (the default for streams built in code).

    The raw arrays say what each frame *transmits*. What a frame *means* follows the standard's rule
    for FAPs that a frame does not carry: they keep their last transmitted value (0 before the first
    transmission). `held` applies that rule.
    """

    def __init__(
        self,
        *,
        frame_numbers: np.ndarray,
        mask: np.ndarray,
        values: np.ndarray,
        viseme: np.ndarray,
        expression: np.ndarray,
        fps: float = 25.0,
        name: str = "",
        version: str = "2.1",
        variant: Variant | None = None,
    ) -> None:
        n = len(frame_numbers)
        self.frame_numbers = _as_array(frame_numbers, np.int64, (n,), "frame_numbers")
        self.mask = _as_array(mask, bool, (n, NUM_FAPS), "mask")
        self.values = _as_array(values, np.int32, (n, NUM_FAPS), "values")
        self.viseme = _as_array(viseme, np.int32, (n, 4), "viseme")
        self.expression = _as_array(expression, np.int32, (n, 6), "expression")
        fps = float(fps)
        if not np.isfinite(fps) or fps <= 0:
            raise ValueError(f"fps must be a positive number, got {fps}")
        if n > 1 and np.any(np.diff(self.frame_numbers) <= 0):
            raise ValueError("frame_numbers must be strictly increasing")
        self.fps = fps
        self.name = normalise_name(name)
        self.version = str(version)
        self.variant = variant if variant is not None else Variant()
        # Entries that are not transmitted carry no information: keep them 0 so that equal streams
        # compare equal whatever a caller left there.
        self.values *= self.mask
        self.values[:, :2] = 0
        self.viseme *= self.mask[:, :1]
        self.expression *= self.mask[:, 1:2]
        _check_high_level(self.viseme, _VISEME_LIMITS, "viseme", VISEME_FIELDS)
        _check_high_level(self.expression, _EXPRESSION_LIMITS, "expression", EXPRESSION_FIELDS)
        self._held: Held | None = None

    @classmethod
    def from_frames(
        cls,
        values: np.ndarray,
        mask: np.ndarray | None = None,
        fps: float = 25.0,
        viseme: np.ndarray | None = None,
        expression: np.ndarray | None = None,
        name: str = "",
        frame_numbers: np.ndarray | None = None,
    ) -> FapStream:
        """Build a stream from arrays.

        ``values`` is (N, 68) in FAP units (columns 0 and 1 ignored) or (N, 66) for FAPs 3..68 only.
        ``mask`` defaults to every low-level FAP transmitted in every frame, plus FAP 1 and FAP 2
        where ``viseme`` and ``expression`` are given. Frame numbers default to 0..N-1.
        """
        values = np.asarray(values)
        if values.ndim != 2 or values.shape[1] not in (NUM_FAPS, NUM_FAPS - 2):
            raise ValueError(f"values must have shape (N, 68) or (N, 66), got {values.shape}")
        n = values.shape[0]
        if values.shape[1] == NUM_FAPS - 2:
            values = np.concatenate([np.zeros((n, 2), values.dtype), values], axis=1)
        _check_integral(values, "values")
        if mask is None:
            mask = np.ones((n, NUM_FAPS), bool)
            mask[:, 0] = viseme is not None
            mask[:, 1] = expression is not None
        viseme = np.zeros((n, 4), np.int32) if viseme is None else viseme
        expression = np.zeros((n, 6), np.int32) if expression is None else expression
        if frame_numbers is None:
            frame_numbers = np.arange(n, dtype=np.int64)
        return cls(
            frame_numbers=frame_numbers,
            mask=mask,
            values=values,
            viseme=viseme,
            expression=expression,
            fps=fps,
            name=name,
        )

    # -- size and time ---------------------------------------------------------------------------

    def __len__(self) -> int:
        return len(self.frame_numbers)

    @property
    def times(self) -> np.ndarray:
        """(N,) time of each frame in seconds, from its frame number (the first frame is at 0)."""
        if len(self) == 0:
            return np.zeros(0)
        return (self.frame_numbers - self.frame_numbers[0]) / self.fps

    @property
    def duration(self) -> float:
        """Seconds from the start of the first frame to the end of the last."""
        if len(self) == 0:
            return 0.0
        # In Python integers: the span of frame numbers up to 2**63 - 1 does not fit in int64.
        return (int(self.frame_numbers[-1]) - int(self.frame_numbers[0]) + 1) / self.fps

    # -- the hold rule ---------------------------------------------------------------------------

    def held(self) -> Held:
        """Every frame's FAP values with untransmitted FAPs holding their last transmitted value.

        This is the standard's rule (and the one every player here uses): a FAP that a frame does not
        carry keeps the value it last had, and is 0 before it is first transmitted. FAP 1 and FAP 2
        are held as whole records. The arrays returned are read-only and computed once.
        """
        if self._held is None:
            source = np.where(self.mask, np.arange(len(self))[:, None], -1)
            source = np.maximum.accumulate(source, axis=0) if len(self) else source
            cols = np.arange(NUM_FAPS)[None, :]
            padded = np.concatenate([self.values, np.zeros((1, NUM_FAPS), np.int32)])
            values = padded[source, cols]  # index -1 picks the zero row
            viseme = np.concatenate([self.viseme, np.zeros((1, 4), np.int32)])[source[:, 0]]
            expression = np.concatenate([self.expression, np.zeros((1, 6), np.int32)])[source[:, 1]]
            for array in (values, viseme, expression):
                array.setflags(write=False)
            self._held = Held(values, viseme, expression)
        return self._held

    # -- slicing ---------------------------------------------------------------------------------

    def __getitem__(self, key: slice) -> FapStream:
        """Frames ``key`` (a slice of frame positions) as a stream of their own.

        The slice starts in the state the original was in: its first frame transmits every FAP that
        was held at a non-zero value there, so that it plays exactly like that part of the original.
        Frame numbers are renumbered to start at 0.
        """
        if not isinstance(key, slice):
            raise TypeError("a FapStream is sliced by frames, e.g. stream[10:20]; use .frame(i)")
        positions = np.arange(len(self))[key]
        if len(positions) and np.any(np.diff(positions) <= 0):
            raise ValueError("a FapStream slice must run forwards")
        held = self.held()
        mask = self.mask[positions].copy()
        values = self.values[positions].copy()
        viseme = self.viseme[positions].copy()
        expression = self.expression[positions].copy()
        if len(positions):
            first = positions[0]
            carried = (held.values[first] != 0) & ~mask[0]
            carried[:2] = False
            mask[0] |= carried
            values[0, carried] = held.values[first, carried]
            if not mask[0, 0] and held.viseme[first].any():
                mask[0, 0], viseme[0] = True, held.viseme[first]
            if not mask[0, 1] and held.expression[first].any():
                mask[0, 1], expression[0] = True, held.expression[first]
        numbers = self.frame_numbers[positions]
        return FapStream(
            frame_numbers=numbers - (numbers[0] if len(numbers) else 0),
            mask=mask,
            values=values,
            viseme=viseme,
            expression=expression,
            fps=self.fps,
            name=self.name,
            version=self.version,
        )

    def between(self, start: float = 0.0, end: float | None = None) -> FapStream:
        """The frames whose time lies in ``[start, end)`` seconds, as a stream (see `__getitem__`)."""
        times = self.times
        lo = int(np.searchsorted(times, start - 1e-9, side="left"))
        hi = len(self) if end is None else int(np.searchsorted(times, end - 1e-9, side="left"))
        return self[lo:hi]

    # -- comparison and display ------------------------------------------------------------------

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, FapStream):
            return NotImplemented
        return (
            self.fps == other.fps
            and self.name == other.name
            and np.array_equal(self.frame_numbers, other.frame_numbers)
            and np.array_equal(self.mask, other.mask)
            and np.array_equal(self.values, other.values)
            and np.array_equal(self.viseme, other.viseme)
            and np.array_equal(self.expression, other.expression)
        )

    __hash__ = None  # mutable arrays

    def __repr__(self) -> str:
        animated = int(self.mask.any(axis=0).sum())
        return (
            f"<FapStream {self.name!r}: {len(self)} frames at {self.fps:g} fps "
            f"({self.duration:.2f} s), {animated} FAPs animated>"
        )


def normalise_name(name: str) -> str:
    """A sequence name as the text format can carry it: one line, single spaces, 'untitled' if empty.

    Names may contain spaces (real Greta files do), but not line breaks; runs of blanks collapse to
    one space because the format separates fields by blanks.
    """
    words = str(name).split()
    return " ".join(words) if words else "untitled"


def _as_array(data, dtype, shape: tuple[int, ...], what: str) -> np.ndarray:
    array = np.asarray(data)
    if array.shape != shape:
        raise ValueError(f"{what} must have shape {shape}, got {array.shape}")
    if dtype is not bool and array.dtype.kind == "f":
        _check_integral(array, what)
    return np.array(array, dtype=dtype)


def _check_integral(array: np.ndarray, what: str) -> None:
    if array.dtype.kind == "f" and not np.all(np.isfinite(array) & (array == np.round(array))):
        raise ValueError(f"{what} must be whole numbers of FAP units")
    if array.dtype.kind in "iuf" and array.size:
        info = np.iinfo(np.int32)
        if array.min() < info.min or array.max() > info.max:
            raise ValueError(f"{what} must fit in 32-bit integers")


def _check_high_level(array: np.ndarray, limits, what: str, fields: tuple[str, ...]) -> None:
    for column, top in limits:
        bad = (array[:, column] < 0) | (array[:, column] > top)
        if bad.any():
            frame = int(np.flatnonzero(bad)[0])
            raise ValueError(
                f"{what} {fields[column]} must be in 0..{top}, got "
                f"{array[frame, column]} in frame {frame}"
            )
